# Fine-tune of the shipped motion model with a smooth x0 head (model.x0_smoothing: a fixed Gaussian
# low-pass, sigma 1 frame, that ends the x0 prediction in sampling and training alike) and MDM's
# geometric losses, foot contact weighted up.
#   python -m gmd_ros.train --config config/train_motion_smooth.yaml --data DATA --out runs/motion_smooth \
#       --init-from runs/motion_4m.safetensors
# The model sections equal the shipped model's (its weights are loaded into the same network).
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
  # Min-SNR keeps the low-t steps (where the low-pass removes some of the data's own detail) from
  # dominating; foot_contact is 5x config/train_motion_finetune.yaml's (which left the feet as they were).
  min_snr_gamma: 5.0
  joints: 0.0046
  velocity: 0.069
  accel: 0.024
  foot_contact: 0.35
out: runs/motion_smooth
device: cpu
seed: 0
log_every: 10
save_every: 250
progress: false
