# exoadapt workflow configuration: the embedded default, a simulated study (digital twin).
# Validated against workflow/schemas/config.schema.yaml; omitted keys take its defaults.
# Override a value with `snakemake --config seed=7` or a file with `--configfile my.yaml`.

# One seed drives every random draw; reruns with the same seed give identical outputs.
seed: 20250

catalogue:
  tasks: config/tasks.yaml      # the 42 tasks
  cohort: config/subjects.tsv   # evaluation subjects S01..S05 and training performers
  twin: config/twin.yaml        # the digital twin: every parameter with its range and source

# Which evaluation subjects and tasks the study runs: 'all' or a list of ids.
study:
  subjects: all
  tasks: all

motion:
  # The synthetic library (simulated): every person of the cohort performs every task.
  synthetic:
    performers: all
    tasks: all
    takes: 1               # clips per person and task
    fps: 30
    measurement_noise: true
  # Real recordings shipped under resources/ (CMU mocap; the pyomeca box lift).
  real:
    - { source: cmu_bvh, clip: cmu131_01_walk, format: bvh, path: resources/cmu_bvh_131/131_01.bvh, performer: cmu131 }
    - { source: cmu_bvh, clip: cmu131_03_hop, format: bvh, path: resources/cmu_bvh_131/131_03.bvh, performer: cmu131 }
    - { source: cmu_asfamc, clip: backflip, format: asf_amc, path: resources/cmu_asfamc_gsimchoni/backflip.amc, skeleton: resources/cmu_asfamc_gsimchoni/backflip.asf, performer: cmu_backflip }
    - { source: cmu_asfamc, clip: charleston1, format: asf_amc, path: resources/cmu_asfamc_gsimchoni/charleston1.amc, skeleton: resources/cmu_asfamc_gsimchoni/charleston.asf, performer: cmu_charleston }
    - { source: cmu_asfamc, clip: charleston2, format: asf_amc, path: resources/cmu_asfamc_gsimchoni/charleston2.amc, skeleton: resources/cmu_asfamc_gsimchoni/charleston.asf, performer: cmu_charleston }
    - { source: cmu_asfamc, clip: lambada, format: asf_amc, path: resources/cmu_asfamc_gsimchoni/lambada.amc, skeleton: resources/cmu_asfamc_gsimchoni/lambada.asf, performer: cmu_lambada }
    - { source: cmu_asfamc, clip: pirouette, format: asf_amc, path: resources/cmu_asfamc_gsimchoni/pirouette.amc, skeleton: resources/cmu_asfamc_gsimchoni/pirouette.asf, performer: cmu_pirouette }
    - { source: pyomeca_c3d, clip: boxlift, format: c3d, path: resources/emg_mocap_pyomeca_boxlift/markers_analogs.c3d, performer: pyomeca_boxlift }

# Videos to SMPL-24 keypoints (MediaPipe BlazePose, run in .venv-pose).
video:
  settings: { max_gap_s: 0.25, smoothing: savgol, window_s: 0.23, polyorder: 2 }
  clips:
    # Sports2D demo: a man does jumping jacks on a box (frames 0-84), turns and flips off it;
    # a walker crosses the lower part of the picture from about 1.3 s. Follow the man: the
    # largest person whose box centre stays in the upper middle of the picture.
    - { clip: sports2d_demo, path: resources/video_sports2d/demo.mp4, performer: sports2d_jumper, follow: { rule: largest, region: [0.1, 0.0, 0.7, 0.55] } }
  # Synchronised calibrated views, triangulated (target `multiview`, in `all`): source
  # `multiview`, retargeted and in the study's real recordings as every video is.
  # Pose2Sim's multi-person demo: four views of a man balancing on a force platform and a
  # woman standing beside it, by the lab's origin. Follow the man: the person nearest the
  # platform's middle, 1 m along -x from the origin (where his hips are, median -1.06,
  # -0.10, 0.89 m; hers 0.16, -0.42, 0.67 m).
  multiview:
    - clip: pose2sim_balance
      videos: [resources/video_pose2sim_multiperson/videos/cam01.mp4, resources/video_pose2sim_multiperson/videos/cam02.mp4, resources/video_pose2sim_multiperson/videos/cam03.mp4, resources/video_pose2sim_multiperson/videos/cam04.mp4]
      calibration: resources/video_pose2sim_multiperson/calibration/Calib.qca.txt
      cameras: [cam01, cam02, cam03, cam04]
      performer: pose2sim_man
      follow: { rule: central, point: [-1.0, 0.0, 0.9] }

# Retargeting onto each performer's MuJoCo model, then elbow angle and velocity.
retarget:
  rate_hz: 100
  # Jitter filter per motion source: the longest Savitzky-Golay window (s); the window is
  # chosen per joint from the data (Stein's unbiased risk estimate); 0 = off.
  keypoint_window_s: { synthetic: 1.0, default: 0.0 }
  # Clips to render beside their keypoints, with the elbow angle against ground truth
  # (results/retarget/quicklook/{source}/{clip}.gif and _elbow.png); each must be a motion
  # clip of the study.
  quicklook:
    - { source: synthetic, clip: S01-dumbbell_lift-00 }
    - { source: cmu_asfamc, clip: charleston1 }
    - { source: video, clip: sports2d_demo }

# The dataset: per arm and clip an elbow trajectory at retarget.rate_hz, split per task into
# support and query (results/dataset/; the rules are in the manifest). Counts in samples.
dataset:
  window: 20                    # (q, dq) samples the network reads: 200 ms at 100 Hz
  horizon: 1                    # q is predicted this many samples after the window
  min_samples: 100              # shorter trajectories are dropped (1 s at 100 Hz)
  max_velocity_rad_s: 20.0      # faster |dq| is a retargeting artefact: dropped
  support_fraction: 0.5         # split in time: this share of the samples is the support
  support_performer_share: 0.5  # split by performer: this share of them is the support

mlflow:
  store: results/mlflow/mlflow.db
  artifacts: results/mlflow/artifacts
  experiments: [meta_training, sweeps, pretraining, evaluation]

# Meta-training (the Hydra app python -m exoadapt.meta.train; its config is config/train/).
# Rule pretrain, the fine-tuning baseline (in `all`, about 2 minutes: 300 steps of ordinary
# training on 100 ms rollouts), then rule meta_train from its weights (in `all`, about 12
# minutes on one thread: 300 meta-steps) and rule pretrain_matched, the compute-matched
# baseline (pretraining continued for as many steps as meta-training takes), all with
# in_all; rule sweep, a grid over the MAML rates, is its own target: `snakemake sweep`.
train:
  in_all: true
  experiment: meta_training       # rule meta_train's and the sweep's (config/train/experiment/)
  pretrain_experiment: pretrain   # rule pretrain's
  meta_from_pretrained: true      # meta-training starts from the pretrained weights
  device: auto                    # training's torch device: auto (a GPU if there is one),
                                  # cpu, cuda or cuda:N
  sweep_launcher: basic           # rule sweep's trials: basic (one after another, here) or
                                  # slurm (each a SLURM job: config/train/hydra/launcher/slurm.yaml)

# Evaluation (rule evaluate, in `all` with train.in_all): the meta-learned network and its
# baselines (pretrain + fine-tune, the same compute-matched, from scratch on the demo, ProMP
# conditioning, zero-order hold, constant velocity) on the evaluation partition's three protocols and, with
# real_recordings, on the real recordings and videos above (protocol real_recording: real
# human motion no network has seen, the first half of each the demonstration); errors after
# 0 .. max_steps adaptation steps at each horizon, means over units with CIs
# (results/evaluation/, results/figures/evaluation.png, MLflow experiment evaluation).
evaluation:
  horizons_ms: [10, 50, 100, 200]
  max_steps: 10
  support_windows: 128
  query_starts: 64
  confidence: 0.95
  scratch_steps: 300
  headline_protocol: unseen_task_unseen_user
  headline_steps: 5
  headline_horizon_ms: 100
  real_recordings: true

# The fair test of meta-learning (`snakemake meta_ablations`, not in `all`): the three
# trained networks (meta-learned, pretrained, compute-matched) trained again with each
# further training seed (seed + 1, ...; the study's own networks are the first) and
# compared over seeds and units, with a wall-time-matched baseline for every seed
# (results/evaluation/fair_comparison.csv; the interval a bootstrap of seeds and units
# both, exoadapt.evaluation.seeds).
meta_ablations:
  training_seeds: 3
  bootstrap_samples: 10000
  # The wall-time-matched baseline (beside the compute-matched one in fair_comparison.csv):
  # pretraining continued for this many times meta-training's steps, a meta-step's time
  # over an ordinary training step's at the study's settings. Measured, not chosen:
  # `make bench` (maml: meta_over_pretrain_step_cost, CPU time, one thread) gave 8.8 to
  # 10.3, median 9.3 over four runs, on this project's 2-core machine (2026-12-21).
  # Validation (as often in both) and start-up add the same to each job.
  walltime_step_cost_ratio: 9.3
  # Each ablation: the meta-learned network trained with these overrides of the
  # meta-training experiment, once per training seed, scored the same way and compared
  # with the default network of its seed (results/evaluation/ablations.csv). One that
  # changes the network (model.*) is meta-trained from its own pretraining.
  ablations:
    first_order: [maml.first_order=true]              # no second-order terms
    encoder_only: ["maml.adapted=[encoder]"]          # adapt the task encoder alone: only z moves
    no_task_encoder: [model.latent_dim=0]             # no z: weights alone carry the task
    angle_output: [model.output=angle]                # the paper's network, not the residual
    inner_steps_1: [maml.inner_steps=1]
    inner_steps_10: [maml.inner_steps=10]

# Per-subject sessions (results/subjects/{subject}/{task}/, exoadapt.subjects): for each
# evaluation subject, task and arm used, an unpowered demonstration, adaptation of the
# meta-learned model on it, familiarisation trials and the scored assisted trials through
# the hardware runner, and (on the twin) the unassisted baseline. In `all` with in_all
# (they need the meta-learned model, so also train.in_all).
sessions:
  in_all: true
  trial_duration_s: 10.0        # each session's length
  familiarisation_trials: 1     # recorded, not scored: the wearer learns the device
  assisted_trials: 5            # scored, as the paper's five trials
  rate_hz: 500                  # control rate
  kp: 20.0                      # N m/rad about the reference
  kd: 0.5                       # N m s/rad
  horizon_steps: 1              # the reference: the forecast 1 sample (10 ms) ahead, q_hat_{k+1}
  reference: lead               # lead: commanded when made (the paper's); aligned: at its target time
  timing: lockstep              # the twin in simulated time (deterministic)
  gravity_support: sustained    # g_hat scaled to the motor's continuous torque ("full": as is)
  # A task's intended motion from a real recording of the study instead of the generator,
  # e.g. { dumbbell_lift: pyomeca_c3d/boxlift } (a right-arm lift; the recording must have
  # the task's arms): every subject of it performs stretches of that recording
  # (exoadapt.twin.recorded_motion). Empty: the generator's for every task.
  recorded_intent: {}

# What each modelled effect of the twin does (`snakemake twin_effects`, not in `all`):
# these units' trials under each condition of exoadapt.subjects.conditions.TWIN_EFFECTS.
twin_effects:
  subjects: all
  tasks: [ok_gesture, dumbbell_lift]
  familiarisation_trials: 1
  assisted_trials: 2

# Where the sessions run: the digital twin (virtual: the AK60-6 emulator and the simulated
# wearer) or a real rig (socketcan: the same rules against the motors, hardware/BRINGUP.md).
# Real sessions recorded elsewhere, placed as recorded/{subject}/{task}/{arm}/{session}.log
# (or .blf, .asc), are decoded instead of run (README, "Real sessions").
hardware:
  interface: virtual
  channel: can0
  motor_ids: { right: 1, left: 2 }
  firmware: null                # null: hardware/ak60_6.yaml's
  device_file: hardware/ak60_6.yaml
  recorded: sessions            # the folder of real recordings (absent: none)
  emg_channel: BRD              # the brachioradialis channel's label in recorded sEMG files
  # A rig's sessions are recorded first into this append-only folder, outside results/
  # ({subject}/{task}/{arm}/{session}/, and the motors' thermal states in thermal/), then
  # copied into results/: a failed job never deletes a recorded trial, and its rerun runs
  # only the sessions missing there (exoadapt.subjects.sessions). The twin writes straight
  # into results/ unless raw_sessions_on_twin (a rehearsal of a session day).
  raw_sessions: rig
  raw_sessions_on_twin: false

# The paper's figures and tables (workflow/rules/analysis.smk, results/figures/,
# results/tables/); the twin's sEMG and metabolic power (exoadapt.subjects.physiology).
figures:
  dpi: 200
  trajectory_subject: null      # fig. 5's subject (null: the study's first)
  cross_user_tasks: [1, 2, 4]   # fig. 7's tasks, by the paper's task number
