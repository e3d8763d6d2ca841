# Fine-tune of the motion model shipped from 1bedcd1 to 634461b (config/train_motion_large_trajcond.yaml,
# its EMA at step 4250: git show 634461b:models/motion.safetensors) with MDM's foot-contact term weighted to matter: the x0 of the noise levels
# where the data's feet are still determined (t < 400, loss.geometric_t_max) is asked to keep the
# feet still in the frames the data's contact labels mark.  At t = 100 the one-step x0 of a noised
# data window slid in 58 % of its frames (bench/x0_jitter.py), and the default stage 2 ends on such
# an x0.
# Tried and stopped at step 1000: the x0 of noised data windows kept their feet, samples from noise
# did not change (docs/evaluation.md, "Levers tried on the shipped model").
#   python -m gmd_ros.train --config config/train_motion_large_trajcond_fc.yaml --data DATA \
#       --out runs/motion_large_trajcond_fc --init-from runs/motion_trajcond4250.safetensors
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
  steps: 3000
  batch_size: 32
  lr: 1.0e-4
  decay: cosine                      # lr 1e-4 -> 1e-5 over steps 300..3000
  decay_start: 300
  min_lr: 1.0e-5
  weight_decay: 0.01
  grad_clip: 1.0
  ema_decay: 0.995
  ema_warmup: true
  warmup_steps: 0
  cond_drop: 0.1
  trajectory_given: 0.8
loss:
  foot_contact: 50.0
  velocity: 10.0
  geometric_t_max: 400
out: runs/motion_large_trajcond_fc
device: cpu
seed: 0
log_every: 10
save_every: 250
progress: false
