"""Rule fig_metabolic: the elbow muscles' metabolic power on task 5, unassisted against
assisted (the twin, Umberger 2003)."""

import pandas as pd

from exoadapt.analysis.paper_figures import metabolic_figure
from exoadapt.analysis.style import save_figure
from exoadapt.catalogue import read_catalogue
from exoadapt.runtime import run_rule

TASK_INDEX = 5  # the paper's metabolic task: lift a 20 kg water bucket


def main(smk, log):
    catalogue = read_catalogue(smk.input.tasks, smk.input.cohort)
    label = next(
        (t.name for t in catalogue.tasks if t.evaluation and t.evaluation.index == TASK_INDEX),
        None,
    )
    physiology = pd.read_csv(smk.input.physiology)
    figure = metabolic_figure(physiology, task_index=TASK_INDEX, task_label=label)
    save_figure(figure, [smk.output.pdf, smk.output.png], smk.params.dpi)


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
