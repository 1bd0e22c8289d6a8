# MDM at the paper's size (Tevet et al. 2023; FACTS.md): 8 layers x 512, 4 heads, FF 1024, GELU, dropout 0.1.
model:
  arch: mdm
  feature_dim: 263
  text_dim: 384          # MiniLM pooled embedding (the paper uses CLIP ViT-B/32, 512)
  d_model: 512
  layers: 8
  heads: 4
  ff: 1024
  dropout: 0.1
  max_frames: 196
  norm_first: false      # post-norm, as torch's TransformerEncoderLayer default used by MDM
diffusion:
  num_steps: 1000
  schedule: cosine
  sampler: ddpm
  sample_steps: 50       # MDM-50
  guidance: 2.5
  cond_drop: 0.1
train:
  batch_size: 64
  lr: 1.0e-4
  weight_decay: 0.0
  warmup_steps: 0
  ema_decay: 0.9999
  steps: 600000
