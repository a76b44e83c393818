"""Can any controller stand on the held-out pushes in the paper's reading on the real foot?

    python benchmarks/twin_open_loop_bound.py [--seconds 1.5] [--samples 256] [--iterations 30]
        [--pushes 0 1 ...] [--out benchmarks/twin_open_loop_bound.json]

In the paper's reading the joints are limp while the push lasts and the controller starts
from the state the push leaves. The MuJoCo twin is deterministic, so from that state no
feedback controller does better than the best open-loop torque sequence: if no sequence
keeps the robot standing (the env's fall test: the chain's joints, speeds and centre of
mass, no link on the floor, the foot neither tipped past 10 degrees nor slid 2 cm) for
``--seconds``, no controller stands on that push. This script searches for such a
sequence with the cross-entropy method in the twin's own physics (contacts, foot and all;
``--samples`` robots in one MuJoCo model per iteration): torques within the limits, the
torques ``MPCPolicy()`` applied on that push plus offsets at knots every 0.1 s (linear in
between; the first sample is those torques unchanged), then offsets from no torque at all.
It reports per held-out push the longest time standing that the
search found, beside ``MPCPolicy()``'s own. A search that fails is evidence, not proof (it
is a local search over 4 torques at 16 knots for the default 1.5 s); one that succeeds proves the push
standable for that long. Each push's row is written to ``--out`` as soon as it is done.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

KNOT = 0.1  # s between the torque knots


def start_of(push: Any) -> tuple[Any, np.ndarray, np.ndarray]:
    """The env after the push (the paper's reading) and the twin's qpos and qvel there."""
    import gymnasium as gym

    import posture_gym  # noqa: F401  (registers the envs)

    env = gym.make("FourLinkImpulseMuJoCo-v0", push=push.to_dict()).unwrapped
    env.reset(seed=0)
    return env, env.twin.data.qpos.copy(), env.twin.data.qvel.copy()


def mpc_torques(push: Any, steps: int) -> tuple[np.ndarray, int]:
    """The torques ``MPCPolicy()`` applies on ``push`` (steps, n; held at its last past a
    fall) and the steps it stood."""
    from posture_gym.control import MPCPolicy

    env, _, _ = start_of(push)
    policy, obs = MPCPolicy(), env.task.observe(env.twin.chain_state()[0])
    torques, state = [], None
    stood = steps
    for k in range(steps):
        action, state = policy.predict(obs, state, k == 0)
        torques.append(action * policy.action_scale)
        obs, _, terminated, _, _ = env.step(action)
        if terminated:  # the state after step k fell: it stood k steps, as Rollouts counts
            stood = k
            break
    out = np.array(torques)
    return np.vstack([out, np.repeat(out[-1:], steps - len(out), axis=0)]), stood


class Rollouts:
    """``samples`` copies of the robot in one twin, each started at the post-push state."""

    def __init__(self, env: Any, qpos: np.ndarray, qvel: np.ndarray, samples: int) -> None:
        from posture_gym.twin.simulator import MuJoCoTwin

        self.env, self.samples = env, samples
        self.twin = MuJoCoTwin(env.model, env.twin.settings, copies=samples)
        one = env.twin
        self._from = np.concatenate([one._root_qpos[0], one._qpos[0]])
        self._from_v = np.concatenate([one._root_qvel[0], one._qvel[0]])
        self._to = np.concatenate([self.twin._root_qpos, self.twin._qpos], axis=1)
        self._to_v = np.concatenate([self.twin._root_qvel, self.twin._qvel], axis=1)
        self.qpos, self.qvel = qpos[self._from], qvel[self._from_v]
        self.start_x = float(qpos[one._root_qpos[0, 0]])

    def standing_steps(self, torques: np.ndarray) -> np.ndarray:
        """How many control steps each sequence (samples, steps, n) stands, and a posture
        cost to break ties (samples,)."""
        import mujoco

        from posture_gym.task import standing
        from posture_gym.twin.foot import SLIP_M, TIP_DEG

        twin, env = self.twin, self.env
        mujoco.mj_resetData(twin.model, twin.data)
        twin.data.qpos[self._to] = self.qpos
        twin.data.qvel[self._to_v] = self.qvel
        mujoco.mj_forward(twin.model, twin.data)
        steps = torques.shape[1]
        alive = np.ones(self.samples, dtype=bool)
        stood = np.zeros(self.samples, dtype=np.int64)
        posture = np.zeros(self.samples)
        up = env.model.upright_state
        for k in range(steps):
            twin.step(torques[:, k], env.dt)
            x, pose = twin.chain_state(), twin.foot_pose()
            ok = standing(env.model, env.task.limits, x) & ~twin.links_on_floor()
            ok &= (np.abs(pose[:, 2]) <= np.deg2rad(TIP_DEG)) & (np.abs(pose[:, 0] - self.start_x) <= SLIP_M)
            alive &= ok & np.all(np.isfinite(x), axis=1)
            stood += alive
            posture += np.where(alive, ((x - up) ** 2).sum(axis=1), 0.0)
        return stood, posture


def search(push: Any, seconds: float, samples: int, iterations: int, seed: int) -> dict[str, Any]:
    env, qpos, qvel = start_of(push)
    steps = round(seconds / env.dt)
    high = np.broadcast_to(np.asarray(env.model.torque_limits, dtype=float), (env.model.n,)).copy()
    seeded, mpc_stood = mpc_torques(push, steps)
    rollouts = Rollouts(env, qpos, qvel, samples)
    knots = np.arange(0.0, seconds + 1e-9, KNOT)
    t = np.minimum(np.arange(steps) * env.dt, knots[-1])  # past the last knot: held, as np.interp does
    left = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)  # each step's knot
    span, offset = (knots[left + 1] - knots[left])[None, :, None], (t - knots[left])[None, :, None]

    def expand(base: np.ndarray, params: np.ndarray) -> np.ndarray:  # (S, knots, n) -> (S, steps, n)
        """``base`` plus the knots' offsets, linear between knots (``np.interp``'s formula,
        all samples at once), within the limits."""
        slope = (params[:, left + 1] - params[:, left]) / span
        return np.clip(base[None] + slope * offset + params[:, left], -high, high)

    rng = np.random.default_rng(seed)
    elite_count = max(4, samples // 16)
    best_stood = -1
    started = time.perf_counter()
    for base in (seeded, np.zeros_like(seeded)):  # around MPCPolicy()'s torques, and from none
        mean, std = np.zeros((len(knots), env.model.n)), np.full((len(knots), env.model.n), 0.5) * high
        best, stood_here = None, -1
        for _ in range(iterations):
            params = mean + std * rng.normal(size=(samples, *mean.shape))
            params[0] = 0.0 if best is None else best  # the base itself, then the best so far
            stood, posture = rollouts.standing_steps(expand(base, params))
            order = np.lexsort((posture, -stood))  # longest standing first, then nearest upright
            if stood[order[0]] >= stood_here:
                best, stood_here = params[order[0]].copy(), int(stood[order[0]])
            elite = params[order[:elite_count]]
            mean, std = elite.mean(axis=0), np.maximum(elite.std(axis=0), 0.02 * high)
            if stood_here == steps:
                break
        best_stood = max(best_stood, stood_here)
        if best_stood == steps:
            break
    return {
        "push": push.label(),
        "seconds": seconds,
        "mpc_stood_s": mpc_stood * env.dt,
        "search_stood_s": best_stood * env.dt,
        "standable_for_seconds": best_stood == steps,
        "search_seconds": time.perf_counter() - started,
    }


def main() -> None:
    from posture_gym.push import HELD_OUT_PUSHES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.5)
    parser.add_argument("--samples", type=int, default=256)
    parser.add_argument("--iterations", type=int, default=30)
    parser.add_argument("--pushes", type=int, nargs="*", default=list(range(len(HELD_OUT_PUSHES))))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/twin_open_loop_bound.json"))
    args = parser.parse_args()
    if not (KNOT < args.seconds <= 60) or args.samples < 8 or args.iterations < 1 or args.seed < 0:
        parser.error(f"--seconds must be in ({KNOT}, 60], --samples >= 8, --iterations >= 1, --seed >= 0")
    if not args.pushes or any(not 0 <= i < len(HELD_OUT_PUSHES) for i in args.pushes):
        parser.error(f"--pushes are one or more indices 0-{len(HELD_OUT_PUSHES) - 1} of HELD_OUT_PUSHES")
    rows = []
    print("| held-out push | MPCPolicy() stood (s) | best sequence found stood (s) | standable that long |")
    print("|---|---|---|---|")
    for i in args.pushes:
        row = search(HELD_OUT_PUSHES[i], args.seconds, args.samples, args.iterations, args.seed)
        rows.append(row)
        print(
            f"| {row['push']} | {row['mpc_stood_s']:.2f} | {row['search_stood_s']:.2f} | "
            f"{'yes' if row['standable_for_seconds'] else 'not found'} |",
            flush=True,
        )
        record = {"settings": vars(args) | {"out": str(args.out)}, "rows": rows}
        args.out.write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
