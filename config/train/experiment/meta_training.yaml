# @package _global_
# The default run, in `snakemake all`: 300 second-order meta-steps of 16 tasks x
# (32 + 32) windows on one thread.
train:
  seed: 20250
  steps: 300
  log_every: 10
  checkpoint_every: 50
  threads: 1
tracking:
  experiment: meta_training
  run_name: meta_training
# Every loss over 10-step (100 ms) rollouts, the horizon the evaluation's headline scores,
# with each inner step's gradient bounded (rollout losses differ a hundredfold between
# tasks). Chosen on the held-out meta-training tasks: their 100 ms rollout error after 5
# steps fell from 1.55 deg (one-step losses) to 1.39 deg. It costs about 1.4 s a meta-step
# (0.15 s one-step), about 7 minutes for the 300.
maml:
  rollout_steps: 10
  inner_max_grad_norm: 1.0
