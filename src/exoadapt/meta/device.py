"""Where training runs (``train.device``): ``auto`` takes the first GPU PyTorch sees and
the CPU otherwise; ``cpu``, ``cuda`` or ``cuda:N`` pin it.

Everything random is drawn on the CPU (the learner's one ``torch.Generator``) and then
moved, so the initial weights and the z noise are the same on every device; the
arithmetic is not bit-identical between a CPU and a GPU, so the resolved device kind
joins the config hash (a CPU checkpoint never resumes a GPU run) and the model file's
metadata. On a GPU, ``prepare`` asks for deterministic kernels and full float32 so that
reruns on the same card agree (PyTorch, "Reproducibility"; cuBLAS needs
``CUBLAS_WORKSPACE_CONFIG`` for that). Kernels without a deterministic variant warn
rather than fail (``warn_only``): a run still completes, and its log says which op.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping

import torch

DEVICE_NAME = re.compile(r"auto|cpu|cuda(:\d+)?")


def check_device_name(name: str) -> None:
    if not DEVICE_NAME.fullmatch(name):
        raise ValueError(f"train.device must be auto, cpu, cuda or cuda:N, got {name!r}")


def resolve_device(requested: str, gpus: int) -> torch.device:
    """The device ``requested`` means on a machine where PyTorch sees ``gpus`` GPUs; a GPU
    asked for by name that is not there is an error, not a silent CPU run."""
    check_device_name(requested)
    if requested == "auto":
        return torch.device("cuda", 0) if gpus > 0 else torch.device("cpu")
    device = torch.device(requested)
    if device.type == "cuda":
        index = device.index or 0
        if index >= gpus:
            seen = "no GPU" if gpus == 0 else f"{gpus} GPU(s), cuda:0 .. cuda:{gpus - 1}"
            raise ValueError(
                f"train.device={requested}, but PyTorch sees {seen} here (a CPU build of "
                f"torch, or CUDA_VISIBLE_DEVICES); use train.device=auto or cpu"
            )
        return torch.device("cuda", index)
    return device


def visible_gpus() -> int:
    return torch.cuda.device_count() if torch.cuda.is_available() else 0


def training_device(requested: str) -> torch.device:
    return resolve_device(requested, visible_gpus())


def prepare(device: torch.device) -> None:
    """Process-wide settings for reproducible training on ``device`` (nothing on a CPU)."""
    if device.type != "cuda":
        return
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # before cuBLAS starts
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.backends.cudnn.benchmark = False
    # TF32 would round the convolutions' and matmuls' inputs to 10 bits of mantissa.
    torch.backends.cudnn.allow_tf32 = False
    torch.set_float32_matmul_precision("highest")
    torch.cuda.set_device(device)


def unseen_gpus_warning(device: torch.device, environ: Mapping[str, str]) -> str | None:
    """Why a CPU run may be a mistake: the scheduler gave the job GPUs
    (``CUDA_VISIBLE_DEVICES``, which SLURM sets) that PyTorch did not see, e.g. a CPU
    build of torch on a GPU node. None when nothing looks wrong."""
    given = environ.get("CUDA_VISIBLE_DEVICES", "").strip()
    if device.type != "cpu" or given in ("", "-1", "NoDevFiles"):
        return None
    return (
        f"training on the CPU though this job was given GPUs (CUDA_VISIBLE_DEVICES={given}):"
        f" PyTorch {torch.__version__} sees none (a CPU build of torch, or no driver)"
    )


def describe(device: torch.device) -> str:
    """For logs and run tags: ``cpu``, or ``cuda:0 (<the card's name>)``."""
    if device.type == "cuda":
        return f"{device} ({torch.cuda.get_device_name(device)})"
    return str(device)
