# Motion sources to SMPL-24 keypoints (MotionClip files): the synthetic library, performed by
# every person of the cohort, and the real recordings listed in config motion.real.

rule synthetic_performer:
    input:
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        [
            f"results/motion/{SYNTHETIC_SOURCE}/{{performer}}-{task}-{take:02d}.npz"
            for task in SYNTHETIC.tasks
            for take in range(SYNTHETIC.takes)
        ],
    wildcard_constraints:
        performer="|".join(SYNTHETIC.performers),
    params:
        plan=SYNTHETIC.to_params(),
        seed=config["seed"],
    log:
        "results/logs/motion/synthetic/{performer}.log",
    benchmark:
        "results/benchmarks/motion/synthetic/{performer}.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/synthetic_performer.py"


rule import_motion:
    input:
        lambda wildcards: real_entry(wildcards).inputs,
    output:
        "results/motion/{source}/{clip}.npz",
    wildcard_constraints:
        source="|".join(sorted({s for s, _ in REAL_SOURCES})) or "no-real-source",
        clip="|".join(sorted({c for _, c in REAL_SOURCES})) or "no-real-clip",
    params:
        entry=lambda wildcards: real_entry(wildcards).to_params(),
    log:
        "results/logs/motion/{source}/{clip}.log",
    benchmark:
        "results/benchmarks/motion/{source}/{clip}.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/import_motion.py"


rule motion_index:
    input:
        SYNTHETIC_CLIPS + REAL_CLIPS,
    output:
        report(
            "results/motion/index.csv",
            caption="../report/motion_index.rst",
            category="Motion",
        ),
    log:
        "results/logs/motion/index.log",
    benchmark:
        "results/benchmarks/motion/index.tsv",
    threads: 1
    script:
        "../scripts/motion_index.py"


rule motion_quicklook_synthetic:
    input:
        [
            f"results/motion/{SYNTHETIC_SOURCE}/{name}.npz"
            for name in SYNTHETIC.quicklook_names(STUDY.subject_ids, STUDY.task_ids)
        ],
    output:
        report(
            "results/motion/quicklook_synthetic.png",
            caption="../report/quicklook_synthetic.rst",
            category="Motion",
        ),
    params:
        dpi=config["figures"]["dpi"],
        title="Synthetic motion library (simulated): stick figures (later frames darker)",
    log:
        "results/logs/motion/quicklook_synthetic.log",
    benchmark:
        "results/benchmarks/motion/quicklook_synthetic.tsv",
    threads: 1
    script:
        "../scripts/motion_quicklook.py"


rule motion_quicklook_real:
    input:
        REAL_CLIPS,
    output:
        report(
            "results/motion/quicklook_real.png",
            caption="../report/quicklook_real.rst",
            category="Motion",
        ),
    params:
        dpi=config["figures"]["dpi"],
        title="Real recordings imported to SMPL-24: stick figures (later frames darker)",
    log:
        "results/logs/motion/quicklook_real.log",
    benchmark:
        "results/benchmarks/motion/quicklook_real.tsv",
    threads: 1
    script:
        "../scripts/motion_quicklook.py"
