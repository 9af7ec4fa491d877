"""Rules evaluate_baselines and evaluate, the side effects: read the dataset and the
models, score, write the tables, the headline, the figure, and log them all to MLflow
(experiment ``evaluation``).

Every method but ``meta`` needs only the pretrained network, so rule evaluate_baselines
scores them while meta-training still runs (``run_baseline_evaluation``, to a parquet file
that keeps every bit and says what it was computed from); rule evaluate scores ``meta``
and joins the two. The numbers are those of scoring everything in one job: each method's
depend on its own inputs alone.

Every output is written only after every score exists, each atomically, so a failure
leaves none of them.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from exoadapt.dataset.build import ClipFiles, read_recordings
from exoadapt.dataset.windows import MANIFEST_NAME
from exoadapt.errors import InputError
from exoadapt.evaluation.data import EvaluationSet, load_evaluation_set
from exoadapt.evaluation.forecast import NetworkModel
from exoadapt.evaluation.recordings import RealTrajectories, manifest_settings, real_trajectories
from exoadapt.evaluation.report import headline, headline_lines, plot_evaluation, summarise
from exoadapt.evaluation.run import PER_TRAJECTORY_COLUMNS, evaluate, sorted_table
from exoadapt.evaluation.seeds import POOLED, ablation_comparison, fair_comparison
from exoadapt.evaluation.settings import (
    ADAPTED_METHODS,
    REAL_PROTOCOL,
    WALLTIME_METHOD,
    EvaluationSettings,
)
from exoadapt.io import atomic_path, atomic_write_json, atomic_write_with, without_non_finite
from exoadapt.meta.checkpoint import read_model_file
from exoadapt.model.rollout import VelocityRule
from exoadapt.motion.clip import sha256_of

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvaluationFiles:
    dataset_dir: Path
    meta_model: Path
    pretrain_model: Path
    per_trajectory: Path  # CSV, one row per trajectory, method, steps and horizon
    table: Path  # CSV, the summary with intervals
    summary: Path  # JSON: headline, settings, counts, provenance
    figure: Path
    store_ready: Path | None = None  # the MLflow sentinel; None: not tracked
    # The real recordings and videos (their motion and retargeted files), scored as
    # protocol real_recording when settings.real_recordings.
    recordings: tuple[ClipFiles, ...] = ()
    # Rule evaluate_baselines' rows (every method but meta); None: scored here. Rows made
    # from other inputs than this evaluation's (another dataset, pretrained model, window,
    # settings or seed) are not used: the baselines are then scored here.
    baselines: Path | None = None
    # Pretraining continued for meta-training's steps (rule pretrain_matched), scored as
    # pretrain_matched_finetune; None: not scored.
    matched_model: Path | None = None


BASELINE_PROVENANCE_KEY = b"exoadapt.evaluation.baselines"


def recording_files(
    motions: Sequence[str | Path], tables: Sequence[str | Path]
) -> tuple[ClipFiles, ...]:
    """``results/motion/{source}/{clip}.npz`` paired with its retargeted table, in order."""
    return tuple(
        ClipFiles(Path(motion).parent.name, Path(motion).stem, Path(motion), Path(table))
        for motion, table in zip(motions, tables, strict=True)
    )


@dataclass(frozen=True)
class BaselineFiles:
    """Rule evaluate_baselines' inputs and its one output."""

    dataset_dir: Path
    pretrain_model: Path
    out: Path  # parquet: the per-trajectory rows of every method but meta
    recordings: tuple[ClipFiles, ...] = ()
    matched_model: Path | None = None  # as EvaluationFiles.matched_model


@dataclass(frozen=True)
class _Inputs:
    """What both evaluation rules read: the evaluation set (with the real recordings' rows)
    and what it was made from."""

    manifest_path: Path
    data: EvaluationSet
    excluded: tuple[tuple[str, str], ...]
    real_count: int
    velocity: VelocityRule
    window: int
    support_rollout: int
    recordings: tuple[ClipFiles, ...]  # those scored (none when real_recordings is off)


def _read_inputs(
    dataset_dir: Path,
    recordings: tuple[ClipFiles, ...],
    settings: EvaluationSettings,
    models: tuple[Any, ...],
) -> _Inputs:
    """The evaluation set at the window of ``models[0]``, with the demonstration futures
    the longest of their adaptation losses reads."""
    manifest_path = dataset_dir / MANIFEST_NAME
    if not manifest_path.is_file():
        raise InputError(manifest_path, "dataset manifest missing; build the dataset first")
    manifest = json.loads(manifest_path.read_text())
    real = RealTrajectories.empty()
    if settings.real_recordings and recordings:
        real = real_trajectories(
            read_recordings(recordings), manifest_settings(manifest, manifest_path)
        )
        log.info("%d real-recording trajectories", real.count)
    window = models[0].network_config.window
    support_rollout = max(m.maml_config.rollout_steps for m in models)
    data = load_evaluation_set(
        dataset_dir,
        manifest,
        window=window,
        max_horizon=max(settings.horizon_samples(float(manifest["rate_hz"]))),
        support_windows=settings.support_windows,
        query_starts=settings.query_starts,
        # Demonstration windows with the future each model's adaptation loss reads.
        support_rollout=support_rollout,
        extra={REAL_PROTOCOL: real.rows} if real.count else None,
    )
    return _Inputs(
        manifest_path=manifest_path,
        data=data,
        excluded=(*data.excluded, *real.excluded),
        real_count=real.count,
        velocity=VelocityRule.of(data.normalisation, data.rate_hz),
        window=window,
        support_rollout=support_rollout,
        recordings=recordings if real.count else (),
    )


def _baseline_provenance(
    inputs: _Inputs,
    pretrain_model: Path,
    matched_model: Path | None,
    settings: EvaluationSettings,
    seed: int,
) -> dict[str, Any]:
    """What the baselines' numbers depend on: equal for two evaluations, equal numbers."""
    return {
        "dataset_manifest_sha256": sha256_of(inputs.manifest_path),
        "pretrain_model_sha256": sha256_of(pretrain_model),
        "matched_model_sha256": sha256_of(matched_model) if matched_model else None,
        "window": inputs.window,
        "support_rollout": inputs.support_rollout,
        "trajectories": [t.trajectory for t in inputs.data.trajectories],
        "recordings": [
            [sha256_of(clip.motion), sha256_of(clip.table)] for clip in inputs.recordings
        ],
        "settings": asdict(settings),
        "seed": seed,
    }


def run_baseline_evaluation(
    files: BaselineFiles, settings: EvaluationSettings, seed: int, threads: int = 1
) -> pd.DataFrame:
    """Rule evaluate_baselines: every method but ``meta`` scored, to ``files.out`` (parquet,
    with its provenance in the file's metadata)."""
    torch.set_num_threads(threads)
    pretrain_file = read_model_file(files.pretrain_model)
    matched_file = read_model_file(files.matched_model) if files.matched_model else None
    inputs = _read_inputs(
        files.dataset_dir,
        files.recordings,
        settings,
        (pretrain_file, *([matched_file] if matched_file else [])),
    )
    log.info("%d evaluation trajectories, %d left out", len(inputs.data), len(inputs.excluded))
    rows = evaluate(
        inputs.data,
        None,
        NetworkModel.of(pretrain_file, inputs.velocity),
        settings,
        seed,
        matched=NetworkModel.of(matched_file, inputs.velocity) if matched_file else None,
    )
    provenance = _baseline_provenance(
        inputs, files.pretrain_model, files.matched_model, settings, seed
    )
    _write_scores(rows, files.out, BASELINE_PROVENANCE_KEY, provenance)
    return rows


def _write_scores(rows: pd.DataFrame, path: Path, key: bytes, provenance: dict) -> None:
    """Per-trajectory rows as parquet (every bit kept), what they were computed from in the
    file's metadata under ``key``."""
    table = pa.Table.from_pandas(rows, preserve_index=False)
    metadata = {**(table.schema.metadata or {}), key: json.dumps(provenance)}
    with atomic_path(path) as temporary:
        pq.write_table(table.replace_schema_metadata(metadata), temporary)


@dataclass(frozen=True)
class NetworkFiles:
    """Rule seed_evaluate's, ablation_evaluate's and walltime_evaluate's inputs and their
    one output: trained networks (at least one) scored as the study's are, without the
    untrained baselines."""

    dataset_dir: Path
    meta_model: Path | None
    out: Path  # parquet: the per-trajectory rows of the networks given
    pretrain_model: Path | None = None
    matched_model: Path | None = None
    recordings: tuple[ClipFiles, ...] = ()
    walltime_model: Path | None = None


def run_network_evaluation(
    files: NetworkFiles, settings: EvaluationSettings, seed: int, threads: int = 1
) -> pd.DataFrame:
    torch.set_num_threads(threads)
    paths = {
        name: path
        for name, path in (
            ("meta", files.meta_model),
            ("pretrain", files.pretrain_model),
            ("matched", files.matched_model),
            ("walltime", files.walltime_model),
        )
        if path is not None
    }
    if not paths:
        raise ValueError(f"{files.out}: no trained network to score")
    model_files = {name: read_model_file(path) for name, path in paths.items()}
    inputs = _read_inputs(
        files.dataset_dir, files.recordings, settings, tuple(model_files.values())
    )
    models = {name: NetworkModel.of(m, inputs.velocity) for name, m in model_files.items()}
    rows = evaluate(
        inputs.data,
        models.get("meta"),
        models.get("pretrain"),
        settings,
        seed,
        matched=models.get("matched"),
        baselines=False,
        walltime=models.get("walltime"),
    )
    provenance = {
        "dataset_manifest_sha256": sha256_of(inputs.manifest_path),
        **{f"{name}_model_sha256": sha256_of(path) for name, path in paths.items()},
        # Each network's seed, steps, objective and starting weights.
        "model_metadata": {name: dict(m.metadata) for name, m in model_files.items()},
        "settings": asdict(settings),
        "seed": seed,
    }
    _write_scores(rows, files.out, b"exoadapt.evaluation", provenance)
    return rows


def run_fair_comparison(
    study_per_trajectory: Path,
    study_seed: int,
    seed_tables: Mapping[int, Path],
    out: Path,
    confidence: float,
    samples: int,
    seed: int,
    walltime_tables: Mapping[int, Path] | None = None,
) -> pd.DataFrame:
    """Rule fair_comparison: the study's trained networks (its per-trajectory CSV, trained
    with ``study_seed``) and those of every other training seed (rule seed_evaluate's
    tables) compared over seeds and units (``exoadapt.evaluation.seeds``), to ``out``;
    with ``walltime_tables`` (rule walltime_evaluate's, one per training seed, all of
    them) the wall-time-matched baseline too."""
    per_seed = {study_seed: _read_table(study_per_trajectory)}
    for training_seed, path in seed_tables.items():
        if training_seed in per_seed:
            raise ValueError(f"training seed {training_seed} given twice")
        per_seed[training_seed] = _read_table(path)
    methods = ADAPTED_METHODS
    if walltime_tables is not None:
        if set(walltime_tables) != set(per_seed):
            raise ValueError(
                f"wall-time-matched networks of seeds {sorted(walltime_tables)}, "
                f"the comparison's seeds are {sorted(per_seed)}"
            )
        for training_seed, path in walltime_tables.items():
            extra = _read_table(path)
            per_seed[training_seed] = pd.concat(
                [per_seed[training_seed], extra[extra["method"] == WALLTIME_METHOD]],
                ignore_index=True,
            )
        methods = (*ADAPTED_METHODS, WALLTIME_METHOD)
    table = fair_comparison(per_seed, confidence, samples, seed, methods)
    with atomic_path(out) as temporary:
        table.to_csv(temporary, index=False, float_format="%.6g")
    return table


def run_ablation_comparison(
    default: Mapping[int, Path],
    ablated: Mapping[str, Mapping[int, Path]],
    out: Path,
    confidence: float,
    samples: int,
    seed: int,
) -> pd.DataFrame:
    """Rule ablations: each ablated meta-learned network against the default one of the
    same seed (``exoadapt.evaluation.seeds.ablation_comparison``), to ``out`` (CSV);
    ``default``: per training seed the table holding its default network's rows (the
    study's per-trajectory CSV for the study's seed, rule seed_evaluate's for the others),
    ``ablated``: per ablation and seed rule ablation_evaluate's."""
    table = ablation_comparison(
        {s: _read_table(path) for s, path in default.items()},
        {
            name: {s: _read_table(path) for s, path in per_seed.items()}
            for name, per_seed in ablated.items()
        },
        confidence,
        samples,
        seed,
    )
    with atomic_path(out) as temporary:
        table.to_csv(temporary, index=False, float_format="%.6g")
    return table


def _read_table(path: Path) -> pd.DataFrame:
    try:
        table = pd.read_csv(path) if path.suffix == ".csv" else pq.read_table(path).to_pandas()
    except (OSError, ValueError, pa.ArrowException) as error:
        raise InputError(path, f"not a readable table: {error}") from None
    missing = set(PER_TRAJECTORY_COLUMNS) - set(table.columns)
    if missing:
        raise InputError(path, f"not per-trajectory scores: no column {sorted(missing)}")
    return table


def _precomputed_baselines(path: Path, provenance: dict[str, Any]) -> pd.DataFrame | None:
    """Rule evaluate_baselines' rows if they were made from these very inputs, else None."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as error:
        raise InputError(path, f"not a readable parquet file: {error}") from None
    recorded = (table.schema.metadata or {}).get(BASELINE_PROVENANCE_KEY)
    if recorded is None:
        raise InputError(path, "no provenance: not written by rule evaluate_baselines")
    if json.loads(recorded) != json.loads(json.dumps(provenance)):
        return None
    rows = table.to_pandas()
    if list(rows.columns) != list(PER_TRAJECTORY_COLUMNS) or "meta" in set(rows["method"]):
        raise InputError(path, "not the baselines' per-trajectory rows")
    return rows


def run_evaluation(
    files: EvaluationFiles, settings: EvaluationSettings, seed: int, dpi: int, threads: int = 1
) -> dict[str, Any]:
    torch.set_num_threads(threads)
    meta_file, pretrain_file = (
        read_model_file(files.meta_model),
        read_model_file(files.pretrain_model),
    )
    matched_file = read_model_file(files.matched_model) if files.matched_model else None
    inputs = _read_inputs(
        files.dataset_dir,
        files.recordings,
        settings,
        (meta_file, pretrain_file, *([matched_file] if matched_file else [])),
    )
    data, excluded, velocity = inputs.data, inputs.excluded, inputs.velocity
    log.info("%d evaluation trajectories, %d left out", len(data), len(excluded))
    for trajectory, why in excluded:
        log.info("left out %s: %s", trajectory, why)
    meta = NetworkModel.of(meta_file, velocity)
    pretrain = NetworkModel.of(pretrain_file, velocity)
    matched = NetworkModel.of(matched_file, velocity) if matched_file else None
    baselines = None
    if files.baselines is not None:
        provenance = _baseline_provenance(
            inputs, files.pretrain_model, files.matched_model, settings, seed
        )
        baselines = _precomputed_baselines(files.baselines, provenance)
        if baselines is None:
            log.info("%s was made from other inputs: scoring the baselines here", files.baselines)
    if baselines is None:
        per_trajectory = evaluate(data, meta, pretrain, settings, seed, matched=matched)
    else:
        meta_rows = evaluate(data, meta, None, settings, seed)
        per_trajectory = sorted_table(pd.concat([baselines, meta_rows], ignore_index=True))
    table = summarise(per_trajectory, settings.confidence)
    top = headline(per_trajectory, settings)
    for line in headline_lines(top):
        log.info("%s", line)
    on_real = None
    if inputs.real_count:
        # Zero-shot (no adaptation step) and after the deployment's steps, on real motion.
        on_real = {
            "zero_shot": headline(
                per_trajectory, replace(settings, headline_steps=0), REAL_PROTOCOL
            ),
            "adapted": headline(per_trajectory, settings, REAL_PROTOCOL),
        }
        for line in headline_lines(on_real["adapted"]):
            log.info("%s", line)
    provenance = {
        "dataset_manifest_sha256": sha256_of(inputs.manifest_path),
        "meta_model_sha256": sha256_of(files.meta_model),
        "pretrain_model_sha256": sha256_of(files.pretrain_model),
        "matched_model_sha256": sha256_of(files.matched_model) if files.matched_model else None,
        "meta_model_metadata": dict(meta_file.metadata),
        "pretrain_model_metadata": dict(pretrain_file.metadata),
        "matched_model_metadata": dict(matched_file.metadata) if matched_file else None,
    }
    counts = per_trajectory.drop_duplicates("trajectory").groupby("protocol")
    document = {
        "headline": top,
        "real_recordings": on_real,
        "settings": asdict(settings),
        "seed": seed,
        "trajectories": {
            protocol: {"trajectories": len(group), "units": group["unit"].nunique()}
            for protocol, group in counts
        },
        "excluded": [{"trajectory": t, "why": why} for t, why in excluded],
        "provenance": provenance,
    }
    document = without_non_finite(document)
    with atomic_path(files.per_trajectory) as temporary:
        per_trajectory.to_csv(temporary, index=False, float_format="%.9g")
    with atomic_path(files.table) as temporary:
        table.to_csv(temporary, index=False, float_format="%.6g")
    atomic_write_json(files.summary, document)
    atomic_write_with(
        files.figure,
        lambda path: plot_evaluation(table, settings, path, dpi, files.figure.suffix[1:]),
    )
    if files.store_ready is not None:
        track(files, settings, table, document)
    return document


def track(
    files: EvaluationFiles, settings: EvaluationSettings, table: Any, document: dict[str, Any]
) -> None:
    """One MLflow run: the settings as params, every table row as a metric (name
    ``rmse_deg/<protocol>/<method>/<horizon>ms``, step = adaptation steps), the files as
    artifacts, provenance as tags."""
    from exoadapt.tracking.runs import Store, TrackedRun, flatten, provenance_tags

    store = Store.from_sentinel(files.store_ready)
    key = json.dumps({"settings": document["settings"], **document["provenance"]}, sort_keys=True)
    tags = provenance_tags(hashlib.sha256(key.encode()).hexdigest()[:16])
    run = TrackedRun(store, "evaluation", "evaluation", params=flatten(asdict(settings)), tags=tags)
    try:
        for row in table.itertuples(index=False):
            name = f"rmse_deg/{row.protocol}/{row.method}/{row.horizon_ms}ms"
            run.log_metrics({name: row.rmse_deg}, int(row.steps))
        top = document["headline"]
        run.log_metrics(
            {
                "headline/meta_rmse_deg": top["meta_rmse_deg"]["mean"],
                "headline/meta_beats_every_baseline": float(top["meta_beats_every_baseline"]),
            },
            top["steps"],
        )
        for path in (files.table, files.per_trajectory, files.summary):
            run.log_artifact(path)
        run.log_artifact(files.figure, "plots")
    except BaseException:
        run.finish("FAILED")
        raise
    run.finish()


def track_comparison(
    store_ready: Path,
    name: str,
    table: pd.DataFrame,
    name_column: str,
    difference: str,
    params: Mapping[str, Mapping[str, str]] | None = None,
    artifacts: Sequence[Path] = (),
) -> None:
    """The MLflow runs of a comparison table (rule fair_comparison's or ablations'): a
    parent run ``name`` in experiment "evaluation" holding ``artifacts``, and a child per
    network of ``name_column`` with its rows over every seed as metrics, step = adaptation
    steps: ``rmse_deg/<protocol>/<horizon>ms``, ``<difference>_deg/...`` and the
    interval's bounds (``..._low``, ``..._high``), each seed's error as
    ``seed<k>/rmse_deg/...``; ``params``: per network its params (an ablation's
    overrides)."""
    from exoadapt.tracking.runs import Store, TrackedRun, provenance_tags

    store = Store.from_sentinel(store_ready)
    digest = hashlib.sha256(table.to_csv(index=False).encode()).hexdigest()[:16]
    tags = provenance_tags(digest)
    parent = TrackedRun(store, "evaluation", name, tags=tags)
    try:
        for path in artifacts:
            parent.log_artifact(path)
        for network, rows in table.groupby(name_column, sort=False):
            child = TrackedRun(
                store,
                "evaluation",
                f"{name}/{network}",
                params=(params or {}).get(network),
                tags=tags,
                parent_run_id=parent.run_id,
            )
            try:
                for steps, at_steps in rows.groupby("steps"):
                    metrics = {}
                    for row in at_steps.to_dict("records"):
                        where = f"{row['protocol']}/{row['horizon_ms']}ms"
                        if row["seed"] != POOLED:
                            metrics[f"seed{row['seed']}/rmse_deg/{where}"] = row["rmse_deg"]
                            continue
                        metrics[f"rmse_deg/{where}"] = row["rmse_deg"]
                        for suffix in ("", "_low", "_high"):
                            column = f"{difference}{suffix}_deg"
                            metrics[f"{column}/{where}"] = row[column]
                    items = [(k, v) for k, v in metrics.items() if np.isfinite(v)]
                    for start in range(0, len(items), 500):  # MLflow takes 1000 a batch
                        child.log_metrics(dict(items[start : start + 500]), int(steps))
            except BaseException:
                child.finish("FAILED")
                raise
            child.finish()
    except BaseException:
        parent.finish("FAILED")
        raise
    parent.finish()
