"""Versions of a large array that share their unchanged memory (gmd_ros.cow)."""
import numpy as np
import pytest

from gmd_ros import cow
from gmd_ros.cow import Versioned


@pytest.mark.parametrize("rebase", [0.0, 0.05, 1.0])
def test_every_version_keeps_its_own_values(monkeypatch, rebase):
    monkeypatch.setattr(cow, "MIN_BYTES", 0)
    monkeypatch.setattr(cow, "REBASE_SHARE", rebase)
    rng = np.random.default_rng(0)
    first = rng.normal(size=(300, 500, 2)).astype(np.float32)
    versions, expected = [Versioned.of(first)], [first.copy()]
    assert versions[0].shared and not np.shares_memory(versions[0].array, first)
    for _ in range(30):
        r0, c0 = rng.integers(0, 290), rng.integers(0, 490)
        w = (r0, r0 + rng.integers(0, 40), c0, c0 + rng.integers(1, 60))
        v = versions[rng.integers(len(versions))]  # from any older version, not only the newest
        new = v.derive(w)
        assert np.array_equal(new.array, v.array)
        new.array[w[0]:w[1], w[2]:w[3]] = rng.normal(size=new.array[w[0]:w[1], w[2]:w[3]].shape)
        versions.append(new)
        expected.append(new.array.copy())
    for v, e in zip(versions, expected):
        assert np.array_equal(v.array, e)


def test_small_arrays_are_copied(monkeypatch):
    a = np.arange(12.0).reshape(3, 4)
    v = Versioned.of(a)
    assert not v.shared and v.array is a
    new = v.derive((0, 1, 0, 2))
    new.array[0, :2] = -1.0
    assert a[0, 0] == 0.0 and not new.shared
