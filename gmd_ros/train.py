"""Train a GMD denoiser (trajectory or motion model).

    python -m gmd_ros.train --config config/train_motion.yaml [--data data/synth] [--out runs/x]
                            [--steps N] [--device cuda] [--resume] [--batch-size B] [--init-from FILE]
    torchrun --nproc_per_node 2 -m gmd_ros.train --config ...        # DDP (gloo on CPU, nccl on cuda)

Objective (paper section 3.1 / 4.2): ``t ~ U{0..T-1}``, ``x_t = sqrt(abar_t) x0 + sqrt(1-abar_t) eps``,
MSE between the network output and its target (``eps`` for the trajectory model, ``x0`` or ``v``
for the motion model), masked by the sequence-length mask; optionally Min-SNR weighted over t and
with MDM's geometric losses on the decoded joints (:class:`LossConfig`, the config's ``loss:``).  10 % of the samples drop their text
(classifier-free guidance).  AdamW, gradient clipping, EMA of the weights (the EMA weights are
what the final model file holds).

Outputs in ``--out``: ``last.pt`` (resumable state, read with ``weights_only=True``),
``losses.csv`` (step, loss, lr, samples_per_s), ``model.safetensors`` (EMA weights; loadable by
:func:`gmd_ros.models.checkpoint.load_model`, recording mean/std/projection/text encoder) and
``train_config.yaml``.

The dataset is ``gmd_ros.data.humanml3d.HumanML3DDataset`` by default (``data.dataset_class``
names any ``module:Class`` with the same constructor); :func:`train` also accepts any torch
Dataset yielding ``{"motion": (W,263), "mask": (W,), "length", "text", "name"}``.
"""
from __future__ import annotations

import argparse
import copy
import csv
import importlib
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np
import torch
import torch.nn.functional as F

from gmd_ros.models.checkpoint import GMDModel, ModelConfig, save_model
from gmd_ros.models.projection import EmphasisProjection
from gmd_ros.models.trajectory_condition import (COND_CHANNELS, CONTACT_CHANNELS, TOE_CONTACT_DIMS, stances_given,
                                                 trajectory_condition)
from gmd_ros.models.unet import UNetConfig

__all__ = ["DataConfig", "OptimConfig", "LossConfig", "ModelSection", "TrainConfig", "load_config", "train", "main"]


# --------------------------------------------------------------------------- config
@dataclass
class DataConfig:
    root: str = "data/humanml3d"
    split: str = "train"
    window: int = 120
    min_len: int = 40
    dataset_class: str = "gmd_ros.data.humanml3d:HumanML3DDataset"
    num_workers: int = 0


@dataclass
class OptimConfig:
    steps: int = 10000
    batch_size: int = 64
    lr: float = 1e-4
    weight_decay: float = 0.01
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    ema_warmup: bool = True        # decay min(ema_decay, (1+n)/(10+n)): useful for short runs
    warmup_steps: int = 0          # linear lr warm-up
    decay: str = "none"            # "none" or "cosine": cosine from lr to min_lr over [decay_start, steps]
    decay_start: int = 0
    min_lr: float = 0.0
    cond_drop: float = 0.1         # classifier-free guidance text dropout
    trajectory_given: float = 0.8  # share of samples given their own ground path as the trajectory
                                   # condition (models with model.trajectory_condition; the rest get none)
    contacts_given: float = 0.8    # share of those also given their toes' contact labels (model.contact_condition)
    init_from: str = ""            # model file whose weights start the run (net and EMA), e.g. a fine-tune


@dataclass
class LossConfig:
    """Terms beside the diffusion MSE (all off by default: the published objective).

    ``min_snr_gamma``: Min-SNR-gamma weighting over t (Hang et al. 2023): the x0-space weight
    ``min(SNR_t, gamma)``, expressed for the model's target (x0: itself; v: divided by SNR+1;
    epsilon: divided by SNR).  The rest are MDM's geometric losses (Tevet et al. 2023) on the
    joints decoded from the predicted x0 by the differentiable ``features_to_joints`` (motion
    model only; squared metres, per frame): ``joints`` (positions), ``velocity`` (frame-to-frame
    joint displacement), ``accel`` (second differences), ``foot_contact`` (displacement of the
    foot joints 7, 10, 8, 11 in the frames the data's contact labels mark as contact).
    ``v_weight_cap``: the loss weighted as a v-prediction model's (the x0-space weight SNR + 1,
    expressed for the model's target: epsilon x (SNR + 1) / SNR = 1 / abar, x0 x (SNR + 1), v x 1),
    each sample's weight capped at this value.  An epsilon model's own loss gives the high noise
    levels, where a sample's coarse shape (the side a path goes to) is decided from the text
    alone, the weight SNR ~ 0 in x0 space; this gives them about 1.  Not with ``min_snr_gamma``.
    ``t_focus``: ``[lo, hi, share]``, that share of every batch draws its t from ``[lo, hi)``
    instead of from all T steps (e.g. the noise levels where the motion model decides the feet).
    ``geometric_t_max``: the geometric terms count only the samples whose t is below it (None: all),
    so that they shape the x0 of the noise levels where the data's feet are still determined.
    ``foot_contact_given``: the foot-contact term counts only the samples given their toes'
    stances by the contact condition (``model.contact_condition``).  Given the stance frames, a
    foot that stands is still at every noise level; without them, the x0 of a high noise level is a
    mean over gait phases, which no still foot fits.
    """
    min_snr_gamma: Optional[float] = None
    v_weight_cap: Optional[float] = None
    t_focus: Optional[list] = None
    joints: float = 0.0
    velocity: float = 0.0
    accel: float = 0.0
    foot_contact: float = 0.0
    geometric_t_max: Optional[int] = None
    foot_contact_given: bool = False

    def geometric(self) -> bool:
        return any(w > 0 for w in (self.joints, self.velocity, self.accel, self.foot_contact))


@dataclass
class ModelSection:
    text_encoder: str = "all-MiniLM-L6-v2"
    unet: dict = field(default_factory=dict)   # UNetConfig fields (in_channels/text_dim derived)
    projection: Optional[dict] = None           # {"c": 10, "seed": 0}; motion model only
    guidance: float = 2.5
    frames: int = 120
    prediction: Optional[str] = None            # None: the published choice (epsilon traj., x0 motion); "v"
    x0_smoothing: float = 0.0                   # sigma (frames) of the x0 head's low-pass (ModelConfig)
    trajectory_condition: bool = False          # the ground path as clean input channels (motion model;
                                                # gmd_ros.models.trajectory_condition)
    contact_condition: bool = False             # with it, the toes' stance frames as two more channels


@dataclass
class TrainConfig:
    kind: str = "motion"                       # trajectory | motion
    model: ModelSection = field(default_factory=ModelSection)
    data: DataConfig = field(default_factory=DataConfig)
    train: OptimConfig = field(default_factory=OptimConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    out: str = "runs/default"
    device: str = "cpu"
    seed: int = 0
    log_every: int = 10
    save_every: int = 500
    progress: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        d = dict(d or {})

        def sub(klass, v):
            v = dict(v or {})
            unknown = set(v) - set(klass.__dataclass_fields__)
            if unknown:
                raise ValueError(f"unknown {klass.__name__} keys: {sorted(unknown)}")
            return klass(**v)

        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown training config keys: {sorted(unknown)}")
        cfg = cls(**{k: v for k, v in d.items() if k not in ("model", "data", "train", "loss")})
        cfg.model = sub(ModelSection, d.get("model"))
        cfg.data = sub(DataConfig, d.get("data"))
        cfg.train = sub(OptimConfig, d.get("train"))
        cfg.loss = sub(LossConfig, d.get("loss"))
        if cfg.kind not in ("trajectory", "motion"):
            raise ValueError(f"kind must be trajectory|motion, got {cfg.kind!r}")
        if cfg.kind == "trajectory" and cfg.loss.geometric():
            raise ValueError("geometric losses need the full 263-d motion model (kind: motion)")
        g = cfg.loss.min_snr_gamma
        if g is not None and not g > 0:
            raise ValueError(f"loss.min_snr_gamma must be > 0 or null, got {g}")
        vc = cfg.loss.v_weight_cap
        if vc is not None and not (vc >= 1 and math.isfinite(vc)):
            raise ValueError(f"loss.v_weight_cap must be a finite number >= 1 or null, got {vc}")
        if vc is not None and g is not None:
            raise ValueError("loss.v_weight_cap and loss.min_snr_gamma are two weightings over t: set one")
        tf = cfg.loss.t_focus
        if tf is not None and not (len(tf) == 3 and 0 <= tf[0] < tf[1] and 0 < tf[2] <= 1):
            raise ValueError(f"loss.t_focus must be [lo, hi, share] with 0 <= lo < hi and 0 < share <= 1, got {tf}")
        gt = cfg.loss.geometric_t_max
        if gt is not None and not (isinstance(gt, int) and not isinstance(gt, bool) and gt > 0):
            raise ValueError(f"loss.geometric_t_max must be a positive integer step or null, got {gt!r}")
        if cfg.model.trajectory_condition and cfg.kind != "motion":
            raise ValueError("model.trajectory_condition is for the motion model (kind: motion)")
        if cfg.loss.foot_contact_given and not cfg.model.contact_condition:
            raise ValueError("loss.foot_contact_given needs model.contact_condition (the stances it counts)")
        if cfg.model.contact_condition and not cfg.model.trajectory_condition:
            raise ValueError("model.contact_condition needs model.trajectory_condition (its channels follow the path's)")
        for key in ("trajectory_given", "contacts_given"):
            if not 0 <= getattr(cfg.train, key) <= 1:
                raise ValueError(f"train.{key} must be in [0, 1], got {getattr(cfg.train, key)}")
        return cfg

    def model_config(self) -> ModelConfig:
        from gmd_ros.models.text import text_dim
        u = dict(self.model.unet)
        u["in_channels"] = 4 if self.kind == "trajectory" else 263
        u["cond_channels"] = ((COND_CHANNELS + CONTACT_CHANNELS * self.model.contact_condition)
                              if self.model.trajectory_condition else 0)
        u["text_dim"] = text_dim(self.model.text_encoder)
        unet = UNetConfig.from_dict(u)
        if self.kind == "trajectory":
            mc = ModelConfig.trajectory(unet, text_encoder=self.model.text_encoder,
                                        guidance=self.model.guidance, frames=self.model.frames)
        else:
            p = dict(self.model.projection or {})
            mc = ModelConfig.motion(unet, c=float(p.get("c", 10.0)), seed=int(p.get("seed", 0)),
                                    prediction=self.model.prediction or "x0",
                                    basis=str(p.get("basis", "gaussian")),
                                    text_encoder=self.model.text_encoder,
                                    guidance=self.model.guidance, frames=self.model.frames,
                                    x0_smoothing=float(self.model.x0_smoothing))
        return mc


def load_config(path) -> TrainConfig:
    import yaml
    with open(path) as f:
        return TrainConfig.from_dict(yaml.safe_load(f))


# --------------------------------------------------------------------------- helpers
def _dist_info():
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    return world, rank, local


def _load_dataset_class(spec: str):
    mod, _, cls = spec.partition(":")
    try:
        return getattr(importlib.import_module(mod), cls)
    except (ImportError, AttributeError) as e:
        raise RuntimeError(f"cannot import dataset class {spec!r}: {e}") from e


def build_dataset(cfg: TrainConfig, projection: Optional[EmphasisProjection]):
    klass = _load_dataset_class(cfg.data.dataset_class)
    return klass(cfg.data.root, split=cfg.data.split, window=cfg.data.window, min_len=cfg.data.min_len,
                 absolute=True, projection=projection, seed=cfg.seed)


def _mean_std(dataset, root: Optional[str]):
    for a, b in (("mean", "std"), ("Mean", "Std")):
        if hasattr(dataset, a) and hasattr(dataset, b):
            return (torch.as_tensor(np.asarray(getattr(dataset, a)), dtype=torch.float32),
                    torch.as_tensor(np.asarray(getattr(dataset, b)), dtype=torch.float32))
    if root is not None and (Path(root) / "Mean.npy").is_file():
        return (torch.from_numpy(np.load(Path(root) / "Mean.npy")).float(),
                torch.from_numpy(np.load(Path(root) / "Std.npy")).float())
    raise RuntimeError("the dataset has no mean/std and the data root has no Mean.npy/Std.npy")


def _collate(items: List[dict]) -> dict:
    return {
        "motion": torch.stack([torch.as_tensor(np.asarray(it["motion"]), dtype=torch.float32) for it in items]),
        "mask": torch.stack([torch.as_tensor(np.asarray(it["mask"]), dtype=torch.bool) for it in items]),
        "text": [str(it["text"]) for it in items],
        "length": torch.as_tensor([int(it["length"]) for it in items]),
    }


@torch.no_grad()
def learning_rate(o: OptimConfig, step: int) -> float:
    """Learning rate at ``step``: optional linear warm-up, then constant or cosine decay."""
    lr = o.lr * min(1.0, (step + 1) / o.warmup_steps) if o.warmup_steps > 0 else o.lr
    if o.decay == "cosine" and step >= o.decay_start and o.steps > o.decay_start:
        frac = min(1.0, (step - o.decay_start) / (o.steps - o.decay_start))
        lr = o.min_lr + (lr - o.min_lr) * 0.5 * (1.0 + math.cos(math.pi * frac))
    elif o.decay not in ("none", "cosine"):
        raise ValueError(f"train.decay must be 'none' or 'cosine', got {o.decay!r}")
    return lr


def ema_update(ema: torch.nn.Module, net: torch.nn.Module, decay: float) -> None:
    """``ema = decay * ema + (1 - decay) * net`` (parameters; buffers copied)."""
    torch._foreach_lerp_(list(ema.parameters()), [p.detach() for p in net.parameters()], 1.0 - decay)
    for be, b in zip(ema.buffers(), net.buffers()):
        be.copy_(b)


def _snr(model: GMDModel, t: torch.Tensor) -> torch.Tensor:
    ab = model.schedule.alphas_cumprod.to(t.device)[t].float()
    return ab / (1.0 - ab).clamp(min=1e-12)


def _for_target(model: GMDModel, snr: torch.Tensor, x0_weight: torch.Tensor) -> torch.Tensor:
    """An x0-space loss weight expressed for the model's target (x0: itself; v: divided by SNR + 1;
    epsilon: divided by SNR)."""
    if model.prediction == "v":
        return x0_weight / (snr + 1.0)
    return x0_weight / snr.clamp(min=1e-12) if model.prediction == "epsilon" else x0_weight


def min_snr_weight(model: GMDModel, t: torch.Tensor, gamma: float) -> torch.Tensor:
    """Per-sample Min-SNR-gamma weight of the model's target loss at original timesteps ``t``."""
    snr = _snr(model, t)
    return _for_target(model, snr, snr.clamp(max=gamma))


def v_weight(model: GMDModel, t: torch.Tensor, cap: float) -> torch.Tensor:
    """Per-sample weight that makes the model's target loss the v-prediction loss (x0-space weight
    SNR + 1), capped at ``cap``."""
    snr = _snr(model, t)
    return _for_target(model, snr, snr + 1.0).clamp(max=cap)


def model_to_features(model: GMDModel, x: torch.Tensor) -> torch.Tensor:
    """Motion-model space ``(B, 263, T)`` (normalised, projected) -> features ``(B, T, 263)``."""
    x = x.transpose(1, 2)
    if model.projection is not None:
        x = x @ model.projection.A_inv.to(x)
    return x * model.std.to(x) + model.mean.to(x)


def _masked_mean(err: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """Mean of ``err (B, T, ...)`` over the frames where ``m (B, T)`` is 1."""
    mm = m.reshape(m.shape + (1,) * (err.ndim - 2))
    return (err * mm).sum() / (mm.sum() * err[0, 0].numel()).clamp(min=1.0)


def geometric_losses(model: GMDModel, x0_hat: torch.Tensor, x0: torch.Tensor, mask: torch.Tensor,
                     foot_mask: Optional[torch.Tensor] = None) -> dict:
    """MDM's geometric terms (see :class:`LossConfig`) between predicted and data x0 (model space),
    over the frames where ``mask`` (B, T) is true; the foot-contact term over ``foot_mask`` if given."""
    from gmd_ros.motion.representation import feature_slices, features_to_joints
    from gmd_ros.motion.skeleton import LEFT_FOOT_JOINTS, RIGHT_FOOT_JOINTS

    f = model_to_features(model, x0)
    j_hat = features_to_joints(model_to_features(model, x0_hat))
    j = features_to_joints(f).detach()
    m = mask.to(x0.dtype)
    m1 = m[:, 1:] * m[:, :-1]
    v_hat, v = j_hat[:, 1:] - j_hat[:, :-1], j[:, 1:] - j[:, :-1]
    a_hat, a = v_hat[:, 1:] - v_hat[:, :-1], v[:, 1:] - v[:, :-1]
    fm = m if foot_mask is None else foot_mask.to(x0.dtype)
    contact = (f[:, :-1, feature_slices()["contact"]] > 0.5).to(x0.dtype) * (fm[:, 1:] * fm[:, :-1])[..., None]
    foot_v = v_hat[:, :, LEFT_FOOT_JOINTS + RIGHT_FOOT_JOINTS]  # the contact dims' joint order
    return {
        "joints": _masked_mean(((j_hat - j) ** 2).sum(-1), m),
        "velocity": _masked_mean(((v_hat - v) ** 2).sum(-1), m1),
        "accel": _masked_mean(((a_hat - a) ** 2).sum(-1), m1[:, 1:] * m1[:, :-1]),
        "foot_contact": ((foot_v ** 2).sum(-1) * contact).sum() / contact.sum().clamp(min=1.0),
    }


def data_trajectory_condition(model: GMDModel, x0: torch.Tensor, mask: torch.Tensor, given: float,
                              contacts_given: float = 0.0) -> torch.Tensor:
    """The trajectory condition (B, K, T) of a batch: each sample's own ground path with
    probability ``given``, else none (zeros), as stage 2 and text-only sampling give it; for a
    model with the contact condition, a share ``contacts_given`` of the paths also with the
    sample's own toe contact labels."""
    f = model_to_features(model, x0)
    keep = torch.rand(x0.shape[0], device=x0.device) < given
    stances = None
    if model.takes_contacts:
        labels = f[..., list(TOE_CONTACT_DIMS)] > 0.5
        with_labels = torch.rand(x0.shape[0], device=x0.device) < contacts_given
        stances = torch.where(with_labels[:, None, None], labels.to(f.dtype), 0.5)  # 0.5: not given
    return trajectory_condition(model, f[..., 1:3], mask & keep[:, None], stances)


def diffusion_loss(model: GMDModel, net, x0: torch.Tensor, mask: torch.Tensor,
                   text_emb: Optional[torch.Tensor], cond_drop: float,
                   generator: Optional[torch.Generator] = None, loss: Optional[LossConfig] = None,
                   terms: Optional[dict] = None, traj_cond: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Training loss for random ``t`` (x0 (B,C,T), mask (B,T) bool): masked MSE on the model's
    target, Min-SNR weighted and plus the geometric terms as ``loss`` says; ``terms`` (a dict, if
    given) receives each term's detached value; ``traj_cond`` the trajectory condition (or None)."""
    loss = loss or LossConfig()
    B = x0.shape[0]
    dev = x0.device
    t = torch.randint(0, model.schedule.num_steps, (B,), device=dev)
    if loss.t_focus is not None:
        lo, hi, share = loss.t_focus
        k = int(round(share * B))
        t[:k] = torch.randint(int(lo), min(int(hi), model.schedule.num_steps), (k,), device=dev)
    noise = torch.randn_like(x0)
    x_t = model.schedule.q_sample(x0, t, noise)
    cond_mask = torch.rand(B, device=dev) >= cond_drop
    out = net(x_t, t, text_emb, cond_mask) if traj_cond is None else net(x_t, t, text_emb, cond_mask, traj_cond)
    x0_hat = model.output_to_x0(x_t, out, t) if model.config.x0_smoothing > 0 or loss.geometric() else None
    if model.config.x0_smoothing > 0:  # the loss sees the output the model's x0 head gives
        out = model.x0_to_output(x_t, x0_hat, t)
    target = model.target(x0, noise, t)
    m = mask.to(x0.dtype).unsqueeze(1)
    per_sample = ((out - target) ** 2 * m).sum(dim=(1, 2))
    if loss.min_snr_gamma is not None:
        per_sample = per_sample * min_snr_weight(model, t, loss.min_snr_gamma)
    if loss.v_weight_cap is not None:
        per_sample = per_sample * v_weight(model, t, loss.v_weight_cap)
    total = per_sample.sum() / (m.sum() * x0.shape[1]).clamp(min=1.0)
    if terms is not None:
        terms["diffusion"] = float(total.detach())
    if loss.geometric():
        gm = mask if loss.geometric_t_max is None else mask & (t < loss.geometric_t_max)[:, None]
        fm = None
        if loss.foot_contact_given:
            given = torch.zeros(B, dtype=torch.bool, device=dev) if traj_cond is None else stances_given(traj_cond)
            fm = gm & given[:, None]
        for name, value in geometric_losses(model, x0_hat, x0, gm, fm).items():
            w = getattr(loss, name)
            if terms is not None:
                terms[name] = float(value.detach())
            if w > 0:
                total = total + w * value
    return total


# --------------------------------------------------------------------------- training
class TextEmbeddings:
    """Caption -> embedding on ``device``: a precomputed table when the data set offers one
    (``dataset.caption_embeddings(encoder)``, computed once and stored beside the data), else the
    encoder with an in-memory cache (each caption is encoded once per run)."""

    def __init__(self, dataset, encoder_name: str, device, log=print):
        from gmd_ros.models.text import get_text_encoder

        self.encoder = get_text_encoder(encoder_name)
        self.device = device
        self.cache: Dict[str, torch.Tensor] = {}
        if hasattr(dataset, "caption_embeddings"):
            t0 = time.perf_counter()
            table = dataset.caption_embeddings(self.encoder, encoder_name)
            self.cache = {c: torch.as_tensor(e) for c, e in table.items()}
            log(f"text embeddings: {len(self.cache)} captions ready in {time.perf_counter() - t0:.1f} s")

    def __call__(self, texts: List[str]) -> torch.Tensor:
        new = [t for t in dict.fromkeys(texts) if t not in self.cache]
        if new:
            for t, e in zip(new, self.encoder.encode(new)):
                self.cache[t] = e
        return torch.stack([self.cache[t] for t in texts]).to(self.device)


def _setup_device(cfg: TrainConfig):
    """``(world, rank, device, ddp)``; joins the process group under torchrun."""
    import torch.distributed as dist

    world, rank, local = _dist_info()
    use_cuda = cfg.device.startswith("cuda")
    if use_cuda and not torch.cuda.is_available():
        raise RuntimeError("--device cuda asked for but CUDA is not available")
    ddp = world > 1
    if ddp and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    device = torch.device(f"cuda:{local}" if use_cuda and ddp else cfg.device)
    if use_cuda:
        torch.cuda.set_device(device)
    return world, rank, device, ddp


def _init_weights(net: torch.nn.Module, ema: torch.nn.Module, path: str, mean, std) -> None:
    """Start ``net`` and ``ema`` from the model file ``path`` (same shape and normalisation).
    A source without the trajectory condition starts a model with it, and a source whose text
    embedding is shorter (a text encoder with features appended, ``"<name>+sides"``) a model with
    the longer one: the new inputs' weights start at zero, so the new model starts as the source's
    function."""
    from gmd_ros.models.checkpoint import load_model

    src = load_model(path)
    if not (torch.allclose(src.mean, mean.cpu()) and torch.allclose(src.std, std.cpu())):
        raise ValueError(f"train.init_from {path}: its mean/std differ from the data set's; "
                         "it was trained on other data (regenerate the same data set)")
    state = src.net.state_dict()
    extra_text = net.cfg.text_dim - src.net.cfg.text_dim
    if extra_text > 0:  # features appended to the source's text embedding (e.g. "+sides") start unused
        w = state["embed_text.weight"]
        state["embed_text.weight"] = torch.cat([w, w.new_zeros(w.shape[0], extra_text)], 1)
    extra = net.cfg.cond_channels - src.net.cfg.cond_channels
    if extra > 0 and src.net.cfg.in_channels == net.cfg.in_channels:
        target = net.state_dict()
        for k, w in state.items():  # the first block's convolutions take the extra input channels
            if k in target and w.ndim == 3 and target[k].shape[1] == w.shape[1] + extra and target[k].shape[0] == w.shape[0]:
                state[k] = torch.cat([w, w.new_zeros(w.shape[0], extra, w.shape[2])], 1)
    try:
        net.load_state_dict(state)
    except RuntimeError as e:
        raise ValueError(f"train.init_from {path}: weights do not fit model.unet: {e}") from e
    ema.load_state_dict(state)


def _make_loader(cfg: TrainConfig, dataset, world: int, rank: int, ddp: bool):
    from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

    if ddp:
        sampler = DistributedSampler(dataset, num_replicas=world, rank=rank, shuffle=True, seed=cfg.seed)
    else:
        sampler = RandomSampler(dataset, replacement=len(dataset) < cfg.train.batch_size,
                                num_samples=max(len(dataset), cfg.train.batch_size),
                                generator=torch.Generator().manual_seed(cfg.seed))
    loader = DataLoader(dataset, batch_size=max(1, cfg.train.batch_size // world), sampler=sampler,
                        drop_last=False, num_workers=cfg.data.num_workers, collate_fn=_collate,
                        persistent_workers=cfg.data.num_workers > 0)
    return loader, sampler


class _RunLog:
    """losses.csv (step, loss, lr, samples_per_s and each loss term), train_config.yaml, progress."""

    TERMS = ("diffusion", "joints", "velocity", "accel", "foot_contact")

    def __init__(self, cfg: TrainConfig, out: Path, resume: bool, step: int, enabled: bool):
        self.cfg, self.enabled, self.file, self.bar = cfg, enabled, None, None
        self.sums: Dict[str, float] = {}
        self.n, self.samples, self.t_last = 0, 0, time.perf_counter()
        if not enabled:
            return
        path = out / "losses.csv"
        new = not (resume and path.is_file())
        self.file = open(path, "w" if new else "a", newline="")
        self.writer = csv.writer(self.file)
        if new:
            self.writer.writerow(["step", "loss", "lr", "samples_per_s"] + list(self.TERMS))
        import yaml
        with open(out / "train_config.yaml", "w") as f:
            yaml.safe_dump(cfg.to_dict(), f, sort_keys=False)
        if cfg.progress:
            from tqdm import tqdm
            self.bar = tqdm(total=cfg.train.steps, initial=step, desc=f"train {cfg.kind}", dynamic_ncols=True)

    def update(self, step: int, loss: float, terms: dict, samples: int, lr: float) -> None:
        self.sums["loss"] = self.sums.get("loss", 0.0) + loss
        for k, v in terms.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.n += 1
        self.samples += samples
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(loss=f"{self.sums['loss'] / self.n:.4f}")
        if step % self.cfg.log_every == 0 or step == self.cfg.train.steps:
            now = time.perf_counter()
            sps = self.samples / max(now - self.t_last, 1e-9)
            avg = {k: v / self.n for k, v in self.sums.items()}
            self.writer.writerow([step, f"{avg['loss']:.6f}", f"{lr:.3g}", f"{sps:.2f}"]
                                 + [f"{avg[k]:.6g}" if k in avg else "" for k in self.TERMS])
            self.file.flush()
            self.sums, self.n, self.samples, self.t_last = {}, 0, 0, now

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.file is not None:
            self.file.close()


def _batch_to_model(batch: dict, model: GMDModel, dims, device):
    """``(x0 (B, C, P), mask (B, P))`` with the frames zero-padded to the UNet's multiple."""
    x0 = batch["motion"][..., dims].transpose(1, 2).to(device)
    mask = batch["mask"].to(device)
    P = model.net.pad_frames(x0.shape[-1])
    if P != x0.shape[-1]:
        x0 = F.pad(x0, (0, P - x0.shape[-1]))
        mask = F.pad(mask, (0, P - mask.shape[-1]))
    return x0, mask


def _optim_step(cfg: TrainConfig, opt, net, ema, loss: torch.Tensor, step: int) -> None:
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if cfg.train.grad_clip and cfg.train.grad_clip > 0:
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.train.grad_clip)
    opt.step()
    decay = cfg.train.ema_decay
    if cfg.train.ema_warmup:
        decay = min(decay, (1 + step) / (10 + step))
    ema_update(ema, net, decay)


def train(cfg: TrainConfig, dataset=None, resume: bool = False, stop_at: Optional[int] = None) -> Optional[Path]:
    """Run training; returns the final model path on rank 0 (None on other ranks).  ``stop_at``
    ends the run at that step with the learning-rate schedule of ``train.steps`` (to reproduce a
    run that was stopped early)."""
    import torch.distributed as dist

    world, rank, device, ddp = _setup_device(cfg)
    torch.manual_seed(cfg.seed + rank)
    is_main = rank == 0
    out = Path(cfg.out)
    if is_main:
        out.mkdir(parents=True, exist_ok=True)

    mcfg = cfg.model_config()
    projection = EmphasisProjection(**mcfg.projection) if mcfg.projection else None
    if dataset is None:
        dataset = build_dataset(cfg, projection)
    if len(dataset) == 0:
        raise RuntimeError("training dataset is empty")
    mean, std = _mean_std(dataset, cfg.data.root)
    mcfg.info = {"data": str(cfg.data.root), "window": cfg.data.window, "kind": cfg.kind}
    model = GMDModel(mcfg, mean, std, projection).to(device)
    net = model.net
    ema = copy.deepcopy(net).requires_grad_(False)
    train_net = torch.nn.parallel.DistributedDataParallel(net) if ddp else net
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay, foreach=True)

    step = 0
    state_path = out / "last.pt"
    if resume and state_path.is_file():
        st = torch.load(state_path, map_location="cpu", weights_only=True)
        net.load_state_dict(st["net"])
        ema.load_state_dict(st["ema"])
        opt.load_state_dict(st["opt"])
        step = int(st["step"])
        if is_main:
            print(f"resumed from {state_path} at step {step}", flush=True)
    elif cfg.train.init_from:
        _init_weights(net, ema, cfg.train.init_from, mean, std)

    embed = TextEmbeddings(dataset, cfg.model.text_encoder, device,
                           log=(lambda s: print(s, flush=True)) if is_main else (lambda s: None))
    loader, sampler = _make_loader(cfg, dataset, world, rank, ddp)
    log = _RunLog(cfg, out, resume, step, is_main)

    def save_state():
        if is_main:
            tmp = state_path.with_name("last.pt.tmp")
            torch.save({"net": net.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(),
                        "step": step, "config": json.dumps(cfg.to_dict())}, tmp)
            os.replace(tmp, state_path)

    last = cfg.train.steps if stop_at is None else min(int(stop_at), cfg.train.steps)
    epoch = 0
    net.train()
    try:
        while step < last:
            if ddp:
                sampler.set_epoch(epoch)
            if hasattr(dataset, "set_epoch"):
                dataset.set_epoch(epoch)
            epoch += 1
            for batch in loader:
                if step >= last:
                    break
                x0, mask = _batch_to_model(batch, model, mcfg.dims, device)
                lr = learning_rate(cfg.train, step)
                for g in opt.param_groups:
                    g["lr"] = lr
                terms: dict = {}
                traj = (data_trajectory_condition(model, x0, mask, cfg.train.trajectory_given, cfg.train.contacts_given)
                        if model.takes_trajectory else None)
                loss = diffusion_loss(model, train_net, x0, mask, embed(batch["text"]), cfg.train.cond_drop,
                                      loss=cfg.loss, terms=terms, traj_cond=traj)
                _optim_step(cfg, opt, net, ema, loss, step)
                step += 1
                log.update(step, float(loss.detach()), terms, x0.shape[0] * world, lr)
                if cfg.save_every and step % cfg.save_every == 0:
                    save_state()
        save_state()
        final = None
        if is_main:
            final_model = GMDModel(mcfg, mean, std, projection, net=copy.deepcopy(ema).cpu())
            final_model.config.info["steps"] = step
            final = save_model(out / "model.safetensors", final_model)
        if ddp:
            dist.barrier()
        return final
    finally:
        log.close()
        if ddp and dist.is_initialized():
            dist.destroy_process_group()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gmd_ros.train", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", required=True, help="YAML training config (config/train_*.yaml)")
    ap.add_argument("--data", help="data root (HumanML3D layout); overrides data.root")
    ap.add_argument("--out", help="output folder; overrides out")
    ap.add_argument("--steps", type=int, help="total optimisation steps")
    ap.add_argument("--batch-size", type=int, help="global batch size")
    ap.add_argument("--lr", type=float)
    ap.add_argument("--device", help="cpu | cuda")
    ap.add_argument("--resume", action="store_true", help="continue from <out>/last.pt")
    ap.add_argument("--stop-at", type=int, help="end the run at this step, keeping the schedule of the total steps")
    ap.add_argument("--init-from", help="model file whose weights start a new run; overrides train.init_from")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    cfg = load_config(a.config)
    if a.data:
        cfg.data.root = a.data
    if a.out:
        cfg.out = a.out
    if a.steps is not None:
        cfg.train.steps = a.steps
    if a.batch_size is not None:
        cfg.train.batch_size = a.batch_size
    if a.lr is not None:
        cfg.train.lr = a.lr
    if a.device:
        cfg.device = a.device
    if a.init_from is not None:
        cfg.train.init_from = a.init_from
    if a.no_progress:
        cfg.progress = False
    path = train(cfg, resume=a.resume, stop_at=a.stop_at)
    if path is not None:
        print(f"saved {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
