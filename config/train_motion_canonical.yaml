# Fine-tune of the motion model on windows that start at the origin facing +z (the data loader moves
# every window cut from inside a motion there), with the smooth x0 head (model.x0_smoothing: a fixed
# Gaussian low-pass, sigma 1 frame, that ends the x0 prediction in sampling and training alike) and
# MDM's geometric losses, foot contact, velocity and acceleration weighted up.
# Tried (issue 22) and not shipped: it did not lower the own foot skating or jitter (docs/evaluation.md).
#   python -m gmd_ros.train --config config/train_motion_canonical.yaml --data DATA --out runs/motion_canonical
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
  steps: 3500
  batch_size: 32
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 500..3500
  decay_start: 500
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  init_from: runs/motion_4m.safetensors    # the 4.1 M model shipped until 2026-12-17: git show 312d4e9:models/motion.safetensors
loss:
  # Min-SNR keeps the low-t steps from dominating.  The geometric terms are squared metres per frame:
  # at these weights, in the first steps, foot contact is about 4 % of the diffusion term, velocity
  # and acceleration about 1 % each (config/train_motion_smooth.yaml: foot contact 0.35, under 1 %)
  min_snr_gamma: 5.0
  joints: 0.0046
  velocity: 0.5
  accel: 0.24
  foot_contact: 3.0
out: runs/motion_canonical
device: cpu
seed: 0
log_every: 10
save_every: 250
progress: false
