"""Import the authors' published GMD checkpoints (korrawe/guided-motion-diffusion) as gmd_ros models.

Command::

    python -m gmd_ros.models.import_gmd --checkpoint model.pt --args args.json \\
        --mean Mean_abs_3d.npy --std Std_abs_3d.npy \\
        [--proj rand_proj.npy --inv-proj inv_rand_proj.npy] --out DIR

writes ``DIR/trajectory.safetensors`` or ``DIR/motion.safetensors`` (by the model's
``traj_only`` argument), the project's self-describing format, loadable with
:func:`gmd_ros.models.checkpoint.load_model` and by the planner, CLI and node like the shipped
models.  The published UNet's module names are the project's (``shared/reference/
gmd-checkpoint-layout.md``), so the weights load without renaming.  The import:

* reads ``model_avg`` (the EMA weights) if present, else ``model``, else a bare state dict, with
  ``torch.load(weights_only=True)``; drops text-encoder weights (``clip_model.*``);
* checks both copies of the sinusoidal timestep table (``*.pe``) against
  :func:`~gmd_ros.models.unet.sinusoidal_embedding` and drops them (they are not parameters);
* builds the UNet shape from ``args.json`` (``latent_dim``, ``dim_mults``) and refuses any
  option the project does not implement, and any tensor that does not match;
* records what sampling needs: the prediction type (``predict_xstart``), the x0 clamp of the
  epsilon model (``clip_range``), padding to 224 frames (the published UNet always right-pads to
  224), the text encoder (CLIP ViT-B/32, 22-token context), the guidance weight, the
  normalisation statistics (all 263 dims; the trajectory model uses dims 0-3) and, for the
  motion model, the published projection matrix and its stored float32 inverse, unchanged.

The published sampler's other settings stay runtime options: the respacing rule
(``NoiseSchedule.respace(n, rule="published")``) and fp16 autocast on CUDA
(``GMDModel.fp16_autocast``).  Every refusal raises :class:`ImportGMDError` with the reason.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
import torch

from gmd_ros.models.checkpoint import GMDModel, ModelConfig, save_model
from gmd_ros.models.projection import EmphasisProjection
from gmd_ros.models.text import CLIP_CONTEXT_LENGTH
from gmd_ros.models.unet import TemporalUNet, UNetConfig, sinusoidal_embedding

__all__ = ["ImportGMDError", "PUBLISHED_PAD_TO", "read_state_dict", "config_from_args",
           "import_published", "main"]

PUBLISHED_PAD_TO = 224  # the published UNet right-pads every input to 224 frames
CLIP_FEATURE_DIM = 512  # CLIP ViT-B/32 text feature (the published ``clip_dim``)
FEATURE_DIM = 263       # HumanML3D features
PE_KEYS = ("sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe")
# options of the authors' code that must hold for the project's UNet and sampler to match it
_REQUIRED = {"arch": "unet", "unet_adagn": True, "dataset": "humanml", "abs_3d": True,
             "xz_only": False, "drop_redundant": False, "unconstrained": False,
             "sigma_small": True, "train_keypoint_mask": "none"}


class ImportGMDError(ValueError):
    """A published checkpoint, its args.json or its statistics cannot be imported (says why)."""


def read_state_dict(path: Path) -> Tuple[Dict[str, torch.Tensor], str]:
    """The weights of a published checkpoint and which entry they came from.

    ``model_avg`` (EMA) is preferred over ``model``; a file holding neither is taken as a bare
    state dict.  ``clip_model.*`` tensors are dropped.
    """
    try:
        obj = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as e:
        raise ImportGMDError(f"{path}: not a readable torch checkpoint: {e}") from e
    if not isinstance(obj, dict):
        raise ImportGMDError(f"{path}: holds {type(obj).__name__}, not a state dict")
    which = "model_avg" if "model_avg" in obj else "model" if "model" in obj else "state_dict"
    sd = obj[which] if which != "state_dict" else obj
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise ImportGMDError(f"{path}: entry {which!r} is not a dict of tensors")
    return {k: v for k, v in sd.items() if not k.startswith("clip_model.")}, which


def _check_args(args: dict) -> None:
    for key, want in _REQUIRED.items():
        got = args.get(key, want if key == "train_keypoint_mask" else None)
        if got != want:
            raise ImportGMDError(f"args.json: {key}={got!r} is not supported (the importer handles "
                                 f"{key}={want!r}, the published text-to-motion UNets)")
    if float(args.get("cond_mask_prob", 0.0)) <= 0:
        raise ImportGMDError("args.json: cond_mask_prob=0: the model was not trained for "
                             "classifier-free guidance")
    if args.get("noise_schedule", "cosine") not in ("cosine", "linear"):
        raise ImportGMDError(f"args.json: noise_schedule={args['noise_schedule']!r} is not supported "
                             "(cosine or linear)")
    if int(args.get("num_frames", PUBLISHED_PAD_TO)) > PUBLISHED_PAD_TO:
        raise ImportGMDError(f"args.json: num_frames={args['num_frames']} exceeds the published "
                             f"UNet's fixed {PUBLISHED_PAD_TO}-frame input")


def config_from_args(args: dict) -> ModelConfig:
    """The :class:`ModelConfig` of a published model from its ``args.json`` (validated)."""
    _check_args(args)
    try:
        d = int(args["latent_dim"])
        widths = [int(d * float(m)) for m in args["dim_mults"]]
    except (KeyError, TypeError, ValueError) as e:
        raise ImportGMDError(f"args.json: latent_dim/dim_mults missing or malformed: {e}") from e
    traj = bool(args.get("traj_only", False))
    unet = UNetConfig(in_channels=4 if traj else FEATURE_DIM, widths=widths, emb_dim=d,
                      time_mlp_dim=4 * d, text_dim=CLIP_FEATURE_DIM, groups=8, kernel_size=5,
                      pad_to=PUBLISHED_PAD_TO)
    try:
        unet.validate()
    except ValueError as e:
        raise ImportGMDError(f"args.json: the UNet it describes is invalid: {e}") from e
    eps = not bool(args.get("predict_xstart", True))
    clip = float(args["clip_range"]) if eps and args.get("clip_range") is not None else None
    projection = None
    if not traj and args.get("use_random_proj", False):
        projection = {"dim": FEATURE_DIM, "c": float(args.get("random_proj_scale", 10.0)),
                      "emphasized": [0, 1, 2], "seed": 0, "basis": "imported"}
    return ModelConfig(
        kind="trajectory" if traj else "motion", prediction="epsilon" if eps else "x0", unet=unet,
        text_encoder="clip-ViT-B/32", text_tokens=CLIP_CONTEXT_LENGTH,
        dims=list(range(4 if traj else FEATURE_DIM)), clip_x0=clip,
        diffusion_steps=int(args.get("diffusion_steps", 1000)),
        noise_schedule=str(args.get("noise_schedule", "cosine")),
        guidance=float(args.get("guidance_param", 2.5)), frames=196, projection=projection)


def _drop_positional_tables(sd: Dict[str, torch.Tensor], d: int, steps: int) -> None:
    """Check the ``pe`` buffers hold the sinusoidal table the UNet computes, then drop them."""
    for key in PE_KEYS:
        if key not in sd:
            raise ImportGMDError(f"checkpoint: missing the timestep table {key!r}")
        pe = sd.pop(key)
        if pe.ndim != 3 or pe.shape[1] != 1 or pe.shape[2] != d or pe.shape[0] < steps:
            raise ImportGMDError(f"checkpoint: {key} has shape {tuple(pe.shape)}, expected "
                                 f"(>= {steps}, 1, {d})")
        ref = sinusoidal_embedding(torch.arange(pe.shape[0]), d)
        err = float((pe[:, 0].float() - ref).abs().max())
        if err > 1e-4:
            raise ImportGMDError(f"checkpoint: {key} is not the sinusoidal timestep table "
                                 f"(max difference {err:.3g})")


def _load_net(sd: Dict[str, torch.Tensor], unet: UNetConfig) -> TemporalUNet:
    net = TemporalUNet(unet)
    want = net.state_dict()
    missing = sorted(set(want) - set(sd))
    extra = sorted(set(sd) - set(want))
    if missing or extra:
        raise ImportGMDError(f"checkpoint does not match the UNet of args.json: missing "
                             f"{missing[:5]}{'...' if len(missing) > 5 else ''}, unexpected "
                             f"{extra[:5]}{'...' if len(extra) > 5 else ''}")
    for k, v in want.items():
        if tuple(sd[k].shape) != tuple(v.shape):
            raise ImportGMDError(f"checkpoint: {k} has shape {tuple(sd[k].shape)}, args.json "
                                 f"implies {tuple(v.shape)}")
    net.load_state_dict({k: v.float() for k, v in sd.items()}, strict=True)
    return net


def _load_stats(mean_path: Path, std_path: Path, args: dict) -> Tuple[torch.Tensor, torch.Tensor]:
    arrays = []
    for name, p in (("mean", mean_path), ("std", std_path)):
        try:
            a = np.load(p).astype(np.float32).reshape(-1)
        except Exception as e:
            raise ImportGMDError(f"{p}: cannot read the {name} statistics: {e}") from e
        if a.shape != (FEATURE_DIM,) or not np.isfinite(a).all():
            raise ImportGMDError(f"{p}: {name} must be {FEATURE_DIM} finite values, got shape {a.shape}")
        arrays.append(torch.from_numpy(a))
    mean, std = arrays
    scale, shift = (float(v) for v in args.get("std_scale_shift", (1.0, 0.0)))
    std = std * scale + shift  # as the authors' data loader adjusts it
    if not bool((std > 0).all()):
        raise ImportGMDError(f"{std_path}: the std must be positive everywhere")
    return mean, std


def _load_projection(cfg: ModelConfig, proj: Optional[Path], inv: Optional[Path]):
    if cfg.projection is None:
        if proj is not None or inv is not None:
            raise ImportGMDError("--proj/--inv-proj given, but args.json says the model uses no "
                                 "projection (use_random_proj false, or a trajectory model)")
        return None
    if proj is None or inv is None:
        raise ImportGMDError("args.json says use_random_proj: pass the published matrix and its "
                             "inverse with --proj rand_proj.npy --inv-proj inv_rand_proj.npy")
    try:
        return EmphasisProjection.from_matrices(np.load(proj), np.load(inv), c=cfg.projection["c"])
    except (OSError, ValueError) as e:
        raise ImportGMDError(f"{proj} / {inv}: {e}") from e


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def import_published(checkpoint, args_json, mean, std, proj=None, inv_proj=None) -> GMDModel:
    """A :class:`GMDModel` from the published files (see the module docstring)."""
    checkpoint, args_json = Path(checkpoint), Path(args_json)
    try:
        args = json.loads(args_json.read_text())
    except (OSError, ValueError) as e:
        raise ImportGMDError(f"{args_json}: cannot read args.json: {e}") from e
    cfg = config_from_args(args)
    sd, which = read_state_dict(checkpoint)
    _drop_positional_tables(sd, cfg.unet.emb_dim, cfg.diffusion_steps)
    net = _load_net(sd, cfg.unet)
    projection = _load_projection(cfg, None if proj is None else Path(proj),
                                  None if inv_proj is None else Path(inv_proj))
    m, s = _load_stats(Path(mean), Path(std), args)
    cfg.info = {"imported_from": "korrawe/guided-motion-diffusion", "checkpoint": checkpoint.name,
                "checkpoint_sha256": _sha256(checkpoint), "weights": which,
                "published_sampler": {"respacing_rule": "published", "fp16_autocast": bool(
                    args.get("use_fp16", False)), "guidance": cfg.guidance}}
    return GMDModel(cfg, m, s, projection=projection, net=net).eval()


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gmd_ros.models.import_gmd",
                                 description="Convert a published GMD checkpoint into a gmd_ros model.")
    ap.add_argument("--checkpoint", required=True, type=Path, help="the published model*.pt")
    ap.add_argument("--args", required=True, type=Path, help="its args.json")
    ap.add_argument("--mean", required=True, type=Path, help="dataset/HumanML3D_abs/Mean_abs_3d.npy")
    ap.add_argument("--std", required=True, type=Path, help="dataset/HumanML3D_abs/Std_abs_3d.npy")
    ap.add_argument("--proj", type=Path, help="dataset/rand_proj.npy (motion model)")
    ap.add_argument("--inv-proj", type=Path, help="dataset/inv_rand_proj.npy (motion model)")
    ap.add_argument("--out", required=True, type=Path, help="output directory")
    a = ap.parse_args(argv)
    try:
        model = import_published(a.checkpoint, a.args, a.mean, a.std, a.proj, a.inv_proj)
    except ImportGMDError as e:
        print(f"import_gmd: error: {e}", file=sys.stderr)
        return 2
    out = save_model(a.out / f"{model.kind}.safetensors", model)
    print(f"{out}  ({model.kind}, predicts {model.prediction}, {model.num_parameters():,} "
          f"parameters, weights from {model.config.info['weights']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
