"""BVH importer: CMU joint names onto the 22 joints, units, resampling, layout."""
import os

import numpy as np

from gmd_ros.data import bvh_import as bi
from gmd_ros.data.humanml3d import HumanML3DDataset

# a small CMU-named skeleton (Motionbuilder-friendly BVH names), offsets in CMU units
TREE = [  # name, parent, offset
    ("Hips", None, (0, 0, 0)),
    ("LHipJoint", "Hips", (0, 0, 0)), ("LeftUpLeg", "LHipJoint", (1.6, -1.8, 0.7)),
    ("LeftLeg", "LeftUpLeg", (2.4, -6.6, 0)), ("LeftFoot", "LeftLeg", (2.7, -7.3, 0)),
    ("LeftToeBase", "LeftFoot", (0.2, -0.6, 2.1)),
    ("RHipJoint", "Hips", (0, 0, 0)), ("RightUpLeg", "RHipJoint", (-1.5, -1.8, 0.7)),
    ("RightLeg", "RightUpLeg", (-2.4, -6.7, 0)), ("RightFoot", "RightLeg", (-2.6, -7.2, 0)),
    ("RightToeBase", "RightFoot", (-0.3, -0.7, 2.2)),
    ("LowerBack", "Hips", (0, 0, 0)), ("Spine", "LowerBack", (0, 2.1, -0.25)),
    ("Spine1", "Spine", (0.05, 2.1, 0)), ("Neck", "Spine1", (0, 0, 0)), ("Neck1", "Neck", (-0.1, 1.6, 0.24)),
    ("Head", "Neck1", (0.1, 1.7, -0.2)),
    ("LeftShoulder", "Spine1", (0, 0, 0)), ("LeftArm", "LeftShoulder", (3.3, 0.8, -0.7)),
    ("LeftForeArm", "LeftArm", (5.2, 0, 0)), ("LeftHand", "LeftForeArm", (3.8, 0, 0)),
    ("RightShoulder", "Spine1", (0, 0, 0)), ("RightArm", "RightShoulder", (-3.1, 1.1, -0.4)),
    ("RightForeArm", "RightArm", (-5.3, 0, 0)), ("RightHand", "RightForeArm", (-3.8, 0, 0)),
]


def _write_bvh(path, frames=121, fps=120.0, speed=1.0, knee=30.0):
    kids = {}
    for n, p, _ in TREE:
        kids.setdefault(p, []).append(n)
    off = {n: o for n, _, o in TREE}
    lines = ["HIERARCHY"]

    def emit(n, depth):
        t = "\t" * depth
        lines.append(f"{t}{'ROOT' if depth == 0 else 'JOINT'} {n}")
        lines.append(t + "{")
        lines.append(t + "\tOFFSET %.5f %.5f %.5f" % off[n])
        if depth == 0:
            lines.append(t + "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
        else:
            lines.append(t + "\tCHANNELS 3 Zrotation Yrotation Xrotation")
        for c in kids.get(n, []):
            emit(c, depth + 1)
        if n not in kids:
            lines.extend([t + "\tEnd Site", t + "\t{", t + "\t\tOFFSET 0 0 1", t + "\t}"])
        lines.append(t + "}")

    emit("Hips", 0)
    order = []

    def walk(n):
        order.append(n)
        for c in kids.get(n, []):
            walk(c)

    walk("Hips")
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1.0 / fps:.7f}"]
    for f in range(frames):
        z = speed * f / fps / bi.CMU_SCALE
        vals = []
        for n in order:
            if n == "Hips":
                vals += [0.0, 17.0, z, 0.0, 0.0, 0.0]
            elif n == "LeftLeg":
                vals += [0.0, 0.0, knee * np.sin(2 * np.pi * f / fps)]
            else:
                vals += [0.0, 0.0, 0.0]
        lines.append(" ".join(f"{v:.4f}" for v in vals))
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


def test_parse_and_map(tmp_path):
    p = str(tmp_path / "walk.bvh")
    _write_bvh(p)
    clip = bi.load_bvh(p)
    assert clip.fps == 120.0 and clip.positions.shape == (121, len(TREE), 3)
    j = bi.import_clip(p)
    assert j.shape == (21, 22, 3)  # 1 s at 20 fps, both ends included
    speed = np.linalg.norm(np.diff(j[:, 0, [0, 2]], axis=0), axis=-1) * 20
    assert np.allclose(speed, 1.0, atol=1e-3)  # CMU units scaled to metres, 120 -> 20 fps
    assert j[0, 1, 0] > 0 > j[0, 2, 0]  # left hip on +x (the person's left), facing +z
    assert abs(j[..., 1].min()) < 1e-6
    # rigid source bones stay rigid: thigh and shin lengths constant
    for a, b in ((1, 4), (4, 7), (16, 18)):
        d = np.linalg.norm(j[:, a] - j[:, b], axis=-1)
        assert d.std() < 1e-4
    # the knee rotation moves the left ankle but not the right one
    assert np.ptp(j[:, 7, 1]) > 0.02 and np.ptp(j[:, 8, 1]) < 1e-4


def test_missing_joint_is_named(tmp_path):
    p = str(tmp_path / "walk.bvh")
    _write_bvh(p, frames=13)
    m = dict(bi.CMU_BVH)
    m[15] = "Skull"
    try:
        bi.import_clip(p, mapping=m)
    except ValueError as e:
        assert "Skull" in str(e)
    else:
        raise AssertionError("expected a ValueError")


def test_cli_writes_readable_layout(tmp_path):
    p = str(tmp_path / "a.bvh")
    _write_bvh(p, frames=600)  # 5 s
    out = str(tmp_path / "out")
    bi.main([p, "--out", out, "--split", "real", "--text", "a person walks forward"])
    assert open(os.path.join(out, "real.txt")).read().split() == ["a"]
    ds = HumanML3DDataset(out, "real", window=64, min_len=20)
    it = ds[0]
    assert it["text"] == "a person walks forward" and it["length"] == 64
