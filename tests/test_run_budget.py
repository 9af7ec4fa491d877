"""The time budget from Snakemake's benchmark files (exoadapt.run_budget)."""

from __future__ import annotations

import json
import os

import pytest

from exoadapt.errors import InputError
from exoadapt.run_budget import (
    README_END,
    README_START,
    PlannedJob,
    budget_rows,
    core_use,
    critical_path,
    lanes,
    read_benchmark,
    read_run,
    replace_readme_section,
    stage_markdown,
    summarise,
    write_report,
)

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time"
T0 = 1_800_000_000.0  # a Unix time for the fake run's first start


def write_benchmark(root, name, start, wall, cpu="1.5", rss="120.0"):
    path = root / "results/benchmarks" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"{HEADER}\n{wall}\t0:00:00\t{rss}\t1\t1\t1\t0\t0\t50\t{cpu}\n")
    os.utime(path, (T0 + start + wall, T0 + start + wall))  # written when the job ends
    return f"results/benchmarks/{name}"


@pytest.fixture
def fake_run(tmp_path):
    """Two cores. a (10 s) then b (30 s) and c (5 s) side by side; d after b and c (10 s);
    e (2 threads, 4 s) after d. The longest chain is a-b-d-e (54 s); the run 54 s."""
    files = {
        "a": write_benchmark(tmp_path, "motion/a.tsv", 0, 10),
        "b": write_benchmark(tmp_path, "train/b.tsv", 10, 30),
        "c": write_benchmark(tmp_path, "subjects/S01/c.tsv", 10, 5, cpu="NA", rss="NA"),
        "d": write_benchmark(tmp_path, "train/evaluate.tsv", 40, 10),
        "e": write_benchmark(tmp_path, "analysis/e.tsv", 50, 4),
    }
    plan = {
        files["a"]: PlannedJob("make_a", 1, ()),
        files["b"]: PlannedJob("meta_train", 1, (files["a"],)),
        files["c"]: PlannedJob("subject_demo", 1, (files["a"],)),
        files["d"]: PlannedJob("evaluate", 1, (files["b"], files["c"])),
        files["e"]: PlannedJob("paper_tables", 2, (files["d"],)),
    }
    return tmp_path, plan, files


def test_jobs_are_placed_in_time_from_their_files(fake_run):
    root, plan, _ = fake_run
    jobs, missing = read_run(plan, root)
    assert missing == []
    by_rule = {job.rule: job for job in jobs}
    assert by_rule["make_a"].start_s == pytest.approx(0.0)
    assert by_rule["meta_train"].start_s == pytest.approx(10.0)
    assert by_rule["paper_tables"].end_s == pytest.approx(54.0)
    assert by_rule["subject_demo"].cpu_s is None and by_rule["subject_demo"].max_rss_mb is None
    assert by_rule["evaluate"].stage == "evaluation"  # a stage of its own in train/
    assert by_rule["meta_train"].stage == "training"
    assert by_rule["subject_demo"].stage == "sessions"


def test_only_files_of_the_last_run_count(fake_run):
    root, plan, files = fake_run
    jobs, missing = read_run(plan, root, since=T0 + 30)  # a, c ended before
    assert sorted(job.rule for job in jobs) == ["evaluate", "meta_train", "paper_tables"]
    assert sorted(missing) == sorted([files["a"], files["c"]])
    (root / files["e"]).unlink()
    jobs, missing = read_run(plan, root)
    assert files["e"] in missing and len(jobs) == 4


def test_core_use_counts_the_time_every_core_is_taken(fake_run):
    root, plan, _ = fake_run
    jobs, _ = read_run(plan, root)
    full, mean = core_use(jobs, cores=2)
    # Both cores: 10-15 s (b and c) and 50-54 s (e's two threads): 9 s of 54.
    assert full == pytest.approx(9 / 54)
    # Thread-seconds in use: 10 + 30 + 5 + 10 + 2 * 4 = 63 over 54 s.
    assert mean == pytest.approx(63 / 54)


def test_the_critical_path_is_the_longest_chain_of_dependencies(fake_run):
    root, plan, _ = fake_run
    jobs, _ = read_run(plan, root)
    chain = critical_path(jobs, plan)
    assert [job.rule for job in chain] == ["make_a", "meta_train", "evaluate", "paper_tables"]
    # A job that ends late but waits for nothing long is not on it.
    assert "subject_demo" not in [job.rule for job in chain]
    summary = summarise(jobs, plan, 2, [])
    assert summary.critical_path_min == pytest.approx(54 / 60)
    assert summary.wall_min == pytest.approx(54 / 60)


def test_budget_rows_add_wall_and_cpu_per_stage_and_rule(fake_run):
    root, plan, _ = fake_run
    jobs, _ = read_run(plan, root)
    stages = {row.name: row for row in budget_rows(jobs, "stage")}
    assert [row.name for row in budget_rows(jobs, "stage")] == [
        "motion",
        "training",
        "evaluation",
        "sessions",
        "figures and tables",
    ]
    assert stages["training"].wall_min == pytest.approx(30 / 60)
    assert stages["sessions"].cpu_min == 0.0  # no sample: counted as nothing, not guessed
    assert stages["motion"].peak_rss_mb == pytest.approx(120.0)
    rules = budget_rows(jobs, "rule")
    assert rules[0].name == "meta_train"  # the most wall time first


def test_lanes_never_put_two_jobs_on_one_core_at_once(fake_run):
    root, plan, _ = fake_run
    jobs, _ = read_run(plan, root)
    placed = lanes(jobs, cores=2)
    assert len(placed[next(j.benchmark for j in jobs if j.threads == 2)]) == 2
    for first in jobs:
        for second in jobs:
            if first is second or not set(placed[first.benchmark]) & set(placed[second.benchmark]):
                continue
            assert first.end_s <= second.start_s + 1e-9 or second.end_s <= first.start_s + 1e-9


def test_report_files_and_readme_section(fake_run):
    root, plan, _ = fake_run
    jobs, _ = read_run(plan, root)
    summary = summarise(jobs, plan, 2, [])
    out = root / "results/benchmarks/report"
    write_report(jobs, plan, summary, out)
    for name in ("stages.csv", "rules.csv", "jobs.csv", "summary.json", "gantt.png"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["critical_path"] == [
        "make_a",
        "meta_train",
        "evaluate",
        "paper_tables",
    ]
    table = stage_markdown(budget_rows(jobs, "stage"), summary)
    assert "| training | 1 | 0.5 |" in table
    assert "make_a → meta_train → evaluate → paper_tables" in table
    readme = f"# Title\n\nbefore\n{README_START}\nold table\n{README_END}\nafter\n"
    updated = replace_readme_section(readme, table)
    assert "old table" not in updated and table in updated
    assert updated.startswith("# Title\n\nbefore\n") and updated.endswith(f"{README_END}\nafter\n")
    with pytest.raises(InputError, match="time-budget section"):
        replace_readme_section("# no markers\n", table, "README.md")


def test_a_malformed_benchmark_file_is_named(tmp_path):
    empty = tmp_path / "empty.tsv"
    empty.write_text(f"{HEADER}\n")
    with pytest.raises(InputError, match=r"empty\.tsv: benchmark file without a record"):
        read_benchmark(empty)
    foreign = tmp_path / "foreign.tsv"
    foreign.write_text("a\tb\n1\t2\n")
    with pytest.raises(InputError, match=r"foreign\.tsv: not a Snakemake benchmark"):
        read_benchmark(foreign)
    garbled = tmp_path / "garbled.tsv"
    garbled.write_text(f"{HEADER}\nfast\t0\t1\t1\t1\t1\t0\t0\t1\t1\n")
    with pytest.raises(InputError, match=r"garbled\.tsv: non-numeric"):
        read_benchmark(garbled)
