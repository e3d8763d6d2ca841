# More phrasings for the trajectory model (stage 1): the shipped model
# (config/train_trajectory_clauses.yaml) fine-tuned on the same motions with the v3 captions
# (gmd_ros/data/phrasings.py: about 20 ways to say each behaviour, more subjects and joiners;
# the set data/synth_text_v3 from `python -m gmd_ros.data.synth --recaption data/synth_text
# --out data/synth_text_v3 --phrasing v3`), same encoder and loss:
#   python -m gmd_ros.train --config config/train_trajectory_v3.yaml
kind: trajectory
model:
  text_encoder: all-MiniLM-L6-v2+sides10+clauses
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
  root: data/synth_text_v3
  split: train
  window: 120
  min_len: 40
  dataset_class: gmd_ros.data.humanml3d:HumanML3DDataset
  num_workers: 0
train:
  steps: 6000
  batch_size: 64
  lr: 1.0e-4
  decay: cosine                      # 1e-4 -> 1e-5 over steps 500..6000
  decay_start: 500
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  init_from: models/trajectory.safetensors
loss:
  v_weight_cap: 50.0
  t_focus: [700, 1000, 0.5]
out: runs/trajectory_v3
device: cpu
seed: 6
log_every: 10
save_every: 500
progress: false
