"""The nonholonomic path-planning problem: decision vector -> objective (eq. 14).

``PlanningProblem`` is built from a validated :class:`PlanningSpec`. For a batch
of decision vectors it evaluates the base rate at every quadrature node of
every individual in one compiled pass, integrates the base attitude with a
Magnus scheme, and scores the final state.

kind ``sine-polynomial`` (paper-6dof): x = b, the trajectory ends at phi_d
(section 3.1 step 1), f = |dQ| / K_Q + |phi_d - phi(t_f)| / K_phi.
kind ``sine-polynomial-free`` (paper-6dof-free): x = [b, phi_f],
f = |dQ| / K_Q + |P_e(t_f) - P_ed| / K_pe.
|dQ| = min(|Q_d - Q_f|, |Q_d + Q_f|): the quaternion distance up to sign.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from . import attitude, spatial as sp
from .ik import UnreachableTarget, inverse_kinematics
from .kernels import AttitudeKernel, RateKernel, RowMap, default_backend, ee_relative_function
from .model import ee_relative, forward_kinematics, system_com_base
from . import plans
from .problem_file import PlanningSpec, ProblemFileError
from .quaternion import angle_between, distance, matrix, to_matrix
from .trajectory import SinePolynomial, final_phase, joint_state

# Bump when a change to the model, trajectory, kernels or scoring changes objective
# values: stored runs of the old code then count as stale and are recomputed.
EVALUATION_VERSION = 1


class PlanningProblem:
    """Problem API: ``dim``, ``lower``, ``upper``, ``evaluate(X)``, ``simulate(x)``."""

    def __init__(self, spec: PlanningSpec, backend: str | None = None):
        self.spec = spec
        self.name, self.description = spec.name, spec.description
        robot = self.robot = spec.robot
        n = robot.n
        self.free = spec.kind == "sine-polynomial-free"
        self.ee_initial = matrix(spec.q0) @ ee_relative(robot, spec.phi0)[0]
        # origin "initial-base-com": ee_target is measured from the base CoM at t = 0, which sits
        # at -R(q0) p_c(phi_0) from the system CoM (the inertial origin of every computed position)
        self.origin_offset = np.zeros(3)
        target = spec.ee_target if spec.ee_target is not None else self.ee_initial + spec.ee_displacement
        if spec.origin == "initial-base-com":
            self.origin_offset = -(matrix(spec.q0) @ system_com_base(robot, spec.phi0))
            if spec.ee_target is not None:  # a displacement is relative already
                target = spec.ee_target + self.origin_offset
        self.ee_target_requested = np.asarray(target, float)
        self.target_projection = 0.0
        if spec.phid is not None:
            phid = spec.phid
        else:
            try:  # an unreachable target is projected: phi_d minimises the miss, the target is where it lands
                ik = inverse_kinematics(robot, spec.qd, target, spec.phi0, project=spec.unreachable_target == "project")
            except UnreachableTarget as exc:
                raise ProblemFileError(spec.source, "task.ee_target", str(exc)) from None
            phid, target, self.target_projection = ik.phid, ik.target, ik.miss
        self.phid = phid
        self.ee_target = np.asarray(target, float)
        branch = spec.asin_branch
        self.traj = SinePolynomial(robot.lower, robot.upper, spec.phi0, phid, spec.tf,
                                   initial_branch="other" if branch in ("other", "other-initial") else "principal",
                                   final_branch="other" if branch in ("other", "other-final") else "principal")
        self.frame = spec.omega_frame  # how the base rate is integrated (attitude.FRAMES)
        lo = np.tile([spec.b7[0], spec.b6[0]], n)
        hi = np.tile([spec.b7[1], spec.b6[1]], n)
        if self.free:
            lo, hi = np.r_[lo, robot.lower], np.r_[hi, robot.upper]
        self.lower, self.upper = lo, hi
        self.dim = lo.size
        self.scheme, self.steps = spec.scheme, spec.steps
        self.nodes = attitude.nodes(spec.scheme, spec.steps)
        self.backend = backend or default_backend()
        if self.backend not in ("numba", "numpy"):
            raise ValueError(f"unknown backend {self.backend!r}; use 'numba' or 'numpy'")
        self.success_tolerances = (spec.ee_tolerance, spec.attitude_tolerance_deg)

    @cached_property
    def kernel(self) -> RateKernel:
        """Base rate at arbitrary nodes (simulation, symbolic form, numpy back end)."""
        return RateKernel(self.robot, self.traj, self.backend)

    @cached_property
    def _attitude_kernel(self) -> AttitudeKernel:
        return self._attitude_kernels(self.steps)

    def _attitude_kernels(self, steps: int) -> AttitudeKernel:
        cache = self.__dict__.setdefault("_kernels_by_steps", {})
        if steps not in cache:
            cache[steps] = AttitudeKernel(self.robot, self.traj, self.scheme, steps, self.frame)
        return cache[steps]

    def _integrate(self, b: np.ndarray, psif: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Final quaternions and their error estimates (rad) at ``steps`` steps."""
        if self.backend == "numba":
            return self._attitude_kernels(steps)(b, psif, self.spec.q0)
        omega = self.kernel(b, psif, self.nodes if steps == self.steps else attitude.nodes(self.scheme, steps))
        return attitude.integrate_with_estimate(self.scheme, self.spec.tf, omega, self.spec.q0, self.frame)

    def _final_quaternions(self, b: np.ndarray, psif: np.ndarray):
        """(q, error estimate, steps used) per row: rows whose estimated error
        exceeds ``integration.tolerance`` are redone with twice the steps, until
        they pass or ``integration.max_steps`` is reached."""
        q, estimate = self._integrate(b, psif, self.steps)
        used = np.full(len(q), self.steps)
        todo, steps = np.flatnonzero(~(estimate <= self.spec.tolerance)), self.steps
        while todo.size and 2 * steps <= self.spec.max_steps:
            steps *= 2
            q[todo], estimate[todo] = self._integrate(b[todo], psif[todo], steps)
            used[todo] = steps
            todo = todo[~(estimate[todo] <= self.spec.tolerance)]
        return q, estimate, used

    def __repr__(self) -> str:
        return f"PlanningProblem({self.name!r}, dim={self.dim})"

    # -- decision vectors -------------------------------------------------
    def check(self, X, source: str = "x") -> np.ndarray:
        """X as a float array (pop, dim); a clear ValueError otherwise."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise ValueError(f"{source}: {self.name} takes decision vectors of length {self.dim}, "
                             f"got shape {X.shape[1:] if X.ndim == 2 else X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{source}: decision vector contains NaN or infinity")
        return X

    def split(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(b, psi_f, phi_f) of a checked batch."""
        n = self.robot.n
        b = X[:, : 2 * n]
        if self.free:
            phif = X[:, 2 * n:]
            psif = np.array(final_phase(self.traj, list(phif.T), np)).T
        else:
            phif = np.broadcast_to(self.phid, (X.shape[0], n))
            psif = np.broadcast_to(self.traj.psif, (X.shape[0], n))
        return b, np.ascontiguousarray(psif), phif

    # -- evaluation ---------------------------------------------------------
    def final_attitude(self, X) -> np.ndarray:
        """Base quaternion at t_f, shape (pop, 4)."""
        X = self.check(X)
        b, psif, _ = self.split(X)
        return self._final_quaternions(b, psif)[0]

    def evaluate(self, X) -> np.ndarray:
        """Objective for a batch of decision vectors (pop, dim) -> (pop,)."""
        return self.evaluate_full(X)["objective"]

    def evaluate_full(self, X, plan: bool = False) -> dict[str, np.ndarray]:
        """Objective plus the final state: quaternion, end effector, errors, success.
        With ``plan=True`` also what each plan asks of the hardware (``plans.FIELDS``:
        peak joint speed and acceleration, joint travel, peak base rate, peak
        attitude deviation; one simulation per row, so not for the hot path)."""
        X = self.check(X)
        b, psif, phif = self.split(X)
        q, estimate, steps = self._final_quaternions(b, psif)
        result = self.score(q, b, psif, phif)
        result.update(integration_error_estimate=estimate, steps=steps)
        if plan:
            rows = [self.plan_metrics(x) for x in X]
            result.update({k: np.array([r[k] for r in rows]) for k in plans.FIELDS})
        return result

    def plan_metrics(self, x) -> dict:
        """What one plan asks of the hardware (see :mod:`sbms_bench.plans`)."""
        return self.simulate(x, samples=plans.SAMPLES).attrs["plan"]

    def score(self, q, b, psif, phif) -> dict[str, np.ndarray]:
        spec = self.spec
        phi_end, _, _ = joint_state(self.traj, list(b.T), list(psif.T), 1.0, np)
        phi_end = np.array(phi_end).T
        ee = self.ee_position(q, phi_end)
        ee_err = np.linalg.norm(ee - self.ee_target, axis=1)
        dq = distance(q, spec.qd)
        att_deg = np.degrees(angle_between(q, spec.qd))
        if self.free:
            objective = dq / spec.K_Q + ee_err / spec.K_pe
        else:
            objective = dq / spec.K_Q + np.linalg.norm(self.phid - phi_end, axis=1) / spec.K_phi
        return {
            "objective": objective, "quaternion": q, "ee": ee, "phi_final": phi_end,
            "attitude_error_deg": att_deg, "ee_error": ee_err,
            "success": (ee_err <= spec.ee_tolerance) & (att_deg <= spec.attitude_tolerance_deg),
        }

    @cached_property
    def _ee_relative(self) -> RowMap:
        return RowMap(ee_relative_function(self.robot), self.backend)

    def ee_position(self, q: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Inertial end-effector position for base attitudes q (pop, 4), joints phi (pop, n)."""
        rel = tuple(self._ee_relative(np.atleast_2d(phi)).T)
        rot = to_matrix(tuple(np.asarray(q).T))
        return np.stack(sp.matvec(rot, rel), axis=-1)

    # -- trajectories -------------------------------------------------------
    def simulate(self, x, samples: int = 501):
        """Full time series of one solution as a pandas DataFrame (see docs/conventions.md);
        ``frame.attrs["plan"]`` holds what the plan asks of the hardware (:mod:`plans`)."""
        import pandas as pd

        X = self.check(x)
        if X.shape[0] != 1:
            raise ValueError("simulate takes one decision vector")
        if samples < 2:
            raise ValueError("samples must be at least 2")
        b, psif, _ = self.split(X)
        n = self.robot.n
        # step boundaries on the sample grid, at least as fine as evaluate's (refined) steps
        needed = int(self._final_quaternions(b, psif)[2][0])
        per = max(1, -(-needed // (samples - 1)))
        steps = per * (samples - 1)
        omega = self.kernel(b, psif, attitude.nodes(self.scheme, steps))[:, 0, :]
        q = attitude.cumulative(self.scheme, self.spec.tf, omega, self.spec.q0, self.frame)[::per]
        s = np.linspace(0.0, 1.0, samples)
        phi, dphi, _ = joint_state(self.traj, list(b[0]), list(psif[0]), s, np)
        phi, dphi = np.array(phi).T, np.array(dphi).T
        w = self.kernel(b, psif, s)[:, 0, :].T
        kin = forward_kinematics(self.robot, list(phi.T), np)
        rot = to_matrix(tuple(q.T))
        base = -np.stack(sp.matvec(rot, kin.system_com), axis=-1)
        ee = np.stack(sp.matvec(rot, sp.vsub(kin.ee, kin.system_com)), axis=-1)
        cols = {"t": s * self.spec.tf}
        cols.update({f"phi{i + 1}": phi[:, i] for i in range(n)})
        cols.update({f"dphi{i + 1}": dphi[:, i] for i in range(n)})
        cols.update({k: q[:, j] for j, k in enumerate(("qw", "qx", "qy", "qz"))})
        cols.update({k: base[:, j] for j, k in enumerate(("base_x", "base_y", "base_z"))})
        cols.update({k: w[:, j] for j, k in enumerate(("wx", "wy", "wz"))})
        cols.update({k: ee[:, j] for j, k in enumerate(("ee_x", "ee_y", "ee_z"))})
        frame = pd.DataFrame(cols)
        frame.attrs["plan"] = plans.from_samples(self, frame, b[0], psif[0])
        return frame

    # -- symbolic form ------------------------------------------------------
    @cached_property
    def casadi_objective(self):
        """CasADi Function x -> f(x), the same objective built symbolically from
        the same model, trajectory and integrator code (for exact derivatives)."""
        from .symbolic import objective_function

        return objective_function(self)

    def info(self) -> dict:
        """The resolved task: what the file asked for and what it became."""
        return {
            "name": self.name, "kind": self.spec.kind, "dim": self.dim, "tf": self.spec.tf,
            "phi0_deg": np.degrees(self.spec.phi0).tolist(), "phid_deg": np.degrees(self.phid).tolist(),
            "q0": self.spec.q0.tolist(), "qd": self.spec.qd.tolist(),
            "ee_initial": self.ee_initial.tolist(), "ee_target": self.ee_target.tolist(),
            "ee_target_requested": self.ee_target_requested.tolist(),
            "target_projection_m": self.target_projection, "scheme": self.scheme, "steps": self.steps,
            "integration_tolerance": self.spec.tolerance, "max_steps": self.spec.max_steps, "digest": self.digest,
            # only for a non-default reading, so that the project's reading reports what it always did
            **({"reading": self.spec.reading, "origin_offset": self.origin_offset.tolist()}
               if self.spec.reading else {}),
        }

    @cached_property
    def digest(self) -> str:
        """Digest of everything that changes a value this problem computes: the
        robot, the resolved task (phi_d and the target bits included), bounds,
        objective weights, success tolerances, integration settings, back end,
        EVALUATION_VERSION and any non-default reading (``spec.reading``: added
        only when there is one, so the project's reading keeps its digest). Part
        of every run's identity: a changed problem never reuses stored runs."""
        from dataclasses import asdict

        from .suite import stable_hash

        spec, robot = self.spec, asdict(self.robot)
        robot.pop("meta")
        reading = {"reading": spec.reading} if spec.reading else {}
        return stable_hash({**reading,
            "version": EVALUATION_VERSION, "kind": spec.kind, "robot": robot, "tf": spec.tf, "phi0": spec.phi0,
            "q0": spec.q0, "qd": spec.qd, "phid": self.phid, "ee_target": self.ee_target, "lower": self.lower,
            "upper": self.upper, "K_Q": spec.K_Q, "K_phi": spec.K_phi, "K_pe": spec.K_pe,
            "success": self.success_tolerances, "scheme": spec.scheme, "steps": spec.steps,
            "tolerance": spec.tolerance, "max_steps": spec.max_steps, "backend": self.backend})
