"""Rule fig_policy_tsne: the paper's fig. 6 (the right elbow's adapted policies across
tasks) and fig. 8 (per task, across subjects), with their scores."""

from pathlib import Path

import pandas as pd

from exoadapt.analysis.embedding import embed
from exoadapt.analysis.paper_figures import task_colour, tsne_figure, tsne_grid_figure
from exoadapt.analysis.paper_inputs import policy_samples
from exoadapt.analysis.style import save_figure
from exoadapt.catalogue import read_catalogue
from exoadapt.io import atomic_path
from exoadapt.runtime import run_rule

ARM = "right"  # the paper's figures are of the right elbow (every task uses it)
FEATURE = "parameter_change"


def _score(name: str, group: str, embedding) -> dict:
    return {
        "figure": name,
        "group": group,
        "features": FEATURE,
        "samples": len(embedding.labels),
        "groups": len(set(embedding.labels)),
        "perplexity": embedding.perplexity,
        "pca_dimensions": embedding.pca_dimensions,
        "pca_variance_kept": embedding.pca_variance_kept,
        "silhouette": embedding.silhouette,
        "knn_k": embedding.knn_k,
        "knn_accuracy": embedding.knn_accuracy,
        "chance_accuracy": embedding.chance_accuracy,
    }


def main(smk, log):
    catalogue = read_catalogue(smk.input.tasks, smk.input.cohort)
    units = zip(smk.params.units, smk.input.policies, strict=True)
    folders = {(subject, task): Path(folder) for (subject, task), folder in units}
    samples = policy_samples(folders, ARM, FEATURE)
    in_order = sorted(set(samples.tasks), key=lambda task: catalogue.tasks[task].evaluation.index)
    label = {
        task: f"{catalogue.tasks[task].evaluation.index}. {catalogue.tasks[task].name}"
        for task in in_order
    }
    colours = {task: task_colour(catalogue.tasks[task].evaluation.index) for task in in_order}
    seed = smk.params.seed
    across_tasks = embed(samples.features, samples.tasks, seed=seed)
    log.info(
        "across tasks: %d policies, silhouette %.2f, kNN %.2f (chance %.2f)",
        len(samples.tasks),
        across_tasks.silhouette,
        across_tasks.knn_accuracy,
        across_tasks.chance_accuracy,
    )
    figure = tsne_figure(
        across_tasks,
        "Adapted policies across tasks (right elbow)",
        legend_title="task",
        label_names=label,
        colours=colours,
    )
    save_figure(figure, [smk.output.tasks_pdf, smk.output.tasks_png], smk.params.dpi)
    scores = [_score("fig6_tsne_tasks", "all tasks", across_tasks)]
    per_task = {}
    for task in in_order:
        rows = [i for i, t in enumerate(samples.tasks) if t == task]
        subjects = [samples.subjects[i] for i in rows]
        per_task[task] = embed(samples.features[rows], subjects, seed=seed)
        scores.append(_score("fig8_tsne_subjects", task, per_task[task]))
        log.info("%s: kNN across subjects %.2f", task, per_task[task].knn_accuracy)
    figure = tsne_grid_figure(
        per_task, "Adapted policies across subjects, per task (right elbow)", panel_titles=label
    )
    save_figure(figure, [smk.output.subjects_pdf, smk.output.subjects_png], smk.params.dpi)
    with atomic_path(smk.output.scores) as temporary:
        pd.DataFrame(scores).to_csv(temporary, index=False)


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
