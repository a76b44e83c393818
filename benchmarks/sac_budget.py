"""At which budget does SAC, at train-rl's defaults, stand on the held-out pushes?

Trains SAC exactly as ``posture-gym train-rl --algorithm sac`` does (its defaults, seed 0,
the native vector env with randomised pushes) and every ``--every`` steps scores the agent
on the paper's push and the ten held-out pushes, as ``compare-controllers`` does.

    python benchmarks/sac_budget.py [--steps 600000] [--every 100000] [--seed 0]

Measured (docs/baselines.md): falls on all ten up to 300k steps, on two at 400k and
500k, on all ten again at 600k (about 2 minutes per 100k steps here).
"""

from __future__ import annotations

import argparse
import time

from stable_baselines3.common.callbacks import BaseCallback

from posture_gym import rl
from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH
from posture_gym.tuning import score


class HeldOutEvery(BaseCallback):
    """Score the agent on the held-out pushes every ``every`` environment steps."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every, self.next, self.started = every, every, time.perf_counter()

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next:
            self.next += self.every
            held, _, returns = score(self.model, HELD_OUT_PUSHES)
            paper, _, _ = score(self.model, [PAPER_PUSH])
            print(
                f"| {self.num_timesteps} | {time.perf_counter() - self.started:.0f} | "
                f"{int(held.fell.sum())}/10 | {bool(paper.fell[0])} | {returns.mean():.1f} |",
                flush=True,
            )
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600_000)
    parser.add_argument("--every", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.steps < 1 or args.every < 1 or args.seed < 0:
        parser.error("--steps and --every must be >= 1 and --seed >= 0")
    cls, kwargs, n_envs = rl.ALGORITHMS["sac"]
    env = rl.make_training_env(n_envs, args.seed)
    model = cls("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0, **kwargs)
    print("| steps | time (s) | held-out falls | falls on the paper's push | held-out mean return |")
    print("|---|---|---|---|---|")
    model.learn(total_timesteps=args.steps, callback=HeldOutEvery(args.every))


if __name__ == "__main__":
    main()
