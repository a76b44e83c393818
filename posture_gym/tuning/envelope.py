"""Push-recovery envelopes: the largest push each controller survives, in the model and the twin.

For controllers (weight vectors) of a :class:`~posture_gym.tuning.problem.PostureProblem`,
:func:`push_envelope` bisects, for all of them at once, over the force of a push of
the problem's duration (0.5 s in the paper) or over an instantaneous impulse: at each
step every robot gets its own push, the ILQR plans from its own post-push state (one
batched solve), and the plans are replayed closed loop in the chain model (survives:
does not fall) or in the MuJoCo twin (survives: stands, foot flat and in place). With
the problem's ``push_mode="actuated"`` a force push acts while the controller does (it
plans from upright, before the push), as in ``FourLinkImpulse-v0(push_mode="actuated")``.

:func:`capture_impulse` is the linear-inverted-pendulum bound of an ankle strategy on
the foot: the centre of mass at height ``z`` can be stopped over the toe only while its
velocity stays below ``toe sqrt(g / z)``, an impulse of ``m toe sqrt(g / z)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import choice, integer, positive
from posture_gym.control.lqr import solve_started
from posture_gym.control.policy import Plan
from posture_gym.control.replay import replay
from posture_gym.objectives import evaluate
from posture_gym.push import PAPER_PUSH, PushSpec, acts_during
from posture_gym.task import post_push
from posture_gym.tuning.closed_loop import run_closed_loop
from posture_gym.tuning.problem import SIMULATORS, PostureProblem
from posture_gym.twin.replay import replay_in_twin

KINDS = ("force", "impulse")


def capture_impulse(problem: PostureProblem) -> float:
    """``m toe sqrt(g / z_com)`` (N s) for the upright robot of ``problem``."""
    model = problem.model
    z = float(model.com(model.upright_q)[1])
    return float(model.total_mass * model.foot_toe * math.sqrt(model.gravity / z))


def force_duration(problem: PostureProblem) -> float:
    """The duration of the force envelope's pushes: the problem's, if it is a force push of
    some duration, else the paper's 0.5 s."""
    push = problem.push
    if push.kind == "force" and push.duration > 0:
        return float(push.duration)
    return float(PAPER_PUSH.duration)


def unit_push(problem: PostureProblem, kind: str) -> PushSpec:
    """The envelope's push of ``kind`` at size 1 (N, or N s): each robot's own size is given
    beside it. A force lasts :func:`force_duration`."""
    return PushSpec.force(1.0, force_duration(problem)) if kind == "force" else PushSpec.impulse(1.0)


def _acting(problem: PostureProblem, kind: str) -> bool:
    """Whether the controller acts during the envelope's push of ``kind`` (the problem's
    ``push_mode="actuated"``, a force)."""
    return acts_during(problem.push_mode, unit_push(problem, kind))


def _post_push(problem: PostureProblem, kind: str, mags: NDArray[np.float64]) -> tuple[Any, Any]:
    """Where control starts on pushes ``mags`` of ``kind`` from upright (after the push, or
    before it when the controller acts in it), and whether each push toppled the robot."""
    if _acting(problem, kind):
        return np.tile(problem.model.upright_state, (len(mags), 1)), np.zeros(len(mags), dtype=bool)
    return post_push(problem.model, unit_push(problem, kind), problem.dt, problem.substeps, magnitudes=mags)


def survives_all(
    problem: PostureProblem, trials: list[tuple[NDArray[np.float64], str, NDArray[np.float64], str]]
) -> list[NDArray[np.bool_]]:
    """Whether each controller survives its push, for several ``(weights, kind, magnitudes,
    simulator)`` trials at once: one batched ILQR solve over all of them, the model replays
    in one call and the twin's in one call per push kind."""
    for _, kind, _, simulator in trials:
        choice("kind", kind, KINDS)
        choice("simulator", simulator, SIMULATORS)
    if problem.controller == "mpc":
        return [_survives_mpc(problem, *trial) for trial in trials]
    sizes = [len(W) for W, _, _, _ in trials]
    W_all = np.concatenate([W for W, _, _, _ in trials])
    x0_all, fell_all = [], []
    for _, kind, mags, _ in trials:
        x0, fell = _post_push(problem, kind, mags)
        x0_all.append(x0)
        fell_all.append(fell)
    x0 = np.concatenate(x0_all)
    # the model's and the twin's bisections of a kind plan from the same starts until their
    # verdicts differ: each distinct (start, weights) is solved once (a problem's solve does
    # not depend on the others in its batch)
    _, first, solved = np.unique(np.hstack([x0, W_all]), axis=0, return_index=True, return_inverse=True)
    res = solve_started(problem.ilqr, x0[first], W_all[first], problem.init, problem.max_iter, problem.tol)
    solved = solved.ravel()
    plan = Plan.from_result(res, problem.ilqr.limits, problem.loop)
    plan = Plan(plan.x[solved], plan.u[solved], plan.K[solved], plan.limits, plan.loop)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    ok = np.zeros(len(W_all), dtype=bool)
    for kind in KINDS:
        for simulator in SIMULATORS:
            chosen = [i for i, t in enumerate(trials) if t[1] == kind and t[3] == simulator]
            if not chosen:
                continue
            r = np.concatenate([np.arange(starts[i], starts[i + 1]) for i in chosen])
            mags = np.concatenate([trials[i][2] for i in chosen])
            sub = Plan(plan.x[r], plan.u[r], plan.K[r], plan.limits, plan.loop)
            push = unit_push(problem, kind)
            if simulator == "mujoco":
                ok[r] = _stands_in_twin(problem, sub, push, mags)
                continue
            acting = _acting(problem, kind)
            traj = replay(
                problem.model, sub, x0[r], problem.horizon, problem.dt, problem.substeps,
                push=push if acting else None, magnitudes=mags if acting else None,
            )  # fmt: skip
            ok[r] = ~evaluate(traj, problem.model, tolerance_deg=problem.tolerance_deg).fell
    ok &= ~np.concatenate(fell_all) & ~res.diverged[solved]
    return [ok[starts[i] : starts[i + 1]] for i in range(len(trials))]


def _stands_in_twin(problem: PostureProblem, controller: Any, push: PushSpec, mags: NDArray) -> NDArray:
    """Whether each robot of ``controller`` (a plan or a replanning controller) stands in the
    twin under its own push of ``push``'s kind and size ``mags``, in the problem's reading."""
    trial = replay_in_twin(
        problem.model, controller, push, problem.horizon, problem.dt,
        magnitudes=mags, push_mode=problem.push_mode,
    )  # fmt: skip
    return trial.stands


def _survives_mpc(
    problem: PostureProblem, W: NDArray[np.float64], kind: str, mags: NDArray[np.float64], simulator: str
) -> NDArray[np.bool_]:
    """:func:`survives_all`'s trial for replanning controllers (``controller="mpc"``): the
    population closed loop, each robot under its own push."""
    policy = problem.mpc_policy(W)
    push = unit_push(problem, kind)
    if simulator == "mujoco":
        return _stands_in_twin(problem, policy, push, mags) & ~policy.diverged
    x0, fell = _post_push(problem, kind, mags)
    acting = _acting(problem, kind)
    traj = run_closed_loop(
        problem.model, policy, x0, problem.horizon, problem.dt, problem.substeps,
        push=push if acting else None, magnitudes=mags if acting else None,
    )  # fmt: skip
    stood = ~evaluate(traj, problem.model, tolerance_deg=problem.tolerance_deg).fell
    return stood & ~fell & ~policy.diverged


def survives(
    problem: PostureProblem, weights: ArrayLike, kind: str, magnitudes: ArrayLike, simulator: str
) -> NDArray[np.bool_]:
    """Whether each controller survives its own push ``magnitudes`` (P,) of ``kind``."""
    W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    mags = np.broadcast_to(np.asarray(magnitudes, dtype=np.float64), (len(W),)).copy()
    return survives_all(problem, [(W, kind, mags, simulator)])[0]


def _check(kind: str, simulator: str, iterations: int) -> None:
    choice("kind", kind, KINDS)
    choice("simulator", simulator, SIMULATORS)
    integer("iterations", iterations, minimum=1)


def bisect_envelopes(
    problem: PostureProblem,
    weights: ArrayLike,
    cases: list[tuple[str, str, float]],
    iterations: int = 7,
) -> list[NDArray[np.float64]]:
    """:func:`push_envelope` for several ``(kind, simulator, high)`` cases at once: every
    bisection step of all cases is one :func:`survives_all` call."""
    W = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    P = len(W)
    for kind, sim, high in cases:
        _check(kind, sim, iterations)
        positive("high", high)
    lo = [np.zeros(P) for _ in cases]
    hi = [np.full(P, float(c[2])) for c in cases]
    ok = survives_all(problem, [(W, kind, hi[i], sim) for i, (kind, sim, _) in enumerate(cases)])
    todo = []
    for i in range(len(cases)):
        lo[i][ok[i]] = hi[i][ok[i]]
        todo.append(~ok[i])
    for _ in range(iterations):
        active = [i for i in range(len(cases)) if todo[i].any()]
        if not active:
            break
        mids = {i: 0.5 * (lo[i] + hi[i]) for i in active}
        batch = [(W[todo[i]], cases[i][0], mids[i][todo[i]], cases[i][1]) for i in active]
        for i, passed in zip(active, survives_all(problem, batch), strict=True):
            rows = np.flatnonzero(todo[i])
            lo[i][rows[passed]] = mids[i][rows[passed]]
            hi[i][rows[~passed]] = mids[i][rows[~passed]]
    return lo


def _default_high(problem: PostureProblem, kind: str) -> float:
    return 200.0 if kind == "force" else 2.5 * capture_impulse(problem)


def push_envelope(
    problem: PostureProblem,
    weights: ArrayLike,
    kind: str = "force",
    simulator: str = "model",
    high: float | None = None,
    iterations: int = 7,
) -> NDArray[np.float64]:
    """The largest push (N for ``"force"``, N s for ``"impulse"``) each controller survives,
    to ``high / 2**iterations``; 0 if it does not survive the smallest, ``high`` if it
    survives that (default ``high``: 200 N, or 2.5x :func:`capture_impulse`)."""
    _check(kind, simulator, iterations)
    high = _default_high(problem, kind) if high is None else high
    return bisect_envelopes(problem, weights, [(kind, simulator, high)], iterations)[0]


def _some(what: str, values: Any, allowed: tuple[str, ...]) -> tuple[str, ...]:
    """``values`` as a tuple of distinct names out of ``allowed``, at least one (one name
    alone is a tuple of one, not its letters)."""
    values = (values,) if isinstance(values, str) else tuple(values)
    if not values:
        raise ValueError(f"{what} must name at least one of {allowed}, got none")
    for value in values:
        choice(what[:-1], value, allowed)
    if len(set(values)) < len(values):
        raise ValueError(f"{what} must not repeat a name, got {values}")
    return values


def envelope_table(
    problem: PostureProblem,
    weights: dict[str, ArrayLike],
    iterations: int = 7,
    simulators: Any = SIMULATORS,
    kinds: Any = KINDS,
) -> dict[str, dict[str, float]]:
    """``{name: {"force_model", "force_mujoco", "impulse_model", "impulse_mujoco"}}`` for
    the named controllers (every bisection of the ``kinds`` and ``simulators`` in one batch
    per step), with each kind's search bound ``*_high`` and ``*_resolution``: 0 means less
    than the resolution, the bound means at least the bound. A table of one kind is the
    same as that kind's part of the table of both."""
    kinds, simulators = _some("kinds", kinds, KINDS), _some("simulators", simulators, SIMULATORS)
    names = list(weights)
    W = np.array([np.asarray(weights[k], dtype=np.float64) for k in names])
    unique, index = np.unique(W, axis=0, return_inverse=True)  # PSSA's cases often pick alike
    cases = [(kind, sim, _default_high(problem, kind)) for kind in kinds for sim in simulators]
    values = bisect_envelopes(problem, unique, cases, iterations)
    out: dict[str, dict[str, float]] = {k: {} for k in names}
    for (kind, sim, _), column in zip(cases, values, strict=True):
        for k, v in zip(names, column[index.ravel()], strict=True):
            out[k][f"{kind}_{sim}"] = float(v)
            out[k][f"{kind}_high"] = float(_default_high(problem, kind))
            out[k][f"{kind}_resolution"] = float(_default_high(problem, kind)) / 2**iterations
    return out
