"""A train-rl run killed with SIGKILL half-way and resumed, scored as an uninterrupted one is.

    python benchmarks/rl_resume.py [--algorithm ppo] [--steps 1000000] [--seed 0] [--out out/rl_resume]

Starts ``posture-gym train-rl`` in a subprocess, SIGKILLs it once a checkpoint past half
of ``--steps`` exists, runs ``train-rl --resume`` to the same total, and scores the
resumed agent on the ten held-out pushes in the chain model and in the MuJoCo twin and
on the paper's push, as ``benchmarks/rl_seeds.py`` scores the uninterrupted agents of
five seeds: the resumed agent's numbers are to lie within their spread.
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithm", choices=("ppo", "sac"), default="ppo")
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/rl_resume"))
    args = parser.parse_args()
    if args.steps < 2:
        parser.error("--steps must be >= 2")
    shutil.rmtree(args.out, ignore_errors=True)
    argv = [
        sys.executable, "-m", "posture_gym", "train-rl", "--algorithm", args.algorithm,
        "--steps", str(args.steps), "--seed", str(args.seed), "--out", str(args.out),
        "--checkpoint-every", str(max(1, args.steps // 10)),
    ]  # fmt: skip
    record = args.out / f"{args.algorithm}.checkpoint.json"
    started = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    done = 0
    while proc.poll() is None:
        time.sleep(1.0)
        if record.is_file():
            try:
                done = int(json.loads(record.read_text()).get("num_timesteps", 0))
            except (ValueError, OSError):
                continue  # being replaced: read it next time
            if done >= args.steps // 2:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                break
    if proc.returncode != -signal.SIGKILL:
        sys.exit(f"the run ended (exit {proc.returncode}) before a checkpoint past half-way: lower --steps")
    print(f"killed with SIGKILL at the checkpoint of {done} steps, {time.perf_counter() - started:.0f} s in")
    resumed = subprocess.run([*argv, "--resume"], capture_output=True, text=True)
    if resumed.returncode:
        sys.exit(resumed.stderr)
    print(resumed.stdout.strip())
    print(f"killed and resumed in {time.perf_counter() - started:.0f} s")

    from posture_gym import rl
    from posture_gym.push import HELD_OUT_PUSHES, PAPER_PUSH
    from posture_gym.tuning import score

    agent = rl.load_agent(args.out / f"{args.algorithm}.zip")
    model_held, _, _ = score(agent, HELD_OUT_PUSHES)
    twin_held, _, _ = score(agent, HELD_OUT_PUSHES, simulator="mujoco")
    paper, _, _ = score(agent, [PAPER_PUSH])
    row = [
        f"resumed {args.algorithm.upper()}, seed {args.seed}",
        f"{args.steps // 1000}k",
        f"total steps {agent.num_timesteps}",
        f"held-out stood, model {int((~model_held.fell).sum())}/10",
        f"twin {int((~twin_held.fell).sum())}/10",
        f"paper's push stood {not bool(paper.fell[0])}",
    ]
    print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
