"""The study's time budget, from the benchmark file Snakemake writes for every job.

Every rule that runs something has a ``benchmark:`` under ``results/benchmarks/`` (the
path of its log, ``.tsv`` for ``.log``): Snakemake's own record of the job's wall time,
CPU time and peak memory. This module reads the files of the last run, joins them to the
workflow's plan (which job waits for which, from ``exoadapt.workflow_api``), and reports

- per stage and per rule: jobs, wall time, CPU time, peak resident memory;
- the critical path: the chain of jobs, each waiting for the one before, whose wall times
  add up to the longest; no number of cores makes the run shorter than it;
- how busy the cores were: the share of the run's wall time in which the running jobs'
  threads filled every core, and the mean number of cores in use;
- a Gantt chart of the jobs on the cores (``gantt.png``), the critical path outlined.

``make budget`` writes them to ``results/benchmarks/report/`` and the stage table into
the README between its time-budget markers.

Caveats, both Snakemake's: a job's start is its benchmark file's modification time less
its wall time (the file is written when the job ends); CPU time is sampled, every 0.5 s
for a job's first 15 s and then every 30 s, so a long job's last seconds of CPU are not
in it. Snakemake's own scheduling (its main process) is in no job's benchmark.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from itertools import pairwise
from pathlib import Path

from exoadapt.errors import InputError

BENCHMARK_ROOT = Path("results/benchmarks")
REPORT_DIR = BENCHMARK_ROOT / "report"
README_START = "<!-- time-budget:start (make budget) -->"
README_END = "<!-- time-budget:end -->"

# A stage is the benchmark's first folder (its log's), but for the rules that are a stage
# of their own within a folder.
FOLDER_STAGES = {
    "catalogue": "catalogue",
    "motion": "motion",
    "video": "video",
    "models": "retargeting",
    "retarget": "retargeting",
    "dataset": "dataset",
    "train": "training",
    "subjects": "sessions",
    "analysis": "figures and tables",
    "effects": "twin effects",
}
RULE_STAGES = {
    "evaluate": "evaluation",
    "evaluate_baselines": "evaluation",
    "subject_ablation": "ablations",
    "ablation": "ablations",
}
STAGE_ORDER = (
    "catalogue",
    "motion",
    "video",
    "retargeting",
    "dataset",
    "training",
    "evaluation",
    "sessions",
    "ablations",
    "twin effects",
    "figures and tables",
)


@dataclass(frozen=True)
class JobTiming:
    """One job of the run, from its benchmark file."""

    benchmark: str  # the file, relative to the working directory
    rule: str
    stage: str
    threads: int
    start_s: float  # from the run's first job start
    wall_s: float
    cpu_s: float | None  # None where Snakemake could not sample it (a job under 0.5 s)
    max_rss_mb: float | None

    @property
    def end_s(self) -> float:
        return self.start_s + self.wall_s


@dataclass(frozen=True)
class PlannedJob:
    """A benchmarked job of the plan: its rule, threads and the jobs it waits for."""

    rule: str
    threads: int
    after: tuple[str, ...]


def stage_of(rule: str, benchmark: str) -> str:
    if rule in RULE_STAGES:
        return RULE_STAGES[rule]
    parts = Path(benchmark).parts
    try:
        folder = parts[parts.index("benchmarks") + 1]
    except (ValueError, IndexError):
        folder = parts[0]
    return FOLDER_STAGES.get(folder, folder)


def _number(text: str) -> float | None:
    if text.strip() in ("NA", ""):
        return None
    return float(text)


def read_benchmark(path: Path) -> tuple[float, float | None, float | None, float]:
    """(wall s, CPU s or None, peak RSS MB or None, the file's modification time) of one
    Snakemake benchmark file (the last repeat when it holds several)."""
    try:
        lines = [line for line in path.read_text().splitlines() if line.strip()]
    except (OSError, UnicodeDecodeError) as failure:
        raise InputError(path, f"unreadable benchmark file ({failure})") from None
    if len(lines) < 2:
        raise InputError(path, "benchmark file without a record (a header and a row)")
    header, row = lines[0].split("\t"), lines[-1].split("\t")
    missing = [column for column in ("s", "max_rss", "cpu_time") if column not in header]
    if missing:
        raise InputError(path, f"not a Snakemake benchmark file: no column {missing}")
    if len(row) < len(header):
        raise InputError(path, f"record has {len(row)} fields, the header {len(header)}")
    fields = dict(zip(header, row, strict=False))
    try:
        wall = float(fields["s"])
        cpu, rss = _number(fields["cpu_time"]), _number(fields["max_rss"])
    except ValueError as failure:
        raise InputError(path, f"non-numeric field ({failure})") from None
    if not (math.isfinite(wall) and wall >= 0):
        raise InputError(path, f"wall time {wall} s is not a non-negative number", "s")
    return wall, cpu, rss, path.stat().st_mtime


def read_run(
    plan: Mapping[str, PlannedJob], workdir: Path = Path("."), since: float | None = None
) -> tuple[list[JobTiming], list[str]]:
    """The jobs of the plan that have a benchmark file (ended at or after ``since``, a
    Unix time, when given), starts counted from the first; and the plan's benchmark
    files that are missing (or older)."""
    found, missing = [], []
    for benchmark, planned in sorted(plan.items()):
        path = workdir / benchmark
        if not path.is_file():
            missing.append(benchmark)
            continue
        wall, cpu, rss, ended = read_benchmark(path)
        if since is not None and ended < since:
            missing.append(benchmark)
            continue
        found.append((benchmark, planned, wall, cpu, rss, ended - wall))
    if not found:
        return [], missing
    first = min(start for *_, start in found)
    jobs = [
        JobTiming(
            benchmark=benchmark,
            rule=planned.rule,
            stage=stage_of(planned.rule, benchmark),
            threads=planned.threads,
            start_s=start - first,
            wall_s=wall,
            cpu_s=cpu,
            max_rss_mb=rss,
        )
        for benchmark, planned, wall, cpu, rss, start in found
    ]
    return sorted(jobs, key=lambda job: (job.start_s, job.benchmark)), missing


def run_wall_s(jobs: Sequence[JobTiming]) -> float:
    """From the first job's start to the last job's end."""
    return max(job.end_s for job in jobs) - min(job.start_s for job in jobs) if jobs else 0.0


def core_use(jobs: Sequence[JobTiming], cores: int) -> tuple[float, float]:
    """(share of the run's wall time in which the running jobs' threads fill all ``cores``,
    mean cores in use), from the jobs' intervals."""
    wall = run_wall_s(jobs)
    if wall <= 0:
        return 0.0, 0.0
    times, levels = _in_use(jobs)
    full = used = 0.0
    for (time, running), (next_time, _) in pairwise(zip(times, levels, strict=True)):
        span = next_time - time
        in_use = min(running, cores)
        used += in_use * span
        if in_use >= cores:
            full += span
    return full / wall, used / wall


def critical_path(jobs: Sequence[JobTiming], plan: Mapping[str, PlannedJob]) -> list[JobTiming]:
    """The chain of jobs (each waiting for the one before in the plan) with the largest
    sum of wall times, first job first."""
    by_file = {job.benchmark: job for job in jobs}
    longest: dict[str, tuple[float, str | None]] = {}

    def reach(benchmark: str) -> float:
        # Iterative over the plan in dependency order: depths of a few hundred jobs.
        if benchmark in longest:
            return longest[benchmark][0]
        stack = [benchmark]
        while stack:
            current = stack[-1]
            pending = [
                before
                for before in plan[current].after
                if before in by_file and before not in longest
            ]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            if current in longest:
                continue
            best, via = 0.0, None
            for before in plan[current].after:
                if before in longest and longest[before][0] > best:
                    best, via = longest[before][0], before
            longest[current] = (best + by_file[current].wall_s, via)
        return longest[benchmark][0]

    if not jobs:
        return []
    end = max(by_file, key=reach)
    chain = []
    current: str | None = end
    while current is not None:
        chain.append(by_file[current])
        current = longest[current][1]
    return chain[::-1]


@dataclass(frozen=True)
class BudgetRow:
    name: str  # a stage or a rule
    jobs: int
    wall_min: float  # the jobs' wall times added
    cpu_min: float  # their CPU times added (sampled; jobs without a sample count 0)
    peak_rss_mb: float  # the largest job's
    span_min: float  # from the first job's start to the last one's end


def budget_rows(jobs: Sequence[JobTiming], key: str) -> list[BudgetRow]:
    """One row per stage (``key="stage"``) or rule (``key="rule"``), in pipeline order for
    stages and by wall time for rules."""
    groups: dict[str, list[JobTiming]] = {}
    for job in jobs:
        groups.setdefault(getattr(job, key), []).append(job)
    rows = [
        BudgetRow(
            name=name,
            jobs=len(members),
            wall_min=sum(job.wall_s for job in members) / 60,
            cpu_min=sum(job.cpu_s or 0.0 for job in members) / 60,
            peak_rss_mb=max((job.max_rss_mb or 0.0 for job in members), default=0.0),
            span_min=run_wall_s(members) / 60,
        )
        for name, members in groups.items()
    ]
    if key == "stage":
        order = {stage: i for i, stage in enumerate(STAGE_ORDER)}
        return sorted(rows, key=lambda row: (order.get(row.name, len(order)), row.name))
    return sorted(rows, key=lambda row: (-row.wall_min, row.name))


@dataclass(frozen=True)
class Summary:
    jobs: int
    cores: int
    wall_min: float
    job_wall_min: float  # every job's wall time added
    job_cpu_min: float
    all_cores_busy_share: float
    mean_cores_in_use: float
    critical_path_min: float
    critical_path: tuple[str, ...]  # its rules, first first
    missing: tuple[str, ...]  # planned jobs without a benchmark of this run


def summarise(
    jobs: Sequence[JobTiming], plan: Mapping[str, PlannedJob], cores: int, missing: Iterable[str]
) -> Summary:
    full, mean = core_use(jobs, cores)
    chain = critical_path(jobs, plan)
    return Summary(
        jobs=len(jobs),
        cores=cores,
        wall_min=run_wall_s(jobs) / 60,
        job_wall_min=sum(job.wall_s for job in jobs) / 60,
        job_cpu_min=sum(job.cpu_s or 0.0 for job in jobs) / 60,
        all_cores_busy_share=full,
        mean_cores_in_use=mean,
        critical_path_min=sum(job.wall_s for job in chain) / 60,
        critical_path=tuple(job.rule for job in chain),
        missing=tuple(missing),
    )


def lanes(jobs: Sequence[JobTiming], cores: int) -> dict[str, list[int]]:
    """A core (or, for a multi-thread job, cores) for every job, for drawing: each job on
    the lanes that freed first. More lanes than cores only if jobs overlapped beyond them
    (Snakemake never allows that; the file times' jitter can make it look so briefly)."""
    free_at = [0.0] * cores
    placed = {}
    for job in sorted(jobs, key=lambda job: (job.start_s, job.benchmark)):
        width = min(max(job.threads, 1), max(cores, 1))
        order = sorted(range(len(free_at)), key=lambda lane: (free_at[lane], lane))
        chosen = order[:width]
        if free_at[chosen[-1]] > job.start_s + 1.0:  # all taken: jitter or oversubscribed
            free_at.append(0.0)
            chosen = [len(free_at) - 1]
        for lane in chosen:
            free_at[lane] = job.end_s
        placed[job.benchmark] = sorted(chosen)
    return placed


def stage_markdown(rows: Sequence[BudgetRow], summary: Summary) -> str:
    """The README's time-budget table and its summary line."""
    lines = [
        "| stage | jobs | wall time (job-min) | CPU time (min) | peak memory (MB) | span (min) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row.name} | {row.jobs} | {row.wall_min:.1f} | {row.cpu_min:.1f} | "
            f"{row.peak_rss_mb:.0f} | {row.span_min:.1f} |"
        )
    lines.append(
        f"| **all jobs** | {summary.jobs} | {summary.job_wall_min:.1f} | "
        f"{summary.job_cpu_min:.1f} | | {summary.wall_min:.1f} |"
    )
    chain = " → ".join(_runs(summary.critical_path))
    lines += [
        "",
        f"Run: {summary.wall_min:.1f} minutes on {summary.cores} cores; all cores busy "
        f"{100 * summary.all_cores_busy_share:.0f} % of it, {summary.mean_cores_in_use:.2f} "
        f"cores in use on average. Critical path {summary.critical_path_min:.1f} minutes: "
        f"{chain}.",
    ]
    if summary.missing:
        lines.append(f"Jobs without a benchmark of this run: {len(summary.missing)}.")
    return "\n".join(lines)


def _runs(rules: Sequence[str]) -> list[str]:
    """Consecutive repeats of a rule as 'rule ×n'."""
    out: list[tuple[str, int]] = []
    for rule in rules:
        if out and out[-1][0] == rule:
            out[-1] = (rule, out[-1][1] + 1)
        else:
            out.append((rule, 1))
    return [f"{rule} ×{count}" if count > 1 else rule for rule, count in out]


def replace_readme_section(text: str, table: str, source: str = "README") -> str:
    """``text`` with everything between the time-budget markers replaced by ``table``."""
    start, end = text.find(README_START), text.find(README_END)
    if start < 0 or end < start:
        raise InputError(source, f"no time-budget section ({README_START} ... {README_END})")
    return text[: start + len(README_START)] + "\n" + table + "\n" + text[end:]


def plot_gantt(
    jobs: Sequence[JobTiming], chain: Sequence[JobTiming], cores: int, path: Path, dpi: int = 150
) -> None:
    """The jobs as bars on their cores over the run's time, coloured by stage, the critical
    path's outlined; below, the cores in use."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from matplotlib.patches import Patch

    placed = lanes(jobs, cores)
    count = max((lane for chosen in placed.values() for lane in chosen), default=0) + 1
    stages = [stage for stage in STAGE_ORDER if any(job.stage == stage for job in jobs)]
    stages += sorted({job.stage for job in jobs} - set(stages))
    colours = {stage: plt.get_cmap("tab20")(i % 20) for i, stage in enumerate(stages)}
    on_path = {job.benchmark for job in chain}
    figure, (top, bottom) = plt.subplots(
        2, 1, figsize=(12, 2.0 + 0.6 * count), sharex=True,
        gridspec_kw={"height_ratios": [max(count, 1), 1.2]},
    )  # fmt: skip
    for job in jobs:
        for lane in placed[job.benchmark]:
            critical = job.benchmark in on_path
            top.barh(
                lane, job.wall_s / 60, left=job.start_s / 60, height=0.8,
                color=colours[job.stage], edgecolor="black" if critical else "white",
                linewidth=1.6 if critical else 0.3,
            )  # fmt: skip
    top.set_yticks(range(count), [f"core {lane + 1}" for lane in range(count)])
    top.invert_yaxis()
    top.set_title(
        f"{len(jobs)} jobs, {run_wall_s(jobs) / 60:.1f} min; critical path outlined "
        f"({sum(job.wall_s for job in chain) / 60:.1f} min)"
    )
    top.legend(
        handles=[Patch(color=colours[stage], label=stage) for stage in stages],
        loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8,
    )  # fmt: skip
    times, in_use = _in_use(jobs)
    bottom.step([t / 60 for t in times], in_use, where="post", color="black", linewidth=0.8)
    bottom.axhline(cores, color="grey", linestyle=":", linewidth=0.8)
    bottom.set_ylabel("threads\nrunning")
    bottom.set_xlabel("minutes from the first job's start")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    plt.close(figure)


def _in_use(jobs: Sequence[JobTiming]) -> tuple[list[float], list[int]]:
    """The times a job starts or ends, and the threads running from each until the next."""
    events = sorted(
        [(job.start_s, job.threads) for job in jobs] + [(job.end_s, -job.threads) for job in jobs]
    )
    times, levels, running = [], [], 0
    for time, change in events:
        running += change
        times.append(time)
        levels.append(running)
    return times, levels


def write_report(
    jobs: Sequence[JobTiming], plan: Mapping[str, PlannedJob], summary: Summary, out: Path
) -> None:
    """stages.csv, rules.csv, jobs.csv, summary.json and gantt.png under ``out``."""
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    for key, name in (("stage", "stages"), ("rule", "rules")):
        frame = pd.DataFrame([asdict(row) for row in budget_rows(jobs, key)])
        frame.rename(columns={"name": key}).to_csv(out / f"{name}.csv", index=False)
    pd.DataFrame([asdict(job) for job in jobs]).to_csv(out / "jobs.csv", index=False)
    (out / "summary.json").write_text(json.dumps(asdict(summary), indent=2) + "\n")
    plot_gantt(jobs, critical_path(jobs, plan), summary.cores, out / "gantt.png")


def planned_jobs(targets: Sequence[str], workdir: Path) -> dict[str, PlannedJob]:
    """The plan of ``targets`` through Snakemake's API (every job, as if nothing were
    built); fails if a rule that runs something has no benchmark."""
    from exoadapt.workflow_api import benchmarked_jobs

    jobs, without = benchmarked_jobs(targets, workdir=workdir)
    if without:
        raise InputError("Snakefile", f"rules without a benchmark: directive: {without}")
    return {job.benchmark: PlannedJob(job.rule, job.threads, job.after) for job in jobs}


def last_run_start(workdir: Path) -> float | None:
    """The Unix time the newest Snakemake log (.snakemake/log/) was started, or None."""
    import datetime

    logs = sorted((workdir / ".snakemake" / "log").glob("*.snakemake.log"))
    for log in reversed(logs):
        stamp = log.name.split(".snakemake.log")[0]
        try:
            return datetime.datetime.strptime(stamp, "%Y-%m-%dT%H%M%S.%f").timestamp()
        except ValueError:
            continue
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m exoadapt.run_budget", description=__doc__.splitlines()[0]
    )
    parser.add_argument("targets", nargs="*", default=["all"], help="the run's targets")
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--out", type=Path, default=REPORT_DIR)
    parser.add_argument("--readme", type=Path, help="rewrite this file's time-budget section")
    parser.add_argument(
        "--all-files", action="store_true",
        help="every benchmark file, not only those written since the newest Snakemake log",
    )  # fmt: skip
    args = parser.parse_args(argv)
    workdir = Path(".")
    # Before planning: a plan through the API may start a log of its own.
    since = None if args.all_files else last_run_start(workdir)
    plan = planned_jobs(args.targets, workdir)
    jobs, missing = read_run(plan, workdir, since)
    if not jobs:
        print(f"run_budget: no benchmark files of {args.targets} yet (run the study first)")
        return 1
    summary = summarise(jobs, plan, args.cores, missing)
    write_report(jobs, plan, summary, args.out)
    table = stage_markdown(budget_rows(jobs, "stage"), summary)
    print(table)
    if args.readme:
        args.readme.write_text(
            replace_readme_section(args.readme.read_text(), table, str(args.readme))
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
