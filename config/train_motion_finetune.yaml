# Stage 2 of the motion model: fine-tune the stage-1 model (config/train_motion.yaml) with Min-SNR
# weighting over t and MDM's geometric losses on the decoded joints (gmd_ros.train.LossConfig).
#   python -m gmd_ros.train --config config/train_motion_finetune.yaml --data DATA --out runs/motion_ft \
#       --init-from runs/motion/model.safetensors
# The model sections must equal stage 1's (the weights are loaded into the same network).
# Loss weights: chosen so each geometric term's gradient is a set share of the diffusion term's
# on the stage-1 model (bench/loss_terms.py; docs/evaluation.md).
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
data:
  root: data/synth
  split: train
  window: 120
  min_len: 40
  dataset_class: gmd_ros.data.humanml3d:HumanML3DDataset
  num_workers: 0
train:
  steps: 4000
  batch_size: 32
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 1000..4000
  decay_start: 1000
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995                   # a short run: the EMA must follow it within ~200 steps
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  init_from: runs/motion/model.safetensors
loss:
  # bench/loss_terms.py on the stage-1 model (3 x 32 held-out windows): gradient norms of the
  # Min-SNR diffusion term 0.0225, joints 2.46, velocity 0.324, accel 0.923, foot_contact 0.324 at
  # weight 1. These weights give velocity, accel and foot_contact each the diffusion term's
  # gradient size and joints half of it (positions are already part of the diffusion target).
  min_snr_gamma: 5.0
  joints: 0.0046
  velocity: 0.069
  accel: 0.024
  foot_contact: 0.069
out: runs/motion_ft
device: cpu
seed: 0
log_every: 10
save_every: 100
progress: false
