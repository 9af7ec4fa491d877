# The workflow on a SLURM cluster (snakemake-executor-plugin-slurm):
#
#   snakemake --profile profiles/slurm all
#
# Each job becomes one sbatch job; this process stays on the login node and watches them.
# Set your cluster's partition and account (README, "On a SLURM cluster"): on the command
# line, --default-resources slurm_partition=<p> slurm_account=<a>, or edit below. Without
# accounting (sacct), add --slurm-status-command squeue; without accounts, --slurm-no-account.
executor: slurm
jobs: 50                    # at most this many jobs queued or running at once
latency-wait: 60            # a shared file system may show a job's outputs late
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
rerun-triggers: [mtime, params, input, code]
resources:
  - can_bus=1               # hardware rules share one CAN bus (a rig is one machine)
default-resources:
  slurm_partition: main
  runtime: 30               # minutes
  mem_mb: 2000
  cpus_per_task: 1
# Per rule (measured on the default study, with headroom): the longest and largest jobs.
# The training rules ask for one GPU (the plugin's `gpu` resource, sbatch --gpus), which
# they use when the job has it (train.device: auto). On a cluster without GPUs, drop
# `gpu: 1` below (README, "On a SLURM cluster"); a GPU partition goes in slurm_partition.
set-resources:
  retarget_performer: { runtime: 60, mem_mb: 3000 }
  dataset: { runtime: 30, mem_mb: 6000 }
  video_landmarks: { runtime: 30, mem_mb: 4000 }
  pretrain: { runtime: 120, mem_mb: 6000, gpu: 1 }
  pretrain_matched: { runtime: 120, mem_mb: 6000, gpu: 1 }
  meta_train: { runtime: 240, mem_mb: 8000, gpu: 1 }
  sweep: { runtime: 720, mem_mb: 8000, gpu: 1 }
  evaluate: { runtime: 120, mem_mb: 8000 }
  subject_trials: { runtime: 45, mem_mb: 3000 }
  subject_physiology: { runtime: 30, mem_mb: 3000 }
