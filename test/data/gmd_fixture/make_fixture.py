"""Build the published-layout GMD fixture with the authors' own model and diffusion classes.

Run OUTSIDE gmd_ros, against a checkout of korrawe/guided-motion-diffusion (see README.md beside
this file for the exact commands).  This script deliberately does not import gmd_ros: the
outputs it stores are the authors' code's answers, which test/models/test_import_gmd.py then asks the
importer + gmd_ros to reproduce.

Only what their model classes need at import/construction time is replaced:
* ``clip``: never called (CLIP is bypassed: ``encode_text`` returns fixed 512-d features);
* ``model.rotation2xyz``: SMPL body files are not needed to run the denoiser;
* ``data_loaders.humanml.scripts.motion_process``: only used by their training losses.
"""
from __future__ import annotations

import argparse
import json
import sys
import types
from pathlib import Path

import numpy as np
import torch


def _install_stubs():
    sys.modules["clip"] = types.ModuleType("clip")
    rot = types.ModuleType("model.rotation2xyz")

    class Rotation2xyz:  # the denoiser never converts rotations; keeps .smpl_model for _apply/train
        def __init__(self, device, dataset="amass"):
            self.smpl_model = torch.nn.Module()

    rot.Rotation2xyz = Rotation2xyz
    sys.modules["model.rotation2xyz"] = rot
    sys.modules["data_loaders.humanml.scripts.motion_process"] = types.ModuleType("motion_process")


_install_stubs()
import configs.card as card  # noqa: E402  (the authors' configuration dataclasses)
import diffusion.gaussian_diffusion as gd  # noqa: E402
from diffusion.respace import SpacedDiffusion, space_timesteps  # noqa: E402
from model.cfg_sampler import ClassifierFreeSampleModel  # noqa: E402
from model.mdm_unet import MDM_UNET  # noqa: E402

TEXTS = ["a person walks forward", "a person runs in a circle"]
FRAMES = (120, 196)
# motion outputs are kept in part (size): every 24th frame and the last one with all channels,
# and these channels at every frame
MOTION_FRAME_STRIDE = 24
MOTION_CHANNELS = [0, 1, 2, 3, 262]
INPUT_SCALE = 4  # inputs and noise are int8 codes / 4: exact in float32 and small on disk


def _reduced_args(kind: str):
    """The authors' published configuration classes with reduced widths (latent 8: widths 8/8/16 and 8/8/8/16)."""
    if kind == "trajectory":
        return card.traj_unet_adagn_swx(latent_dim=8, dim_mults=(1, 1, 2))
    return card.motion_abs_proj10_unet_adagn_xl(latent_dim=8, dim_mults=(1, 1, 1, 2))


def _model_kwargs(args) -> dict:
    """What their get_model_args passes to MDM_UNET for the HumanML3D text-to-motion models."""
    return dict(modeltype="", njoints=4 if args.traj_only else 263, nfeats=1, num_actions=1,
                translation=True, pose_rep="rot6d", glob=True, glob_rot=True,
                latent_dim=args.latent_dim, dim_mults=args.dim_mults, data_rep="hml_vec",
                cond_mode="text", cond_mask_prob=args.cond_mask_prob, arch=args.arch,
                emb_trans_dec=args.emb_trans_dec, clip_version="ViT-B/32", dataset=args.dataset,
                adagn=args.unet_adagn, zero=args.unet_zero, unet_out_mult=args.out_mult,
                xz_only=args.xz_only)


def _build(kind: str, text_feats: dict, seed: int):
    MDM_UNET.load_and_freeze_clip = lambda self, version: None
    MDM_UNET.encode_text = lambda self, raw: torch.stack([text_feats[t] for t in raw])
    args = _reduced_args(kind)
    model = MDM_UNET(**_model_kwargs(args))
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():  # random weights everywhere (zero-init layers would output 0)
        for name, p in model.named_parameters():
            if p.ndim == 1 and ".2." in name and "block" in name:  # GroupNorm affine
                p.copy_(1.0 + 0.2 * torch.randn(p.shape, generator=g) if name.endswith("weight")
                        else 0.2 * torch.randn(p.shape, generator=g))
            else:
                fan_in = p[0].numel() if p.ndim > 1 else 1
                p.copy_(torch.randn(p.shape, generator=g) / fan_in ** 0.5)
    model.eval()  # their train() override returns None, so eval() does too
    return args, model


def _diffusion(args, n_steps: int) -> SpacedDiffusion:
    conf = gd.DiffusionConfig(
        betas=gd.get_named_beta_schedule(args.noise_schedule, args.diffusion_steps, 1.0),
        model_mean_type=gd.ModelMeanType.START_X if args.predict_xstart else gd.ModelMeanType.EPSILON,
        model_var_type=gd.ModelVarType.FIXED_SMALL, loss_type=gd.LossType.MSE,
        clip_range=args.clip_range, use_random_proj=args.use_random_proj,
        fp16=False,  # CPU; the published sampler autocasts on CUDA only
        traj_only=args.traj_only, abs_3d=args.abs_3d)
    return SpacedDiffusion(use_timesteps=space_timesteps(args.diffusion_steps, [n_steps]), conf=conf)


def _motion_slices(out: torch.Tensor) -> dict:
    """(B, 263, 1, T) -> the stored frames (all channels) and channels (all frames)."""
    T = out.shape[-1]
    frames = sorted(set(range(0, T, MOTION_FRAME_STRIDE)) | {T - 1})
    return {"frames": out[..., frames], "channels": out[:, MOTION_CHANNELS]}


def _forwards(kind, model, x, t, texts, scale) -> dict:
    """The authors' conditional, unconditional and classifier-free outputs at each length."""
    cfg_model = ClassifierFreeSampleModel(model)
    res = {}
    B = len(texts)
    with torch.no_grad():
        for T in FRAMES:
            xt = x[..., :T]
            outs = {"cond": model(xt, t, y={"text": texts}),
                    "uncond": model(xt, t, y={"text": texts, "uncond": True}),
                    "cfg": cfg_model(xt, t, y={"text": texts, "scale": torch.full((B,), scale)})}
            for name, o in outs.items():
                if kind == "trajectory":
                    res[f"{name}_{T}"] = o.numpy()
                else:
                    for part, v in _motion_slices(o).items():
                        res[f"{name}_{T}_{part}"] = v.numpy()
    return res


def _posterior_step(args, model, x, texts, scale, n_steps, index, seed) -> dict:
    """One p_sample of their (respaced) diffusion with the CFG model, fed a fixed noise draw."""
    diff = _diffusion(args, n_steps)
    cfg_model = ClassifierFreeSampleModel(model)
    B = x.shape[0]
    t = torch.full((B,), index, dtype=torch.long)
    y = {"text": texts, "scale": torch.full((B,), scale)}
    noise = _fixed_input(x.shape, seed)
    randn_like = torch.randn_like
    torch.randn_like = lambda like: noise.clone()  # the only draw p_sample makes
    try:
        with torch.no_grad():
            pmv = diff.p_mean_variance(cfg_model, x, t, clip_denoised=True, model_kwargs={"y": y})
            out = diff.p_sample(cfg_model, x, t, clip_denoised=True, model_kwargs={"y": y})
    finally:
        torch.randn_like = randn_like
    keep = (lambda v: v.numpy()) if x.shape[1] == 4 else (lambda v: {
        k: a.numpy() for k, a in _motion_slices(v).items()})
    res = {"step_noise_codes": _codes(noise), "step_chain_index": np.array(index),
           "step_chain_steps": np.array(n_steps), "step_timestep_map": np.array(diff.timestep_map)}
    for name, v in (("x0", pmv["pred_xstart"]), ("mean", pmv["mean"]), ("sample", out["sample"])):
        kept = keep(v)
        if isinstance(kept, dict):
            res.update({f"step_{name}_{k}": a for k, a in kept.items()})
        else:
            res[f"step_{name}"] = kept
    return res


def _fixed_input(shape, seed: int) -> torch.Tensor:
    """Standard normal values rounded to multiples of 1/INPUT_SCALE (stored as int8 codes, exactly)."""
    g = torch.Generator().manual_seed(seed)
    codes = (torch.randn(shape, generator=g) * INPUT_SCALE).round().clamp(-127, 127)
    return codes / INPUT_SCALE


def _codes(x: torch.Tensor) -> np.ndarray:
    codes = (x * INPUT_SCALE).numpy()
    assert np.array_equal(codes, np.round(codes)), "input is not a multiple of 1/INPUT_SCALE"
    return codes.astype(np.int8)


def build(kind: str, out_dir: Path, seed: int) -> None:
    g = torch.Generator().manual_seed(seed + 7)
    text_feats = {t: torch.randn(512, generator=g) for t in TEXTS}
    args, model = _build(kind, text_feats, seed)
    B = 2 if kind == "trajectory" else 1
    texts = TEXTS[:B]
    C = 4 if kind == "trajectory" else 263
    x = _fixed_input((B, C, 1, max(FRAMES)), seed + 1)
    t = torch.tensor([700, 50][:B])
    scale = float(args.guidance_param)
    data = {"x_codes": _codes(x), "input_scale": np.array(INPUT_SCALE), "t": t.numpy(), "text_features": np.stack(
        [text_feats[s].numpy() for s in texts]), "texts": np.array(texts), "guidance": np.array(scale)}
    data.update(_forwards(kind, model, x, t, texts, scale))
    if kind == "trajectory":  # the full published chain near the noisy end: the x0 clamp acts
        step = _posterior_step(args, model, x, texts, scale, 1000, 990, seed + 2)
        assert float(np.abs(step["step_x0"]).max()) == args.clip_range, "clamp not exercised"
    else:  # a 21-step chain of the published respacing rule (differs from k * stride), 120 frames
        step = _posterior_step(args, model, x[..., :120], texts, scale, 21, 10, seed + 2)
    data.update(step)
    d = out_dir / kind
    d.mkdir(parents=True, exist_ok=True)
    sd = model.state_dict()
    pe = sd["sequence_pos_encoder.pe"][:args.diffusion_steps].clone()  # size: rows t < T only
    sd["sequence_pos_encoder.pe"] = sd["embed_timestep.sequence_pos_encoder.pe"] = pe
    torch.save({"model": sd, "model_avg": sd}, d / "model.pt")
    with open(d / "args.json", "w") as fw:
        json.dump(vars(args), fw, indent=4, sort_keys=True)
    np.savez_compressed(d / "authors_outputs.npz", **data)


def respacing(out_dir: Path) -> None:
    counts = {str(n): sorted(space_timesteps(1000, [n])) for n in (1, 7, 10, 13, 20, 21, 23, 50, 100, 1000)}
    counts["10,15,20"] = sorted(space_timesteps(1000, "10,15,20"))
    counts["ddim50"] = sorted(space_timesteps(1000, "ddim50"))
    (out_dir / "respacing.json").write_text(json.dumps(counts))


def stats(out_dir: Path, seed: int) -> None:
    g = np.random.default_rng(seed)
    mean = g.normal(0.0, 0.5, 263).astype(np.float32)
    std = g.uniform(0.1, 1.0, 263).astype(np.float32)
    np.save(out_dir / "Mean_abs_3d.npy", mean)
    np.save(out_dir / "Std_abs_3d.npy", std)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    build("trajectory", a.out, 0)
    build("motion", a.out, 10)
    respacing(a.out)
    stats(a.out, 3)


if __name__ == "__main__":
    main()
