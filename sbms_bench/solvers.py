"""The solver registry and the one entry point ``minimize``.

A solver is a plain function ``solver(problem, rng, **hyperparameters)``: every
hyperparameter is a keyword with its default in the signature, so the signature
is the documentation. ``problem`` is a :class:`Budget`, which counts every
evaluation, refuses points outside the bounds, stops the run when the budget is
spent and records the anytime history; the solver only calls
``problem.evaluate(X)`` and, once per generation, ``problem.log_iteration()``.

Solvers register with ``@register_solver("name", description=..., limits=...)``
or, from another package, through the entry-point group ``sbms_bench.solvers``
(an entry point naming a module that registers on import, or a registered
function). The solvers shipped with sbms-bench are found the same way.
"""

from __future__ import annotations

import difflib
import functools
import importlib.util
import inspect
import time
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Callable

import numpy as np
from scipy.optimize import OptimizeResult

ENTRY_POINT_GROUP = "sbms_bench.solvers"


class SolverError(ValueError):
    """Unknown solver, bad hyperparameters, or a solver breaking the rules."""


class BudgetExhausted(Exception):
    """Raised inside a run when the evaluation budget is spent (ends the run normally)."""


@dataclass(frozen=True)
class SolverInfo:
    name: str
    function: Callable
    description: str
    defaults: dict[str, Any]
    limits: dict[str, Any]  # name -> (low, high) inclusive (None = open) or a tuple of allowed values
    origin: str = "sbms-bench"
    requires: tuple[str, ...] = ()  # modules the solver imports when it runs (an optional library)
    install: str = ""  # how to get them, e.g. "pip install 'sbms-bench[pymoo]'"

    def missing(self) -> list[str]:
        """The modules of ``requires`` that cannot be found (nothing is imported)."""
        return [m for m in self.requires if not _findable(m)]

    @property
    def available(self) -> bool:
        return not self.missing()

    def validate(self, hyperparameters: dict) -> dict:
        """Defaults merged with ``hyperparameters``; unknown names or bad values raise."""
        unknown = sorted(set(hyperparameters) - set(self.defaults))
        if unknown:
            close = difflib.get_close_matches(unknown[0], list(self.defaults), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SolverError(f"{self.name}: unknown hyperparameter {unknown[0]!r}{hint}; "
                              f"known: {sorted(self.defaults)}")
        out = dict(self.defaults)
        for key, value in hyperparameters.items():
            out[key] = _check_value(self.name, key, value, self.defaults[key], self.limits.get(key))
        return out


def _findable(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package missing, or a half-initialised module
        return False


def _check_value(solver: str, key: str, value, default, limit):
    where = f"{solver}: hyperparameter {key}"
    if isinstance(default, bool):
        if not isinstance(value, bool | np.bool_):
            raise SolverError(f"{where} must be true or false, got {value!r}")
        return bool(value)
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) and not (
                isinstance(value, float) and value.is_integer()):
            raise SolverError(f"{where} must be a whole number, got {value!r}")
        value = int(value)
    elif isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise SolverError(f"{where} must be a number, got {value!r}")
        value = float(value)
        if not np.isfinite(value):
            raise SolverError(f"{where} must be finite, got {value!r}")
    elif isinstance(default, str) and not isinstance(value, str):
        raise SolverError(f"{where} must be a string, got {value!r}")
    if isinstance(limit, tuple) and len(limit) == 2 and all(v is None or isinstance(v, int | float) for v in limit) \
            and not isinstance(default, str):
        lo, hi = limit
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise SolverError(f"{where} = {value!r} is out of range [{lo}, {hi}]")
    elif limit is not None and value not in limit:
        raise SolverError(f"{where} = {value!r} is not one of {list(limit)}")
    return value


_REGISTRY: dict[str, SolverInfo] = {}
_LOADED_ENTRY_POINTS = False


def register_solver(name: str, *, description: str = "", limits: dict | None = None, origin: str | None = None,
                    requires: tuple[str, ...] = (), install: str = ""):
    """Decorator adding a solver function to the registry under ``name``.

    The function's keyword parameters after ``(problem, rng)`` are its
    hyperparameters, with their defaults; ``limits`` maps a hyperparameter to an
    inclusive ``(low, high)`` range (``None`` for open) or a tuple of allowed values.
    A name already registered is an error.

    ``requires`` names modules the solver imports only when it runs (an optional
    library): the solver is registered and listed whether they are installed or
    not, and ``minimize`` refuses to run it, with the hint ``install``, while one
    is missing.
    """
    if isinstance(requires, str):
        requires = (requires,)
    def decorate(fn):
        _load_entry_points()  # so a clash with an installed plugin is caught here, whatever the import order
        if name in _REGISTRY:
            raise SolverError(f"solver {name!r} is already registered (by {_REGISTRY[name].origin})")
        params = list(inspect.signature(fn).parameters.values())
        if len(params) < 2 or [p.name for p in params[:2]] != ["problem", "rng"]:
            raise SolverError(f"solver {name!r}: the signature must start with (problem, rng)")
        defaults = {}
        for p in params[2:]:
            if p.default is inspect.Parameter.empty:
                raise SolverError(f"solver {name!r}: hyperparameter {p.name!r} needs a default")
            defaults[p.name] = p.default
        unknown = sorted(set(limits or {}) - set(defaults))
        if unknown:
            raise SolverError(f"solver {name!r}: limits for unknown hyperparameter {unknown[0]!r}")
        doc = description or (inspect.getdoc(fn) or "").split("\n")[0]
        module = getattr(fn, "__module__", "")
        info = SolverInfo(name, fn, doc, defaults, dict(limits or {}), origin or _origin_of(module),
                          tuple(requires), install)
        _REGISTRY[name] = info
        fn.solver_info = info
        return fn

    return decorate


def _origin_of(module: str) -> str:
    """Where a solver comes from; entry-point plugins get their distribution's name."""
    return "sbms-bench" if module.split(".")[0] in ("sbms_bench", "sbms_solvers") else (module or "unknown")


def _load_entry_points() -> None:
    global _LOADED_ENTRY_POINTS
    if _LOADED_ENTRY_POINTS:
        return
    _LOADED_ENTRY_POINTS = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = ep.dist.metadata["Name"] if ep.dist is not None else ep.value
        before = set(_REGISTRY)
        try:
            obj = ep.load()
        except SolverError:
            raise
        except Exception as exc:  # a broken third-party plugin must not break the others
            import warnings

            warnings.warn(f"solver plugin {ep.name!r} from {dist} failed to load: {exc}", stacklevel=2)
            continue
        info = getattr(obj, "solver_info", None)
        if info is not None and info.name not in _REGISTRY:
            _REGISTRY[info.name] = info
        for name in set(_REGISTRY) - before:
            if _REGISTRY[name].origin != "sbms-bench":
                _REGISTRY[name] = SolverInfo(**{**_REGISTRY[name].__dict__, "origin": dist})


def available_solvers() -> dict[str, SolverInfo]:
    """Every registered solver, built-in and from plugins, by name."""
    _load_entry_points()
    return dict(sorted(_REGISTRY.items()))


def get_solver(name: str) -> SolverInfo:
    solvers = available_solvers()
    if name not in solvers:
        close = difflib.get_close_matches(name, list(solvers), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else f"; known: {list(solvers)}"
        raise SolverError(f"unknown solver {name!r}{hint}")
    return solvers[name]


# ---------------------------------------------------------------------------


def _ours(method):
    """A Budget method: its time is never the library's (see Budget.library)."""
    @functools.wraps(method)
    def wrapped(self, *args, **kwargs):
        if self._library_since is None:  # the common case: no library clock running
            return method(self, *args, **kwargs)
        with self.ours():
            return method(self, *args, **kwargs)

    return wrapped


class Budget:
    """The problem as a solver sees it: counted, bounded, recorded.

    ``dim``, ``lower``, ``upper`` as the problem's; ``evaluate(X)`` returns the
    objectives of the rows of X (pop, dim). When fewer evaluations remain than
    rows, the first rows are evaluated and recorded, then :class:`BudgetExhausted`
    ends the run. ``remaining`` tells how many are left.

    Derivatives are sold here too, never handed out: ``value_and_gradient``,
    ``gradient`` and ``hessian`` (and, for ipopt, ``limits``) charge what they
    cost to the budget (:mod:`sbms_bench.derivatives` computes them). The raw
    problem is not an attribute: a solver cannot evaluate anything uncounted.
    """

    def __init__(self, problem, budget: int):
        self.budget = int(budget)
        self.dim = int(problem.dim)
        self.lower = np.asarray(problem.lower, dtype=float).copy()
        self.upper = np.asarray(problem.upper, dtype=float).copy()
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self.nfev = 0
        self.best_f, self.best_x = np.inf, None
        self.iterations: list = []
        self.first_success: int | None = None  # evaluation that first met the task's success tolerances
        self.eval_time = 0.0  # objective and derivative work
        self.library_time = 0.0  # inside an optimisation library's own code (see library())
        self._library_since = None  # perf_counter at which the library's clock last started, None: stopped
        self._trace = np.empty(self.budget)
        self._start = time.perf_counter()
        full = hasattr(problem, "evaluate_full") and hasattr(problem, "success_tolerances")
        built: list = []
        last: list = []  # [X, evaluate_full dict] of the last batch evaluated (matched only when asked)

        # the problem lives only in these closures (no attribute refers to it)
        def objective(X):
            """(objectives, success flags or None) of the rows of X."""
            if full:  # the same objective, plus whether each point meets the task's tolerances
                out = problem.evaluate_full(X)
                last[:] = [X, out]  # a gradient asked for next at these points need not evaluate them again
                return out["objective"], out["success"]
            return problem.evaluate(X), None

        def derivatives():
            if not built:  # on first need: the symbolic form takes time to build
                from .derivatives import Derivatives, NoDerivatives

                try:
                    built.append(Derivatives(problem))
                except NoDerivatives as exc:
                    raise SolverError(str(exc)) from None
            return built[0]

        def value_and_gradient(X):
            d = derivatives()
            if d.batched:
                values, G = d.value_and_gradient(X, full=full)
                return (values["objective"], values["success"]) if full else (values, None), G
            return objective(X), d.gradient(X)

        def gradient(X):
            if full and last:
                seen, out = last
                # the first row of the last batch equal to each asked-for row (bitwise: -0.0 == 0.0 aside)
                match = [np.flatnonzero((seen == row).all(axis=1)) for row in X]
                if all(m.size for m in match):
                    index, pop = np.array([m[0] for m in match]), len(seen)
                    rows = {k: np.asarray(v)[index] for k, v in out.items() if np.ndim(v) and np.shape(v)[0] == pop}
                    return derivatives().gradient(X, rows)
            return derivatives().gradient(X)

        self._objective, self._derivatives, self._value_and_gradient = objective, derivatives, value_and_gradient
        self._gradient = gradient

    def __repr__(self) -> str:
        return f"Budget(dim={self.dim}, budget={self.budget}, nfev={self.nfev})"

    # -- whose time is it -------------------------------------------------------
    @contextmanager
    def library(self):
        """Time inside is the optimisation library's own (pycma's ask and tell,
        IPOPT's or scipy's solve, ...), except the Budget's calls and blocks
        marked ``ours()`` within it. A run's wall time then splits into the
        objective (``eval_time``), the library (``library_time``) and the rest:
        the framework's overhead (docs/performance.md)."""
        outer = self._library_since is not None
        if not outer:
            self._library_since = time.perf_counter()
        try:
            yield
        finally:
            if not outer and self._library_since is not None:
                self.library_time += time.perf_counter() - self._library_since
                self._library_since = None

    @contextmanager
    def ours(self):
        """Inside ``library()``: a callback of the solver's own code (it stops the library's clock)."""
        since = self._library_since
        if since is not None:
            self.library_time += time.perf_counter() - since
            self._library_since = None
        try:
            yield
        finally:
            if since is not None:
                self._library_since = time.perf_counter()

    @property
    def remaining(self) -> int:
        return self.budget - self.nfev

    def _checked(self, X) -> np.ndarray:
        X = np.array(X, dtype=float, ndmin=2)
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise SolverError(f"solver asked to evaluate an array of shape {X.shape}; expected (pop, {self.dim})")
        # one pass: NaN fails both comparisons, so this also refuses NaN and +-inf
        if not ((X >= self.lower) & (X <= self.upper)).all():
            raise SolverError("solver asked to evaluate a point outside the bounds")
        if self.remaining <= 0:
            raise BudgetExhausted
        return X

    def _record(self, X, f, success) -> np.ndarray:
        """Count and record the objectives f of the rows X (all of them fit the budget)."""
        take = len(X)
        f = np.array(f, dtype=float).reshape(take)  # ours, not a view
        if success is not None and self.first_success is None and np.any(success):
            self.first_success = self.nfev + int(np.argmax(success)) + 1
        nan = np.isnan(f)
        if nan.any():  # a NaN objective never counts as best
            f = np.where(nan, np.inf, f)
        self._trace[self.nfev:self.nfev + take] = np.minimum.accumulate(np.minimum(f, self.best_f))
        k = int(f.argmin())
        if f[k] < self.best_f:
            self.best_f, self.best_x = float(f[k]), X[k].copy()
        self.nfev += take
        return f

    @_ours
    def evaluate(self, X) -> np.ndarray:
        X = self._checked(X)
        take = min(len(X), self.remaining)
        t0 = time.perf_counter()
        f, success = self._objective(X[:take])
        self.eval_time += time.perf_counter() - t0
        f = self._record(X[:take], f, success)
        if take < len(X):
            raise BudgetExhausted
        return f

    # -- derivatives, charged ---------------------------------------------------
    @property
    def gradient_available(self) -> bool:
        """Whether the problem has exact gradients (a batched adjoint or a symbolic objective)."""
        try:
            return self._derivatives().available
        except SolverError:
            return False

    def _need(self, hessian: bool = False):
        """The run's derivatives, refused (before any charge) when the problem has none."""
        d = self._derivatives()
        if not d.available or (hessian and not d.symbolic):
            raise SolverError(f"{'an exact Hessian' if hessian else 'a gradient'} needs a problem with a symbolic "
                              "(CasADi) objective (casadi_objective, a casadi.Function x -> f)"
                              + ("" if hessian else " or a batched value_and_gradient"))
        return d

    @_ours
    def value_and_gradient(self, X, cost: int) -> tuple[np.ndarray, np.ndarray]:
        """Objectives (counted and recorded like ``evaluate``) and their gradients,
        (pop,) and (pop, dim); each gradient is charged ``cost`` further
        evaluations. Rows beyond the budget are not evaluated."""
        X = self._checked(X)
        cost = self._cost(cost)
        self._need()
        take = min(len(X), self.remaining)
        t0 = time.perf_counter()
        (f, success), G = self._value_and_gradient(X[:take])
        self.eval_time += time.perf_counter() - t0
        f = self._record(X[:take], f, success)
        if take < len(X):
            raise BudgetExhausted
        self.charge(cost * take)
        return f, np.asarray(G, dtype=float).reshape(take, self.dim)

    @_ours
    def gradient(self, X, cost: int) -> np.ndarray:
        """Gradients of the objective at the rows of X (pop, dim), each charged
        ``cost`` evaluations (no value is recorded)."""
        X = self._checked(X)
        self._need()
        self.charge(self._cost(cost) * len(X))
        t0 = time.perf_counter()
        G = self._gradient(X)
        self.eval_time += time.perf_counter() - t0
        return np.asarray(G, dtype=float).reshape(len(X), self.dim)

    @_ours
    def hessian(self, x, cost: int) -> np.ndarray:
        """The exact Hessian (dim, dim) of the objective at x, charged ``cost`` evaluations."""
        x = self._checked(x)[0]
        d = self._need(hessian=True)
        self.charge(self._cost(cost))
        t0 = time.perf_counter()
        H = d.hessian(x)
        self.eval_time += time.perf_counter() - t0
        return H

    def limits(self) -> "BudgetLimits | None":
        """The problem's limits as constraints g(x) <= 0 (planning problems with
        limits), or None."""
        d = self._derivatives()
        return None if d.limits is None else BudgetLimits(self, d.limits)

    @property
    def prices(self) -> dict[str, int]:
        """What a derivative costs, in evaluations: ``gradient`` (one gradient,
        beside its value) and ``hessian``. The problem's ``derivative_prices`` when
        it declares them (measured; see docs/solvers.md), else the cheap-gradient
        bound: a gradient at most 4 evaluations, a Hessian 4 per dimension."""
        return self._derivatives().prices

    @staticmethod
    def _cost(cost) -> int:
        if isinstance(cost, bool) or not isinstance(cost, int | np.integer) or cost < 0:
            raise SolverError(f"a derivative's charge must be a whole number of evaluations >= 0, got {cost!r}")
        return int(cost)

    def charge(self, n: int) -> None:
        """Count ``n`` evaluations' worth of work that yields no objective value
        (a gradient, say); the best-so-far trace stays flat over them."""
        n = int(n)
        if n < 0:
            raise SolverError("cannot charge a negative number of evaluations")
        if n == 0:
            return
        if self.remaining <= 0:
            raise BudgetExhausted
        take = min(n, self.remaining)
        self._trace[self.nfev:self.nfev + take] = self.best_f
        self.nfev += take
        if take < n:
            raise BudgetExhausted

    def add_objective_time(self, seconds: float) -> None:
        """Count time spent on the objective outside the Budget's own calls, so
        that it is not reported as solver overhead."""
        self.eval_time += float(seconds)

    @_ours
    def log_iteration(self, **extra) -> None:
        """One row of the per-generation history (call once per generation)."""
        self.iterations.append({"iteration": len(self.iterations) + 1, "nfev": self.nfev, "best": self.best_f,
                                "time": time.perf_counter() - self._start, **extra})

    def trace(self) -> np.ndarray:
        """Best-so-far objective after every evaluation."""
        return self._trace[: self.nfev].copy()


class BudgetLimits:
    """A planning problem's limits as IPOPT constraints, through the Budget:
    ``rows``, ``integrates`` (rows through the attitude integration),
    ``value(x)`` -> (f, g), one counted evaluation (recorded with the penalty;
    f the unpenalised symbolic objective, g the constraints), and
    ``derivatives(x, cost)`` -> (grad f, nonzeros of dg/dx in the order of
    ``sparsity``), charged ``cost``."""

    def __init__(self, budget: Budget, limits):
        self._budget, self._limits = budget, limits
        self.rows, self.integrates = limits.rows, limits.integrates
        self._fg, self._jacobian = limits.fg(), limits.derivatives()
        self.sparsity = limits.sparsity

    def value(self, x) -> tuple[float, np.ndarray]:
        with self._budget.ours():
            return self._value(x)

    def _value(self, x) -> tuple[float, np.ndarray]:
        self._budget.evaluate(x)
        t0 = time.perf_counter()
        f, g = self._fg(np.asarray(x, dtype=float).reshape(-1))
        self._budget.eval_time += time.perf_counter() - t0
        return float(f), np.asarray(g, dtype=float).reshape(self.rows)

    def derivatives(self, x, cost: int) -> tuple[np.ndarray, np.ndarray]:
        with self._budget.ours():
            return self._derivatives(x, cost)

    def _derivatives(self, x, cost: int) -> tuple[np.ndarray, np.ndarray]:
        x = self._budget._checked(x)[0]
        self._budget.charge(Budget._cost(cost))
        t0 = time.perf_counter()
        grad, nz = self._jacobian(x)
        self._budget.eval_time += time.perf_counter() - t0
        return np.asarray(grad, dtype=float).reshape(-1), np.asarray(nz, dtype=float).reshape(-1)


def minimize(problem, solver: str = "de", budget: int = 10_000, seed: int | np.random.SeedSequence | None = 0,
             polish: int = 0, **hyperparameters) -> OptimizeResult:
    """Run one solver on one problem within ``budget`` evaluations.

    Parameters
    ----------
    problem : str or object
        A registered problem name, a problem file path, or any object with
        ``dim``, ``lower``, ``upper`` and a batched ``evaluate``.
    solver : str
        A registered solver name (``sbms-bench solvers`` lists them).
    budget : int
        Maximum number of objective evaluations; never exceeded.
    seed : int or SeedSequence
        Seeds the run's own ``numpy.random.Generator``; the same seed gives a
        bitwise identical result.
    polish : int
        Evaluations of ``budget`` kept back from the solver for a gradient polish
        of its best point (:mod:`sbms_bench.polish`: L-BFGS-B on the exact
        gradient, every value counted, every gradient charged); 0: none.
    **hyperparameters
        Validated against the solver's signature.

    Returns
    -------
    scipy.optimize.OptimizeResult
        ``x``, ``fun``, ``nfev``, ``nit``, ``success``, ``message``, ``wall_time``,
        ``eval_time`` (objective and derivatives), ``library_time`` (inside the
        optimisation library's own code, see ``Budget.library``), ``solver``, ``hyperparameters`` and ``history`` (a dict:
        ``best`` — best-so-far after every evaluation —, ``iterations`` — a
        pandas DataFrame with one row per generation/iteration — and, for planning
        problems, ``first_success`` — the evaluation that first met the task's
        success tolerances, or None). With ``polish``, also ``polish``: where
        it started and ended, the evaluations it used and why it ended; its
        iterations carry ``phase = "polish"``.
    """
    import pandas as pd

    if isinstance(problem, str):
        from .problems import get_problem

        problem = get_problem(problem)
    for attr in ("dim", "lower", "upper", "evaluate"):
        if not hasattr(problem, attr):
            raise SolverError(f"problem object lacks {attr!r}: it needs dim, lower, upper and evaluate(X)")
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget < 1:
        raise SolverError(f"budget must be a positive whole number, got {budget!r}")
    info = get_solver(solver)
    missing = info.missing()
    if missing:
        hint = f": {info.install}" if info.install else ""
        raise SolverError(f"solver {info.name!r} needs {', '.join(missing)}, which is not installed{hint}")
    if isinstance(polish, bool) or not isinstance(polish, int | np.integer) or not 0 <= polish < budget:
        raise SolverError(f"polish must be a whole number of evaluations in [0, budget), got {polish!r}")
    params = info.validate(hyperparameters)
    rng = np.random.default_rng(seed)
    tracked = Budget(problem, int(budget))
    if polish and not tracked.gradient_available:
        raise SolverError("polish needs exact gradients: the problem has neither value_and_gradient nor a "
                          "symbolic (CasADi) objective")
    tracked.budget -= int(polish)  # the solver's share; the trace is sized for the whole budget
    start = time.perf_counter()
    message = "solver finished"
    try:
        info.function(tracked, rng, **params)
    except BudgetExhausted:
        message = "evaluation budget spent"
    if tracked.nfev == 0:
        raise SolverError(f"solver {solver!r} evaluated nothing")
    if not tracked.iterations or tracked.iterations[-1]["nfev"] != tracked.nfev:
        tracked.log_iteration()
    polished = None
    if polish:
        from .polish import polish as run_polish

        tracked.budget += int(polish)
        polished = run_polish(tracked, tracked.best_x)
        message = f"{message}; {polished['message']}"
        if tracked.iterations[-1]["nfev"] != tracked.nfev:
            tracked.log_iteration(phase="polish")
    wall = time.perf_counter() - start
    return OptimizeResult(
        x=tracked.best_x, fun=tracked.best_f, nfev=tracked.nfev, nit=len(tracked.iterations), success=True,
        message=message, wall_time=wall, eval_time=tracked.eval_time, library_time=tracked.library_time,
        solver=info.name, hyperparameters=params,
        history={"best": tracked.trace(), "iterations": pd.DataFrame(tracked.iterations),
                 "first_success": tracked.first_success},
        **({"polish": polished} if polished is not None else {}),
    )
