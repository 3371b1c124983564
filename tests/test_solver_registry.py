"""The solver registry, minimize() and the plugin entry point."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sbms_bench.solvers import (
    Budget, BudgetExhausted, SolverError, available_solvers, get_solver, minimize, register_solver,
)


def test_package_exports_the_solver_entry_points():
    import sbms_bench

    assert sbms_bench.minimize is minimize
    assert sbms_bench.register_solver is register_solver
    assert sbms_bench.SolverError is SolverError
    r = sbms_bench.minimize("sphere", "random", budget=20, seed=3)
    assert r.nfev == 20
    with pytest.raises(AttributeError, match="no attribute 'minimise'"):
        sbms_bench.minimise


def test_duplicate_solver_name_is_an_error():
    with pytest.raises(SolverError, match="already registered"):
        @register_solver("random")
        def again(problem, rng):
            pass


def test_signature_must_start_with_problem_and_rng():
    with pytest.raises(SolverError, match="problem, rng"):
        @register_solver("bad-signature-test")
        def bad(rng, problem):
            pass


def test_unknown_hyperparameter_is_rejected_with_a_suggestion():
    with pytest.raises(SolverError, match="did you mean 'population'"):
        minimize("sphere", "random", budget=10, populaton=5)


@pytest.mark.parametrize("value", [0, -3, 2.5, "many", True])
def test_out_of_range_or_mistyped_hyperparameter_is_rejected(value):
    with pytest.raises(SolverError, match="population"):
        minimize("sphere", "random", budget=10, population=value)


def test_unknown_solver_suggests_the_closest_name():
    with pytest.raises(SolverError, match="did you mean 'random'"):
        get_solver("randon")


@pytest.mark.parametrize("budget", [0, -1, 1.5, True])
def test_budget_must_be_a_positive_whole_number(budget):
    with pytest.raises(SolverError, match="budget"):
        minimize("sphere", "random", budget=budget)


def test_result_has_the_scipy_fields_and_history():
    r = minimize("sphere", "random", budget=1050, seed=1, population=100)
    for key in ("x", "fun", "nfev", "nit", "success", "message", "wall_time", "history"):
        assert key in r
    assert r.nfev == 1050 and len(r.history["best"]) == 1050
    assert np.all(np.diff(r.history["best"]) <= 0)
    assert r.history["best"][-1] == r.fun
    rows = r.history["iterations"]
    assert list(rows.columns[:4]) == ["iteration", "nfev", "best", "time"]
    assert rows["nfev"].iloc[-1] == 1050 and r.nit == len(rows)
    assert r.fun == pytest.approx(float(np.sum(r.x**2)))


def test_budget_cuts_the_last_batch_and_records_only_what_was_evaluated():
    class Problem:
        dim, lower, upper = 2, np.zeros(2), np.ones(2)
        calls = []

        def evaluate(self, X):
            self.calls.append(len(X))
            return X.sum(axis=1)

    problem = Problem()
    tracked = Budget(problem, 25)
    tracked.evaluate(np.full((20, 2), 0.5))
    with pytest.raises(BudgetExhausted):
        tracked.evaluate(np.full((20, 2), 0.25))
    assert tracked.nfev == 25 and problem.calls == [20, 5]
    assert tracked.best_f == 0.5
    for bad in (1.5, -0.1, np.nan, np.inf, -np.inf):
        with pytest.raises(SolverError, match="outside the bounds"):
            Budget(problem, 5).evaluate(np.array([[0.5, bad]]))


def test_nan_objectives_never_count_as_best():
    class Problem:
        dim, lower, upper = 1, np.zeros(1), np.ones(1)

        def evaluate(self, X):
            return np.where(X[:, 0] < 0.5, np.nan, X[:, 0])

    tracked = Budget(Problem(), 10)
    f = tracked.evaluate(np.array([[0.1], [0.9], [0.2]]))
    assert f.tolist() == [np.inf, 0.9, np.inf]
    assert tracked.best_f == 0.9 and tracked.trace().tolist() == [np.inf, 0.9, 0.9]


def test_user_objects_with_the_problem_api_are_accepted():
    class Shifted:
        dim = 3
        lower, upper = -np.ones(3), np.ones(3)

        def evaluate(self, X):
            return np.sum((X - 0.5) ** 2, axis=1)

    r = minimize(Shifted(), "random", budget=2000, seed=0)
    assert r.fun < 0.1


def test_same_seed_is_bitwise_identical_and_global_rng_untouched():
    state = np.random.get_state()[1].copy()
    a = minimize("rastrigin", "random", budget=500, seed=42)
    b = minimize("rastrigin", "random", budget=500, seed=42)
    c = minimize("rastrigin", "random", budget=500, seed=43)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.history["best"], b.history["best"])
    assert not np.array_equal(a.x, c.x)
    assert np.array_equal(np.random.get_state()[1], state)


DOC = (Path(__file__).resolve().parents[1] / "docs" / "solvers.md").read_text()


def _doc_block(language: str) -> str:
    """The first fenced block of ``language`` after the heading "Writing a plugin"."""
    section = DOC[DOC.index("## Writing a plugin"):]
    start = section.index(f"```{language}\n") + len(language) + 4
    return section[start:section.index("```", start)]


def test_plugin_example_in_the_docs_is_under_50_lines():
    assert len(_doc_block("python").strip().splitlines()) < 50


def test_external_plugin_package_is_found_through_its_entry_point(tmp_path):
    src = tmp_path / "src"
    (src / "tiny_plugin").mkdir(parents=True)
    (src / "tiny_plugin" / "__init__.py").write_text(_doc_block("python"))
    (src / "pyproject.toml").write_text(_doc_block("toml"))
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(src)], check=True, timeout=300)
    env = {**os.environ, "PYTHONPATH": str(target)}
    listing = subprocess.run([sys.executable, "-m", "sbms_bench.cli", "solvers"], env=env, capture_output=True,
                             text=True, timeout=120, check=True).stdout
    line = next(line for line in listing.splitlines() if line.startswith("tiny-pattern"))
    assert "[tiny-sbms-plugin]" in line and "coordinate pattern search" in line
    code = ("from sbms_bench.solvers import minimize; "
            "r = minimize('sphere', 'tiny-pattern', budget=3000, seed=1); print(r.fun, r.nfev)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                         check=True).stdout.split()
    assert float(out[0]) < 1e-6 and int(out[1]) == 3000
    assert "tiny-pattern" not in available_solvers()  # installed into its own folder only
