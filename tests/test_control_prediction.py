"""The network as the session's predictor: windows built as the dataset builds them,
adaptation on the demonstration as deployment's ``adapt``, and a session driven by it."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch

from exoadapt.control.device import read_device
from exoadapt.control.prediction import NetworkPredictor, demonstration_windows, features
from exoadapt.control.runner import SessionRequest, run_session
from exoadapt.dataset.windows import Normalisation
from exoadapt.meta.checkpoint import ModelFile, write_model_file
from exoadapt.meta.maml import MAML, MAMLConfig, adapt, predict
from exoadapt.model.network import NetworkConfig
from exoadapt.model.rollout import VelocityRule
from exoadapt.retarget.contract import elbow_table_of

NORMALISATION = Normalisation(q_mean=1.0, q_std=0.4, dq_mean=0.0, dq_std=2.0)
RATE_HZ = 100.0
TINY = NetworkConfig(latent_dim=4, conv_channels=2, mlp_hidden=(8,), encoder_hidden=(8,))


def motion(seconds: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0, seconds, 1 / RATE_HZ)
    return t, 1.0 + 0.3 * np.sin(2 * np.pi * 0.5 * t)


def tiny_model(rollout_steps: int = 1) -> ModelFile:
    config = MAMLConfig(inner_steps=2, deploy_steps=2, rollout_steps=rollout_steps)
    velocity = None
    if rollout_steps > 1:
        velocity = VelocityRule.of(NORMALISATION, RATE_HZ)
    return ModelFile.of(MAML(TINY, config, seed=3, velocity=velocity))


def test_windows_are_the_datasets_features():
    t, q = motion()
    x = features(q, NORMALISATION, RATE_HZ)
    assert x.shape == (len(q) - 1, 2)
    np.testing.assert_allclose(x[:, 0], (q[1:] - 1.0) / 0.4, rtol=1e-6)
    np.testing.assert_allclose(x[:, 1], np.diff(q) * RATE_HZ / 2.0, rtol=1e-5)  # backward
    predictor = NetworkPredictor(tiny_model(), NORMALISATION, RATE_HZ)
    # A 500 Hz history resamples to the 100 Hz window ending at its newest sample.
    fast = np.arange(0, 1, 1 / 500)
    window = predictor.window_features(fast, np.interp(fast, t, q))
    grid = fast[-1] - np.arange(TINY.window, -1, -1) / RATE_HZ
    expected = features(np.interp(grid, t, q), NORMALISATION, RATE_HZ)
    np.testing.assert_allclose(window, expected, rtol=1e-6)
    assert window.shape == (TINY.window, 2)


def test_demonstration_windows_and_their_futures():
    _, q = motion()
    demo = demonstration_windows(q, NORMALISATION, RATE_HZ, window=20, future_steps=10)
    assert demo.x.shape == (128, 20, 2) and demo.future.shape == (128, 10)
    assert torch.equal(demo.y, demo.future[:, 0])
    angles = (q[1:] - 1.0) / 0.4
    np.testing.assert_allclose(demo.x[0, :, 0], angles[:20], rtol=1e-6)
    np.testing.assert_allclose(demo.future[0], angles[20:30], rtol=1e-6)
    with pytest.raises(ValueError, match="needs"):
        demonstration_windows(q[:25], NORMALISATION, RATE_HZ, window=20, future_steps=10)


@pytest.mark.parametrize("rollout_steps", [1, 3])
def test_the_predictor_adapts_as_deployment_does(rollout_steps):
    model = tiny_model(rollout_steps)
    _, q = motion()
    predictor = NetworkPredictor(model, NORMALISATION, RATE_HZ, demonstration_q=q)
    demo = demonstration_windows(q, NORMALISATION, RATE_HZ, TINY.window, rollout_steps)
    network = model.network()
    params = {k: v.detach() for k, v in network.named_parameters()}
    rule = VelocityRule.of(NORMALISATION, RATE_HZ) if rollout_steps > 1 else None
    expected = adapt(
        network,
        params,
        demo.x,
        demo.y,
        steps=2,
        rates=model.maml_config.inner_lr,
        support_future=demo.future if rule else None,
        rule=rule,
        max_grad_norm=model.maml_config.inner_max_grad_norm,
    )
    for name, value in expected.items():
        assert torch.allclose(predictor.params[name], value), name
    assert any(not torch.equal(predictor.params[k], params[k]) for k in params)
    times = np.arange(30) / RATE_HZ
    # The numpy fast path predicts what the functional network does.
    x = torch.from_numpy(predictor.window_features(times, q[:30])).unsqueeze(0)
    with torch.no_grad():
        reference = predict(network, expected, x, predictor.z.unsqueeze(0))
    predicted = predictor.predict(times, q[:30], np.zeros(30))
    assert predicted == pytest.approx(float(NORMALISATION.angle_rad(float(reference[0]))), abs=1e-6)


def test_a_session_driven_by_the_network(tmp_path):
    path = tmp_path / "model.pt"
    write_model_file(path, tiny_model())
    dataset = tmp_path / "dataset"
    dataset.mkdir()
    manifest = {
        "normalisation": {"q": {"mean": 1.0, "std": 0.4}, "dq": {"mean": 0.0, "std": 2.0}},
        "rate_hz": RATE_HZ,
    }
    (dataset / "manifest.json").write_text(json.dumps(manifest))
    t, q = motion()
    demo = tmp_path / "demo.parquet"
    elbow_table_of(t, q).to_parquet(demo)
    request = SessionRequest(
        subject="S01",
        task="network",
        out=tmp_path / "session",
        model=path,
        demo=demo,
        dataset=dataset,
        channel=f"prediction-test-{os.getpid()}",
        duration_s=1.0,
        rate_hz=50.0,
    )
    summary = run_session(request, device=read_device())
    assert summary["stop_reason"] == "end_of_session", summary["stop_message"]
    with pytest.raises(ValueError, match="needs a reference"):
        SessionRequest(subject="S01", task="x", out=tmp_path / "y")
