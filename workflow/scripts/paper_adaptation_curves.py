"""Rule fig_adaptation_curves: forecast error against adaptation steps, the meta-learned
model against the baselines, for the three evaluation protocols."""

import pandas as pd

from exoadapt.analysis.paper_figures import adaptation_curves_figure
from exoadapt.analysis.style import save_figure
from exoadapt.runtime import run_rule


def main(smk, log):
    errors = pd.read_csv(smk.input.errors)
    # The evaluation's units are the synthetic motion library's evaluation subjects.
    figure = adaptation_curves_figure(
        errors, horizon_ms=smk.params.horizon_ms, note="synthetic motion library (simulated)"
    )
    save_figure(figure, [smk.output.pdf, smk.output.png], smk.params.dpi)


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
