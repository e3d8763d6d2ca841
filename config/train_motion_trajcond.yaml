# The motion model with the trajectory condition (gmd_ros/models/trajectory_condition.py): the
# ground path as clean input channels beside x_t.  With imputation alone the models trained here
# pick their gait from the text and ignore the speed of the path they are given, so their feet
# slide on any path whose speed differs from the text's usual one (docs/evaluation.md).
# Starts from the 4.1 M model's weights (runs/motion_4m.safetensors = git show 312d4e9:models/motion.safetensors, widths [64, 128, 192];
# the condition's input weights start at zero, so the run starts as that model) and trains the
# shipped objective with the smooth x0 head trained through and 80 % of the windows given their
# own path.  config/train_motion_large_trajcond.yaml is the same on the 1.5x wider network.
#   python -m gmd_ros.train --config config/train_motion_trajcond.yaml --data DATA \
#       --out runs/motion_trajcond --init-from runs/motion_4m.safetensors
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
  trajectory_condition: true
data:
  root: data/synth
  split: train
  window: 120
  min_len: 40
  dataset_class: gmd_ros.data.humanml3d:HumanML3DDataset
  num_workers: 0
train:
  steps: 3000
  batch_size: 32
  lr: 2.0e-4
  decay: cosine                      # lr 2e-4 -> 3e-5 over steps 300..3000
  decay_start: 300
  min_lr: 3.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.999
  ema_warmup: true
  warmup_steps: 100
  cond_drop: 0.1
  trajectory_given: 0.8
out: runs/motion_trajcond
device: cpu
seed: 0
log_every: 10
save_every: 250
progress: false
