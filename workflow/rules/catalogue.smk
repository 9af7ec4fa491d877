# The task catalogue and the cohort as the paper's tables and a figure, and each evaluation
# subject's body profile (segment parameters, elbow gravity model per task and arm).


rule task_table:
    input:
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        csv=report(
            "results/tables/task_catalogue.csv",
            caption="../report/task_catalogue.rst",
            category="Catalogue",
        ),
        tex="results/tables/task_catalogue.tex",
    log:
        "results/logs/catalogue/task_table.log",
    benchmark:
        "results/benchmarks/catalogue/task_table.tsv",
    threads: 1
    script:
        "../scripts/task_table.py"


rule cohort_summary:
    input:
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        csv="results/tables/cohort.csv",
        tex="results/tables/cohort.tex",
        pdf="results/figures/cohort.pdf",
        png=report(
            "results/figures/cohort.png",
            caption="../report/cohort.rst",
            category="Catalogue",
        ),
    params:
        dpi=config["figures"]["dpi"],
    log:
        "results/logs/catalogue/cohort_summary.log",
    benchmark:
        "results/benchmarks/catalogue/cohort_summary.tsv",
    threads: 1
    script:
        "../scripts/cohort_summary.py"


rule subject_profile:
    input:
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        "results/subjects/{subject}/profile.json",
    wildcard_constraints:
        subject="|".join(STUDY.subject_ids),
    params:
        tasks=list(STUDY.task_ids),
    log:
        "results/logs/subjects/{subject}/profile.log",
    benchmark:
        "results/benchmarks/subjects/{subject}/profile.tsv",
    threads: 1
    script:
        "../scripts/subject_profile.py"
