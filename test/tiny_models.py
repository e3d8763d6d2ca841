"""Tiny models and tiny data for the tests.

The tiny test models live in :mod:`gmd_ros.models.tiny`; this name keeps the tests' imports short.
:func:`record_stage2` records what a planner's stage 2 hands its motion model.

``write_tiny_hml3d(root)`` writes new_joint_vecs/*.npy (T,263), texts/*.txt
("caption#tokens#0.0#0.0" lines), Mean.npy, Std.npy and train.txt.  ``TinyHumanML3D`` reads
that layout with the constructor and item contract of ``gmd_ros.data.humanml3d.HumanML3DDataset``
(docs/ARCHITECTURE.md); ``dataset_class_spec()`` names the real one when it exists.
"""
from pathlib import Path

import numpy as np
import torch

from gmd_ros.models.tiny import (TEXT_DIM, TEXT_ENCODER, GaussianDenoiser, stats,  # noqa: F401
                                 tiny_motion_model, tiny_trajectory_model)

# Few sampling steps: a tiny-model plan in a fraction of a second.
FEW_STEPS = {"stage1.steps": 4, "stage2.steps": 3}


def fast(**changes):
    """PlannerSettings of FEW_STEPS with ``changes`` (dotted names, ``__`` for the dot)."""
    from gmd_ros.planner import PlannerSettings

    return PlannerSettings().updated({**FEW_STEPS, **{k.replace("__", "."): v for k, v in changes.items()}})


def record_stage2(planner, motion):
    """Hook ``planner``'s stage 2 and ``motion``'s network: returns ``(seen, paths)``, filled as the
    planner plans: the trajectory condition of every forward (None: none) and stage 1's
    :class:`~gmd_ros.planning.stages.Trajectory` of every stage-2 run."""
    seen, paths = [], []
    forward = motion.net.forward
    motion.net.forward = lambda x, t, e=None, m=None, traj_cond=None: (seen.append(traj_cond), forward(x, t, e, m, traj_cond))[1]
    run = planner.motion_stage.run
    planner.motion_stage.run = lambda problem, trajectory, *a, **k: (paths.append(trajectory), run(problem, trajectory, *a, **k))[1]
    return seen, paths


def perturb(m, s=0.1):
    """``m`` with ``s`` times standard normal noise (seed 0) added to every parameter (a zero-initialised
    network made to compute something)."""
    torch.manual_seed(0)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(s * torch.randn_like(p))
    return m


# ------------------------------------------------------------------ tiny HumanML3D-layout data
CAPTIONS = ["a person walks forward", "a person turns left in a circle",
            "someone jogs to the right", "a man waves while stepping back"]


def write_tiny_hml3d(root, n=4, frames=64, seed=0):
    root = Path(root)
    (root / "new_joint_vecs").mkdir(parents=True, exist_ok=True)
    (root / "texts").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    feats = []
    tt = np.linspace(0, 1, frames)[:, None]
    for i in range(n):
        freq = rng.uniform(0.5, 3.0, size=(1, 263))
        phase = rng.uniform(0, 2 * np.pi, size=(1, 263))
        amp = rng.uniform(0.5, 2.0, size=(1, 263))
        f = (amp * np.sin(2 * np.pi * freq * tt + phase) + rng.normal(size=(1, 263))).astype(np.float32)
        name = f"{i:06d}"
        np.save(root / "new_joint_vecs" / f"{name}.npy", f)
        (root / "texts" / f"{name}.txt").write_text(
            f"{CAPTIONS[i % len(CAPTIONS)]}#a/DET person/NOUN#0.0#0.0\n")
        feats.append(f)
    allf = np.concatenate(feats)
    np.save(root / "Mean.npy", allf.mean(0).astype(np.float32))
    np.save(root / "Std.npy", (allf.std(0) + 1e-3).astype(np.float32))
    (root / "variant.txt").write_text("absolute\n")  # features are already absolute-root
    (root / "train.txt").write_text("\n".join(f"{i:06d}" for i in range(n)) + "\n")
    return root


class TinyHumanML3D(torch.utils.data.Dataset):
    """Minimal reader of the layout above, same constructor/items as HumanML3DDataset."""

    def __init__(self, root, split="train", window=128, min_len=40, absolute=True, projection=None, seed=0):
        root = Path(root)
        self.mean = np.load(root / "Mean.npy")
        self.std = np.load(root / "Std.npy")
        names = [s.strip() for s in (root / f"{split}.txt").read_text().split() if s.strip()]
        self.items = []
        for n in names:
            m = (np.load(root / "new_joint_vecs" / f"{n}.npy") - self.mean) / self.std
            cap = (root / "texts" / f"{n}.txt").read_text().splitlines()[0].split("#")[0]
            self.items.append((n, m.astype(np.float32), cap))
        self.window, self.projection = window, projection

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        name, m, cap = self.items[i]
        L = min(len(m), self.window)
        out = np.zeros((self.window, 263), np.float32)
        out[:L] = m[:L]
        x = torch.from_numpy(out)
        if self.projection is not None:
            x = self.projection.project(x)
        mask = torch.zeros(self.window, dtype=torch.bool)
        mask[:L] = True
        return {"motion": x, "mask": mask, "length": L, "text": cap, "name": name}


def dataset_class_spec():
    """``module:Class`` of the dataset to use in configs (the real one once it exists)."""
    try:
        import gmd_ros.data.humanml3d as h  # noqa: F401
        if hasattr(h, "HumanML3DDataset"):
            return "gmd_ros.data.humanml3d:HumanML3DDataset"
    except ImportError:
        pass
    return "tiny_models:TinyHumanML3D"


def make_dataset(root, **kw):
    mod, _, cls = dataset_class_spec().partition(":")
    import importlib
    return getattr(importlib.import_module(mod), cls)(root, **kw)
