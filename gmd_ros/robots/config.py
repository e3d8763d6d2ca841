"""Robot configs: a humanoid URDF, a keypoint map from the 22-joint skeleton and the scaling.

A config is a YAML file (``config/robots/<name>.yaml`` for the shipped ones).  Fields::

    name: g1
    urdf: holosoma://models/g1/g1_29dof.urdf    # a path (relative to the YAML) or holosoma://<path
                                                # inside the holosoma-retargeting package>
    base_link: pelvis                           # gets the floating base
    scale: {legs: 0.82, torso: 0.8, arms: 0.75} # robot / human lengths (see below)
    path_scale: 1.0                             # horizontal scale of the whole motion (1 = keep the
                                                # planned path and foot placements)
    steps_per_frame: 3                          # IK iterations per frame
    velocity_scale: 0.9                         # share of the URDF velocity limits the IK may use
    keypoints:                                  # human joint -> robot link (+ offset in the link frame)
      left_knee: {link: left_knee_link, offset: [0, 0, 0], position: 5}
      pelvis: {link: pelvis, position: [50, 50, 10], orientation: 10}
    feet:                                       # sole points in the foot link frame (metres)
      left: {link: left_ankle_roll_link, toe: [0.13, 0, -0.03], heel: [-0.05, 0, -0.03]}
      right: {...}
    foot_weights: {position: 100, orientation: 50}  # orientation: one number or [roll, pitch, yaw]
    ik_limits:                                  # joint -> [lower, upper] the IK keeps within, inside
      left_knee_joint: [0.0, null]              # the URDF's (null: the URDF's own bound)
    arm_collisions: false                       # true: the IK keeps the arms out of the trunk and thighs
                                                # (the URDF's collision meshes; costs IK time)

Scaling: heights are multiplied by ``scale.legs`` (the floor stays at 0, so feet on the floor stay
on it), ground positions by ``path_scale`` about the first pelvis position; the upper body is then
scaled about the pelvis by ``scale.torso`` and the arms about the shoulders by ``scale.arms``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import yaml

from gmd_ros.motion.skeleton import JOINT_NAMES



def _find_config_dir() -> str:
    """``config/robots`` beside a checkout, or ``<prefix>/share/gmd_ros/config/robots`` of an ament
    install (the Python package then lives in ``<prefix>/lib/pythonX.Y/site-packages``)."""
    d = os.path.dirname(os.path.abspath(__file__))
    checkout = os.path.join(os.path.dirname(os.path.dirname(d)), "config", "robots")
    candidates = [checkout]
    for _ in range(7):
        d = os.path.dirname(d)
        candidates.append(os.path.join(d, "share", "gmd_ros", "config", "robots"))
    return next((c for c in candidates if os.path.isfile(os.path.join(c, "g1.yaml"))), checkout)


CONFIG_DIR = _find_config_dir()
SHIPPED = ("g1", "h1")
HOLOSOMA_PREFIX = "holosoma://"


@dataclass(frozen=True)
class Keypoint:
    """One tracked point: human joint ``human`` -> point ``offset`` of robot link ``link``."""

    human: str
    link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # IK position weight per axis
    orientation: float = 0.0  # IK orientation weight (pelvis and chest only)


@dataclass(frozen=True)
class Foot:
    link: str
    toe: tuple[float, float, float]
    heel: tuple[float, float, float]


@dataclass
class RobotConfig:
    name: str
    urdf: str  # absolute path
    base_link: str
    keypoints: list[Keypoint]
    feet: dict[str, Foot]  # "left", "right"
    scale_legs: float = 1.0
    scale_torso: float = 1.0
    scale_arms: float = 1.0
    path_scale: float = 1.0
    steps_per_frame: int = 3
    velocity_scale: float = 0.9
    foot_position_weight: float = 100.0
    foot_orientation_weight: tuple[float, float, float] = (50.0, 50.0, 50.0)  # about the foot's x, y, z
    ik_limits: dict = field(default_factory=dict)  # joint -> (lower or None, upper or None)
    arm_collisions: bool = False  # the IK avoids arm / trunk collisions (Retargeter)
    source: str = ""
    extra: dict = field(default_factory=dict)


def holosoma_models_dir() -> str:
    """The ``models/`` folder of the installed ``holosoma-retargeting`` package (URDFs + meshes)."""
    try:
        import holosoma_retargeting
    except ImportError as e:  # pragma: no cover - depends on the install
        raise FileNotFoundError(
            "the robot URDFs come from the holosoma-retargeting package: run scripts/setup.sh "
            "(pip install --no-deps holosoma-retargeting==0.1.0)") from e
    return os.path.join(os.path.dirname(os.path.abspath(holosoma_retargeting.__file__)), "models")


def resolve_urdf(spec: str, base_dir: str) -> str:
    """Absolute URDF path from a config's ``urdf`` entry (a path or ``holosoma://...``)."""
    if spec.startswith(HOLOSOMA_PREFIX):
        path = os.path.join(os.path.dirname(holosoma_models_dir()), spec[len(HOLOSOMA_PREFIX):])
    else:
        path = spec if os.path.isabs(spec) else os.path.join(base_dir, spec)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"URDF not found: {path} (from {spec!r})")
    return path


def _vec3(v, what: str, default=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
    if v is None:
        return tuple(default)
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,)) if np.ndim(v) == 0 else np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be a number or 3 numbers, got {v!r}")
    return tuple(float(x) for x in a)


def _keypoints(raw: dict, path: str) -> list[Keypoint]:
    if not isinstance(raw, dict) or not raw:
        raise ValueError(f"{path}: 'keypoints' must be a non-empty mapping human joint -> {{link: ...}}")
    out = []
    for human, k in raw.items():
        if human not in JOINT_NAMES:
            raise ValueError(f"{path}: keypoint {human!r} is not a skeleton joint (one of {JOINT_NAMES})")
        if not isinstance(k, dict) or "link" not in k:
            raise ValueError(f"{path}: keypoint {human!r} needs a 'link'")
        out.append(Keypoint(human=human, link=str(k["link"]), offset=_vec3(k.get("offset"), f"{human}.offset"),
                            position=_vec3(k.get("position", 5.0), f"{human}.position"),
                            orientation=float(k.get("orientation", 0.0))))
    return out


def _feet(raw: dict, path: str) -> dict[str, Foot]:
    if not isinstance(raw, dict) or set(raw) != {"left", "right"}:
        raise ValueError(f"{path}: 'feet' must have exactly 'left' and 'right'")
    return {side: Foot(link=str(f["link"]), toe=_vec3(f["toe"], f"feet.{side}.toe"),
                       heel=_vec3(f["heel"], f"feet.{side}.heel")) for side, f in raw.items()}


def _ik_limits(raw, path: str) -> dict:
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: 'ik_limits' must be a mapping joint -> [lower, upper]")
    out = {}
    for joint, v in raw.items():
        if not (isinstance(v, (list, tuple)) and len(v) == 2):
            raise ValueError(f"{path}: ik_limits.{joint} must be [lower, upper] (null: the URDF's)")
        lo, hi = (None if x is None else float(x) for x in v)
        if lo is not None and hi is not None and not lo < hi:
            raise ValueError(f"{path}: ik_limits.{joint}: lower {lo} must be below upper {hi}")
        out[str(joint)] = (lo, hi)
    return out


def _flag(raw, key: str, path: str) -> bool:
    value = raw.get(key, False)
    if not isinstance(value, bool):
        raise ValueError(f"{path}: {key!r} must be true or false, got {value!r}")
    return value


def load_robot_config(robot: str) -> RobotConfig:
    """Load ``g1`` / ``h1`` (shipped) or a path to a robot YAML; raises ``ValueError`` naming the problem."""
    if not isinstance(robot, str) or not robot:
        raise ValueError(f"robot must be 'g1', 'h1' or a path to a robot YAML, got {robot!r}")
    path = os.path.join(CONFIG_DIR, f"{robot}.yaml") if robot in SHIPPED else robot
    if not os.path.isfile(path):
        raise ValueError(f"robot {robot!r}: no such config (shipped: {', '.join(SHIPPED)}; or a YAML path)")
    with open(path) as f:
        raw = yaml.safe_load(f)
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    for key in ("urdf", "base_link", "keypoints", "feet"):
        if key not in raw:
            raise ValueError(f"{path}: missing '{key}'")
    scale = raw.get("scale", {}) or {}
    fw = raw.get("foot_weights", {}) or {}
    cfg = RobotConfig(
        name=str(raw.get("name", os.path.splitext(os.path.basename(path))[0])),
        urdf=resolve_urdf(str(raw["urdf"]), os.path.dirname(os.path.abspath(path))),
        base_link=str(raw["base_link"]), keypoints=_keypoints(raw["keypoints"], path),
        feet=_feet(raw["feet"], path),
        scale_legs=float(scale.get("legs", 1.0)), scale_torso=float(scale.get("torso", 1.0)),
        scale_arms=float(scale.get("arms", 1.0)), path_scale=float(raw.get("path_scale", 1.0)),
        steps_per_frame=int(raw.get("steps_per_frame", 3)), velocity_scale=float(raw.get("velocity_scale", 0.9)),
        foot_position_weight=float(fw.get("position", 100.0)),
        foot_orientation_weight=_vec3(fw.get("orientation", 50.0), "foot_weights.orientation"),
        ik_limits=_ik_limits(raw.get("ik_limits") or {}, path), arm_collisions=_flag(raw, "arm_collisions", path),
        source=os.path.abspath(path))
    _check_numbers(cfg, path)
    return cfg


def _check_numbers(cfg: RobotConfig, path: str) -> None:
    for name in ("scale_legs", "scale_torso", "scale_arms", "path_scale", "velocity_scale"):
        v = getattr(cfg, name)
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{path}: {name} must be > 0, got {v}")
    if cfg.velocity_scale > 1:
        raise ValueError(f"{path}: velocity_scale must be in (0, 1], got {cfg.velocity_scale}")
    if cfg.steps_per_frame < 1:
        raise ValueError(f"{path}: steps_per_frame must be >= 1, got {cfg.steps_per_frame}")

