"""The ipopt solver and the symbolic (CasADi) objectives it needs."""

import casadi as ca
import numpy as np
import pytest

import sbms_bench
from sbms_bench.solvers import Budget, SolverError, minimize
from sbms_solvers.ipopt import _Run

TEST_FUNCTIONS = ["sphere", "rosenbrock", "rastrigin", "ackley"]


class Counting:
    """A problem wrapper that counts (and keeps) every point really evaluated."""

    def __init__(self, inner):
        self.inner, self.dim, self.lower, self.upper = inner, inner.dim, inner.lower, inner.upper
        self.casadi_objective = inner.casadi_objective
        self.count, self.points = 0, []

    def evaluate(self, X):
        X = np.atleast_2d(X)
        self.count += len(X)
        self.points.append(np.array(X))
        return self.inner.evaluate(X)


class ShiftedSphere:
    """sum (x - 10)^2 on [-5.12, 5.12]^d: the minimum is the corner x = upper."""

    def __init__(self, dim=4):
        self.dim, self.lower, self.upper = dim, np.full(dim, -5.12), np.full(dim, 5.12)
        x = ca.MX.sym("x", dim)
        self.casadi_objective = ca.Function("f", [x], [ca.sumsqr(x - 10.0)])

    def evaluate(self, X):
        return np.sum((np.atleast_2d(X) - 10.0) ** 2, axis=1)


class NoSymbolic:
    dim, lower, upper = 3, np.full(3, -1.0), np.full(3, 1.0)

    def evaluate(self, X):
        return np.sum(np.atleast_2d(X) ** 2, axis=1)


def _symbolic(problem, X):
    return np.array([float(problem.casadi_objective(row)) for row in X])


def _unit_box_gradient(problem, z):
    """The solver's own gradient (unit-box scaled) at z, and the point x."""
    run = _Run(Budget(problem, 10**9), "limited-memory", 4, 5)
    _, x = run.point(z)
    return run.grad(x)


# -- the symbolic objectives --------------------------------------------------

def test_paper_casadi_objective_equals_numeric(paper, rng):
    """The symbolic form is the default steps' discretisation: equal to evaluate
    without step doubling (which may refine a row whose estimate is above 1e-7)."""
    fixed = sbms_bench.get_problem("paper-6dof", max_steps=paper.steps)
    X = rng.uniform(paper.lower, paper.upper, (8, paper.dim))
    np.testing.assert_allclose(_symbolic(paper, X), fixed.evaluate(X), rtol=0, atol=1e-9)
    np.testing.assert_allclose(_symbolic(paper, X), paper.evaluate(X), rtol=1e-7)


@pytest.mark.parametrize("name", TEST_FUNCTIONS)
@pytest.mark.parametrize("dim", [1, 2, 12])
def test_test_function_casadi_objective_equals_numeric(name, dim, rng):
    p = sbms_bench.get_problem(name, dim=dim)
    X = rng.uniform(p.lower, p.upper, (20, dim))
    np.testing.assert_allclose(_symbolic(p, X), p.evaluate(X), rtol=0, atol=1e-9)
    # and the known optimum
    opt = np.ones(dim) if name == "rosenbrock" else np.zeros(dim)
    assert abs(float(p.casadi_objective(opt))) < 1e-12


def _central_differences(problem, z, h):
    s = problem.upper - problem.lower
    E = np.eye(problem.dim) * h
    return (problem.evaluate(problem.lower + (z + E) * s) - problem.evaluate(problem.lower + (z - E) * s)) / (2 * h)


def test_paper_gradient_matches_central_differences(paper, rng):
    # step 1e-7 in the unit box; with this step the differences agree to ~2e-6
    # (rounding in the 480-step integration), a wrong gradient by O(1)
    for z in rng.uniform(0.05, 0.95, (3, paper.dim)):
        g = _unit_box_gradient(paper, z)
        fd = _central_differences(paper, z, 1e-7)
        assert np.linalg.norm(g) > 1.0
        assert np.linalg.norm(g - fd) <= 1e-4 * np.linalg.norm(g), (g, fd)


@pytest.mark.parametrize("name", TEST_FUNCTIONS)
def test_test_function_gradient_matches_central_differences(name, rng):
    p = sbms_bench.get_problem(name, dim=6)
    for z in rng.uniform(0.05, 0.95, (3, p.dim)):
        g = _unit_box_gradient(p, z)
        fd = _central_differences(p, z, 1e-6)
        assert np.linalg.norm(g - fd) <= 1e-6 * max(1.0, np.linalg.norm(g)), (g, fd)


# -- the solver ---------------------------------------------------------------

def test_sphere_12d_solved_within_20000():
    r = minimize(sbms_bench.get_problem("sphere", dim=12), "ipopt", budget=20_000, seed=1)
    assert r.fun < 1e-6
    assert r.nfev == 20_000 and r.message == "evaluation budget spent"
    hist = r.history["iterations"]
    assert {"start", "ipopt_iter", "inf_pr", "inf_du", "mu", "obj"} <= set(hist.columns)
    assert hist["start"].max() > 1  # multi-start: it keeps going until the budget is spent
    assert np.all(np.diff(hist["nfev"]) >= 0)
    first = hist[hist["start"] == 1]
    assert list(first["ipopt_iter"]) == list(range(len(first)))
    assert first["status"].iloc[-1] == "Solve_Succeeded"


def test_exact_hessian_converges_like_newton():
    """A wrong Hessian (say, transposed blocks or stale values) would cost IPOPT its
    fast local convergence: with the exact one it needs far fewer iterations than
    with L-BFGS, and the objective it reports is the one the framework recorded."""
    rosenbrock = sbms_bench.get_problem("rosenbrock", dim=5)
    firsts = {}
    for hessian in ("exact", "limited-memory"):
        r = minimize(rosenbrock, "ipopt", budget=20_000, seed=1, hessian=hessian)
        first = r.history["iterations"].query("start == 1")
        assert first["status"].iloc[-1] == "Solve_Succeeded" and first["best"].iloc[-1] < 1e-14
        assert first["obj"].iloc[-1] == pytest.approx(first["best"].iloc[-1], rel=1e-6, abs=1e-16)
        firsts[hessian] = len(first)
    assert firsts["exact"] < 0.6 * firsts["limited-memory"]


@pytest.mark.parametrize("hessian", ["limited-memory", "exact"])
@pytest.mark.parametrize("budget", [1, 7, 1237])
def test_budget_never_exceeded_and_framework_knows(hessian, budget):
    p = Counting(sbms_bench.get_problem("rosenbrock", dim=5))
    r = minimize(p, "ipopt", budget=budget, seed=3, hessian=hessian)
    assert p.count <= r.nfev == budget
    assert r.message == "evaluation budget spent"
    assert len(r.history["best"]) == budget


@pytest.mark.parametrize("hessian", ["limited-memory", "exact"])
def test_gradient_and_hessian_charges(monkeypatch, hessian):
    """nfev = real evaluations + gradient_cost per gradient (+ dim * gradient_cost
    per exact Hessian); only the very last charge may be cut short by the budget."""
    counts = {"grad": 0, "hessian": 0}
    for name in counts:
        original = getattr(_Run, name)

        def counted(self, x, _original=original, _name=name):
            counts[_name] += 1
            return _original(self, x)

        monkeypatch.setattr(_Run, name, counted)
    p = Counting(sbms_bench.get_problem("rastrigin", dim=4))
    cost = 7
    r = minimize(p, "ipopt", budget=3000, seed=0, hessian=hessian, gradient_cost=cost)
    assert counts["grad"] > 10
    assert (counts["hessian"] > 10) == (hessian == "exact")
    charged = p.count + cost * counts["grad"] + 4 * cost * counts["hessian"]
    assert charged - 4 * cost <= r.nfev <= charged
    # every point is evaluated once: a repeat would be wasted budget
    points = np.concatenate(p.points)
    assert len(np.unique(points, axis=0)) == len(points)


def test_gradient_cost_zero_spends_everything_on_evaluations():
    p = Counting(sbms_bench.get_problem("sphere", dim=3))
    r = minimize(p, "ipopt", budget=500, seed=0, gradient_cost=0)
    assert p.count == r.nfev == 500


def test_bounds_respected_and_active_bound_found():
    p = Counting(ShiftedSphere(4))
    r = minimize(p, "ipopt", budget=2000, seed=0)
    X = np.concatenate(p.points)
    assert np.all(X >= p.lower) and np.all(X <= p.upper)
    np.testing.assert_allclose(r.x, p.upper, atol=1e-6)
    assert r.fun == pytest.approx(4 * (10 - 5.12) ** 2, abs=1e-5)


def test_same_seed_identical_different_seed_different():
    p = sbms_bench.get_problem("rastrigin", dim=5)
    a, b, c = (minimize(p, "ipopt", budget=1500, seed=s) for s in (11, 11, 12))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history["best"], b.history["best"])
    cols = [k for k in a.history["iterations"].columns if k != "time"]
    assert a.history["iterations"][cols].equals(b.history["iterations"][cols])
    assert not np.array_equal(a.history["best"], c.history["best"])
    assert not np.array_equal(a.x, c.x)


def test_problem_without_symbolic_form_is_refused():
    p = NoSymbolic()
    p.evaluate = lambda X: pytest.fail("a problem without a symbolic form must not be evaluated")
    with pytest.raises(SolverError, match=r"ipopt needs a problem with a symbolic \(CasADi\) objective"):
        minimize(p, "ipopt", budget=100)


@pytest.mark.parametrize("bad", [{"hessian": "bfgs"}, {"gradient_cost": -1}, {"max_iter": 0}, {"tol": 0.0},
                                 {"max_itr": 10}, {"stall_iter": 0}])
def test_bad_hyperparameters(bad):
    with pytest.raises(SolverError):
        minimize(sbms_bench.get_problem("sphere", dim=2), "ipopt", budget=10, **bad)


def test_silent(capfd):
    minimize(sbms_bench.get_problem("rosenbrock", dim=3), "ipopt", budget=300, seed=0)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_paper_small_budget_improves(paper):
    r = minimize(paper, "ipopt", budget=300, seed=0)
    assert r.nfev == 300 and r.message == "evaluation budget spent"
    assert r.history["best"][0] > r.fun
    assert np.all(r.x >= paper.lower) and np.all(r.x <= paper.upper)
    np.testing.assert_allclose(paper.evaluate(r.x[None])[0], r.fun, rtol=0, atol=0)
    assert r.history["iterations"]["ipopt_iter"].max() > 5



def test_a_start_ends_when_the_iterate_stops_moving(paper):
    """On paper-6dof IPOPT's starts reach the integration's noise floor and then cycle
    through cached points until max_iter; stall_iter ends them."""
    r = minimize(paper, "ipopt", budget=1500, seed=3)
    starts = dict(list(r.history["iterations"].groupby("start")))
    stalled = [k for k, rows in starts.items() if rows["status"].iloc[-1] == "stalled"]
    assert stalled
    for k in stalled:
        nfev = starts[k]["nfev"].to_numpy()
        assert np.all(nfev[-6:] == nfev[-1]) and nfev[-7] < nfev[-1]  # 5 iterations with no new point, then stop
    patient = minimize(paper, "ipopt", budget=1500, seed=3, stall_iter=10**6)
    it = patient.history["iterations"]
    assert (it["status"] != "stalled").all()
    first = stalled[0]  # the same start point: one uniform draw per start
    assert len(it[it["start"] == first]) > len(starts[first])
