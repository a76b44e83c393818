"""Add a link: the paper's robot with its torso split in two, in the env and tuned by PostureProblem.

python examples/add_a_link.py
"""

import gymnasium as gym
import numpy as np
from pymoo.optimize import minimize

import posture_gym  # noqa: F401  (registers FourLinkImpulse-v0)
from optimizers import MQEA
from posture_gym.model import PlanarChain
from posture_gym.tuning import PostureProblem

five = PlanarChain(
    masses=(17.5, 17.5, 13.125, 13.125, 8.75),  # calf, thigh, lower trunk, chest, arm
    lengths=(0.5, 0.5, 0.5, 0.5, 1.0),
    upright_q=(np.pi / 2, 0.0, 0.0, 0.0, np.pi),  # the arm hangs
    push_link=3,  # pushed at the shoulder, the top of the chest
)

env = gym.make("FourLinkImpulse-v0", model=five)
obs, info = env.reset(seed=0)
print("observation", obs.shape, "action", env.action_space.shape)

problem = PostureProblem(model=five, horizon=200)  # 15 weights: Q angles, Q rates, R (5 each)
res = minimize(problem, MQEA(pop_size=10), ("n_gen", 2), seed=1)
print(f"{problem.n_var} weights; {len(res.F)} non-dominated controllers; best f2 {res.F[:, 1].min():.1f} N m")
