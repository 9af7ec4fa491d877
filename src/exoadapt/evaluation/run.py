"""Scoring every method on every evaluation trajectory (DESIGN section 5).

Methods (``METHODS``):

- ``meta``: the meta-learned network, adapted 0 .. max_steps steps on the demonstration;
- ``pretrain_finetune``: the network pretrained on all meta-training tasks (same data and
  budget as meta-training, ``train.objective=pretrain``), fine-tuned with the same steps,
  rates and demonstration;
- ``pretrain_matched_finetune``: the compute-matched baseline, that network trained on for
  as many further steps as meta-training took from it (rule pretrain_matched), fine-tuned
  the same way: meta-learning against as many steps of ordinary training;
- ``pretrain_walltime_finetune`` (scored only by target meta_ablations' fair comparison):
  that network trained on instead for the ordinary steps that take as long as
  meta-training's steps (rule walltime_pretrain), fine-tuned the same way;
- ``scratch``: the same network freshly initialised and trained on the demonstration
  alone (``scratch_steps`` Adam steps, full batch, the one-step loss: see
  ``forecast.scratch_parameters``);
- ``promp``: a ProMP learned from the demonstration's segments, conditioned on the
  observed window (``exoadapt.evaluation.primitives``);
- ``zero_order_hold`` and ``constant_velocity``: no learning.

Score: per trajectory, method, adaptation steps and horizon, the RMSE in rad of the
forecast at that horizon over the trajectory's scoring windows (``per_trajectory``, one
row each). Methods that do not take adaptation steps have one row per trajectory and
horizon, with ``steps`` the number of optimiser steps they used (0 for none).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping

import numpy as np
import pandas as pd
import torch

from exoadapt.evaluation.data import EvaluationSet
from exoadapt.evaluation.forecast import (
    NetworkModel,
    adaptation_path,
    constant_velocity,
    initial_parameters,
    network_forecast,
    scratch_parameters,
    zero_order_hold,
)
from exoadapt.evaluation.primitives import fit_promp
from exoadapt.evaluation.settings import MATCHED_METHOD, WALLTIME_METHOD, EvaluationSettings
from exoadapt.model.network import TaskNetwork

log = logging.getLogger(__name__)

PER_TRAJECTORY_COLUMNS = (
    "trajectory",
    "unit",
    "protocol",
    "task",
    "performer",
    "arm",
    "method",
    "steps",
    "horizon_ms",
    "rmse_rad",
)


def horizon_rmse(forecast: torch.Tensor, truth: torch.Tensor, horizons: tuple[int, ...]):
    """(M, len(horizons)) RMSE over the scoring windows of forecasts (M, Q, H) at each
    horizon (samples ahead, 1-based)."""
    index = torch.as_tensor([h - 1 for h in horizons])
    error = (forecast[..., index] - truth[..., index]).double()
    return error.square().mean(dim=1).sqrt().numpy()


def chunks(count: int, size: int) -> Iterator[slice]:
    for start in range(0, count, size):
        yield slice(start, min(start + size, count))


def score_chunk(
    data: EvaluationSet,
    rows: slice,
    adapted: Mapping[str, NetworkModel],
    scratch_network: TaskNetwork | None,
    settings: EvaluationSettings,
    horizons: tuple[int, ...],
    seed: int,
) -> dict[tuple[str, int], np.ndarray]:
    """(method, steps) -> (m, len(horizons)) RMSE for the trajectories in ``rows``: each
    network of ``adapted`` (method -> model) after 0 .. max_steps steps and, with
    ``scratch_network`` (the architecture the scratch baseline trains afresh), the
    baselines. Every method's numbers depend on its own inputs alone, so scoring them in
    parts gives the same numbers as all at once."""
    sx, sy, sf = data.support_x[rows], data.support_y[rows], data.support_future[rows]
    qx, truth = data.query_x[rows], data.future_rad[rows]
    norm, rate, longest = data.normalisation, data.rate_hz, max(horizons)
    scores: dict[tuple[str, int], np.ndarray] = {}
    if scratch_network is not None:
        scores[("zero_order_hold", 0)] = horizon_rmse(
            zero_order_hold(qx, longest, norm), truth, horizons
        )
        scores[("constant_velocity", 0)] = horizon_rmse(
            constant_velocity(qx, longest, norm, rate), truth, horizons
        )
    for name, model in adapted.items():
        path = adaptation_path(model, sx, sy, settings.max_steps, sf)
        for steps, params in enumerate(path):
            forecast = network_forecast(model.network, params, sx, sy, qx, longest, norm, rate)
            scores[(name, steps)] = horizon_rmse(forecast, truth, horizons)
    if scratch_network is None:
        return scores
    scratch = scratch_parameters(
        scratch_network,
        initial_parameters(scratch_network, seed),
        sx,
        sy,
        settings.scratch_steps,
        settings.scratch_lr,
    )
    forecast = network_forecast(scratch_network, scratch, sx, sy, qx, longest, norm, rate)
    scores[("scratch", settings.scratch_steps)] = horizon_rmse(forecast, truth, horizons)
    promp = []
    observed = norm.angle_rad(qx[..., 0]).double().numpy()
    for offset, row in enumerate(range(rows.start, rows.stop)):
        model = fit_promp(data.support_q[row], data.window, horizons, settings.promp)
        predicted = model.forecast(observed[offset])
        wanted = truth[offset][:, [h - 1 for h in horizons]].double().numpy()
        promp.append(np.sqrt(np.mean((predicted - wanted) ** 2, axis=0)))
    scores[("promp", 0)] = np.stack(promp)
    return scores


def evaluate(
    data: EvaluationSet,
    meta: NetworkModel | None,
    pretrain: NetworkModel | None,
    settings: EvaluationSettings,
    seed: int,
    matched: NetworkModel | None = None,
    baselines: bool = True,
    walltime: NetworkModel | None = None,
) -> pd.DataFrame:
    """The per-trajectory table (``PER_TRAJECTORY_COLUMNS``) of every method; with ``meta``
    None, of every method but ``meta`` (rule ``evaluate_baselines``, which needs no
    meta-learned model), with ``pretrain`` None of ``meta`` (and ``matched``) alone. The
    scratch baseline trains the pretrained network's architecture afresh (meta-training's,
    by default). ``matched``: the compute-matched pretrained network, if scored;
    ``baselines`` False: the networks alone (no scratch, ProMP, hold or velocity rows);
    ``walltime``: the wall-time-matched pretrained network, if scored."""
    models = {"meta": meta, "pretrain": pretrain, "matched": matched, "walltime": walltime}
    if not any(models.values()):
        raise ValueError("evaluate needs at least one of the networks: meta-learned, pretrained")
    for name, model in models.items():
        if model is None:
            continue
        config = model.network.config
        if config.window != data.window or config.horizon != 1:
            raise ValueError(
                f"the {name} model reads windows of {config.window} and predicts "
                f"{config.horizon} step(s) ahead; the evaluation rolls out one-step models "
                f"of the dataset's window ({data.window})"
            )
    adapted = {
        method: model
        for method, model in (
            ("meta", meta),
            ("pretrain_finetune", pretrain),
            (MATCHED_METHOD, matched),
            (WALLTIME_METHOD, walltime),
        )
        if model is not None
    }
    scratch_network = pretrain.network if pretrain is not None and baselines else None
    horizons = settings.horizon_samples(data.rate_hz)
    if max(horizons) > data.max_horizon:
        raise ValueError(
            f"horizons up to {max(horizons)} samples, the set holds {data.max_horizon}"
        )
    frames = []
    for rows in chunks(len(data), settings.chunk):
        log.info("scoring trajectories %d-%d of %d", rows.start + 1, rows.stop, len(data))
        for (method, steps), rmse in score_chunk(
            data, rows, adapted, scratch_network, settings, horizons, seed
        ).items():
            infos = data.trajectories[rows]
            for column, ms in enumerate(settings.horizons_ms):
                frames.append(
                    pd.DataFrame(
                        {
                            "trajectory": [i.trajectory for i in infos],
                            "unit": [i.unit for i in infos],
                            "protocol": [i.protocol for i in infos],
                            "task": [i.task for i in infos],
                            "performer": [i.performer for i in infos],
                            "arm": [i.arm for i in infos],
                            "method": method,
                            "steps": steps,
                            "horizon_ms": ms,
                            "rmse_rad": rmse[:, column],
                        }
                    )
                )
    return sorted_table(pd.concat(frames, ignore_index=True))


def sorted_table(table: pd.DataFrame) -> pd.DataFrame:
    """The per-trajectory rows in their one order (a row per protocol, method, steps,
    horizon and trajectory, so the order does not depend on how they were scored),
    checked finite."""
    keys = ["protocol", "method", "steps", "horizon_ms", "trajectory"]
    if table.duplicated(keys).any():
        raise ValueError("per-trajectory rows scored twice")
    table = table.sort_values(keys, ignore_index=True)
    if not np.all(np.isfinite(table["rmse_rad"])):
        bad = table.loc[~np.isfinite(table["rmse_rad"]), ["method", "steps"]].drop_duplicates()
        raise FloatingPointError(f"non-finite errors from {bad.to_dict('records')}")
    return table[list(PER_TRAJECTORY_COLUMNS)]
