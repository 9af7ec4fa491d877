"""Rule seed_evaluate: one training seed's three networks on the evaluation set."""

from pathlib import Path

from exoadapt.evaluation.pipeline import NetworkFiles, recording_files, run_network_evaluation
from exoadapt.evaluation.settings import EvaluationSettings
from exoadapt.runtime import run_rule


def main(smk, log):
    files = NetworkFiles(
        dataset_dir=Path(smk.input.manifest).parent,
        meta_model=Path(smk.input.meta_model),
        out=Path(smk.output[0]),
        pretrain_model=Path(smk.input.pretrain_model),
        matched_model=Path(smk.input.matched_model),
        recordings=recording_files(smk.input.real_motion, smk.input.real_tables),
    )
    settings = EvaluationSettings.from_config(smk.params.settings)
    rows = run_network_evaluation(files, settings, smk.params.seed, threads=smk.threads)
    log.info("training seed %s: %d per-trajectory rows", smk.wildcards.seed, len(rows))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
