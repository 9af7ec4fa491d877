"""t-SNE of the adapted policies (the paper's figures 6 and 8), with a score beside it.

Definition (DESIGN section 5, "t-SNE"): a policy's features are the flattened change of
every adapted parameter (``exoadapt.subjects.adaptation``: ``parameter_change``), or the
task encoder's mean (``encoder_mean``). Features are standardised per dimension, reduced
by PCA to at most 50 dimensions (fewer when there are fewer samples), then embedded in 2-D
by scikit-learn's t-SNE with a fixed seed and a perplexity below the sample count. Beside
the picture: the silhouette of the groups (tasks or subjects) in the PCA space, where the
distances mean something, and the leave-one-out k-nearest-neighbour accuracy there
against chance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sklearn.decomposition import PCA
from sklearn.manifold import TSNE
from sklearn.metrics import silhouette_score
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import StandardScaler

MAX_PCA_DIMENSIONS = 50


@dataclass(frozen=True)
class Embedding:
    """2-D t-SNE coordinates of labelled samples, and how well the labels separate."""

    points: NDArray[np.float64]  # (n, 2)
    labels: tuple[str, ...]
    perplexity: float
    pca_dimensions: int
    pca_variance_kept: float  # share of the standardised variance the PCA keeps
    silhouette: float  # of the labels in the PCA space, -1..1
    knn_accuracy: float  # leave-one-out, k = knn_k, in the PCA space
    knn_k: int
    chance_accuracy: float  # the largest label's share


def default_perplexity(samples: int) -> float:
    """scikit-learn's 30, but below the sample count (it must be), at least 2."""
    return float(max(2.0, min(30.0, (samples - 1) / 3)))


def embed(
    features: NDArray[np.floating],
    labels: Sequence[str],
    seed: int,
    perplexity: float | None = None,
    knn_k: int = 3,
) -> Embedding:
    """Standardise, PCA to <= 50 dimensions, t-SNE to 2-D (seeded); score the labels."""
    x = np.asarray(features, dtype=np.float64)
    labels = tuple(str(label) for label in labels)
    if x.ndim != 2 or len(x) != len(labels):
        raise ValueError(f"features must be (n, d) with one label each, got {x.shape}")
    if len(x) < 5 or len(set(labels)) < 2:
        raise ValueError("an embedding needs at least 5 samples in at least 2 groups")
    if not np.all(np.isfinite(x)):
        raise ValueError("features must be finite")
    perplexity = default_perplexity(len(x)) if perplexity is None else float(perplexity)
    if not 0 < perplexity < len(x):
        raise ValueError(f"perplexity {perplexity} must lie below the {len(x)} samples")
    scaled = StandardScaler().fit_transform(x)
    dimensions = min(MAX_PCA_DIMENSIONS, len(x) - 1, x.shape[1])
    pca = PCA(n_components=dimensions, random_state=seed)
    reduced = pca.fit_transform(scaled)
    points = TSNE(
        n_components=2, perplexity=perplexity, random_state=seed, init="pca"
    ).fit_transform(reduced)
    encoded = np.unique(labels, return_inverse=True)[1]
    k = min(knn_k, len(x) - 1)
    hits = [
        KNeighborsClassifier(n_neighbors=k)
        .fit(np.delete(reduced, i, axis=0), np.delete(encoded, i))
        .predict(reduced[i : i + 1])[0]
        == encoded[i]
        for i in range(len(x))
    ]
    counts = np.bincount(encoded)
    return Embedding(
        points=np.asarray(points, dtype=np.float64),
        labels=labels,
        perplexity=perplexity,
        pca_dimensions=dimensions,
        pca_variance_kept=float(np.sum(pca.explained_variance_ratio_)),
        silhouette=float(silhouette_score(reduced, encoded)),
        knn_accuracy=float(np.mean(hits)),
        knn_k=k,
        chance_accuracy=float(counts.max() / counts.sum()),
    )
