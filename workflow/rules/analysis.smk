# The paper's figures and tables from the study's sessions (exoadapt.analysis.paper_figures,
# exoadapt.analysis.paper_tables): fig. 5 (desired against actual over five trials, five
# tasks), fig. 6 and 8 (t-SNE of the adapted policies across tasks and across subjects),
# fig. 7 (cross-user trajectories and sEMG change), the task-5 metabolic comparison, the
# adaptation curves against the baselines, Table 1 (sEMG reduction) and every number of the
# paper beside this project's. `snakemake paper_figures` builds them; `all` includes them.

TASK_BY_INDEX = {CATALOGUE.tasks[task].evaluation.index: task for task in STUDY.task_ids}
FIGURE_SUBJECT = config["figures"]["trajectory_subject"] or STUDY.subject_ids[0]
if FIGURE_SUBJECT not in STUDY.subject_ids:
    raise WorkflowError(
        f"{_config_sources()}: figures.trajectory_subject: {FIGURE_SUBJECT} is not a subject "
        f"of the study ({', '.join(STUDY.subject_ids)})"
    )
CROSS_USER_TASKS = [TASK_BY_INDEX[i] for i in config["figures"]["cross_user_tasks"] if i in TASK_BY_INDEX]
FIGURE_PARAMS = {"dpi": config["figures"]["dpi"], "seed": config["seed"]}
FIGURE = lambda name, caption: {
    "pdf": f"results/figures/{name}.pdf",
    "png": report(f"results/figures/{name}.png", caption=f"../report/{caption}", category="Paper"),
}
TRIALS_OF = lambda subjects, tasks: [
    f"results/subjects/{subject}/{task}/trials" for subject in subjects for task in tasks
]
SCORED_TRIALS = SESSION_PROTOCOL.assisted_trials
PAPER_OUTPUTS = [
    "results/figures/fig5_cross_task.pdf",
    "results/figures/fig5_cross_task.png",
    "results/tables/table1_semg.csv",
    "results/tables/table1_semg.tex",
    "results/tables/paper_comparison.csv",
]
if CROSS_USER_TASKS:
    PAPER_OUTPUTS += ["results/figures/fig7_cross_user.pdf", "results/figures/fig7_cross_user.png"]
# A t-SNE needs at least 5 policies in at least 2 groups: tasks for fig. 6, subjects per
# task for fig. 8 (one policy per scored trial); a smaller study has neither figure.
if (
    len(STUDY.task_ids) >= 2
    and len(STUDY.subject_ids) >= 2
    and len(STUDY.subject_ids) * SCORED_TRIALS >= 5
):
    PAPER_OUTPUTS += [
        "results/figures/fig6_tsne_tasks.pdf",
        "results/figures/fig6_tsne_tasks.png",
        "results/figures/fig8_tsne_subjects.pdf",
        "results/figures/fig8_tsne_subjects.png",
        "results/tables/tsne_scores.csv",
    ]
# Task 5's metabolic power comes from the twin's muscles (a real study has respirometry).
if any(CATALOGUE.tasks[task].evaluation.index == 5 for _, task in TWIN_UNITS):
    PAPER_OUTPUTS += ["results/figures/metabolic_task5.pdf", "results/figures/metabolic_task5.png"]
if config["train"]["in_all"]:
    PAPER_OUTPUTS += [
        "results/figures/adaptation_curves.pdf",
        "results/figures/adaptation_curves.png",
    ]
if SESSIONS_IN_ALL:
    PAPER_FIGURES += PAPER_OUTPUTS


rule fig_cross_task:
    input:
        trials=TRIALS_OF([FIGURE_SUBJECT], STUDY.task_ids),
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        **FIGURE("fig5_cross_task", "fig5_cross_task.rst"),
    params:
        **FIGURE_PARAMS,
        subject=FIGURE_SUBJECT,
        labels=SCORED_LABELS,
    log:
        "results/logs/analysis/fig_cross_task.log",
    benchmark:
        "results/benchmarks/analysis/fig_cross_task.tsv",
    threads: 1
    script:
        "../scripts/paper_cross_task.py"


rule fig_cross_user:
    input:
        trials=TRIALS_OF(STUDY.subject_ids, CROSS_USER_TASKS),
        physiology=PHYSIOLOGY_TABLE if PHYSIOLOGY_UNITS else [],
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        **FIGURE("fig7_cross_user", "fig7_cross_user.rst"),
    params:
        **FIGURE_PARAMS,
        subjects=STUDY.subject_ids,
        labels=SCORED_LABELS,
    log:
        "results/logs/analysis/fig_cross_user.log",
    benchmark:
        "results/benchmarks/analysis/fig_cross_user.tsv",
    threads: 1
    script:
        "../scripts/paper_cross_user.py"


rule fig_policy_tsne:
    input:
        policies=[
            f"results/subjects/{subject}/{task}/policies"
            for subject in STUDY.subject_ids
            for task in STUDY.task_ids
        ],
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        **{
            f"tasks_{k}": v
            for k, v in FIGURE("fig6_tsne_tasks", "fig6_tsne_tasks.rst").items()
        },
        **{
            f"subjects_{k}": v
            for k, v in FIGURE("fig8_tsne_subjects", "fig8_tsne_subjects.rst").items()
        },
        scores=report(
            "results/tables/tsne_scores.csv", caption="../report/tsne_scores.rst", category="Paper"
        ),
    params:
        **FIGURE_PARAMS,
        units=[[subject, task] for subject in STUDY.subject_ids for task in STUDY.task_ids],
    log:
        "results/logs/analysis/fig_policy_tsne.log",
    benchmark:
        "results/benchmarks/analysis/fig_policy_tsne.tsv",
    threads: 1
    script:
        "../scripts/paper_tsne.py"


rule fig_metabolic:
    input:
        physiology=PHYSIOLOGY_TABLE,
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        **FIGURE("metabolic_task5", "metabolic_task5.rst"),
    params:
        **FIGURE_PARAMS,
    log:
        "results/logs/analysis/fig_metabolic.log",
    benchmark:
        "results/benchmarks/analysis/fig_metabolic.tsv",
    threads: 1
    script:
        "../scripts/paper_metabolic.py"


rule fig_adaptation_curves:
    input:
        errors=EVALUATION_OUTPUTS["table"],
    output:
        **FIGURE("adaptation_curves", "adaptation_curves.rst"),
    params:
        **FIGURE_PARAMS,
        horizon_ms=100,
    log:
        "results/logs/analysis/fig_adaptation_curves.log",
    benchmark:
        "results/benchmarks/analysis/fig_adaptation_curves.tsv",
    threads: 1
    script:
        "../scripts/paper_adaptation_curves.py"


rule paper_tables:
    input:
        study=STUDY_SESSION_OUTPUTS["table"],
        per_task=STUDY_SESSION_OUTPUTS["per_task"],
        physiology=PHYSIOLOGY_TABLE if PHYSIOLOGY_UNITS else [],
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        semg_csv=report(
            "results/tables/table1_semg.csv", caption="../report/table1_semg.rst", category="Paper"
        ),
        semg_tex="results/tables/table1_semg.tex",
        comparison=report(
            "results/tables/paper_comparison.csv",
            caption="../report/paper_comparison.rst",
            category="Paper",
        ),
    log:
        "results/logs/analysis/paper_tables.log",
    benchmark:
        "results/benchmarks/analysis/paper_tables.tsv",
    threads: 1
    script:
        "../scripts/paper_tables.py"
