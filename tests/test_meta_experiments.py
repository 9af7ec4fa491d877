"""Reading a training experiment's steps without composing the app's config."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

import exoadapt.meta.train  # noqa: F401 (registers the schema the composition needs)
from exoadapt.meta.experiments import (
    EXPERIMENT_DIR,
    experiment_log_every,
    experiment_steps,
    walltime_matched_overrides,
)
from exoadapt.paths import CONFIG_DIR


@pytest.mark.parametrize("name", sorted(p.stem for p in EXPERIMENT_DIR.glob("*.yaml")))
def test_the_steps_are_hydras_for_every_experiment(name):
    with initialize_config_dir(str(CONFIG_DIR / "train"), version_base="1.3"):
        composed = compose("config", [f"experiment={name}"])
    assert experiment_steps(name) == composed.train.steps
    assert experiment_log_every(name) == composed.train.log_every


def test_defaults_and_own_values_merge_in_order(tmp_path):
    (tmp_path / "base.yaml").write_text("# @package _global_\ntrain:\n  steps: 40\n")
    (tmp_path / "own.yaml").write_text("defaults:\n  - base\ntrain:\n  steps: 7\n")
    (tmp_path / "first.yaml").write_text("defaults:\n  - _self_\n  - base\ntrain:\n  steps: 7\n")
    (tmp_path / "inherits.yaml").write_text("defaults:\n  - base\nmaml:\n  inner_steps: 1\n")
    assert experiment_steps("own", tmp_path) == 7  # its own value after its defaults
    assert experiment_steps("first", tmp_path) == 40  # _self_ first: the default wins
    assert experiment_steps("inherits", tmp_path) == 40


def test_a_bad_experiment_is_named(tmp_path):
    (tmp_path / "none.yaml").write_text("maml:\n  inner_steps: 1\n")
    (tmp_path / "loop_a.yaml").write_text("defaults:\n  - loop_b\n")
    (tmp_path / "loop_b.yaml").write_text("defaults:\n  - loop_a\n")
    with pytest.raises(ValueError, match=r"none\.yaml: train\.steps must be set"):
        experiment_steps("none", tmp_path)
    with pytest.raises(ValueError, match="include each other"):
        experiment_steps("loop_a", tmp_path)
    with pytest.raises(ValueError, match=r"no training experiment 'missing'"):
        experiment_steps("missing", tmp_path)


def test_the_walltime_baseline_takes_the_ratio_of_steps_and_validates_as_often(tmp_path):
    (tmp_path / "meta.yaml").write_text(
        "train:\n  steps: 300\n  log_every: 10\n  checkpoint_every: 50\n"
    )
    overrides = walltime_matched_overrides("meta", "pre/model.pt", 9.3, tmp_path)
    assert overrides == [
        "train.objective=pretrain",
        "train.init_model=pre/model.pt",
        "train.steps=2790",
        "train.log_every=93",  # 30 validations, as meta-training's 300 / 10
        "train.checkpoint_every=465",  # every fifth, as meta-training's 50 / 10
    ]
    (tmp_path / "never.yaml").write_text(
        "train:\n  steps: 30\n  log_every: 10\n  checkpoint_every: 0\n"
    )
    assert "train.checkpoint_every=0" in walltime_matched_overrides("never", "m", 2.0, tmp_path)
    assert "train.steps=3" in walltime_matched_overrides("meta", "m.pt", 0.01, tmp_path)
    assert "train.log_every=1" in walltime_matched_overrides("meta", "m.pt", 0.01, tmp_path)
    for ratio in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="step cost ratio must be positive"):
            walltime_matched_overrides("meta", "m.pt", ratio, tmp_path)
    (tmp_path / "quiet.yaml").write_text("train:\n  steps: 30\n  checkpoint_every: 0\n")
    with pytest.raises(ValueError, match=r"quiet\.yaml: train\.log_every must be set"):
        walltime_matched_overrides("quiet", "m.pt", 2.0, tmp_path)
