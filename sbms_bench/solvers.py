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
import importlib.util
import inspect
import time
from dataclasses import dataclass, field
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


@dataclass
class Budget:
    """The problem as a solver sees it: counted, bounded, recorded.

    ``dim``, ``lower``, ``upper`` as the problem's; ``evaluate(X)`` returns the
    objectives of the rows of X (pop, dim). When fewer evaluations remain than
    rows, the first rows are evaluated and recorded, then :class:`BudgetExhausted`
    ends the run. ``remaining`` tells how many are left.
    """

    problem: Any
    budget: int
    dim: int = field(init=False)
    lower: np.ndarray = field(init=False)
    upper: np.ndarray = field(init=False)
    nfev: int = 0
    best_f: float = np.inf
    best_x: np.ndarray | None = None
    iterations: list = field(default_factory=list)
    first_success: int | None = None  # evaluation that first met the task's success tolerances

    def __post_init__(self):
        self._full = hasattr(self.problem, "evaluate_full") and hasattr(self.problem, "success_tolerances")
        self.dim = int(self.problem.dim)
        self.lower = np.asarray(self.problem.lower, dtype=float).copy()
        self.upper = np.asarray(self.problem.upper, dtype=float).copy()
        self.lower.setflags(write=False)
        self.upper.setflags(write=False)
        self._trace = np.empty(self.budget)
        self._start = time.perf_counter()
        self.eval_time = 0.0

    @property
    def remaining(self) -> int:
        return self.budget - self.nfev

    def evaluate(self, X) -> np.ndarray:
        X = np.array(X, dtype=float, ndmin=2)
        if X.ndim != 2 or X.shape[1] != self.dim:
            raise SolverError(f"solver asked to evaluate an array of shape {X.shape}; expected (pop, {self.dim})")
        # one pass: NaN fails both comparisons, so this also refuses NaN and +-inf
        if not ((X >= self.lower) & (X <= self.upper)).all():
            raise SolverError("solver asked to evaluate a point outside the bounds")
        if self.remaining <= 0:
            raise BudgetExhausted
        take = min(len(X), self.remaining)
        t0 = time.perf_counter()
        if self._full:  # the same objective, plus whether each point meets the task's tolerances
            full = self.problem.evaluate_full(X[:take])
            f = np.array(full["objective"], dtype=float).reshape(take)
            if self.first_success is None and full["success"].any():
                self.first_success = self.nfev + int(np.argmax(full["success"])) + 1
        else:
            f = np.array(self.problem.evaluate(X[:take]), dtype=float).reshape(take)  # ours, not a view
        self.eval_time += time.perf_counter() - t0
        nan = np.isnan(f)
        if nan.any():  # a NaN objective never counts as best
            f = np.where(nan, np.inf, f)
        self._trace[self.nfev:self.nfev + take] = np.minimum.accumulate(np.minimum(f, self.best_f))
        k = int(f.argmin())
        if f[k] < self.best_f:
            self.best_f, self.best_x = float(f[k]), X[k].copy()
        self.nfev += take
        if take < len(X):
            raise BudgetExhausted
        return f

    def charge(self, n: int) -> None:
        """Count ``n`` evaluations' worth of work that yields no objective value
        (a gradient, say); the best-so-far trace stays flat over them."""
        n = int(n)
        if n < 0:
            raise SolverError("cannot charge a negative number of evaluations")
        if self.remaining <= 0:
            raise BudgetExhausted
        take = min(n, self.remaining)
        self._trace[self.nfev:self.nfev + take] = self.best_f
        self.nfev += take
        if take < n:
            raise BudgetExhausted

    def add_objective_time(self, seconds: float) -> None:
        """Count time spent on the objective outside ``evaluate`` (e.g. its AD
        gradient), so that it is not reported as solver overhead."""
        self.eval_time += float(seconds)

    def log_iteration(self, **extra) -> None:
        """One row of the per-generation history (call once per generation)."""
        self.iterations.append({"iteration": len(self.iterations) + 1, "nfev": self.nfev, "best": self.best_f,
                                "time": time.perf_counter() - self._start, **extra})

    def trace(self) -> np.ndarray:
        """Best-so-far objective after every evaluation."""
        return self._trace[: self.nfev].copy()


def minimize(problem, solver: str = "de", budget: int = 10_000, seed: int | np.random.SeedSequence | None = 0,
             **hyperparameters) -> OptimizeResult:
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
    **hyperparameters
        Validated against the solver's signature.

    Returns
    -------
    scipy.optimize.OptimizeResult
        ``x``, ``fun``, ``nfev``, ``nit``, ``success``, ``message``, ``wall_time``,
        ``eval_time``, ``solver``, ``hyperparameters`` and ``history`` (a dict:
        ``best`` — best-so-far after every evaluation —, ``iterations`` — a
        pandas DataFrame with one row per generation/iteration — and, for planning
        problems, ``first_success`` — the evaluation that first met the task's
        success tolerances, or None).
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
    params = info.validate(hyperparameters)
    rng = np.random.default_rng(seed)
    tracked = Budget(problem, int(budget))
    start = time.perf_counter()
    message = "solver finished"
    try:
        info.function(tracked, rng, **params)
    except BudgetExhausted:
        message = "evaluation budget spent"
    wall = time.perf_counter() - start
    if tracked.nfev == 0:
        raise SolverError(f"solver {solver!r} evaluated nothing")
    if not tracked.iterations or tracked.iterations[-1]["nfev"] != tracked.nfev:
        tracked.log_iteration()
    return OptimizeResult(
        x=tracked.best_x, fun=tracked.best_f, nfev=tracked.nfev, nit=len(tracked.iterations), success=True,
        message=message, wall_time=wall, eval_time=tracked.eval_time, solver=info.name, hyperparameters=params,
        history={"best": tracked.trace(), "iterations": pd.DataFrame(tracked.iterations),
                 "first_success": tracked.first_success},
    )
