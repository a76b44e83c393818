"""Steps per second of FourLinkImpulse-v0 beside Gymnasium's Acrobot-v1 and Pendulum-v1.

All single envs are made with ``gym.make`` (so with their standard wrappers), driven
by random actions from their action space, reset when an episode ends, and timed in
interleaved rounds so machine noise hits all of them alike; the median round counts.
The native vector env is timed at several batch sizes.

    python benchmarks/env_speed.py [--seconds 1.0] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import posture_gym  # noqa: F401

SINGLE = ("FourLinkImpulse-v0", "Acrobot-v1", "Pendulum-v1")


def single_env_rate(env_id: str, seconds: float, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(1024)]
    env.reset(seed=seed)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for a in actions[:256]:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        n += 256
    return n / (time.perf_counter() - start)


def vector_env_rate(num_envs: int, seconds: float, seed: int = 0) -> float:
    venv = gym.make_vec("FourLinkImpulse-v0", num_envs=num_envs, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-0.2, 0.2, (16, num_envs, 4)).astype(np.float32)
    venv.reset(seed=seed)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        venv.step(actions[steps % 16])
        steps += 1
    return steps * num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="time per env per round")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    rates: dict[str, list[float]] = {k: [] for k in SINGLE}
    for _ in range(args.rounds):
        for env_id in SINGLE:
            rates[env_id].append(single_env_rate(env_id, args.seconds))
    ours = statistics.median(rates["FourLinkImpulse-v0"])
    print("| env (gym.make, random actions) | steps/s (median) | FourLinkImpulse-v0 / this |")
    print("|---|---|---|")
    for env_id in SINGLE:
        med = statistics.median(rates[env_id])
        print(f"| {env_id} | {med:,.0f} | {ours / med:.2f} |")
    print()
    print("| native vector env, robots | env-steps/s (median) | vs single FourLinkImpulse-v0 |")
    print("|---|---|---|")
    for n in (1, 64, 1024, 4096):
        med = statistics.median(vector_env_rate(n, args.seconds) for _ in range(args.rounds))
        print(f"| {n} | {med:,.0f} | {med / ours:.1f} |")


if __name__ == "__main__":
    main()
