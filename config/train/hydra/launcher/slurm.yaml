# @package hydra.launcher
# Sweeps on SLURM through Hydra's submitit launcher: each trial one job of a job array.
#   python -m exoadapt.meta.train --multirun sweep=grid hydra/launcher=slurm \
#     hydra.launcher.partition=<p> [hydra.launcher.account=<a>]
# Each trial asks for one GPU, which it uses when it sees one (train.device: auto); on a
# cluster without GPUs, hydra.launcher.gpus_per_node=0.
defaults:
  - submitit_slurm
partition: main
timeout_min: 240
cpus_per_task: 1
mem_gb: 8
gpus_per_node: 1
tasks_per_node: 1
nodes: 1
array_parallelism: 16
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
