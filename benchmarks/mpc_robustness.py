"""One-shot plans, replanning controllers and RL agents off the design point, in both push readings.

    python benchmarks/mpc_robustness.py [--run docs/reproduction/run.json] [--robust-run RUN.json]
        [--mpc-run RUN.json] [--models ppo.zip sac.zip] [--observer-gains 0.1 ...] [--workers 2]
        [--only NAME ...] [--out benchmarks/mpc_robustness.json]

Controllers: ``MPCPolicy()`` as it comes, and without its push observer; the feasible
experiment's four PSSA picks of ``--run`` as one-shot ``ILQRPolicy`` plans and the same
weights replanning (``load_mpc_policy``); a robust run's picks (``--robust-run``, e.g. a
run of ``benchmarks/robust_seeds.py``); the MPC experiment's picks replanning as tuned
(``--mpc-run``, a run of ``reproduce --mpc``); ``MPCPolicy()`` with a push observer of
each gain of ``--observer-gains`` (:class:`~posture_gym.control.observer.PushObserver`);
any SB3 agents (``--models``, scored in the reading each was trained in if its file name
holds ``actuated``, else in both). Conditions, each scored in the chain model and the
MuJoCo twin, in both push readings (the joints unactuated during a force push, the
paper's; or the controller acting in it):

* ``held-out``: the ten held-out pushes (``HELD_OUT_PUSHES``);
* ``masses/lengths``: the paper's push on the robot with its masses, or lengths, 10 %
  lighter and heavier (shorter and longer); the controllers plan for the nominal robot;
* ``contact``: the paper's push on a floor of friction 0.6 and 1.0, contact time constants
  (``solref``) of 10 and 20 ms (the twin; in the model the same as the nominal push);
* ``sensors``: the paper's push with sensor noise on what the controller sees (0.005 rad,
  0.05 rad/s, seed 0) and a torque delay of one and of two steps;
* ``start``: the paper's push from a start 0.002 rad and 0.01 rad/s off upright at the ankle.

One task per (controller, reading, simulator), over ``--workers`` processes. Writes the
episodes stood per condition and the median f2 and f3 of the stood episodes to ``--out``
(with ``--only``, into the controllers already there) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

PAPER = {"force": 20.0, "duration": 0.5}
START = np.array([np.pi / 2 + 0.002, 0.0, 0.0, np.pi, 0.01, 0.0, 0.0, 0.0])
PICKS = ("Case 1 (belief)", "Case 1 (plausibility)", "Case 2 (belief)", "Case 2 (plausibility)")


def conditions(simulator: str) -> dict[str, list[dict[str, Any]]]:
    """Each condition's episodes as ``run_episode`` keyword arguments."""
    from posture_gym.model import FourLinkModel
    from posture_gym.push import HELD_OUT_PUSHES
    from posture_gym.twin.mjcf import TwinSettings

    nominal = FourLinkModel()
    robots = [replace_chain(nominal, masses=nominal.masses * f) for f in (0.9, 1.1)] + [
        replace_chain(nominal, lengths=nominal.lengths * f) for f in (0.9, 1.1)
    ]
    out = {
        "held-out": [{"push": p} for p in HELD_OUT_PUSHES],
        "masses/lengths": [{"push": PAPER, "model": r} for r in robots],
        "start": [{"push": PAPER, "start": START}],
    }
    if simulator == "mujoco":
        twins = [TwinSettings(friction=f) for f in (0.6, 1.0)]
        twins += [TwinSettings(contact_time=t) for t in (0.01, 0.02)]
        out["contact"] = [{"push": PAPER, "twin": t} for t in twins]
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1.0, (500, 8)) * np.r_[np.full(4, 0.005), np.full(4, 0.05)]
    out["sensors"] = [{"push": PAPER, "sensor_noise": noise}] + [
        {"push": PAPER, "torque_delay": d} for d in (1, 2)
    ]
    return out


def replace_chain(model: Any, **changes: Any) -> Any:
    """The robot with some parameters changed (a :class:`FourLinkModel` rebuilt)."""
    from posture_gym.model import PlanarChain

    data = {**model.to_dict(), **{k: np.asarray(v).tolist() for k, v in changes.items()}}
    return PlanarChain.from_dict(data)


def controller(spec: tuple[str, str, str]) -> Any:
    """Build a controller in the worker: ``(kind, source, name)``."""
    kind, source, name = spec
    if kind == "mpc-default":
        from posture_gym.control import MPCPolicy

        return MPCPolicy()
    if kind == "mpc-observer":  # MPCPolicy() with a push observer of gain ``source`` (or none)
        from posture_gym.control import MPCPolicy, PushObserver

        return MPCPolicy(observer=None if source == "none" else PushObserver(gain=float(source)))
    if kind == "agent":
        from posture_gym.rl.training import load_agent

        return load_agent(Path(source))
    from posture_gym.tuning import load_mpc_policy, load_policy

    experiment, pick = name.split("|")
    load = load_policy if kind == "ilqr" else load_mpc_policy
    return load(source, pick, experiment)


def task(spec: tuple[str, str, str], push_mode: str, simulator: str) -> dict[str, Any]:
    """Every condition's episodes of one controller, reading and simulator."""
    from posture_gym.objectives import evaluate
    from posture_gym.tuning.scoring import run_episode

    policy = controller(spec)
    started = time.perf_counter()
    row: dict[str, Any] = {"push_mode": push_mode, "simulator": simulator}
    for label, episodes in conditions(simulator).items():
        stood, f2, f3 = 0, [], []
        for kwargs in episodes:
            traj, _, fell = run_episode(policy, simulator=simulator, push_mode=push_mode, **kwargs)
            robot = kwargs.get("model")
            obj = evaluate(traj, robot) if robot is not None else evaluate(traj, policy_model(policy))
            if not (fell or obj.fell[0]):
                stood += 1
                f2.append(float(obj.f2[0]))
                f3.append(float(obj.f3[0]))
        row[label] = {
            "stood": stood,
            "of": len(episodes),
            "f2": float(np.median(f2)) if f2 else None,
            "f3": float(np.median(f3)) if f3 else None,
        }
    row["seconds"] = time.perf_counter() - started
    timing = getattr(policy, "timing", None)
    if callable(timing):
        t = timing()
        row["replan_ms"] = {k: 1e3 * t[k] for k in ("median", "p99", "worst")}
    return row


def policy_model(policy: Any) -> Any:
    from posture_gym.model import FourLinkModel

    model = getattr(policy, "model", None)
    return model if hasattr(model, "state_dim") else FourLinkModel()


def specs(args: argparse.Namespace) -> dict[str, tuple[str, str, str]]:
    out: dict[str, tuple[str, str, str]] = {"MPCPolicy()": ("mpc-default", "", "")}
    out["MPCPolicy(observer=None)"] = ("mpc-observer", "none", "")
    for gain in args.observer_gains:
        out[f"MPCPolicy(observer=PushObserver(gain={gain:g}))"] = ("mpc-observer", repr(gain), "")
    for pick in PICKS:
        out[f"feasible {pick}, one-shot"] = ("ilqr", str(args.run), f"feasible|{pick}")
        out[f"feasible {pick}, MPC"] = ("mpc", str(args.run), f"feasible|{pick}")
    if args.robust_run is not None:
        for pick in PICKS:
            out[f"robust {pick}, one-shot"] = ("ilqr", str(args.robust_run), f"robust|{pick}")
    if args.mpc_run is not None:  # the MPC experiment's picks, replanning as they were tuned
        for pick in PICKS:
            out[f"MPC experiment {pick}"] = ("mpc", str(args.mpc_run), f"mpc|{pick}")
    for path in args.models:
        out[Path(path).stem] = ("agent", str(path), "")
    return out


def readings_of(name: str, spec: tuple[str, str, str]) -> list[str]:
    """The readings a controller is scored in: an agent in the one it was trained in."""
    if spec[0] == "agent":
        return ["actuated" if "actuated" in name else "unactuated"]
    return ["unactuated", "actuated"]


def table(results: dict[str, list[dict[str, Any]]]) -> str:
    labels = ["held-out", "masses/lengths", "contact", "sensors", "start"]
    lines = [
        "| controller | reading | simulator | " + " | ".join(labels) + " | median f2 / f3, held-out |",
        "|---|---|---|" + "---|" * len(labels) + "---|",
    ]
    for name, rows in results.items():
        for r in rows:
            cells = [f"{r[k]['stood']}/{r[k]['of']}" if k in r else "-" for k in labels]
            held = r["held-out"]
            spread = f"{held['f2']:.1f} / {held['f3']:.2f}" if held["f2"] is not None else "-"
            head = f"| {name} | {r['push_mode']} | {r['simulator']} | "
            lines.append(head + " | ".join(cells) + f" | {spread} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, default=Path("docs/reproduction/run.json"))
    parser.add_argument("--robust-run", type=Path, default=None)
    parser.add_argument("--mpc-run", type=Path, default=None, help="a run of reproduce --mpc")
    parser.add_argument("--models", nargs="*", default=[])
    parser.add_argument(
        "--observer-gains", nargs="*", type=float, default=[], help="MPCPolicy() with a PushObserver of each"
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=None, help="controller names to score (default all)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/mpc_robustness.json"))
    args = parser.parse_args()
    chosen = specs(args)
    if args.only is not None:
        unknown = sorted(set(args.only) - set(chosen))
        if not args.only or unknown:
            parser.error(f"--only takes names of {sorted(chosen)}; unknown: {unknown or 'none given'}")
        chosen = {k: v for k, v in chosen.items() if k in args.only}
    started = time.perf_counter()
    jobs = []
    with ProcessPoolExecutor(args.workers) as pool:
        for name, spec in chosen.items():
            for mode in readings_of(name, spec):
                for simulator in ("model", "mujoco"):
                    jobs.append((name, pool.submit(task, spec, mode, simulator)))
        results: dict[str, list[dict[str, Any]]] = {}
        for name, job in jobs:
            results.setdefault(name, []).append(job.result())
    seconds = time.perf_counter() - started
    if args.only is not None and args.out.exists():  # re-scored controllers replace their old rows
        results = {**json.loads(args.out.read_text())["results"], **results}
    args.out.write_text(json.dumps({"results": results, "seconds": seconds}, indent=1))
    print(table(results))
    print(f"{len(jobs)} tasks in {seconds:.0f} s on {args.workers} workers; wrote {args.out}")


if __name__ == "__main__":
    main()
