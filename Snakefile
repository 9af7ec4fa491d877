# exoadapt: motion adaptation across users and tasks for an elbow exoskeleton (Ma et al., RA-L 2025)
# as a reproducible workflow. `snakemake --cores 2 all` runs the embedded default study (a
# digital twin); `snakemake subject_S01` builds one subject; `snakemake paper_figures` the
# figures and tables. Configuration: config/config.yaml (schema in workflow/schemas/).

from pathlib import Path

from snakemake.utils import min_version

min_version("9.0")

# Keep Snakemake's scheduler from multiplying its own wake-ups (it cost a core's fifth to
# two fifths on this study): see exoadapt.scheduler_wakeups.
from exoadapt.scheduler_wakeups import bound_scheduler_wakeups

bound_scheduler_wakeups()
# And from hashing a job's inputs once per output when it records the job (for the
# dataset's 1784 inputs and 83 outputs, about 30 s with both cores idle): see
# exoadapt.snakemake_checksums.
from exoadapt.snakemake_checksums import checksum_inputs_once

checksum_inputs_once()


configfile: Path(workflow.basedir) / "config" / "config.yaml"


# Every id that becomes part of a path: letters, digits, '_' and '-' only.
wildcard_constraints:
    subject=r"[A-Za-z0-9_-]+",
    task=r"[A-Za-z0-9_-]+",
    source=r"[A-Za-z0-9_-]+",
    clip=r"[A-Za-z0-9_-]+",
    experiment=r"[A-Za-z0-9_-]+",


include: "workflow/rules/common.smk"
include: "workflow/rules/catalogue.smk"
include: "workflow/rules/motion.smk"
include: "workflow/rules/video.smk"
include: "workflow/rules/retarget.smk"
include: "workflow/rules/retarget_quicklook.smk"
include: "workflow/rules/dataset.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/sessions.smk"
include: "workflow/rules/analysis.smk"
include: "workflow/rules/meta_ablations.smk"


rule all:
    default_target: True
    input:
        PAPER_FIGURES,
        MOTION_OUTPUTS,
        MULTIVIEW_OUTPUTS,
        RETARGET_OUTPUTS,
        SYNTHETIC_RETARGET_OUTPUTS,
        PERSON_MODELS,
        RECORDING_MODELS,
        rules.retarget_accuracy.output,
        RETARGET_QUICKLOOK_OUTPUTS,
        DATASET_OUTPUTS,
        MLFLOW_READY,
        (
            [
                *META_TRAIN_OUTPUTS.values(),
                *PRETRAIN_OUTPUTS.values(),
                *MATCHED_OUTPUTS.values(),
                *EVALUATION_OUTPUTS.values(),
            ]
            if config["train"]["in_all"]
            else []
        ),
        [subject_outputs(subject, SESSIONS_IN_ALL) for subject in STUDY.subject_ids],
        list(STUDY_SESSION_OUTPUTS.values()) if SESSIONS_IN_ALL else [],


# The figures and tables, and the ablations (about 30 minutes more on 2 cores, so not in
# `all`: README, "Sessions").
rule paper_figures:
    input:
        PAPER_FIGURES,
        list(ABLATION_TABLE.values()) if SESSIONS_IN_ALL and TWIN_UNITS else [],


# One target per evaluation subject in the study: subject_S01, subject_S02, ...
for _subject in STUDY.subject_ids:

    rule:
        name:
            f"subject_{_subject}"
        input:
            subject_outputs(_subject),
