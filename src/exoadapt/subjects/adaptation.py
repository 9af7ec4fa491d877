"""Adaptation of the meta-learned model to one subject and task: deployment's five steps
on the unpowered demonstration (``exoadapt.control.prediction.NetworkPredictor``), saved
as a model file the session runner loads without adapting again, with the policy
features the t-SNE figures use.

Policy features (DESIGN section 5, "t-SNE"): ``parameter_change``, the flattened change of
every adapted parameter (adapted minus meta-learned, in ``named_parameters`` order), the
main definition; and ``encoder_mean``, the task encoder's mean of q(z | demonstration).
For the t-SNE figures, each scored trial also gives a policy: the meta-learned model
adapted the same way on the elbow motion measured in that trial (``trial_policies``), so
that a subject has several policies per task, as the paper's five trials.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from exoadapt.control.prediction import ADAPTED_Z, NetworkPredictor, read_normalisation
from exoadapt.control.runner import elbow_angles
from exoadapt.errors import InputError
from exoadapt.io import load_npz_arrays, write_npz
from exoadapt.meta.checkpoint import ModelFile, read_model_file, write_model_file
from exoadapt.timeseries import resample


def adapted_model_file(meta: ModelFile, predictor: NetworkPredictor, demo_sha256: str) -> ModelFile:
    """The adapted parameters as a model file; the latent and the provenance in metadata."""
    state = {name: value.detach().clone() for name, value in predictor.params.items()}
    metadata = {
        **meta.metadata,
        ADAPTED_Z: [float(v) for v in predictor.z.detach().reshape(-1)],
        "adapted_on_sha256": demo_sha256,
        "adaptation_steps": int(meta.maml_config.deploy_steps),
    }
    return ModelFile(meta.network_config, meta.maml_config, state, meta.inner_lrs, metadata)


def policy_features(meta: ModelFile, predictor: NetworkPredictor) -> dict[str, np.ndarray]:
    network = meta.network()
    change = [
        (predictor.params[name].detach() - value.detach()).reshape(-1)
        for name, value in network.named_parameters()
    ]
    return {
        "parameter_change": torch.cat(change).numpy().astype(np.float32),
        "encoder_mean": predictor.z.detach().reshape(-1).numpy().astype(np.float32),
    }


def trial_policies(
    meta: ModelFile,
    normalisation,
    rate_hz: float,
    motions: Sequence[tuple[np.ndarray, np.ndarray]],
) -> dict[str, np.ndarray]:
    """Features of one policy per motion ``(t s, q rad)``, each resampled to ``rate_hz`` and
    adapted on as the demonstration is: arrays (len(motions), d)."""
    if not motions:
        raise ValueError("no motions to adapt on")
    samples = []
    for t, q in motions:
        _, on_grid = resample(t, q, rate_hz)
        predictor = NetworkPredictor(meta, normalisation, rate_hz, demonstration_q=on_grid)
        samples.append(policy_features(meta, predictor))
    return {key: np.stack([sample[key] for sample in samples]) for key in samples[0]}


def adapt_to_demonstration(
    model_path: Path,
    dataset_dir: Path,
    demo_table: Path,
    arm: str,
    out_model: Path,
    out_features: Path,
) -> dict:
    """Adapt on one arm of the demonstration; write the adapted model and its features."""
    meta = read_model_file(model_path)
    normalisation, rate_hz = read_normalisation(dataset_dir)
    t, q = elbow_angles(demo_table, arm)
    if abs(np.median(np.diff(t)) * rate_hz - 1) > 0.01:
        raise InputError(demo_table, f"not sampled at the dataset's {rate_hz} Hz", "t")
    predictor = NetworkPredictor(meta, normalisation, rate_hz, demonstration_q=q)
    demo_sha256 = hashlib.sha256(Path(demo_table).read_bytes()).hexdigest()
    write_model_file(out_model, adapted_model_file(meta, predictor, demo_sha256))
    features = policy_features(meta, predictor)
    write_npz(out_features, features)  # reproducible bytes, never pickled
    return {
        "arm": arm,
        "demo_samples": len(q),
        "steps": int(meta.maml_config.deploy_steps),
        "parameter_change_norm": float(np.linalg.norm(features["parameter_change"])),
    }


def read_policy_features(path: Path) -> dict[str, np.ndarray]:
    """A policy feature file's arrays (never unpickled; bad files are InputErrors)."""
    return load_npz_arrays(path, keys=("parameter_change", "encoder_mean"))
