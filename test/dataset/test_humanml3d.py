"""The HumanML3D layout writer and the Dataset that reads it, with the caption embeddings it stores."""
import os

import numpy as np
import pytest
import torch
from tiny_models import write_tiny_hml3d

from gmd_ros.data import synth
from gmd_ros.data.humanml3d import HumanML3DDataset, read_split, read_texts
from gmd_ros.models.text import get_text_encoder

N = 24


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    synth.write_dataset(str(out), N, seed=4, workers=1, progress=False)
    return str(out)


def test_layout_is_complete(root):
    for f in ("Mean.npy", "Std.npy", "train.txt", "val.txt", "test.txt", "meta.csv", "variant.txt"):
        assert os.path.isfile(os.path.join(root, f)), f
    names = sum((read_split(root, s) for s in ("train", "val", "test")), [])
    assert sorted(names) == [f"{i:06d}" for i in range(N)]
    for n in names:
        f = np.load(os.path.join(root, "new_joint_vecs", n + ".npy"))
        j = np.load(os.path.join(root, "new_joints", n + ".npy"))
        assert f.shape == (len(j) - 1, 263) and j.shape[1:] == (22, 3)
        texts = read_texts(os.path.join(root, "texts", n + ".txt"))
        assert len(texts) == 3 and all(len(t[0].split()) >= 2 for t in texts)
    std = np.load(os.path.join(root, "Std.npy"))
    assert std.shape == (263,) and np.all(std > 0)


def test_same_seed_same_files(root, tmp_path):
    synth.write_dataset(str(tmp_path), 6, seed=4, workers=1, progress=False)
    for n in ("000000", "000005"):
        a = np.load(os.path.join(root, "new_joint_vecs", n + ".npy"))
        b = np.load(os.path.join(tmp_path, "new_joint_vecs", n + ".npy"))
        assert np.array_equal(a, b)
        assert open(os.path.join(root, "texts", n + ".txt")).read() == \
            open(os.path.join(tmp_path, "texts", n + ".txt")).read()


def test_features_reproduce_joints(root):
    from gmd_ros.motion import representation as rep
    f = np.load(os.path.join(root, "new_joint_vecs", "000003.npy"))
    j = np.load(os.path.join(root, "new_joints", "000003.npy"))
    assert np.abs(rep.features_to_joints(f) - j[:-1]).max() < 1e-4


def test_dataset_items(root):
    ds = HumanML3DDataset(root, "train", window=64, min_len=40, seed=0)
    assert len(ds) > 0
    lengths = []
    for i in range(len(ds)):
        it = ds[i]
        assert it["motion"].shape == (64, 263) and it["motion"].dtype == np.float32
        assert it["mask"].shape == (64,) and it["mask"].sum() == it["length"]
        assert np.all(it["motion"][it["length"]:] == 0)
        assert it["text"] and it["name"] in ds.names
        lengths.append(it["length"])
    assert max(lengths) == 64
    # normalised data is roughly standardised
    x = np.concatenate([ds[i]["motion"][: ds[i]["length"]] for i in range(len(ds))])
    assert abs(float(x[:, :4].mean())) < 1.0 and 0.3 < float(x[:, 4:67].std()) < 3.0
    # windows and captions are drawn at random but reproducibly
    a = [HumanML3DDataset(root, "train", window=48, seed=1)[0]["motion"] for _ in range(2)]
    assert np.array_equal(a[0], a[1])
    loader = torch.utils.data.DataLoader(ds, batch_size=4)
    b = next(iter(loader))
    assert b["motion"].shape == (4, 64, 263) and b["mask"].dtype == torch.bool


def test_a_window_from_inside_a_motion_starts_at_the_origin(root):
    """Absolute-root windows start where a plan starts (origin, facing +z), whatever frame they are
    cut at, and keep the motion: the same joints up to a turn and shift on the ground."""
    from gmd_ros.motion import representation as rep
    ds = HumanML3DDataset(root, "train", window=32, min_len=40, seed=0)
    for i in range(len(ds)):
        for _ in range(4):
            it = ds[i]
            x = it["motion"][: it["length"]] * ds.std + ds.mean
            assert np.abs(x[0, :3]).max() < 1e-4, (i, x[0, :3])  # heading r, root x, root z
    f = next(m for m in map(ds._load, range(len(ds))) if np.hypot(*m[20, 1:3]) > 0.3).astype(np.float64)
    seg = f[20:52]  # a cut that starts away from the origin in the stored motion
    moved = rep.start_at_origin(seg)
    assert np.abs(moved[0, :3]).max() < 1e-9 and np.allclose(moved[:, 3:], seg[:, 3:])
    ja, jb = rep.features_to_joints(seg), rep.features_to_joints(moved)
    pairwise = lambda j: np.linalg.norm(j[:, None] - j[:, :, None], axis=-1)  # noqa: E731
    assert np.allclose(pairwise(ja), pairwise(jb), atol=1e-6)            # the same poses, frame by frame
    assert np.allclose(ja[..., 1], jb[..., 1], atol=1e-6)                 # at the same heights
    steps = lambda j: np.linalg.norm(np.diff(j[:, 0], axis=0), axis=-1)  # noqa: E731
    assert np.allclose(steps(ja), steps(jb), atol=1e-6)                   # along the same path


def test_projection_applied(root):
    class P:
        def __init__(self):
            self.A = torch.eye(263) * 2.0

        def project(self, x):
            return x @ self.A

    ds0 = HumanML3DDataset(root, "train", window=64, seed=0)
    ds1 = HumanML3DDataset(root, "train", window=64, seed=0, projection=P())
    assert np.allclose(ds1[0]["motion"], 2.0 * ds0[0]["motion"])


def test_errors(root, tmp_path):
    with pytest.raises(FileNotFoundError):
        HumanML3DDataset(str(tmp_path), "train")
    with pytest.raises(ValueError):
        HumanML3DDataset(root, "train", min_len=10000)


def test_relative_folder_is_converted(root, tmp_path):
    """A folder without variant.txt is read as the real HumanML3D (relative root) and converted."""
    import shutil

    from gmd_ros.motion import representation as rep
    rel = tmp_path / "rel"
    for d in ("new_joint_vecs", "texts"):
        (rel / d).mkdir(parents=True)
    names = read_split(root, "train")[:6]
    for n in names:
        j = np.load(os.path.join(root, "new_joints", n + ".npy"))
        np.save(rel / "new_joint_vecs" / (n + ".npy"), rep.joints_to_features(j, absolute=False).astype(np.float32))
        shutil.copy(os.path.join(root, "texts", n + ".txt"), rel / "texts" / (n + ".txt"))
    (rel / "train.txt").write_text("\n".join(names) + "\n")
    np.save(rel / "Mean.npy", np.zeros(263, np.float32))
    np.save(rel / "Std.npy", np.ones(263, np.float32))
    ds = HumanML3DDataset(str(rel), "train", window=200, min_len=20)
    assert ds.variant == "relative"
    f_abs = np.load(os.path.join(root, "new_joint_vecs", names[0] + ".npy"))
    got = ds._load(0)
    assert np.abs(got[:, :4] - f_abs[:, :4]).max() < 1e-3  # heading, root x/z, y recovered


class CountingEncoder:
    def __init__(self):
        self.inner, self.seen = get_text_encoder("hashing-16"), []

    def encode(self, texts):
        self.seen.extend(texts)
        return self.inner.encode(texts)


def test_caption_embeddings_are_computed_once_and_stored(tmp_path):
    root = write_tiny_hml3d(tmp_path / "data", n=4, frames=48)
    ds = HumanML3DDataset(str(root), "train", window=32, min_len=16)
    enc = CountingEncoder()
    table = ds.caption_embeddings(enc, "hashing-16")
    assert sorted(table) == sorted(ds.captions()) and len(enc.seen) == len(ds.captions())
    assert (root / "text_embeddings" / "hashing-16.npz").is_file()
    again = CountingEncoder()
    table2 = ds.caption_embeddings(again, "hashing-16")
    assert again.seen == []
    for c in table:
        assert np.array_equal(table[c], table2[c])
        assert np.allclose(table[c], enc.inner.encode([c])[0].numpy())
