# exoadapt — one entry point for set-up, the study, tests, benchmarks, lint and reports.
# `make help` lists the targets.

SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV        := .venv
POSE_VENV   := .venv-pose
BIN         := $(VENV)/bin
CORES       ?= 2
MLFLOW_PORT ?= 5000
MLFLOW_DB   := results/mlflow/mlflow.db

# Off-screen rendering and a non-interactive plotting backend everywhere.
export MUJOCO_GL   ?= egl
export MPLBACKEND  ?= Agg
export PYTHONHASHSEED = 0

MAIN_STAMP := $(VENV)/.exoadapt-setup
POSE_STAMP := $(POSE_VENV)/.exoadapt-setup

.PHONY: help setup run test test-slurm bench budget lint report mlflow-ui lock clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-10s %s\n", $$1, $$2}'

$(MAIN_STAMP): pyproject.toml constraints.txt tools/setup.sh
	tools/setup.sh main

$(POSE_STAMP): envs/pose-requirements.txt tools/setup.sh
	tools/setup.sh pose

setup: $(MAIN_STAMP) $(POSE_STAMP)  ## create/update .venv and .venv-pose (skips what is up to date)

run: setup  ## set up, then run the whole study: snakemake --cores 2 all
	$(BIN)/snakemake --cores $(CORES) all

test: setup  ## set up, then run the test suite (no tests collected counts as a failure)
	@status=0; $(BIN)/python -m pytest || status=$$?; \
	if [ $$status -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	exit $$status

test-slurm: setup  ## install and start a single-node SLURM, run the scale-out tests on it, stop it
	tools/slurm.sh start
	@status=0; $(BIN)/python -m pytest -m slurm tests/test_scaleout_slurm.py || status=$$?; \
	tools/slurm.sh stop; exit $$status

bench: setup  ## run the benchmarks; each writes results/bench/<name>.json
	$(BIN)/python benchmarks/run.py

budget: setup  ## the last run's time budget from results/benchmarks/ (tables, Gantt; README's table)
	$(BIN)/python -m exoadapt.run_budget --cores $(CORES) --readme README.md

lint: setup  ## ruff on the code; Snakemake's lint on the workflow (through its API)
	$(BIN)/ruff check src tests workflow benchmarks
	$(BIN)/ruff format --check src tests workflow benchmarks
	$(BIN)/python -m exoadapt.workflow_api lint

report: setup  ## HTML report of the finished study with figure captions
	$(BIN)/snakemake --report results/report.html all

mlflow-ui: setup  ## MLflow UI over results/mlflow, on 127.0.0.1 only
	$(BIN)/mlflow ui --backend-store-uri sqlite:///$(MLFLOW_DB) --host 127.0.0.1 --port $(MLFLOW_PORT)

lock:  ## re-resolve the dependencies into constraints.txt (torch stays pinned)
	tools/lock.sh

clean:  ## remove results/ (environments stay)
	rm -rf results .snakemake
