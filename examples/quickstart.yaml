# The README's main job: BC-seeded PPO on the passive walker, small enough for 2 CPU cores.
# Chosen to walk on every seed: with `walkerjax train --seed 0..4` every run's report
# walks 17.0-17.2 m with no falls (README, 2026-12-22). PPO at this learning rate can still break a walking
# clone for a while (seeds 0 and 4) or mend a falling one (seed 1); the evaluations during training
# (eval_every) keep the best policy. What helped against the first settings (beta decaying to 0
# at half of 1M steps, (64, 64) policy, sigma 0.1, lr 1e-4): a constant, strong imitation term on
# the states PPO visits, a policy that fits the FSM's switches better, a smaller learning rate, and
# best-on-eval.
env: passive_walker
backend: mujoco        # native C MuJoCo inside the compiled loop: on a 2-core CPU 1.9x MJX-JAX (README)
algo: ppo
bc_init: true          # behaviour cloning on FSM expert data first
bc_steps: 100000
bc_epochs: 30
policy_hidden: [128, 128, 128, 128]   # the (64, 64) "tiny" policy fits the FSM's switches too loosely
beta0: 20.0            # imitation weight beta(t) = beta0 * max(0, 1 - t / beta_decay), t in [0, 1]
beta_decay: 100.0      # i.e. about constant (20 -> 19.8): the expert labels the states PPO visits
total_steps: 500000
num_envs: 64
rollout_length: 32
epochs: 4
minibatches: 8
learning_rate: 3.0e-5      # 1e-4 broke the cloned gait within 100k steps on seed 0 (unbatched)
gamma: 0.999           # a 5 s horizon at 200 Hz; with 0.99 (0.5 s) a fall is hardly seen coming
init_std: 0.05         # explore close to the cloned gait
segments: 10
eval_every: 2          # deterministic evaluation every 2 segments (and before PPO): the best is kept
eval_episodes: 16      # in best_params/, and the run's final report evaluates it
