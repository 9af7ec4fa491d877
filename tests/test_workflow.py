"""The workflow through Snakemake's API: dry runs, lint, bad configuration, a small real run."""

from __future__ import annotations

import contextlib
import filecmp
import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from conftest import COHORT_FILE
from exoadapt.motion.clip import read_clip
from exoadapt.paths import REPO_ROOT
from exoadapt.run_budget import PlannedJob, critical_path, read_run
from exoadapt.subjects.conditions import ABLATION_CONDITIONS, CONDITIONS
from exoadapt.workflow_api import (
    benchmarked_jobs,
    dry_run,
    lint,
    report,
    run,
    unaccepted_lints,
)

pytestmark = pytest.mark.workflow

SMALL_STUDY = {
    "study": {"subjects": ["S02"], "tasks": ["ok_gesture", "lift_water_bucket_20kg"]},
    "motion": {
        "synthetic": {"performers": ["S02", "P01"], "tasks": ["ok_gesture", "wave_hello"]},
        "real": [
            {
                "source": "cmu_asfamc",
                "clip": "backflip",
                "format": "asf_amc",
                "path": "resources/cmu_asfamc_gsimchoni/backflip.amc",
                "skeleton": "resources/cmu_asfamc_gsimchoni/backflip.asf",
                "performer": "cmu_backflip",
            },
        ],
    },
    "video": {"clips": [], "multiview": []},  # the video rules have their own tests
    "retarget": {"quicklook": [{"source": "cmu_asfamc", "clip": "backflip"}]},
    "train": {"in_all": False},  # one meta-training task: too few for a meta-batch
}


SUBJECT_RULES = (
    "subject_profile",
    "subject_demo",
    "subject_adapt",
    "subject_trials",
    "subject_unassisted",
    "subject_summary",
    "subject_policies",
    "subject_physiology",
)
PAPER_RULES = (
    "fig_cross_task",
    "fig_cross_user",
    "fig_policy_tsne",
    "fig_metabolic",
    "fig_adaptation_curves",
    "paper_tables",
)


def rules_of(jobs):
    return sorted(job.rule for job in jobs)


def test_dry_run_all(tmp_path):
    jobs = dry_run(["all"], workdir=tmp_path)
    singles = [
        "all",
        "cohort_summary",
        "mlflow_init",
        "meta_train",
        "pretrain",
        "pretrain_matched",
        "evaluate_baselines",
        "evaluate",
        "task_table",
        "motion_index",
        "motion_quicklook_synthetic",
        "motion_quicklook_real",
        "video_landmarks",
        "video_to_smpl",
        "video_contact_sheet",
        "multiview_to_smpl",
        "multiview_quicklook",
        "study_sessions",
        "study_physiology",
        *PAPER_RULES,
    ]
    assert (
        rules_of(jobs)
        == sorted(
            singles
            + ["subject_profile"] * 5
            # 5 subjects x 5 tasks: demonstration, adaptation, trials, baseline, summary,
            # a policy per trial, the twin's physiology
            + [rule for rule in SUBJECT_RULES[1:] for _ in range(25)]
            + ["synthetic_performer"] * 21
            + ["import_motion"] * 8
            + ["human_model"] * 21  # one MJCF per person of the cohort
            + ["retarget_clip"] * (8 + 1 + 1)  # the real recordings, the video, the multi-view
            + ["multiview_people"] * 4  # the multi-view demo's four cameras
            + ["retarget_performer"] * 21  # the synthetic library, one job per performer
            + ["retarget_accuracy"]
            + ["retarget_quicklook"] * 3
            + ["dataset"]
        )
    )
    outputs = {output for job in jobs for output in job.outputs}
    assert "results/subjects/S05/profile.json" in outputs
    assert "results/motion/synthetic/P16-tai_chi_10_cloud_hands-00.npz" in outputs
    assert "results/motion/cmu_asfamc/lambada.npz" in outputs
    assert "results/motion/pyomeca_c3d/boxlift.npz" in outputs
    assert "results/motion/video/sports2d_demo.npz" in outputs
    assert "results/motion/multiview/pose2sim_balance.npz" in outputs
    assert "results/retarget/multiview/pose2sim_balance.parquet" in outputs
    assert len([o for o in outputs if o.startswith("results/motion/synthetic/")]) == 21 * 42
    assert len([o for o in outputs if o.startswith("results/retarget/synthetic/")]) == 2 * 21 * 42
    assert "results/models/S01.xml" in outputs  # the person's model ...
    assert "results/models/cmu_asfamc/lambada.xml" in outputs  # ... or the recording's
    shards = [o for o in outputs if o.startswith("results/dataset/shards/")]
    assert len([s for s in shards if "/meta_train/" in s]) == 37  # the meta-training tasks
    assert len([s for s in shards if "/evaluation/" in s]) == 42  # evaluation subjects do all
    assert "results/dataset/manifest.json" in outputs
    performer = next(job for job in jobs if job.rule == "retarget_performer")
    person = performer.outputs[0].split("/")[-1].split("-")[0]
    assert f"results/models/{person}.xml" in performer.inputs
    assert len(performer.outputs) == 2 * 42
    assert len({o.split("/")[-1].split("-")[0] for o in performer.outputs}) == 1
    assert not (tmp_path / "results").exists()  # a dry run writes nothing


def test_meta_training_starts_from_the_pretrained_model_when_configured(tmp_path):
    pretrained = "results/train/pretraining/model.pt"
    for start in (True, False):
        jobs = dry_run(
            ["results/train/meta_training/model.pt"],
            config={"train": {"meta_from_pretrained": start}},
            workdir=tmp_path,
        )
        meta_train = next(job for job in jobs if job.rule == "meta_train")
        assert (pretrained in meta_train.inputs) is start
        assert ("pretrain" in rules_of(jobs)) is start


def test_the_compute_matched_baseline_trains_on_from_the_pretrained_model(tmp_path):
    """Rule pretrain_matched continues from rule pretrain's weights (the app's overrides
    are tested with the app); both evaluation rules score it."""
    jobs = dry_run(["all"], workdir=tmp_path)
    (matched,) = [job for job in jobs if job.rule == "pretrain_matched"]
    assert "results/train/pretraining/model.pt" in matched.inputs
    assert "results/train/pretraining_matched/model.pt" in matched.outputs
    for rule in ("evaluate_baselines", "evaluate"):
        (job,) = [job for job in jobs if job.rule == rule]
        assert "results/train/pretraining_matched/model.pt" in job.inputs, rule
    message = _failure_message(config={"train": {"experiment": "absent"}}, workdir=tmp_path)
    assert "train.experiment: " in message and "no training experiment 'absent'" in message


SEEDS = (20250, 20251, 20252)


def test_meta_ablations_trains_the_networks_again_with_each_further_seed(tmp_path):
    jobs = dry_run(["meta_ablations"], workdir=tmp_path)
    seeded = [job for job in jobs if job.rule.startswith("seed_")]
    assert sorted({job.rule for job in seeded}) == [
        "seed_evaluate",
        "seed_meta_train",
        "seed_pretrain",
        "seed_pretrain_matched",
    ]
    assert len(seeded) == 4 * 2  # the study's seed is the first of three: two more
    (meta,) = [j for j in seeded if j.rule == "seed_meta_train" and "/20251/" in j.outputs[0]]
    assert "results/train/seeds/20251/pretraining/model.pt" in meta.inputs
    (comparison,) = [job for job in jobs if job.rule == "fair_comparison"]
    assert "results/evaluation/per_trajectory.csv" in comparison.inputs  # the study's seed
    planned_by_all = {job.rule for job in dry_run(["all"], workdir=tmp_path)}
    assert not any(rule.startswith(("seed_", "ablation", "walltime_")) for rule in planned_by_all)
    # The wall-time-matched baseline, for every seed (the study's too) from its pretraining,
    # each scored and in the comparison, which is tracked in MLflow.
    walltime = {job.outputs[0]: job for job in jobs if job.rule == "walltime_pretrain"}
    assert sorted(walltime) == [f"results/train/walltime/{s}/model.pt" for s in SEEDS]
    assert (
        "results/train/pretraining/model.pt"
        in walltime["results/train/walltime/20250/model.pt"].inputs
    )
    assert (
        "results/train/seeds/20252/pretraining/model.pt"
        in walltime["results/train/walltime/20252/model.pt"].inputs
    )
    for seed in SEEDS:
        assert f"results/evaluation/walltime/{seed}.parquet" in comparison.inputs
    assert "results/mlflow/store.ready" in comparison.inputs
    # Six ablations of the meta-learned network, each once per seed; the two that change
    # the network pretrain their own, the others start from the seed's pretrained one.
    trained = [job for job in jobs if job.rule == "ablation_meta_train"]
    assert len(trained) == 6 * 3
    assert len([job for job in jobs if job.rule == "ablation_pretrain"]) == 2 * 3
    assert len([job for job in jobs if job.rule == "ablation_evaluate"]) == 6 * 3

    def start(name, seed):
        (job,) = [j for j in trained if f"/ablations/{name}/{seed}/" in j.outputs[0]]
        return {path for path in job.inputs if path.endswith("model.pt")}

    assert start("first_order", 20250) == {"results/train/pretraining/model.pt"}
    assert start("first_order", 20252) == {"results/train/seeds/20252/pretraining/model.pt"}
    assert start("angle_output", 20251) == {
        "results/train/ablations/angle_output/20251/pretraining/model.pt"
    }
    (table,) = [job for job in jobs if job.rule == "ablations"]
    assert "results/evaluation/seeds/20251/networks.parquet" in table.inputs
    assert "results/evaluation/per_trajectory.csv" in table.inputs
    assert "results/mlflow/store.ready" in table.inputs
    assert {"results/figures/meta_ablations.png", "results/evaluation/ablations.csv"} <= {
        path for job in jobs for path in job.outputs
    }
    one = dry_run(
        ["meta_ablations"], config={"meta_ablations": {"training_seeds": 1}}, workdir=tmp_path
    )
    assert not any(job.rule.startswith("seed_") for job in one)
    assert len([job for job in one if job.rule == "ablation_meta_train"]) == 6


def test_the_sweep_driver_stays_local_when_its_trials_are_slurm_jobs(tmp_path):
    """With train.sweep_launcher: slurm the sweep job only submits its trials and waits:
    it runs where Snakemake runs, so it holds no cluster slot (nor the profile's GPU)."""
    for launcher, local in (("basic", False), ("slurm", True)):
        jobs = dry_run(["sweep"], config={"train": {"sweep_launcher": launcher}}, workdir=tmp_path)
        sweep = next(job for job in jobs if job.rule == "sweep")
        assert sweep.local is local, launcher
        assert not next(job for job in jobs if job.rule == "pretrain").local


def test_the_slurm_profile_asks_gpus_for_the_training_rules_and_names_real_rules(tmp_path):
    profile = yaml.safe_load((REPO_ROOT / "profiles/slurm/config.yaml").read_text())
    per_rule = profile["set-resources"]
    training = ("pretrain", "pretrain_matched", "meta_train", "sweep")
    assert {rule for rule, resources in per_rule.items() if "gpu" in resources} == set(training)
    assert all(per_rule[rule]["gpu"] == 1 for rule in training)
    planned = rules_of(dry_run(["all", "sweep"], workdir=tmp_path))
    assert set(per_rule) <= set(planned), set(per_rule) - set(planned)


def test_dry_run_subject_target(tmp_path):
    jobs = dry_run(["subject_S03"], workdir=tmp_path)
    per_task = {rule: 5 for rule in SUBJECT_RULES[1:]}
    counts = {rule: rules_of(jobs).count(rule) for rule in SUBJECT_RULES}
    assert counts == {"subject_profile": 1, **per_task}
    assert {"meta_train", "dataset"} <= set(rules_of(jobs))  # the shared upstream
    summaries = sorted(o for job in jobs if job.rule == "subject_summary" for o in job.outputs)
    assert summaries[0] == "results/subjects/S03/carry_water_pack_6kg/summary.json"
    adapt = next(job for job in jobs if job.rule == "subject_adapt")
    assert "results/train/meta_training/model.pt" in adapt.inputs


def test_on_a_real_rig_the_hardware_rules_take_the_can_bus_one_at_a_time(tmp_path):
    config = {
        "study": {"subjects": ["S01"], "tasks": ["carry_water_pack_6kg"]},
        "hardware": {"interface": "socketcan", "channel": "can0"},
    }
    jobs = [job for job in dry_run(["subject_S01"], config=config, workdir=tmp_path)]
    bus = {job.rule: dict(job.resources).get("can_bus", 0) for job in jobs}
    assert bus["subject_demo"] == bus["subject_trials"] == 1
    assert bus["subject_adapt"] == bus["subject_summary"] == 0
    assert "subject_unassisted" not in bus  # the real baseline is recorded, not simulated
    profile = yaml.safe_load((REPO_ROOT / "profiles/default/config.yaml").read_text())
    assert "can_bus=1" in profile["resources"]
    twin = dry_run(["subject_S01"], config={"study": config["study"]}, workdir=tmp_path)
    assert all(dict(job.resources).get("can_bus", 0) == 0 for job in twin)


def _tiny_upstream(workdir: Path) -> None:
    """The shared outputs a subject target needs: a meta-learned model, a manifest."""
    from exoadapt.meta.checkpoint import ModelFile, write_model_file
    from exoadapt.meta.maml import MAML, MAMLConfig
    from exoadapt.model.network import NetworkConfig

    tiny = NetworkConfig(latent_dim=4, conv_channels=2, mlp_hidden=(8,), encoder_hidden=(8,))
    model = workdir / "results/train/meta_training/model.pt"
    model.parent.mkdir(parents=True)
    write_model_file(model, ModelFile.of(MAML(tiny, MAMLConfig(deploy_steps=2), seed=1)))
    manifest = workdir / "results/dataset/manifest.json"
    manifest.parent.mkdir(parents=True)
    normalisation = {"q": {"mean": 1.0, "std": 0.5}, "dq": {"mean": 0.0, "std": 0.7}}
    manifest.write_text(json.dumps({"rate_hz": 100.0, "normalisation": normalisation}))


SHORT_SESSIONS = {"trial_duration_s": 3.0, "familiarisation_trials": 1, "assisted_trials": 2}


def test_a_subject_target_runs_on_its_own_once_the_shared_outputs_exist(tmp_path):
    """From a results/ holding only the meta-learned model and the dataset manifest: the
    subject's rules alone build its sessions and summaries."""
    _tiny_upstream(tmp_path)
    config = {"study": {"subjects": ["S04"], "tasks": ["ok_gesture"]}, "sessions": SHORT_SESSIONS}
    planned = dry_run(["subject_S04"], config=config, workdir=tmp_path, allowed_rules=SUBJECT_RULES)
    assert set(rules_of(planned)) == {*SUBJECT_RULES, "subject_S04"}
    run(["subject_S04"], config=config, workdir=tmp_path, allowed_rules=SUBJECT_RULES)
    summary = json.loads((tmp_path / "results/subjects/S04/ok_gesture/summary.json").read_text())
    assert summary["subject"] == "S04" and summary["arms"] == ["right"]
    assert len(summary["rms_tracking_error_rad_per_trial"]) == 2
    assert summary["simulated"] is True
    assert not (tmp_path / "results/subjects/S01").exists()


PAPER_STUDY = {
    "study": {"subjects": ["S01", "S02"], "tasks": ["ok_gesture", "lift_water_bucket_20kg"]},
    "sessions": {**SHORT_SESSIONS, "familiarisation_trials": 0, "assisted_trials": 3},
    "train": {"in_all": False},  # the tiny upstream stands in for training
}
PAPER_TARGETS = [
    f"results/{name}"
    for name in (
        "figures/fig5_cross_task.png",
        "figures/fig7_cross_user.png",
        "figures/fig6_tsne_tasks.png",
        "figures/fig8_tsne_subjects.png",
        "figures/metabolic_task5.pdf",
        "tables/tsne_scores.csv",
        "tables/table1_semg.tex",
        "tables/paper_comparison.csv",
    )
]


def test_the_paper_figures_and_tables_come_from_a_small_twin_study(tmp_path):
    """Two subjects, tasks 1 and 5, three short trials each: the twin's sessions, its
    physiology, a policy per trial, and every figure and table but the adaptation curves
    (which need the evaluation); then the HTML report with the figures' captions."""
    _tiny_upstream(tmp_path)
    allowed = (*SUBJECT_RULES, "study_sessions", "study_physiology", *PAPER_RULES)
    run(PAPER_TARGETS, config=PAPER_STUDY, workdir=tmp_path, allowed_rules=allowed)
    results = tmp_path / "results"
    for target in PAPER_TARGETS:
        assert (tmp_path / target).stat().st_size > 0, target
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # MyoArm's warnings stay quiet
    physiology = pd.read_csv(results / "subjects/physiology.csv")
    assert len(physiology) == 2 * (1 + 2) * 4  # subjects x (task 1 right, task 5 both) x measures
    brd = physiology[physiology["measure"] == "semg_BRD"]
    assert brd["pairs"].eq(3).all() and brd["unassisted"].gt(0).all()
    table = pd.read_csv(results / "tables/table1_semg.csv")
    assert [(r.task_index, r.arm) for r in table.itertuples()] == [
        (1, "right"),
        (5, "right"),
        (5, "left"),
    ]
    assert table["n"].eq(2).all() and table["paper_reduction_pct"].tolist() == [
        55.53,
        20.45,
        34.92,
    ]
    comparison = pd.read_csv(results / "tables/paper_comparison.csv")
    assert {"quantity", "paper", "project"} <= set(comparison.columns)
    assert -29.31 in comparison["paper"].tolist()
    scores = pd.read_csv(results / "tables/tsne_scores.csv")
    assert scores["samples"].tolist() == [12, 6, 6]  # right arm: 2 subjects x 2 tasks x 3
    policies = np.load(results / "subjects/S01/lift_water_bucket_20kg/policies/left.npz")
    assert policies["parameter_change"].shape[0] == 3
    # The report: an HTML file holding the paper's figures with their captions.
    page = report(
        tmp_path / "report.html",
        PAPER_TARGETS,
        config=PAPER_STUDY,
        workdir=tmp_path,
        allowed_rules=allowed,
    )
    html = page.read_text()
    assert "fig5_cross_task.png" in html and "fig8_tsne_subjects.png" in html
    assert "Paper fig. 5, simulated (digital twin)" in html  # its caption


def test_real_recordings_are_decoded_instead_of_running_the_twin(tmp_path):
    """A unit with CAN recordings under hardware.recorded: its demonstration and trials are
    decoded from them (here, the emulator's recordings in lockstep, stamped in simulated
    time, the motor moving the arm along a replay: the demonstration too, since the
    emulated arm has no wearer to move it), nothing is simulated."""
    from exoadapt.control.runner import SessionRequest, run_session
    from exoadapt.retarget.contract import elbow_table_of

    _tiny_upstream(tmp_path)
    t = np.arange(0, 4, 0.01)
    q = 1.0 + 0.4 * np.sin(2 * np.pi * 0.4 * t)
    replay = tmp_path / "replay.parquet"
    elbow_table_of(t, q).to_parquet(replay)
    recorded = tmp_path / "rig" / "S04" / "ok_gesture" / "right"
    recorded.mkdir(parents=True)
    for label in ("demo", "familiarisation_1", "assisted_1", "assisted_2"):
        out = tmp_path / "made" / label
        request = SessionRequest(
            subject="S04",
            task="ok_gesture",
            out=out,
            replay=replay,
            duration_s=3.0,
            channel=f"rec-{label}",
            timing="lockstep",
        )
        made = run_session(request)
        assert made["stop_reason"] == "end_of_session", (label, made["stop_message"])
        (out / "can.log").rename(recorded / f"{label}.log")
    # The lab's sEMG beside them: the shipped box-lift biceps channel for every session.
    emg_folder = tmp_path / "rig" / "S04" / "ok_gesture" / "emg" / "right"
    emg_folder.mkdir(parents=True)
    for session in ("mvc", "assisted_1", "assisted_2", "unassisted_1", "unassisted_2"):
        shutil.copy(
            REPO_ROOT / "resources/emg_mocap_pyomeca_boxlift/analogs.csv",
            emg_folder / f"{session}.csv",
        )
    config = {
        "study": {"subjects": ["S04"], "tasks": ["ok_gesture"]},
        "sessions": SHORT_SESSIONS,
        "hardware": {"recorded": str(tmp_path / "rig"), "emg_channel": "EMG4"},
    }
    planned = rules_of(
        dry_run(["subject_S04"], config=config, workdir=tmp_path, allowed_rules=SUBJECT_RULES)
    )
    assert "subject_unassisted" not in planned and "subject_trials" in planned
    # The adaptation (for the policy features) reads the recorded demonstration.
    adapted = "results/subjects/S04/ok_gesture/adapted"
    run(["subject_S04", adapted], config=config, workdir=tmp_path, allowed_rules=SUBJECT_RULES)
    unit = tmp_path / "results/subjects/S04/ok_gesture"
    summary = json.loads((unit / "summary.json").read_text())
    assert summary["simulated"] is False
    trials = summary["per_arm"]["right"]["trials"]
    assert [t["stop_reason"] for t in trials] == ["recorded"] * 3
    assert all(0 < t["rms_tracking_error_rad"] < 0.1 for t in trials)
    demo = pd.read_parquet(unit / "demo/elbow.parquet")
    # The arm moved as replayed, once the start ramp (0.5 s) gave the motor its full gains.
    assert abs(demo["elbow_right_rad"].iloc[150] - q[150]) < 0.05
    assert (unit / "adapted/right.pt").is_file()
    # The recorded sEMG through the same pipeline: the same signal in both conditions.
    physiology = json.loads((unit / "physiology/physiology.json").read_text())
    assert physiology["simulated"] is False
    assert physiology["per_arm"]["right"]["measures"]["semg_BRD"]["reduction_pct"] == 0.0
    assert (unit / "policies/right.npz").is_file()  # a policy per recorded trial
    # A recording missing from the folder is named as missing input.
    (recorded / "assisted_2.log").unlink()
    with pytest.raises(Exception, match="assisted_2"):
        dry_run(
            ["subject_S04"],
            config=config,
            workdir=tmp_path / "other",
            allowed_rules=SUBJECT_RULES,
            quiet=True,
        )


def _interrupt_when(telemetry: Path, rule: str, stop: threading.Event) -> None:
    """Once the session writing ``telemetry`` has published its first part (its loop runs,
    the e-stop's signal handlers are in place), SIGINT the process running ``rule``'s
    script: the operator's Ctrl-C on the rig."""
    while not stop.is_set() and not any(telemetry.glob("part-*.parquet")):
        time.sleep(0.01)
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            command = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if f".{rule}.py" in command:  # Snakemake's copy of the rule's script
            with contextlib.suppress(OSError):
                os.kill(int(proc.name), signal.SIGINT)


def test_a_rig_job_that_fails_keeps_its_recorded_trials_and_the_rerun_runs_the_rest(tmp_path):
    """Sessions recorded first into the append-only raw folder (the twin standing in for
    the rig: hardware.raw_sessions_on_twin). The trials job is interrupted during its
    second trial and fails; Snakemake deletes the failed job's output, not the raw folder:
    the first trial's files stay as they were. The rerun imports that trial instead of
    repeating it, keeps the interrupted attempt aside, and runs the rest."""
    _tiny_upstream(tmp_path)
    raw = tmp_path / "rig"
    config = {
        "study": {"subjects": ["S04"], "tasks": ["ok_gesture"]},
        "sessions": SHORT_SESSIONS,
        "hardware": {"raw_sessions": str(raw), "raw_sessions_on_twin": True},
    }
    trials = "results/subjects/S04/ok_gesture/trials"
    arm = raw / "S04" / "ok_gesture" / "right"
    run(["results/subjects/S04/ok_gesture/adapted"], config=config, workdir=tmp_path,
        allowed_rules=SUBJECT_RULES)  # fmt: skip
    assert (arm / "demo" / "summary.json").is_file()  # the demonstration, recorded first
    stop = threading.Event()
    interrupter = threading.Thread(
        target=_interrupt_when, args=(arm / "assisted_1" / "telemetry", "subject_trials", stop)
    )
    interrupter.start()
    try:
        with pytest.raises(Exception):  # noqa: B017 (Snakemake raises its own error types)
            run([trials], config=config, workdir=tmp_path, allowed_rules=SUBJECT_RULES)
    finally:
        stop.set()
        interrupter.join()
    assert not (tmp_path / trials).exists()  # Snakemake removed the failed job's output
    first = arm / "familiarisation_1"
    kept = {path: path.stat().st_mtime_ns for path in first.rglob("*") if path.is_file()}
    assert first / "summary.json" in kept and first / "human.parquet" in kept
    assert (arm / "assisted_1").is_dir()  # the interrupted attempt, as far as it got

    run([trials], config=config, workdir=tmp_path, allowed_rules=SUBJECT_RULES)
    assert {path: path.stat().st_mtime_ns for path in kept} == kept  # imported, not rerun
    out = tmp_path / trials / "right"
    for label in ("familiarisation_1", "assisted_1", "assisted_2"):
        summary = json.loads((out / label / "summary.json").read_text())
        assert summary["stop_reason"] == "end_of_session"
        assert summary == json.loads((arm / label / "summary.json").read_text())
    # The interrupted attempt, kept aside: the e-stop ended it while its loop ran.
    assert list(arm.glob("*.attempt-*")) == [arm / "assisted_1.attempt-1"]
    aside = json.loads((arm / "assisted_1.attempt-1" / "summary.json").read_text())
    assert aside["stop_reason"] == "estop"
    log = (tmp_path / "results/logs/subjects/S04/ok_gesture/trials.log").read_text()
    assert f"familiarisation_1: end_of_session (imported from {first})" in log


def test_the_plan_names_a_rule_that_runs_without_a_benchmark(tmp_path):
    snakefile = tmp_path / "Snakefile"
    snakefile.write_text(
        "rule all:\n    input: 'b.txt'\n"
        "rule first:\n    output: 'a.txt'\n    benchmark: 'results/benchmarks/first.tsv'\n"
        "    shell: 'touch {output}'\n"
        "rule second:\n    input: 'a.txt'\n    output: 'b.txt'\n    shell: 'touch {output}'\n"
    )
    planned, without = benchmarked_jobs(["all"], workdir=tmp_path, snakefile=snakefile)
    assert without == ["second"]
    assert [(job.rule, job.benchmark, job.after) for job in planned] == [
        ("first", "results/benchmarks/first.tsv", ())
    ]


def test_every_rule_of_the_study_that_runs_something_writes_a_benchmark(tmp_path):
    targets = ["all", "paper_figures", "twin_effects", "sweep"]
    planned, without = benchmarked_jobs(targets, workdir=tmp_path)
    assert without == []
    assert len({job.benchmark for job in planned}) == len(planned)  # one file per job
    assert all(job.benchmark.startswith("results/benchmarks/") for job in planned)
    assert {"meta_train", "subject_trials", "subject_ablation", "sweep"} <= {
        job.rule for job in planned
    }


def test_lint_has_nothing_but_the_accepted_advice():
    lints = lint()
    assert lints["rules"], "expected at least the accepted deployment advice"
    assert unaccepted_lints(lints) == []


def test_lint_catches_a_real_problem(tmp_path):
    snakefile = tmp_path / "Snakefile"
    snakefile.write_text(
        'rule bad:\n    input: "a.txt"\n    output: "b.txt"\n    shell: "cp {input[0]} {output}"\n'
    )
    (tmp_path / "a.txt").write_text("x")
    problems = unaccepted_lints(lint(snakefile))
    assert any("log" in problem.lower() for problem in problems), problems


def _failure_message(**kwargs) -> str:
    with pytest.raises(Exception) as raised:
        dry_run(["all"], **kwargs)
    return str(raised.value)


def test_broken_config_names_file_and_key(tmp_path):
    configfile = tmp_path / "broken.yaml"
    configfile.write_text(yaml.safe_dump({"study": {"subjects": "everyone"}}))
    message = _failure_message(configfiles=[configfile], workdir=tmp_path)
    assert str(configfile) in message and "study.subjects" in message, message


def test_misspelt_config_key_is_named(tmp_path):
    message = _failure_message(config={"figures": {"dpii": 300}}, workdir=tmp_path)
    assert "config/config.yaml + --config: figures: " in message and "dpii" in message, message


def test_dataset_settings_that_cannot_split_are_named(tmp_path):
    config = {"dataset": {"window": 50, "min_samples": 100}}
    message = _failure_message(config=config, workdir=tmp_path)
    assert "--config: dataset.min_samples is 100" in message and "at least 203" in message, message


def test_broken_task_table_names_file_and_key(tmp_path, tasks_document, write_yaml):
    tasks_document["tasks"][7]["load"]["mass_kg"] = "heavy"
    broken = write_yaml(tasks_document)
    message = _failure_message(config={"catalogue": {"tasks": str(broken)}}, workdir=tmp_path)
    assert f"{broken}: tasks[7].load.mass_kg: 'heavy' is not of type 'number'" in message, message


def test_broken_cohort_table_names_file_and_key(tmp_path):
    broken = tmp_path / "subjects.tsv"
    broken.write_text(
        COHORT_FILE.read_text().replace("S03\tevaluation\tfemale", "S03\tevaluation\tf")
    )
    message = _failure_message(config={"catalogue": {"cohort": str(broken)}}, workdir=tmp_path)
    assert f"{broken}: row 4 (S03).sex: " in message, message


def test_small_study_runs_and_reruns_identically(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    for workdir in (first, second):
        workdir.mkdir()
        run(["all"], cores=2, config=SMALL_STUDY, workdir=workdir)
    results = first / "results"
    profile = json.loads((results / "subjects/S02/profile.json").read_text())
    assert [(g["task"], g["arm"]) for g in profile["gravity"]] == [
        ("ok_gesture", "right"),
        ("lift_water_bucket_20kg", "right"),
        ("lift_water_bucket_20kg", "left"),
    ]
    store = json.loads((results / "mlflow/store.ready").read_text())
    assert set(store["experiments"]) >= {"meta_training", "sweeps", "evaluation"}
    assert (results / "mlflow/mlflow.db").stat().st_size > 0
    produced = sorted(
        path.relative_to(results)
        for path in results.rglob("*")
        if path.is_file()
        and "logs" not in path.relative_to(results).parts
        and path.suffix
        in {".csv", ".tex", ".json", ".png", ".pdf", ".npz", ".parquet", ".gif", ".md", ".xml"}
    )
    assert Path("figures/cohort.png") in produced and Path("tables/task_catalogue.tex") in produced
    index = pd.read_csv(results / "motion/index.csv")
    assert sorted(index["clip"]) == [
        "P01-ok_gesture-00",
        "P01-wave_hello-00",
        "S02-ok_gesture-00",
        "S02-wave_hello-00",
        "backflip",
    ]
    assert Path("motion/quicklook_real.png") in produced
    assert Path("retarget/cmu_asfamc/backflip.parquet") in produced
    assert Path("retarget/quicklook/cmu_asfamc/backflip.gif") in produced
    assert Path("retarget/quicklook/cmu_asfamc/backflip_elbow.png") in produced
    assert Path("retarget/synthetic/P01-wave_hello-00.parquet") in produced
    for accuracy in (
        "retarget/accuracy.csv",
        "retarget/accuracy.json",
        "figures/retarget_accuracy.png",
    ):
        assert Path(accuracy) in produced  # and below: identical in the rerun
    table = pd.read_csv(results / "retarget/accuracy.csv")
    assert sorted(zip(table["source"], table["clip"], strict=True)) == [
        ("cmu_asfamc", "backflip"),
        *[("synthetic", clip) for clip in sorted(index["clip"]) if clip != "backflip"],
    ]
    summary = json.loads((results / "retarget/accuracy.json").read_text())
    assert summary["sources"]["synthetic"]["clips"] == 4
    assert set(summary["sources"]["cmu_asfamc"]["bounds"]) == {"worst_rms_deg"}
    assert isinstance(summary["bounds_met"], bool)
    assert Path("figures/dataset_distributions.png") in produced
    assert sorted(p for p in produced if p.parts[0] == "dataset") == [
        Path("dataset/datacard.md"),
        Path("dataset/manifest.json"),
        Path("dataset/shards/evaluation/ok_gesture.parquet"),
        Path("dataset/shards/evaluation/wave_hello.parquet"),
        Path("dataset/shards/meta_train/wave_hello.parquet"),
        Path("dataset/trajectories.parquet"),
    ]
    manifest = json.loads((results / "dataset/manifest.json").read_text())
    assert manifest["dropped_counts"]["no_task_label"] == 2  # the backflip has no task
    assert manifest["normalisation"]["computed_from"] == "meta_train"
    for relative in produced:  # the dataset's shards and manifest too
        assert filecmp.cmp(results / relative, second / "results" / relative, shallow=False), (
            relative
        )
    log = (results / "logs/catalogue/cohort_summary.log").read_text()
    assert "rule cohort_summary: done" in log
    # Every job that ran wrote Snakemake's benchmark, and the time budget reads them all.
    planned, without_benchmark = benchmarked_jobs(["all"], config=SMALL_STUDY, workdir=first)
    assert without_benchmark == [] and len(planned) > 15
    plan = {job.benchmark: PlannedJob(job.rule, job.threads, job.after) for job in planned}
    timed, missing = read_run(plan, first)
    assert missing == [] and len(timed) == len(planned)
    assert all(job.benchmark.startswith("results/benchmarks/") for job in timed)
    chain = critical_path(timed, plan)
    assert chain and chain[0].start_s < chain[-1].start_s


def test_a_bad_recording_fails_its_rule_with_a_reason_and_no_output(tmp_path):
    truncated = tmp_path / "truncated.amc"
    amc = (REPO_ROOT / "resources/cmu_asfamc_gsimchoni/backflip.amc").read_text()
    truncated.write_text(amc[: len(amc) // 2].rsplit("\n", 3)[0] + "\n")
    entry = dict(SMALL_STUDY["motion"]["real"][0], path=str(truncated), clip="truncated")
    config = {
        "motion": {"synthetic": {"performers": ["S01"], "tasks": ["ok_gesture"]}, "real": [entry]},
        "retarget": {"quicklook": []},
    }
    with pytest.raises(Exception):  # noqa: B017 (Snakemake raises its own error types)
        run(["results/motion/cmu_asfamc/truncated.npz"], config=config, workdir=tmp_path)
    assert not (tmp_path / "results/motion/cmu_asfamc/truncated.npz").exists()
    last = (tmp_path / "results/logs/motion/cmu_asfamc/truncated.log").read_text().splitlines()[-1]
    assert "FAILED: InputError: " in last and str(truncated) in last, last


def test_a_failing_clip_fails_its_performer_job_with_nothing_left_behind(tmp_path):
    config = {
        "motion": {
            "synthetic": {"performers": ["S01"], "tasks": ["ok_gesture", "wave_hello"]},
            "real": [],
        },
        "video": {"clips": []},
        "retarget": {"quicklook": []},
    }
    motion = tmp_path / "results/motion/synthetic"
    run(["results/motion/synthetic/S01-wave_hello-00.npz"], config=config, workdir=tmp_path)
    broken = motion / "S01-wave_hello-00.npz"  # the second clip: the first is written first
    broken.write_bytes(broken.read_bytes()[:200])
    with pytest.raises(Exception):  # noqa: B017 (Snakemake raises its own error types)
        run(["retarget_synthetic"], config=config, workdir=tmp_path)
    assert not list((tmp_path / "results/retarget").rglob("*.npz"))
    assert not list((tmp_path / "results/retarget").rglob("*.parquet"))
    log = (tmp_path / "results/logs/retarget/synthetic/S01.log").read_text()
    assert "[1/2] results/motion/synthetic/S01-ok_gesture-00.npz" in log  # retargeted, then removed
    last = log.strip().splitlines()[-1]
    assert "FAILED: ClipRetargetError: results/motion/synthetic/S01-wave_hello-00.npz" in last, last


def test_video_rules_make_a_clip_and_a_contact_sheet(tmp_path):
    demo = {
        "clip": "demo",
        "path": "resources/video_sports2d/demo.mp4",
        "performer": "jumper",
        "follow": {"rule": "largest", "region": [0.1, 0.0, 0.7, 0.55]},
    }
    corrupt_video = tmp_path / "corrupt.mp4"
    corrupt_video.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(4000))
    corrupt = {"clip": "corrupt", "path": str(corrupt_video), "performer": "nobody"}
    config = {"video": {"clips": [demo, corrupt]}, "retarget": {"quicklook": []}}
    run(
        ["results/motion/video/demo.npz", "results/video/demo/contact_sheet.png"],
        config=config,
        workdir=tmp_path,
    )
    clip = read_clip(tmp_path / "results/motion/video/demo.npz")
    assert clip.meta.source_format == "video" and clip.fps == 30.0
    assert clip.meta.source_file == "resources/video_sports2d/demo.mp4"
    assert (tmp_path / "results/video/demo/contact_sheet.png").stat().st_size > 10_000
    with pytest.raises(Exception):  # noqa: B017 (Snakemake raises its own error types)
        run(["results/video/corrupt/landmarks.npz"], config=config, workdir=tmp_path)
    assert not (tmp_path / "results/video/corrupt/landmarks.npz").exists()
    log = (tmp_path / "results/logs/video/corrupt/landmarks.log").read_text().strip()
    assert str(corrupt_video) in log.splitlines()[-1], log[-500:]


def test_a_bad_follow_rule_is_named_at_planning(tmp_path):
    clip = {
        "clip": "demo",
        "path": "resources/video_sports2d/demo.mp4",
        "performer": "jumper",
        "follow": {"region": [0.7, 0.0, 0.1, 0.5]},
    }
    message = _failure_message(config={"video": {"clips": [clip]}}, workdir=tmp_path)
    assert "video.clips[0].follow: region must be" in message, message


def test_dry_run_twin_effects_plans_every_condition_for_its_units(tmp_path):
    config = {"twin_effects": {"subjects": ["S01", "S02"], "tasks": ["ok_gesture"]}}
    jobs = dry_run(["twin_effects"], config=config, workdir=tmp_path)
    effects = sorted(o for job in jobs if job.rule == "twin_effect" for o in job.outputs)
    assert len(effects) == 2 * len(CONDITIONS)
    assert "results/effects/S01/ok_gesture/idealised" in effects
    assert "twin_effects" not in rules_of(dry_run(["all"], workdir=tmp_path))
    twin_effect = next(job for job in jobs if job.rule == "twin_effect")
    assert any(path.endswith("config/twin.yaml") for path in twin_effect.inputs)


def test_the_ablations_are_planned_by_paper_figures_and_not_by_all(tmp_path):
    config = {"study": {"subjects": ["S01"], "tasks": ["ok_gesture", "carry_water_pack_6kg"]}}
    jobs = dry_run(["paper_figures"], config=config, workdir=tmp_path)
    ablations = sorted(o for job in jobs if job.rule == "subject_ablation" for o in job.outputs)
    assert len(ablations) == 2 * len(ABLATION_CONDITIONS)
    assert "results/subjects/S01/ok_gesture/ablation/gravity_only" in ablations
    table = next(job for job in jobs if job.rule == "ablation")
    assert "results/tables/ablation.csv" in table.outputs
    assert "results/subjects/S01/ok_gesture/physiology" in table.inputs
    pretrain = next(job for job in jobs if job.rule == "subject_ablation")
    assert "results/train/pretraining/model.pt" in pretrain.inputs
    planned = rules_of(dry_run(["all"], config=config, workdir=tmp_path))
    assert "subject_ablation" not in planned and "ablation" not in planned


def test_evaluate_reads_the_real_recordings_without_a_task(tmp_path):
    jobs = dry_run(["evaluate"], workdir=tmp_path)
    (evaluate,) = [job for job in jobs if job.rule == "evaluate"]
    assert "results/retarget/pyomeca_c3d/boxlift.parquet" in evaluate.inputs
    assert "results/motion/video/sports2d_demo.npz" in evaluate.inputs
    # The baselines are scored apart, from the pretrained network alone, on the same data.
    (baselines,) = [job for job in jobs if job.rule == "evaluate_baselines"]
    assert "results/evaluation/baselines.parquet" in evaluate.inputs
    assert "results/train/meta_training/model.pt" not in baselines.inputs
    assert set(baselines.inputs) - {"results/train/pretraining/model.pt"} <= set(evaluate.inputs)
    off = dry_run(["evaluate"], config={"evaluation": {"real_recordings": False}}, workdir=tmp_path)
    (evaluate,) = [job for job in off if job.rule == "evaluate"]
    assert not any(path.startswith("results/retarget/") for path in evaluate.inputs)


def test_a_task_can_perform_a_real_recording_on_the_twin(tmp_path):
    config = {
        "study": {"subjects": ["S01"], "tasks": ["ok_gesture", "dumbbell_lift"]},
        "sessions": {"recorded_intent": {"dumbbell_lift": "pyomeca_c3d/boxlift"}},
    }
    jobs = dry_run(["study_sessions"], config=config, workdir=tmp_path)
    recorded = "results/retarget/pyomeca_c3d/boxlift.parquet"
    for rule in ("subject_demo", "subject_trials", "subject_unassisted"):
        for job in (j for j in jobs if j.rule == rule):
            performs = recorded in job.inputs
            assert performs == ("/dumbbell_lift/" in job.outputs[0]), (rule, job)
    unknown = {"sessions": {"recorded_intent": {"ok_gesture": "pyomeca_c3d/nothing"}}}
    message = _failure_message(config=unknown, workdir=tmp_path)
    assert "sessions.recorded_intent.ok_gesture" in message and "pyomeca_c3d/boxlift" in message
