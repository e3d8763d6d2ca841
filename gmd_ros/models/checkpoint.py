"""GMD models as self-describing checkpoints.

A :class:`GMDModel` bundles the denoiser (:class:`~gmd_ros.models.unet.TemporalUNet`), its
:class:`ModelConfig` (kind, prediction type, UNet shape, text encoder, covered feature dims,
diffusion settings), the normalisation statistics ``mean``/``std`` (263,) and, for the motion
model, the :class:`~gmd_ros.models.projection.EmphasisProjection`.

Files: ``*.safetensors`` (tensors; the JSON config in the header's ``__metadata__["gmd_ros"]``)
or a torch file (``{"format", "config" (JSON str), "state_dict"}``) read with
``torch.load(weights_only=True)``.  Every failure to read one raises :class:`CheckpointError`
naming the file.  The authors' published GMD checkpoints are converted into this format first by
``python -m gmd_ros.models.import_gmd`` (:mod:`gmd_ros.models.import_gmd`).
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Union

import torch
import torch.nn as nn

from gmd_ros.diffusion.schedule import NoiseSchedule, cfg_combine, cfg_forward
from gmd_ros.models.projection import EmphasisProjection
from gmd_ros.models.trajectory_condition import COND_CHANNELS, CONTACT_CHANNELS
from gmd_ros.models.unet import TemporalUNet, UNetConfig, autocast_denoiser
from gmd_ros.motion.filters import temporal_lowpass

__all__ = ["CheckpointError", "ModelConfig", "GMDModel", "build_model", "save_model", "load_model",
           "FORMAT"]

FORMAT = "gmd_ros.checkpoint/1"
META_KEY = "gmd_ros"
IMPORT_COMMAND = ("python -m gmd_ros.models.import_gmd --checkpoint {checkpoint} --args args.json "
                  "--mean Mean_abs_3d.npy --std Std_abs_3d.npy [--proj rand_proj.npy "
                  "--inv-proj inv_rand_proj.npy] --out DIR")


class CheckpointError(ValueError):
    """A checkpoint file is missing, truncated, corrupt or does not describe a gmd_ros model."""


@dataclass
class ModelConfig:
    """What a checkpoint says about its model.

    ``kind`` "trajectory" (4 channels: heading, root x, root z, root y; predicts epsilon) or
    "motion" (263 channels, emphasis-projected; predicts x0).  ``dims`` are the indices of the
    263-d absolute-root feature the model's channels are (``range(4)`` or ``range(263)``).
    ``clip_x0`` clamps predicted x0 (+-6 for the trajectory model, as published).
    ``text_tokens``: the CLIP token context the model was trained with (22 published; ``None`` =
    the encoder's default).  The frame padding is ``unet.pad_to``; an imported projection has
    ``projection["basis"] == "imported"``.
    ``x0_smoothing``: sigma (frames) of a fixed Gaussian low-pass along time that ends the model's
    x0 head (:func:`gmd_ros.motion.filters.temporal_lowpass`), in sampling and in training alike; 0 = none (published).
    """

    kind: str = "trajectory"
    prediction: str = "epsilon"
    unet: UNetConfig = field(default_factory=UNetConfig)
    text_encoder: str = "all-MiniLM-L6-v2"
    text_tokens: Optional[int] = None
    dims: List[int] = field(default_factory=lambda: list(range(4)))
    clip_x0: Optional[float] = 6.0
    diffusion_steps: int = 1000
    noise_schedule: str = "cosine"
    guidance: float = 2.5
    frames: int = 120
    projection: Optional[dict] = None  # EmphasisProjection.config() or None
    x0_smoothing: float = 0.0
    info: dict = field(default_factory=dict)  # free-form (training run, data, step ...)

    def validate(self) -> None:
        if self.kind not in ("trajectory", "motion"):
            raise ValueError(f"kind must be trajectory|motion, got {self.kind!r}")
        if self.prediction not in ("epsilon", "x0", "v"):
            raise ValueError(f"prediction must be epsilon|x0|v, got {self.prediction!r}")
        if not (self.x0_smoothing >= 0):
            raise ValueError(f"x0_smoothing must be >= 0 frames, got {self.x0_smoothing}")
        if len(self.dims) != self.unet.in_channels:
            raise ValueError(f"{len(self.dims)} dims but the UNet has {self.unet.in_channels} channels")
        if (self.unet.cond_channels not in (0, COND_CHANNELS, COND_CHANNELS + CONTACT_CHANNELS)
                or (self.unet.cond_channels and self.kind != "motion")):
            raise ValueError(f"unet.cond_channels must be 0, or {COND_CHANNELS} (the trajectory condition) or "
                             f"{COND_CHANNELS + CONTACT_CHANNELS} (with the contact condition) for a motion "
                             f"model; got {self.unet.cond_channels} for a {self.kind} model")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["unet"] = self.unet.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        d = dict(d)
        unet = UNetConfig.from_dict(d.pop("unet", {}))
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        cfg = cls(unet=unet, **known)
        cfg.dims = [int(i) for i in cfg.dims]
        return cfg

    @classmethod
    def trajectory(cls, unet: Optional[UNetConfig] = None, **kw) -> "ModelConfig":
        return cls(kind="trajectory", prediction="epsilon", unet=unet or UNetConfig(in_channels=4),
                   dims=list(range(4)), clip_x0=6.0, projection=None, **kw)

    @classmethod
    def motion(cls, unet: Optional[UNetConfig] = None, c: float = 10.0, seed: int = 0,
               prediction: str = "x0", basis: str = "gaussian", **kw) -> "ModelConfig":
        unet = unet or UNetConfig(in_channels=263, widths=[256, 256, 512])
        return cls(kind="motion", prediction=prediction, unet=unet, dims=list(range(263)), clip_x0=None,
                   projection={"dim": 263, "c": c, "emphasized": [0, 1, 2], "seed": seed, "basis": basis}, **kw)


class GMDModel(nn.Module):
    """Denoiser + everything needed to use it (see module docstring)."""

    def __init__(self, config: ModelConfig, mean: torch.Tensor, std: torch.Tensor,
                 projection: Optional[EmphasisProjection] = None, net: Optional[TemporalUNet] = None):
        super().__init__()
        config.validate()
        self.config = config
        self.net = net if net is not None else TemporalUNet(config.unet)
        mean = torch.as_tensor(mean, dtype=torch.float32).reshape(-1)
        std = torch.as_tensor(std, dtype=torch.float32).reshape(-1)
        if mean.shape != std.shape or mean.numel() <= max(config.dims):
            raise ValueError(f"mean/std must cover feature dims {config.dims[-1]}, got {tuple(mean.shape)}")
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        if projection is None and config.projection is not None:
            projection = EmphasisProjection(**config.projection)
        self.projection = projection
        self.schedule = NoiseSchedule(config.diffusion_steps, config.noise_schedule)
        # runtime settings (not stored in the checkpoint).  fp16_autocast: run the denoiser under
        # CUDA fp16 autocast, as the published sampler does (unet.autocast_denoiser).
        # cfg_batched: the conditional and unconditional halves of classifier-free guidance in one
        # batch (faster); False runs them as two forwards, as the published sampler does, which
        # reproduces its outputs exactly (a different batch size changes the float rounding)
        self.fp16_autocast = False
        self.cfg_batched = True

    # ---- descriptive properties
    @property
    def kind(self) -> str:
        return self.config.kind

    @property
    def prediction(self) -> str:
        return self.config.prediction

    @property
    def dims(self) -> List[int]:
        return list(self.config.dims)

    @property
    def text_encoder_name(self) -> str:
        return self.config.text_encoder

    @property
    def channels(self) -> int:
        return self.config.unet.in_channels

    @property
    def takes_trajectory(self) -> bool:
        """Trained with the trajectory condition (:mod:`gmd_ros.models.trajectory_condition`)."""
        return self.config.unet.cond_channels > 0

    @property
    def takes_contacts(self) -> bool:
        """Trained with the contact condition too (the toes' stance frames, channels 5-6)."""
        return self.config.unet.cond_channels == COND_CHANNELS + CONTACT_CHANNELS

    def text_encoder(self):
        """The (cached) :class:`~gmd_ros.models.text.TextEncoder` this model was trained with."""
        from gmd_ros.models.text import get_text_encoder
        return get_text_encoder(self.config.text_encoder, context_length=self.config.text_tokens)

    def encode_text(self, texts: Sequence[str]) -> torch.Tensor:
        return self.text_encoder().encode(list(texts)).to(self.mean.device)

    # ---- normalisation (features are row vectors (..., T, 263) or (..., T, len(dims)))
    def normalize(self, feats: torch.Tensor) -> torch.Tensor:
        idx = self.dims if feats.shape[-1] == len(self.dims) else list(range(feats.shape[-1]))
        return (feats - self.mean[idx].to(feats)) / self.std[idx].to(feats)

    def denormalize(self, feats: torch.Tensor) -> torch.Tensor:
        idx = self.dims if feats.shape[-1] == len(self.dims) else list(range(feats.shape[-1]))
        return feats * self.std[idx].to(feats) + self.mean[idx].to(feats)

    # ---- the denoiser
    def forward(self, x_t: torch.Tensor, t: torch.Tensor, text_emb: Optional[torch.Tensor] = None,
                cond_mask: Optional[torch.Tensor] = None, traj_cond: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Raw network output (epsilon or x0, per ``config.prediction``)."""
        return self.net(x_t, t, text_emb, cond_mask, traj_cond)

    def target(self, x0: torch.Tensor, noise: torch.Tensor, t: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Training target of the raw output: ``noise`` (epsilon), ``x0``, or ``v`` (needs ``t``)."""
        if self.config.prediction == "v":
            return self.schedule.v_target(x0, noise, t)
        return noise if self.config.prediction == "epsilon" else x0

    def predict_x0(self, x_t: torch.Tensor, t: torch.Tensor, text_emb: Optional[torch.Tensor] = None,
                   guidance: Optional[float] = 2.5, traj_cond: Optional[torch.Tensor] = None) -> torch.Tensor:
        """``x0`` in model space under classifier-free guidance (one batched forward).

        ``t`` are original timesteps (B,).  ``traj_cond`` (B, 5, T): the trajectory condition of a
        model that :attr:`takes_trajectory` (None: none given).  An epsilon model's output is converted with
        ``x0 = (x_t - sqrt(1-abar_t) eps) / sqrt(abar_t)`` and clamped to ``+-clip_x0``.
        Frames are zero-padded the model's way (:meth:`TemporalUNet.pad`) and cropped back.
        With ``fp16_autocast`` the network runs under CUDA fp16 autocast (output in float32);
        ``cfg_batched=False`` runs the two guidance halves as separate forwards.
        Differentiable in ``x_t`` (dense guidance backpropagates through it).
        """
        T = x_t.shape[-1]
        x_in = self.net.pad(x_t)
        t = t.reshape(-1).to(x_t.device)
        if t.shape[0] == 1 and x_t.shape[0] > 1:
            t = t.expand(x_t.shape[0])
        net = autocast_denoiser(self.net, self.fp16_autocast)
        c = None if traj_cond is None else self.net.pad(traj_cond)
        if self.cfg_batched or text_emb is None or guidance is None or guidance == 1.0:
            out = cfg_forward(net, x_in, t, text_emb, guidance, traj_cond=c)
        else:
            out = cfg_combine(net(x_in, t, text_emb, None, c), net(x_in, t, None, None, c), float(guidance))
        return self.output_to_x0(x_t, out[..., :T], t)

    def output_to_x0(self, x_t: torch.Tensor, out: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The network's raw output -> x0: the conversion of its prediction type (Sec. 3.1), the
        fixed low-pass ``config.x0_smoothing``, then the clamp ``+-clip_x0``."""
        if self.config.prediction == "epsilon":
            out = self.schedule.eps_to_x0(x_t, out, t)
        elif self.config.prediction == "v":
            out = self.schedule.v_to_x0(x_t, out, t)
        out = temporal_lowpass(out, self.config.x0_smoothing)
        if self.config.clip_x0 is not None:
            out = out.clamp(-self.config.clip_x0, self.config.clip_x0)
        return out

    def x0_to_output(self, x_t: torch.Tensor, x0: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The raw output that gives ``x0`` at ``(x_t, t)`` (the inverse conversion, no filter)."""
        if self.config.prediction == "epsilon":
            return self.schedule.x0_to_eps(x_t, x0, t)
        if self.config.prediction == "v":
            return self.schedule.x0_to_v(x_t, x0, t)
        return x0

    def num_parameters(self) -> int:
        return self.net.num_parameters()


def build_model(config: ModelConfig, mean=None, std=None) -> GMDModel:
    """A freshly initialised model (mean 0 / std 1 when no statistics are given)."""
    n = 263
    mean = torch.zeros(n) if mean is None else mean
    std = torch.ones(n) if std is None else std
    return GMDModel(config, mean, std)


# --------------------------------------------------------------------------- files
def _tensors(model: GMDModel) -> Dict[str, torch.Tensor]:
    return {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}


def save_model(path: Union[str, os.PathLike], model: GMDModel) -> Path:
    """Write ``model`` to ``path``: safetensors for ``.safetensors``, else a torch zip file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = json.dumps({"format": FORMAT, "config": model.config.to_dict()})
    tensors = _tensors(model)
    tmp = path.with_name(path.name + ".tmp")
    if path.suffix == ".safetensors":
        from safetensors.torch import save_file
        save_file(tensors, str(tmp), metadata={META_KEY: meta})
    else:
        torch.save({"format": FORMAT, "config": meta, "state_dict": tensors}, tmp)
    os.replace(tmp, path)
    return path


def _read_safetensors(path: Path):
    from safetensors import safe_open
    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as e:  # SafetensorError, OSError ...
        raise CheckpointError(f"{path}: not a readable safetensors file (truncated or corrupt?): {e}") from e
    if META_KEY not in meta:
        raise CheckpointError(f"{path}: safetensors file without gmd_ros metadata (not a gmd_ros model)")
    return meta[META_KEY], tensors


def _read_torch(path: Path):
    try:
        obj = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as e:
        raise CheckpointError(f"{path}: not a readable torch checkpoint (truncated, corrupt, or "
                              f"needs unsafe unpickling): {e}") from e
    if not isinstance(obj, dict):
        raise CheckpointError(f"{path}: torch file holds {type(obj).__name__}, not a gmd_ros checkpoint")
    published = "model_avg" in obj or ("model" in obj and "state_dict" not in obj) or \
        "unet.time_mlp.0.weight" in obj
    if published:
        raise CheckpointError(f"{path}: looks like a published GMD checkpoint (model/model_avg); "
                              "convert it with the importer first: " + IMPORT_COMMAND.format(checkpoint=path))
    if obj.get("format") != FORMAT or "state_dict" not in obj or "config" not in obj:
        raise CheckpointError(f"{path}: torch file is not a {FORMAT} checkpoint")
    return obj["config"], obj["state_dict"]


def load_model(path: Union[str, os.PathLike], device: Union[str, torch.device] = "cpu") -> GMDModel:
    """Load a model written by :func:`save_model` (format sniffed from the file's first bytes)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file does not exist")
    with open(path, "rb") as fh:
        head = fh.read(9)
    if len(head) < 9:
        raise CheckpointError(f"{path}: checkpoint file is empty or truncated ({len(head)} bytes)")
    if head[:2] == b"PK" or path.suffix in (".pt", ".pth", ".ckpt"):
        meta_json, sd = _read_torch(path)
    else:
        meta_json, sd = _read_safetensors(path)
    try:
        meta = json.loads(meta_json)
        if meta.get("format") != FORMAT:
            raise CheckpointError(f"{path}: unknown format {meta.get('format')!r} (expected {FORMAT})")
        config = ModelConfig.from_dict(meta["config"])
        config.validate()
    except CheckpointError:
        raise
    except Exception as e:
        raise CheckpointError(f"{path}: bad model metadata: {e}") from e
    for k in ("mean", "std"):
        if k not in sd:
            raise CheckpointError(f"{path}: missing tensor {k!r}")
    try:
        model = GMDModel(config, sd["mean"], sd["std"])
        model.load_state_dict(sd, strict=True)
    except (RuntimeError, ValueError) as e:
        raise CheckpointError(f"{path}: tensors do not match the recorded config: {e}") from e
    return model.to(device).eval()
