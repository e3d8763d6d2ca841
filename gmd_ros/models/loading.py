"""The one model loader: where the checkpoints are and how a planner's pair is loaded and checked.

The model folder is, in order: an explicit folder, ``$GMD_ROS_MODELS`` (read here only), then
``ModelSettings.dir``, whose default is the embedded ``models/`` (a checkout's, or
``<prefix>/share/gmd_ros/models`` of an ament install).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Optional

import torch

from ..types import PlanningError, Status

__all__ = ["ModelSettings", "share_file", "model_dir", "load_checked", "load_models"]

ENV_MODELS = "GMD_ROS_MODELS"


def share_file(relative: str) -> str:
    """``relative`` (e.g. ``models/motion.safetensors``) beside a checkout of the package, else under
    ``<prefix>/share/gmd_ros`` of an install (the Python package lives in
    ``<prefix>/lib/pythonX.Y/site-packages``); the checkout's path when neither exists."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # .../gmd_ros
    checkout = os.path.join(os.path.dirname(here), relative)
    candidates = [checkout]
    d = here
    for _ in range(6):
        d = os.path.dirname(d)
        candidates.append(os.path.join(d, "share", "gmd_ros", relative))
    return next((c for c in candidates if os.path.exists(c)), checkout)


def _embedded_dir() -> str:
    return os.path.dirname(share_file(os.path.join("models", "motion.safetensors")))


@dataclass
class ModelSettings:
    """The device the models run on and where their checkpoints are."""

    device: str = "cpu"
    dir: str = field(default_factory=_embedded_dir)
    trajectory_file: str = "trajectory.safetensors"
    motion_file: str = "motion.safetensors"


def model_dir(settings: Optional[ModelSettings] = None, folder: Optional[str] = None) -> str:
    """The folder the checkpoints are read from (see the module docstring for the order)."""
    return folder or os.environ.get(ENV_MODELS) or (settings or ModelSettings()).dir


def load_checked(path: str, kind: str, device: str = "cpu"):
    """Load one checkpoint that must be a ``kind`` ("trajectory" | "motion") model with finite
    tensors; every failure is PlanningError(MODEL_ERROR) naming the file."""
    from .checkpoint import CheckpointError, load_model

    if not os.path.isfile(path):
        raise PlanningError(Status.MODEL_ERROR, f"model checkpoint {path} not found")
    try:
        model = load_model(path, device=device)
    except CheckpointError as e:
        raise PlanningError(Status.MODEL_ERROR, str(e)) from e
    if getattr(model, "kind", kind) != kind:
        raise PlanningError(Status.MODEL_ERROR, f"{path}: is a {model.kind!r} model checkpoint, "
                                                f"expected a {kind!r} model (files swapped?)")
    for name, t in model.state_dict().items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise PlanningError(Status.MODEL_ERROR, f"{path}: tensor {name!r} holds NaN/inf values "
                                                    "(corrupt checkpoint?)")
    return model


def load_models(settings: Optional[ModelSettings] = None, trajectory: Optional[str] = None,
                motion: Optional[str] = None, folder: Optional[str] = None, with_trajectory: bool = True):
    """``(trajectory model or None, motion model)``; a path left ``None`` is taken from
    :func:`model_dir`.  Both files are checked to exist before either is loaded."""
    s = settings or ModelSettings()
    d = model_dir(s, folder)
    tp = trajectory or os.path.join(d, s.trajectory_file)
    mp = motion or os.path.join(d, s.motion_file)
    for p in ([tp] if with_trajectory else []) + [mp]:
        if not os.path.isfile(p):
            raise PlanningError(Status.MODEL_ERROR, f"model checkpoint {p} not found")
    traj = load_checked(tp, "trajectory", s.device) if with_trajectory else None
    return traj, load_checked(mp, "motion", s.device)
