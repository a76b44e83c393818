"""Controllers replayed in the MuJoCo twin, on a real foot: what a full-physics robot does.

:func:`replay_in_twin` pushes P robots in one :class:`~posture_gym.mujoco_twin.MuJoCoTwin`
(the push under zero torque, as the env does, or with the controller acting during
it), then runs each robot's plan closed loop (planned torque plus the ILQR gains on
the twin's measured chain state, clipped; or open loop) at the control step ``dt``
with MuJoCo stepping at its own 1 ms. It records the chain states, the torques, the
foot's pose, the ground reaction, the centre of pressure and its margin to the foot's
edges, and classifies each robot's outcome by the first event:

* ``"foot tips"``: the foot's pitch exceeds ``tip_deg`` (the ZMP left the foot and
  the foot rotated about its toe or heel);
* ``"foot slips"``: the foot slides more than ``slip_m`` (the ground reaction left the
  friction cone);
* ``"falls"``: the chain falls by the env's own test (:func:`posture_gym.task.standing`:
  a joint far past its range, the centre of mass off the foot, a joint too fast), or a
  link touches the floor;
* ``"diverged"``: the controller's torque stopped being finite, or MuJoCo found the
  simulation unstable (it then resets the whole model: nothing after it can be trusted);
* ``"stands"``: none of these over the whole horizon.

Foot travel is measured from where the foot stood before the push.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym.model import PlanarChain
from posture_gym.mujoco_twin import MuJoCoTwin, TwinSettings
from posture_gym.objectives import Objectives, evaluate
from posture_gym.policy import Plan
from posture_gym.push import PushSpec
from posture_gym.replay import Trajectory
from posture_gym.task import FallLimits, standing

Array = NDArray[np.float64]

OUTCOMES = ("stands", "foot tips", "foot slips", "falls", "diverged")
TIP_DEG = 10.0
"""Foot pitch (degrees) past which the foot has tipped over."""
SLIP_M = 0.02
"""Foot travel (m) past which the foot has slipped."""
IMPULSE_PULSE_S = 0.01
"""An instantaneous impulse is applied in the twin as a force pulse this long (soft
contacts have no instantaneous impulse); the chain model applies it at once."""


@dataclass
class TwinTrial:
    """What P robots did in the twin; time series sampled every control step ``dt``.

    ``x`` (P, T+1, 2n) chain states (``q1`` absolute), ``u`` (P, T, n) applied torques,
    ``foot`` (P, T+1, 3) ``[x, z, pitch]``, ``fz``/``fx`` (P, T+1) ground reaction (N),
    ``cop`` (P, T+1) world x of the centre of pressure, ``margin`` (P, T+1) its distance
    to the nearer foot edge (m; <= 0 at an edge, NaN in the air), ``outcome`` (P,) one of
    :data:`OUTCOMES`, ``event_time`` (P,) s after the push (NaN if it stands).
    """

    dt: float
    x: Array
    u: Array
    foot: Array
    fz: Array
    fx: Array
    cop: Array
    margin: Array
    outcome: NDArray[np.str_]
    event_time: Array
    push: dict[str, Any] = field(default_factory=dict)

    @property
    def stands(self) -> NDArray[np.bool_]:
        return self.outcome == "stands"

    @property
    def max_tilt_deg(self) -> Array:
        return np.rad2deg(np.nanmax(np.abs(self.foot[..., 2]), axis=-1))

    @property
    def max_slip_m(self) -> Array:
        return np.nanmax(np.abs(self.foot[..., 0] - self.foot[:, :1, 0]), axis=-1)

    @property
    def min_margin(self) -> Array:
        """Smallest centre-of-pressure margin over the trial (m; -inf once airborne)."""
        return np.nanmin(np.where(np.isnan(self.margin), -np.inf, self.margin), axis=-1)

    def objectives(self, chain: PlanarChain, tolerance_deg: float = 5.0) -> Objectives:
        """f1-f3 and the extras of the chain's motion in the twin (as the model's are)."""
        return evaluate(Trajectory(self.x, self.u, self.dt), chain, tolerance_deg=tolerance_deg)

    def row(self, i: int) -> dict[str, Any]:
        return {
            "outcome": str(self.outcome[i]),
            "event_time": float(self.event_time[i]),
            "max_tilt_deg": float(self.max_tilt_deg[i]),
            "max_slip_m": float(self.max_slip_m[i]),
            "min_cop_margin": float(self.min_margin[i]),
        }


def _positive(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return float(value)


def check_control_step(dt: Any, timestep: float) -> int:
    """The number of MuJoCo steps in a control step ``dt``; it must be a whole number."""
    dt = _positive("dt", dt)
    ratio = dt / timestep
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ValueError(
            f"the control step dt = {dt:g} s must be a whole multiple of MuJoCo's time step {timestep:g} s"
        )
    return round(ratio)


def cop_margin(chain: PlanarChain, cop: Array, foot: Array) -> Array:
    """Distance (m) of the centre of pressure ``cop`` (world x) to the nearer edge of a foot
    at pose ``foot`` (``[..., 3]``); negative outside, NaN without contact."""
    local = (cop - foot[..., 0]) / np.cos(foot[..., 2])
    return np.minimum(local + chain.foot_heel, chain.foot_toe - local)


def push_in_twin(
    twin: MuJoCoTwin,
    kind: str,
    magnitudes: ArrayLike,
    duration: float,
    dt: float,
    plan: Plan | None = None,
    fallen: Callable[[], NDArray[np.bool_]] | None = None,
) -> tuple[int, NDArray[np.bool_]]:
    """The push at the shoulder, in control steps of ``dt`` (the last one shorter if
    ``duration`` is not a whole number of them): a force of per-robot ``magnitudes`` (N) for
    ``duration``, or an impulse (N s) as a force pulse of :data:`IMPULSE_PULSE_S`. The joints
    are unactuated, or ``plan``'s control law acts from its step 0. With ``fallen`` (which
    robots have fallen, after each step) the push stops once all have.

    Returns the control steps taken and which robots fell during the push.
    """
    P, n = twin.copies, twin.chain.n
    fell = np.zeros(P, dtype=bool)
    if kind == "none":
        return 0, fell
    pulse = kind == "impulse"
    mags = np.broadcast_to(np.asarray(magnitudes, dtype=np.float64), (P,))
    twin.push_force[:] = mags / IMPULSE_PULSE_S if pulse else mags
    remaining = IMPULSE_PULSE_S if pulse else float(duration)
    steps = 0
    while remaining > 0.5 * twin.timestep and not fell.all():
        tau = np.zeros((P, n)) if plan is None else plan.torque(steps, twin.chain_state())
        twin.step(tau, min(dt, remaining))
        remaining -= min(dt, remaining)
        steps += 1
        if fallen is not None:
            fell |= fallen()
    twin.push_force[:] = 0.0
    return steps, fell


def replay_in_twin(
    chain: PlanarChain,
    plan: Plan,
    push: dict[str, Any] | PushSpec | None,
    steps: int,
    dt: float = 0.01,
    settings: TwinSettings | None = None,
    act_during_push: bool = False,
    magnitudes: ArrayLike | None = None,
    tip_deg: float = TIP_DEG,
    slip_m: float = SLIP_M,
    max_velocity: float = 25.0,
) -> TwinTrial:
    """Push and then run every robot of ``plan`` for ``steps`` control steps in the twin.

    ``act_during_push``: the controller acts from the push's start (``plan`` then starts
    there, planned from the state before the push) instead of the joints being
    unactuated until the push ends. ``magnitudes`` (P,): a push of the same kind and
    duration but its own size per robot (for envelopes). The time series start when
    the push ends, as the objectives do.
    """
    if not isinstance(plan, Plan):
        raise ValueError(f"plan must be a posture_gym.policy.Plan, got {type(plan).__name__}")
    if not isinstance(chain, PlanarChain):
        raise ValueError(f"chain must be a PlanarChain, got {type(chain).__name__}")
    if isinstance(steps, bool) or not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    tip_deg, slip_m = _positive("tip_deg", tip_deg), _positive("slip_m", slip_m)
    spec = PushSpec.parse(push)
    P, n = len(plan.x), chain.n
    if isinstance(spec.magnitude, tuple) or isinstance(spec.duration, tuple):
        raise ValueError("replay_in_twin needs a fixed push, not a range")
    mags = np.broadcast_to(
        np.asarray(spec.magnitude if magnitudes is None else magnitudes, dtype=np.float64), (P,)
    )
    if not np.all(np.isfinite(mags)):
        raise ValueError("push magnitudes must be finite")
    twin = MuJoCoTwin(chain, settings, copies=P)
    check_control_step(dt, twin.timestep)
    steps_taken, _ = push_in_twin(
        twin, spec.kind, mags, float(spec.duration), dt, plan if act_during_push else None
    )
    offset = steps_taken if act_during_push else 0
    T = int(steps)
    x = np.empty((P, T + 1, 2 * n))
    u = np.empty((P, T, n))
    foot, fz, fx, cop = (
        np.empty((P, T + 1, 3)),
        np.empty((P, T + 1)),
        np.empty((P, T + 1)),
        np.empty((P, T + 1)),
    )
    grounded = np.zeros((P, T + 1), dtype=bool)  # a link on the floor
    diverged = np.zeros((P, T + 1), dtype=bool)

    def record(k: int) -> None:
        x[:, k] = twin.chain_state()
        foot[:, k] = twin.foot_pose()
        c = twin.contact()
        fz[:, k], fx[:, k], cop[:, k] = c.fz, c.fx, c.cop
        grounded[:, k] = twin.links_on_floor()
        diverged[:, k] |= twin.unstable

    record(0)
    with np.errstate(all="ignore"):
        for k in range(T):
            state = x[:, k]
            safe = np.where(np.isfinite(state), state, plan.x[:, min(k + offset, plan.horizon)])
            tau = plan.torque(k + offset, safe)
            diverged[:, k + 1] = ~np.all(np.isfinite(tau), axis=1)
            u[:, k] = tau
            twin.step(tau, dt)
            record(k + 1)
        margin = cop_margin(chain, cop, foot)
    tipped = np.abs(foot[..., 2]) > np.deg2rad(tip_deg)
    margin = np.where(tipped, np.nan, margin)  # on an edge or in the air: no margin to speak of
    slipped = np.abs(foot[..., 0]) > slip_m  # from where it stood before the push (x = 0)
    fell = ~standing(chain, FallLimits.of(chain, max_velocity), x) | grounded
    events = np.stack([diverged, tipped, slipped, fell])  # a tie goes to the first
    first = np.where(events.any(-1), np.argmax(events, axis=-1), T + 1)  # (4, P)
    which = np.argmin(first, axis=0)
    happened = first.min(axis=0) <= T
    names = np.array(["diverged", "foot tips", "foot slips", "falls"])
    outcome = np.where(happened, names[which], "stands")
    event_time = np.where(happened, first.min(axis=0) * dt, np.nan)
    return TwinTrial(dt, x, u, foot, fz, fx, cop, margin, outcome, event_time, {"kind": spec.kind})
