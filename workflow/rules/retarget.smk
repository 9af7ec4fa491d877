# Every motion clip retargeted onto its performer's MuJoCo model (paper eqs. 1-5): full qpos
# per frame, and the elbow angle and velocity per arm at the dataset rate. Then the elbow
# angle of every clip with ground truth checked against it.


# A person's MJCF model (model.person_model_spec: their segment lengths, de Leva masses).
rule human_model:
    input:
        cohort=COHORT_FILE,
    output:
        "results/models/{performer}.xml",
    wildcard_constraints:
        performer="|".join(CATALOGUE.cohort.ids),
    log:
        "results/logs/models/{performer}.log",
    benchmark:
        "results/benchmarks/models/{performer}.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/human_model.py"


# The real recordings and videos: one job per clip.
rule retarget_clip:
    input:
        clip="results/motion/{source}/{clip}.npz",
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
        model=recording_model_input,
    output:
        npz="results/retarget/{source}/{clip}.npz",
        table="results/retarget/{source}/{clip}.parquet",
        model="results/models/{source}/{clip}.xml",
    wildcard_constraints:
        # The synthetic library has its own rule, one job per performer.
        source="|".join(s for s in MOTION_SOURCES if s != SYNTHETIC_SOURCE) or "no-real-source",
    params:
        rate_hz=config["retarget"]["rate_hz"],
        keypoint_window_s=keypoint_window,
    log:
        "results/logs/retarget/{source}/{clip}.log",
    benchmark:
        "results/benchmarks/retarget/{source}/{clip}.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/retarget_clip.py"


# The synthetic library: one job per performer (hundreds of clips of about half a second
# each, where one job per clip spent most of its time starting Snakemake and Python).
rule retarget_performer:
    input:
        clips=synthetic_performer_files("motion", ".npz"),
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
        model=person_model("{performer}"),
    output:
        npz=synthetic_performer_files("retarget", ".npz"),
        table=synthetic_performer_files("retarget", ".parquet"),
    wildcard_constraints:
        performer="|".join(SYNTHETIC.performers),
    params:
        rate_hz=config["retarget"]["rate_hz"],
        keypoint_window_s=source_keypoint_window(SYNTHETIC_SOURCE),
    log:
        f"results/logs/retarget/{SYNTHETIC_SOURCE}/{{performer}}.log",
    benchmark:
        f"results/benchmarks/retarget/{SYNTHETIC_SOURCE}/{{performer}}.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/retarget_performer.py"


# The synthetic library's retargeting alone (also part of `all`).
rule retarget_synthetic:
    input:
        SYNTHETIC_RETARGET_OUTPUTS,


rule retarget_accuracy:
    input:
        clips=[f"results/motion/{source}/{clip}.npz" for source, clip in ACCURACY_CLIPS],
        tables=[f"results/retarget/{source}/{clip}.parquet" for source, clip in ACCURACY_CLIPS],
    output:
        csv=report(
            "results/retarget/accuracy.csv",
            caption="../report/retarget_accuracy_table.rst",
            category="Retargeting",
        ),
        json=report(
            "results/retarget/accuracy.json",
            caption="../report/retarget_accuracy_summary.rst",
            category="Retargeting",
        ),
        figure=report(
            "results/figures/retarget_accuracy.png",
            caption="../report/retarget_accuracy.rst",
            category="Retargeting",
        ),
    params:
        clips=[[source, clip] for source, clip in ACCURACY_CLIPS],
        dpi=config["figures"]["dpi"],
    log:
        "results/logs/retarget/accuracy.log",
    benchmark:
        "results/benchmarks/retarget/accuracy.tsv",
    threads: 1
    script:
        "../scripts/retarget_accuracy.py"
