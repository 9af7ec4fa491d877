"""The evaluation's settings (config ``evaluation`` block, schema-checked)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from exoadapt.dataset.contract import PROTOCOLS
from exoadapt.evaluation.primitives import ProMPSettings

# The methods an evaluation scores: three adapted on the demonstration step by step (the
# meta-learned network, the pretrained one, and the pretrained one trained on for as many
# further steps as meta-training took: the compute-matched baseline), the rest baselines
# with one value each.
MATCHED_METHOD = "pretrain_matched_finetune"
ADAPTED_METHODS = ("meta", "pretrain_finetune", MATCHED_METHOD)
METHODS = (*ADAPTED_METHODS, "scratch", "promp", "zero_order_hold", "constant_velocity")
# Beside the compute-matched baseline in the fair comparison (target meta_ablations, not
# the study's evaluation): the pretrained network trained on for the ordinary steps that
# cost as much time as meta-training's steps (rule walltime_pretrain), adapted the same way.
WALLTIME_METHOD = "pretrain_walltime_finetune"

EVALUATION_PROTOCOLS = tuple(p for p in PROTOCOLS if p != "meta_train")
# The dataset's evaluation protocols and the one on real recordings (evaluation.recordings).
REAL_PROTOCOL = "real_recording"
SCORED_PROTOCOLS = (*EVALUATION_PROTOCOLS, REAL_PROTOCOL)


@dataclass(frozen=True)
class EvaluationSettings:
    horizons_ms: tuple[int, ...] = (10, 50, 100, 200)  # scored ahead of the window's end
    max_steps: int = 10  # adaptation steps scored: 0 .. max_steps
    support_windows: int = 128  # demonstration windows the adaptation reads per trajectory
    query_starts: int = 64  # scoring windows per trajectory
    confidence: float = 0.95  # of the intervals
    scratch_steps: int = 300  # Adam steps of the train-from-scratch baseline
    scratch_lr: float = 1e-3
    chunk: int = 64  # trajectories adapted together (bounds memory)
    headline_protocol: str = "unseen_task_unseen_user"
    headline_steps: int = 5  # deployment: five steps on one demonstration
    headline_horizon_ms: int = 100
    # Score the study's real recordings and videos too, as protocol "real_recording".
    real_recordings: bool = True
    promp: ProMPSettings = field(default_factory=ProMPSettings)

    def __post_init__(self) -> None:
        if self.max_steps < 0:
            raise ValueError(f"evaluation.max_steps must be at least 0, got {self.max_steps}")
        counts = {
            "support_windows": self.support_windows,
            "query_starts": self.query_starts,
            "scratch_steps": self.scratch_steps,
            "chunk": self.chunk,
        }
        for name, value in counts.items():
            if value < 1:
                raise ValueError(f"evaluation.{name} must be at least 1, got {value}")
        if not self.horizons_ms or min(self.horizons_ms) < 1:
            raise ValueError(f"evaluation.horizons_ms must be positive, got {self.horizons_ms}")
        if not 0 < self.confidence < 1:
            raise ValueError(f"evaluation.confidence must be in (0, 1), got {self.confidence}")
        if not (math.isfinite(self.scratch_lr) and self.scratch_lr > 0):
            raise ValueError(f"evaluation.scratch_lr must be positive, got {self.scratch_lr}")
        if self.headline_protocol not in EVALUATION_PROTOCOLS:
            raise ValueError(
                f"evaluation.headline_protocol must be one of {EVALUATION_PROTOCOLS}, "
                f"got {self.headline_protocol!r}"
            )
        if self.headline_horizon_ms not in self.horizons_ms:
            raise ValueError(
                f"evaluation.headline_horizon_ms {self.headline_horizon_ms} is not one of "
                f"the scored horizons {self.horizons_ms}"
            )
        if not 0 <= self.headline_steps <= self.max_steps:
            raise ValueError(
                f"evaluation.headline_steps {self.headline_steps} is outside 0 .. "
                f"max_steps {self.max_steps}"
            )

    def horizon_samples(self, rate_hz: float) -> tuple[int, ...]:
        """The horizons in samples at ``rate_hz``; each must be a whole number of them."""
        samples = []
        for ms in self.horizons_ms:
            exact = ms * rate_hz / 1000.0
            if abs(exact - round(exact)) > 1e-9 or round(exact) < 1:
                raise ValueError(
                    f"evaluation.horizons_ms: {ms} ms is not a whole number of samples at "
                    f"{rate_hz:g} Hz"
                )
            samples.append(round(exact))
        return tuple(samples)

    @classmethod
    def from_config(cls, block: Mapping[str, Any]) -> EvaluationSettings:
        values = dict(block)
        values["horizons_ms"] = tuple(values.get("horizons_ms", cls.horizons_ms))
        values["promp"] = ProMPSettings(**dict(values.get("promp") or {}))
        return cls(**values)
