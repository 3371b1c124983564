"""Golden values: what defines a problem and a record, as committed constants.

tests/data/golden.json holds, to the bit (float.hex), the digests of instance 1
of every planted series of problems/suites/sbms.toml and of every shipped
problem, the resolved tasks (phi_d, q_d, end-effector targets) of a few, the
objective of a fixed batch on a few problems (a limited one and the 14-joint
dual arm among them) and two gradients (the compiled adjoint and CasADi's).
They were computed once; a run on any other x86-64 CPU (AVX-512 or AVX2, any
BLAS kernels) must find them again: this is the check that the results are
machine-independent (docs/conventions.md, "Machine independence").

A change that moves them on purpose bumps EVALUATION_VERSION (the digests
change with it) and regenerates the file from a clean commit:

    python tests/test_golden.py > tests/data/golden.json
"""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "golden.json"
TASKS = ["paper-6dof", "spart-iiwa-7dof-reach-undisturbed", "sbms:chen-zhou-2017/reorient/sine-polynomial-d12/i1",
         "sbms:planar-3r/reach-undisturbed/quintic-basis-d9/i1", "sbms:dual-arm-spart-2iiwa/reorient/sine-polynomial-d28/i1"]
OBJECTIVES = ["paper-6dof", "paper-6dof-limited", "paper-6dof-quintic", "dual-arm-reorient",
              "sbms:spart-iiwa-7dof/reach-undisturbed/quintic-basis-d21/i1"]
GRADIENTS = ["paper-6dof", "paper-6dof-limited"]  # the compiled adjoint; CasADi's (limits)
ROWS = 9  # a block of 8 SIMD lanes and a remainder


def _hex(values) -> list[str]:
    return [float(v).hex() for v in np.ravel(np.asarray(values, dtype=float))]


def series_instances() -> list[str]:
    """Instance 1 of every series of the full planted suite."""
    suite = tomllib.loads((ROOT / "problems" / "suites" / "sbms.toml").read_text())
    return [f"{entry['name']}-d{dim}/i1" for entry in suite["problems"] for dim in entry["dims"]]


def shipped() -> list[str]:
    import sbms_bench

    return [name for name, _ in sbms_bench.list_problems()]


def batch(problem, rows: int = ROWS) -> np.ndarray:
    return np.random.default_rng(20261218).uniform(problem.lower, problem.upper, (rows, problem.dim))


def compute() -> dict:
    import sbms_bench

    def get(name):
        return sbms_bench.get_problem(name)

    out = {"digests": {name: get(name).digest for name in shipped() + series_instances()}}
    out["tasks"] = {}
    for name in TASKS:
        p = get(name)
        task = {"phid": _hex(p.phid), "qd": _hex(p.qd)}
        if p.ee_target is not None:
            task["ee_target"] = _hex(p.ee_target)
        out["tasks"][name] = task
    out["objectives"] = {name: _hex(get(name).evaluate(batch(get(name)))) for name in OBJECTIVES}
    out["gradients"] = {name: _hex(get(name).value_and_gradient(batch(get(name), 2))[1]) for name in GRADIENTS}
    return out


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(GOLDEN.read_text())


@pytest.fixture(scope="module")
def now() -> dict:
    return compute()


@pytest.mark.parametrize("part", ["digests", "tasks", "objectives", "gradients"])
def test_golden_values_are_found_again_to_the_bit(golden, now, part):
    assert set(now[part]) == set(golden[part])
    different = sorted(name for name in golden[part] if now[part][name] != golden[part][name])
    assert not different, f"{part} changed for {different}"


def test_every_planted_series_and_shipped_problem_is_covered(golden):
    assert set(series_instances()) | set(shipped()) == set(golden["digests"])
    assert len(series_instances()) == 54


if __name__ == "__main__":
    json.dump(compute(), sys.stdout, indent=1, sort_keys=True)
    sys.stdout.write("\n")
