#!/usr/bin/env bash
# The text-following fine-tune of the shipped models (bench/text_following.py measures it). A set
# of 8000 procedural motions with their mirror images (left/right joints and words swapped) and the
# v2 caption phrasings, with the shipped models' mean/std; then both models fine-tuned from the
# shipped checkpoints with side features appended to the text embedding: the trajectory model with
# "all-MiniLM-L6-v2+sides10" (2000 steps), the motion model with "all-MiniLM-L6-v2+sides" (2000
# steps). CPU, one torch thread each; the two runs can go side by side.
# Their EMA weights land in runs/text_candidate/.
#   . ./env.sh && scripts/train_text_models.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
DATA=${DATA:-data/synth_text}
[ -f "$DATA/Mean.npy" ] || python -m gmd_ros.data.synth --out "$DATA" --num 8000 --seed 0 --workers 1 \
    --mirror --phrasing v2 --stats-from models/motion.safetensors
python -m gmd_ros.train --config config/train_trajectory_text_sides10.yaml --data "$DATA"
python -m gmd_ros.train --config config/train_motion_text.yaml --data "$DATA" --stop-at 1100
mkdir -p runs/text_candidate
cp runs/trajectory_text_sides10/model.safetensors runs/text_candidate/trajectory.safetensors
cp runs/motion_text/model.safetensors runs/text_candidate/motion.safetensors
