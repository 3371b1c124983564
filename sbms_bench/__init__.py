"""sbms-bench: benchmark of nonholonomic path planning for free-floating space manipulators."""

from .problem_file import ProblemFileError
from .problems import UnknownProblem, get_problem, list_problems

__all__ = ["get_problem", "list_problems", "ProblemFileError", "UnknownProblem",
           "minimize", "register_solver", "available_solvers", "SolverError"]
__version__ = "0.1.0"

_FROM_SOLVERS = {"minimize", "register_solver", "available_solvers", "SolverError"}


def __getattr__(name):
    # The solver registry imports scipy.optimize (0.3 s): load it on first use only.
    if name in _FROM_SOLVERS:
        from . import solvers
        return getattr(solvers, name)
    raise AttributeError(f"module 'sbms_bench' has no attribute {name!r}")
