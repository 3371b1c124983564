"""The planning objective as a CasADi expression, for exact derivatives.

Built from the very functions the numeric path compiles: the rate function and
the Magnus step function of :mod:`sbms_bench.kernels` (model, trajectory and
integrator code traced to SX), chained with ``map`` and ``mapaccum`` so that
CasADi's reverse mode stays cheap, and the scoring of :mod:`sbms_bench.planning`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import spatial as sp
from .attitude import SCHEMES
from .kernels import step_function
from .model import forward_kinematics
from .quaternion import to_matrix
from .trajectory import final_phase, joint_state


def objective_function(problem) -> ca.Function:
    """CasADi Function ``objective(x) -> f`` equal to ``problem.evaluate``."""
    spec, traj, robot = problem.spec, problem.traj, problem.robot
    n = robot.n
    x = ca.MX.sym("x", problem.dim)
    b = x[: 2 * n]
    if problem.free:
        phif = [x[2 * n + i] for i in range(n)]
        psif = ca.vertcat(*final_phase(traj, phif, ca))
    else:
        psif = ca.DM(traj.psif)
    nodes = problem.nodes
    k = nodes.size
    omega = problem.kernel.function.map(k)(ca.repmat(b, 1, k), ca.repmat(psif, 1, k), ca.DM(nodes).T)
    m = len(SCHEMES[problem.scheme])
    # one column per step: the 3m node rates of that step, as step_function takes them
    rates = ca.reshape(omega, 3 * m, problem.steps)
    step = step_function(problem.scheme, spec.tf / problem.steps, problem.frame)
    qs = step.mapaccum(problem.steps)(ca.DM(spec.q0), rates)
    qv = qs[:, -1]
    q = tuple(qv[i] for i in range(4))
    phi_end, _, _ = joint_state(traj, [b[i] for i in range(2 * n)], [psif[i] for i in range(n)], 1.0, ca)
    kin = forward_kinematics(robot, phi_end, ca)
    ee = ca.vertcat(*sp.matvec(to_matrix(q), sp.vsub(kin.ee, kin.system_com)))
    qd = ca.DM(spec.qd)
    dist = ca.fmin(ca.norm_2(qv - qd), ca.norm_2(qv + qd))
    if problem.free:
        f = dist / spec.K_Q + ca.norm_2(ee - ca.DM(problem.ee_target)) / spec.K_pe
    else:
        f = dist / spec.K_Q + ca.norm_2(ca.DM(problem.phid) - ca.vertcat(*phi_end)) / spec.K_phi
    return ca.Function("objective", [x], [f], ["x"], ["f"])


def numeric_check(problem, X: np.ndarray) -> np.ndarray:
    """The CasADi objective evaluated at the rows of X (for tests and solvers)."""
    fn = problem.casadi_objective
    return np.array([float(fn(row)) for row in np.atleast_2d(X)])
