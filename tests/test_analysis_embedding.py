"""t-SNE of policy features: separated groups score high, shuffled labels near chance, and
the same seed gives the same picture."""

from __future__ import annotations

import numpy as np
import pytest

from exoadapt.analysis.embedding import default_perplexity, embed


def clustered(seed: int, groups: int = 5, per_group: int = 5, dimensions: int = 400):
    rng = np.random.default_rng(seed)
    centres = rng.normal(0.0, 3.0, (groups, dimensions))
    features = np.concatenate([c + rng.normal(0.0, 1.0, (per_group, dimensions)) for c in centres])
    labels = [f"task{g}" for g in range(groups) for _ in range(per_group)]
    return features, labels


def test_separated_groups_score_high_and_shuffled_labels_near_chance():
    features, labels = clustered(0)
    result = embed(features, labels, seed=7)
    assert result.points.shape == (25, 2)
    assert result.perplexity < 25 and result.pca_dimensions == 24
    assert result.silhouette > 0.5 and result.knn_accuracy == 1.0
    assert result.chance_accuracy == pytest.approx(0.2)
    shuffled = list(np.random.default_rng(1).permutation(labels))
    blind = embed(features, shuffled, seed=7)
    assert blind.silhouette < 0.1 and blind.knn_accuracy < 0.5


def test_the_same_seed_gives_the_same_embedding():
    features, labels = clustered(3)
    first, again = embed(features, labels, seed=11), embed(features, labels, seed=11)
    np.testing.assert_array_equal(first.points, again.points)


def test_the_perplexity_stays_below_the_sample_count_and_bad_input_is_refused():
    assert default_perplexity(25) == pytest.approx(8.0)
    assert default_perplexity(1000) == 30.0
    features, labels = clustered(0)
    with pytest.raises(ValueError, match="perplexity"):
        embed(features, labels, seed=0, perplexity=25)
    with pytest.raises(ValueError, match="one label each"):
        embed(features, labels[:-1], seed=0)
    with pytest.raises(ValueError, match="2 groups"):
        embed(features, ["a"] * 25, seed=0)
    broken = features.copy()
    broken[3, 5] = np.nan
    with pytest.raises(ValueError, match="finite"):
        embed(broken, labels, seed=0)
