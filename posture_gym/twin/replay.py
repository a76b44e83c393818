"""Controllers replayed in the MuJoCo twin, on a real foot: what a full-physics robot does.

:func:`replay_in_twin` pushes P robots in one :class:`~posture_gym.twin.simulator.MuJoCoTwin`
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

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from posture_gym._checks import integer, positive
from posture_gym.control.policy import Plan
from posture_gym.model import PlanarChain
from posture_gym.objectives import ObjectiveDefinition, Objectives, evaluate
from posture_gym.push import PushSpec, acts_during, check_push_mode
from posture_gym.task import FallLimits, standing
from posture_gym.trajectory import Trajectory
from posture_gym.twin.foot import SLIP_M, TIP_DEG, cop_margin, foot_events
from posture_gym.twin.mjcf import TwinSettings
from posture_gym.twin.push import push_in_twin
from posture_gym.twin.simulator import MuJoCoTwin, check_control_step

Array = NDArray[np.float64]

OUTCOMES = ("stands", "foot tips", "foot slips", "falls", "diverged")
"""What a trial in the twin can end in."""
EVENTS = ("diverged", "foot tips", "foot slips", "falls")
"""The outcomes other than standing, in the order a tie between them is resolved."""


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

    def objectives(
        self, chain: PlanarChain, tolerance_deg: float = 5.0, definition: ObjectiveDefinition | None = None
    ) -> Objectives:
        """f1-f3 and the extras of the chain's motion in the twin (as the model's are)."""
        trajectory = Trajectory(self.x, self.u, self.dt)
        return evaluate(trajectory, chain, tolerance_deg=tolerance_deg, definition=definition)

    def row(self, i: int) -> dict[str, Any]:
        return {
            "outcome": str(self.outcome[i]),
            "event_time": float(self.event_time[i]),
            "max_tilt_deg": float(self.max_tilt_deg[i]),
            "max_slip_m": float(self.max_slip_m[i]),
            "min_cop_margin": float(self.min_margin[i]),
        }


def replay_in_twin(
    chain: PlanarChain,
    plan: Plan | Any,
    push: PushSpec | dict[str, Any] | None,
    steps: int,
    dt: float = 0.01,
    settings: TwinSettings | None = None,
    act_during_push: bool = False,
    magnitudes: ArrayLike | None = None,
    tip_deg: float = TIP_DEG,
    slip_m: float = SLIP_M,
    max_velocity: float = 25.0,
    push_mode: str = "unactuated",
) -> TwinTrial:
    """Push and then run every robot of ``plan`` for ``steps`` control steps in the twin.

    ``plan``: a :class:`~posture_gym.control.policy.Plan` (P robots), or a controller with
    the plan's ``torque(k, x)`` face and a ``batch_size`` (an
    :class:`~posture_gym.control.mpc.MPCPolicy`: it replans from the twin's states).

    ``act_during_push``: the controller acts from the push's start (``plan`` then starts
    there, planned from the state before the push) instead of the joints being
    unactuated until the push ends; the time series start when the push ends, as the
    unactuated reading's objectives do (``posture-gym validate``'s second reading).
    ``push_mode="actuated"``: the episode of ``FourLinkImpulseMuJoCo-v0(push_mode=
    "actuated")``, the ``steps`` control steps starting with a force push's start, the
    controller acting during it (so the series and the objectives count from there).
    ``magnitudes`` (P,): a push of the same kind and duration but its own size per robot
    (for envelopes).
    """
    replanning = not isinstance(plan, Plan)
    if replanning and not callable(getattr(plan, "torque", None)):
        raise ValueError(
            f"plan must be a posture_gym.control.Plan or a controller with torque(k, x) "
            f"(an MPCPolicy), got {type(plan).__name__}"
        )
    if not isinstance(chain, PlanarChain):
        raise ValueError(f"chain must be a PlanarChain, got {type(chain).__name__}")
    T = integer("steps", steps, minimum=1)
    tip_deg, slip_m = positive("tip_deg", tip_deg), positive("slip_m", slip_m)
    spec = PushSpec.parse(push).fixed("replay_in_twin")
    P = (plan.batch_size or 1) if replanning else len(plan.x)
    mags = np.broadcast_to(
        np.asarray(spec.magnitude if magnitudes is None else magnitudes, dtype=np.float64), (P,)
    )
    if not np.all(np.isfinite(mags)):
        raise ValueError("push magnitudes must be finite")
    twin = MuJoCoTwin(chain, settings, copies=P)
    check_control_step(dt, twin.timestep)
    if acts_during(check_push_mode(push_mode), spec):
        twin.schedule_push(mags, spec.duration)
        series = _run(twin, plan, 0, T, dt)
        return _classify(chain, series, dt, tip_deg, slip_m, max_velocity, spec.kind)
    steps_taken, _ = push_in_twin(twin, spec, dt, mags, plan if act_during_push else None)
    series = _run(twin, plan, steps_taken if act_during_push else 0, T, dt)
    return _classify(chain, series, dt, tip_deg, slip_m, max_velocity, spec.kind)


def _run(twin: MuJoCoTwin, plan: Plan | Any, offset: int, T: int, dt: float) -> dict[str, NDArray]:
    """``T`` control steps of ``plan`` (from its step ``offset``) in ``twin``, recording the
    chain state, torque, foot pose, ground reaction and which robots have a link on the
    floor or went unstable at every step."""
    P, n = twin.copies, twin.chain.n
    s = {
        "x": np.empty((P, T + 1, 2 * n)),
        "u": np.empty((P, T, n)),
        "foot": np.empty((P, T + 1, 3)),
        **{key: np.empty((P, T + 1)) for key in ("fz", "fx", "cop")},
        "grounded": np.zeros((P, T + 1), dtype=bool),  # a link on the floor
        "diverged": np.zeros((P, T + 1), dtype=bool),
    }

    def record(k: int) -> None:
        s["x"][:, k] = twin.chain_state()
        s["foot"][:, k] = twin.foot_pose()
        c = twin.contact()
        s["fz"][:, k], s["fx"][:, k], s["cop"][:, k] = c.fz, c.fx, c.cop
        s["grounded"][:, k] = twin.links_on_floor()
        s["diverged"][:, k] |= twin.unstable

    record(0)
    last = np.where(np.isfinite(s["x"][:, 0]), s["x"][:, 0], 0.0)
    with np.errstate(all="ignore"):
        for k in range(T):
            state = s["x"][:, k]
            # a blown-up robot's controller sees its plan's state (a replanning one its last)
            fallback = plan.x[:, min(k + offset, plan.horizon)] if isinstance(plan, Plan) else last
            safe = np.where(np.isfinite(state), state, fallback)
            last = safe
            tau = plan.torque(k + offset, safe)
            s["diverged"][:, k + 1] = ~np.all(np.isfinite(tau), axis=1)
            s["u"][:, k] = tau
            twin.step(tau, dt)
            record(k + 1)
    return s


def _classify(
    chain: PlanarChain,
    s: dict[str, NDArray],
    dt: float,
    tip_deg: float,
    slip_m: float,
    max_velocity: float,
    kind: str,
) -> TwinTrial:
    """Each robot's outcome: the first of its events (see the module docstring)."""
    x, foot = s["x"], s["foot"]
    T = x.shape[1] - 1
    with np.errstate(all="ignore"):
        margin = cop_margin(chain, s["cop"], foot)
    tipped, slipped = foot_events(foot, 0.0, tip_deg, slip_m)  # slid from where it stood: x = 0
    margin = np.where(tipped, np.nan, margin)  # on an edge or in the air: no margin to speak of
    fell = ~standing(chain, FallLimits.of(chain, max_velocity), x) | s["grounded"]
    events = np.stack([s["diverged"], tipped, slipped, fell])  # a tie goes to the first
    first = np.where(events.any(-1), np.argmax(events, axis=-1), T + 1)  # (4, P)
    which = np.argmin(first, axis=0)
    happened = first.min(axis=0) <= T
    outcome = np.where(happened, np.array(EVENTS)[which], "stands")
    event_time = np.where(happened, first.min(axis=0) * dt, np.nan)
    return TwinTrial(
        dt, x, s["u"], foot, s["fz"], s["fx"], s["cop"], margin, outcome, event_time, {"kind": kind}
    )
