"""Versions of a large array that share their unchanged memory (copy-on-write).

A map update changes a few windows of a 16 M-cell field while a plan in progress goes on reading
the old one, so the new version cannot be written in place, and a whole copy of each large array
per update is most of an update's cost.  :class:`Versioned` makes the new version without it: on
Linux every version of an array is a *private* mapping (``MAP_PRIVATE``) of one immutable
in-memory file holding the array as it was when the file was written; a version's writes copy the
pages they touch into that version alone (the kernel's copy-on-write), so no version ever sees
another's values, and the pages nobody wrote are shared.

A version remembers the windows in which it differs from its file (its own writes and those it
took over from the version it was derived from); :meth:`Versioned.derive` maps the file again and
copies only those windows.  Once they cover more than :data:`REBASE_SHARE` of the pages, the next
version is written whole to a new file (one copy, then small ones again).  Arrays under
:data:`MIN_BYTES`, and systems without ``memfd_create``, get plain copies.

A window is ``(r0, r1, c0, c1)``, rows and columns of the first two axes.
"""
from __future__ import annotations

import mmap
import os
import weakref
from typing import Optional

import numpy as np

MIN_BYTES = 4 << 20  # smaller arrays are copied whole: that costs less than mapping them
REBASE_SHARE = 0.25  # a version whose windows span more than this share of the pages gets a file of its own
PAGE = mmap.PAGESIZE


class _File:
    """An in-memory file holding one array's bytes, never written after it is made."""

    def __init__(self, a: np.ndarray):
        fd = os.memfd_create("gmd_ros_array", os.MFD_CLOEXEC)
        try:
            data = memoryview(np.ascontiguousarray(a).reshape(-1)).cast("B")
            done = 0
            while done < len(data):  # os.write may write less than asked (at most 2 GiB a call)
                done += os.write(fd, data[done:])
        except BaseException:
            os.close(fd)
            raise
        self.fd, self.nbytes, self.shape, self.dtype = fd, a.nbytes, a.shape, a.dtype
        weakref.finalize(self, os.close, fd)  # the mappings keep the file's memory; the fd only makes more

    def mapped(self) -> np.ndarray:
        """A new private, writable mapping of the file as an array (its writes stay its own)."""
        m = mmap.mmap(self.fd, self.nbytes, flags=mmap.MAP_PRIVATE, prot=mmap.PROT_READ | mmap.PROT_WRITE)
        return np.frombuffer(m, dtype=self.dtype).reshape(self.shape)  # the array keeps the mapping alive


def _mappable(a: np.ndarray) -> bool:
    return a.nbytes >= MIN_BYTES and a.ndim >= 2 and hasattr(os, "memfd_create") and a.dtype != object


class Versioned:
    """One version of an array: :attr:`array`, which its maker writes (only within the window it
    named to :meth:`derive`) before handing it on; after that nobody writes it."""

    __slots__ = ("array", "_file", "_windows")

    def __init__(self, array: np.ndarray, file: Optional[_File] = None, windows: tuple = ()):
        self.array, self._file, self._windows = array, file, windows

    @classmethod
    def of(cls, a: np.ndarray) -> "Versioned":
        """The first version: ``a``'s values (a mapping of a new file, or ``a`` itself where
        arrays are copied)."""
        if _mappable(a):
            try:
                f = _File(a)
                return cls(f.mapped(), f)
            except OSError:  # no memfd here (or no memory for it): plain copies
                pass
        return cls(a)

    @property
    def shared(self) -> bool:
        """Whether versions share memory (False: each is a whole copy)."""
        return self._file is not None

    def derive(self, window: tuple) -> "Versioned":
        """A new version with this one's values, whose maker then writes ``window``."""
        if self._file is None:
            return Versioned(self.array.copy())
        w = tuple(int(x) for x in window)
        windows = _merged(self._windows, w)
        if _pages(windows, self.array) > REBASE_SHARE * max(self.array.nbytes // PAGE, 1):
            f = _File(self.array)  # this version whole, in a file of its own
            return Versioned(f.mapped(), f, _merged((), w))
        new = self._file.mapped()
        for r0, r1, c0, c1 in self._windows:  # where this version differs from the file
            new[r0:r1, c0:c1] = self.array[r0:r1, c0:c1]
        return Versioned(new, self._file, windows)


def _merged(windows: tuple, w: tuple) -> tuple:
    """``windows`` and ``w``, leaving out those inside another (``w`` last)."""
    def inside(a, b):
        return b[0] <= a[0] and a[1] <= b[1] and b[2] <= a[2] and a[3] <= b[3]

    if w[0] >= w[1] or w[2] >= w[3]:
        return windows
    return tuple(x for x in windows if not inside(x, w)) + (w,)


def _pages(windows: tuple, a: np.ndarray) -> int:
    """About how many pages of ``a`` the windows touch (each row of a window its own run of pages)."""
    row = a.strides[0]
    per_col = a.strides[1] if a.ndim > 1 else a.itemsize
    n = 0
    for r0, r1, c0, c1 in windows:
        n += (r1 - r0) * min(-(-(c1 - c0) * per_col // PAGE) + 1, -(-row // PAGE))
    return n


__all__ = ["Versioned", "MIN_BYTES", "REBASE_SHARE"]
