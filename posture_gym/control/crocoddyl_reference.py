"""The four-link robot and its ILQR problem in crocoddyl (the `bench` extra), for comparisons.

Pinocchio works in 3-D with gravity along -z: the robot lives in the x-z plane, each
joint a revolute joint about +y. A rotation about +y tilts +z toward +x, while our
angles turn counter-clockwise in the x-y plane from +x, so

    q_pin = S * (q - q_upright),   S = -1,   tau_pin = -tau,

with the arm's joint frame turned by pi so that q_pin = 0 is the hanging arm.
Crocoddyl's Euler integrator is semi-implicit (v+ = v + dt a, q+ = q + dt v+), the
same scheme as ours, and its running costs are multiplied by dt: our cost with
``running_scale=dt, terminal_scale=1``.

Requires ``pip install crocoddyl "pin==4.0.0" "libpinocchio==4.0.0"``: with pin 4.1.0 the
default pairing runs without gravity, so :func:`check_one_step` compares a step of
crocoddyl's dynamics with ours before anything is trusted.
"""

from __future__ import annotations

import numpy as np

from posture_gym.model import UPRIGHT_STATE, FourLinkModel


def pinocchio_model(model: FourLinkModel):
    import pinocchio as pin

    pm = pin.Model()
    parent = 0
    for i in range(4):
        if i == 0:
            placement = pin.SE3.Identity()
        else:
            rot = pin.utils.rpyToMatrix(0.0, np.pi, 0.0) if i == 3 else np.eye(3)
            placement = pin.SE3(rot, np.array([0.0, 0.0, model.lengths[i - 1]]))
        joint = pm.addJoint(parent, pin.JointModelRY(), placement, f"joint{i + 1}")
        lever = np.array([0.0, 0.0, model.com_fractions[i] * model.lengths[i]])
        pm.appendBodyToJoint(
            joint, pin.Inertia(float(model.masses[i]), lever, np.zeros((3, 3))), pin.SE3.Identity()
        )
        parent = joint
    pm.gravity = pin.Motion(np.array([0.0, 0.0, -model.gravity, 0.0, 0.0, 0.0]))
    limit = float(model.torque_limit.max())
    pm.effortLimit = np.full(4, limit)
    return pm


def to_pin(x: np.ndarray) -> np.ndarray:
    """Our state to pinocchio's (the map is its own inverse up to the offset)."""
    return -(np.asarray(x, dtype=float) - UPRIGHT_STATE)


def from_pin(x_pin: np.ndarray) -> np.ndarray:
    return UPRIGHT_STATE - np.asarray(x_pin, dtype=float)


def shooting_problem(model: FourLinkModel, x0: np.ndarray, weights: np.ndarray, horizon: int, dt: float):
    """Crocoddyl problem: Q = Qf = diag(w[:8]), R = diag(w[8:]), target upright."""
    import crocoddyl

    pm = pinocchio_model(model)
    state = crocoddyl.StateMultibody(pm)
    actuation = crocoddyl.ActuationModelFull(state)
    weights = np.asarray(weights, dtype=float)
    x_ref = np.zeros(8)  # upright in pinocchio coordinates

    def costs(with_control: bool):
        cm = crocoddyl.CostModelSum(state, actuation.nu)
        x_res = crocoddyl.ResidualModelState(state, x_ref, actuation.nu)
        cm.addCost(
            "state",
            crocoddyl.CostModelResidual(
                state, crocoddyl.ActivationModelWeightedQuad(weights[:8].copy()), x_res
            ),
            1.0,
        )
        if with_control:
            u_res = crocoddyl.ResidualModelControl(state, actuation.nu)
            cm.addCost(
                "control",
                crocoddyl.CostModelResidual(
                    state, crocoddyl.ActivationModelWeightedQuad(weights[8:].copy()), u_res
                ),
                1.0,
            )
        return cm

    running = crocoddyl.IntegratedActionModelEuler(
        crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs(True)), dt
    )
    terminal = crocoddyl.IntegratedActionModelEuler(
        crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs(False)), 0.0
    )
    limit = float(model.torque_limit.max())
    running.u_lb, running.u_ub = np.full(4, -limit), np.full(4, limit)
    return crocoddyl.ShootingProblem(to_pin(x0), [running] * horizon, terminal)


def check_one_step(model: FourLinkModel, dt: float = 0.01, seed: int = 0) -> float:
    """Max difference between one crocoddyl Euler step and ours (semi-implicit Euler)."""
    rng = np.random.default_rng(seed)
    x = UPRIGHT_STATE + rng.normal(0, 0.2, 8)
    tau = rng.normal(0, 50, 4)
    problem = shooting_problem(model, x, np.ones(12), 1, dt)
    data = problem.runningModels[0].createData()
    problem.runningModels[0].calc(data, to_pin(x), -tau)
    ddq = model.forward_dynamics(x[:4], x[4:], tau)
    v = x[4:] + dt * ddq
    ours = np.concatenate([x[:4] + dt * v, v])
    return float(np.abs(from_pin(data.xnext) - ours).max())
