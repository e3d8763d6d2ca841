# Text following for the trajectory model (stage 1): the shipped model fine-tuned with the side
# words appended to its text embedding (text encoder "all-MiniLM-L6-v2+sides": 3 features read off
# the words, gmd_ros/models/text.py; their input weights start at zero, so the run starts as the
# shipped model) on a set with mirrored copies and the v2 caption phrasings:
#   python -m gmd_ros.data.synth --out data/synth_text --num 8000 --seed 0 --workers 1 --mirror \
#       --phrasing v2 --stats-from models/motion.safetensors
#   python -m gmd_ros.train --config config/train_trajectory_text.yaml
kind: trajectory
model:
  text_encoder: all-MiniLM-L6-v2+sides
  unet:
    widths: [32, 64, 128]
    emb_dim: 128
    time_mlp_dim: 256
    groups: 8
    kernel_size: 5
  projection: null
  guidance: 2.5
  frames: 120
data:
  root: data/synth_text
  split: train
  window: 120
  min_len: 40
  dataset_class: gmd_ros.data.humanml3d:HumanML3DDataset
  num_workers: 0
train:
  steps: 1500
  batch_size: 64
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 200..1500
  decay_start: 200
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  init_from: models/trajectory.safetensors
out: runs/trajectory_text
device: cpu
seed: 2
log_every: 10
save_every: 100
progress: false
