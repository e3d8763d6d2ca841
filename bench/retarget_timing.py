#!/usr/bin/env python3
"""Retargeting time per 120 frames, this checkout against another copy of the code in the same run.

    python bench/robot_plans.py --out /tmp/gmd_robot_plans.npz      # once
    git archive main | tar -x -C /tmp/base                          # the code to compare against
    python bench/retarget_timing.py --plans /tmp/gmd_robot_plans.npz --base /tmp/base [--rounds 3]

Each measurement is a fresh Python process (one thread) that imports ``gmd_ros`` from the given
code tree, retargets every plan once to warm up and then ``--rounds`` times, and reports each
plan's process CPU time and wall time scaled to 120 frames.  The two code trees alternate round by
round, so load on the machine hits both alike.  Prints the CPU model, whether it has AVX-512
(``avx512f`` in /proc/cpuinfo), the load average before and after, the median over plans and
rounds per robot and code tree, and the ratio of the medians (this checkout / base).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(TOP, "bench"))
from machine import describe  # noqa: E402

WORKER = r"""
import json, os, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from gmd_ros.robots.retarget import Retargeter
with np.load(sys.argv[2]) as z:
    plans = [(z[f"joints_{k}"].astype(np.float64), z[f"root_{k}"][:, 2].astype(np.float64))
             for k in range(len(z["texts"]))]
rt = Retargeter(sys.argv[3])
for j, yaw in plans[:2]:
    rt.run(j, yaw=yaw)  # warm-up: imports, first QPs
out = []
for j, yaw in plans:
    c0, w0 = time.process_time(), time.perf_counter()
    rt.run(j, yaw=yaw)
    c1, w1 = time.process_time(), time.perf_counter()
    out.append([(c1 - c0) * 120 / len(j), (w1 - w0) * 120 / len(j)])
print(json.dumps(out))
"""


def measure(code: str, plans: str, robot: str) -> np.ndarray:
    """(plans, 2) CPU and wall seconds per 120 frames from one worker process."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = code + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", WORKER, code, plans, robot], env=env, check=True,
                         capture_output=True, text=True).stdout
    return np.array(json.loads(out.strip().splitlines()[-1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plans", default="/tmp/gmd_robot_plans.npz")
    ap.add_argument("--base", help="another code tree (e.g. `git archive main | tar -x -C DIR`)")
    ap.add_argument("--robots", nargs="*", default=["g1", "h1"])
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"cpu: {describe()}")
    print(f"load before: {os.getloadavg()}", flush=True)
    trees = {"this": TOP, **({"base": os.path.abspath(a.base)} if a.base else {})}
    summary = {}
    for robot in a.robots:
        got = {name: [] for name in trees}
        for r in range(a.rounds):
            for name, code in trees.items():
                got[name].append(measure(code, a.plans, robot))
                cpu, wall = got[name][-1].T
                print(f"{robot} round {r} {name:4s}: cpu {1000 * np.median(cpu):5.0f} ms, wall "
                      f"{1000 * np.median(wall):5.0f} ms per 120 frames (median over plans); load "
                      f"{os.getloadavg()[0]:.2f}", flush=True)
        for name in trees:
            x = np.concatenate(got[name])
            summary[(robot, name)] = (1000 * np.median(x[:, 0]), 1000 * np.median(x[:, 1]))
    print(f"load after: {os.getloadavg()}")
    for robot in a.robots:
        for name in trees:
            cpu, wall = summary[(robot, name)]
            print(f"{robot} {name:4s}: median cpu {cpu:5.0f} ms, wall {wall:5.0f} ms per 120 frames")
        if "base" in trees:
            print(f"{robot} this / base: cpu {summary[(robot, 'this')][0] / summary[(robot, 'base')][0]:.2f}, "
                  f"wall {summary[(robot, 'this')][1] / summary[(robot, 'base')][1]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
