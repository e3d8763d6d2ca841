# Text following for the trajectory model (stage 1): as config/train_trajectory_text.yaml but with
# the side features times 10 (text encoder "all-MiniLM-L6-v2+sides10"), so that their zero-started
# input weights grow faster.  Same data, from the shipped model:
#   python -m gmd_ros.train --config config/train_trajectory_text_sides10.yaml
kind: trajectory
model:
  text_encoder: all-MiniLM-L6-v2+sides10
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
  steps: 2000
  batch_size: 64
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 200..2000
  decay_start: 200
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  init_from: models/trajectory.safetensors
out: runs/trajectory_text_sides10
device: cpu
seed: 2
log_every: 10
save_every: 100
progress: false
