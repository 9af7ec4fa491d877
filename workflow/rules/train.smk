import sys

from exoadapt.meta.experiments import compute_matched_overrides, experiment_steps

# Training infrastructure. The MLflow store is initialised by exactly one job; training
# rules take its sentinel as input (never the database file).


rule mlflow_init:
    output:
        MLFLOW_READY,
    params:
        store=config["mlflow"]["store"],
        artifacts=config["mlflow"]["artifacts"],
        experiments=config["mlflow"]["experiments"],
    log:
        "results/logs/train/mlflow_init.log",
    benchmark:
        "results/benchmarks/train/mlflow_init.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/mlflow_init.py"


# Meta-training through the Hydra app: every output path, the seed, the threads and the
# torch device are passed as overrides, so what Snakemake declares is what the app writes.
# The checkpoint folder is keyed by the config hash: a killed job resumes where its
# checkpoint left off.
TRAIN_ROOT = "results/train"
# The four files a training run writes into its folder.
TRAINED_FILES = lambda folder: {
    name: f"{folder}/{name}.{suffix}"
    for name, suffix in (
        ("model", "pt"),
        ("metrics", "json"),
        ("loss_curve", "png"),
        ("config", "yaml"),
    )
}
TRAIN_OUTPUTS = {
    folder: TRAINED_FILES(f"{TRAIN_ROOT}/{folder}")
    for folder in ("meta_training", "pretraining", "pretraining_matched")
}
META_TRAIN_OUTPUTS = TRAIN_OUTPUTS["meta_training"]
PRETRAIN_OUTPUTS = TRAIN_OUTPUTS["pretraining"]
MATCHED_OUTPUTS = TRAIN_OUTPUTS["pretraining_matched"]
META_TRAIN_INPUTS = {
    "manifest": f"{DATASET_ROOT}/manifest.json",
    "shards": [
        shard_path(DATASET_ROOT, partition, task).as_posix()
        for partition, task in DATASET_SHARDS
        if partition == "meta_train"
    ],
    "store": MLFLOW_READY,
    # The Hydra config tree: an edit there (a network option, a rate) retrains; where the
    # trials run (config/train/hydra/, the launchers) does not.
    "train_config": sorted(
        input_path(path.relative_to(REPO), REPO).as_posix()
        for path in (REPO / "config" / "train").rglob("*.yaml")
        if "hydra" not in path.relative_to(REPO / "config" / "train").parts
    ),
}
# Meta-training (and the sweep's trials) start from the pretrained network when
# train.meta_from_pretrained: rule pretrain's model is then their input.
META_INIT_INPUTS = (
    {"init_model": PRETRAIN_OUTPUTS["model"]} if config["train"]["meta_from_pretrained"] else {}
)

META_INIT_OVERRIDE = lambda wildcards, input: (
    f"train.init_model={input.init_model}" if "init_model" in input.keys() else ""
)


TRAIN_APP = f"{sys.executable} -m exoadapt.meta.train"
TRAIN_SHELL = (
    "{params.app} experiment={params.experiment} {params.extra} train.seed={params.seed} "
    "train.threads={threads} train.device={params.device} data.dataset_dir={params.dataset} "
    "tracking.store_ready={input.store} hydra.run.dir={params.hydra_dir} "
    "output.model_path={output.model} output.metrics_path={output.metrics} "
    "output.loss_curve_path={output.loss_curve} output.config_path={output.config} "
    "output.checkpoint_dir={params.checkpoints} > {log} 2>&1"
)


rule meta_train:
    input:
        **META_TRAIN_INPUTS,
        **META_INIT_INPUTS,
    output:
        **META_TRAIN_OUTPUTS,
    params:
        seed=config["seed"],
        device=config["train"]["device"],
        experiment=config["train"]["experiment"],
        extra=META_INIT_OVERRIDE,
        dataset=lambda wildcards, input: Path(input.manifest).parent.as_posix(),
        app=TRAIN_APP,
        hydra_dir=f"{TRAIN_ROOT}/meta_training/hydra",
        checkpoints=f"{TRAIN_ROOT}/checkpoints",
    log:
        "results/logs/train/meta_train.log",
    benchmark:
        "results/benchmarks/train/meta_train.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    shell:
        TRAIN_SHELL


# The fine-tuning baseline, and meta_train's starting point: the same network trained on
# the same batches as meta_train, ordinary training with no inner loop
# (train.objective=pretrain, experiment train.pretrain_experiment); MLflow experiment
# pretraining.
rule pretrain:
    input:
        **META_TRAIN_INPUTS,
    output:
        **PRETRAIN_OUTPUTS,
    params:
        seed=config["seed"],
        device=config["train"]["device"],
        experiment=config["train"]["pretrain_experiment"],
        extra="train.objective=pretrain tracking.experiment=pretraining "
        "tracking.run_name=pretraining",
        dataset=lambda wildcards, input: Path(input.manifest).parent.as_posix(),
        app=TRAIN_APP,
        hydra_dir=f"{TRAIN_ROOT}/pretraining/hydra",
        checkpoints=f"{TRAIN_ROOT}/checkpoints",
    log:
        "results/logs/train/pretrain.log",
    benchmark:
        "results/benchmarks/train/pretrain.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    shell:
        TRAIN_SHELL


# The compute-matched baseline: pretraining continued from rule pretrain's weights for as
# many further steps as meta-training takes (its experiment's train.steps), on the same
# batches (the same seed), so that meta_train and this differ in the objective alone, not
# in how long each trained; scored beside pretrain + fine-tune with the same adaptation.
try:
    experiment_steps(config["train"]["experiment"])
except ValueError as failure:
    raise WorkflowError(f"{_config_sources()}: train.experiment: {failure}") from None
MATCHED_EXTRA = lambda init_model, run_name: " ".join(
    [
        *compute_matched_overrides(config["train"]["experiment"], init_model),
        "tracking.experiment=pretraining",
        f"tracking.run_name={run_name}",
    ]
)


rule pretrain_matched:
    input:
        **META_TRAIN_INPUTS,
        init_model=PRETRAIN_OUTPUTS["model"],
    output:
        **MATCHED_OUTPUTS,
    params:
        seed=config["seed"],
        device=config["train"]["device"],
        experiment=config["train"]["pretrain_experiment"],
        extra=lambda wildcards, input: MATCHED_EXTRA(input.init_model, "pretraining_matched"),
        dataset=lambda wildcards, input: Path(input.manifest).parent.as_posix(),
        app=TRAIN_APP,
        hydra_dir=f"{TRAIN_ROOT}/pretraining_matched/hydra",
        checkpoints=f"{TRAIN_ROOT}/checkpoints",
    log:
        "results/logs/train/pretrain_matched.log",
    benchmark:
        "results/benchmarks/train/pretrain_matched.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    shell:
        TRAIN_SHELL


# A grid sweep over the inner and outer rates (config/train/sweep/grid.yaml): one MLflow
# parent run in experiment sweeps, a child per trial. Trials run one after another, or with
# train.sweep_launcher: slurm each as a SLURM job (Hydra's submitit launcher). Not in `all`
# (4 trials of the default experiment, about half an hour): `snakemake sweep`.
if config["train"]["sweep_launcher"] == "slurm":

    # It only submits the trials and waits for them: no cluster job (and GPU) of its own.
    localrules:
        sweep,


rule sweep:
    input:
        **META_TRAIN_INPUTS,
        **META_INIT_INPUTS,
    output:
        model=f"{TRAIN_ROOT}/sweeps/best_model.pt",
        summary=f"{TRAIN_ROOT}/sweeps/best.json",
    params:
        seed=config["seed"],
        device=config["train"]["device"],
        experiment=config["train"]["experiment"],
        extra=META_INIT_OVERRIDE,
        dataset=lambda wildcards, input: Path(input.manifest).parent.as_posix(),
        app=TRAIN_APP,
        trials=f"{TRAIN_ROOT}/sweeps/trials",
        checkpoints=f"{TRAIN_ROOT}/checkpoints",
        launcher="hydra/launcher=slurm" if config["train"]["sweep_launcher"] == "slurm" else "",
    log:
        "results/logs/train/sweep.log",
    benchmark:
        "results/benchmarks/train/sweep.tsv",
    threads: 1
    shell:
        "{params.app} --multirun experiment={params.experiment} sweep=grid {params.launcher} "
        "{params.extra} "
        "train.seed={params.seed} train.threads={threads} train.device={params.device} "
        "data.dataset_dir={params.dataset} "
        "tracking.store_ready={input.store} hydra.sweep.dir={params.trials} "
        "output.checkpoint_dir={params.checkpoints} "
        "sweep_output.model_path={output.model} sweep_output.summary_path={output.summary} "
        "> {log} 2>&1"


# Evaluation: the meta-learned and the pretrained networks against the baselines on the
# evaluation partition (exoadapt.evaluation); logged to MLflow experiment evaluation.
# The real recordings and videos without a task (a clip with one is in the dataset already),
# scored as the protocol on real human motion (evaluation.real_recordings).
EVALUATION_REAL_CLIPS = [
    entry.output
    for entry in REAL_RECORDINGS.values()
    if entry.task is None and config["evaluation"].get("real_recordings", True)
]
EVALUATION_OUTPUTS = {
    "per_trajectory": "results/evaluation/per_trajectory.csv",
    "table": "results/evaluation/errors.csv",
    "summary": "results/evaluation/summary.json",
    "figure": "results/figures/evaluation.png",
}
EVALUATION_BASELINES = "results/evaluation/baselines.parquet"
EVALUATION_DATA = {
    "manifest": f"{DATASET_ROOT}/manifest.json",
    "shards": [
        shard_path(DATASET_ROOT, partition, task).as_posix()
        for partition, task in DATASET_SHARDS
        if partition == "evaluation"
    ],
    # The real recordings and videos, scored as protocol real_recording.
    "real_motion": EVALUATION_REAL_CLIPS,
    "real_tables": [
        path.replace("results/motion/", "results/retarget/", 1).replace(".npz", ".parquet")
        for path in EVALUATION_REAL_CLIPS
    ],
}


# Every method but the meta-learned network needs only the pretrained ones: scored while
# meta-training runs, on the core it leaves idle. Rule evaluate joins them (the same
# numbers as scoring all in one job).
rule evaluate_baselines:
    input:
        **EVALUATION_DATA,
        pretrain_model=PRETRAIN_OUTPUTS["model"],
        matched_model=MATCHED_OUTPUTS["model"],
    output:
        EVALUATION_BASELINES,
    params:
        settings=config["evaluation"],
        seed=config["seed"],
    log:
        "results/logs/train/evaluate_baselines.log",
    benchmark:
        "results/benchmarks/train/evaluate_baselines.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/evaluate_baselines.py"


rule evaluate:
    input:
        **EVALUATION_DATA,
        baselines=EVALUATION_BASELINES,
        meta_model=META_TRAIN_OUTPUTS["model"],
        pretrain_model=PRETRAIN_OUTPUTS["model"],
        matched_model=MATCHED_OUTPUTS["model"],
        store=MLFLOW_READY,
    output:
        **EVALUATION_OUTPUTS,
    params:
        settings=config["evaluation"],
        seed=config["seed"],
        dpi=config["figures"]["dpi"],
    log:
        "results/logs/train/evaluate.log",
    benchmark:
        "results/benchmarks/train/evaluate.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/evaluate.py"
