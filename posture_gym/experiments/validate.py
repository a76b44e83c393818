"""A run's selected controllers on a real foot, in MuJoCo (``posture-gym validate``).

The paper's last step (its Fig. 4, in Webots): every PSSA pick of every experiment in
the record is rebuilt (:class:`posture_gym.tuning.runs.RunRecord`: its robot, push, cost terms
and solver) and replayed closed loop in the MuJoCo twin on the run's push, under two
readings of the push (the joints unactuated during it, as the objectives are measured,
and the controller acting during it). Written to ``--out``: ``validation.md`` (model
and twin measures side by side, with the push-recovery envelopes), ``validation.json``,
``fig4_twin_snapshots.png`` (snapshots every 0.2 s in the twin, the view following the
foot), ``twin_cop_margin.png`` and a GIF per pick.
"""

from __future__ import annotations

import contextlib
import hashlib
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from posture_gym._checks import flag, integer
from posture_gym.control.feasibility import Feasibility, contact_impulses
from posture_gym.control.lqr import solve_started
from posture_gym.control.policy import Plan
from posture_gym.envs.render import StickFigure
from posture_gym.experiments.figures import check_dpi, cop_margins, snapshot_strips
from posture_gym.experiments.folders import output_dir
from posture_gym.experiments.helper_process import HelperProcess, Task, helper_process, submit
from posture_gym.experiments.html_report import write_index
from posture_gym.experiments.outputs import (
    listed,
    output_set,
    save_figure,
    save_gif,
    write_json,
    write_text,
)
from posture_gym.tuning.envelope import KINDS, capture_impulse, envelope_table
from posture_gym.tuning.problem import SIMULATORS, PostureProblem
from posture_gym.tuning.runs import RunRecord
from posture_gym.twin.foot import SLIP_M, TIP_DEG
from posture_gym.twin.mjcf import TwinSettings
from posture_gym.twin.replay import TwinTrial, replay_in_twin
from posture_gym.twin.simulator import check_control_step

DEFAULT_ENVELOPE_ITERATIONS = 5
"""Bisection steps of the envelopes in validate and reproduce alike (200 N / 2^5 = 6 N)."""
MAX_ENVELOPE_ITERATIONS = 20


def _zmp_margin(problem: PostureProblem, traj: Any) -> np.ndarray:
    """The model's smallest ZMP distance to a foot edge over each trajectory (m; < 0 outside)."""
    model = problem.model
    with np.errstate(all="ignore"):
        z = traj.zmp(model)
        m = np.minimum(z + model.foot_heel, model.foot_toe - z)
    return np.where(np.isfinite(m), m, -1e3).min(axis=-1)


def validate_experiment(
    problem: PostureProblem, weights: dict[str, np.ndarray], envelope_iterations: int = 0
) -> dict[str, Any]:
    """Model and twin measures of the named controllers of one experiment (batched).

    Returns ``rows`` (name -> measures), the twin's ``trial`` (push unactuated) and the
    model's ``traj``.
    """
    check_control_step(problem.dt, TwinSettings().timestep)  # before any work
    names = list(weights)
    W = np.array([weights[k] for k in names])
    model = problem.model
    obj, res, traj = problem.simulate(W)
    if problem.controller == "mpc":  # replanning: the twin's episodes in both push readings
        trial, during = (
            replay_in_twin(
                model, problem.mpc_policy(W), problem.push, problem.horizon, problem.dt, push_mode=mode
            )
            for mode in (problem.push_mode, "actuated")
        )
    else:
        plan = Plan.from_result(res, problem.ilqr.limits, problem.loop)
        trial = replay_in_twin(
            model, plan, problem.push, problem.horizon, problem.dt, push_mode=problem.push_mode
        )
        upright = np.tile(model.upright_state, (len(W), 1))
        res_up = solve_started(problem.ilqr, upright, W, problem.init, problem.max_iter, problem.tol)
        plan_up = Plan.from_result(res_up, problem.ilqr.limits, problem.loop)
        during = replay_in_twin(
            model, plan_up, problem.push, problem.horizon, problem.dt, act_during_push=True
        )
    twin_obj = problem.measure(trial, model)
    feasibility = problem.feasibility or Feasibility()
    tip, slide = contact_impulses(
        model, traj.x, traj.u, problem.dt, feasibility.zmp_margin, feasibility.friction
    )
    zmp_margin = _zmp_margin(problem, traj)
    envelopes = envelope_table(problem, weights, envelope_iterations) if envelope_iterations else {}
    rows = {}
    for k, name in enumerate(names):
        rows[name] = {
            "weights": W[k].tolist(),
            "model": {
                **obj.row(k),
                "peak_ankle_torque": float(np.abs(traj.u[k, :, 0]).max()),
                "zmp_margin": float(zmp_margin[k]),
                "tip_impulse": float(tip[k]),
                "slide_impulse": float(slide[k]),
            },
            "twin": {
                **trial.row(k),
                "f1": float(twin_obj.f1[k]),
                "f2": float(twin_obj.f2[k]),
                "f3": float(twin_obj.f3[k]),
            },
            "twin_controller_in_push": during.row(k),
            "envelope": envelopes.get(name, {}),
        }
    return {
        "rows": rows,
        "trial": trial,
        "traj": traj,
        "capture_impulse": capture_impulse(problem),
        "push": problem.push,
        "loop": problem.loop,
    }


def _envelope(e: dict[str, float], kind: str) -> str:
    """``model / twin`` of one kind: ``< resolution`` for 0, ``>= bound`` at the bound."""
    if not e:
        return "-"

    def one(v: float) -> str:
        if v <= 0:
            return f"< {e[f'{kind}_resolution']:.0f}"
        if v >= e[f"{kind}_high"]:
            return f">= {v:.0f}"
        return f"{v:.0f}"

    return f"{one(e[f'{kind}_model'])} / {one(e[f'{kind}_mujoco'])}"


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def write_validation_table(out: Path, results: dict[str, dict[str, Any]], title: str = "") -> Path:
    """``validation.md``: per experiment and pick, the model's and the twin's measures."""
    first = next(iter(results.values()))
    push, twin = first["push"], TwinSettings()
    what = (
        f"{push.magnitude:g} N for {push.duration:g} s"
        if push.kind == "force"
        else (f"an impulse of {push.magnitude:g} N s" if push.kind == "impulse" else "no push")
    )
    duration = push.duration if push.kind == "force" and push.duration > 0 else 0.5
    lines = [
        f"# Selected controllers on a real foot (MuJoCo twin){title}",
        "",
        "Model: the chain with a pinned ankle (how the objectives are measured). Twin: the same robot on",
        f"a box foot ({twin.foot_mass:g} kg) resting on a floor (friction {twin.friction:g}), "
        f"{first['loop']} loop, push {what}. Outcome: stands / foot tips (pitch > {TIP_DEG:g} deg) / "
        f"foot slips (> {100 * SLIP_M:g} cm) / falls / diverged, the first event; `in push`: the "
        "controller acting during the push instead of the joints being unactuated. Envelope: the "
        "largest push of "
        f"{duration:g} s (N) and instantaneous impulse (N s) survived, model / twin.",
        "",
        "| experiment | controller | f1 | f2 | f3 | peak ankle (N m) | ZMP margin (m) | tip impulse (m s) "
        "| joint excursion (deg) | MuJoCo | MuJoCo, in push | max foot tilt (deg) | twin f3 (s) "
        "| envelope force (N) | envelope impulse (N s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    capture = None
    for exp, result in results.items():
        capture = result["capture_impulse"]
        for name, row in result["rows"].items():
            m, t, d, e = row["model"], row["twin"], row["twin_controller_in_push"], row["envelope"]
            force, impulse = _envelope(e, "force"), _envelope(e, "impulse")
            tilt = "> 90" if t["max_tilt_deg"] > 90 else _fmt(t["max_tilt_deg"], 1)
            lines.append(
                f"| {exp} | {name} | {_fmt(m['f1'])} | {_fmt(m['f2'])} | {_fmt(m['f3'])} "
                f"| {_fmt(m['peak_ankle_torque'], 0)} | {_fmt(m['zmp_margin'])} "
                f"| {_fmt(m['tip_impulse'], 4)} "
                f"| {_fmt(m['range_excursion_deg'], 1)} | {t['outcome']} | {d['outcome']} "
                f"| {tilt} | {_fmt(t['f3'])} | {force} | {impulse} |"
            )
    if capture is not None:
        lines += [
            "",
            "Ankle-strategy capture-point bound on this foot: impulse m toe sqrt(g / z_com) = "
            f"{capture:.1f} N s.",
        ]
    path = out / "validation.md"
    return write_text(path, "\n".join(lines) + "\n")


def write_validation_figures(
    out: Path, problem: PostureProblem, trials: dict[str, TwinTrial], dpi: int, animations: bool
) -> list[Path]:
    """Fig. 4 (twin snapshots), the CoP margins and a GIF per controller."""
    model = problem.model
    rows = _rows(trials)
    # a failed robot's row ends 0.4 s after its event (a flung foot goes anywhere after)
    ends = {label: _end(v[3], problem.dt, len(v[0])) for label, v in rows.items()}
    states = {label: v[0][: ends[label]] for label, v in rows.items()}
    feet = {label: _follow(v[1])[: ends[label]] for label, v in rows.items()}
    fig = snapshot_strips(model, states, problem.dt, every=0.2, until=2.0, dpi=dpi, feet=feet)
    written = [out / "fig4_twin_snapshots.png"]
    save_figure(fig, written[0])
    margins = {label: v[2] for label, v in _rows(trials).items()}
    save_figure(cop_margins(margins, problem.dt, dpi=dpi), out / "twin_cop_margin.png")
    written.append(out / "twin_cop_margin.png")
    if animations:
        size = max(64, 3 * dpi)
        renderer = StickFigure(model, size, size)
        stride = 4
        for name, (x, foot, _, _) in zip(gif_names(trials), _rows(trials).values(), strict=True):
            frames = [
                renderer.rgb(x[i, : model.n], i * problem.dt, 0.0, None, foot=_follow(foot)[i])
                for i in range(0, min(len(x), round(2.0 / problem.dt) + 1), stride)
            ]
            written.append(save_gif(frames, out / name, fps=1.0 / (stride * problem.dt)))
    return written


def gif_names(trials: dict[str, tuple[TwinTrial, list[str]]]) -> list[str]:
    """The GIF file of every row of ``_rows``, in its order: ``twin_<experiment>_<controller>.gif``
    in lower case, spaces as ``_``, brackets and colons dropped and anything else outside
    ``[a-z0-9._-]`` (a ``/``, say) as ``_``; a name two rows would share, or one too long for
    a file system, ends in a hash of its row instead, so every row has a file of its own."""
    rows = [f"{exp}: {name}" for exp, (_, names) in trials.items() for name in names]
    safe = [
        re.sub(r"[^a-z0-9._-]", "_", row.lower().replace(" ", "_").translate(str.maketrans("", "", "():")))
        for row in rows
    ]
    names = []
    for row, name in zip(rows, safe, strict=True):
        if safe.count(name) > 1 or len(name) > 100:
            name = f"{name[:100]}-{hashlib.sha1(row.encode()).hexdigest()[:8]}"
        names.append(f"twin_{name}.gif")
    return names


def _end(event_time: float, dt: float, length: int) -> int:
    if not np.isfinite(event_time):
        return length
    return min(length, round((event_time + 0.4) / dt) + 1)


def _follow(foot: np.ndarray) -> np.ndarray:
    """Foot poses with the camera following the foot along x (a slid foot stays in view);
    its height and pitch are kept."""
    out = np.array(foot, dtype=np.float64)
    out[..., 0] = 0.0
    return out


def _rows(trials: dict[str, TwinTrial]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """``"experiment: controller"`` -> (states, foot poses, CoP margins, event time) of every
    trial row."""
    out = {}
    for exp, (trial, names) in trials.items():
        for k, name in enumerate(names):
            label = f"{exp}: {name}" + ("" if trial.stands[k] else f" ({trial.outcome[k]})")
            out[label] = (trial.x[k], trial.foot[k], trial.margin[k], float(trial.event_time[k]))
    return out


ENVELOPE_MODULES = ("posture_gym.tuning.envelope",)
"""What a helper process imports ahead of its envelopes."""


def submit_envelopes(
    helper: HelperProcess | None,
    experiments: dict[str, tuple[PostureProblem, dict[str, np.ndarray]]],
    envelope_iterations: int,
) -> dict[str, list[Task]]:
    """The envelope tables of every ``name: (problem, weights)``, one task per experiment and
    push kind (:func:`~posture_gym.tuning.envelope.envelope_table` of that kind), queued on
    ``helper`` (or computed by the caller, without one) with the side experiments' first:
    their feasibility terms make their solves the slowest."""
    if not envelope_iterations:
        return {}
    return {
        exp: [
            submit(helper, envelope_table, *experiments[exp], envelope_iterations, SIMULATORS, (kind,))
            for kind in KINDS
        ]
        for exp in reversed(list(experiments))
    }


def add_envelopes(results: dict[str, dict[str, Any]], envelopes: dict[str, list[Task]]) -> None:
    """Each row's ``envelope`` from the tasks of :func:`submit_envelopes`, the last submitted
    taken first: a task the helper has not started is computed here meanwhile."""
    for tasks in reversed(list(envelopes.values())):
        for task in reversed(tasks):
            task.result()  # one not started yet is computed here; the task keeps its result
    for exp, tasks in envelopes.items():
        for name, row in results[exp]["rows"].items():
            row["envelope"] = {k: v for task in tasks for k, v in task.result().get(name, {}).items()}


def validate_experiments(
    experiments: dict[str, tuple[PostureProblem, dict[str, np.ndarray]]],
    envelope_iterations: int = 0,
    helper: HelperProcess | None = None,
    meanwhile: Callable[[dict[str, dict[str, Any]]], Any] | None = None,
) -> dict[str, dict[str, Any]]:
    """:func:`validate_experiment` of every ``name: (problem, weights)``, the envelopes (most
    of the time) in a helper process beside the rest
    (:mod:`~posture_gym.experiments.helper_process`; ``helper``, or one started here) and
    those it has not started when the rest is done taken back and computed here (see
    :func:`submit_envelopes`). ``meanwhile`` is called with the results before their
    envelopes are collected (a reproduction draws its figures while the helper works).
    The same results bit for bit as one after the other."""
    with contextlib.ExitStack() as stack:
        if helper is None:
            helper = stack.enter_context(helper_process(envelope_iterations > 0, ENVELOPE_MODULES))
        envelopes = submit_envelopes(helper, experiments, envelope_iterations)
        results = {exp: validate_experiment(*picks) for exp, picks in experiments.items()}
        if meanwhile is not None:
            meanwhile(results)
        add_envelopes(results, envelopes)
    return results


def trials_of(
    experiments: dict[str, tuple[PostureProblem, dict[str, np.ndarray]]], results: dict[str, dict[str, Any]]
) -> dict[str, tuple[TwinTrial, list[str]]]:
    """Each experiment's twin trial and its controllers' names (what the figures draw)."""
    return {exp: (result["trial"], list(experiments[exp][1])) for exp, result in results.items()}


def validate_record(
    run: RunRecord, experiments: list[str] | None, envelope_iterations: int
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], PostureProblem]:
    """Validate the named experiments of a run (default: all)."""
    names = list(run.experiments()) if not experiments else experiments
    problems = {exp: run.problem(exp, simulator="model") for exp in names}
    picks = {exp: (problem, run.weights(exp, problem)) for exp, problem in problems.items()}
    results = validate_experiments(picks, envelope_iterations)
    return results, trials_of(picks, results), problems[names[-1]]


@dataclass
class Validation:
    """What :func:`validate_run` wrote: the table, the record and the figures."""

    table: Path
    record: Path
    figures: list[Path]

    @property
    def written(self) -> list[Path]:
        return [self.table, self.record, *self.figures]


VALIDATION_OUTPUTS = (
    "validation.md",
    "validation.json",
    "index.html",
    "fig4_twin_snapshots.png",
    "twin_*.png",
    "twin_*.gif",
)
"""The files a validation writes into its folder (glob patterns; see
:data:`~posture_gym.experiments.reproduction.REPRODUCTION_OUTPUTS`)."""


def validate_run(
    run_json: str | Path,
    out: str | Path | None = None,
    experiments: list[str] | None = None,
    envelope_iterations: int = DEFAULT_ENVELOPE_ITERATIONS,
    dpi: int = 110,
    animations: bool = True,
) -> Validation:
    """Replay every pick of the named ``experiments`` of a run record (default all) in the
    twin and write ``validation.md``, ``validation.json`` and the figures to ``out``
    (default: ``validation/`` beside the record). A record that is missing or malformed
    is a ``ValueError`` naming it, before anything is written."""
    integer("envelope_iterations", envelope_iterations, minimum=0, maximum=MAX_ENVELOPE_ITERATIONS)
    check_dpi(dpi)
    flag("animations", animations)
    experiments = None if experiments is None else list(listed("experiments", experiments))
    run = RunRecord.load(run_json)
    for name in experiments or ():
        run.weights(name)  # an experiment the record lacks, or its picks malformed: refused now
    results, trials, problem = validate_record(run, experiments, envelope_iterations)
    folder = output_dir(out if out else Path(run_json).parent / "validation")
    record = {exp: {"rows": r["rows"], "capture_impulse": r["capture_impulse"]} for exp, r in results.items()}
    with output_set(folder, VALIDATION_OUTPUTS):  # they replace the earlier validation's together
        table = write_validation_table(folder, results)
        path = write_json(folder / "validation.json", record)
        figures = write_validation_figures(folder, problem, trials, dpi, animations)
        write_index(folder, f"posture-gym validate: {run_json}", {"experiments": sorted(results)})
    return Validation(table, path, figures)
