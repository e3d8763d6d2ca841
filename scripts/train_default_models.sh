#!/usr/bin/env bash
# Reproduce the embedded default models from scratch (CPU is fine; add --device cuda to the
# training lines on a GPU). Writes data/synth (2.9 GB; docs/data.md), trains both models one after
# the other and copies the EMA weights to models/ (training times of the shipped models: README.md,
# "Embedded default models"). Run after scripts/setup.sh:  . ./env.sh && scripts/train_default_models.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
DATA=${DATA:-data/synth}
[ -f "$DATA/Mean.npy" ] || python -m gmd_ros.data.synth --out "$DATA" --num 20000 --seed 0
# finetune NAME DATA FROM: config/train_NAME.yaml on DATA into runs/NAME, starting from runs/FROM's model
finetune() {
    python -m gmd_ros.train --config "config/train_$1.yaml" --data "$2" --out "runs/$1" \
        --init-from "runs/$3/model.safetensors"
}
python -m gmd_ros.train --config config/train_trajectory.yaml --data "$DATA" --out runs/trajectory
# the shipped motion model: the larger network (stopped at step 7250 of its 12000), then its EMA
# trained with the trajectory condition for its 6000 steps, then with the contact condition for
# 3000 and 4000 more (models/README.md)
python -m gmd_ros.train --config config/train_motion_large.yaml --data "$DATA" --out runs/motion_large --stop-at 7250
finetune motion_large_trajcond "$DATA" motion_large
finetune motion_large_contacts "$DATA" motion_large_trajcond
finetune motion_large_contacts_more "$DATA" motion_large_contacts
# the shipped trajectory model's second run: windows that start at the origin (models/README.md)
finetune trajectory_canonical "$DATA" trajectory
# then its text-following run on a set with mirrored copies and the v2 caption phrasings
# (config/train_trajectory_text.yaml; the set takes the motion model's mean/std)
TEXT_DATA=${TEXT_DATA:-data/synth_text}
[ -f "$TEXT_DATA/Mean.npy" ] || python -m gmd_ros.data.synth --out "$TEXT_DATA" --num 20000 --seed 0 \
    --mirror --phrasing v2 --stats-from runs/motion_large_contacts_more/model.safetensors
finetune trajectory_text "$TEXT_DATA" trajectory_canonical
# and its run with the captions' first and last clause (config/train_trajectory_clauses.yaml)
finetune trajectory_clauses "$TEXT_DATA" trajectory_text
# and its run on the same motions with the v3 captions (config/train_trajectory_v3.yaml)
V3_DATA=${V3_DATA:-data/synth_text_v3}
[ -d "$V3_DATA/texts" ] || python -m gmd_ros.data.synth --recaption "$TEXT_DATA" --out "$V3_DATA" --phrasing v3
finetune trajectory_v3 "$V3_DATA" trajectory_clauses
# the motion model's text-following run on the same set (config/train_motion_text.yaml)
finetune motion_text "$TEXT_DATA" motion_large_contacts_more
cp runs/trajectory_v3/model.safetensors models/trajectory.safetensors
cp runs/motion_text/model.safetensors models/motion.safetensors  # its x0 head's low-pass is in its config
python -m gmd_ros.evaluate --models models --data "$DATA"
