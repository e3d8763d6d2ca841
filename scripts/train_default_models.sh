#!/usr/bin/env bash
# Reproduce the embedded default models from scratch (CPU is fine; add --device cuda to the
# training lines on a GPU). Writes data/synth (2.9 GB, ~5 min on 2 cores), trains both models and
# copies the EMA weights to models/. The shipped models took ~73 min (trajectory, 12000 steps) and
# ~83 min (motion, 10000 steps) trained side by side, one torch thread each, on 2 cores; this script
# runs them one after the other. Run after scripts/setup.sh:  . ./env.sh && scripts/train_default_models.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
DATA=${DATA:-data/synth}
[ -f "$DATA/Mean.npy" ] || python -m gmd_ros.data.synth --out "$DATA" --num 20000 --seed 0
python -m gmd_ros.train --config config/train_trajectory.yaml --data "$DATA" --out runs/trajectory
python -m gmd_ros.train --config config/train_motion.yaml --data "$DATA" --out runs/motion
cp runs/trajectory/model.safetensors models/trajectory.safetensors
cp runs/motion/model.safetensors models/motion.safetensors
python -m gmd_ros.evaluate --models models --data "$DATA"
