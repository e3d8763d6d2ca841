"""The machine a bench ran on, in one line: CPU model, cores and the vector extensions that decide
torch's CPU kernels (the same bench runs 2.5-3x slower without AVX-512)."""
from __future__ import annotations

import os
import platform

EXTENSIONS = ("avx2", "avx512f", "avx512_bf16", "avx512_vnni", "amx_tile")


def cpu_flags() -> tuple[str, set]:
    """(model name, flags) from /proc/cpuinfo; ("", set()) where it cannot be read."""
    model, flags = "", set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name") and not model:
                    model = line.split(":", 1)[1].strip()
                elif line.startswith("flags") and not flags:
                    flags = set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return model or platform.processor() or "unknown CPU", flags


def cpu_model() -> str:
    return cpu_flags()[0]


def has_avx512() -> bool:
    return "avx512f" in cpu_flags()[1]


def describe() -> str:
    """e.g. ``AMD EPYC, 2 cores, avx2 avx512f avx512_bf16`` (``no AVX-512`` said where it is absent)."""
    model, flags = cpu_flags()
    found = [e for e in EXTENSIONS if e in flags]
    note = "" if "avx512f" in flags else ", no AVX-512"
    return f"{model}, {os.cpu_count()} cores, {' '.join(found) or 'no AVX2'}{note}"
