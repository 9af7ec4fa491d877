"""Rule ablations: each ablated meta-learned network against the default of its seed."""

from pathlib import Path

from exoadapt.evaluation.pipeline import run_ablation_comparison
from exoadapt.runtime import run_rule


def main(smk, log):
    seeds, names = smk.params.seeds, smk.params.ablations
    default = dict(zip(seeds, map(Path, smk.input.default), strict=True))
    ablated_files = iter(map(Path, smk.input.ablated))  # ablation-major, as the rule lists
    ablated = {name: {seed: next(ablated_files) for seed in seeds} for name in names}
    table = run_ablation_comparison(
        default,
        ablated,
        Path(smk.output[0]),
        smk.params.confidence,
        smk.params.samples,
        smk.params.seed,
    )
    log.info("%d rows: %d ablations over %d seeds", len(table), len(names), len(seeds))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
