"""The model file of a meta-trained network (DESIGN section 4, ``results/train/``): what
deployment needs to rebuild the network and adapt it, and nothing that needs unpickling.

The file is a ``torch.save`` of plain containers only (the configs as dicts, tensors,
strings and numbers), read back with ``torch.load(weights_only=True)``, which refuses
arbitrary objects; then checked: the format version, the configs' fields, and that the
weights fit the network the config describes.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import torch

from exoadapt.errors import InputError
from exoadapt.io import atomic_write_with
from exoadapt.meta.maml import MAML, MAMLConfig, on_cpu
from exoadapt.model.network import NetworkConfig, TaskNetwork

FORMAT_VERSION = 1
Metadata = Mapping[str, str | int | float | bool]


@dataclass(frozen=True)
class ModelFile:
    network_config: NetworkConfig
    maml_config: MAMLConfig
    network_state: dict[str, torch.Tensor]
    inner_lrs: torch.Tensor | None  # (K, adapted tensors) when learned, else None
    metadata: Metadata = field(default_factory=dict)  # e.g. git commit, config hash, steps

    @classmethod
    def of(cls, learner: MAML, metadata: Metadata | None = None) -> ModelFile:
        return cls(
            network_config=learner.network.config,
            maml_config=learner.config,
            # On the CPU, whichever device trained it: the file reads anywhere.
            network_state=on_cpu(learner.network.state_dict()),
            inner_lrs=on_cpu(learner.inner_lrs),
            metadata=dict(metadata or {}),
        )

    def network(self) -> TaskNetwork:
        network = TaskNetwork(self.network_config)
        network.load_state_dict(self.network_state)
        return network


def save_document(path: str | Path, document: Mapping[str, Any]) -> None:
    """``torch.save`` ``document`` to ``path`` atomically. Serialised in memory first: a
    file's archive names its members after the file, and the temporary file's random name
    would make equal documents differ in their bytes (and sha256)."""
    buffer = io.BytesIO()
    torch.save(dict(document), buffer)
    atomic_write_with(path, lambda temporary: temporary.write_bytes(buffer.getvalue()))


def write_model_file(path: str | Path, model: ModelFile) -> None:
    document = {
        "format_version": FORMAT_VERSION,
        "network_config": asdict(model.network_config),
        "maml_config": asdict(model.maml_config),
        "network_state": dict(model.network_state),
        "inner_lrs": model.inner_lrs,
        "metadata": dict(model.metadata),
    }
    save_document(path, document)


def read_model_file(path: str | Path) -> ModelFile:
    try:
        document = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # a refused object, a truncated file: say which file
        first_line = (str(error).splitlines() or [""])[0]
        raise InputError(
            path, f"not a readable model file ({type(error).__name__}: {first_line})"
        ) from error
    if not isinstance(document, Mapping) or document.get("format_version") != FORMAT_VERSION:
        raise InputError(path, f"not a model file of format {FORMAT_VERSION}", "format_version")
    network_config = _config(path, NetworkConfig, document.get("network_config"))
    maml_config = _config(path, MAMLConfig, document.get("maml_config"))
    model = ModelFile(
        network_config=network_config,
        maml_config=maml_config,
        network_state=dict(document.get("network_state") or {}),
        inner_lrs=document.get("inner_lrs"),
        metadata=dict(document.get("metadata") or {}),
    )
    try:
        model.network()  # the weights fit the network the config describes
    except RuntimeError as error:
        raise InputError(path, f"weights do not fit the network config: {error}") from None
    expected = (
        (maml_config.inner_steps, _adapted_count(model)) if maml_config.learned_inner_lr else None
    )
    shape = None if model.inner_lrs is None else tuple(model.inner_lrs.shape)
    if shape != expected:
        raise InputError(path, f"inner_lrs has shape {shape}, the config implies {expected}")
    return model


def _adapted_count(model: ModelFile) -> int:
    prefixes = model.maml_config.adapted
    return sum(1 for name in model.network_state if not prefixes or name.startswith(prefixes))


def _config(path: str | Path, kind: type, values: Any) -> Any:
    names = {f.name for f in fields(kind)}
    if not isinstance(values, Mapping) or set(values) != names:
        got = sorted(values) if isinstance(values, Mapping) else type(values).__name__
        raise InputError(path, f"{kind.__name__} fields {sorted(names)}, got {got}")
    # Tuples may come back as lists from other writers; the configs hold tuples.
    cleaned = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    try:
        return kind(**cleaned)
    except (TypeError, ValueError) as error:
        raise InputError(path, f"bad {kind.__name__}: {error}") from None
