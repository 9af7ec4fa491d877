$schema: "https://json-schema.org/draft/2020-12/schema"
title: exoadapt workflow configuration (config/config.yaml)
description: >
  Keys left out take the defaults below. Relative paths of inputs are relative to the
  repository; outputs always go under results/ of the working directory.
type: object
additionalProperties: false
properties:
  seed:
    type: integer
    minimum: 0
    default: 20250
    description: the one seed from which every random draw of the workflow derives
  catalogue:
    type: object
    additionalProperties: false
    default: {}
    properties:
      tasks:
        type: string
        default: config/tasks.yaml
        description: the task catalogue
      cohort:
        type: string
        default: config/subjects.tsv
        description: the cohort table
      twin:
        type: string
        default: config/twin.yaml
        description: the digital twin's parameters (workflow/schemas/twin.schema.yaml)
  study:
    type: object
    additionalProperties: false
    default: {}
    properties:
      subjects:
        description: evaluation subjects to run, or 'all'
        default: all
        oneOf:
          - const: all
          - type: array
            minItems: 1
            items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
      tasks:
        description: evaluation tasks to run, or 'all'
        default: all
        oneOf:
          - const: all
          - type: array
            minItems: 1
            items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
  motion:
    type: object
    additionalProperties: false
    default: {}
    properties:
      synthetic:
        type: object
        additionalProperties: false
        default: {}
        description: the synthetic motion library, the default motion source
        properties:
          performers:
            description: cohort ids who perform, or 'all'
            default: all
            oneOf:
              - const: all
              - type: array
                minItems: 1
                items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
          tasks:
            description: task ids performed, or 'all'
            default: all
            oneOf:
              - const: all
              - type: array
                minItems: 1
                items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
          takes:
            type: integer
            minimum: 1
            maximum: 20
            default: 1
            description: clips per person and task
          fps: { type: number, exclusiveMinimum: 0, maximum: 1000, default: 30 }
          measurement_noise:
            type: boolean
            default: true
            description: add each person's keypoint noise (noise_mm) after forward kinematics
      real:
        type: array
        default: []
        description: real recordings to import, each to results/motion/{source}/{clip}.npz
        items:
          type: object
          required: [source, clip, format, path, performer]
          additionalProperties: false
          properties:
            source: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            clip: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            format: { enum: [bvh, asf_amc, c3d, amass, smpl_import] }
            path: { type: string, description: "the recording (for asf_amc: the AMC)" }
            skeleton: { type: string, description: the ASF of an asf_amc clip }
            performer: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            task:
              description: a task id of the catalogue, or null when the clip is none of them
              type: [string, "null"]
              default: null
            options:
              type: object
              default: {}
              description: reader options (bvh units, asf_amc fps, c3d marker_map, smpl_import frame and fps)
  video:
    type: object
    additionalProperties: false
    default: {}
    properties:
      settings:
        type: object
        additionalProperties: false
        default: {}
        description: turning the followed person's landmarks into SMPL-24 (exoadapt.video.to_smpl)
        properties:
          max_gap_s:
            type: number
            minimum: 0
            default: 0.25
            description: gaps up to this long are bridged by interpolation; longer ones flagged
          smoothing: { enum: [savgol, none], default: savgol }
          window_s:
            type: number
            exclusiveMinimum: 0
            default: 0.23
            description: Savitzky-Golay window
          polyorder: { type: integer, minimum: 1, maximum: 5, default: 2 }
          min_found_fraction:
            type: number
            minimum: 0
            maximum: 1
            default: 0.1
            description: a video whose person is found in fewer frames is refused
      clips:
        type: array
        default: []
        description: videos to turn into SMPL-24 clips, each to results/motion/video/{clip}.npz
        items:
          type: object
          required: [clip, path, performer]
          additionalProperties: false
          properties:
            clip: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            path: { type: string, description: any video OpenCV decodes (MP4, AVI, WebM) }
            performer: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            task: { type: [string, "null"], default: null }
            follow:
              type: object
              additionalProperties: false
              default: {}
              description: which person to follow when several are in view
              properties:
                rule:
                  enum: [largest, central, longest]
                  default: largest
                  description: largest summed box area, most central, or longest-lived track
                region:
                  description: only tracks whose median centre lies in this normalised box
                  type: array
                  items: { type: number, minimum: 0, maximum: 1 }
                  minItems: 4
                  maxItems: 4
                time_window_s:
                  description: only detections between these times (s)
                  type: array
                  items: { type: number, minimum: 0 }
                  minItems: 2
                  maxItems: 2
      multiview_settings:
        type: object
        additionalProperties: false
        default: {}
        description: associating and triangulating people across views (exoadapt.video.multiview)
        properties:
          max_epipolar_fraction:
            type: number
            exclusiveMinimum: 0
            default: 0.08
            description: two tracks are one person within this median epipolar distance, as a fraction of the box height
          min_common_frames: { type: integer, minimum: 1, default: 10 }
          min_visibility: { type: number, minimum: 0, exclusiveMaximum: 1, default: 0.5 }
          max_reprojection_px:
            type: number
            exclusiveMinimum: 0
            default: 15.0
            description: a view farther off is dropped from a landmark's triangulation
          max_median_reprojection_px:
            type: number
            exclusiveMinimum: 0
            default: 20.0
            description: a calibration that fits the views worse is refused
          min_views: { type: integer, minimum: 2, default: 2 }
          selection:
            enum: [in_time, per_frame]
            default: in_time
            description: a landmark's views chosen jointly over the clip (continuity decides between pairs of views that both fit) or frame by frame (worst view dropped)
          step_speed_m_s:
            type: number
            exclusiveMinimum: 0
            default: 3.0
            description: in_time, a move between frames at this speed costs as much as one view left out
          view_cost: { type: number, exclusiveMinimum: 0, default: 1.0, description: "in_time: a view left out" }
          gap_cost: { type: number, exclusiveMinimum: 0, default: 4.0, description: "in_time: a frame left out" }
          jump_cost: { type: number, exclusiveMinimum: 0, default: 16.0, description: "in_time: the most one move between frames costs" }
          temporal:
            type: object
            additionalProperties: false
            default: {}
            description: outliers in time (exoadapt.video.multiview_clip)
            properties:
              window_s: { type: number, exclusiveMinimum: 0, default: 0.12 }
              outlier_mad: { type: number, exclusiveMinimum: 0, default: 3.0 }
              outlier_floor_m: { type: number, minimum: 0, default: 0.03 }
      multiview:
        type: array
        default: []
        description: synchronised calibrated views, each to results/motion/multiview/{clip}.npz
        items:
          type: object
          required: [clip, videos, calibration, cameras, performer]
          additionalProperties: false
          properties:
            clip: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            videos: { type: array, minItems: 2, items: { type: string } }
            calibration: { type: string, description: Qualisys .qca.txt, Pose2Sim/Anipose .toml or OpenCV .yaml }
            cameras:
              type: array
              minItems: 2
              items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
              description: each video's camera in the calibration, in the order of videos
            performer: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            task: { type: [string, "null"], default: null }
            follow:
              type: object
              additionalProperties: false
              default: {}
              properties:
                rule:
                  enum: [most_seen, central]
                  default: most_seen
                  description: the person seen in the most frames, or the one nearest point
                point:
                  type: array
                  items: { type: number }
                  minItems: 3
                  maxItems: 3
                  default: [0, 0, 0]
                  description: for central, metres in the calibration's world
            offsets_frames:
              type: array
              items: { type: integer, minimum: 0 }
              description: frames to skip at each video's start so that the views line up
  retarget:
    type: object
    additionalProperties: false
    default: {}
    description: MuJoCo retargeting of every motion clip (exoadapt.retarget.pipeline)
    properties:
      rate_hz:
        type: number
        exclusiveMinimum: 0
        default: 100
        description: the dataset rate the elbow angle and velocity are resampled to
      keypoint_window_s:
        type: object
        default: { synthetic: 1.0, default: 0.0 }
        description: >
          jitter filter on the keypoints before retargeting, per motion source: the longest
          Savitzky-Golay window (s) it may use, the window itself chosen per joint from the
          data by Stein's unbiased risk estimate; 0 turns it off; 'default' for sources not
          named (optical mocap needs none; video clips are smoothed already)
        additionalProperties: { type: number, minimum: 0 }
      quicklook:
        type: array
        default: []
        description: >
          motion clips to render beside their keypoints, with the elbow angle against ground
          truth, each to results/retarget/quicklook/{source}/{clip}.gif and _elbow.png; each
          must be a clip of the study (synthetic clips are named {performer}-{task}-{take:02d})
        items:
          type: object
          required: [source, clip]
          additionalProperties: false
          properties:
            source: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
            clip: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
  dataset:
    type: object
    additionalProperties: false
    default: {}
    description: >
      the dataset stage (exoadapt.dataset): trajectories, drop rules, per-task support and
      query splits; every count in samples at retarget.rate_hz
    properties:
      window:
        type: integer
        minimum: 1
        maximum: 1000
        default: 20
        description: (q, dq) samples one network input holds
      horizon:
        type: integer
        minimum: 1
        maximum: 1000
        default: 1
        description: the target q lies this many samples after the window's last sample
      min_samples:
        type: integer
        minimum: 2
        default: 100
        description: >
          trajectories with fewer samples are dropped (too_short); must leave a split in
          time a window plus horizon on each side of the gap (checked)
      max_velocity_rad_s:
        type: number
        exclusiveMinimum: 0
        default: 20.0
        description: >
          trajectories with a faster |dq| are dropped (implausible_velocity): voluntary
          elbow motion stays near 10-20 rad/s
      support_fraction:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.5
        description: >
          split in time (one clip: an evaluation take): the share of samples, from the
          start, that is the support; a gap of window + horizon samples follows
      support_performer_share:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.5
        description: >
          split by performer (a meta-training task with two or more performers): the share
          of its performers whose clips are the support (at least one, never all)
  mlflow:
    type: object
    additionalProperties: false
    default: {}
    properties:
      store:
        type: string
        default: results/mlflow/mlflow.db
        description: SQLite file of the tracking store
      artifacts:
        type: string
        default: results/mlflow/artifacts
        description: root folder of run artifacts, one subfolder per experiment
      experiments:
        type: array
        minItems: 1
        uniqueItems: true
        items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
        default: [meta_training, sweeps, pretraining, evaluation]
        description: experiments created when the store is initialised
  train:
    type: object
    additionalProperties: false
    default: {}
    properties:
      in_all:
        type: boolean
        default: true
        description: >
          meta-train (rule meta_train, about 7 minutes) and pretrain the fine-tuning baseline
          (rule pretrain, about 2 minutes), and evaluate them (rule evaluate), as part of
          `all`; a study with fewer
          meta-training tasks than a meta-batch and its held-out tasks needs false
      device:
        type: string
        pattern: "^(auto|cpu|cuda(:[0-9]+)?)$"
        default: auto
        description: >
          the torch device of the training rules (meta_train, pretrain, sweep): auto takes
          the first GPU PyTorch sees in the job and the CPU otherwise; cpu, cuda or cuda:N
          pin it (a named GPU that is not there fails the job)
      sweep_launcher:
        enum: [basic, slurm]
        default: basic
        description: >
          how rule sweep runs its trials: one after another in its job (basic), or each as a
          SLURM job through Hydra's submitit launcher (slurm)
      experiment:
        type: string
        pattern: "^[A-Za-z0-9_-]+$"
        default: meta_training
        description: >
          the Hydra experiment (config/train/experiment/) of rules meta_train and sweep
      pretrain_experiment:
        type: string
        pattern: "^[A-Za-z0-9_-]+$"
        default: pretrain
        description: >
          the Hydra experiment of rule pretrain, the fine-tuning baseline
      meta_from_pretrained:
        type: boolean
        default: true
        description: >
          meta-training (rules meta_train and sweep) starts from rule pretrain's weights
          (train.init_model) instead of the seed's random draw
  evaluation:
    type: object
    additionalProperties: false
    default: {}
    description: >
      rule evaluate (exoadapt.evaluation): the meta-learned network against its baselines on
      the evaluation partition, after 0 .. max_steps adaptation steps on each trajectory's
      demonstration, at several forecast horizons
    properties:
      horizons_ms:
        type: array
        items: { type: integer, minimum: 1 }
        minItems: 1
        default: [10, 50, 100, 200]
        description: forecast horizons, each a whole number of samples at retarget.rate_hz
      max_steps: { type: integer, minimum: 0, maximum: 100, default: 10 }
      support_windows:
        type: integer
        minimum: 1
        default: 128
        description: demonstration windows the adaptation reads per trajectory (evenly spaced)
      query_starts:
        type: integer
        minimum: 1
        default: 64
        description: scoring windows per trajectory (evenly spaced over its query part)
      confidence: { type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.95 }
      scratch_steps:
        type: integer
        minimum: 1
        default: 300
        description: Adam steps of the train-from-scratch baseline on the demonstration
      scratch_lr: { type: number, exclusiveMinimum: 0, default: 0.001 }
      chunk:
        type: integer
        minimum: 1
        default: 64
        description: trajectories adapted together (bounds memory, not results)
      headline_protocol:
        type: string
        enum: [seen_task_unseen_user, unseen_task_seen_user, unseen_task_unseen_user]
        default: unseen_task_unseen_user
      headline_steps: { type: integer, minimum: 0, default: 5 }
      headline_horizon_ms: { type: integer, minimum: 1, default: 100 }
      real_recordings:
        type: boolean
        default: true
        description: >
          also score the real recordings and videos without a task (motion.real,
          video.clips) as protocol real_recording (exoadapt.evaluation.recordings)
      promp:
        type: object
        additionalProperties: false
        default: {}
        description: the ProMP-conditioning baseline (exoadapt.evaluation.primitives)
        properties:
          n_weights_per_dim: { type: integer, minimum: 2 }
          observation_var: { type: number, exclusiveMinimum: 0 }
          stride: { type: integer, minimum: 1 }
          max_segments: { type: integer, minimum: 1 }
          relative: { type: boolean, description: 'offset segments by their last observed angle' }
  sessions:
    type: object
    additionalProperties: false
    default: {}
    description: per-subject sessions (exoadapt.subjects.protocol.SessionProtocol)
    properties:
      in_all: { type: boolean, default: true }
      trial_duration_s: { type: number, exclusiveMinimum: 1, default: 10.0 }
      familiarisation_trials: { type: integer, minimum: 0, default: 1 }
      assisted_trials: { type: integer, minimum: 1, default: 5 }
      rate_hz: { type: number, exclusiveMinimum: 0, maximum: 2000, default: 500 }
      kp: { type: number, minimum: 0, default: 20.0 }
      kd: { type: number, minimum: 0, default: 0.5 }
      horizon_steps: { type: integer, minimum: 1, maximum: 50, default: 1 }
      reference:
        enum: [lead, aligned]
        default: lead
        description: 'lead: each forecast commanded when made (the paper); aligned: at its target time'
      predictor:
        enum: [network, zero_order_hold, constant_velocity]
        default: network
        description: the adapted network, or a reference without learning (the ablations)
      timing: { enum: [lockstep, real], default: lockstep }
      gravity_support: { enum: [sustained, full], default: sustained }
      recorded_intent:
        type: object
        default: {}
        description: >
          task id -> "{source}/{clip}" of a real recording or video of the study: that
          task's sessions on the twin perform the recording (exoadapt.twin.recorded_motion)
          instead of the task generator's motion
        additionalProperties: { type: string, pattern: "^[A-Za-z0-9_.-]+/[A-Za-z0-9_.-]+$" }
  meta_ablations:
    type: object
    additionalProperties: false
    default: {}
    description: the trained networks over several training seeds (target meta_ablations)
    properties:
      training_seeds: { type: integer, minimum: 1, default: 3 }
      bootstrap_samples: { type: integer, minimum: 100, default: 10000 }
      walltime_step_cost_ratio:
        type: number
        exclusiveMinimum: 0
        default: 9.3
        description: a meta-step's time over an ordinary training step's (make bench, maml)
      ablations:
        type: object
        default: {}
        description: name -> the meta-training experiment's overrides that make it
        propertyNames: { pattern: "^[A-Za-z0-9_-]+$" }
        additionalProperties:
          type: array
          minItems: 1
          items: { type: string, pattern: "^[A-Za-z0-9_.]+=[^\\s]+$" }
  twin_effects:
    type: object
    additionalProperties: false
    default: {}
    description: the twin's modelled effects one at a time (rule twin_effects)
    properties:
      subjects:
        default: all
        oneOf:
          - const: all
          - type: array
            minItems: 1
            items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
      tasks:
        default: [ok_gesture, dumbbell_lift]
        oneOf:
          - const: all
          - type: array
            minItems: 1
            items: { type: string, pattern: "^[A-Za-z0-9_-]+$" }
      familiarisation_trials: { type: integer, minimum: 0, default: 1 }
      assisted_trials: { type: integer, minimum: 1, default: 2 }
  hardware:
    type: object
    additionalProperties: false
    default: {}
    description: where the sessions run (exoadapt.subjects.protocol.HardwareSetup)
    properties:
      interface: { enum: [virtual, socketcan], default: virtual }
      channel: { type: string, pattern: '^[A-Za-z0-9_.-]+$', default: can0 }
      motor_ids:
        type: object
        additionalProperties: false
        default: { right: 1, left: 2 }
        properties:
          right: { type: integer, minimum: 1, maximum: 127 }
          left: { type: integer, minimum: 1, maximum: 127 }
      firmware: { enum: [v2, v3, null], default: null }
      device_file: { type: string, default: hardware/ak60_6.yaml }
      recorded:
        type: string
        default: sessions
        description: folder of real recordings {subject}/{task}/{arm}/{session}.log|blf|asc
      emg_channel:
        type: string
        minLength: 1
        default: BRD
        description: the brachioradialis channel's label in recorded sEMG files (emg/{arm}/)
      raw_sessions:
        type: string
        minLength: 1
        default: rig
        description: >-
          the append-only folder a rig's sessions are recorded into, outside results/
          ({subject}/{task}/{arm}/{session}/), then imported; and the motors' thermal states
      raw_sessions_on_twin:
        type: boolean
        default: false
        description: record the twin's sessions there too (a rehearsal of a session day)
  figures:
    type: object
    additionalProperties: false
    default: {}
    properties:
      dpi: { type: integer, minimum: 50, maximum: 600, default: 200 }
      trajectory_subject: { type: [string, "null"], pattern: '^[A-Za-z0-9_-]+$', default: null }
      cross_user_tasks:
        type: array
        items: { type: integer, minimum: 1, maximum: 5 }
        minItems: 1
        uniqueItems: true
        default: [1, 2, 4]
