"""Rule fig_cross_user: the paper's fig. 7, every subject's trajectories and brachioradialis
sEMG change on the cross-user tasks (1, 2 and 4)."""

from collections import defaultdict
from pathlib import Path

import pandas as pd

from exoadapt.analysis.paper_figures import cross_user_figure
from exoadapt.analysis.paper_inputs import figure_arm, source_note, task_trials
from exoadapt.analysis.style import save_figure
from exoadapt.catalogue import read_catalogue
from exoadapt.runtime import run_rule
from exoadapt.subjects.physiology import PHYSIOLOGY_COLUMNS


def main(smk, log):
    catalogue = read_catalogue(smk.input.tasks, smk.input.cohort)
    trials = defaultdict(list)
    for folder in map(Path, smk.input.trials):
        task = catalogue.tasks[folder.parent.name]
        subject = folder.parent.parent.name
        arm = figure_arm(task.sides)
        index = task.evaluation.index
        trials[index].append(
            task_trials(folder, subject, index, task.name, arm, smk.params.labels[:1])
        )
    semg = (
        pd.read_csv(smk.input.physiology)
        if smk.input.physiology
        else pd.DataFrame(columns=PHYSIOLOGY_COLUMNS)
    )
    tasks = sorted(trials)
    log.info("tasks %s, %d subjects", tasks, len(smk.params.subjects))
    note = source_note([unit for units in trials.values() for unit in units])
    figure = cross_user_figure(dict(trials), semg, tasks=tasks, note=note)
    save_figure(figure, [smk.output.pdf, smk.output.png], smk.params.dpi)


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
