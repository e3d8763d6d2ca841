# Fine-tune of the motion model with half of every batch at t in [20, 300) (loss.t_focus), where
# bench/x0_jitter.py shows the feet are decided: the one-step x0 of a noised data window keeps the
# data's feet at t <= 10 (skating 0.000), loses them at t = 100 (0.476) and t = 200 (0.847).
# Tried (issue 22) and not shipped: after 1500 of its 6000 steps (~11 min on 2 cores) the x0 at
# t = 100 skated more, not less (0.591; t = 50: 0.049 -> 0.167), and the run was stopped
# (docs/evaluation.md, "A fine-tune at the noise levels of the feet").
#   python -m gmd_ros.train --config config/train_motion_tfocus.yaml --data DATA --out runs/motion_tfocus
# The model sections equal the shipped model's (its weights start this run).
kind: motion
model:
  text_encoder: all-MiniLM-L6-v2
  unet:
    widths: [64, 128, 192]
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
  steps: 6000
  batch_size: 32
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 1000..6000
  decay_start: 1000
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  init_from: runs/motion_4m.safetensors    # the 4.1 M model shipped until 2026-12-17: git show 312d4e9:models/motion.safetensors
loss:
  # the shipped model's plain objective (no Min-SNR, no geometric terms) plus the t focus
  t_focus: [20, 300, 0.5]   # half of every batch at the noise levels where the feet are decided (bench/x0_jitter.py)
  joints: 0.0
  velocity: 0.0
  accel: 0.0
  foot_contact: 0.0
out: runs/motion_tfocus
device: cpu
seed: 0
log_every: 10
save_every: 500
progress: false
