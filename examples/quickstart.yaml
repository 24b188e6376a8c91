# The README's main job: BC-seeded PPO on the passive walker, small enough for 2 CPU cores.
env: passive_walker
algo: ppo
bc_init: true          # behaviour cloning on FSM expert data first
bc_steps: 50000
bc_epochs: 10
beta0: 1.0             # imitation weight beta(t) = beta0 * max(0, 1 - t / beta_decay), t in [0, 1]
beta_decay: 0.5
total_steps: 1000000
num_envs: 64
rollout_length: 32
epochs: 4
minibatches: 8
learning_rate: 1.0e-4
gamma: 0.999           # a 5 s horizon at 200 Hz; with 0.99 (0.5 s) a fall is hardly seen coming
init_std: 0.1          # start exploring close to the cloned gait (the seed used sigma = 0.1)
segments: 10
