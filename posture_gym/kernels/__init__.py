"""Compiled (numba) kernels: the one implementation of every formula of the robot.

* :mod:`posture_gym.kernels.dynamics`: the planar chain's mass matrix, bias forces,
  forward and inverse dynamics with exact derivatives, impulse map, kinematics,
  centre of mass, zero-moment point and energy, for any number of links;
* :mod:`posture_gym.kernels.integrators`: semi-implicit Euler and RK4 steps with
  their exact Jacobians;
* :mod:`posture_gym.kernels.task`: the balance task's env step (integration, fall
  test, reward, ZMP) and the push simulation, shared by the single and the vector env.

Every public kernel works on a batch ``(B, ...)`` of robots and writes into output
arrays the caller allocates; :class:`posture_gym.model.PlanarChain` is the friendly,
validated, shape-flexible front end. Kernels are compiled with ``cache=True``, so a
fresh install pays the compilation once (see README); ``NUMBA_CACHE_DIR`` moves the
cache when the package directory is read-only.
"""
