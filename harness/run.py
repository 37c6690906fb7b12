"""Run a scenario and write its outputs (result CSV by name, summary.json, figures)."""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness import backend
from harness.analysis import summarize
from harness.scenario import Scenario


@dataclass
class RunResult:
    """One simulated scenario: the scenario, the result array (read by name) and its key results."""

    scenario: Scenario
    result: np.ndarray
    summary: dict
    model: dict | None = None
    solve: dict | None = None


def run(scenario: Scenario, fmu_path=None, backend_name: str | None = None) -> RunResult:
    """Simulate ``scenario`` through the backend (the FMU by default) and summarise it; a ``[release]`` rule
    is solved first (the solution is in ``RunResult.solve``)."""
    from harness.solve import apply_release

    scenario, solved = apply_release(scenario, backend.variables(fmu_path, backend_name), fmu_path, backend_name)
    res = backend.simulate(scenario.parameters, scenario.stop_time, scenario.output_interval,
                           scenario.input_array(), fmu_path=fmu_path, backend=backend_name)
    if backend.backend_name(backend_name) == "fmu":
        runner = backend.get_runner(fmu_path)
        model = {"backend": "fmu", "fmu": str(runner.fmu_path), "guid": runner.model_description.guid,
                 "digest": backend.fmu_digest(runner.fmu_path)}
    else:
        model = {"backend": "core"}
    return RunResult(scenario, res, summarize(res, scenario.parameters), model,
                     solved.to_dict() if solved is not None else None)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (temporary file in the same directory, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _clean(obj):
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def dumps(obj) -> str:
    """JSON text with NaN written as null."""
    return json.dumps(_clean(obj), indent=2, allow_nan=False) + "\n"


def write_result_csv(res: np.ndarray, path: Path) -> None:
    """Every column of the result, by name, one row per output time (atomically)."""
    names = res.dtype.names
    cols = np.column_stack([np.asarray(res[n], dtype=float) for n in names])
    row_format = ",".join(["%.12g"] * len(names))  # one % per row: the same text as f"{v:.12g}" per value
    lines = [",".join(names)]
    lines += [row_format % tuple(row) for row in cols.tolist()]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_result_csv(path: Path) -> np.ndarray:
    """Read a result CSV written by :func:`write_result_csv` into a structured array (by name)."""
    return np.genfromtxt(path, delimiter=",", names=True, dtype=float)


def deviations(summary: dict, paper: dict) -> dict:
    """Relative deviation (ours - paper) / |paper| for every key with a paper value (None if undefined)."""
    out = {}
    for k, pv in paper.items():
        v = summary.get(k)
        ok = isinstance(v, float) and math.isfinite(v) and pv
        out[k] = (v - pv) / abs(pv) if ok else None
    return out


def write_outputs(rr: RunResult, outdir: Path, extra: dict | None = None) -> dict:
    """Write ``<scenario>.csv`` (every output by name) and ``summary.json`` into ``outdir``; return the summary."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    csv_name = f"{rr.scenario.name}.csv"
    write_result_csv(rr.result, outdir / csv_name)
    doc = {"scenario": rr.scenario.to_dict(), "model": rr.model, "result_csv": csv_name, "summary": rr.summary,
           "paper": rr.scenario.paper, "deviation_from_paper": deviations(rr.summary, rr.scenario.paper),
           **({"release": rr.solve} if rr.solve else {}), **(extra or {})}
    atomic_write_text(outdir / "summary.json", dumps(doc))
    return doc
