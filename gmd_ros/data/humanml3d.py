"""A Dataset over the HumanML3D folder layout (the real data set or ``gmd_ros.data.synth`` output).

Layout read (as HumanML3D)::

    root/new_joint_vecs/<name>.npy   (T, 263) features
    root/texts/<name>.txt            lines "caption#tokens#start#end" (start = end = 0: whole clip)
    root/Mean.npy, root/Std.npy      (263,) normalisation of the stored variant
    root/<split>.txt                 names, one per line
    root/variant.txt                 optional: "absolute" or "relative" (absent: relative, as the
                                     real HumanML3D release)
    root/text_embeddings/<enc>.npz   written by :meth:`HumanML3DDataset.caption_embeddings`: every
                                     caption's text embedding (arrays ``captions``, ``emb``)

The items are random windows of ``window`` frames (zero-padded past the end with ``mask`` False),
normalised with the stored mean/std (recomputed over the training split when the stored variant is
converted: real HumanML3D stores relative features, GMD trains on absolute-root ones), and
optionally passed through an emphasis projection (``projection.project(x)``, row vectors).
"""
from __future__ import annotations

import os
import re
from typing import Optional

import numpy as np

from gmd_ros.data.captions import parse_humanml3d_line

FPS = 20
FEATURE_DIM = 263


def read_split(root: str, split: str) -> list[str]:
    path = os.path.join(root, f"{split}.txt")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no split file {path!r} (expected train.txt / val.txt / test.txt)")
    with open(path) as fh:
        return [ln.strip() for ln in fh if ln.strip()]


def read_texts(path: str) -> list[tuple[str, float, float]]:
    """[(caption, start_s, end_s)] of a HumanML3D text file (empty captions skipped)."""
    out = []
    with open(path, encoding="utf-8") as fh:
        for ln in fh:
            if not ln.strip():
                continue
            cap, s, e = parse_humanml3d_line(ln)
            if cap:
                out.append((cap, s, e))
    return out


def stored_variant(root: str) -> str:
    p = os.path.join(root, "variant.txt")
    if os.path.isfile(p):
        v = open(p).read().strip().lower()
        if v in ("absolute", "relative"):
            return v
        raise ValueError(f"{p}: variant must be 'absolute' or 'relative', got {v!r}")
    return "relative"


class HumanML3DDataset:
    """``ds[i] -> {"motion": (window, 263) float32, "mask": (window,) bool, "length": int,
    "text": str, "name": str}``.  Works as a ``torch.utils.data.Dataset`` (has ``__len__`` and
    ``__getitem__``; numpy items collate to tensors)."""

    def __init__(self, root: str, split: str = "train", window: int = 128, min_len: int = 40,
                 absolute: bool = True, projection=None, seed: int = 0, preload: bool = False,
                 max_items: Optional[int] = None):
        if window < 1 or min_len < 1:
            raise ValueError(f"window and min_len must be positive, got {window}, {min_len}")
        self.root = root
        self.split = split
        self.window = int(window)
        self.min_len = int(min_len)
        self.absolute = bool(absolute)
        self.projection = projection
        self.seed = int(seed)
        self.epoch = 0
        self.variant = stored_variant(root)
        self._convert = (self.variant == "absolute") != self.absolute
        names = read_split(root, split)
        if max_items is not None:
            names = names[: int(max_items)]
        self.names, self.lengths, self.texts = [], [], []
        vec_dir = os.path.join(root, "new_joint_vecs")
        txt_dir = os.path.join(root, "texts")
        skipped = 0
        for n in names:
            fp = os.path.join(vec_dir, n + ".npy")
            tp = os.path.join(txt_dir, n + ".txt")
            if not (os.path.isfile(fp) and os.path.isfile(tp)):
                skipped += 1
                continue
            arr = np.load(fp, mmap_mode="r")
            if arr.ndim != 2 or arr.shape[1] != FEATURE_DIM:
                raise ValueError(f"{fp}: expected (T, {FEATURE_DIM}) features, got {arr.shape}")
            texts = read_texts(tp)
            T = int(arr.shape[0])
            if T < self.min_len or not texts:
                skipped += 1
                continue
            self.names.append(n)
            self.lengths.append(T)
            self.texts.append(texts)
        self.skipped = skipped
        if not self.names:
            raise ValueError(f"{root!r} split {split!r}: no motions with >= {min_len} frames and a caption")
        self._cache = {}
        if preload:
            for i in range(len(self.names)):
                self._cache[i] = self._load(i)
        self.mean, self.std = self._stats()
        self._draws = np.zeros(len(self.names), dtype=np.int64)

    # ------------------------------------------------------------------ loading
    def _load(self, i: int) -> np.ndarray:
        if i in self._cache:
            return self._cache[i]
        f = np.load(os.path.join(self.root, "new_joint_vecs", self.names[i] + ".npy")).astype(np.float32)
        if not np.all(np.isfinite(f)):
            raise ValueError(f"{self.names[i]}: features contain NaN or inf")
        if self._convert:
            from gmd_ros.motion import representation as rep
            f = np.asarray(rep.relative_to_absolute(f) if self.absolute else rep.absolute_to_relative(f),
                           dtype=np.float32)
        return f

    def _stats(self):
        if not self._convert:
            mean = np.load(os.path.join(self.root, "Mean.npy")).astype(np.float32)
            std = np.load(os.path.join(self.root, "Std.npy")).astype(np.float32)
        else:  # the stored statistics describe the other variant: recompute over train
            from gmd_ros.motion import representation as rep
            if self.split != "train":
                tr = HumanML3DDataset(self.root, "train", self.window, 1, self.absolute, None, self.seed)
                return tr.mean, tr.std
            feats = [self._load(i) for i in range(len(self.names))]
            mean, std = rep.compute_mean_std(feats)
        if mean.shape != (FEATURE_DIM,) or std.shape != (FEATURE_DIM,):
            raise ValueError(f"Mean/Std must have shape ({FEATURE_DIM},), got {mean.shape}, {std.shape}")
        if np.any(std <= 0) or not np.all(np.isfinite(std)):
            raise ValueError("Std.npy has non-positive or non-finite entries")
        return mean, std

    def captions(self) -> list[str]:
        """Every distinct caption of the items, in first-seen order."""
        return list(dict.fromkeys(c for texts in self.texts for c, _, _ in texts))

    def caption_embeddings(self, encoder, encoder_name: str, chunk: int = 512) -> dict:
        """``{caption: (D,) float32}`` for :meth:`captions`, encoded once with ``encoder``
        (``.encode(list) -> (N, D)``) and kept in ``root/text_embeddings/<encoder_name>.npz``; a
        later call (another run, another split) encodes only captions the file lacks."""
        path = os.path.join(self.root, "text_embeddings", re.sub(r"[^A-Za-z0-9_.-]", "_", encoder_name) + ".npz")
        table: dict = {}
        if os.path.isfile(path):
            with np.load(path, allow_pickle=False) as z:
                table = dict(zip(z["captions"].tolist(), z["emb"].astype(np.float32)))
        missing = [c for c in self.captions() if c not in table]
        for i in range(0, len(missing), chunk):
            part = missing[i:i + chunk]
            emb = encoder.encode(part)
            emb = emb.detach().cpu().numpy() if hasattr(emb, "detach") else np.asarray(emb)
            table.update(zip(part, emb.astype(np.float32)))
        if missing:
            os.makedirs(os.path.dirname(path), exist_ok=True)
            caps = list(table)
            tmp = f"{path[:-4]}.{os.getpid()}.tmp.npz"  # one per process: DDP ranks write the same table
            np.savez(tmp, captions=np.array(caps, dtype=str), emb=np.stack([table[c] for c in caps]))
            os.replace(tmp, path)
        return table

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.names)

    def normalize(self, f: np.ndarray) -> np.ndarray:
        return (f - self.mean) / self.std

    def _project(self, x: np.ndarray) -> np.ndarray:
        if self.projection is None:
            return x
        try:
            import torch
            y = self.projection.project(torch.from_numpy(x))
            if isinstance(y, torch.Tensor):
                return y.detach().cpu().numpy().astype(np.float32)
            return np.asarray(y, dtype=np.float32)
        except (TypeError, AttributeError):
            return np.asarray(self.projection.project(x), dtype=np.float32)

    def __getitem__(self, i: int) -> dict:
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(i)
        rng = np.random.default_rng([self.seed, self.epoch, i, int(self._draws[i])])
        self._draws[i] += 1
        f = self._load(i)
        T = f.shape[0]
        cap, s, e = self.texts[i][int(rng.integers(len(self.texts[i])))]
        lo, hi = 0, T
        if e > s > 0 or (s == 0 and e > 0):  # a caption of a sub-clip
            lo = min(int(round(s * FPS)), T - 1)
            hi = max(lo + 1, min(int(round(e * FPS)), T))
            if hi - lo < self.min_len:
                lo, hi = 0, T
        n = hi - lo
        first = lo + int(rng.integers(0, n - self.window + 1)) if n > self.window else lo
        seg = f[first:first + min(n, self.window)]
        if self.absolute and first > 0:  # a window from inside a motion starts where a plan starts
            from gmd_ros.motion.representation import start_at_origin
            seg = start_at_origin(seg)
        length = seg.shape[0]
        x = self.normalize(seg).astype(np.float32)
        x = self._project(x)
        out = np.zeros((self.window, FEATURE_DIM), dtype=np.float32)
        out[:length] = x
        mask = np.zeros(self.window, dtype=bool)
        mask[:length] = True
        return {"motion": out, "mask": mask, "length": int(length), "text": cap, "name": self.names[i]}
