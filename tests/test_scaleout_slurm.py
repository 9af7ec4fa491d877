"""The workflow and a sweep through a real SLURM (make test-slurm starts a single-node one):
a reduced `all` and a tiny training with --executor slurm give the same files as a local
run, and a Hydra grid sweep runs its trials as SLURM jobs through the submitit launcher.
Both check that the jobs really went through SLURM (their ids in the logs and in SLURM's
completed-job record) and that the training jobs asked SLURM for a GPU and were given
one (the test node's stand-in GPUs, tools/slurm.sh), then trained on the CPU and said so."""

from __future__ import annotations

import filecmp
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from test_meta_train import dataset, run_tiny_sweep  # noqa: F401 (dataset: a fixture)

from exoadapt.paths import REPO_ROOT
from exoadapt.workflow_api import run

pytestmark = pytest.mark.slurm

JOB_RECORD = REPO_ROOT / ".slurm" / "jobcomp.log"  # jobcomp/filetxt (tools/slurm.sh)
# Five meta-training tasks besides the evaluation one: enough for the tiny experiment's
# meta-batches of three and its two held-out tasks.
TASKS = ["ok_gesture", "wave_hello", "thumbs_up", "salute", "beckon", "raise_hand"]
REDUCED = {
    "study": {"subjects": ["S02"], "tasks": ["ok_gesture"]},
    "motion": {"synthetic": {"performers": ["S02", "P01"], "tasks": TASKS}, "real": []},
    "video": {"clips": [], "multiview": []},
    "retarget": {"quicklook": []},
    "train": {"in_all": False, "experiment": "tiny", "pretrain_experiment": "tiny"},
}
TARGETS = ["all", "results/train/meta_training/metrics.json"]  # pretrain, then meta_train
TRAINING_RULES = {"pretrain", "meta_train"}  # the profile gives them gpu: 1
UNSEEN_GPU = "training on the CPU though this job was given GPUs"
COMPARED = {".csv", ".tex", ".json", ".png", ".pdf", ".npz", ".parquet", ".md", ".xml"}


@pytest.fixture(scope="module", autouse=True)
def cluster():
    if shutil.which("sinfo") is None:
        pytest.fail("no SLURM here: run `make test-slurm`, which installs and starts one")
    state = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
    if state.returncode != 0 or not re.search(r"idle|mixed|allocated", state.stdout):
        pytest.fail(f"SLURM is not up (`tools/slurm.sh start`): {state.stderr.strip()}")


def completed_jobs() -> dict[str, str]:
    """SLURM's record of finished jobs: job id (and, for an array's task, also
    ``<array id>_<task>``) -> state."""
    if not JOB_RECORD.is_file():
        return {}
    record = {}
    for line in JOB_RECORD.read_text().splitlines():
        fields = dict(item.split("=", 1) for item in line.split() if "=" in item)
        if "JobId" in fields:
            record[fields["JobId"]] = fields.get("JobState", "")
            if fields.get("ArrayJobId") and fields.get("ArrayTaskId"):
                task = f"{fields['ArrayJobId']}_{fields['ArrayTaskId']}"
                record[task] = fields.get("JobState", "")
    return record


def recorded(jobs: set[str], wait_s: float = 60.0) -> dict[str, str]:
    """The record's states of ``jobs``, once SLURM has written them all (it writes a job's
    line when the job ends, which may be just after its caller saw the results)."""
    deadline = time.monotonic() + wait_s
    while True:
        record = completed_jobs()
        if jobs <= set(record) or time.monotonic() > deadline:
            return {job: record.get(job, "missing") for job in jobs}
        time.sleep(1.0)


def gpu_request(job: str) -> str:
    """What the job asked SLURM for in GPUs (``TresPerJob``, ``TresPerNode``), as
    ``scontrol`` shows a finished job (kept for MinJobAge); "" if none."""
    shown = subprocess.run(
        ["scontrol", "show", "job", "-o", job], capture_output=True, text=True, check=True
    ).stdout
    fields = dict(item.split("=", 1) for item in shown.split() if "=" in item)
    return ",".join(
        fields[name] for name in ("TresPerJob", "TresPerNode") if "gpu" in fields.get(name, "")
    )


def outputs(results: Path) -> list[Path]:
    return sorted(
        path.relative_to(results)
        for path in results.rglob("*")
        if path.is_file()
        and "logs" not in path.relative_to(results).parts
        and "mlflow" not in path.relative_to(results).parts
        and path.suffix in COMPARED
    )


def test_a_reduced_all_on_slurm_equals_a_local_run(tmp_path):
    on_slurm, local = tmp_path / "slurm", tmp_path / "local"
    for folder in (on_slurm, local):
        folder.mkdir()
    (on_slurm / "config.yaml").write_text(yaml.safe_dump(REDUCED))
    command = [
        str(Path(sys.executable).parent / "snakemake"),
        "--profile",
        str(REPO_ROOT / "profiles/slurm"),
        "--snakefile",
        str(REPO_ROOT / "Snakefile"),
        "--directory",
        str(on_slurm),
        "--configfile",
        str(on_slurm / "config.yaml"),
        "--slurm-no-account",  # no accounting database on the test cluster
        "--slurm-status-command",
        "squeue",
        "--slurm-init-seconds-before-status-checks",
        "2",
        *TARGETS,
    ]
    done = subprocess.run(command, cwd=REPO_ROOT, capture_output=True, text=True, timeout=1500)
    log = done.stdout + done.stderr
    assert done.returncode == 0, log[-4000:]
    run(TARGETS, cores=2, config=REDUCED, workdir=local)

    # Every job but the local `all` went through SLURM, and SLURM saw each one complete.
    submitted = dict(re.findall(r"submitted with SLURM jobid (\d+) \(log: \S*/rule_(\w+)/", log))
    assert len(submitted) >= 10 and set(submitted.values()) >= TRAINING_RULES, log[-2000:]
    states = recorded(set(submitted))
    assert set(states.values()) == {"COMPLETED"}, states
    # The training jobs, and only they, asked for a GPU and got one they could not use.
    for job, rule in submitted.items():
        assert (gpu_request(job) == "gres:gpu:1") is (rule in TRAINING_RULES), (rule, job)
    for name in ("meta_train", "pretrain"):
        assert UNSEEN_GPU in (on_slurm / f"results/logs/train/{name}.log").read_text()
        assert UNSEEN_GPU not in (local / f"results/logs/train/{name}.log").read_text()

    produced = outputs(on_slurm / "results")
    assert produced == outputs(local / "results")
    assert Path("dataset/manifest.json") in produced and Path("figures/cohort.png") in produced
    assert Path("train/meta_training/metrics.json") in produced
    for relative in produced:
        assert filecmp.cmp(
            on_slurm / "results" / relative, local / "results" / relative, shallow=False
        ), relative


def test_a_sweep_runs_its_trials_as_slurm_jobs(tmp_path, dataset):  # noqa: F811
    """The grid sweep of config/train/sweep/grid.yaml, two trials, launched by Hydra's
    submitit launcher (config/train/hydra/launcher/slurm.yaml) on the tiny network."""
    run_tiny_sweep(
        tmp_path,
        dataset,
        "hydra/launcher=slurm",
        "hydra.launcher.mem_gb=2",
        "hydra.launcher.timeout_min=20",
        timeout=900,
    )
    summary = json.loads((tmp_path / "results/train/sweeps/best.json").read_text())
    assert summary["trials"] == 2
    # submitit's folders are named by SLURM job id, an array's tasks <array id>_<task>;
    # SLURM's record lists each task completed.
    folders = [p.name for p in tmp_path.rglob(".submitit/*") if p.is_dir()]
    tasks = {name for name in folders if re.fullmatch(r"\d+_\d+", name)}
    assert len(tasks) == 2, folders
    states = recorded(tasks)
    assert set(states.values()) == {"COMPLETED"}, states
    # Each trial asked for the launcher config's one GPU per node.
    assert {gpu_request(task) for task in tasks} == {"gres:gpu:1"}, tasks
