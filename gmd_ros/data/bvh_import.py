"""Import mocap (BVH, or CMU's original ASF/AMC) onto the 22-joint HumanML3D skeleton.

A source skeleton is mapped *by joint names*: each of the 22 target joints is a source joint, or a
blend ``("lerp", a, b, w)`` of two source joints where the source has no joint at that place
(e.g. CMU has no third spine joint).  :data:`CMU_BVH` (CMU Motionbuilder-friendly BVH names) is
the first mapping, :data:`CMU_ASF` the same for the original ASF/AMC release; others can be passed
as a dict.  Joint positions are computed by forward kinematics, scaled to metres, resampled to
20 fps, canonicalised and written in the HumanML3D layout.

CLI::

    python -m gmd_ros.data.bvh_import clip1.bvh clip2.amc ... --out data/real_cmu --split real \\
        [--asf subject.asf] [--text "a person walks"] [--captions captions.csv]
"""
from __future__ import annotations

import argparse
import csv
import os
import re
from dataclasses import dataclass
from typing import Optional

import numpy as np

FPS = 20
CMU_SCALE = 0.0254 / 0.45  # CMU units (ASF "length 0.45", inches) -> metres

# target joint (HumanML3D order) -> source joint name or ("lerp", a, b, w)
CMU_BVH = {
    0: "Hips", 1: "LeftUpLeg", 2: "RightUpLeg", 3: "Spine", 4: "LeftLeg", 5: "RightLeg",
    6: "Spine1", 7: "LeftFoot", 8: "RightFoot", 9: ("lerp", "Spine1", "Neck1", 0.45),
    10: "LeftToeBase", 11: "RightToeBase", 12: "Neck1", 13: ("lerp", "Spine1", "LeftArm", 0.45),
    14: ("lerp", "Spine1", "RightArm", 0.45), 15: "Head", 16: "LeftArm", 17: "RightArm",
    18: "LeftForeArm", 19: "RightForeArm", 20: "LeftHand", 21: "RightHand",
}
# ASF bones are named by their *end* point: "lfemur" ends at the knee.
CMU_ASF = {
    0: "root", 1: "lhipjoint", 2: "rhipjoint", 3: "lowerback", 4: "lfemur", 5: "rfemur",
    6: "upperback", 7: "ltibia", 8: "rtibia", 9: "thorax", 10: "lfoot", 11: "rfoot",
    12: "lowerneck", 13: ("lerp", "thorax", "lclavicle", 0.5), 14: ("lerp", "thorax", "rclavicle", 0.5),
    15: "upperneck", 16: "lclavicle", 17: "rclavicle", 18: "lhumerus", 19: "rhumerus",
    20: "lradius", 21: "rradius",
}
MAPPINGS = {"cmu": CMU_BVH, "cmu_asf": CMU_ASF}


# ------------------------------------------------------------------------------------ rotations
def _axis_rot(axis: str, ang: np.ndarray) -> np.ndarray:
    """(N,) degrees -> (N,3,3) rotation about x, y or z."""
    a = np.deg2rad(np.asarray(ang, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    if axis == "x":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    elif axis == "z":
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    else:
        raise ValueError(f"unknown rotation axis {axis!r}")
    return np.moveaxis(np.array(m), [0, 1], [-2, -1])


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """(N, k) degrees with channel order like "zyx" (as listed in a BVH) -> (N,3,3) = R1 R2 R3."""
    angles = np.atleast_2d(angles)
    R = np.tile(np.eye(3), (angles.shape[0], 1, 1))
    for i, ax in enumerate(order):
        R = R @ _axis_rot(ax, angles[:, i])
    return R


# ------------------------------------------------------------------------------------------ BVH
@dataclass
class Skeleton:
    names: list
    parents: list
    offsets: np.ndarray  # (J,3)
    channels: list  # per joint: list of channel names
    end_sites: dict  # joint index -> offset of its end site


@dataclass
class Clip:
    """Joint positions of all source joints (F, J, 3) in source units, with names and rate."""
    names: list
    positions: np.ndarray
    fps: float


def parse_bvh(path: str):
    """-> (Skeleton, motion (F, C) float array, frame_time seconds)."""
    with open(path) as fh:
        text = fh.read()
    head, sep, motion = text.partition("MOTION")
    if not sep:
        raise ValueError(f"{path}: no MOTION section (not a BVH file?)")
    tok = head.split()
    names, parents, offsets, channels, ends = [], [], [], [], {}
    stack, i, pending, in_end = [], 0, None, False
    while i < len(tok):
        t = tok[i]
        if t in ("ROOT", "JOINT"):
            pending = tok[i + 1]
            i += 2
        elif t == "End":
            in_end = True
            i += 2
        elif t == "{":
            if in_end:
                stack.append(-2)
            else:
                names.append(pending)
                parents.append(stack[-1] if stack else -1)
                offsets.append([0.0, 0.0, 0.0])
                channels.append([])
                stack.append(len(names) - 1)
            i += 1
        elif t == "}":
            top = stack.pop()
            if top == -2:
                in_end = False
            i += 1
        elif t == "OFFSET":
            v = [float(x) for x in tok[i + 1:i + 4]]
            if in_end:
                ends[stack[-2] if stack[-1] == -2 else stack[-1]] = np.array(v)
            else:
                offsets[stack[-1]] = v
            i += 4
        elif t == "CHANNELS":
            n = int(tok[i + 1])
            channels[stack[-1]] = tok[i + 2:i + 2 + n]
            i += 2 + n
        else:
            i += 1
    if not names:
        raise ValueError(f"{path}: no joints in the HIERARCHY")
    lines = motion.strip().splitlines()
    nf = int(re.search(r"Frames:\s*(\d+)", lines[0]).group(1))
    ft = float(re.search(r"Frame Time:\s*([0-9.eE+-]+)", lines[1]).group(1))
    data = np.array([[float(x) for x in ln.split()] for ln in lines[2:2 + nf] if ln.strip()])
    n_ch = sum(len(c) for c in channels)
    if data.ndim != 2 or data.shape[1] != n_ch:
        raise ValueError(f"{path}: frames have {data.shape[-1]} values, the hierarchy has {n_ch} channels")
    return Skeleton(names, parents, np.array(offsets), channels, ends), data, ft


def bvh_positions(skel: Skeleton, data: np.ndarray) -> np.ndarray:
    """Forward kinematics of every joint: (F, J, 3) in the file's units."""
    F, J = data.shape[0], len(skel.names)
    pos = np.zeros((F, J, 3))
    rot = np.zeros((F, J, 3, 3))
    col = 0
    for j in range(J):
        ch = skel.channels[j]
        vals = data[:, col:col + len(ch)]
        col += len(ch)
        trans = np.tile(skel.offsets[j], (F, 1))
        rchan = [(k, c[0].lower()) for k, c in enumerate(ch) if c.lower().endswith("rotation")]
        pchan = {c[0].lower(): k for k, c in enumerate(ch) if c.lower().endswith("position")}
        if pchan:
            trans = np.stack([vals[:, pchan.get(a, 0)] if a in pchan else trans[:, n]
                              for n, a in enumerate("xyz")], -1)
        local = euler_to_matrix(vals[:, [k for k, _ in rchan]], "".join(a for _, a in rchan)) if rchan \
            else np.tile(np.eye(3), (F, 1, 1))
        p = skel.parents[j]
        if p < 0:
            pos[:, j] = trans
            rot[:, j] = local
        else:
            pos[:, j] = pos[:, p] + np.einsum("fij,fj->fi", rot[:, p], trans)
            rot[:, j] = rot[:, p] @ local
    return pos


def load_bvh(path: str) -> Clip:
    skel, data, ft = parse_bvh(path)
    fps = 1.0 / ft
    if abs(fps - round(fps)) < 0.01:  # "Frame Time: .0083333" is 120 fps
        fps = float(round(fps))
    return Clip(list(skel.names), bvh_positions(skel, data), fps)


# -------------------------------------------------------------------------------------- ASF/AMC
def parse_asf(path: str) -> dict:
    """-> {"bones": {name: {direction, length, axis (deg, order), dof}}, "hierarchy": {parent: [children]},
    "root_order", "root_axis"}"""
    with open(path) as fh:
        lines = [ln.strip() for ln in fh if ln.strip() and not ln.strip().startswith("#")]
    bones, hier = {}, {}
    root_order, root_axis = ["tx", "ty", "tz", "rx", "ry", "rz"], "xyz"
    section, cur = None, None
    for ln in lines:
        if ln.startswith(":"):
            section = ln.split()[0][1:]
            continue
        parts = ln.split()
        if section == "root":
            if parts[0] == "order":
                root_order = [p.lower() for p in parts[1:]]
            elif parts[0] == "axis":
                root_axis = parts[1].lower()
        elif section == "bonedata":
            if parts[0] == "begin":
                cur = {"dof": []}
            elif parts[0] == "end":
                bones[cur["name"]] = cur
                cur = None
            elif cur is not None:
                k = parts[0]
                if k == "name":
                    cur["name"] = parts[1]
                elif k == "direction":
                    cur["direction"] = np.array([float(x) for x in parts[1:4]])
                elif k == "length":
                    cur["length"] = float(parts[1])
                elif k == "axis":
                    cur["axis"] = (np.array([float(x) for x in parts[1:4]]), parts[4].lower())
                elif k == "dof":
                    cur["dof"] = [p.lower() for p in parts[1:]]
        elif section == "hierarchy":
            if parts[0] in ("begin", "end"):
                continue
            hier.setdefault(parts[0], []).extend(parts[1:])
    return {"bones": bones, "hierarchy": hier, "root_order": root_order, "root_axis": root_axis}


def parse_amc(path: str) -> list:
    frames, cur = [], None
    with open(path) as fh:
        for ln in fh:
            ln = ln.strip()
            if not ln or ln.startswith("#") or ln.startswith(":"):
                continue
            if ln.isdigit():
                cur = {}
                frames.append(cur)
                continue
            if cur is None:
                continue
            parts = ln.split()
            cur[parts[0]] = np.array([float(x) for x in parts[1:]])
    if not frames:
        raise ValueError(f"{path}: no frames")
    return frames


def _axis_matrix(angles, order):
    # ASF "axis ax ay az XYZ": rotations applied x first -> matrix Rz Ry Rx for order "xyz"
    R = np.eye(3)
    for a, ax in zip(angles, order):
        R = _axis_rot(ax, np.array([a]))[0] @ R
    return R


def amc_positions(asf: dict, frames: list) -> Clip:
    """Forward kinematics of an ASF skeleton for AMC frames: positions of the root and every bone end."""
    bones, hier = asf["bones"], asf["hierarchy"]
    order = ["root"]
    i = 0
    while i < len(order):
        order.extend(hier.get(order[i], []))
        i += 1
    parent = {c: p for p, cs in hier.items() for c in cs}
    F = len(frames)
    idx = {n: k for k, n in enumerate(order)}
    pos = np.zeros((F, len(order), 3))
    glob = np.zeros((F, len(order), 3, 3))
    ro = asf["root_order"]
    rv = np.array([fr["root"] for fr in frames])
    t = np.stack([rv[:, ro.index(a)] for a in ("tx", "ty", "tz")], -1)
    rot_ch = [a for a in ro if a.startswith("r")]
    ang = np.stack([rv[:, ro.index(a)] for a in rot_ch], -1)
    # L = R_last ... R_first for channels applied in the listed order
    L = np.tile(np.eye(3), (F, 1, 1))
    for k, a in enumerate(rot_ch):
        L = _axis_rot(a[1], ang[:, k]) @ L
    pos[:, 0] = t
    glob[:, 0] = L
    for n in order[1:]:
        b = bones[n]
        C = _axis_matrix(*b["axis"])
        Lb = np.tile(np.eye(3), (F, 1, 1))
        if b["dof"]:
            vals = np.array([fr.get(n, np.zeros(len(b["dof"]))) for fr in frames])
            for k, d in enumerate(b["dof"]):
                if d.startswith("r"):
                    Lb = _axis_rot(d[1], vals[:, k]) @ Lb
        p = idx[parent[n]]
        G = glob[:, p] @ C @ Lb @ C.T
        glob[:, idx[n]] = G
        pos[:, idx[n]] = pos[:, p] + np.einsum("fij,j->fi", G, b["direction"] * b["length"])
    return Clip(order, pos, 120.0)


def load_amc(amc_path: str, asf_path: Optional[str] = None) -> Clip:
    if asf_path is None:
        d = os.path.dirname(amc_path)
        subj = os.path.basename(amc_path).split("_")[0]
        asf_path = os.path.join(d, subj + ".asf")
    return amc_positions(parse_asf(asf_path), parse_amc(amc_path))


def load_clip(path: str, asf: Optional[str] = None) -> Clip:
    if path.lower().endswith(".bvh"):
        return load_bvh(path)
    if path.lower().endswith(".amc"):
        return load_amc(path, asf)
    raise ValueError(f"{path}: unsupported mocap file (expected .bvh or .amc)")


# ---------------------------------------------------------------------------------- retarget
def map_joints(clip: Clip, mapping: Optional[dict] = None) -> np.ndarray:
    """(F, 22, 3) target joints from the source joints by name (missing names raise ValueError)."""
    if mapping is None:
        mapping = CMU_BVH if "Hips" in clip.names else CMU_ASF
    idx = {n: k for k, n in enumerate(clip.names)}

    def get(n):
        if n not in idx:
            raise ValueError(f"source skeleton has no joint {n!r} (has {clip.names})")
        return clip.positions[:, idx[n]]

    out = np.zeros((clip.positions.shape[0], 22, 3))
    for j in range(22):
        m = mapping[j]
        if isinstance(m, tuple):
            _, a, b, w = m
            out[:, j] = (1 - w) * get(a) + w * get(b)
        else:
            out[:, j] = get(m)
    return out


def resample(x: np.ndarray, fps_in: float, fps_out: float = FPS) -> np.ndarray:
    """Linear resampling along axis 0."""
    F = x.shape[0]
    t_in = np.arange(F) / fps_in
    n_out = int(np.floor(t_in[-1] * fps_out + 1e-9)) + 1
    t_out = np.arange(n_out) / fps_out
    flat = x.reshape(F, -1)
    res = np.stack([np.interp(t_out, t_in, flat[:, k]) for k in range(flat.shape[1])], -1)
    return res.reshape((n_out,) + x.shape[1:])


def import_clip(path: str, mapping: Optional[dict] = None, scale: float = CMU_SCALE, asf: Optional[str] = None,
                fps: int = FPS) -> np.ndarray:
    """A mocap file -> canonical HumanML3D joints (T, 22, 3) float32 at ``fps``."""
    from gmd_ros.motion import representation as rep
    clip = load_clip(path, asf)
    j = map_joints(clip, mapping) * scale
    j = resample(j, clip.fps, fps)
    return np.asarray(rep.canonicalize_joints(j.astype(np.float32)), dtype=np.float32)


def write_humanml3d(out: str, items, split: str = "real", stats: bool = True) -> list:
    """items: iterable of (name, joints (T,22,3), [captions]).  Writes new_joints, new_joint_vecs,
    texts, ``<split>.txt`` (and Mean/Std/variant.txt if absent).  Returns the names written."""
    from gmd_ros.data import captions as cap
    from gmd_ros.motion import representation as rep
    for d in ("new_joints", "new_joint_vecs", "texts"):
        os.makedirs(os.path.join(out, d), exist_ok=True)
    names, feats = [], []
    for name, joints, texts in items:
        f = np.asarray(rep.joints_to_features(joints, absolute=True), dtype=np.float32)
        np.save(os.path.join(out, "new_joints", name + ".npy"), np.asarray(joints, np.float32))
        np.save(os.path.join(out, "new_joint_vecs", name + ".npy"), f)
        with open(os.path.join(out, "texts", name + ".txt"), "w") as fh:
            for t in texts:
                fh.write(cap.humanml3d_line(t) + "\n")
        names.append(name)
        feats.append(f)
    with open(os.path.join(out, f"{split}.txt"), "w") as fh:
        fh.write("\n".join(names) + "\n")
    if not os.path.isfile(os.path.join(out, "variant.txt")):
        with open(os.path.join(out, "variant.txt"), "w") as fh:
            fh.write("absolute\n")
    if stats and not os.path.isfile(os.path.join(out, "Mean.npy")) and feats:
        mean, std = rep.compute_mean_std(feats)
        np.save(os.path.join(out, "Mean.npy"), mean)
        np.save(os.path.join(out, "Std.npy"), std)
    return names


def main(argv=None):
    ap = argparse.ArgumentParser(description="Import BVH / ASF-AMC mocap into the HumanML3D layout.")
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--split", default="real")
    ap.add_argument("--asf", default=None, help="ASF skeleton for .amc inputs (default: <subject>.asf beside it)")
    ap.add_argument("--scale", type=float, default=CMU_SCALE, help="source units -> metres")
    ap.add_argument("--mapping", default=None, choices=sorted(MAPPINGS), help="joint-name mapping (default: by names)")
    ap.add_argument("--text", default="a person walks", help="caption for clips without one in --captions")
    ap.add_argument("--captions", default=None, help="CSV with columns name,caption (several rows per name allowed)")
    a = ap.parse_args(argv)
    caps = {}
    if a.captions:
        with open(a.captions) as fh:
            for row in csv.DictReader(fh):
                caps.setdefault(row["name"], []).append(row["caption"])
    mapping = MAPPINGS[a.mapping] if a.mapping else None
    items = []
    for p in a.inputs:
        name = os.path.splitext(os.path.basename(p))[0]
        j = import_clip(p, mapping, a.scale, a.asf)
        items.append((name, j, caps.get(name, [a.text])))
        print(f"{name}: {len(j)} frames at {FPS} fps")
    write_humanml3d(a.out, items, a.split)
    print(f"wrote {len(items)} clips to {a.out} (split {a.split!r})")


if __name__ == "__main__":
    main()
