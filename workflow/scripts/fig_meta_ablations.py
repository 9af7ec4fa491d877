"""Rule fig_meta_ablations: the other networks against the meta-learned one, per seed."""

from pathlib import Path

import pandas as pd

from exoadapt.evaluation.report import plot_meta_ablations
from exoadapt.evaluation.settings import EvaluationSettings
from exoadapt.io import atomic_write_with
from exoadapt.runtime import run_rule


def main(smk, log):
    fair = pd.read_csv(smk.input.fair, dtype={"seed": str})
    ablations = pd.read_csv(smk.input.ablations, dtype={"seed": str})
    settings = EvaluationSettings.from_config(smk.params.settings)
    for path in smk.output:
        atomic_write_with(
            Path(path),
            lambda temporary, path=path: plot_meta_ablations(
                fair, ablations, settings, temporary, smk.params.dpi, Path(path).suffix[1:]
            ),
        )
    log.info("%s", ", ".join(smk.output))


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
