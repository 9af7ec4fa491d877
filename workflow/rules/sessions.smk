# Per-subject sessions (exoadapt.subjects): for each evaluation subject and task of the
# study, the unpowered demonstration, adaptation of the meta-learned model on it, the
# powered trials through the hardware runner, the unassisted baseline (the twin's), and
# the summary; results/subjects/summary.csv over all of them. Rules that drive the motor
# hold the can_bus resource on a real rig, so they never run at once (the twin's virtual
# buses are private to each job). A unit with real recordings under hardware.recorded
# (exoadapt.subjects.recorded) has them decoded instead of being run.

from exoadapt.subjects.protocol import (
    HardwareSetup,
    SessionProtocol,
    recorded_intent,
    recorded_intent_files,
)
from exoadapt.subjects.recorded import recorded_folder, unit_recordings
from exoadapt.subjects.recorded_physiology import emg_files, has_emg
from exoadapt.twin.parameters import read_twin

try:
    SESSION_PROTOCOL = SessionProtocol.from_config(config["sessions"])
    HARDWARE = HardwareSetup.from_config(config["hardware"], REPO)
    read_twin(TWIN_FILE)  # checked before any job runs: a bad value names file and key
except ValueError as failure:
    raise WorkflowError(f"{_config_sources()}: {failure}") from None

SESSIONS_IN_ALL = config["sessions"]["in_all"] and config["train"]["in_all"]
CAN_BUS = 0 if HARDWARE.simulated else 1
SUBJECT_ROOT = "results/subjects/{subject}/{task}"
STUDY_SESSION_OUTPUTS = {
    "table": "results/subjects/summary.csv",
    "per_task": "results/subjects/per_task.csv",
    "study": "results/subjects/summary.json",
}
SESSION_WILDCARDS = {
    "subject": "|".join(STUDY.subject_ids),
    "task": "|".join(STUDY.task_ids),
}
DEVICE_FILE = str(HARDWARE.device_file)
PHYSIOLOGY_TABLE = "results/subjects/physiology.csv"
RECORDED_ROOT = REPO / config["hardware"]["recorded"]
# A rig's own sessions (hardware.raw_sessions, one folder per session) and recordings made
# elsewhere (hardware.recorded, one file per session) are laid out differently.
if HARDWARE.raw_sessions.resolve() == RECORDED_ROOT.resolve():
    raise WorkflowError(
        f"{_config_sources()}: hardware.raw_sessions and hardware.recorded must be different "
        f"folders, both are {RECORDED_ROOT}"
    )
RECORDED = {
    (subject, task): folder
    for subject in STUDY.subject_ids
    for task in STUDY.task_ids
    if (folder := recorded_folder(RECORDED_ROOT, subject, task)) is not None
}

# Units with physiology: the twin's sessions (sEMG and metabolic power from its muscles),
# and recorded units with sEMG files.
TWIN_UNITS = [
    (subject, task)
    for subject in STUDY.subject_ids
    for task in STUDY.task_ids
    if HARDWARE.simulated and (subject, task) not in RECORDED
]
PHYSIOLOGY_UNITS = TWIN_UNITS + [
    (subject, task)
    for (subject, task), folder in RECORDED.items()
    if has_emg(folder, CATALOGUE.tasks[task].sides)
]


# The unit's folder of real recordings, or None (the twin or the rig runs it), and the
# recording files a rule needs for some of its sessions.
RECORDED_UNIT = lambda w: RECORDED.get((w.subject, w.task))
RECORDINGS = lambda w, labels: unit_recordings(RECORDED_UNIT(w), CATALOGUE.tasks[w.task].sides, labels)
TRIAL_LABELS = [label for label, _ in SESSION_PROTOCOL.trial_labels()]
SCORED_LABELS = SESSION_PROTOCOL.scored_labels()

# Tasks whose intended motion is a real recording of the study (sessions.recorded_intent:
# task -> "{source}/{clip}"), performed by every subject of the task on the twin; the
# recording's retargeted files are the sessions' inputs (their identity is in the paths).
try:
    RECORDED_INTENT = recorded_intent(
        config["sessions"].get("recorded_intent") or {},
        CATALOGUE.tasks.ids,
        [
            f"{Path(entry.output).parent.name}/{Path(entry.output).stem}"
            for entry in REAL_RECORDINGS.values()
        ],
    )
except ValueError as failure:
    raise WorkflowError(f"{_config_sources()}: {failure}") from None
RECORDED_INTENT_FILES = lambda task: (
    recorded_intent_files(RECORDED_INTENT, task) if HARDWARE.simulated else []
)

SESSION_PARAMS = {
    # recorded_intent is in the rules' inputs, where changing it reruns the tasks it names.
    "protocol": {k: v for k, v in config["sessions"].items() if k != "recorded_intent"},
    # The device file as planned (relative paths are the repository's, not the workdir's).
    "hardware": {**config["hardware"], "device_file": DEVICE_FILE},
    "seed": config["seed"],
}


rule subject_demo:
    input:
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
        twin=TWIN_FILE,
        intent=lambda w: RECORDED_INTENT_FILES(w.task),
        device=DEVICE_FILE,
        recordings=lambda w: RECORDINGS(w, ["demo"]),
    output:
        directory(f"{SUBJECT_ROOT}/demo"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
    params:
        **SESSION_PARAMS,
        rate_hz=config["retarget"]["rate_hz"],
        recorded=lambda w: str(RECORDED_UNIT(w) or ""),
    resources:
        can_bus=CAN_BUS,
    log:
        "results/logs/subjects/{subject}/{task}/demo.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/demo.tsv",
    threads: 1
    script:
        "../scripts/subject_demo.py"


rule subject_adapt:
    input:
        demo=f"{SUBJECT_ROOT}/demo",
        model=META_TRAIN_OUTPUTS["model"],
        manifest=f"{DATASET_ROOT}/manifest.json",
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        directory(f"{SUBJECT_ROOT}/adapted"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
    params:
        **SESSION_PARAMS,
    log:
        "results/logs/subjects/{subject}/{task}/adapt.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/adapt.tsv",
    threads: 1
    script:
        "../scripts/subject_adapt.py"


rule subject_trials:
    input:
        adapted=lambda w: [] if RECORDED_UNIT(w) else [f"results/subjects/{w.subject}/{w.task}/adapted"],
        recordings=lambda w: RECORDINGS(w, TRIAL_LABELS),
        manifest=f"{DATASET_ROOT}/manifest.json",
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
        twin=TWIN_FILE,
        intent=lambda w: RECORDED_INTENT_FILES(w.task),
        device=DEVICE_FILE,
    output:
        directory(f"{SUBJECT_ROOT}/trials"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
    params:
        **SESSION_PARAMS,
        recorded=lambda w: str(RECORDED_UNIT(w) or ""),
    resources:
        can_bus=CAN_BUS,
    log:
        "results/logs/subjects/{subject}/{task}/trials.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/trials.tsv",
    threads: 1
    script:
        "../scripts/subject_trials.py"


rule subject_unassisted:
    input:
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
        twin=TWIN_FILE,
        intent=lambda w: RECORDED_INTENT_FILES(w.task),
    output:
        directory(f"{SUBJECT_ROOT}/unassisted"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
    params:
        **SESSION_PARAMS,
    log:
        "results/logs/subjects/{subject}/{task}/unassisted.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/unassisted.tsv",
    threads: 1
    script:
        "../scripts/subject_unassisted.py"


rule subject_summary:
    input:
        trials=f"{SUBJECT_ROOT}/trials",
        unassisted=lambda w: (
            [f"results/subjects/{w.subject}/{w.task}/unassisted"]
            if HARDWARE.simulated and not RECORDED_UNIT(w)
            else []
        ),
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        f"{SUBJECT_ROOT}/summary.json",
    wildcard_constraints:
        **SESSION_WILDCARDS,
    params:
        **SESSION_PARAMS,
        recorded=lambda w: str(RECORDED_UNIT(w) or ""),
    log:
        "results/logs/subjects/{subject}/{task}/summary.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/summary.tsv",
    threads: 1
    script:
        "../scripts/subject_summary.py"


# One adapted policy per scored trial, on the motion measured in it: the t-SNE figures'
# samples (workflow/rules/analysis.smk).
rule subject_policies:
    input:
        trials=f"{SUBJECT_ROOT}/trials",
        model=META_TRAIN_OUTPUTS["model"],
        manifest=f"{DATASET_ROOT}/manifest.json",
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        directory(f"{SUBJECT_ROOT}/policies"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
    params:
        **SESSION_PARAMS,
    log:
        "results/logs/subjects/{subject}/{task}/policies.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/policies.tsv",
    threads: 1
    script:
        "../scripts/subject_policies.py"


# sEMG and metabolic power (exoadapt.subjects.physiology): the twin's from the human's
# torque of every session; a recorded unit's from its sEMG files, when it has them
# (exoadapt.subjects.recorded_physiology).
rule subject_physiology:
    input:
        demo=lambda w: [] if RECORDED_UNIT(w) else [f"results/subjects/{w.subject}/{w.task}/demo"],
        trials=lambda w: [] if RECORDED_UNIT(w) else [f"results/subjects/{w.subject}/{w.task}/trials"],
        unassisted=lambda w: (
            [] if RECORDED_UNIT(w) else [f"results/subjects/{w.subject}/{w.task}/unassisted"]
        ),
        emg=lambda w: (
            emg_files(RECORDED_UNIT(w), CATALOGUE.tasks[w.task].sides, SCORED_LABELS)
            if RECORDED_UNIT(w)
            else []
        ),
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        directory(f"{SUBJECT_ROOT}/physiology"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
    params:
        **SESSION_PARAMS,
        recorded=lambda w: str(RECORDED_UNIT(w) or ""),
        emg_channel=config["hardware"]["emg_channel"],
    log:
        "results/logs/subjects/{subject}/{task}/physiology.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/physiology.tsv",
    threads: 1
    script:
        "../scripts/subject_physiology.py"


rule study_physiology:
    input:
        [f"results/subjects/{subject}/{task}/physiology" for subject, task in PHYSIOLOGY_UNITS],
    output:
        PHYSIOLOGY_TABLE,
    log:
        "results/logs/subjects/study_physiology.log",
    benchmark:
        "results/benchmarks/subjects/study_physiology.tsv",
    threads: 1
    script:
        "../scripts/study_physiology.py"


rule study_sessions:
    input:
        [
            f"results/subjects/{subject}/{task}/summary.json"
            for subject in STUDY.subject_ids
            for task in STUDY.task_ids
        ],
    output:
        **STUDY_SESSION_OUTPUTS,
    log:
        "results/logs/subjects/study_sessions.log",
    benchmark:
        "results/benchmarks/subjects/study_sessions.tsv",
    threads: 1
    script:
        "../scripts/study_sessions.py"


# What each modelled effect of the twin does (exoadapt.subjects.conditions): a unit's trials
# and baseline under each condition of TWIN_EFFECTS, from the idealised twin to the study's,
# with the study's adapted model; `snakemake twin_effects` (not part of `all`).
from exoadapt.subjects.conditions import CONDITIONS

EFFECTS = config["twin_effects"]
EFFECT_UNITS = [
    (subject, task)
    for subject in STUDY.subject_ids
    if EFFECTS["subjects"] == "all" or subject in EFFECTS["subjects"]
    for task in STUDY.task_ids
    if EFFECTS["tasks"] == "all" or task in EFFECTS["tasks"]
]
TWIN_EFFECTS_TABLE = "results/tables/twin_effects.csv"


rule twin_effect:
    input:
        adapted=f"{SUBJECT_ROOT}/adapted",
        manifest=f"{DATASET_ROOT}/manifest.json",
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
        twin=TWIN_FILE,
        intent=lambda w: RECORDED_INTENT_FILES(w.task),
        device=DEVICE_FILE,
    output:
        directory("results/effects/{subject}/{task}/{condition}"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
        condition="|".join(CONDITIONS),
    params:
        **SESSION_PARAMS,
        effects=EFFECTS,
    log:
        "results/logs/effects/{subject}/{task}/{condition}.log",
    benchmark:
        "results/benchmarks/effects/{subject}/{task}/{condition}.tsv",
    threads: 1
    script:
        "../scripts/twin_effect.py"


rule twin_effects:
    input:
        [
            f"results/effects/{subject}/{task}/{condition}"
            for subject, task in EFFECT_UNITS
            for condition in CONDITIONS
        ],
    output:
        TWIN_EFFECTS_TABLE,
    log:
        "results/logs/effects/twin_effects.log",
    benchmark:
        "results/benchmarks/effects/twin_effects.tsv",
    threads: 1
    script:
        "../scripts/twin_effects.py"


# Ablations (exoadapt.subjects.ablation): every study unit's trials again with gravity
# compensation alone, zero-order hold, constant velocity and pretrain + fine-tune, on the
# same intended motions, against the study's unassisted baseline and meta-learned trials.
from exoadapt.subjects.conditions import ABLATION_CONDITIONS

ABLATION_TABLE = {
    "table": "results/tables/ablation.csv",
    "units": "results/tables/ablation_units.csv",
    "figure_pdf": "results/figures/ablation.pdf",
    "figure_png": "results/figures/ablation.png",
}


rule subject_ablation:
    input:
        demo=f"{SUBJECT_ROOT}/demo",
        adapted=f"{SUBJECT_ROOT}/adapted",
        unassisted=f"{SUBJECT_ROOT}/unassisted",
        pretrained=PRETRAIN_OUTPUTS["model"],
        manifest=f"{DATASET_ROOT}/manifest.json",
        profile="results/subjects/{subject}/profile.json",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
        twin=TWIN_FILE,
        intent=lambda w: RECORDED_INTENT_FILES(w.task),
        device=DEVICE_FILE,
    output:
        directory(f"{SUBJECT_ROOT}/ablation/{{condition}}"),
    wildcard_constraints:
        **SESSION_WILDCARDS,
        condition="|".join(ABLATION_CONDITIONS),
    params:
        **SESSION_PARAMS,
    log:
        "results/logs/subjects/{subject}/{task}/ablation_{condition}.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/{task}/ablation_{condition}.tsv",
    threads: 1
    script:
        "../scripts/subject_ablation.py"


rule ablation:
    input:
        summaries=[f"results/subjects/{s}/{t}/summary.json" for s, t in TWIN_UNITS],
        physiology=[f"results/subjects/{s}/{t}/physiology" for s, t in TWIN_UNITS],
        ablations=[
            f"results/subjects/{s}/{t}/ablation/{condition}"
            for s, t in TWIN_UNITS
            for condition in ABLATION_CONDITIONS
        ],
    output:
        **ABLATION_TABLE,
    params:
        conditions=list(ABLATION_CONDITIONS),
        dpi=config["figures"]["dpi"],
    log:
        "results/logs/subjects/ablation.log",
    benchmark:
        "results/benchmarks/subjects/ablation.tsv",
    threads: 1
    script:
        "../scripts/ablation.py"
