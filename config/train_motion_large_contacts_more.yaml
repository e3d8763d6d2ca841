# A second schedule for config/train_motion_large_contacts.yaml's model (its EMA at 3000 steps), the
# same objective and data, so that the contact condition's weights settle.  Weights and EMA start
# from that model, with a fresh optimizer.
#   python -m gmd_ros.train --config config/train_motion_large_contacts_more.yaml --data DATA \
#       --out runs/motion_large_contacts_more --init-from runs/motion_large_contacts/model.safetensors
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
  contact_condition: true           # the toes' stance frames beside the path (models/trajectory_condition.py)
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
  decay: cosine                      # lr 1e-4 -> 1e-5 over steps 100..4000
  decay_start: 100
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.999
  ema_warmup: false                  # the EMA starts as the shipped model and averages in slowly
  warmup_steps: 100
  cond_drop: 0.1
  trajectory_given: 0.8
  contacts_given: 0.8                # of those, the share also given their toes' contact labels
out: runs/motion_large_contacts_more
device: cpu
seed: 0
log_every: 10
save_every: 250
progress: false
