# @package _global_
# The default run, in `snakemake all`: 300 second-order meta-steps of 16 tasks x
# (32 + 32) windows on one thread, started (by rule meta_train) from the pretrained
# network of experiment pretrain (train.init_model).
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
# tasks). The meta-gradient is clipped to norm 1 (its norm is about 100 and swings from
# batch to batch) at an outer rate of 3e-4. All chosen on the 4 held-out meta-training
# tasks, by their 100 ms rollout error after 5 adaptation steps: one-step losses from
# random weights 1.55 deg; rollout losses from random weights 1.41; the pretrained network
# alone 1.34; from it with the unclipped meta-gradient at 1e-3 1.37, clipped 1.27 to 1.28
# (to 10 at 1e-3 or 3e-4, to 1 at 3e-4). About 2.3 s a meta-step in `all`, 12 minutes for the 300.
maml:
  rollout_steps: 10
  inner_max_grad_norm: 1.0
  outer_lr: 0.0003
  max_grad_norm: 1.0
