# SoPo fine-tuning of a DiP (trustmotion sopo train --model dip; trustmotion.methods.sopo, paper 002): pairs
# per chunk, the online chunks continuing the dataset window's prefix. Options of SoPoConfig; --set KEY=VALUE
# overrides any of them. The paper's values (it has no DiP; K = 4 is its MDM's): tau = 0.45 (the reward's
# [0, 1] score), C = 2, beta = 1. The rest is not in its main text: to be chosen on val once the bundled
# generators are retrained.
pairs: sopo            # sopo | offline (another caption's dataset motion) | online (best vs worst of K)
k: 4                   # online samples per caption
tau: 0.45              # an unpreferred scoring below tau is used, else only the preferred term (Eq. 17)
beta: 1.0
reweight: true         # beta_w = beta (C - S(x^w)), S the least cosine to the online samples (Eq. 14)
reweight_c: 2.0        # C
dpo_scale: null        # T omega_t; null: T, the training schedule's steps (1000)
online_steps: null     # sampler steps of one online chunk; null: the generator's own (10)
online_guidance: null  # null: the generator's own (7.5)
online_precision: fp32  # fp32 | bf16-autocast | bf16 (faster on CPUs with native bf16)
reward: null           # null: the bundled step-aware reward model
cond_drop: 0.0
steps: 1000
batch_size: 16         # windows (prefix + chunk); each draws k online chunks
lr: 1.0e-5
weight_decay: 0.0
warmup_steps: 20
grad_clip: 1.0
ema_decay: 0.99        # a short fine-tune: an EMA of 0.999 would hardly leave its start
log_every: 10
val_every: 100
val_batches: 4
ckpt_every: 20
