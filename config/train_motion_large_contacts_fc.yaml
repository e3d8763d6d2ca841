# A fine-tune of the shipped contact model (models/motion.safetensors, from
# config/train_motion_large_contacts_more.yaml) with MDM's foot-contact term, counted only for the
# samples given their toes' stances (loss.foot_contact_given): with the stance frames known, a
# standing foot is still at every noise level, and stage 2 gives every plan its footsteps.  In
# planned stance frames the contact model's toe was low (91 % of the frames) but slid: 80 % of its
# skating frames on keyframe requests fell in them.  Weights and EMA start from that model, with a
# fresh optimizer.  Tried, not shipped: its samples did not keep their feet (docs/evaluation.md,
# "After the last keyframe, and facing along the path").
#   python -m gmd_ros.train --config config/train_motion_large_contacts_fc.yaml --data DATA \
#       --out runs/motion_large_contacts_fc --init-from models/motion.safetensors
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
  steps: 2500
  batch_size: 32
  lr: 1.0e-4
  decay: cosine                      # lr 1e-4 -> 1e-5 over steps 100..2500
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
loss:
  foot_contact: 50.0
  foot_contact_given: true
out: runs/motion_large_contacts_fc
device: cpu
seed: 1
log_every: 10
save_every: 250
progress: false
