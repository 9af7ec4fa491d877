"""Rule fair_comparison: the trained networks over every training seed and unit."""

from pathlib import Path

from exoadapt.evaluation.pipeline import run_fair_comparison
from exoadapt.runtime import run_rule


def main(smk, log):
    seeds = dict(zip(smk.params.extra_seeds, map(Path, smk.input.seeds), strict=True))
    table = run_fair_comparison(
        Path(smk.input.study),
        smk.params.study_seed,
        seeds,
        Path(smk.output[0]),
        smk.params.confidence,
        smk.params.samples,
        smk.params.seed,
    )
    pooled = table[table["seed"] == "all"]
    log.info("%d rows, %d over all %d seeds", len(table), len(pooled), 1 + len(seeds))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
