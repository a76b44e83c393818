"""How large a push replanning controllers stand on the real foot, with and without a push observer.

    python benchmarks/mpc_envelope.py [--observer-gains 0.1 ...] [--push-modes actuated unactuated]
        [--picks docs/reproduction/run.json] [--step 2] [--off-design] [--workers 2]
        [--out benchmarks/mpc_envelope.json]

For ``MPCPolicy()`` without its push observer (``observer=None``) and with a
:class:`~posture_gym.control.observer.PushObserver` of each gain (0.5: as it comes), in the MuJoCo twin
(``FourLinkImpulseMuJoCo-v0``: box foot, contact, the stand test of the env), on a grid of
pushes at the shoulder: 0.5 s forces every ``--step`` N from 10 N, and instantaneous
impulses every ``--step`` / 2 N s from 5 N s, each episode 5 s. A bisection assumes that
a controller which stands on a push stands on every smaller one; a grid shows whether it
does. Prints, per controller, reading and kind, the envelope (the largest push below
which every push of the grid stood) and the largest push stood at all, beside the
ankle strategy's capture-point bound ``m toe sqrt(g / z)``
(:func:`posture_gym.tuning.envelope.capture_impulse`: 39.2 N s, a 0.5 s force of 78.4 N),
and the replanning time of the controller over all its episodes. ``--picks RUN``: also the
feasible experiment's four PSSA picks of a run record as one-shot plans
(:func:`posture_gym.tuning.load_policy`; in the actuated reading each plans once, from
upright before the push).

``--off-design``: the 0.5 s force envelope in the actuated reading also on a floor of
friction 0.6 and 1.0 (nominal 0.8), with contacts of 20 ms (``solref``; nominal 5 ms) and
on robots whose masses are 10 % lighter or heavier than the controller plans with, and
pushed backward (its envelope in magnitudes, beside the heel's ankle-strategy estimate).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

DURATION = 0.5


CONDITIONS = {
    "nominal": {},
    "friction 0.6": {"twin": {"friction": 0.6}},
    "friction 1.0": {"twin": {"friction": 1.0}},
    "contact 20 ms": {"twin": {"contact_time": 0.02}},
    "masses -10 %": {"masses": 0.9},
    "masses +10 %": {"masses": 1.1},
    "backward": {"sign": -1.0},
}
"""The conditions of ``--off-design``: the twin's floor and contact, the robot's masses, and
a push backward (towards the heel, 0.1 m behind the ankle against the toe's 0.2 m)."""


def episode_options(condition: str) -> dict[str, Any]:
    """``run_episode`` keyword arguments of a condition."""
    from posture_gym.model import FourLinkModel, PlanarChain
    from posture_gym.twin.mjcf import TwinSettings

    spec = CONDITIONS[condition]
    out: dict[str, Any] = {}
    if "twin" in spec:
        out["twin"] = TwinSettings(**spec["twin"])
    if "masses" in spec:
        nominal = FourLinkModel()
        data = {**nominal.to_dict(), "masses": (nominal.masses * spec["masses"]).tolist()}
        out["model"] = PlanarChain.from_dict(data)
    return out


PICKS = ("Case 1 (belief)", "Case 1 (plausibility)", "Case 2 (belief)", "Case 2 (plausibility)")


def controller(spec: str) -> Any:
    """``mpc:none``, ``mpc:<gain>`` (MPCPolicy() with a push observer of that gain) or
    ``pick:<run>|<pick>`` (a feasible pick of a run record, one-shot)."""
    kind, _, rest = spec.partition(":")
    if kind == "pick":
        from posture_gym.tuning import load_policy

        run, pick = rest.split("|")
        return load_policy(run, pick, "feasible")
    from posture_gym.control import MPCPolicy, PushObserver

    return MPCPolicy(observer=None if rest == "none" else PushObserver(gain=float(rest)))


def stands(policy: Any, push: dict[str, float], push_mode: str, options: dict[str, Any]) -> bool:
    from posture_gym.objectives import evaluate
    from posture_gym.tuning.scoring import run_episode

    traj, _, fell = run_episode(policy, push=push, simulator="mujoco", push_mode=push_mode, **options)
    return not (fell or bool(evaluate(traj, options.get("model", policy.model)).fell[0]))


def grid(kind: str, step: float, high: float) -> np.ndarray:
    return np.arange(10.0, high + 1e-9, step) if kind == "force" else np.arange(5.0, high + 1e-9, step / 2)


def task(
    spec: str, push_mode: str, kind: str, step: float, high: float, condition: str = "nominal"
) -> dict[str, Any]:
    """Every push of the grid, smallest first; stops after three falls in a row."""
    policy = controller(spec)
    options = episode_options(condition)
    started = time.perf_counter()
    stood: list[float] = []
    fell: list[float] = []
    in_a_row = 0
    sign = CONDITIONS[condition].get("sign", 1.0)
    for size in grid(kind, step, high):
        push = {"force": sign * size, "duration": DURATION} if kind == "force" else {"impulse": size}
        ok = stands(policy, push, push_mode, options)
        (stood if ok else fell).append(float(size))
        in_a_row = 0 if ok else in_a_row + 1
        if in_a_row == 3:
            break
    first_fall = min(fell, default=np.inf)
    envelope = max((s for s in stood if s < first_fall), default=0.0)
    timing = getattr(policy, "timing", None)
    t = timing() if callable(timing) else None
    return {
        "controller": name(spec),
        "push_mode": push_mode,
        "kind": kind,
        "condition": condition,
        "envelope": envelope,
        "largest_stood": max(stood, default=0.0),
        "capped": not fell,  # stood on the whole grid: the envelope is at least its top
        "stood": stood,
        "fell": fell,
        "replan_ms": None if t is None else {k: 1e3 * t[k] for k in ("median", "p99", "worst")},
        "seconds": time.perf_counter() - started,
    }


def bound() -> float:
    from posture_gym.tuning.envelope import capture_impulse
    from posture_gym.tuning.problem import PostureProblem

    return capture_impulse(PostureProblem())


def ankle_force_bound(duration: float = DURATION, backward: bool = False) -> float:
    """A linear-inverted-pendulum estimate of the largest force at the push point, held for
    ``duration``, that an ankle strategy stands on: the centre of pressure at the toe (the
    heel, ``backward``) from the start, no hip motion. With ``w = sqrt(g / z)`` the centre of mass obeys
    ``x'' = w^2 (x - toe) + F h / (m z)`` during the push and is captured after it while
    ``x + x' / w <= toe``, which holds for ``F h / (m g) <= toe e^(wT) / (e^(wT) - 1)``."""
    import math

    from posture_gym.model import FourLinkModel

    model = FourLinkModel()
    z = float(model.com(model.upright_q)[1])
    h = float(model.push_point(model.upright_q)[1])
    grow = math.exp(math.sqrt(model.gravity / z) * duration)
    edge = model.foot_heel if backward else model.foot_toe
    return edge * grow / (grow - 1) * model.total_mass * model.gravity / h


def name(spec: str) -> str:
    from posture_gym.control.mpc import DEFAULT_OBSERVER

    kind, _, rest = spec.partition(":")
    if kind == "pick":
        return f"feasible {rest.split('|')[1]}, one-shot"
    if rest == "none":
        return "MPCPolicy(observer=None)"
    if float(rest) == DEFAULT_OBSERVER.gain:
        return "MPCPolicy()"
    return f"MPCPolicy(observer=PushObserver(gain={float(rest):g}))"


def table(rows: list[dict[str, Any]], capture: float) -> str:
    lines = [
        f"capture-point bound of an ankle strategy: {capture:.1f} N s (a {DURATION:g} s force of "
        f"{capture / DURATION:.1f} N); the linear-inverted-pendulum estimate of an ankle strategy "
        f"against a {DURATION:g} s force at the push point: {ankle_force_bound():.1f} N "
        f"({ankle_force_bound(backward=True):.1f} N backward)",
        "",
        "| controller | reading | push | condition | envelope (twin) | as impulse (N s) | largest stood | "
        "replan median / p99 (ms) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        unit = "N" if r["kind"] == "force" else "N s"
        impulse = r["envelope"] * (DURATION if r["kind"] == "force" else 1.0)
        ms = r["replan_ms"] or {"median": float("nan"), "p99": float("nan")}
        lines.append(
            f"| {r['controller']} | {r['push_mode']} | {r['kind']} | {r['condition']} | "
            f"{'>= ' if r.get('capped') else ''}{r['envelope']:g} {unit} | {impulse:.1f} | "
            f"{r['largest_stood']:g} {unit} | "
            f"{ms['median']:.2f} / {ms['p99']:.2f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observer-gains", nargs="*", type=float, default=[0.5])
    parser.add_argument("--push-modes", nargs="*", default=["actuated", "unactuated"])
    parser.add_argument("--step", type=float, default=2.0, help="the force grid's step (N)")
    parser.add_argument("--high", type=float, default=120.0, help="the largest force of the grid (N)")
    parser.add_argument("--picks", type=Path, default=None, help="a run record: its feasible picks, one-shot")
    parser.add_argument("--off-design", action="store_true", help="also the actuated force envelope off it")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/mpc_envelope.json"))
    args = parser.parse_args()
    if not (0 < args.step < args.high < 1e4) or args.high <= 10 or args.workers < 1:
        parser.error("--step must be > 0, --high in (10, 1e4) and above --step, --workers >= 1")
    if args.off_design and "actuated" not in args.push_modes:
        parser.error("--off-design measures the actuated reading: include it in --push-modes")
    if args.picks is not None:  # fail now, not after the MPC tasks
        from posture_gym.tuning.runs import RunRecord

        try:
            RunRecord.load(args.picks).problem("feasible")
        except (OSError, ValueError) as error:
            parser.error(f"--picks: {error}")
    bad = sorted(set(args.push_modes) - {"actuated", "unactuated"})
    if bad or any(not 0 < g <= 1 for g in args.observer_gains):
        parser.error("--push-modes are 'actuated' and/or 'unactuated'; --observer-gains lie in (0, 1]")
    started = time.perf_counter()
    specs = ["mpc:none", *(f"mpc:{g!r}" for g in args.observer_gains)]
    specs += [f"pick:{args.picks}|{pick}" for pick in PICKS] if args.picks is not None else []
    with ProcessPoolExecutor(args.workers) as pool:
        jobs = [
            pool.submit(task, g, mode, kind, args.step, args.high if kind == "force" else args.high / 2)
            for g in specs
            for mode in args.push_modes
            for kind in ("force", "impulse")
        ]
        if args.off_design:
            jobs += [
                pool.submit(task, g, "actuated", "force", args.step, args.high, c)
                for g in specs
                for c in list(CONDITIONS)[1:]
            ]
        rows = [j.result() for j in jobs]
    capture = bound()
    seconds = time.perf_counter() - started
    record = {
        "capture_impulse": capture,
        "ankle_force_bound": ankle_force_bound(),
        "ankle_force_bound_backward": ankle_force_bound(backward=True),
        "rows": rows,
    }
    args.out.write_text(json.dumps({**record, "seconds": seconds}, indent=1))
    print(table(rows, capture))
    print(f"{len(rows)} tasks in {seconds:.0f} s on {args.workers} workers; wrote {args.out}")


if __name__ == "__main__":
    main()
