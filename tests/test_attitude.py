"""Attitude integration: order of convergence, accuracy against the adaptive reference."""

import numpy as np
import pytest

from sbms_bench import attitude, reference
from sbms_bench.planning import PlanningProblem
from sbms_bench.quaternion import angle_between


def _error(problem, scheme, steps, x, q_ref):
    omega = problem.kernel(*problem.split(problem.check(x))[:2], attitude.nodes(scheme, steps))
    q = attitude.integrate(scheme, problem.spec.tf, omega, problem.spec.q0)
    return float(angle_between(q[0], q_ref))


@pytest.mark.parametrize("scheme", ["magnus4", "magnus6"])
def test_integrator_converges_at_its_order(paper, scheme):
    x = np.random.default_rng(3).uniform(paper.lower, paper.upper) * 0.3
    q_ref = reference.final_attitude(paper, x)
    steps = (60, 120, 240) if scheme == "magnus4" else (40, 80, 160)
    errs = [_error(paper, scheme, s, x, q_ref) for s in steps]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    expected = attitude.ORDER[scheme]
    assert np.all(orders > expected - 0.6), (errs, orders)
    assert np.all(orders < expected + 1.5), (errs, orders)


def test_final_attitude_within_1e6_rad_of_adaptive_reference_across_bounds(paper):
    rng = np.random.default_rng(11)
    X = rng.uniform(paper.lower, paper.upper, (6, paper.dim))
    q_fast = paper.final_attitude(X)
    for x, q in zip(X, q_fast):
        q_ref = reference.final_attitude(paper, x)
        assert angle_between(q, q_ref) < 1e-6


def test_quaternions_stay_unit(paper, rng):
    X = rng.uniform(paper.lower, paper.upper, (16, paper.dim))
    q = paper.final_attitude(X)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-13)
    frame = paper.simulate(X[0], samples=101)
    np.testing.assert_allclose(np.linalg.norm(frame[["qw", "qx", "qy", "qz"]].to_numpy(), axis=1), 1.0,
                               atol=1e-13)


def test_product_tree_equals_sequential_product(rng):
    dq = rng.normal(size=(4, 3, 37))
    dq /= np.linalg.norm(dq, axis=0)
    tree = attitude.product_tree(dq)
    seq = np.tile(np.array([1.0, 0, 0, 0])[:, None], (1, 3))
    from sbms_bench.quaternion import qmul

    for k in range(dq.shape[-1]):
        seq = np.array(qmul(tuple(seq), tuple(dq[:, :, k])))
    np.testing.assert_allclose(tree, seq, atol=1e-13)


def test_numba_and_numpy_backends_agree(paper, rng):
    numpy_problem = PlanningProblem(paper.spec, backend="numpy")
    X = rng.uniform(paper.lower, paper.upper, (8, paper.dim))
    np.testing.assert_allclose(paper.evaluate(X), numpy_problem.evaluate(X), rtol=1e-11)


def test_simulate_agrees_with_evaluate(paper, rng):
    x = rng.uniform(paper.lower, paper.upper)
    frame = paper.simulate(x)
    full = paper.evaluate_full(x)
    q_end = frame[["qw", "qx", "qy", "qz"]].to_numpy()[-1]
    assert angle_between(q_end, full["quaternion"][0]) < 1e-6
    np.testing.assert_allclose(frame[["ee_x", "ee_y", "ee_z"]].to_numpy()[-1], full["ee"][0], atol=1e-5)


def test_vectorised_kernel_is_the_scalar_kernel_and_falls_back_on_large_increments(paper, rng):
    """At 160 steps some rows' trig increments pass the Taylor limit: exactly those
    are redone by the scalar kernel; every other row is already bitwise its result."""
    from sbms_bench.kernels import TAYLOR_LIMIT, AttitudeKernel, _load_numba, fused_source, lane_source

    steps = 160
    X = rng.uniform(paper.lower, paper.upper, (13, paper.dim))  # a full block of 8 and a partial one
    b, psif, _ = (np.ascontiguousarray(a) for a in paper.split(paper.check(X)))
    q0 = np.asarray(paper.spec.q0, dtype=float)
    kernel = AttitudeKernel(paper.robot, paper.traj, paper.scheme, steps)
    lanes, largest = np.empty((13, 4)), np.empty(13)
    _load_numba(lane_source(paper.robot, paper.traj, paper.scheme, steps))(b, psif, kernel.nodes, q0, lanes, largest)
    scalar = np.empty((13, 4))
    _load_numba(fused_source(paper.robot, paper.traj, paper.scheme, steps))(b, psif, kernel.nodes, q0, scalar)
    big = largest > TAYLOR_LIMIT
    assert 0 < big.sum() < 13
    assert np.array_equal(lanes[~big], scalar[~big])
    q = kernel(b, psif, q0)
    assert kernel.fallback_rows == big.sum()
    assert np.array_equal(q, scalar)
