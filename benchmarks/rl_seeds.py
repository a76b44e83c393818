"""How much of an RL baseline's result is its seed: PPO and SAC, each trained from five
seeds exactly as ``posture-gym train-rl`` does, scored at several budgets.

    python benchmarks/rl_seeds.py [--seeds 5] [--workers 2] [--out FILE.json] [--sac-max-steps N]

One Dask task per (algorithm, seed): train at train-rl's defaults (the native vector env
with randomised pushes) up to the largest budget and, on the way, score the agent at each
budget on the ten held-out pushes in the chain model and in the MuJoCo twin, and on the
paper's push, as ``compare-controllers`` does. Prints, per algorithm and budget, the
median and range over seeds of the held-out pushes stood; the default budget of
``train-rl`` is the one with the best median (ties: the smaller budget). The raw rows go
to ``--out`` (JSON), so the table can be redrawn without training again.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

BUDGETS = {
    "ppo": (250_000, 500_000, 1_000_000, 1_500_000),
    "sac": (200_000, 300_000, 400_000, 500_000, 600_000),
}


def train_and_score(algorithm: str, seed: int, budgets: tuple[int, ...]) -> list[dict]:
    """Train one agent to ``max(budgets)`` steps, scoring it at each budget."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from posture_gym import rl
    from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH
    from posture_gym.tuning import score

    torch.set_num_threads(1)
    rows: list[dict] = []
    started = time.perf_counter()

    class ScoreAt(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.pending = sorted(budgets)

        def _on_step(self) -> bool:
            if self.pending and self.num_timesteps >= self.pending[0]:
                budget = self.pending.pop(0)
                model_held, _, _ = score(self.model, HELD_OUT_PUSHES)
                twin_held, _, _ = score(self.model, HELD_OUT_PUSHES, simulator="mujoco")
                paper, _, _ = score(self.model, [PAPER_PUSH])
                stood = ~model_held.fell
                rows.append(
                    {
                        "algorithm": algorithm,
                        "seed": seed,
                        "budget": budget,
                        "held_out_model": int(stood.sum()),
                        "held_out_twin": int((~twin_held.fell).sum()),
                        "paper_push_stands": bool(~paper.fell[0]),
                        "f2_median": float(np.median(model_held.f2[stood])) if stood.any() else None,
                        "f3_median": float(np.median(model_held.f3[stood])) if stood.any() else None,
                        "seconds": time.perf_counter() - started,
                    }
                )
            return bool(self.pending)

    cls, kwargs, n_envs = rl.ALGORITHMS[algorithm]
    env = rl.make_training_env(n_envs, seed)
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    model.learn(total_timesteps=max(budgets), callback=ScoreAt())
    env.close()
    return rows


def table(rows: list[dict]) -> str:
    lines = [
        "| agent | budget | seeds | held-out stood, model: median [range] | twin: median [range] "
        "| paper's push stood |",
        "|---|---|---|---|---|---|",
    ]
    best: dict[str, tuple[float, int]] = {}
    for algorithm in BUDGETS:
        for budget in BUDGETS[algorithm]:
            sel = [r for r in rows if r["algorithm"] == algorithm and r["budget"] == budget]
            if not sel:
                continue
            model = np.array([r["held_out_model"] for r in sel])
            twin = np.array([r["held_out_twin"] for r in sel])
            paper = sum(r["paper_push_stands"] for r in sel)
            lines.append(
                f"| {algorithm.upper()} | {budget // 1000}k | {len(sel)} | "
                f"{np.median(model):g} [{model.min()}-{model.max()}] | "
                f"{np.median(twin):g} [{twin.min()}-{twin.max()}] | {paper}/{len(sel)} |"
            )
            key = (float(np.median(model)), -budget)
            if algorithm not in best or key > (best[algorithm][0], -best[algorithm][1]):
                best[algorithm] = (float(np.median(model)), budget)
    for algorithm, (median, budget) in best.items():
        lines.append(f"\nbest median for {algorithm.upper()}: {median:g}/10 at {budget // 1000}k steps")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--algorithms", nargs="+", choices=sorted(BUDGETS), default=sorted(BUDGETS))
    parser.add_argument("--out", type=Path, default=Path("benchmarks/rl_seeds.json"))
    parser.add_argument("--table-only", action="store_true", help="redraw the table from --out")
    parser.add_argument(
        "--sac-max-steps",
        type=int,
        default=None,
        help="train the SAC agents not yet in --out only up to this budget (at 600k steps takes "
        "about 40 min of one core here): the table then says how many seeds stand behind each row",
    )
    args = parser.parse_args()
    if args.seeds < 1 or args.workers < 1:
        parser.error("--seeds and --workers must be >= 1")
    if args.table_only:
        print(table(json.loads(args.out.read_text())))
        return

    from posture_gym.cluster import dask_client, run_tasks

    done: list[dict] = json.loads(args.out.read_text()) if args.out.is_file() else []
    finished = {(r["algorithm"], r["seed"]) for r in done}
    tasks = {
        f"{algorithm}-{seed}": (
            train_and_score,
            algorithm,
            seed,
            tuple(b for b in BUDGETS[algorithm] if algorithm != "sac" or b <= (args.sac_max_steps or b)),
        )
        for algorithm in sorted(args.algorithms, key=lambda a: a != "sac")  # longest first
        for seed in range(args.seeds)
        if (algorithm, seed) not in finished
    }
    started = time.perf_counter()
    with dask_client(workers=args.workers) as client:
        for _key, rows in run_tasks(client, tasks, desc="agents"):
            done.extend(rows)
            args.out.write_text(json.dumps(done, indent=1) + "\n")  # resumable per agent
    print(f"{len(tasks)} agents trained in {time.perf_counter() - started:.0f} s on {args.workers} workers\n")
    print(table(done))


if __name__ == "__main__":
    main()
