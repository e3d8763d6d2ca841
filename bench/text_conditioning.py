"""Why a prompt is not followed: the text path from the words to the models' output.

Printed, for the models given (default: the shipped ones):

1. the text encoder's cosine between mirrored captions (left <-> right) and between different
   actions, and between each held-out paraphrase of ``bench/text_following`` and its nearest
   training caption (with that caption's behaviour: a paraphrase nearer to another behaviour's
   caption than to its own asks the model for that other behaviour);
2. how far each model's conditional output moves when only left/right changes, against how far it
   moves between different actions: ``|f(x_t, left) - f(x_t, right)| / |f(x_t, a) - f(x_t, b)|``
   on the same noisy input, averaged over noise levels and draws; and the same through the
   text-embedding layer alone (``embed_text``), which the whole network sees;
3. the caption mix of the training data (share of captions with "left"/"right", of the "stand"
   and "stop" words, per behaviour);
4. stage 1 alone (the trajectory model through the planner's trajectory stage, text-only 6 s
   requests, ``--side-samples`` candidates): the share of candidates whose path goes to the side
   the words name (a sidestep's lateral end, a turn's and a curve's net turn of the travel direction), for each
   mirrored pair; about 50 % for both captions of a pair means the side follows the noise;
5. the trajectory model's x0 error at high noise (t = 700, 900, 999) on windows of ``--data``'s
   test split whose caption names a side, given the caption, its mirror (left <-> right) and no
   text: the share of windows where the caption beats its mirror (0.5: the side is not used) and
   ``(mirror - caption) / (no text - caption)`` (0: the side is worth nothing, 1: as much as the
   rest of the caption).

The classifier-free guidance weight's effect is measured by ``bench/text_following.py --cfg``.

    python bench/text_conditioning.py [--threads 1] [--motion FILE] [--trajectory FILE] [--data-num 2000]
                                      [--side-samples 16] [--only-sides]

(FILE: a model file or a training state ``last.pt``, its EMA.)
"""
from __future__ import annotations

import argparse
import collections
import math
import os
import re
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from gmd_ros import text_checks as tc  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))

PAIRS = [  # (left, right) captions
    ("a person sidesteps to the left", "a person sidesteps to the right"),
    ("a person walks forward and turns left", "a person walks forward and turns right"),
    ("a person waves their left hand while standing", "a person waves their right hand while standing"),
    ("a person walks in a curve to the left", "a person walks in a curve to the right"),
]
OTHERS = [  # different actions
    ("a person sidesteps to the left", "a person walks forward"),
    ("a person walks forward", "a person walks backwards"),
    ("a person stands still, swaying slightly", "a person walks forward"),
    ("a person walks forward and stops", "a person walks forward"),
]


def cos(a, b) -> float:
    return float(torch.nn.functional.cosine_similarity(a[None], b[None])[0])


def training_captions(num: int, seed: int = 0):
    """``[(caption, behaviours)]`` of the first ``num`` procedural motions (captions only)."""
    from gmd_ros.data import captions as cap
    from gmd_ros.data import synth
    out = []
    for i in range(num):
        rng = synth.motion_seed(seed, i)
        prog = synth.make_program(rng)
        bs = tc.behaviours_of_program(prog.action, prog.desc, prog.style)
        # the captions are drawn after the body: replay generate_motion's draws
        synth.synthesize(prog, rng)
        for c in cap.make_captions(prog.desc, rng, n=3):
            out.append((c, bs))
    return out


@torch.no_grad()
def output_ratio(model, enc_pairs, enc_others, draws: int = 8, ts=(50, 200, 500, 800)) -> tuple[float, float]:
    """(network, embed_text) ratio of the left/right output change to the different-action change."""
    net = model.net
    C = net.cfg.in_channels
    T = model.config.frames if hasattr(model.config, "frames") else 120
    T = net.pad_frames(T)
    g = torch.Generator().manual_seed(0)
    cond = None
    if getattr(net.cfg, "cond_channels", 0):
        cond = torch.zeros(1, net.cfg.cond_channels, T)

    def diff(e1, e2):
        vals = []
        for t in ts:
            for _ in range(draws):
                x = torch.randn(1, C, T, generator=g)
                tt = torch.tensor([t])
                a = net(x, tt, e1[None], None, cond) if cond is not None else net(x, tt, e1[None])
                b = net(x, tt, e2[None], None, cond) if cond is not None else net(x, tt, e2[None])
                vals.append(float((a - b).norm()))
        return float(np.mean(vals))

    lr = np.mean([diff(a, b) for a, b in enc_pairs])
    ot = np.mean([diff(a, b) for a, b in enc_others])
    W = net.embed_text
    lr_e = np.mean([float((W(a) - W(b)).norm()) for a, b in enc_pairs])
    ot_e = np.mean([float((W(a) - W(b)).norm()) for a, b in enc_others])
    return lr / ot, lr_e / ot_e


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--motion")
    ap.add_argument("--trajectory")
    ap.add_argument("--data-num", type=int, default=2000)
    ap.add_argument("--side-samples", type=int, default=16, help="stage-1 candidates per caption in part 4")
    ap.add_argument("--only-sides", action="store_true", help="parts 4 and 5 only")
    ap.add_argument("--data", default="data/synth_text", help="data set of part 5 (test split)")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    from gmd_ros.evaluate import load_model_file
    from gmd_ros.models.loading import model_dir
    folder = model_dir()

    def load_model(path):  # a model file or a training state last.pt (its EMA)
        return load_model_file(path)[0]
    models = {"trajectory": load_model(a.trajectory or os.path.join(folder, "trajectory.safetensors")),
              "motion": load_model(a.motion or os.path.join(folder, "motion.safetensors"))}
    if a.only_sides:
        stage1_sides(models, a.side_samples)
        side_at_high_noise(models["trajectory"], a.data)
        return 0

    print("1. text encoder cosines")
    for name, model in models.items():
        enc = model.text_encoder()
        print(f"  {name} model, encoder {enc.name} ({enc.dim}-d):")
        for l, r in PAIRS:
            e = enc.encode([l, r])
            print(f"    {cos(e[0], e[1]):.3f}  {l!r} / ...right")
        for x, y in OTHERS:
            e = enc.encode([x, y])
            print(f"    {cos(e[0], e[1]):.3f}  {x!r} / {y!r}")

    caps = training_captions(a.data_num)
    enc = models["motion"].text_encoder()
    texts = list(dict.fromkeys(c for c, _ in caps))
    beh = {}
    for c, bs in caps:
        beh.setdefault(c, set()).update(bs)
    E = enc.encode(texts)
    sys.path.insert(0, HERE)
    from text_following import PARAPHRASES, read_prompts  # noqa: E402
    para = read_prompts(PARAPHRASES)
    P = enc.encode([p for _, p in para])
    sims = P @ E.T
    same, rows = 0, []
    for k, (b, p) in enumerate(para):
        i = int(sims[k].argmax())
        nb = beh.get(texts[i], set())
        ok = b in nb
        same += ok
        rows.append((b, p, texts[i], sorted(nb), float(sims[k, i])))
    print(f"\n  held-out paraphrases whose nearest training caption ({len(texts)} captions of "
          f"{a.data_num} motions) has the paraphrase's behaviour: {same}/{len(para)}")
    for b, p, c, nb, s in rows:
        if b not in nb:
            print(f"    {b:14s} {p!r} -> {s:.2f} {c!r} {nb}")

    print("\n2. output change, left/right against different actions (same noisy input; 1.0 = as"
          " different as two actions)")
    for name, model in models.items():
        encm = model.text_encoder()
        ep = [tuple(encm.encode([l, r])) for l, r in PAIRS]
        eo = [tuple(encm.encode([x, y])) for x, y in OTHERS]
        r_net, r_emb = output_ratio(model, ep, eo)
        print(f"  {name}: network output {r_net:.3f}, text embedding layer {r_emb:.3f}; "
              f"cfg weight {model.config.guidance}")

    print("\n3. caption mix of the training data")
    n = len(caps)
    words = collections.Counter()
    for c, bs in caps:
        w = set(re.findall(r"[a-z]+", c.lower()))
        for k in ("left", "right", "still", "stops", "stop", "stands", "around"):
            words[k] += k in w
    print(f"  {n} captions of {a.data_num} motions; share with: " +
          ", ".join(f"{k!r} {100 * v / n:.1f} %" for k, v in words.items()))
    stand_only = [c for c, bs in caps if re.fullmatch(r"(a person|someone|a man|a woman|the person|a figure) stands still", c)]
    print(f"  captions that are exactly '<subject> stands still': {len(stand_only)}")
    with_still = collections.Counter(b for c, bs in caps if "stands still" in c for b in (bs or ["(unchecked)"]))
    print(f"  behaviours of the captions containing 'stands still': {dict(with_still)}")
    per = collections.Counter(b for _, bs in caps for b in bs)
    print("  captions per behaviour: " + ", ".join(f"{b} {per[b]}" for b in tc.BEHAVIOURS))
    stage1_sides(models, a.side_samples)
    side_at_high_noise(models["trajectory"], a.data)
    return 0


SIDE_PROMPTS = [  # (caption, side it names: +1 left, what is read)
    ("a person sidesteps to the left", 1, "lateral"), ("a person sidesteps to the right", -1, "lateral"),
    ("a person walks forward and turns left", 1, "heading"), ("a person walks forward and turns right", -1, "heading"),
    ("a person walks in a curve to the left", 1, "heading"), ("a person walks in a curve to the right", -1, "heading"),
]


@torch.no_grad()
def stage1_sides(models, n: int) -> None:
    """Part 4: the share of stage-1 candidates on the named side, per caption."""
    from gmd_ros.planner import Planner
    from gmd_ros.planning.problem import PlanProblem
    from gmd_ros.types import MotionRequest
    planner = Planner(models["trajectory"], models["motion"])
    print(f"\n4. stage 1 alone, {n} candidates per caption (seed 0): share on the named side "
          f"(canonical frame: +x = left of the start heading)")
    for text, want, what in SIDE_PROMPTS:
        req = MotionRequest(text=text, duration=6.0, num_candidates=n, seed=0)
        tr = planner.trajectory_stage.run(PlanProblem.from_request(req, None, (True, True), None), None, None)
        if what == "lateral":
            val = tr.xz[:, -1, 0] - tr.xz[:, 0, 0]
        else:  # the travel direction's net turn (unwrapped, steps of 10 frames) from the start heading (+z), + = left
            d = tr.xz[:, 10::10] - tr.xz[:, :-10:10]
            yaw = torch.atan2(d[..., 0], d[..., 1])
            turn = torch.remainder(yaw.diff(dim=1) + math.pi, 2 * math.pi) - math.pi
            val = yaw[:, 0] + turn.sum(dim=1)
        side = torch.sign(val) * (val.abs() > (0.5 if what == "lateral" else 0.3))
        print(f"  {float((side == want).float().mean()):5.0%} named side, {float((side == -want).float().mean()):5.0%} "
              f"other  {text!r}")



@torch.no_grad()
def side_at_high_noise(model, root: str, windows: int = 200, draws: int = 3) -> None:
    """Part 5: does the caption's side lower the x0 error where only the text can tell it?"""
    from gmd_ros.data.captions import mirror_caption
    from gmd_ros.data.humanml3d import HumanML3DDataset
    from gmd_ros.train import _batch_to_model, _collate
    ds = HumanML3DDataset(root, "test", window=model.config.frames, min_len=40, absolute=True, seed=5)
    items = [it for it in (ds[i] for i in range(0, len(ds), 3))
             if re.search(r"\b(left|right)\b", it["text"]) and it["length"] >= 100][:windows]
    batch = _collate(items)
    x0, mask = _batch_to_model(batch, model, model.config.dims, "cpu")
    enc = model.text_encoder()
    cap, mir = enc.encode(batch["text"]), enc.encode([mirror_caption(c) for c in batch["text"]])
    none = torch.zeros(len(items), dtype=torch.bool)
    m = mask.float()[:, None]
    g = torch.Generator().manual_seed(0)
    print(f"\n5. trajectory model, x0 error at high noise, {len(items)} test windows of {root} naming a side")
    for t0 in (700, 900, 999):
        err = {"cap": 0.0, "mir": 0.0, "none": 0.0}
        for _ in range(draws):
            t = torch.full((len(items),), t0, dtype=torch.long)
            x_t = model.schedule.q_sample(x0, t, torch.randn(x0.shape, generator=g))
            for k, e, keep in (("cap", cap, None), ("mir", mir, None), ("none", cap, none)):
                x0_hat = model.output_to_x0(x_t, model.net(x_t, t, e, keep), t)
                err[k] = err[k] + ((x0_hat - x0) ** 2 * m).sum((1, 2)) / m.sum((1, 2))
        beats = float((err["cap"] < err["mir"]).float().mean())
        worth = float((err["mir"] - err["cap"]).mean() / (err["none"] - err["cap"]).mean().clamp(min=1e-9))
        print(f"  t = {t0}: the caption beats its mirror in {beats:.0%}; (mirror - caption) / (no text - caption) {worth:.2f}")


if __name__ == "__main__":
    sys.exit(main())
