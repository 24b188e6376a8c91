# BipedalWalker-v3 (normal terrain) with PPO, the recipe of the original study: tanh-squashed
# Gaussian with state-dependent std, entropy coefficient annealed to 0, running observation and
# reward normalisation, advantage standardisation, cosine learning-rate decay.
#   walkerjax train bipedal_walker --config examples/bipedal_walker.yaml --out runs/bw_normal
# GPU shape as written: 512 envs x 32 steps, 10 epochs x 64 minibatches of 256 (one gradient step
# per 25.6 samples), 8 M steps. Six seeds vmapped on one H200 (2026-12-22) all walk: 261 +- 27
# over 100 held-out episodes each, best 297.7, 330 s for all six (docs/results/bipedal_walker.md,
# "BipedalWalker PPO on one GPU"); at 12 M steps (one H100) 262 +- 7, and the episodes that reach the finish earn
# 290-299, so 300 needs a faster or cheaper gait, not only fewer falls; the fastest 8 M policy,
# fine-tuned 1 M steps on the CPU (init_from, learning_rate 1e-4), scores 298.5 +- 5.3 over three
# fine-tuning seeds (300.5 and 302.6 in two), the other five gain nothing (docs/results/). On a CPU use e.g.
# --set num_envs=32 rollout_length=256 minibatches=32 (the same samples per gradient step; 5 of
# seeds 0-5 walk at 5 M steps). gamma 0.999 and many gradient steps per sample are what make it
# walk: gamma 0.99 with 32 steps per 65k batch only shuffled (35 after 40 M steps on an H100).
# ent_coef 1e-2 and init_std 1.0 were tried on the CPU and changed which seed of three failed,
# not how many; 64-sample minibatches (4x the gradient steps) gave 257 +- 21 at 5 M steps, no gain
# (docs/results/bipedal_walker.md). Holding each action for four 20 ms steps
# (--set env.action_repeat=4 gamma=0.996 num_envs=1024 minibatches=128, 5.2 M control steps, one H200)
# gives the same 262.7 +- 8.8 over 3 seeds; its best policy scores 294.3 +- 2.4 in Gymnasium's Box2D.
# Two fine-tuning rounds of each of those seeds (init_from, learning_rate 1e-4 then 5e-5, 1.57 M
# control steps each) give 289.8 +- 1.6, and 297.5 +- 0.7 over the 3 seeds in Gymnasium's Box2D.
env: bipedal_walker
algo: ppo
total_steps: 8000000
num_envs: 512
rollout_length: 32
epochs: 10
minibatches: 64
segments: 16
policy_hidden: [256, 256]
value_hidden: [256, 256]
state_dependent_std: true
squash: true
init_std: 0.5
normalize_obs: true
normalize_advantage: true
normalize_reward: true
learning_rate: 3.0e-4
lr_schedule: cosine
clip_eps: 0.2
gamma: 0.999
gae_lambda: 0.95
ent_coef: 1.0e-3
ent_coef_final: 0.0
ent_schedule: linear
max_grad_norm: 0.5
