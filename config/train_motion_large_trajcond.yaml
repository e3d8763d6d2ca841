# The motion model with the trajectory condition (gmd_ros/models/trajectory_condition.py): the
# ground path as clean input channels beside x_t, so that the gait follows the path's speed and
# not only the text's (bench/gait_speed.py measures it).
# Starts from config/train_motion_large.yaml's EMA (its condition weights start at zero, so the
# run starts as that model) and trains the shipped objective with 80 % of the windows given their
# own path.
#   python -m gmd_ros.train --config config/train_motion_large_trajcond.yaml --data DATA \
#       --out runs/motion_large_trajcond --init-from runs/motion_large/model.safetensors
kind: motion
model:
  text_encoder: all-MiniLM-L6-v2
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
  lr: 2.0e-4
  decay: cosine                      # lr 2e-4 -> 3e-5 over steps 500..6000
  decay_start: 500
  min_lr: 3.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.999
  ema_warmup: true
  warmup_steps: 100
  cond_drop: 0.1
  trajectory_given: 0.8
out: runs/motion_large_trajcond
device: cpu
seed: 0
log_every: 10
save_every: 250
progress: false
