"""Set the fixed temporal low-pass that ends a motion model's x0 head (``ModelConfig.x0_smoothing``,
sigma in frames; 0 = none) in a model file, weights unchanged.

    python scripts/set_x0_smoothing.py models/motion.safetensors --sigma 1.0 [--out OTHER.safetensors]

A motion model trained without the filter can be given one this way.
"""
from __future__ import annotations

import argparse
import os
import sys

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if TOP not in sys.path:
    sys.path.insert(0, TOP)

from gmd_ros.models.checkpoint import load_model, save_model  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--sigma", type=float, required=True, help="frames (0 = no filter)")
    ap.add_argument("--out", help="write here (default: overwrite the model file)")
    args = ap.parse_args(argv)
    model = load_model(args.model)
    if model.kind != "motion":
        ap.error(f"{args.model} is a {model.kind} model: the x0 low-pass is for the motion model")
    model.config.x0_smoothing = args.sigma
    model.config.validate()
    path = save_model(args.out or args.model, model)
    print(f"{path}: x0_smoothing = {args.sigma} frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
