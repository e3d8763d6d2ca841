# Fine-tune of the trajectory model on windows that start at the origin facing +z, as a plan does
# (the data loader moves every window cut from inside a motion there).  The model sections equal config/train_trajectory.yaml (its weights start this run).
#   python -m gmd_ros.train --config config/train_trajectory_canonical.yaml --data DATA --out runs/trajectory_canonical
kind: trajectory
model:
  text_encoder: all-MiniLM-L6-v2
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
  root: data/synth
  split: train
  window: 120
  min_len: 40
  dataset_class: gmd_ros.data.humanml3d:HumanML3DDataset
  num_workers: 0
train:
  steps: 3000
  batch_size: 64
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 500..3000
  decay_start: 500
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  init_from: models/trajectory.safetensors
out: runs/trajectory_canonical
device: cpu
seed: 1
log_every: 10
save_every: 250
progress: false
