"""An independently built MuJoCo chain (q_mujoco = q - pi/2 at the ankle), to check the chain against."""

from __future__ import annotations

import numpy as np

mujoco = __import__("pytest").importorskip("mujoco")


def mjcf(chain) -> str:
    """Hinges about (0, -1, 0) in the x-z plane, every link up (+z) at qpos = 0, point
    masses as tiny-inertia bodies, and a massless body at the push point (the push is
    applied there with ``mj_applyFT``: MuJoCo 4 puts a massless body's ``xfrc_applied``
    at an inertial frame of its own, not at the body's origin)."""
    body, close = "", ""
    for j in range(chain.n):
        c, length, mass = (float(a[j]) for a in (chain.com_fractions, chain.lengths, chain.masses))
        pos = "0 0 0" if j == 0 else f"0 0 {float(chain.lengths[j - 1])!r}"
        body += (
            f'<body name="link{j}" pos="{pos}"><joint name="q{j}" type="hinge" axis="0 -1 0"/>'
            f'<inertial pos="0 0 {c * length!r}" mass="{mass!r}" diaginertia="1e-12 1e-12 1e-12"/>'
        )
        if j == chain.push_link:
            body += f'<body name="push" pos="0 0 {length!r}"/>'
        close += "</body>"
    return (
        f'<mujoco><option gravity="0 0 {-float(chain.gravity)!r}"/><worldbody>{body}{close}'
        "</worldbody></mujoco>"
    )


class MujocoChain:
    def __init__(self, chain):
        self.chain = chain
        self.model = mujoco.MjModel.from_xml_string(mjcf(chain))
        self.data = mujoco.MjData(self.model)
        self.offset = np.r_[np.pi / 2, np.zeros(chain.n - 1)]
        self.push_body = self.model.body("push").id

    def _set(self, q, dq, tau=None, force=None):
        d = self.data
        d.qpos[:] = np.asarray(q) - self.offset
        d.qvel[:] = dq
        d.qfrc_applied[:] = 0.0 if tau is None else tau
        if force is not None:  # at the push body's origin; our (x, y) is MuJoCo's (x, z)
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_comPos(self.model, d)  # the Jacobian mj_applyFT uses
            point = d.xpos[self.push_body].copy()
            f3 = np.array([force[0], 0.0, force[1]])
            qfrc = np.zeros(self.chain.n)
            mujoco.mj_applyFT(self.model, d, f3, np.zeros(3), point, self.push_body, qfrc)
            d.qfrc_applied[:] += qfrc

    def mass_matrix(self, q):
        self._set(q, np.zeros(self.chain.n))
        mujoco.mj_forward(self.model, self.data)
        out = np.zeros((self.chain.n, self.chain.n))
        mujoco.mj_fullM(self.model, self.data, out)  # MuJoCo >= 3.5: (model, data, dst)
        return out

    def bias(self, q, dq):
        self._set(q, dq)
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_bias.copy()

    def forward_dynamics(self, q, dq, tau, force):
        self._set(q, dq, tau, force)
        mujoco.mj_forward(self.model, self.data)
        return self.data.qacc.copy()
