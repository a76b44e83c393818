"""The push-recovery task as a multi-objective RL env, in a few lines (needs the mo extra).

pip install "posture-gym[mo]"
python examples/mo_rewards.py
"""

import mo_gymnasium as mo_gym
import numpy as np

import posture_gym  # noqa: F401  (registers mo-FourLinkImpulse-v0)
from posture_gym.control import ILQRPolicy

env = mo_gym.make("mo-FourLinkImpulse-v0")
controller = ILQRPolicy([2000, 2000, 1500, 1500, 2, 2, 2, 2, 2e-6, 2e-6, 2e-6, 2e-6])
obs, info = env.reset(seed=0)
returns, start, state, done = np.zeros(3), True, None, False
while not done:
    action, state = controller.predict(obs, state=state, episode_start=np.array([start]))
    obs, vector, terminated, truncated, info = env.step(action)
    returns += vector
    start, done = False, terminated or truncated
print(dict(zip(("posture", "torque", "recovered"), returns.round(2).tolist(), strict=True)))
print("LinearReward weights that give the scalar linear-form reward:", env.unwrapped.linear_weights)
