"""Rule fair_comparison: the trained networks over every training seed and unit."""

from pathlib import Path

from exoadapt.evaluation.pipeline import run_fair_comparison, track_comparison
from exoadapt.runtime import run_rule


def main(smk, log):
    seeds = dict(zip(smk.params.extra_seeds, map(Path, smk.input.seeds), strict=True))
    walltime = dict(zip(smk.params.training_seeds, map(Path, smk.input.walltime), strict=True))
    out = Path(smk.output[0])
    table = run_fair_comparison(
        Path(smk.input.study),
        smk.params.study_seed,
        seeds,
        out,
        smk.params.confidence,
        smk.params.samples,
        smk.params.seed,
        walltime,
    )
    track_comparison(
        Path(smk.input.store), "fair_comparison", table, "method", "meta_minus", None, [out]
    )
    pooled = table[table["seed"] == "all"]
    log.info("%d rows, %d over all %d seeds", len(table), len(pooled), 1 + len(seeds))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
