"""Rule fig_cross_task: the paper's fig. 5, desired against actual over the scored trials
of one subject's right arm (or the arm it used) on each task."""

from pathlib import Path

from exoadapt.analysis.paper_figures import cross_task_figure
from exoadapt.analysis.paper_inputs import figure_arm, source_note, task_trials
from exoadapt.analysis.style import save_figure
from exoadapt.catalogue import read_catalogue
from exoadapt.runtime import run_rule


def main(smk, log):
    catalogue = read_catalogue(smk.input.tasks, smk.input.cohort)
    trials = {}
    for folder in map(Path, smk.input.trials):
        task = catalogue.tasks[folder.parent.name]
        arm = figure_arm(task.sides)
        index = task.evaluation.index
        trials[index] = task_trials(
            folder, smk.params.subject, index, task.name, arm, smk.params.labels
        )
        log.info("task %d %s: RMS %.4f rad", index, task.id, trials[index].mean_rms_error_rad)
    figure = cross_task_figure(trials, note=source_note(list(trials.values())))
    save_figure(figure, [smk.output.pdf, smk.output.png], smk.params.dpi)


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
