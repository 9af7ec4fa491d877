"""Reading a training experiment's steps without composing the app's config."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

import exoadapt.meta.train  # noqa: F401 (registers the schema the composition needs)
from exoadapt.meta.experiments import EXPERIMENT_DIR, experiment_steps
from exoadapt.paths import CONFIG_DIR


@pytest.mark.parametrize("name", sorted(p.stem for p in EXPERIMENT_DIR.glob("*.yaml")))
def test_the_steps_are_hydras_for_every_experiment(name):
    with initialize_config_dir(str(CONFIG_DIR / "train"), version_base="1.3"):
        composed = compose("config", [f"experiment={name}"])
    assert experiment_steps(name) == composed.train.steps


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
