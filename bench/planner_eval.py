"""Planner quality gate: random free start/goal pairs on maps -> collisions and goal accuracy.

    python bench/planner_eval.py [--map ../shared/maps/tb3_sandbox.yaml] [--procedural 2] \
        [--pairs 100] [--candidates 4] [--model-dir models/] [--tiny] [--json out.json]

The gate (with the trained default models): 0 collisions and >= 95 % of goals reached
within 20 cm on tb3_sandbox and on procedural maps.  A pair is drawn with start and goal in free
space with clearance (inflated SDF > 0.1 m), 1-4 m apart, random yaws; the planner runs with its
default settings (config/planner.yaml).  Collision = any root point with inflated SDF <= 0.
``--tiny`` uses random tiny models (a smoke test of this script, not a quality measure).
The logic lives in ``gmd_ros.evaluate`` (``map_eval``); this file is its command-line wrapper.
"""
from __future__ import annotations

import argparse
import json
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

from gmd_ros import evaluate as _ev  # noqa: E402
from gmd_ros.planner import Planner, load_settings  # noqa: E402
from gmd_ros.planning.settings import fixed_steps, unflatten  # noqa: E402


# The reusable core lives in gmd_ros.evaluate (its map report uses it too); these names stay
# importable from here.
procedural_map = _ev.procedural_map
sample_pairs = _ev.sample_pairs
evaluate = _ev.evaluate_pairs


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", action="append", default=None, help="map_server yaml (repeatable)")
    ap.add_argument("--procedural", type=int, default=2, help="number of procedural maps")
    ap.add_argument("--pairs", type=int, default=100)
    ap.add_argument("--candidates", type=int, default=4)
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default=os.path.join(ROOT, "config", "planner.yaml"))
    ap.add_argument("--model-dir")
    ap.add_argument("--device")
    ap.add_argument("--tiny", action="store_true", help="random tiny models (smoke test)")
    ap.add_argument("--steps", nargs=2, type=int)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    ov = {}
    if args.device:
        ov["models"] = {"device": args.device}
    if args.steps:
        ov.update(unflatten(fixed_steps(*args.steps)))
    settings = load_settings(args.config, **ov)
    if args.tiny:
        from gmd_ros.models.tiny import tiny_motion_model, tiny_trajectory_model
        planner = Planner(tiny_trajectory_model(), tiny_motion_model(), settings)
    else:
        planner = Planner.from_default(settings, model_dir=args.model_dir)
    maps = args.map if args.map is not None else [os.path.join(ROOT, "..", "shared", "maps", "tb3_sandbox.yaml")]
    try:
        report = _ev.map_eval(planner, maps, args.procedural, args.pairs, args.candidates, args.duration, args.seed)
    except ValueError as e:  # a map without free space
        raise SystemExit(str(e))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0 if all(r["pass"] for r in report.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
