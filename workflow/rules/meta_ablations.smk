# The fair test of meta-learning (`snakemake meta_ablations`, not in `all`: hours of job
# time, README "Evaluation"). The study trains each network once, with the config's
# seed; here the meta-learned, the pretrained and the compute-matched networks are trained
# again with each further seed of meta_ablations.training_seeds (seed + 1, ...), scored on
# the same evaluation set with the same adaptation, and compared over seeds and units in
# results/evaluation/fair_comparison.csv (exoadapt.evaluation.seeds) with a wall-time-
# matched baseline of every seed; the study's own networks and evaluation are its first
# seed. Below them, the ablations. Each comparison is also an MLflow run (experiment
# evaluation) with a child per network.

import shlex

from exoadapt.meta.experiments import walltime_matched_overrides

ABLATIONS = config["meta_ablations"]
TRAINING_SEEDS = [config["seed"] + k for k in range(ABLATIONS["training_seeds"])]
EXTRA_SEEDS = TRAINING_SEEDS[1:]
SEED_WILDCARD = {"seed": "|".join(str(seed) for seed in EXTRA_SEEDS) or "(?!)"}
SEED_TRAIN_ROOT = f"{TRAIN_ROOT}/seeds/{{seed}}"
SEED_OUTPUTS = {
    folder: TRAINED_FILES(f"{SEED_TRAIN_ROOT}/{folder}")
    for folder in ("meta_training", "pretraining", "pretraining_matched")
}
SEED_EVALUATION = "results/evaluation/seeds/{seed}/networks.parquet"
FAIR_COMPARISON = "results/evaluation/fair_comparison.csv"
# A training seed's model of a TRAIN_OUTPUTS folder (the study's own for its seed).
SEED_TRAINED = lambda seed, folder: (
    TRAIN_OUTPUTS[folder]["model"]
    if int(seed) == TRAINING_SEEDS[0]
    else SEED_OUTPUTS[folder]["model"].format(seed=seed)
)
SEED_TRAIN_PARAMS = {
    "seed": lambda wildcards: wildcards.seed,
    "device": config["train"]["device"],
    "dataset": lambda wildcards, input: Path(input.manifest).parent.as_posix(),
    "app": TRAIN_APP,
    "checkpoints": f"{TRAIN_ROOT}/checkpoints",
}


rule seed_pretrain:
    input:
        **META_TRAIN_INPUTS,
    output:
        **SEED_OUTPUTS["pretraining"],
    wildcard_constraints:
        **SEED_WILDCARD,
    params:
        **SEED_TRAIN_PARAMS,
        experiment=config["train"]["pretrain_experiment"],
        extra=lambda wildcards: (
            "train.objective=pretrain tracking.experiment=pretraining "
            f"tracking.run_name=pretraining_seed{wildcards.seed}"
        ),
        hydra_dir=f"{SEED_TRAIN_ROOT}/pretraining/hydra",
    log:
        "results/logs/train/seeds/{seed}/pretrain.log",
    benchmark:
        "results/benchmarks/train/seeds/{seed}/pretrain.tsv",
    threads: 1
    shell:
        TRAIN_SHELL


rule seed_meta_train:
    input:
        **META_TRAIN_INPUTS,
        **(
            {"init_model": SEED_OUTPUTS["pretraining"]["model"]}
            if config["train"]["meta_from_pretrained"]
            else {}
        ),
    output:
        **SEED_OUTPUTS["meta_training"],
    wildcard_constraints:
        **SEED_WILDCARD,
    params:
        **SEED_TRAIN_PARAMS,
        experiment=config["train"]["experiment"],
        extra=lambda wildcards, input: (
            f"{META_INIT_OVERRIDE(wildcards, input)} "
            f"tracking.run_name=meta_training_seed{wildcards.seed}"
        ),
        hydra_dir=f"{SEED_TRAIN_ROOT}/meta_training/hydra",
    log:
        "results/logs/train/seeds/{seed}/meta_train.log",
    benchmark:
        "results/benchmarks/train/seeds/{seed}/meta_train.tsv",
    threads: 1
    shell:
        TRAIN_SHELL


rule seed_pretrain_matched:
    input:
        **META_TRAIN_INPUTS,
        init_model=SEED_OUTPUTS["pretraining"]["model"],
    output:
        **SEED_OUTPUTS["pretraining_matched"],
    wildcard_constraints:
        **SEED_WILDCARD,
    params:
        **SEED_TRAIN_PARAMS,
        experiment=config["train"]["pretrain_experiment"],
        extra=lambda wildcards, input: MATCHED_EXTRA(
            input.init_model, f"pretraining_matched_seed{wildcards.seed}"
        ),
        hydra_dir=f"{SEED_TRAIN_ROOT}/pretraining_matched/hydra",
    log:
        "results/logs/train/seeds/{seed}/pretrain_matched.log",
    benchmark:
        "results/benchmarks/train/seeds/{seed}/pretrain_matched.tsv",
    threads: 1
    shell:
        TRAIN_SHELL


rule seed_evaluate:
    input:
        **EVALUATION_DATA,
        meta_model=SEED_OUTPUTS["meta_training"]["model"],
        pretrain_model=SEED_OUTPUTS["pretraining"]["model"],
        matched_model=SEED_OUTPUTS["pretraining_matched"]["model"],
    output:
        SEED_EVALUATION,
    wildcard_constraints:
        **SEED_WILDCARD,
    params:
        settings=config["evaluation"],
        seed=config["seed"],
    log:
        "results/logs/evaluation/seeds/{seed}.log",
    benchmark:
        "results/benchmarks/evaluation/seeds/{seed}.tsv",
    threads: 1
    script:
        "../scripts/network_evaluate.py"


# The wall-time-matched baseline, beside the compute-matched one: pretraining continued
# from each training seed's pretrained network for the ordinary steps that take as long as
# meta-training's meta-steps (meta_ablations.walltime_step_cost_ratio times as many, the
# ratio measured by `make bench`), validated as often in all; scored alone per seed.
WALLTIME_WILDCARD = {"seed": "|".join(str(seed) for seed in TRAINING_SEEDS)}
WALLTIME_ROOT = f"{TRAIN_ROOT}/walltime/{{seed}}"
WALLTIME_OUTPUTS = TRAINED_FILES(WALLTIME_ROOT)
WALLTIME_EVALUATION = "results/evaluation/walltime/{seed}.parquet"


rule walltime_pretrain:
    input:
        **META_TRAIN_INPUTS,
        init_model=lambda wildcards: SEED_TRAINED(wildcards.seed, "pretraining"),
    output:
        **WALLTIME_OUTPUTS,
    wildcard_constraints:
        **WALLTIME_WILDCARD,
    params:
        **SEED_TRAIN_PARAMS,
        experiment=config["train"]["pretrain_experiment"],
        extra=lambda wildcards, input: " ".join(
            [
                *walltime_matched_overrides(
                    config["train"]["experiment"],
                    input.init_model,
                    ABLATIONS["walltime_step_cost_ratio"],
                ),
                "tracking.experiment=pretraining",
                f"tracking.run_name=pretraining_walltime_seed{wildcards.seed}",
            ]
        ),
        hydra_dir=f"{WALLTIME_ROOT}/hydra",
    log:
        "results/logs/train/walltime/{seed}.log",
    benchmark:
        "results/benchmarks/train/walltime/{seed}.tsv",
    threads: 1
    shell:
        TRAIN_SHELL


rule walltime_evaluate:
    input:
        **EVALUATION_DATA,
        walltime_model=WALLTIME_OUTPUTS["model"],
    output:
        WALLTIME_EVALUATION,
    wildcard_constraints:
        **WALLTIME_WILDCARD,
    params:
        settings=config["evaluation"],
        seed=config["seed"],
    log:
        "results/logs/evaluation/walltime/{seed}.log",
    benchmark:
        "results/benchmarks/evaluation/walltime/{seed}.tsv",
    threads: 1
    script:
        "../scripts/network_evaluate.py"


rule fair_comparison:
    input:
        study=EVALUATION_OUTPUTS["per_trajectory"],
        seeds=[SEED_EVALUATION.format(seed=seed) for seed in EXTRA_SEEDS],
        walltime=[WALLTIME_EVALUATION.format(seed=seed) for seed in TRAINING_SEEDS],
        store=MLFLOW_READY,
    output:
        FAIR_COMPARISON,
    params:
        study_seed=TRAINING_SEEDS[0],
        extra_seeds=EXTRA_SEEDS,
        training_seeds=TRAINING_SEEDS,
        confidence=config["evaluation"]["confidence"],
        samples=ABLATIONS["bootstrap_samples"],
        seed=config["seed"],
    log:
        "results/logs/evaluation/fair_comparison.log",
    benchmark:
        "results/benchmarks/evaluation/fair_comparison.tsv",
    threads: 1
    script:
        "../scripts/fair_comparison.py"


# The ablations (meta_ablations.ablations): the meta-learned network trained with each
# entry's overrides of the meta-training experiment, once per training seed, and scored
# the same way; one that changes the network (a model.* override) is meta-trained from
# its own pretraining with the same overrides, the others from that seed's pretrained
# network, as the study's is. results/evaluation/ablations.csv compares each with the
# default network of the same seed.
ABLATION_OVERRIDES = ABLATIONS["ablations"]
OWN_PRETRAINING = [
    name
    for name, overrides in ABLATION_OVERRIDES.items()
    if any(o.startswith("model.") for o in overrides)
]
ABLATION_WILDCARDS = {
    "ablation": "|".join(ABLATION_OVERRIDES) or "(?!)",
    "seed": "|".join(str(seed) for seed in TRAINING_SEEDS),
}
ABLATION_ROOT = f"{TRAIN_ROOT}/ablations/{{ablation}}/{{seed}}"
ABLATION_OUTPUTS = {
    folder: TRAINED_FILES(f"{ABLATION_ROOT}/{folder}")
    for folder in ("meta_training", "pretraining")
}
ABLATION_EVALUATION = "results/evaluation/ablations/{ablation}/{seed}.parquet"
ABLATION_TABLE_FILE = "results/evaluation/ablations.csv"
META_ABLATIONS_FIGURE = {
    "pdf": "results/figures/meta_ablations.pdf",
    "png": "results/figures/meta_ablations.png",
}
QUOTED_OVERRIDES = lambda name: " ".join(shlex.quote(o) for o in ABLATION_OVERRIDES[name])


# An ablation's starting weights; the table holding a seed's default networks' rows.
ABLATION_START = lambda wildcards: (
    {}
    if not config["train"]["meta_from_pretrained"]
    else {
        "init_model": (
            ABLATION_OUTPUTS["pretraining"]["model"].format(**wildcards)
            if wildcards.ablation in OWN_PRETRAINING
            else SEED_TRAINED(wildcards.seed, "pretraining")
        )
    }
)
DEFAULT_EVALUATION = lambda seed: (
    EVALUATION_OUTPUTS["per_trajectory"]
    if int(seed) == TRAINING_SEEDS[0]
    else SEED_EVALUATION.format(seed=seed)
)


rule ablation_pretrain:
    input:
        **META_TRAIN_INPUTS,
    output:
        **ABLATION_OUTPUTS["pretraining"],
    wildcard_constraints:
        ablation="|".join(OWN_PRETRAINING) or "(?!)",
        seed=ABLATION_WILDCARDS["seed"],
    params:
        **SEED_TRAIN_PARAMS,
        experiment=config["train"]["pretrain_experiment"],
        extra=lambda wildcards: (
            f"{QUOTED_OVERRIDES(wildcards.ablation)} train.objective=pretrain "
            "tracking.experiment=pretraining "
            f"tracking.run_name=pretraining_{wildcards.ablation}_seed{wildcards.seed}"
        ),
        hydra_dir=f"{ABLATION_ROOT}/pretraining/hydra",
    log:
        "results/logs/train/ablations/{ablation}/{seed}/pretrain.log",
    benchmark:
        "results/benchmarks/train/ablations/{ablation}/{seed}/pretrain.tsv",
    threads: 1
    shell:
        TRAIN_SHELL


rule ablation_meta_train:
    input:
        unpack(ABLATION_START),
        **META_TRAIN_INPUTS,
    output:
        **ABLATION_OUTPUTS["meta_training"],
    wildcard_constraints:
        **ABLATION_WILDCARDS,
    params:
        **SEED_TRAIN_PARAMS,
        experiment=config["train"]["experiment"],
        extra=lambda wildcards, input: (
            f"{QUOTED_OVERRIDES(wildcards.ablation)} {META_INIT_OVERRIDE(wildcards, input)} "
            f"tracking.run_name=meta_training_{wildcards.ablation}_seed{wildcards.seed}"
        ),
        hydra_dir=f"{ABLATION_ROOT}/meta_training/hydra",
    log:
        "results/logs/train/ablations/{ablation}/{seed}/meta_train.log",
    benchmark:
        "results/benchmarks/train/ablations/{ablation}/{seed}/meta_train.tsv",
    threads: 1
    shell:
        TRAIN_SHELL


rule ablation_evaluate:
    input:
        **EVALUATION_DATA,
        meta_model=ABLATION_OUTPUTS["meta_training"]["model"],
    output:
        ABLATION_EVALUATION,
    wildcard_constraints:
        **ABLATION_WILDCARDS,
    params:
        settings=config["evaluation"],
        seed=config["seed"],
    log:
        "results/logs/evaluation/ablations/{ablation}/{seed}.log",
    benchmark:
        "results/benchmarks/evaluation/ablations/{ablation}/{seed}.tsv",
    threads: 1
    script:
        "../scripts/network_evaluate.py"


rule ablations:
    input:
        default=[DEFAULT_EVALUATION(seed) for seed in TRAINING_SEEDS],
        ablated=[
            ABLATION_EVALUATION.format(ablation=name, seed=seed)
            for name in ABLATION_OVERRIDES
            for seed in TRAINING_SEEDS
        ],
        store=MLFLOW_READY,
    output:
        ABLATION_TABLE_FILE,
    params:
        seeds=TRAINING_SEEDS,
        ablations=ABLATION_OVERRIDES,
        confidence=config["evaluation"]["confidence"],
        samples=ABLATIONS["bootstrap_samples"],
        seed=config["seed"],
    log:
        "results/logs/evaluation/ablations.log",
    benchmark:
        "results/benchmarks/evaluation/ablations.tsv",
    threads: 1
    script:
        "../scripts/ablations.py"


rule fig_meta_ablations:
    input:
        fair=FAIR_COMPARISON,
        ablations=ABLATION_TABLE_FILE,
    output:
        **META_ABLATIONS_FIGURE,
    params:
        settings=config["evaluation"],
        dpi=config["figures"]["dpi"],
    log:
        "results/logs/evaluation/fig_meta_ablations.log",
    benchmark:
        "results/benchmarks/evaluation/fig_meta_ablations.tsv",
    threads: 1
    script:
        "../scripts/fig_meta_ablations.py"


rule meta_ablations:
    input:
        FAIR_COMPARISON,
        ABLATION_TABLE_FILE,
        *META_ABLATIONS_FIGURE.values(),
