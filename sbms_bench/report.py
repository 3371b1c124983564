"""Writing the tables of a sweep folder, and the IOHprofiler export."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import analysis
from .storage import OutputError, atomic_write_json, load_sweep


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _atomic_frame(frame, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    if path.suffix == ".parquet":
        frame.to_parquet(tmp, index=False)
    else:
        frame.to_csv(tmp, index=False)
    tmp.replace(path)


def write_tables(folder: str | Path) -> dict:
    """(Re)build summary.csv, pairwise.csv/.md, convergence.parquet/.csv and runs.csv
    from the stored records of the suite in the folder's manifest."""
    folder = Path(folder)
    sweep = load_sweep(folder)
    records = sweep.records
    if not records:
        raise OutputError(folder, "runs", "no stored runs for this suite")
    summary = analysis.summary_table(records, sweep.suite.get("targets"))
    pairwise = analysis.pairwise_table(records)
    convergence = analysis.convergence_table(records)
    runs = analysis.runs_table(records)
    for name, frame in (("summary", summary), ("pairwise", pairwise), ("runs", runs), ("convergence", convergence)):
        _atomic_frame(frame, folder / f"{name}.csv")
    _atomic_frame(convergence, folder / "convergence.parquet")
    _atomic_text(folder / "summary.md", analysis.to_markdown(summary))
    _atomic_text(folder / "pairwise.md", analysis.to_markdown(pairwise))
    return {"summary": summary, "pairwise": pairwise, "convergence": convergence, "runs": runs,
            "records": len(records), "expected": sweep.expected, "other": sweep.other,
            "unreadable": len(sweep.unreadable)}


def export_ioh(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the sweep in the IOHprofiler format that IOHanalyzer loads.

    One folder per solver; in it, per problem, a meta-data file
    ``IOHprofiler_f<id>_<problem>.info`` and a raw-data file
    ``data_f<id>_<problem>/IOHprofiler_f<id>_DIM<d>.dat`` in the two-column
    form (``"function evaluation" "best-so-far f(x)"``, one block per run,
    each ending with the run's last evaluation). The objectives are minimised,
    so the meta-data line says ``maximization = F``.
    """
    folder = Path(folder)
    sweep = load_sweep(folder)
    records = [r for r in sweep.records if r["status"] == "ok"]
    out = Path(out) if out else folder / "ioh"
    problems = [p["label"] for p in sweep.suite["problems"]]
    dims = {p["label"]: p["dim"] for p in sweep.suite["problems"]}
    written = []
    for solver in dict.fromkeys(r["solver"]["label"] for r in records):
        for fid, problem in enumerate(problems, start=1):
            runs = [r for r in records if r["solver"]["label"] == solver and r["problem"]["label"] == problem
                    and r["status"] == "ok"]
            if not runs:
                continue
            safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in problem)
            base = out / "".join(c if c.isalnum() or c in "-_." else "_" for c in solver)
            dat_rel = Path(f"data_f{fid}_{safe}") / f"IOHprofiler_f{fid}_DIM{dims[problem]}.dat"
            (base / dat_rel.parent).mkdir(parents=True, exist_ok=True)
            blocks = []
            for r in runs:
                lines = ['"function evaluation" "best-so-far f(x)"']
                lines += [f"{int(n)} {best:+.10e}" for n, best in r["trace"]]
                blocks.append("\n".join(lines))
            (base / dat_rel).write_text("\n".join(blocks) + "\n")
            instances = ", ".join(f"1:{r['nfev']}|{r['fun']:.10e}" for r in runs)
            info = (f"suite = 'sbms-bench', funcId = {fid}, funcName = '{problem}', DIM = {dims[problem]}, "
                    f"maximization = 'F', algId = '{solver}', algInfo = '{sweep.name}'\n%\n"
                    f"{dat_rel.as_posix()}, {instances}\n")
            (base / f"IOHprofiler_f{fid}_{safe}.info").write_text(info)
            written.append(base / dat_rel)
    atomic_write_json(out / "index.json", {"suite": sweep.name, "files": [str(p.relative_to(out)) for p in written],
                                           "problems": {i + 1: p for i, p in enumerate(problems)}})
    return out


def read_ioh_dat(path: str | Path) -> list[np.ndarray]:
    """Parse a two-column IOHprofiler raw-data file into one (k, 2) array per run."""
    runs: list[list[list[float]]] = []
    for line in Path(path).read_text().splitlines():
        if line.startswith('"function evaluation"'):
            runs.append([])
        elif line.strip():
            n, y = line.split()
            runs[-1].append([float(n), float(y)])
    return [np.array(r) for r in runs]
