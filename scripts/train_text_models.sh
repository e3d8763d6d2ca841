#!/usr/bin/env bash
# The text-following fine-tune of the shipped models (issue 35; docs/evaluation.md, "Text
# following"): a set of 8000 procedural motions with their mirror images (left/right joints and
# words swapped) and the v2 caption phrasings, with the shipped models' mean/std; then both models
# fine-tuned from the shipped checkpoints with the side features appended to the text embedding
# (text encoder "all-MiniLM-L6-v2+sides"). CPU, one torch thread each; the two runs can go side by
# side. Steps and wall times of the shipped run: models/README.md, "Text following".
#   . ./env.sh && scripts/train_text_models.sh [MOTION_STEPS_TO_STOP_AT]
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
DATA=${DATA:-data/synth_text}
[ -f "$DATA/Mean.npy" ] || python -m gmd_ros.data.synth --out "$DATA" --num 8000 --seed 0 --workers 1 \
    --mirror --phrasing v2 --stats-from models/motion.safetensors
python -m gmd_ros.train --config config/train_trajectory_text.yaml --data "$DATA" --out runs/trajectory_text
STOP=${1:+--stop-at $1}
python -m gmd_ros.train --config config/train_motion_text.yaml --data "$DATA" --out runs/motion_text $STOP
