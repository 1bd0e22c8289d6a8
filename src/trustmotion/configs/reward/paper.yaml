# The paper's reward model size (ReAlign: SkipTransformer, 9 layers, 4 heads, latent 256; AdamW 1e-4,
# batch 512). Needs an accelerator: 25.2 M parameters (about 50 MB as fp16, over the 20 MB bundle
# budget), every frame a token.
model:
  latent_dim: 256
  layers: 9
  decoder_layers: 9
  heads: 4
  ff_size: 1024
  dropout: 0.1
  max_frames: 200
  frames_per_token: 1
  step_aware: true
  skip: true
  num_train_steps: 1000
train:
  steps: 20000
  batch_size: 512
  lr: 1.0e-4
  warmup_steps: 500
  noise_prob: 0.5
  t_min: 0
  t_max: 999
  max_frames: 196
  filter_groups: false   # the paper filters by caption similarity only
  autocast_bf16: false
  val_every: 1000
  val_samples: 512
  ckpt_every: 1000
losses:
  recons: 1.0
  kl: 1.0e-5
  latent: 1.0e-5
  contrastive: 0.1
  temperature: 0.1
  filter_threshold: 0.9
