"""Rule evaluate: the trained networks and the baselines on the evaluation partition."""

from pathlib import Path

from exoadapt.evaluation.pipeline import EvaluationFiles, recording_files, run_evaluation
from exoadapt.evaluation.settings import EvaluationSettings
from exoadapt.runtime import run_rule


def main(smk, log):
    files = EvaluationFiles(
        dataset_dir=Path(smk.input.manifest).parent,
        meta_model=Path(smk.input.meta_model),
        pretrain_model=Path(smk.input.pretrain_model),
        matched_model=Path(smk.input.matched_model),
        per_trajectory=Path(smk.output.per_trajectory),
        table=Path(smk.output.table),
        summary=Path(smk.output.summary),
        figure=Path(smk.output.figure),
        store_ready=Path(smk.input.store),
        recordings=recording_files(smk.input.real_motion, smk.input.real_tables),
        baselines=Path(smk.input.baselines),
    )
    settings = EvaluationSettings.from_config(smk.params.settings)
    run_evaluation(files, settings, smk.params.seed, smk.params.dpi, threads=smk.threads)


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
