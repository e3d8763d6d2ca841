"""Importing the authors' published GMD models (gmd_ros.models.import_gmd).

``test/data/gmd_fixture/`` holds two small models in the published layout, built with the
authors' own classes (korrawe/guided-motion-diffusion) at reduced widths, with fixed inputs and
the outputs their code gave (see its README.md).  Imported, they must reproduce those outputs to
1e-5.  CLIP weights cannot be downloaded here, so the text features are the fixture's fixed
512-d vectors (CLIP's token-length rule is tested on token ids alone, in models/test_text.py).
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from harness import DATA

from gmd_ros.diffusion.schedule import cfg_combine, cfg_forward, space_timesteps
from gmd_ros.models.checkpoint import CheckpointError, load_model
from gmd_ros.models.import_gmd import ImportGMDError, import_published, main
from gmd_ros.models.unet import TemporalUNet, UNetConfig, autocast_denoiser

FIX = Path(DATA) / "gmd_fixture"
TOL = 1e-5


def _proj_files(tmp: Path, seed: int = 0):
    """A 263x263 projection made the published way, and its float32 inverse, as .npy files."""
    g = torch.Generator().manual_seed(seed)
    A = torch.randn(263, 263, generator=g)
    A[[0, 1, 2]] *= 10.0
    A = A / np.sqrt(263 - 3 + 3 * 10.0 ** 2)
    A_inv = torch.inverse(A)
    np.save(tmp / "rand_proj.npy", A.numpy())
    np.save(tmp / "inv_rand_proj.npy", A_inv.numpy())
    return tmp / "rand_proj.npy", tmp / "inv_rand_proj.npy"


def _cli_args(kind: str, out: Path, proj=None) -> list:
    a = ["--checkpoint", str(FIX / kind / "model.pt"), "--args", str(FIX / kind / "args.json"),
         "--mean", str(FIX / "Mean_abs_3d.npy"), "--std", str(FIX / "Std_abs_3d.npy"), "--out", str(out)]
    if proj:
        a += ["--proj", str(proj[0]), "--inv-proj", str(proj[1])]
    return a


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    """Both fixture models imported with the command line tool, then loaded as any model is."""
    tmp = tmp_path_factory.mktemp("imported")
    proj = _proj_files(tmp)
    assert main(_cli_args("trajectory", tmp)) == 0
    assert main(_cli_args("motion", tmp, proj)) == 0
    return {"trajectory": load_model(tmp / "trajectory.safetensors"),
            "motion": load_model(tmp / "motion.safetensors"), "proj": proj, "dir": tmp}


def _authors(kind: str) -> dict:
    d = np.load(FIX / kind / "authors_outputs.npz")
    out = {k: d[k] for k in d.files}
    scale = float(out["input_scale"])
    out["x"] = torch.from_numpy(out["x_codes"].astype(np.float32) / scale)[:, :, 0]
    out["noise"] = torch.from_numpy(out["step_noise_codes"].astype(np.float32) / scale)[:, :, 0]
    return out


def _frames(T: int) -> list:
    return sorted(set(range(0, T, 24)) | {T - 1})


def _compare(kind: str, got: torch.Tensor, ref: dict, key: str) -> float:
    """Max |difference| against the authors' output ``key`` (motion: its stored slices)."""
    got = got.detach().numpy()
    if kind == "trajectory":
        return float(np.abs(got - ref[key][:, :, 0]).max())
    T = got.shape[-1]
    err_f = np.abs(got[..., _frames(T)] - ref[f"{key}_frames"][:, :, 0]).max()
    err_c = np.abs(got[:, [0, 1, 2, 3, 262]] - ref[f"{key}_channels"][:, :, 0]).max()
    return float(max(err_f, err_c))


@pytest.mark.parametrize("kind", ["trajectory", "motion"])
def test_forward_reproduces_the_authors_outputs(imported, kind):
    """Conditional, unconditional and CFG outputs at 120 and 196 frames, to 1e-5.

    CFG as published is two forwards; the project's batched CFG (one forward of 2B) differs
    only in float rounding, within 1e-5 relative to the output's size."""
    model, ref = imported[kind], _authors(kind)
    text = torch.from_numpy(ref["text_features"])
    t = torch.from_numpy(ref["t"])
    w = float(ref["guidance"])
    assert w == model.config.guidance == 2.5
    with torch.no_grad():
        for T in (120, 196):
            x = model.net.pad(ref["x"][..., :T])
            assert x.shape[-1] == 224
            cond, uncond = model.net(x, t, text), model.net(x, t, None)
            outs = {"cond": cond, "uncond": uncond, "cfg": cfg_combine(cond, uncond, w)}
            for name, out in outs.items():
                err = _compare(kind, out[..., :T], ref, f"{name}_{T}")
                assert err <= TOL, f"{kind} {name} at {T} frames: max |diff| {err:.2e}"
            batched = cfg_forward(model.net, x, t, text, w)[..., :T]
            size = float(np.abs(ref[f"cfg_{T}" if kind == "trajectory" else f"cfg_{T}_frames"]).max())
            assert _compare(kind, batched, ref, f"cfg_{T}") <= TOL * size


def test_project_padding_would_not_reproduce_them(imported):
    """The same weights padded to a multiple of 2**(levels-1) (no pad_to) change every frame."""
    model, ref = imported["trajectory"], _authors("trajectory")
    cfg = UNetConfig.from_dict({**model.config.unet.to_dict(), "pad_to": None})
    net = TemporalUNet(cfg)
    net.load_state_dict(model.net.state_dict())
    x = ref["x"][..., :120]
    with torch.no_grad():
        out = net.eval()(net.pad(x), torch.from_numpy(ref["t"]), torch.from_numpy(ref["text_features"]))
    diff = np.abs(out[..., :120].numpy() - ref["cond_120"][:, :, 0])
    assert net.pad_frames(120) == 120 and diff.min(axis=1).min() > 0 and diff.max() > 1e-3


@pytest.mark.parametrize("kind", ["trajectory", "motion"])
def test_posterior_step_reproduces_the_authors_step(imported, kind):
    """One p_sample of their sampler: x0 (clamped for the epsilon model), mean and sample."""
    model, ref = imported[kind], _authors(kind)
    chain = model.schedule.respace(int(ref["step_chain_steps"]), rule="published")
    assert chain.timestep_map.tolist() == ref["step_timestep_map"].tolist()
    i = int(ref["step_chain_index"])
    noise = ref["noise"]
    x = ref["x"][..., :noise.shape[-1]]
    text = torch.from_numpy(ref["text_features"])
    model.cfg_batched = False  # the published sampler's two CFG forwards
    try:
        with torch.no_grad():
            x0 = model.predict_x0(x, chain.t_batch(i, x.shape[0]), text, float(ref["guidance"]))
    finally:
        model.cfg_batched = True
    with torch.no_grad():
        mean = chain.posterior_mean(x0, x, i)
        sample = chain.step(x0, x, i, noise=noise)
    # an epsilon model's x0 = (x_t - sqrt(1 - abar) eps) / sqrt(abar) multiplies the forward's float
    # error by sqrt((1 - abar) / abar): 71 at this step's t = 990 (CPUs with other vector units
    # differ there by 2.4e-4 while the forward agrees to 3e-6)
    abar = float(chain.alphas_cumprod[i])
    gain = math.sqrt((1.0 - abar) / abar) if model.config.prediction == "epsilon" else 1.0
    for name, got, tol in (("step_x0", x0, TOL * max(gain, 1.0)), ("step_mean", mean, TOL), ("step_sample", sample, TOL)):
        err = _compare(kind, got, ref, name)
        assert err <= tol, f"{kind} {name}: max |diff| {err:.2e}"
    if kind == "trajectory":  # the +-6 clamp of the epsilon model acted in this step
        assert float(x0.abs().max()) == 6.0 == model.config.clip_x0


def test_published_respacing_rule_matches_the_authors():
    ref = json.loads((FIX / "respacing.json").read_text())
    for spec, kept in ref.items():
        steps = int(spec) if spec.isdigit() else spec
        assert space_timesteps(1000, steps, rule="published") == kept, spec
    # the project's rule keeps other steps for some counts, hence the option
    assert space_timesteps(1000, 1) == [999] and ref["1"] == [0]
    assert space_timesteps(1000, 21) != ref["21"]
    assert space_timesteps(1000, 20) == ref["20"]
    with pytest.raises(ValueError, match="rule"):
        space_timesteps(1000, 20, rule="other")


def test_import_records_what_sampling_needs(imported):
    traj, motion = imported["trajectory"].config, imported["motion"].config
    assert (traj.kind, traj.prediction, traj.clip_x0, traj.dims) == ("trajectory", "epsilon", 6.0, [0, 1, 2, 3])
    assert (motion.kind, motion.prediction, motion.clip_x0) == ("motion", "x0", None)
    for cfg in (traj, motion):
        assert cfg.unet.pad_to == 224 and cfg.unet.text_dim == 512
        assert (cfg.text_encoder, cfg.text_tokens) == ("clip-ViT-B/32", 22)
        assert cfg.info["weights"] == "model_avg" and len(cfg.info["checkpoint_sha256"]) == 64
    assert traj.unet.widths == [8, 8, 16] and motion.unet.widths == [8, 8, 8, 16]
    assert traj.projection is None and motion.projection["basis"] == "imported"
    mean = torch.from_numpy(np.load(FIX / "Mean_abs_3d.npy"))
    assert torch.equal(imported["trajectory"].mean, mean)  # all 263 dims; dims 0-3 are used


def test_imported_projection_is_loaded_as_stored(imported):
    """The published matrix and its float32 inverse come back bit for bit (no regeneration)."""
    proj = imported["motion"].projection
    A, A_inv = (torch.from_numpy(np.load(p)) for p in imported["proj"])
    assert torch.equal(proj.A, A) and torch.equal(proj.A_inv, A_inv)
    x = torch.randn(5, 263)
    assert torch.equal(proj.project(x), x @ A)


def test_ema_weights_are_preferred(tmp_path):
    """model_avg is read when present, else model; the two entries give different models."""
    obj = torch.load(FIX / "trajectory" / "model.pt", weights_only=True)
    other = {k: v + 0.5 if k.startswith("unet.") else v for k, v in obj["model_avg"].items()}
    paths = {}
    for name, content in (("both", {"model": other, "model_avg": obj["model_avg"]}),
                          ("model_only", {"model": other})):
        paths[name] = tmp_path / f"{name}.pt"
        torch.save(content, paths[name])
    kw = dict(args_json=FIX / "trajectory" / "args.json", mean=FIX / "Mean_abs_3d.npy",
              std=FIX / "Std_abs_3d.npy")
    both = import_published(paths["both"], **kw)
    only = import_published(paths["model_only"], **kw)
    ref = import_published(FIX / "trajectory" / "model.pt", **kw)
    assert both.config.info["weights"] == "model_avg" and only.config.info["weights"] == "model"
    w = "net.unet.time_mlp.0.weight"
    assert torch.equal(both.state_dict()[w], ref.state_dict()[w])
    assert torch.equal(only.state_dict()[w], other["unet.time_mlp.0.weight"])


def _edited_args(tmp: Path, kind: str, **changes) -> Path:
    args = json.loads((FIX / kind / "args.json").read_text())
    args.update(changes)
    p = tmp / f"args_{kind}.json"
    p.write_text(json.dumps(args))
    return p


def test_refusals_name_the_problem(tmp_path, imported):
    kw = dict(mean=FIX / "Mean_abs_3d.npy", std=FIX / "Std_abs_3d.npy")
    ckpt = FIX / "trajectory" / "model.pt"
    with pytest.raises(ImportGMDError, match="arch='trans_enc'"):
        import_published(ckpt, _edited_args(tmp_path, "trajectory", arch="trans_enc"), **kw)
    with pytest.raises(ImportGMDError, match="unet_adagn"):
        import_published(ckpt, _edited_args(tmp_path, "trajectory", unet_adagn=False), **kw)
    with pytest.raises(ImportGMDError, match="noise_schedule"):
        import_published(ckpt, _edited_args(tmp_path, "trajectory", noise_schedule="sqrt"), **kw)
    with pytest.raises(ImportGMDError, match="shape"):  # widths that are not the checkpoint's
        import_published(ckpt, _edited_args(tmp_path, "trajectory", dim_mults=[2, 2, 4]), **kw)
    with pytest.raises(ImportGMDError, match="--proj"):
        import_published(FIX / "motion" / "model.pt", FIX / "motion" / "args.json", **kw)
    with pytest.raises(ImportGMDError, match="no projection"):
        import_published(ckpt, FIX / "trajectory" / "args.json", proj=imported["proj"][0],
                         inv_proj=imported["proj"][1], **kw)
    np.save(tmp_path / "not_inverse.npy", np.load(imported["proj"][0]))
    with pytest.raises(ImportGMDError, match="not the inverse"):
        import_published(FIX / "motion" / "model.pt", FIX / "motion" / "args.json",
                         proj=imported["proj"][0], inv_proj=tmp_path / "not_inverse.npy", **kw)
    np.save(tmp_path / "short.npy", np.ones(67, np.float32))
    with pytest.raises(ImportGMDError, match="263"):
        import_published(ckpt, FIX / "trajectory" / "args.json", mean=tmp_path / "short.npy",
                         std=FIX / "Std_abs_3d.npy")


def test_bad_timestep_table_and_cli_exit_code(tmp_path, capsys):
    obj = torch.load(FIX / "trajectory" / "model.pt", weights_only=True)
    sd = dict(obj["model_avg"])
    sd["sequence_pos_encoder.pe"] = sd["sequence_pos_encoder.pe"] * 1.01
    torch.save({"model_avg": sd}, tmp_path / "pe.pt")
    shutil.copy(FIX / "trajectory" / "args.json", tmp_path / "args.json")
    args = _cli_args("trajectory", tmp_path / "out")
    args[1], args[3] = str(tmp_path / "pe.pt"), str(tmp_path / "args.json")
    assert main(args) == 2
    assert "not the sinusoidal timestep table" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_load_model_refusal_names_the_real_command(tmp_path):
    pub = tmp_path / "model000500000.pt"
    shutil.copy(FIX / "trajectory" / "model.pt", pub)
    with pytest.raises(CheckpointError, match="python -m gmd_ros.models.import_gmd --checkpoint") as err:
        load_model(pub)
    assert f"--checkpoint {pub} --args args.json" in str(err.value)
    bare = tmp_path / "bare.pt"
    torch.save(torch.load(pub, weights_only=True)["model_avg"], bare)
    with pytest.raises(CheckpointError, match="import_gmd"):
        load_model(bare)


def test_fp16_autocast_wrapper(imported):
    """The wrapper's mechanics, on the CPU's fp16 autocast (the option is meant for CUDA)."""
    net = imported["trajectory"].net
    assert autocast_denoiser(net, False) is net
    x, t = net.pad(_authors("trajectory")["x"]), torch.tensor([10, 500])
    with pytest.raises(ValueError, match="cuda"):
        autocast_denoiser(net, True)(x, t)
    low = autocast_denoiser(net, True, dtype=torch.float16, device_type="cpu")
    with torch.no_grad():
        ref, got = net(x, t), low(x, t)
    assert got.dtype == torch.float32 and not torch.equal(got, ref)
    assert float((got - ref).abs().max()) <= 0.05 * float(ref.abs().max())


def test_fp16_autocast_setting_is_consumed_by_predict_x0(imported):
    model, ref = imported["trajectory"], _authors("trajectory")
    model.fp16_autocast = True
    try:
        with pytest.raises(ValueError, match="autocast"):
            model.predict_x0(ref["x"], torch.from_numpy(ref["t"]), None, None)
    finally:
        model.fp16_autocast = False


def test_imported_models_plan_through_the_planner(imported, monkeypatch):
    """Both imported models load through Planner.from_files (the path the CLI and node use) and
    run a full two-stage plan.  CLIP weights are not available here: the CLIP encoder the models
    name is stood in for by a deterministic 512-d encoder."""
    from gmd_ros.models import text as text_mod
    from gmd_ros.planner import Planner, PlannerSettings
    from gmd_ros.types import MotionRequest, Pose2D, Status

    stand_in = text_mod.HashingTextEncoder(512)
    monkeypatch.setitem(text_mod._ENCODERS, "clip-ViT-B/32@cpu@22", stand_in)
    d = imported["dir"]
    settings = PlannerSettings().updated({"stage1.steps": 4, "stage2.steps": 3})
    planner = Planner.from_files(str(d / "trajectory.safetensors"), str(d / "motion.safetensors"), settings)
    result = planner.plan(MotionRequest(text="a person walks forward", start=Pose2D(0.0, 0.0, 0.0),
                                        goal=Pose2D(1.0, 0.0, 0.0), duration=3.0, num_candidates=1, seed=0))
    assert result.status == Status.OK, result.message
    assert result.joints.shape == (60, 22, 3) and np.isfinite(result.joints).all()
    assert np.hypot(*(result.root[-1, :2] - [1.0, 0.0])) < settings.selection.goal_tolerance


PUBLISHED_MULTS = {"trajectory": [0.125, 0.25, 0.5], "motion": [2, 2, 2, 2]}


def published_args(kind: str) -> dict:
    """The fixture's args.json at the published sizes (latent 512, the released multipliers)."""
    args = json.loads((FIX / kind / "args.json").read_text())
    args.update(latent_dim=512, dim_mults=PUBLISHED_MULTS[kind])
    return args


@pytest.mark.parametrize("kind", ["trajectory", "motion"])
def test_published_sizes_give_the_released_key_list(kind):
    """args.json at the released sizes -> exactly the released checkpoints' keys and shapes."""
    from gmd_ros.models.import_gmd import PE_KEYS, config_from_args

    cfg = config_from_args(published_args(kind))
    with torch.device("meta"):
        net = TemporalUNet(cfg.unet)
    ours = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    ours.update({k: (5000, 1, 512) for k in PE_KEYS})
    lines = (Path(DATA) / "gmd-checkpoint-keys" / f"{kind}.txt").read_text().split("\n")
    released = {k: tuple(int(n) for n in shape.split("x")) for k, shape, _ in
                (line.split() for line in lines if line.strip())}
    assert ours == released and len(ours) == {"trajectory": 156, "motion": 198}[kind]
