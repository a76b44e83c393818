"""The paper's pipeline in public API: push, ILQR, MQEA over the 12 weights, PSSA.

python examples/reproduce_paper.py
"""

import gymnasium as gym
import numpy as np
from pymoo.optimize import minimize

import posture_gym
from optimizers import MQEA, PSSA
from posture_gym.control import ILQRPolicy
from posture_gym.tuning import PostureProblem

problem = PostureProblem()  # Table I robot, 20 N for 0.5 s, 3 ILQR iterations, closed loop
res = minimize(problem, MQEA(), ("n_eval", 550), seed=1, verbose=True)  # Table II settings

for case, prefs in (("Case 1", (10, 2, 1)), ("Case 2", (1, 2, 10))):
    for measure in ("belief", "plausibility"):
        i = PSSA(preferences=prefs, measure=measure).do(res.F)
        f1, f2, f3 = res.F[i]
        print(f"{case} ({measure}): f1 = {f1:.2f} deg, f2 = {f2:.1f} N m, f3 = {f3:.2f} s")

# the Case 2 plausibility controller, acting in the env
policy = ILQRPolicy(res.X[PSSA(preferences=(1, 2, 10), measure="plausibility").do(res.F)])
env = gym.make("FourLinkImpulse-v0")
obs, _ = env.reset(seed=0)
state, ret, done = None, 0.0, False
while not done:
    action, state = policy.predict(obs, state=state, episode_start=state is None)
    obs, reward, terminated, truncated, _ = env.step(action)
    ret, done = ret + reward, terminated or truncated
error = np.rad2deg(obs[:4] - posture_gym.UPRIGHT_STATE[:4])
print(f"episode return {ret:.1f}, final joint-angle error {error.round(3)} deg")
