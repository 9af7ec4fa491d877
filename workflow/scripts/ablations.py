"""Rule ablations: each ablated meta-learned network against the default of its seed."""

from pathlib import Path

from exoadapt.evaluation.pipeline import run_ablation_comparison, track_comparison
from exoadapt.runtime import run_rule


def main(smk, log):
    seeds, overrides = smk.params.seeds, dict(smk.params.ablations)
    default = dict(zip(seeds, map(Path, smk.input.default), strict=True))
    ablated_files = iter(map(Path, smk.input.ablated))  # ablation-major, as the rule lists
    ablated = {name: {seed: next(ablated_files) for seed in seeds} for name in overrides}
    out = Path(smk.output[0])
    table = run_ablation_comparison(
        default, ablated, out, smk.params.confidence, smk.params.samples, smk.params.seed
    )
    params = {name: {"overrides": " ".join(o)} for name, o in overrides.items()}
    track_comparison(
        Path(smk.input.store), "ablations", table, "ablation", "minus_default", params, [out]
    )
    log.info("%d rows: %d ablations over %d seeds", len(table), len(overrides), len(seeds))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
