"""The free-floating manipulator: robot description and its kinematics.

Conventions (see ``docs/conventions.md``):

* The base frame has its origin at the base centre of mass. Every quantity the
  kinematic functions return is expressed in the base frame unless its name
  says otherwise.
* Link ``i`` is moved by joint ``i``. Standard (distal) Denavit-Hartenberg: the
  frame of link ``i`` is ``F_parent * Rz(theta_i + phi_i) * Tz(d_i) * Tx(a_i) * Rx(alpha_i)``,
  so joint ``i`` turns about the z axis of its parent's frame. Links whose
  parent is the base hang from the *mount* frame ``Rz(theta_0) Tz(d_0) Tx(a_0) Rx(alpha_0)``.
* Total linear and angular momentum are zero and the system centre of mass sits
  at the inertial origin.

The functions here are backend-generic (see :mod:`sbms_bench.spatial`): joint
angles may be floats, numpy arrays (a batch) or CasADi ``SX``. ``ops`` is the
module providing ``sin``/``cos`` (``numpy`` or ``casadi``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from . import spatial as sp
from .spatial import Mat, Vec


@dataclass(frozen=True)
class Link:
    """One rigid link moved by one revolute joint."""

    name: str
    parent: int  # index of the parent link, -1 for the base
    theta: float  # DH joint offset: joint angle phi = 0 means DH angle theta
    d: float
    a: float
    alpha: float
    mass: float
    com: Vec  # centre of mass in the link frame, m
    inertia: Mat  # about the centre of mass, in the link frame, kg m^2
    lower: float  # joint limits, rad
    upper: float


@dataclass(frozen=True)
class Robot:
    """Immutable description of a free-floating robot (base + tree of links)."""

    name: str
    base_mass: float
    base_inertia: Mat  # about the base centre of mass, base frame
    mount: tuple[float, float, float, float]  # (theta, d, a, alpha) base -> first joint axis frame
    links: tuple[Link, ...]
    ee_link: int = -1  # link carrying the end effector (-1: last link)
    ee_offset: Vec = sp.ZERO3  # end-effector point in that link's frame
    meta: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def n(self) -> int:
        return len(self.links)

    @property
    def ee_index(self) -> int:
        return self.ee_link % self.n

    @cached_property
    def total_mass(self) -> float:
        return self.base_mass + sum(link.mass for link in self.links)

    @cached_property
    def lower(self) -> np.ndarray:
        return np.array([link.lower for link in self.links])

    @cached_property
    def upper(self) -> np.ndarray:
        return np.array([link.upper for link in self.links])

    def scaled_base(self, factor: float) -> "Robot":
        """The same robot with base mass and inertia multiplied by ``factor``."""
        inertia = tuple(tuple(factor * v for v in row) for row in self.base_inertia)
        return Robot(self.name, self.base_mass * factor, inertia, self.mount, self.links,
                     self.ee_link, self.ee_offset, self.meta)


def _dh(d, a, alpha_c, alpha_s, ct, st) -> tuple[Mat, Vec]:
    """Rotation and translation of Rz(theta) Tz(d) Tx(a) Rx(alpha), given cos/sin."""
    rz = sp.rot_z(ct, st)
    rot = sp.matmul(rz, sp.rot_x(alpha_c, alpha_s))
    trans = (sp.mul(a, ct), sp.mul(a, st), d)
    return rot, trans


@dataclass
class Kinematics:
    """Per-link quantities of one configuration (scratch data of one computation)."""

    rot: list  # link frame -> base frame rotation
    origin: list  # link frame origin, base frame
    axis: list  # joint axis (unit), base frame
    axis_point: list  # a point on the joint axis, base frame
    com: list  # link centre of mass, base frame
    ee: Vec  # end-effector point, base frame
    ee_rot: Mat
    system_com: Vec  # system centre of mass, base frame


def forward_kinematics(robot: Robot, phi, ops, joint_trig=None) -> Kinematics:
    """Frames, joint axes and centres of mass of every link in the base frame.

    ``joint_trig``, if given, is a list of (cos, sin) of ``phi_i + theta_i`` that
    the caller already has; ``phi`` is then not used.
    """
    th0, d0, a0, al0 = robot.mount
    mount_rot, mount_org = _dh(d0, a0, float(np.cos(al0)), float(np.sin(al0)),
                               float(np.cos(th0)), float(np.sin(th0)))
    rot, origin, axis, axis_point, com = [], [], [], [], []
    for i, link in enumerate(robot.links):
        if link.parent < 0:
            prot, porg = mount_rot, mount_org
        else:
            prot, porg = rot[link.parent], origin[link.parent]
        if joint_trig is None:
            q = phi[i] + link.theta
            cq, sq = ops.cos(q), ops.sin(q)
        else:
            cq, sq = joint_trig[i]
        lrot, ltrans = _dh(link.d, link.a, float(np.cos(link.alpha)), float(np.sin(link.alpha)), cq, sq)
        r = sp.matmul(prot, lrot)
        o = sp.vadd(porg, sp.matvec(prot, ltrans))
        rot.append(r)
        origin.append(o)
        axis.append(tuple(prot[k][2] for k in range(3)))
        axis_point.append(porg)
        com.append(sp.vadd(o, sp.matvec(r, link.com)))
    e = robot.ee_index
    ee = sp.vadd(origin[e], sp.matvec(rot[e], robot.ee_offset))
    mc = sp.ZERO3
    for link, c in zip(robot.links, com):
        mc = sp.vadd(mc, sp.vscale(link.mass, c))
    system_com = sp.vscale(1.0 / robot.total_mass, mc)
    return Kinematics(rot, origin, axis, axis_point, com, ee, rot[e], system_com)


def joint_twists(robot: Robot, kin: Kinematics, dphi) -> list[tuple[Vec, Vec]]:
    """Twist (omega, v_O) of every link relative to the base, in the base frame.

    ``v_O`` is the velocity of the point coinciding with the base origin, so the
    velocity of a point ``p`` of link ``i`` is ``v_O + omega x p``.
    """
    twists: list[tuple[Vec, Vec]] = []
    for i, link in enumerate(robot.links):
        k = sp.vscale(dphi[i], kin.axis[i])
        w, v = k, sp.cross(kin.axis_point[i], k)
        if link.parent >= 0:
            pw, pv = twists[link.parent]
            w, v = sp.vadd(pw, w), sp.vadd(pv, v)
        twists.append((w, v))
    return twists


def point_velocity(twist: tuple[Vec, Vec], p: Vec) -> Vec:
    return sp.vadd(twist[1], sp.cross(twist[0], p))


def system_inertia(robot: Robot, kin: Kinematics) -> Mat:
    """I_s: inertia of the whole system about its centre of mass (base frame)."""
    c = kin.system_com
    total = sp.madd(robot.base_inertia, sp.point_inertia(robot.base_mass, sp.vscale(-1.0, c)))
    for link, r, p in zip(robot.links, kin.rot, kin.com):
        total = sp.madd(total, sp.congruence(r, link.inertia))
        total = sp.madd(total, sp.point_inertia(link.mass, sp.vsub(p, c)))
    return total


def coupling_momentum(robot: Robot, kin: Kinematics, dphi) -> Vec:
    """I_m dphi: angular momentum about the system CoM caused by the joint motion
    alone (base frame, base held still)."""
    c = kin.system_com
    h = sp.ZERO3
    for link, r, p, tw in zip(robot.links, kin.rot, kin.com, joint_twists(robot, kin, dphi)):
        h = sp.vadd(h, sp.matvec(sp.congruence(r, link.inertia), tw[0]))
        h = sp.vadd(h, sp.vscale(link.mass, sp.cross(sp.vsub(p, c), point_velocity(tw, p))))
    return h


def base_angular_velocity(robot: Robot, phi, dphi, ops, joint_trig=None) -> Vec:
    """omega_b = -I_s^-1 I_m dphi (paper eq. 6), base frame."""
    kin = forward_kinematics(robot, phi, ops, joint_trig)
    return sp.vscale(-1.0, sp.solve_spd3(system_inertia(robot, kin), coupling_momentum(robot, kin, dphi)))


def base_position(robot: Robot, phi, rot_base: Mat, ops) -> Vec:
    """Base CoM in the inertial frame: the system CoM stays at the origin."""
    kin = forward_kinematics(robot, phi, ops)
    return sp.vscale(-1.0, sp.matvec(rot_base, kin.system_com))


# ---------------------------------------------------------------------------
# Dense numpy helpers for one configuration (tests, Jacobians, reporting).


def _dense(robot: Robot, phi) -> dict:
    """Positions and n-column velocity Jacobians (base frame) at one configuration."""
    n = robot.n
    phi_b = tuple(np.full(n, float(p)) for p in phi)
    kin = forward_kinematics(robot, phi_b, np)
    tws = joint_twists(robot, kin, tuple(np.eye(n)))

    def cols(v) -> np.ndarray:
        return np.array([np.broadcast_to(np.asarray(x, float), (n,)) for x in v])

    ee_tw = tws[robot.ee_index]
    com_v = sum(link.mass * cols(point_velocity(tw, p)) for link, tw, p in zip(robot.links, tws, kin.com))
    return {
        "ee": cols(kin.ee)[:, 0], "com": cols(kin.system_com)[:, 0],
        "ee_v": cols(point_velocity(ee_tw, kin.ee)), "ee_w": cols(ee_tw[0]),
        "com_v": com_v / robot.total_mass,
        "omega_map": -np.linalg.solve(
            np.array([[float(np.asarray(x).ravel()[0]) for x in row] for row in system_inertia(robot, kin)]),
            cols(coupling_momentum(robot, kin, tuple(np.eye(n))))),
    }


def omega_map(robot: Robot, phi) -> np.ndarray:
    """The 3 x n matrix A(phi) with omega_b = A(phi) dphi (= -I_s^-1 I_m)."""
    return _dense(robot, phi)["omega_map"]


def ee_relative(robot: Robot, phi) -> tuple[np.ndarray, np.ndarray]:
    """End effector relative to the system CoM (base frame) and its 3 x n Jacobian
    at fixed base attitude."""
    d = _dense(robot, phi)
    return d["ee"] - d["com"], d["ee_v"] - d["com_v"]


def system_com_base(robot: Robot, phi) -> np.ndarray:
    """System centre of mass relative to the base CoM, base frame, at one configuration."""
    return _dense(robot, phi)["com"]


def fixed_base_jacobian(robot: Robot, phi) -> np.ndarray:
    """6 x n end-effector Jacobian (linear; angular, base frame) with the base held fixed."""
    d = _dense(robot, phi)
    return np.vstack([d["ee_v"], d["ee_w"]])


def generalized_jacobian(robot: Robot, phi, rot_base: np.ndarray | None = None) -> np.ndarray:
    """J*(phi): 6 x n map from joint rates to the end effector's linear and angular
    velocity in the inertial frame, for the free-floating system (paper eq. 7-8).

    ``rot_base`` is the base attitude (base -> inertial); by default the identity,
    which gives J* expressed in the base frame.
    """
    d = _dense(robot, phi)
    a, rel = d["omega_map"], d["ee"] - d["com"]
    lin = -np.cross(rel[:, None], a, axis=0) + d["ee_v"] - d["com_v"]  # omega x rel = -rel x omega
    r = np.eye(3) if rot_base is None else np.asarray(rot_base)
    return np.vstack([r @ lin, r @ (a + d["ee_w"])])


def validate_inertia(inertia: np.ndarray, triangle: bool = True) -> str | None:
    """Why ``inertia`` is not a physical inertia tensor, or None if it is.

    ``triangle=False`` skips the triangle inequality of the principal moments and
    checks only what the momentum map needs (finite, symmetric, positive definite)."""
    inertia = np.asarray(inertia, dtype=float)
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        return "must be a finite 3x3 matrix"
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        return "is not symmetric"
    ev = np.linalg.eigvalsh(inertia)
    if ev[0] <= 0:
        return f"is not positive definite (eigenvalues {np.round(ev, 6).tolist()})"
    tol = 1e-12 * ev.sum()
    if triangle and ev[2] > ev[0] + ev[1] + tol:
        return (f"violates the triangle inequality: principal moments {np.round(ev, 6).tolist()}, "
                f"the largest exceeds the sum of the other two")
    return None
