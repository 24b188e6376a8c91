"""A registered MJX env in 40 lines (docs/custom_envs.md): a mass on a rail, pushed by a motor,
rewarded for forward progress. Importing this file registers ``sled``; running it trains PPO on it.

    python examples/custom_env.py
"""

import jax
import jax.numpy as jnp
import mujoco

import walkerjax as wj
from walkerjax.envs import MjxEnv, State, register

SLED_XML = """
<mujoco>
  <option timestep="0.01"/>
  <worldbody>
    <body><joint name="x" type="slide" axis="1 0 0" damping="2"/>
      <geom type="sphere" size="0.1" mass="1" contype="0" conaffinity="0"/></body>
  </worldbody>
  <actuator><motor joint="x" gear="5" ctrlrange="-1 1"/></actuator>
</mujoco>"""


class Sled(MjxEnv):
    """A point mass on a rail; reward: metres moved forward in the control step."""

    observation_size, action_size = 1, 1
    metric_names = ("x_position", "forward_velocity")

    def __init__(self, ctrl_hz: int = 20, backend: str = "jax", warp_worlds: int = 1024):
        super().__init__(mujoco.MjModel.from_xml_string(SLED_XML), n_substeps=100 // ctrl_hz,
                         backend=backend, warp_worlds=warp_worlds)

    def reset(self, key):
        data = self.make_data(jnp.zeros(1), 0.1 * jax.random.normal(key, (1,)))
        zero = jnp.zeros(())
        return State(pipeline_state=data, obs=data.qvel, reward=zero, done=zero,
                     metrics={"x_position": data.qpos[0], "forward_velocity": zero})

    def step(self, state, action):
        data, _ = self.physics_step(state.pipeline_state, jnp.clip(action, -1.0, 1.0))
        dx = data.qpos[0] - state.pipeline_state.qpos[0]
        return state.replace(pipeline_state=data, obs=data.qvel, reward=dx, done=jnp.zeros(()),
                             metrics={"x_position": data.qpos[0], "forward_velocity": dx / self.dt})


register("sled", Sled, episode_seconds=2.0)

if __name__ == "__main__":
    result = wj.train(wj.TrainConfig(env="sled", total_steps=8192, num_envs=16, rollout_length=16,
                                     segments=2, learning_rate=3e-3, env_overrides={"ctrl_hz": 20}))
    print(f"{result.metrics['episode_return'][-1]:.2f} m per 2 s episode")
