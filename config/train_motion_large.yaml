# The larger motion model, trained from scratch: 1.5x the widths of config/train_motion.yaml (about
# 1.9x the parameters, within the 50 MB budget), the objective (v prediction, no geometric terms) with the smooth x0 head trained
# through, on windows that start at the origin.  A CPU run spans sessions: resume it with --resume.
#   python -m gmd_ros.train --config config/train_motion_large.yaml --data DATA --out runs/motion_large [--resume]
kind: motion
model:
  text_encoder: all-MiniLM-L6-v2
  unet:
    widths: [96, 192, 288]            # shipped: [64, 128, 192]
    emb_dim: 256
    time_mlp_dim: 512
    groups: 8
    kernel_size: 5
  projection: {c: 10.0, seed: 0, basis: orthogonal}
  guidance: 2.5
  prediction: v
  frames: 120
  x0_smoothing: 1.0
data:
  root: data/synth
  split: train
  window: 120
  min_len: 40
  dataset_class: gmd_ros.data.humanml3d:HumanML3DDataset
  num_workers: 0
train:
  steps: 12000
  batch_size: 32
  lr: 3.0e-4
  decay: cosine                      # lr 3e-4 -> 3e-5 over steps 4000..12000
  decay_start: 4000
  min_lr: 3.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.999
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
out: runs/motion_large
device: cpu
seed: 0
log_every: 10
save_every: 250
progress: false
