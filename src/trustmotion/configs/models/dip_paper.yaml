# DiP at CLoSD's size (FACTS.md): decoder 8 layers x 512, 4 heads, FF 1024; prefix 20 + chunk 40; 10 steps.
model:
  arch: dip
  feature_dim: 263
  text_dim: 384          # MiniLM token features (CLoSD uses DistilBERT, 768)
  d_model: 512
  layers: 8
  heads: 4
  ff: 1024
  dropout: 0.1
  prefix_len: 20
  chunk_len: 40
  norm_first: false
diffusion:
  num_steps: 1000
  schedule: cosine
  sampler: ddpm
  sample_steps: 10
  guidance: 7.5
  cond_drop: 0.1
train:
  batch_size: 64
  lr: 1.0e-4
  weight_decay: 0.0
  warmup_steps: 0
  ema_decay: 0.9999
  steps: 600000
