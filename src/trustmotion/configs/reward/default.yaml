# Step-aware reward model (ReAlign) sized for CPU: ~4.5 M parameters (~9 MB as the fp16 bundle).
# About 1 s per step at batch 64 with bf16 autocast on one busy core; plan ~30-45 min on 2 cores.
model:
  motion_dim: 263
  text_dim: 384          # MiniLM token features
  latent_dim: 256        # latent = transformer width (TMR)
  layers: 3              # per encoder (motion, text)
  decoder_layers: 1
  heads: 4
  ff_size: 512
  dropout: 0.1
  max_frames: 200
  frames_per_token: 2    # two frames per motion token: half the sequence length (CPU budget)
  max_text_tokens: 64
  step_aware: true       # --no-step-aware gives the paper's "RM" ablation
  skip: false
  num_train_steps: 1000  # the generators' cosine schedule; t indexes it
train:
  steps: 3000
  batch_size: 64
  lr: 1.0e-4             # AdamW (ReAlign)
  weight_decay: 0.0
  warmup_steps: 100
  grad_clip: 1.0
  ema_decay: 0.999
  noise_prob: 0.5        # Algorithm 1: noisy motion with probability 0.5
  t_min: 0
  t_max: 999             # maximum timestep 1000 (paper)
  max_frames: 196
  filter_groups: true    # same content x style label is no negative (corpus labels)
  autocast_bf16: true
  seed: 0
  log_every: 10
  val_every: 500
  val_samples: 256
  val_noise_levels: [0, 200, 500]
  ckpt_every: 250
  keep_checkpoints: 2
losses:                  # TMR's weights; ReAlign's filter threshold
  recons: 1.0
  kl: 1.0e-5
  latent: 1.0e-5
  contrastive: 0.1
  temperature: 0.1
  filter_threshold: 0.9  # caption similarity on the [0,1] scale (cos/2+0.5), i.e. cosine > 0.8
