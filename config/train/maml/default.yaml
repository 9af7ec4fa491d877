# exoadapt.meta.maml.MAMLConfig: second-order MAML, 5 inner steps.
inner_steps: 5
inner_lr: 0.01
outer_lr: 0.001
first_order: false
learned_inner_lr: false
multi_step_loss: false
multi_step_anneal: 500
adapted: []          # name prefixes adapted in the inner loop; [] = all, [encoder.] = z only
tasks_per_batch: 16
support_windows: 32
query_windows: 32
deploy_steps: 5
max_grad_norm: null
rollout_steps: 1     # losses over R-step rollouts (1: the next angle, the paper's loss)
inner_max_grad_norm: null   # bound each inner step's gradient norm (rollout losses)
