# Text following for the trajectory model (stage 1): the shipped model fine-tuned on a set with
# mirrored copies (left/right joints and words swapped) and the v2 caption phrasings:
#   python -m gmd_ros.data.synth --out data/synth_text --num 20000 --seed 0 --workers 2 --mirror \
#       --phrasing v2 --stats-from models/motion.safetensors
#   python -m gmd_ros.train --config config/train_trajectory_text.yaml
# Two changes let it learn the side a caption names (a sentence encoder puts mirrored captions at a
# cosine of about 0.97):
# - text encoder "all-MiniLM-L6-v2+sides10": the side words as 3 features, times 10, appended to
#   the embedding (gmd_ros/models/text.py; their input weights start at zero, so the run starts as
#   the shipped model);
# - the loss weighted as a v-prediction loss (loss.v_weight_cap): the epsilon loss gives the high
#   noise levels, where the side is decided from the text alone, almost no weight; half of every
#   batch from t >= 700 (loss.t_focus).
kind: trajectory
model:
  text_encoder: all-MiniLM-L6-v2+sides10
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
  root: data/synth_text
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
out: runs/trajectory_text
device: cpu
seed: 4
log_every: 10
save_every: 500
progress: false
