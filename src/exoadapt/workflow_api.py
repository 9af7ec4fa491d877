"""Drive the workflow through Snakemake's Python API: dry runs, runs and lint.

Used by the tests and by ``make lint``; also handy from a notebook::

    from exoadapt.workflow_api import dry_run
    jobs = dry_run(["subject_S01"])            # [(rule, outputs), ...]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from exoadapt.paths import REPO_ROOT

SNAKEFILE = REPO_ROOT / "Snakefile"

# Deployment here is the project's own pinned virtual environment (make setup, with
# constraints.txt), so Snakemake's advice to give every rule a conda env or container
# does not apply. Every other lint counts.
ACCEPTED_LINTS = frozenset({"Specify a conda environment or container for each rule."})


@dataclass(frozen=True)
class PlannedJob:
    rule: str
    outputs: tuple[str, ...]
    inputs: tuple[str, ...] = ()
    resources: tuple[tuple[str, int], ...] = ()  # the job's declared resources (can_bus, ...)
    local: bool = False  # runs where Snakemake runs, never submitted to a cluster


def _settings():
    from snakemake.settings import types

    return types


def _api(dryrun: bool, quiet: bool):
    from snakemake.api import SnakemakeApi

    types = _settings()
    quietness = {types.Quietness.ALL} if quiet else None
    return SnakemakeApi(types.OutputSettings(dryrun=dryrun, quiet=quietness, show_failed_logs=True))


def _workflow(
    api,
    cores: int,
    config: Mapping[str, Any] | None,
    configfiles: Iterable[Path],
    workdir: Path | None,
    snakefile: Path = SNAKEFILE,
):
    types = _settings()
    return api.workflow(
        resource_settings=types.ResourceSettings(cores=cores),
        config_settings=types.ConfigSettings(
            config=dict(config or {}), configfiles=[Path(f) for f in configfiles]
        ),
        snakefile=snakefile,
        workdir=Path(workdir) if workdir else None,
    )


@contextmanager
def _planned(
    dag_settings: Any,
    config: Mapping[str, Any] | None,
    configfiles: Iterable[Path],
    workdir: Path | None,
    quiet: bool = True,
    snakefile: Path = SNAKEFILE,
) -> Iterator[Any]:
    """A dry run of ``dag_settings``' targets; yields Snakemake's workflow with its planned
    DAG (``workflow.dag``), valid inside the block."""
    with _api(dryrun=True, quiet=quiet) as api:
        workflow_api = _workflow(api, 2, config, configfiles, workdir, snakefile)
        workflow_api.dag(dag_settings).execute_workflow(executor="local", pseudo_executor="dryrun")
        yield workflow_api._workflow  # the planned DAG: no public accessor exists


def dry_run(
    targets: Iterable[str] = ("all",),
    config: Mapping[str, Any] | None = None,
    configfiles: Iterable[Path] = (),
    workdir: Path | None = None,
    quiet: bool = True,
    allowed_rules: Iterable[str] = (),
) -> list[PlannedJob]:
    """Plan ``targets`` without running anything; return the jobs that would run.
    ``allowed_rules``: only these may run (``--allowed-rules``; empty: any)."""
    types = _settings()
    dag_settings = types.DAGSettings(
        targets=frozenset(targets), allowed_rules=frozenset(allowed_rules)
    )
    with _planned(dag_settings, config, configfiles, workdir, quiet=quiet) as workflow:
        return sorted(
            (
                PlannedJob(
                    job.rule.name,
                    tuple(map(str, job.output)),
                    tuple(map(str, job.input)),
                    tuple(
                        (name, value)
                        for name, value in job.resources.items()
                        if not name.startswith("_") and isinstance(value, int)
                    ),
                    # Workflow.is_local, less its "the executor is local" (a dry run's is).
                    job.rule.name in workflow._localrules or job.rule.norun,
                )
                for job in workflow.dag.jobs
            ),
            key=lambda job: (job.rule, job.outputs),
        )


@dataclass(frozen=True)
class BenchmarkedJob:
    """A job of the plan that writes a benchmark file, and the benchmarked jobs it waits
    for (through target rules, which run nothing and write none)."""

    rule: str
    benchmark: str
    threads: int
    after: tuple[str, ...]  # the benchmark files of the jobs it depends on


def benchmarked_jobs(
    targets: Iterable[str] = ("all",),
    config: Mapping[str, Any] | None = None,
    configfiles: Iterable[Path] = (),
    workdir: Path | None = None,
    snakefile: Path = SNAKEFILE,
) -> tuple[list[BenchmarkedJob], list[str]]:
    """Every job ``targets`` needs (as if nothing were built), keyed by its benchmark file;
    and the rules of the jobs that execute something but write no benchmark (none, when
    every rule has its ``benchmark:``)."""
    dag_settings = _settings().DAGSettings(targets=frozenset(targets), forceall=True)
    with _planned(dag_settings, config, configfiles, workdir, snakefile=snakefile) as workflow:
        dag = workflow.dag
        jobs = list(dag.jobs)
        ran_without = sorted(
            {job.rule.name for job in jobs if not job.rule.norun and not job.benchmark}
        )

        def upstream(job, seen) -> set[str]:
            found: set[str] = set()
            for dependency in dag.dependencies[job]:
                if dependency in seen:
                    continue
                seen.add(dependency)
                if dependency.benchmark:
                    found.add(str(dependency.benchmark))
                else:  # a target rule: look through it
                    found |= upstream(dependency, seen)
            return found

        planned = [
            BenchmarkedJob(
                job.rule.name,
                str(job.benchmark),
                int(job.threads),
                tuple(sorted(upstream(job, set()))),
            )
            for job in jobs
            if job.benchmark
        ]
    return sorted(planned, key=lambda job: job.benchmark), ran_without


def run(
    targets: Iterable[str] = ("all",),
    cores: int = 2,
    config: Mapping[str, Any] | None = None,
    configfiles: Iterable[Path] = (),
    workdir: Path | None = None,
    quiet: bool = True,
    allowed_rules: Iterable[str] = (),
) -> None:
    """Build ``targets``; raises on failure. ``allowed_rules`` as for ``dry_run``."""
    types = _settings()
    with _api(dryrun=False, quiet=quiet) as api:
        workflow_api = _workflow(api, cores, config, configfiles, workdir)
        dag_api = workflow_api.dag(
            types.DAGSettings(targets=frozenset(targets), allowed_rules=frozenset(allowed_rules))
        )
        dag_api.execute_workflow(
            executor="local", execution_settings=types.ExecutionSettings(lock=False)
        )


def report(
    path: Path,
    targets: Iterable[str] = ("all",),
    config: Mapping[str, Any] | None = None,
    configfiles: Iterable[Path] = (),
    workdir: Path | None = None,
    allowed_rules: Iterable[str] = (),
) -> Path:
    """Snakemake's HTML report of ``targets`` already built (``snakemake --report``):
    ``path`` ends in .html (one self-contained page) or .zip (with the result files).
    ``allowed_rules`` as for ``dry_run``: the rules whose outputs the report may hold."""
    from snakemake.report.html_reporter import ReportSettings

    types = _settings()
    with _api(dryrun=False, quiet=True) as api:
        workflow_api = _workflow(api, 1, config, configfiles, workdir)
        dag_api = workflow_api.dag(
            types.DAGSettings(targets=frozenset(targets), allowed_rules=frozenset(allowed_rules))
        )
        dag_api.create_report(reporter="html", report_settings=ReportSettings(path=Path(path)))
    return Path(path)


def lint(snakefile: Path = SNAKEFILE) -> dict[str, list[dict[str, Any]]]:
    """Snakemake's lints of a workflow, as its JSON structure (snakefiles, rules).

    Snakemake's own JSON printer fails on snakefile-level lints (it meets a source-file
    object it cannot serialise), so the linters are run here the way ``WorkflowApi.lint``
    runs them, and their findings converted with ``str`` where needed.
    """
    from snakemake.linting.rules import RuleLinter
    from snakemake.linting.snakefiles import SnakefileLinter

    with _api(dryrun=True, quiet=True) as api:
        workflow_api = _workflow(api, 1, None, (), None, snakefile=Path(snakefile))
        workflow = workflow_api._get_workflow(check_envvars=False)
        workflow.include(
            workflow_api.snakefile, overwrite_default_target=True, print_compilation=False
        )
        workflow.check()
        snakefile_lints, _ = SnakefileLinter(workflow, workflow.included).lint(json=True)
        rule_lints, _ = RuleLinter(workflow, workflow.rules).lint(json=True)
    return json.loads(json.dumps({"snakefiles": snakefile_lints, "rules": rule_lints}, default=str))


def unaccepted_lints(lints: Mapping[str, Any]) -> list[str]:
    """Every lint except the accepted ones, as 'where: title' lines."""
    found = []
    for group in ("snakefiles", "rules"):
        for entry in lints.get(group, []):
            place = entry.get("for", {})
            where = place.get("rule") or place.get("snakefile") or group
            for item in entry.get("lints", []):
                if item["title"] not in ACCEPTED_LINTS:
                    found.append(f"{where}: {item['title']}")
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m exoadapt.workflow_api",
        description="Lint or dry-run the exoadapt workflow through Snakemake's API.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("lint", help="fail on any Snakemake lint other than the accepted ones")
    plan = sub.add_parser("dry-run", help="list the jobs a target needs")
    plan.add_argument("targets", nargs="*", default=["all"])
    args = parser.parse_args(argv)
    if args.command == "lint":
        problems = unaccepted_lints(lint())
        for problem in problems:
            print(f"lint: {problem}", file=sys.stderr)
        print(
            f"snakemake lint: {len(problems)} problem(s)"
            f" (accepted: {', '.join(sorted(ACCEPTED_LINTS))})"
        )
        return 1 if problems else 0
    for job in dry_run(args.targets):
        print(job.rule, *job.outputs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
