# The bundled MDM: smaller than the paper's to train in about two hours on a 2-core CPU and to stay
# under 25 MB in fp16. Pre-norm trains more stably in short runs.
model:
  arch: mdm
  feature_dim: 263
  text_dim: 384
  d_model: 256
  layers: 4
  heads: 4
  ff: 1024
  dropout: 0.1
  max_frames: 196
  norm_first: true
diffusion:
  num_steps: 1000
  schedule: cosine
  sampler: ddpm
  sample_steps: 50
  guidance: 2.5
  cond_drop: 0.1
train:
  batch_size: 64
  lr: 2.0e-4
  weight_decay: 0.0
  warmup_steps: 200
  grad_clip: 1.0
  ema_decay: 0.999
  steps: 5000
  val_every: 250
  ckpt_every: 250
