"""A plain (non-editable) install is a working tool: the wheel ships the problem, robot and suite files.

Builds a wheel of this repository, installs it into a fresh virtual environment
that sees the current environment's dependencies but not its editable
sbms_bench, and runs the command line from a folder outside the repository.
"""

from __future__ import annotations

import json
import math
import os
import site
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
X0 = ",".join(["0"] * 12)


def _pip_version() -> tuple[int, ...]:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return tuple(int(part) for part in version("pip").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return (0,)


pytestmark = pytest.mark.skipif(_pip_version() < (22, 3), reason="pip --python needs pip >= 22.3")


def _run(cmd, **kwargs) -> str:
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=600, **kwargs)
    assert proc.returncode == 0, f"{cmd} exited with {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    # keep the build's build/ and *.egg-info out of the (shared) working tree
    config = tmp / "build.cfg"
    config.write_text(f"[build]\nbuild_base = {tmp / 'build'}\n[egg_info]\negg_base = {tmp}\n")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", tmp / "dist", ROOT],
         env={**os.environ, "DIST_EXTRA_CONFIG": str(config)})
    (wheel,) = (tmp / "dist").glob("sbms_bench-*.whl")
    env_dir = tmp / "V"
    _run([sys.executable, "-m", "venv", "--without-pip", env_dir])
    python = env_dir / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index", wheel])
    # Only after installing (else pip would see the editable sbms-bench and try to replace it): the
    # current environment's site-packages as plain sys.path entries. Path lines of a .pth file are
    # appended to sys.path; .pth files inside those folders (the editable finder's) are not run.
    target = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).strip())
    deps = [p for p in dict.fromkeys(site.getsitepackages()) if Path(p).is_dir()]
    (target / "_current_env_dependencies.pth").write_text("".join(f"{p}\n" for p in deps))
    return env_dir, target


@pytest.fixture(scope="module")
def outside(tmp_path_factory):
    """A working directory outside the repository, and an environment without PYTHONPATH."""
    cwd = tmp_path_factory.mktemp("elsewhere")
    assert ROOT not in cwd.resolve().parents
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    return {"cwd": cwd, "env": env}


def test_the_installed_package_is_imported_not_the_source_tree(venv, outside):
    env_dir, target = venv
    code = ("import json, sys, sbms_bench, sbms_solvers; from sbms_bench.problems import problem_dir; "
            "print(json.dumps([sbms_bench.__file__, sbms_solvers.__file__, str(problem_dir()), "
            "[repr(f) for f in sys.meta_path], sorted(sys.modules)]))")
    package, solvers, problems, finders, modules = json.loads(_run([env_dir / "bin" / "python", "-c", code],
                                                                   **outside))
    assert Path(package) == target / "sbms_bench" / "__init__.py"
    assert Path(solvers) == target / "sbms_solvers" / "__init__.py"
    assert Path(problems) == target / "sbms_bench" / "problem_files"
    assert not any("editable" in f.lower() for f in finders + modules), (finders, modules)
    for name in ("paper-6dof.toml", "robots/chen-zhou-2017.toml", "suites/paper.toml"):
        assert (Path(problems) / name).is_file(), name


def test_problems_lists_the_shipped_problems(venv, outside):
    out = _run([venv[0] / "bin" / "sbms-bench", "problems"], **outside)
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert {"paper-6dof", "paper-6dof-free", "paper-6dof-reachable"} <= set(names)


def test_evaluate_a_shipped_problem(venv, outside):
    # the first run compiles a numba kernel (~25 s) unless the kernel cache has it
    out = _run([venv[0] / "bin" / "sbms-bench", "evaluate", "paper-6dof", "--x", X0, "--json"], **outside)
    result = json.loads(out)
    assert math.isfinite(result["objective"]) and result["objective"] > 0
