"""Can any controller stand on the held-out pushes in the paper's reading on the real foot?

    python benchmarks/twin_open_loop_bound.py [--method open-loop | receding] [--seconds 1.5]
        [--samples 256] [--iterations 30 | 3] [--horizon 1.0] [--commit 5] [--tip-deg 10]
        [--pushes 0 1 ...]
        [--out benchmarks/twin_<method>_bound.json] [--torques-out found.npz]

In the paper's reading the joints are limp while the push lasts and the controller starts
from the state the push leaves. The MuJoCo twin is deterministic, so from that state no
feedback controller does better than the best open-loop torque sequence: if no sequence
keeps the robot standing (the env's fall test: the chain's joints, speeds and centre of
mass, no link on the floor, the foot neither tipped past 10 degrees nor slid 2 cm) for
``--seconds``, no controller stands on that push. Two searches look for such a sequence in
the twin's own physics (contacts, foot and all; ``--samples`` robots in one MuJoCo model
a rollout), torques within the limits, as splines with knots every 0.1 s:

* ``open-loop``: the cross-entropy method over the whole sequence, around the torques
  ``MPCPolicy()`` applied on that push (the first sample is those torques unchanged), then
  from no torque at all;
* ``receding``: predictive sampling (MuJoCo MPC's sampling planner) with the twin as its
  own, perfect model: every ``--commit`` control steps, ``--samples`` splines over
  ``--horizon`` seconds around the last best one, ``--iterations`` rounds with the noise
  halved each round, the best committed. Not a real-time controller (seconds of
  computing a replan): an existence search. ``--tip-deg`` asks its rollouts for a foot
  that tips less than the env's 10 degrees (about 1: flat, as the contact constraints ask).

It reports per held-out push the longest time standing that the search found (and, for
``receding``, the sequence replayed in ``FourLinkImpulseMuJoCo-v0`` itself: time stood,
largest foot pitch, smallest CoP margin, f2, and how far the joints are from upright in
the last second). A search that fails is evidence, not proof; one that succeeds proves
the push standable for that long, by the env's fall test. Each push's row is written to
``--out`` as soon as it is done.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

KNOT = 0.1  # s between the torque knots
DT = 0.01  # s, the env's control step (checked against it in start_of)


def start_of(push: Any) -> tuple[Any, np.ndarray, np.ndarray]:
    """The env after the push (the paper's reading) and the twin's qpos and qvel there."""
    import gymnasium as gym

    import posture_gym  # noqa: F401  (registers the envs)

    env = gym.make("FourLinkImpulseMuJoCo-v0", push=push.to_dict()).unwrapped
    if abs(env.dt - DT) > 1e-12:
        raise RuntimeError(f"the env's control step is {env.dt} s, this script assumes {DT} s")
    env.reset(seed=0)
    return env, env.twin.data.qpos.copy(), env.twin.data.qvel.copy()


def torque_limits(env: Any) -> np.ndarray:
    """Each joint's torque limit (n,) of ``env``'s robot."""
    return np.broadcast_to(np.asarray(env.model.torque_limits, dtype=float), (env.model.n,)).copy()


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
    """``samples`` copies of the robot in one twin, each started at the post-push state
    (or at a state of one copy that :meth:`standing_steps` recorded). The copies share one
    MuJoCo solve, so a copy ends within about 1e-9 rad of where a model of that robot alone
    takes it, not bit for bit: the times reported come from a one-robot replay and the env."""

    def __init__(
        self, env: Any, qpos: np.ndarray, qvel: np.ndarray, samples: int, tip_deg: float | None = None
    ) -> None:
        from posture_gym.twin.foot import TIP_DEG
        from posture_gym.twin.simulator import MuJoCoTwin

        self.env, self.samples = env, samples
        self.tip_deg = TIP_DEG if tip_deg is None else tip_deg  # the fall test's tip, or stricter
        self.twin = MuJoCoTwin(env.model, env.twin.settings, copies=samples)
        one = env.twin
        self._from = np.concatenate([one._root_qpos[0], one._qpos[0]])
        self._from_v = np.concatenate([one._root_qvel[0], one._qvel[0]])
        self._to = np.concatenate([self.twin._root_qpos, self.twin._qpos], axis=1)
        self._to_v = np.concatenate([self.twin._root_qvel, self.twin._qvel], axis=1)
        self.qpos, self.qvel = qpos[self._from], qvel[self._from_v]
        self.start_x = float(qpos[one._root_qpos[0, 0]])
        self.unstable = 0  # rollouts in which MuJoCo reset the model (every copy then counts as fallen)

    def standing_steps(
        self, torques: np.ndarray, start: tuple[np.ndarray, np.ndarray] | None = None, keep: int = 0
    ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """How many control steps each sequence (samples, steps, n) stands from ``start``
        (a ``(qpos, qvel)`` of one robot, default the post-push state), a posture cost to
        break ties (samples,), and every robot's ``(qpos, qvel)`` after ``keep`` steps."""
        import mujoco

        from posture_gym.task import standing
        from posture_gym.twin.foot import foot_events

        twin, env = self.twin, self.env
        qpos, qvel = (self.qpos, self.qvel) if start is None else start
        mujoco.mj_resetData(twin.model, twin.data)
        twin.data.qpos[self._to] = qpos
        twin.data.qvel[self._to_v] = qvel
        mujoco.mj_forward(twin.model, twin.data)
        steps = torques.shape[1]
        alive = np.ones(self.samples, dtype=bool)
        stood = np.zeros(self.samples, dtype=np.int64)
        posture = np.zeros(self.samples)
        up = env.model.upright_state
        if not 1 <= keep <= steps and keep != 0:
            raise ValueError(f"keep must be 0 (none) or a step from 1 to {steps}, got {keep}")
        kept = (qpos, qvel)
        for k in range(steps):
            twin.step(torques[:, k], env.dt)
            if twin.unstable:  # MuJoCo reset the whole model: no copy's state is one reached
                self.unstable += 1
                alive[:] = False
                break
            x, pose = twin.chain_state(), twin.foot_pose()
            tipped, slipped = foot_events(pose, self.start_x, self.tip_deg)
            ok = standing(env.model, env.task.limits, x) & ~twin.links_on_floor() & ~tipped & ~slipped
            alive &= ok & np.all(np.isfinite(x), axis=1)
            stood += alive
            posture += np.where(alive, ((x - up) ** 2).sum(axis=1), 0.0)
            if k + 1 == keep:
                kept = (twin.data.qpos[self._to].copy(), twin.data.qvel[self._to_v].copy())
        return stood, posture, kept


def knot_expansion(seconds: float, steps: int, dt: float) -> Any:
    """``expand(base, params, high)``, the torques of every sample at each of ``steps``
    control steps (samples, steps, n): ``base`` (steps, n) plus offsets at knots every
    :data:`KNOT` seconds (samples, knots, n), linear between knots (``np.interp``'s formula
    for all samples at once, held past the last knot), within ``high``; and the knots' times."""
    if seconds <= KNOT:
        raise ValueError(f"a spline needs more than one knot interval ({KNOT} s), got {seconds} s")
    knots = np.arange(0.0, seconds + 1e-9, KNOT)
    t = np.minimum(np.arange(steps) * dt, knots[-1])
    left = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)  # each step's knot
    span, offset = (knots[left + 1] - knots[left])[None, :, None], (t - knots[left])[None, :, None]

    def expand(base: np.ndarray, params: np.ndarray, high: np.ndarray) -> np.ndarray:
        slope = (params[:, left + 1] - params[:, left]) / span
        return np.clip(base[None] + slope * offset + params[:, left], -high, high)

    return expand, knots


def search(push: Any, seconds: float, samples: int, iterations: int, seed: int) -> dict[str, Any]:
    env, qpos, qvel = start_of(push)
    steps = round(seconds / env.dt)
    high = torque_limits(env)
    seeded, mpc_stood = mpc_torques(push, steps)
    rollouts = Rollouts(env, qpos, qvel, samples)
    expansion, knots = knot_expansion(seconds, steps, env.dt)

    def expand(base: np.ndarray, params: np.ndarray) -> np.ndarray:  # (S, knots, n) -> (S, steps, n)
        return expansion(base, params, high)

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
            stood, posture, _ = rollouts.standing_steps(expand(base, params))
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


def receding(
    push: Any,
    seconds: float,
    samples: int,
    iterations: int,
    seed: int,
    horizon: float,
    commit: int,
    tip_deg: float | None = None,
) -> dict[str, Any]:
    """Predictive sampling (MuJoCo MPC's sampling planner) with the twin as its own, perfect
    model: every ``commit`` control steps, from the state reached, ``samples`` torque
    splines around the last best one (shifted by the steps committed) are rolled out over
    ``horizon`` seconds, ``iterations`` rounds with the noise halved each round; the best
    (longest standing, then nearest upright) is committed for ``commit`` steps. The torques
    committed are replayed end to end from the post-push state to give the time stood.
    ``tip_deg`` counts a foot pitched past it as fallen (default the env's 10 degrees; a
    degree or so asks for a foot that stays flat, as the contact constraints do)."""
    env, qpos, qvel = start_of(push)
    n, steps, H = env.model.n, round(seconds / env.dt), round(horizon / env.dt)
    high = torque_limits(env)
    rollouts = Rollouts(env, qpos, qvel, samples, tip_deg)
    expansion, knots = knot_expansion(horizon, H, env.dt)
    zero, nominal = np.zeros((H, n)), np.zeros((len(knots), n))
    rng = np.random.default_rng(seed)
    state, applied, replans = (rollouts.qpos, rollouts.qvel), [], 0
    started = time.perf_counter()
    while len(applied) < steps:
        best = nominal
        for round_ in range(iterations):
            noise = 0.3 * high * 0.5**round_ * rng.normal(size=(samples, *best.shape))
            params = np.clip(best + noise, -high, high)  # knots within the limits: the plan scored
            params[0] = best
            torques = expansion(zero, params, high)
            stood, posture, kept = rollouts.standing_steps(torques, state, keep=commit)
            i = np.lexsort((posture, -stood))[0]
            best, chosen, chosen_stood = params[i].copy(), torques[i], stood[i]
            chosen_state = (kept[0][i], kept[1][i])
        replans += 1
        applied.extend(chosen[:commit])
        if chosen_stood < commit:  # no sample stays up through the steps to commit: fallen
            break
        state = chosen_state
        shifted = knots + commit * env.dt
        nominal = np.stack([np.interp(shifted, knots, best[:, j]) for j in range(n)], axis=1)
    check = Rollouts(env, qpos, qvel, 1, tip_deg)
    found = np.array(applied[:steps])
    stood, _, _ = check.standing_steps(found[None])
    return {
        "push": push.label(),
        "seconds": seconds,
        "search_stood_s": int(stood[0]) * env.dt,
        "standable_for_seconds": int(stood[0]) == steps,
        "replans": replans,
        "unstable_rollouts": rollouts.unstable + check.unstable,
        "noisy_replays_stood": noisy_replays(env, qpos, qvel, found, int(stood[0]), tip_deg),
        "search_seconds": time.perf_counter() - started,
        "torques": found,
    }


NOISE = (1e-3, 0.1)  # N m, the torque noise of the margin check
NOISY_REPLAYS = 20


def noisy_replays(
    env: Any, qpos: np.ndarray, qvel: np.ndarray, torques: np.ndarray, stood: int, tip_deg: Any
) -> dict[str, int]:
    """The sequence's margin: of :data:`NOISY_REPLAYS` open-loop replays with Gaussian torque
    noise of each size in :data:`NOISE` (seeded), how many stand the ``stood`` steps it does (an
    open-loop sequence with no margin says the push is standable, not that a controller
    that senses no better than the twin's numerics would stand on it)."""
    rollouts = Rollouts(env, qpos, qvel, NOISY_REPLAYS, tip_deg)
    rng, out = np.random.default_rng(0), {}
    for sigma in NOISE:
        noisy = torques[None] + sigma * rng.normal(size=(NOISY_REPLAYS, *torques.shape))
        replayed, _, _ = rollouts.standing_steps(noisy)
        out[f"{sigma:g} N m"] = int((replayed >= stood).sum())
    return out


def replay_in_env(push: Any, torques: np.ndarray, seconds: float | None = None) -> dict[str, Any]:
    """``torques`` (steps, n) replayed in ``FourLinkImpulseMuJoCo-v0`` from its reset (the
    env's own fall test): the time stood (``env_fell``: whether the env ended it before the
    torques ran out), the largest foot pitch (degrees), the smallest CoP margin while
    standing (m), f2 (the sum over joints of ``|tau|``, averaged over the steps stood) and,
    if it stood all of ``seconds`` (default the torques' length), over its last second:
    how near upright it came (the least over time of the largest joint's distance from
    upright, degrees) and each joint's angle range (degrees); None where there is nothing
    to measure."""
    env, _, _ = start_of(push)
    scale, high = np.asarray(env.action_space.high, dtype=float), torque_limits(env)
    pitch, margin, angles, stood, fell = [], [], [], 0, False
    for tau in torques:
        obs, _, fell, _, info = env.step((np.clip(tau, -high, high) / high * scale).astype(np.float32))
        if fell:
            break
        stood += 1
        pitch.append(abs(info["foot"][2]))
        margin.append(info["cop_margin"])
        angles.append(env.twin.chain_state()[0, : env.model.n])
    last, whole = round(1.0 / env.dt), len(torques) if seconds is None else round(seconds / env.dt)
    end = np.rad2deg(np.array(angles[-last:])) if stood == whole and stood >= last else None
    up = np.rad2deg(env.model.upright_q)
    ranges = None if end is None else np.c_[end.min(axis=0), end.max(axis=0)].round(1).tolist()
    return {  # None where there is nothing to measure (strict JSON has no NaN)
        "env_stood_s": stood * env.dt,
        "env_fell": bool(fell),
        "max_foot_pitch_deg": float(np.rad2deg(max(pitch))) if pitch else None,
        "min_cop_margin_m": float(np.nanmin(margin)) if np.isfinite(margin).any() else None,
        "f2": float(np.abs(torques[:stood]).sum(axis=1).mean()) if stood else None,
        "last_second_nearest_upright_deg": None if end is None else float(np.abs(end - up).max(axis=1).min()),
        "last_second_joint_ranges_deg": ranges,
    }


RECEDING_ONLY = {"horizon": 1.0, "commit": 5, "tip_deg": None, "torques_out": None}


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace, pushes: int) -> None:
    """Every argument checked before the long work: one line and exit 2 for a bad one."""
    if not (KNOT < args.seconds <= 60) or args.samples < 8 or args.iterations < 1 or args.seed < 0:
        parser.error(f"--seconds must be in ({KNOT}, 60], --samples >= 8, --iterations >= 1, --seed >= 0")
    if not args.pushes or any(not 0 <= i < pushes for i in args.pushes):
        parser.error(f"--pushes are one or more indices 0-{pushes - 1} of HELD_OUT_PUSHES")
    if len(set(args.pushes)) < len(args.pushes):
        parser.error(f"--pushes names a push twice: {args.pushes}")
    if args.method == "receding":
        if not KNOT < args.horizon <= args.seconds:
            parser.error(f"--horizon must be in ({KNOT}, --seconds] s, got {args.horizon}")
        if not 1 <= args.commit <= round(args.horizon / DT):
            parser.error(
                f"--commit must be 1 to the horizon's {round(args.horizon / DT)} steps, got {args.commit}"
            )
        if args.tip_deg is not None and not 0 < args.tip_deg <= 10:
            parser.error("--tip-deg must be in (0, 10] degrees (10: the env's own tip test)")
        if args.torques_out is not None and args.torques_out.suffix != ".npz":
            parser.error(f"--torques-out must end in .npz (numpy would add it), got {args.torques_out}")
    else:
        given = [k for k, default in RECEDING_ONLY.items() if getattr(args, k) != default]
        if given:
            parser.error(f"--{given[0].replace('_', '-')} is for --method receding only")
    for path in (args.out, args.torques_out):
        if path is not None and not writable(path):
            parser.error(f"cannot write {path}")


def writable(path: Path) -> bool:
    """Whether ``path`` can be written (tried: as root, permission bits say little), leaving
    nothing behind that was not there."""
    existed = path.exists()
    try:
        with open(path, "a"):
            pass
    except OSError:
        return False
    if not existed:
        path.unlink()
    return True


def main() -> None:
    from posture_gym.push import HELD_OUT_PUSHES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", choices=("open-loop", "receding"), default="open-loop")
    parser.add_argument("--seconds", type=float, default=1.5)
    parser.add_argument("--samples", type=int, default=256)
    parser.add_argument("--iterations", type=int, default=None, help="default 30 open-loop, 3 receding")
    parser.add_argument("--horizon", type=float, default=1.0, help="receding: seconds planned ahead")
    parser.add_argument("--commit", type=int, default=5, help="receding: control steps between replans")
    parser.add_argument("--tip-deg", type=float, default=None, help="receding: a stricter tip test (deg)")
    parser.add_argument("--pushes", type=int, nargs="*", default=list(range(len(HELD_OUT_PUSHES))))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="default benchmarks/twin_<method>_bound.json")
    parser.add_argument("--torques-out", type=Path, default=None, help="receding: the torques found (.npz)")
    args = parser.parse_args()
    receding_search = args.method == "receding"
    if args.iterations is None:
        args.iterations = 3 if receding_search else 30
    args.out = args.out or Path(f"benchmarks/twin_{args.method.replace('-', '_')}_bound.json")
    check_arguments(parser, args, len(HELD_OUT_PUSHES))
    rows, found = [], {}
    print(
        "| held-out push | MPCPolicy() stood (s) | best sequence found stood (s) | replayed in the env (s) "
        "| standable that long |"
    )
    print("|---|---|---|---|---|")
    for i in args.pushes:
        push = HELD_OUT_PUSHES[i]
        if receding_search:
            row = receding(
                push, args.seconds, args.samples, args.iterations, args.seed, args.horizon, args.commit,
                args.tip_deg,
            )  # fmt: skip
        else:
            row = search(push, args.seconds, args.samples, args.iterations, args.seed)
        if "torques" in row:  # kept out of the JSON record, replayed in the env itself
            found[f"push_{i}"] = row.pop("torques")
            row.update(replay_in_env(push, found[f"push_{i}"], args.seconds))
            if args.torques_out is not None:
                np.savez(args.torques_out, **found)
        rows.append(row)
        shown = {k: f"{row[k]:.2f}" if k in row else "-" for k in ("mpc_stood_s", "env_stood_s")}
        print(
            f"| {row['push']} | {shown['mpc_stood_s']} | {row['search_stood_s']:.2f} | "
            f"{shown['env_stood_s']} | {'yes' if row['standable_for_seconds'] else 'not found'} |",
            flush=True,
        )
        record = {
            "settings": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
            "rows": rows,
        }
        args.out.write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
