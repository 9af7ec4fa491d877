"""MAML speed and meta-gradient agreement: our ``exoadapt.meta.maml`` (torch.func, the 16
tasks of a meta-batch batched by vmap) against ``higher`` (the same computation, tasks
looped, since higher cannot vmap).

Both run the default network (``NetworkConfig()``) and the default rule (``MAMLConfig()``):
second order, K inner SGD steps at rate alpha on the support loss, the query loss after
the last step, Adam on the meta-parameters. Both learners start from the same seed, so
from the same weights, and see the same meta-batches; each draws its z noise from its own
generator. A meta-step is everything an outer step costs: drawing the noise, the inner
loops, the meta gradient, Adam. ``higher`` follows its usual MAML pattern: one
``innerloop_ctx`` (SGD, ``copy_initial_weights=False``, ``track_higher_grads=True``) and one
backward per task (``exoadapt.meta.reference.higher_meta_backward``).

Reported:

- ``meta_steps_per_s``, ``higher_meta_steps_per_s``: meta-steps / wall time, the median of
  REPEATS runs of STEPS_PER_REPEAT meta-steps each, ours and higher's interleaved;
  ``ratio_vs_higher`` = ours / higher's.
- ``study_meta_steps_per_s``, ``library_conv_meta_steps_per_s``: meta-steps at the study's
  meta-training settings (``config/train/experiment/meta_training.yaml``'s ``maml``: losses
  over 10-step rollouts, which call the convolutions ten times as often), ours and the
  same with the network's convolutions as ``nn.Conv1d`` on the padded window, channels
  first (the form before ``exoadapt.model.network.causal_convolution``), interleaved;
  ``ratio_vs_library_conv`` = ours / theirs. By CPU time (this process, every thread), not
  wall: a library convolution may start threads of its own that wall time would not charge
  it for. ``details`` has both CPU times per meta-step.
- ``study_pretrain_steps_per_s``, ``meta_over_pretrain_step_cost``: ordinary training steps
  (``pretrain_step``) at the pretraining experiment's settings on the same batches, by CPU
  time, interleaved with the study's meta-steps, and a meta-step's time over one of them:
  the ratio the wall-time-matched baseline takes (config ``meta_ablations.
  walltime_step_cost_ratio``, shown beside as ``configured_step_cost_ratio``).
- ``max_abs_grad_diff``: the largest difference between the two meta gradients, over
  every parameter, on identical inputs (weights, batch and noise), before any step.
- ``adapt_5_steps_ms``: deployment, ``MAML.adapt`` (five steps, z at the posterior mean)
  on every support window of one demonstration; the median of ADAPT_REPEATS.
- ``predict_p99_ms``: one prediction (one window, the adapted parameters, z given, under
  ``torch.inference_mode``) through ``exoadapt.meta.maml.predict``; the 99th percentile of
  PREDICT_CALLS calls.

Inputs: real windows from ``results/dataset`` (meta_train batches from the seeded sampler;
the demonstration: the support part of the first dumbbell_lift trajectory of the evaluation
partition) when the dataset exists, else synthetic windows of the same shapes; ``inputs``
says which. Everything runs in this process on one thread: ``torch.set_num_threads(1)``
(tiny networks run fastest on one; the setting is restored afterwards).
"""

from __future__ import annotations

import contextlib
import json
import math
import statistics
import time
from dataclasses import asdict
from importlib.metadata import version
from pathlib import Path

import torch
import yaml
from torch.nn import functional as F

REPO = Path(__file__).resolve().parents[1]
DATASET = REPO / "results/dataset"
DEMO_TASK = "dumbbell_lift"
SEED = 7
BATCHES = 4  # distinct meta-batches, cycled
REPEATS = 5
STEPS_PER_REPEAT = 3
WARMUP_STEPS = 2
ADAPT_REPEATS = 15
PREDICT_CALLS = 3000
CPU = time.process_time
SYNTHETIC_DEMO_WINDOWS = 900  # about the support part of a dataset trajectory

TARGETS = {
    "ratio_vs_higher": (">=", 3.0),
    "ratio_vs_library_conv": (">=", 1.1),
    "max_abs_grad_diff": ("<", 1e-5),
    "adapt_5_steps_ms": ("<=", 200.0),
    "predict_p99_ms": ("<=", 1.0),
}


def _real_inputs(maml_config, network_config, rollout_steps: int):
    from exoadapt.dataset.contract import SHARD_COLUMNS, read_table
    from exoadapt.dataset.sampler import MetaBatchSampler, read_shards
    from exoadapt.dataset.windows import Normalisation, WindowSpec, trajectory_windows
    from exoadapt.model.rollout import VelocityRule

    manifest = json.loads((DATASET / "manifest.json").read_text())
    spec = WindowSpec.from_manifest(manifest)
    if spec != network_config.window_spec:
        raise RuntimeError(f"the dataset's windows {spec} differ from the network's")
    shards = read_shards(DATASET, manifest, "meta_train")

    def sampled(rollout: int):
        sampler = MetaBatchSampler.from_manifest(
            shards, manifest, seed=SEED, rollout_steps=rollout,
            tasks_per_batch=maml_config.tasks_per_batch,
            support_windows=maml_config.support_windows,
            query_windows=maml_config.query_windows,
        )  # fmt: skip
        return [sampler.batch(i) for i in range(BATCHES)]

    batches, rolled = sampled(1), sampled(rollout_steps)
    entries = [s for s in manifest["shards"] if s["partition"] == "evaluation"]
    entry = next((s for s in entries if s["task"] == DEMO_TASK), entries[0])
    frame = read_table(DATASET / entry["path"], SHARD_COLUMNS)
    first = sorted(frame["trajectory"].unique())[0]
    normalisation = Normalisation.from_manifest(manifest)
    demo = trajectory_windows(frame[frame["trajectory"] == first], spec, normalisation)
    velocity = VelocityRule.of(normalisation, float(manifest["rate_hz"]))
    source = {
        "kind": "real",
        "dataset": str(DATASET.relative_to(REPO)),
        "meta_batches": f"meta_train, seed {SEED}, batches 0..{BATCHES - 1}",
        "demo": f"evaluation/{entry['task']}: support part of {first}",
    }
    return batches, (demo.support.x, demo.support.y), (rolled, velocity), source


def _synthetic_inputs(maml_config, network_config, rollout_steps: int):
    from exoadapt.dataset.sampler import MetaBatch
    from exoadapt.model.rollout import VelocityRule

    generator = torch.Generator().manual_seed(SEED)
    window, tasks = network_config.window, maml_config.tasks_per_batch

    def sines(batch_shape: tuple[int, ...]):
        # Elbow-like motion: normalised angle and velocity of sines, one tempo per task.
        frequency = 0.3 + 1.5 * torch.rand(*batch_shape[:1], *[1] * len(batch_shape),
                                           generator=generator)  # fmt: skip
        phase = 2 * math.pi * torch.rand(*batch_shape, 1, generator=generator)
        t = phase + 2 * math.pi * frequency * 0.01 * torch.arange(window + rollout_steps)
        x = torch.stack([torch.sin(t[..., :window]), torch.cos(t[..., :window])], dim=-1)
        return x, torch.sin(t[..., window]), torch.sin(t[..., window:])

    batches, rolled = [], []
    for _ in range(BATCHES):
        sx, sy, sf = sines((tasks, maml_config.support_windows))
        qx, qy, qf = sines((tasks, maml_config.query_windows))
        ids = tuple(f"synthetic{i}" for i in range(tasks))
        batches.append(MetaBatch(ids, sx, sy, qx, qy, sy, qy))
        rolled.append(MetaBatch(ids, sx, sy, qx, qy, sy, qy, sf, qf))
    demo_x, demo_y, _ = sines((1, SYNTHETIC_DEMO_WINDOWS))
    # cos is sin's derivative over 2 pi f per 0.01 s sample: the middle tempo's rule.
    velocity = VelocityRule(gain=1.0 / (2 * math.pi * 1.05 * 0.01), offset=0.0)
    source = {
        "kind": "synthetic",
        "why": f"{DATASET.relative_to(REPO)} does not exist (run the dataset stage first)",
        "meta_batches": "sines of one random tempo per task, the sampler's shapes",
        "demo": f"{SYNTHETIC_DEMO_WINDOWS} windows of one sine",
    }
    return batches, (demo_x[0], demo_y[0]), (rolled, velocity), source


def _meta_steps(step, batches, count: int, offset: int, clock=time.perf_counter) -> float:
    """Seconds of ``clock`` (wall by default; ``time.process_time``: this process's CPU,
    every thread) per meta-step over ``count`` steps."""
    started = clock()
    for i in range(count):
        step(batches[(offset + i) % len(batches)])
    return (clock() - started) / count


@contextlib.contextmanager
def _library_convolutions():
    """The predictor's features through ``nn.Conv1d`` on the padded window, channels first:
    the peer of ``exoadapt.model.network.causal_convolution``."""
    from exoadapt.model.network import Predictor

    def library(self, x):
        h0 = x.transpose(1, 2)
        h1 = F.relu(self.conv_1(F.pad(h0, (self.pads[0], 0)))) + self.skip(h0)
        return F.relu(self.conv_2(F.pad(h1, (self.pads[1], 0)))) + h1

    ours = Predictor.features
    Predictor.features = library
    try:
        yield
    finally:
        Predictor.features = ours


def _study_maml_config(pretraining: bool = False):
    """The study's meta-training settings (``pretraining``: its pretraining's, which take
    meta-training's and set their own): the default rule with the experiments' keys."""
    from exoadapt.meta.maml import MAMLConfig

    def keys(name: str) -> dict:
        path = REPO / f"config/train/experiment/{name}.yaml"
        return yaml.safe_load(path.read_text())["maml"]

    return MAMLConfig(**{**keys("meta_training"), **(keys("pretrain") if pretraining else {})})


def _configured_step_cost_ratio() -> float:
    config = yaml.safe_load((REPO / "config/config.yaml").read_text())
    return float(config["meta_ablations"]["walltime_step_cost_ratio"])


def _met(value: float, rule: tuple[str, float]) -> bool:
    operator, bound = rule
    return {">=": value >= bound, "<": value < bound, "<=": value <= bound}[operator]


def run() -> dict:
    from exoadapt.meta.maml import MAML, MAMLConfig, encode, predict
    from exoadapt.meta.reference import higher_meta_backward, higher_meta_gradient
    from exoadapt.model.network import NetworkConfig, parameter_count

    network_config, maml_config = NetworkConfig(), MAMLConfig()
    study_config = _study_maml_config()
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        if (DATASET / "manifest.json").is_file():
            inputs = _real_inputs(maml_config, network_config, study_config.rollout_steps)
        else:
            inputs = _synthetic_inputs(maml_config, network_config, study_config.rollout_steps)
        batches, (demo_x, demo_y), (rolled, velocity), source = inputs
        ours = MAML(network_config, maml_config, SEED)
        peer = MAML(network_config, maml_config, SEED)  # the same initial weights

        # Agreement first, on identical inputs, before either learner has stepped.
        noise = ours.draw_noise()
        our_gradient = ours.meta_gradient(batches[0], noise)
        peer_gradient = higher_meta_gradient(ours.network, batches[0], noise, maml_config.inner_lr)
        difference = max(
            float((our_gradient[name] - peer_gradient[name]).abs().max()) for name in peer_gradient
        )
        largest = max(float(g.abs().max()) for g in peer_gradient.values())

        def higher_step(batch) -> None:
            peer.optimizer.zero_grad(set_to_none=True)
            higher_meta_backward(peer.network, batch, peer.draw_noise(), maml_config.inner_lr)
            peer.optimizer.step()

        _meta_steps(ours.meta_step, batches, WARMUP_STEPS, 0)
        _meta_steps(higher_step, batches, WARMUP_STEPS, 0)
        our_times, peer_times = [], []
        # Interleaved, so that a load on the machine that comes and goes hits both alike.
        for repeat in range(REPEATS):
            offset = repeat * STEPS_PER_REPEAT
            our_times.append(_meta_steps(ours.meta_step, batches, STEPS_PER_REPEAT, offset))
            peer_times.append(_meta_steps(higher_step, batches, STEPS_PER_REPEAT, offset))
        our_rate = 1.0 / statistics.median(our_times)
        peer_rate = 1.0 / statistics.median(peer_times)

        # Ours against the library's convolutions at the study's settings, on learners of
        # the same initial weights.
        theirs = MAML(network_config, study_config, SEED, velocity=velocity)
        mine = MAML(network_config, study_config, SEED, velocity=velocity)
        ordinary = MAML(network_config, _study_maml_config(True), SEED, velocity=velocity)
        _meta_steps(mine.meta_step, rolled, WARMUP_STEPS, 0, CPU)
        _meta_steps(ordinary.pretrain_step, rolled, WARMUP_STEPS, 0, CPU)
        with _library_convolutions():
            _meta_steps(theirs.meta_step, rolled, WARMUP_STEPS, 0, CPU)
        cpu_times, library_times, pretrain_times = [], [], []
        for repeat in range(REPEATS):
            offset = repeat * STEPS_PER_REPEAT
            cpu_times.append(_meta_steps(mine.meta_step, rolled, STEPS_PER_REPEAT, offset, CPU))
            pretrain_times.append(
                _meta_steps(ordinary.pretrain_step, rolled, STEPS_PER_REPEAT, offset, CPU)
            )
            with _library_convolutions():
                library_times.append(
                    _meta_steps(theirs.meta_step, rolled, STEPS_PER_REPEAT, offset, CPU)
                )

        adapt_times = []
        for _ in range(ADAPT_REPEATS):
            started = time.perf_counter()
            adapted = ours.adapt(demo_x, demo_y, steps=5)
            adapt_times.append(time.perf_counter() - started)

        with torch.inference_mode():
            z, _ = encode(ours.network, adapted, demo_x, demo_y)
            window = demo_x[-1:].clone()
            predict_times = []
            for _ in range(PREDICT_CALLS):
                started = time.perf_counter()
                predict(ours.network, adapted, window, z)
                predict_times.append(time.perf_counter() - started)
        predict_times.sort()
        p99 = predict_times[math.ceil(0.99 * len(predict_times)) - 1]
        threads = torch.get_num_threads()
    finally:
        torch.set_num_threads(previous_threads)

    results = {
        "meta_steps_per_s": round(our_rate, 3),
        "higher_meta_steps_per_s": round(peer_rate, 3),
        "ratio_vs_higher": round(our_rate / peer_rate, 3),
        "study_meta_steps_per_s": round(1.0 / statistics.median(cpu_times), 3),
        "library_conv_meta_steps_per_s": round(1.0 / statistics.median(library_times), 3),
        "ratio_vs_library_conv": round(
            statistics.median(library_times) / statistics.median(cpu_times), 3
        ),
        "study_pretrain_steps_per_s": round(1.0 / statistics.median(pretrain_times), 3),
        "meta_over_pretrain_step_cost": round(
            statistics.median(cpu_times) / statistics.median(pretrain_times), 2
        ),
        "configured_step_cost_ratio": _configured_step_cost_ratio(),
        "max_abs_grad_diff": difference,
        "adapt_5_steps_ms": round(1000 * statistics.median(adapt_times), 3),
        "predict_p99_ms": round(1000 * p99, 4),
    }
    return {
        **results,
        "targets": {key: f"{op} {bound:g}" for key, (op, bound) in TARGETS.items()},
        "target_met": {
            **{key: _met(results[key], rule) for key, rule in TARGETS.items()},
            "all": all(_met(results[key], rule) for key, rule in TARGETS.items()),
        },
        "details": {
            "meta_step_ms": [round(1000 * t, 2) for t in our_times],
            "higher_meta_step_ms": [round(1000 * t, 2) for t in peer_times],
            "meta_step_cpu_ms": [round(1000 * t, 2) for t in cpu_times],
            "library_conv_meta_step_cpu_ms": [round(1000 * t, 2) for t in library_times],
            "pretrain_step_cpu_ms": [round(1000 * t, 2) for t in pretrain_times],
            "largest_abs_meta_grad": largest,
            "adapt_ms": [round(1000 * t, 2) for t in adapt_times],
            "predict_p50_ms": round(1000 * statistics.median(predict_times), 4),
            "demo_windows": int(demo_x.shape[0]),
        },
        "settings": {
            "second_order": not maml_config.first_order,
            "tasks_per_batch": maml_config.tasks_per_batch,
            "support_windows": maml_config.support_windows,
            "query_windows": maml_config.query_windows,
            "inner_steps": maml_config.inner_steps,
            "inner_lr": maml_config.inner_lr,
            "study_maml": asdict(study_config),
            "outer": f"Adam, lr {maml_config.outer_lr}",
            "network": asdict(network_config),
            "parameters": parameter_count(ours.network),
            "dtype": "float32",
            "threads": f"torch.set_num_threads(1) for every measurement (read back: {threads})",
            "inputs": source,
            "seed": SEED,
            "repeats": REPEATS,
            "meta_steps_per_repeat": STEPS_PER_REPEAT,
            "adapt_repeats": ADAPT_REPEATS,
            "predict_calls": PREDICT_CALLS,
        },
        "versions": {name: version(name) for name in ("torch", "higher")},
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
