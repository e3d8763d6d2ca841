# Text following for the motion model (stage 2): the shipped model before it
# (config/train_motion_large_contacts_more.yaml's EMA) fine-tuned with the side words appended to
# its text embedding (text encoder "all-MiniLM-L6-v2+sides10", gmd_ros/models/text.py; their input
# weights start at zero, so the run starts as that model) on the set of
# config/train_trajectory_text.yaml (mirrored copies, v2 caption phrasings), half of every batch
# at t >= 700 (where the side of the waving hand is decided from the text alone), a fresh
# optimizer; 6000 steps, about 90 min on one CPU thread:
#   python -m gmd_ros.train --config config/train_motion_text.yaml
kind: motion
model:
  text_encoder: all-MiniLM-L6-v2+sides10
  unet:
    widths: [96, 192, 288]
    emb_dim: 256
    time_mlp_dim: 512
    groups: 8
    kernel_size: 5
  projection: {c: 10.0, seed: 0, basis: orthogonal}
  guidance: 2.5
  prediction: v
  frames: 120
  x0_smoothing: 1.0
  trajectory_condition: true
  contact_condition: true
data:
  root: data/synth_text
  split: train
  window: 120
  min_len: 40
  dataset_class: gmd_ros.data.humanml3d:HumanML3DDataset
  num_workers: 0
train:
  steps: 6000
  batch_size: 32
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 100..6000
  decay_start: 100
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.998
  ema_warmup: false                  # the EMA starts as the shipped model
  warmup_steps: 100
  cond_drop: 0.1
  trajectory_given: 0.8
  contacts_given: 0.8
  init_from: models/motion.safetensors
out: runs/motion_text
device: cpu
seed: 3
log_every: 10
save_every: 1000
progress: false
loss:
  t_focus: [700, 1000, 0.5]
