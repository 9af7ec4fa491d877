"""Rule evaluate_baselines: every method but the meta-learned network, scored while
meta-training runs (rule evaluate joins them)."""

from pathlib import Path

from exoadapt.evaluation.pipeline import (
    BaselineFiles,
    recording_files,
    run_baseline_evaluation,
)
from exoadapt.evaluation.settings import EvaluationSettings
from exoadapt.runtime import run_rule


def main(smk, log):
    files = BaselineFiles(
        dataset_dir=Path(smk.input.manifest).parent,
        pretrain_model=Path(smk.input.pretrain_model),
        matched_model=Path(smk.input.matched_model),
        out=Path(smk.output[0]),
        recordings=recording_files(smk.input.real_motion, smk.input.real_tables),
    )
    settings = EvaluationSettings.from_config(smk.params.settings)
    rows = run_baseline_evaluation(files, settings, smk.params.seed, threads=smk.threads)
    log.info("%d per-trajectory rows of %d methods", len(rows), rows["method"].nunique())


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
