"""Rules seed_evaluate, walltime_evaluate and ablation_evaluate: trained networks (those
of the rule's inputs meta_model, pretrain_model, matched_model and walltime_model) on the
evaluation set."""

from pathlib import Path

from exoadapt.evaluation.pipeline import NetworkFiles, recording_files, run_network_evaluation
from exoadapt.evaluation.settings import EvaluationSettings
from exoadapt.runtime import run_rule


def main(smk, log):
    models = {
        name: Path(path) if (path := smk.input.get(name)) else None
        for name in ("meta_model", "pretrain_model", "matched_model", "walltime_model")
    }
    files = NetworkFiles(
        dataset_dir=Path(smk.input.manifest).parent,
        out=Path(smk.output[0]),
        recordings=recording_files(smk.input.real_motion, smk.input.real_tables),
        **models,
    )
    settings = EvaluationSettings.from_config(smk.params.settings)
    rows = run_network_evaluation(files, settings, smk.params.seed, threads=smk.threads)
    scored = ", ".join(name for name, path in models.items() if path is not None)
    log.info("%s %s: %d per-trajectory rows", scored, dict(smk.wildcards), len(rows))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
