"""``posture-gym train-rl`` and ``posture-gym compare-controllers``: RL agents beside ILQR.

``train-rl --algorithm ppo|sac --steps N`` trains a stable-baselines3 agent on
``FourLinkImpulse-v0`` with randomised pushes (10-30 N for 0.2-0.6 s) on the native
vector env, or with ``--scenarios SET`` on a scenario set's robots, pushes, noise and
delays, and saves it and its learning curve. ``compare-controllers`` scores saved
agents and the PSSA-selected ILQR controllers of a reproduction run (every experiment's:
paper-faithful, feasible, robust) with the same objectives, on the paper's push and on
held-out pushes, in the chain model and in the MuJoCo twin, and draws their
trajectories side by side.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym.cli.common import CliError, dpi_type, output_dir, positive
from posture_gym.figures import new_figure, trajectories
from posture_gym.model import PlanarChain
from posture_gym.policy import ILQRPolicy
from posture_gym.push import PAPER_PUSH
from posture_gym.runs import RunRecord
from posture_gym.scenarios import SCENARIO_SETS
from posture_gym.scoring import HELD_OUT_PUSHES, score

DEFAULT_STEPS = {"ppo": 1_000_000, "sac": 400_000}


def scenario_set_name(value: str) -> str:
    """argparse type: the name of a shipped scenario set."""
    if value not in SCENARIO_SETS:
        raise argparse.ArgumentTypeError(
            f"unknown scenario set {value!r}; choose from {sorted(SCENARIO_SETS)}"
        )
    return value


def _rl() -> Any:
    try:
        from posture_gym import rl
    except ImportError as exc:
        raise CliError(
            f"the RL baselines need the rl extra ({exc.name} is missing): "
            "pip install torch==2.13.0 && pip install 'posture-gym[rl]'"
        ) from None
    return rl


def load_agents(paths: list[str]) -> dict[str, Any]:
    """Saved agents by name (the file's stem, upper case); a missing file, a file that is
    not a PPO or SAC agent, or two agents of one name are a :class:`CliError`."""
    agents: dict[str, Any] = {}
    for path in map(Path, paths):
        if not path.is_file():
            raise CliError(f"no model file at {path}: train one with posture-gym train-rl")
        name = path.stem.upper()
        if name in agents:
            raise CliError(f"two agents named {name} ({path} and another); rename one of the files")
        try:
            agents[name] = _rl().load_agent(path)
        except ValueError as exc:
            raise CliError(str(exc)) from None
    return agents


def cmd_train_rl(args: argparse.Namespace) -> int:
    rl = _rl()
    out = output_dir(args.out)
    steps = args.steps or DEFAULT_STEPS[args.algorithm]
    path = rl.train(args.algorithm, steps, out, seed=args.seed, n_envs=args.n_envs, scenarios=args.scenarios)
    monitor = out / f"{args.algorithm}.monitor.csv"
    x, returns = rl.learning_curve(monitor)
    fig = new_figure(6, 3.5)
    ax = fig.add_subplot()
    ax.plot(x, returns, lw=0.5, color="0.7")
    window = max(1, len(returns) // 50)
    if len(returns) >= window:
        smooth = np.convolve(returns, np.ones(window) / window, mode="valid")
        ax.plot(x[window - 1 :], smooth, color="k", label=f"mean of {window} episodes")
        ax.legend(fontsize=8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    where = "randomised pushes" if args.scenarios is None else f"scenario set {args.scenarios!r}"
    ax.set_title(f"{args.algorithm.upper()} on FourLinkImpulse-v0, {where}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"{args.algorithm}_learning_curve.png")
    tail = returns[-max(1, len(returns) // 10) :].mean() if len(returns) else float("nan")
    name = args.algorithm.upper()
    print(f"trained {name}, {steps} steps: {len(returns)} episodes, final mean return {tail:.1f}")
    print(f"wrote {path}, {monitor}, {out / f'{args.algorithm}_learning_curve.png'}")
    return 0


@dataclass
class RecordedRun:
    """What compare-controllers needs of a run record: its selected ILQR controllers (of
    every experiment) and the experiment they were measured in (robot, time step,
    substeps, f3 tolerance)."""

    controllers: dict[str, ILQRPolicy]
    robot: PlanarChain
    dt: float
    substeps: int
    tolerance_deg: float


def ilqr_controllers(run_json: Path) -> RecordedRun:
    """The PSSA-selected ILQR controllers of a run record, with the run's experiment.

    Anything missing or malformed in the record is a :class:`CliError` naming the file.
    """
    if not run_json.is_file():
        raise CliError(
            f"no reproduction record at {run_json}: run posture-gym reproduce first, or pass --ilqr-run"
        )
    try:
        run = RunRecord.load(run_json)
        controllers: dict[str, ILQRPolicy] = {}
        problem = None
        for exp in run.experiments():
            if exp == "one_iteration":
                continue  # a reading of the paper, not a controller anyone would deploy
            problem = run.problem(exp)
            prefix = "ILQR" if exp == "paper" else f"ILQR {exp}"
            for name in run.selections(exp):
                controllers[f"{prefix} {name}"] = run.policy(name, exp, problem=problem)
        paper = run.problem("paper")
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return RecordedRun(controllers, paper.model, paper.dt, paper.substeps, paper.tolerance_deg)


def cmd_compare_controllers(args: argparse.Namespace) -> int:
    out = output_dir(args.out)
    controllers: dict[str, Any] = load_agents(args.models)
    run = ilqr_controllers(Path(args.ilqr_run))
    controllers.update(run.controllers)
    robot, dt = run.robot, run.dt
    experiment = {"model": robot, "dt": dt, "substeps": run.substeps, "tolerance_deg": run.tolerance_deg}
    rows, paper_traj = [], {}
    twin = args.simulator == "both"  # the main columns in the model, MuJoCo's beside them
    main_experiment = dict(experiment)
    if args.simulator == "mujoco":  # the main columns measured in the twin
        main_experiment = {k: v for k, v in experiment.items() if k != "substeps"}
        main_experiment["simulator"] = "mujoco"
    for name, controller in controllers.items():
        paper, traj, ret = score(controller, [PAPER_PUSH], **main_experiment)
        held, _, held_ret = score(controller, HELD_OUT_PUSHES, **main_experiment)
        paper_traj[name] = traj
        standing = ~held.fell
        mujoco: dict[str, Any] = {}
        if twin:
            twin_experiment = {k: v for k, v in experiment.items() if k != "substeps"}
            tp, _, _ = score(controller, [PAPER_PUSH], simulator="mujoco", **twin_experiment)
            th, _, _ = score(controller, HELD_OUT_PUSHES, simulator="mujoco", **twin_experiment)
            mujoco = {"paper_fell": bool(tp.fell[0]), "held_out_falls": int(th.fell.sum())}
        rows.append(
            {
                "mujoco": mujoco,
                "controller": name,
                "paper": paper.row(0),
                "paper_return": float(ret[0]),
                "held_out_falls": int(held.fell.sum()),
                "held_out_n": len(HELD_OUT_PUSHES),
                "held_out_median": {
                    k: float(np.median(getattr(held, k)[standing])) if standing.any() else None
                    for k in ("f1", "f2", "f3")
                },
                "held_out_mean_return": float(held_ret.mean()),
            }
        )
    where = {"model": "the chain model", "mujoco": "the MuJoCo twin (a real foot)", "both": "the chain model"}
    lines = [
        f"# Controllers on the paper's push and on held-out pushes, in {where[args.simulator]}",
        "",
        "Same objectives for every controller (`posture_gym.scoring.score`). Held-out pushes: 10, 15, 25, "
        "30 N for 0.3 and 0.7 s, and 4 and 8 N s impulses; medians over the pushes survived.",
        "",
        "| controller | paper f1 (deg) | paper f2 (N m) | paper f3 (s) | paper fell | held-out falls "
        "| held-out f1 | held-out f2 | held-out f3 | mean return (held-out) |"
        + (" MuJoCo: paper fell | MuJoCo: held-out falls |" if twin else ""),
        "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if twin else ""),
    ]
    for r in rows:
        p, h = r["paper"], r["held_out_median"]
        cells = ["-" if h[k] is None else f"{h[k]:.2f}" for k in ("f1", "f2", "f3")]
        lines.append(
            f"| {r['controller']} | {p['f1']:.2f} | {p['f2']:.1f} | {p['f3']:.2f} | {p['fell']} "
            f"| {r['held_out_falls']}/{r['held_out_n']} | "
            + " | ".join(cells)
            + f" | {r['held_out_mean_return']:.1f} |"
            + (
                f" {r['mujoco']['paper_fell']} | {r['mujoco']['held_out_falls']}/{r['held_out_n']} |"
                if twin
                else ""
            )
        )
    from posture_gym.problem import PostureProblem

    toppled = [
        p
        for p in HELD_OUT_PUSHES
        if PostureProblem(
            model=robot, push=p, dt=dt, substeps=run.substeps, record_history=False
        ).fell_during_push
    ]
    lines += [
        "",
        f"{len(toppled)} of the {len(HELD_OUT_PUSHES)} held-out pushes topple the robot during the "
        f"push itself, before any controller acts: {toppled}.",
    ]
    (out / "controllers.md").write_text("\n".join(lines) + "\n")
    (out / "controllers.json").write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n")
    fig = trajectories(
        {k: t.x[0] for k, t in paper_traj.items()},
        {k: t.u[0] for k, t in paper_traj.items()},
        dt,
        dpi=args.dpi,
        target_q=robot.upright_q,
    )
    fig.savefig(out / "controllers.png")
    print((out / "controllers.md").read_text())
    print(f"wrote {out / 'controllers.md'}, {out / 'controllers.png'}, {out / 'controllers.json'}")
    return 0


def add_parser(sub: Any) -> None:
    t = sub.add_parser("train-rl", help="train a stable-baselines3 agent on FourLinkImpulse-v0 (rl extra)")
    t.add_argument("--algorithm", choices=("ppo", "sac"), default="ppo", help="the SB3 agent (default: ppo)")
    t.add_argument(
        "--steps",
        type=positive(int, "--steps"),
        default=None,
        help=f"environment steps (default: {DEFAULT_STEPS})",
    )
    t.add_argument("--out", default="out/rl")
    t.add_argument("--seed", type=positive(int, "--seed", allow_zero=True), default=0)
    t.add_argument(
        "--n-envs",
        type=positive(int, "--n-envs"),
        default=None,
        help="robots in the native vector env (default: 16)",
    )
    t.add_argument(
        "--scenarios",
        type=scenario_set_name,
        default=None,
        help=f"train on a named scenario set ({', '.join(SCENARIO_SETS)}) instead of randomised pushes: "
        "robots spread evenly over its scenarios, with their robots, noise and delays",
    )
    t.set_defaults(run=cmd_train_rl)
    c = sub.add_parser("compare-controllers", help="RL agents beside the PSSA-selected ILQR controllers")
    c.add_argument("--models", nargs="*", default=["out/rl/ppo.zip", "out/rl/sac.zip"])
    c.add_argument("--ilqr-run", default="out/run.json", help="the run.json of posture-gym reproduce")
    c.add_argument("--out", default="out/compare-controllers")
    c.add_argument("--dpi", type=dpi_type(), default=110)
    c.add_argument(
        "--simulator",
        choices=("model", "mujoco", "both"),
        default="both",
        help="score in the chain model, in the MuJoCo twin (a tipped or slid foot is a fall), or "
        "both (the model's columns and the twin's falls beside them; default)",
    )
    c.set_defaults(run=cmd_compare_controllers)
