"""Parameter sweeps on Dask: grid or random samples over any FMU parameters or constant inputs.

Layout of a sweep directory::

    sweep.json           the spec and the list of cases (written first)
    cases/<id>.json      one result per case, written atomically when the case finishes (ok or error)
    timeseries/<id>.csv  optional full result of each case (written on the worker, atomically)
    table.csv            one row per case, assembled from cases/ at the end

A case's id is a hash of everything that determines its result (the base scenario, the overrides, the
stop time and output interval), so re-running the same command skips every case that already has a
result file: an interrupted sweep resumes without recomputing or losing anything. A case that fails is
recorded with ``status = "error"`` and its error message; it does not stop the sweep
(``--retry-failed`` recomputes such cases).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harness import backend
from harness.analysis import SUMMARY_KEYS, summarize
from harness.run import atomic_write_text, dumps, write_result_csv
from harness.scenario import Scenario

SWEEP_FORMAT = 1


class SweepSpecError(ValueError):
    """An invalid sweep specification (names the offending variable)."""


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """``name=a:b:n`` (n points from a to b), ``name=v1,v2,...`` or ``name=v`` -> values."""
    out = {}
    for item in items or []:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if not sep or not name or not spec:
            raise SweepSpecError(f"--grid {item!r}: expected name=a:b:n or name=v1,v2,...")
        try:
            if ":" in spec:
                a, b, n = spec.split(":")
                if int(n) < 1:
                    raise ValueError
                out[name] = [float(v) for v in np.linspace(float(a), float(b), int(n))]
            else:
                out[name] = [float(v) for v in spec.split(",")]
        except ValueError as err:
            raise SweepSpecError(f"--grid {item!r}: expected name=a:b:n (n >= 1) or name=v1,v2,...") from err
    return out


def parse_ranges(items: list[str]) -> dict[str, tuple[float, float]]:
    """``name=lo:hi`` -> (lo, hi) for random sampling."""
    out = {}
    for item in items or []:
        name, sep, spec = item.partition("=")
        try:
            lo, hi = (float(v) for v in spec.split(":"))
        except ValueError as err:
            raise SweepSpecError(f"--range {item!r}: expected name=lo:hi") from err
        if not sep or not name.strip() or hi < lo:
            raise SweepSpecError(f"--range {item!r}: expected name=lo:hi with lo <= hi")
        out[name.strip()] = (lo, hi)
    return out


SPEC_KEYS = ("scenario", "grid", "random", "samples", "seed", "simulation")


def load_spec(path: str | Path) -> dict:
    """A sweep spec from TOML; errors name the key. Returns scenario, grid, ranges, samples, seed, simulation.

    Format::

        scenario = "k120-hrs"                           # base scenario (name or path); optional
        samples = 50                                    # random draws of the [random] ranges
        seed = 1
        [grid]
        start_distance = [60.0, 70.0, 80.0]             # explicit values ...
        c_d = {start = 0.31, stop = 0.93, num = 3}      # ... or evenly spaced
        [random]
        c_f = [0.02, 0.08]                              # uniform in [lo, hi]
        [simulation]
        output_interval = 0.05                          # s
    """
    from harness.scenario import tomllib

    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as err:
        raise SweepSpecError(f"{path}: cannot read the sweep spec: {err}") from err

    def fail(key, msg):
        raise SweepSpecError(f"{path}: {key}: {msg}")

    for k in raw:
        if k not in SPEC_KEYS:
            fail(k, f"unknown key; valid keys: {', '.join(SPEC_KEYS)}")
    grid = {}
    for name, v in raw.get("grid", {}).items():
        key = f"grid.{name}"
        if isinstance(v, list) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            grid[name] = [float(x) for x in v]
        elif isinstance(v, dict):
            if set(v) != {"start", "stop", "num"}:
                fail(key, "a spaced axis needs exactly start, stop and num")
            if not isinstance(v["num"], int) or v["num"] < 1:
                fail(f"{key}.num", "must be an integer >= 1")
            grid[name] = [float(x) for x in np.linspace(float(v["start"]), float(v["stop"]), v["num"])]
        else:
            fail(key, "must be a non-empty list of numbers or {start, stop, num}")
    ranges = {}
    for name, v in raw.get("random", {}).items():
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v) and v[0] <= v[1]):
            fail(f"random.{name}", "must be [lo, hi] with lo <= hi")
        ranges[name] = (float(v[0]), float(v[1]))
    samples = raw.get("samples", 0)
    if not isinstance(samples, int) or samples < 0 or (ranges and samples < 1):
        fail("samples", "must be an integer >= 1 when [random] ranges are given")
    seed = raw.get("seed", 0)
    if not isinstance(seed, int):
        fail("seed", "must be an integer")
    sim = raw.get("simulation", {})
    for k, v in sim.items():
        if k not in ("stop_time", "output_interval"):
            fail(f"simulation.{k}", "unknown key; valid keys: stop_time, output_interval")
        if not isinstance(v, (int, float)) or v <= 0:
            fail(f"simulation.{k}", "must be a number > 0")
    return {"scenario": raw.get("scenario"), "grid": grid, "ranges": ranges, "samples": samples, "seed": seed,
            "simulation": {k: float(v) for k, v in sim.items()}}


def make_cases(grid: dict | None = None, ranges: dict | None = None, samples: int = 0, seed: int = 0) -> list[dict]:
    """Case overrides (name -> value): the full grid, times ``samples`` random draws from ``ranges``."""
    grid = grid or {}
    names = list(grid)
    base = [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(grid[n] for n in names))] or [{}]
    if not ranges:
        return base
    rng = np.random.default_rng(seed)
    draws = [{n: float(rng.uniform(lo, hi)) for n, (lo, hi) in ranges.items()} for _ in range(max(1, samples))]
    return [{**b, **d} for b in base for d in draws]


def split_overrides(overrides: dict, variables: dict) -> tuple[dict, dict]:
    """(parameters, constant inputs) of a case; unknown names raise :class:`SweepSpecError`."""
    params, inputs = {}, {}
    for name, value in overrides.items():
        info = variables.get(name)
        if info is None or info.causality not in ("parameter", "input"):
            valid = sorted(n for n, i in variables.items() if i.causality in ("parameter", "input"))
            raise SweepSpecError(f"cannot sweep {name!r}: not an FMU parameter or input; valid: {', '.join(valid)}")
        if info.causality == "parameter":
            params[name] = int(round(value)) if info.kind in ("Integer", "Boolean") else float(value)
        else:
            inputs[name] = float(value)
    return params, inputs


def case_id(scenario: Scenario, overrides: dict, model: str = "") -> str:
    """Content hash of a case: the model (the FMU's sha256), the base scenario with its time series, the
    overrides, the stop time and the output interval. A rebuilt FMU with a changed model gives new ids,
    so a resumed sweep never mixes results of two models."""
    h = hashlib.sha1()
    doc = {"model": model, "parameters": scenario.parameters, "stop_time": scenario.stop_time,
           "output_interval": scenario.output_interval, "overrides": overrides,
           "inputs": {k: (v if not isinstance(v, tuple) else [list(map(float, v[0])), list(map(float, v[1]))])
                      for k, v in sorted(scenario.inputs.items())}}
    h.update(json.dumps(doc, sort_keys=True).encode())
    return h.hexdigest()[:12]


def run_case(task: dict) -> dict:
    """Run one case (on a worker). Never raises for a model failure: the error is recorded in the result."""
    t0 = time.perf_counter()
    rec = {"case_id": task["case_id"], "index": task["index"], "overrides": task["overrides"],
           "worker_pid": os.getpid()}
    try:
        sc: Scenario = task["scenario"]
        res = backend.simulate(task["parameters"], sc.stop_time, sc.output_interval, task["input_array"],
                               fmu_path=task["fmu_path"], backend=task["backend"])
        rec["summary"] = summarize(res, task["parameters"])
        if task.get("timeseries_dir"):
            write_result_csv(res, Path(task["timeseries_dir"]) / f"{task['case_id']}.csv")
        rec["status"] = "ok"
        rec["error"] = ""
    except Exception as err:  # recorded, the sweep goes on
        rec["status"] = "error"
        rec["error"] = f"{type(err).__name__}: {err}"
    rec["elapsed"] = time.perf_counter() - t0
    return rec


@dataclass
class SweepReport:
    """What a sweep did: cases in total, computed now, reused from an earlier run, failed; where the table is."""

    outdir: Path
    n_cases: int
    computed: int
    reused: int
    failed: int
    table: Path
    elapsed: float
    records: list = field(default_factory=list)


def _read_record(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _exit_without_finalization() -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _worker_plugin():
    """A worker plugin: import the FMU backend on the worker's main thread; skip finalization at exit.

    Measured here (pythonfmu 0.7.0, fmpy 0.3.32): a process that ran the FMU on a thread other than the
    main one (a Dask worker runs tasks on a thread pool) aborts *at exit*, after every result is
    delivered, with "free(): corrupted unsorted chunks" (the FMU library's exit-time clean-up, after the
    interpreter's). Worker *processes* therefore end with ``os._exit(0)`` as their last ``atexit`` step.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class HarnessWorkerSetup(WorkerPlugin):
        name = "skijump-harness-worker-setup"

        def setup(self, worker):
            import atexit
            import multiprocessing

            import harness.backend  # noqa: F401

            if multiprocessing.parent_process() is not None:  # a worker process, never the user's own
                atexit.register(_exit_without_finalization)  # registered first: runs last

    return HarnessWorkerSetup()


def _local_cluster(workers: int):
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        silence_logs=logging.ERROR, memory_limit=0)


def run_sweep(scenario: Scenario, cases: list[dict], outdir: Path, workers: int = 2, scheduler: str | None = None,
              fmu_path=None, backend_name: str | None = None, timeseries: bool = False, progress: bool = True,
              retry_failed: bool = False, client=None, _stop_after: int | None = None) -> SweepReport:
    """Run ``cases`` (override dicts) of ``scenario`` on Dask and assemble ``outdir/table.csv``.

    Args:
        scenario: the base scenario.
        cases: list of overrides (parameter or input name -> value).
        outdir: the sweep directory (created; reused to resume).
        workers: worker processes of the local cluster (ignored with ``scheduler`` or ``client``).
        scheduler: address of an existing Dask scheduler (``tcp://host:8786``).
        fmu_path: the FMU (workers must see the same path).
        timeseries: also write each case's full result CSV.
        progress: show a tqdm progress bar.
        retry_failed: recompute cases whose stored result is an error.
        client: an existing ``dask.distributed.Client`` to use.
        _stop_after: testing hook: raise KeyboardInterrupt after this many cases were saved.
    """
    t_start = time.perf_counter()
    outdir = Path(outdir)
    cases_dir = outdir / "cases"
    cases_dir.mkdir(parents=True, exist_ok=True)
    for stale in cases_dir.glob(".*.tmp"):  # left by an interrupted atomic write: never a result
        stale.unlink(missing_ok=True)
    name = backend.backend_name(backend_name)
    fmu = str(backend.find_fmu(fmu_path)) if name == "fmu" else None
    variables = backend.variables(fmu, name)
    model = backend.fmu_digest(fmu) if fmu else "core"
    tasks = []
    for i, ov in enumerate(cases):
        params, inputs = split_overrides(ov, variables)
        sc = scenario.with_overrides(params, inputs)
        cid = case_id(scenario, ov, model)
        tasks.append({"case_id": cid, "index": i, "overrides": ov, "scenario": sc, "parameters": sc.parameters,
                      "input_array": sc.input_array(), "fmu_path": fmu, "backend": name,
                      "timeseries_dir": str(outdir / "timeseries") if timeseries else None})
    if len({t["case_id"] for t in tasks}) != len(tasks):
        raise SweepSpecError("the sweep contains duplicate cases")
    swept_names = list(dict.fromkeys(k for ov in cases for k in ov))
    atomic_write_text(outdir / "sweep.json", dumps({
        "format": SWEEP_FORMAT, "scenario": scenario.to_dict(), "backend": name, "fmu": fmu, "model": model,
        "units": {k: variables[k].unit for k in swept_names},
        "cases": [{"case_id": t["case_id"], "index": t["index"], "overrides": t["overrides"]} for t in tasks]}))

    todo = []
    for t in tasks:
        rec = _read_record(cases_dir / f"{t['case_id']}.json")
        if rec is None or (retry_failed and rec.get("status") != "ok"):
            todo.append(t)
    computed = 0
    if todo:
        from dask.distributed import Client, as_completed
        from tqdm import tqdm

        own_cluster = own_client = None
        try:
            if client is None:
                if scheduler:
                    client = own_client = Client(scheduler)
                else:
                    own_cluster = _local_cluster(workers)
                    client = own_client = Client(own_cluster)
            client.register_plugin(_worker_plugin())
            run_tag = uuid.uuid4().hex[:8]  # fresh keys: a resumed sweep never meets its cancelled predecessors
            futures = client.map(run_case, todo, key=[f"skijump-case-{t['case_id']}-{run_tag}" for t in todo],
                                 pure=False)
            by_key = {f.key: t for f, t in zip(futures, todo, strict=True)}
            bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc="sweep", unit="case",
                       disable=not progress)
            try:
                for fut in as_completed(futures):
                    try:
                        rec = fut.result()
                    except Exception as err:  # the worker died (segfault, killed): record it too
                        t = by_key[fut.key]
                        rec = {"case_id": t["case_id"], "index": t["index"], "overrides": t["overrides"],
                               "status": "error", "error": f"worker failure: {type(err).__name__}: {err}"}
                    atomic_write_text(cases_dir / f"{rec['case_id']}.json", dumps(rec))
                    computed += 1
                    bar.update(1)
                    if _stop_after is not None and computed >= _stop_after:
                        raise KeyboardInterrupt
            finally:
                bar.close()
                pending = [f for f in futures if not f.done()]
                if pending:
                    client.cancel(pending)
        finally:
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()

    records = []
    for t in tasks:
        rec = _read_record(cases_dir / f"{t['case_id']}.json")
        if rec is not None:  # this sweep's order, even for a result computed by an earlier, different sweep
            rec["index"] = t["index"]
        records.append(rec)
    swept = list(dict.fromkeys(k for ov in cases for k in ov))
    table = write_table(records, swept, outdir / "table.csv")
    failed = sum(1 for r in records if r and r.get("status") != "ok")
    return SweepReport(outdir, len(tasks), computed, len(tasks) - len(todo), failed, table,
                       time.perf_counter() - t_start, records)


def write_table(records: list[dict], swept: list[str], path: Path) -> Path:
    """One row per case: id, index, status, swept values, every summary key, elapsed, error (CSV)."""
    header = ["case_id", "index", "status", *swept, *SUMMARY_KEYS, "elapsed", "error"]
    lines = [",".join(header)]
    for rec in records:
        if rec is None:
            continue
        s = rec.get("summary") or {}
        row = [rec["case_id"], str(rec["index"]), rec["status"]]
        row += [repr(float(rec["overrides"].get(n, math.nan))) for n in swept]
        row += ["" if s.get(k) is None else repr(float(s[k])) for k in SUMMARY_KEYS]
        row += [f"{rec.get('elapsed', math.nan):.4f}", '"' + rec.get("error", "").replace('"', "'") + '"']
        lines.append(",".join(row))
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def read_table(path: Path) -> list[dict]:
    """The sweep table as a list of dicts (numbers as float, empty as NaN)."""
    import csv

    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            out = {}
            for k, v in r.items():
                if k in ("case_id", "status", "error"):
                    out[k] = v
                else:
                    out[k] = float(v) if v not in ("", None) else math.nan
            rows.append(out)
    return rows


def plot_table(table: Path, x: str, y: str = "takeoff_speed", hue: str | None = None, out: Path | None = None) -> Path:
    """Plot a sweep table: ``y`` (a summary key) against ``x`` (a swept variable), one line per ``hue`` value.

    Failed cases are left out. Returns the PNG path (default ``<sweep dir>/<y>_vs_<x>.png``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from harness.analysis import SUMMARY_SPEC

    rows = read_table(Path(table))
    if not rows:
        raise SweepSpecError(f"{table}: empty sweep table")
    for name in (x, y, hue):
        if name is not None and name not in rows[0]:
            raise SweepSpecError(f"{table}: no column {name!r}")
    ok = [r for r in rows if r["status"] == "ok" and math.isfinite(r[y])]
    groups: dict = {}
    for r in ok:
        groups.setdefault(r[hue] if hue else None, []).append((r[x], r[y]))
    spec = _read_record(Path(table).parent / "sweep.json") or {}
    units = {**spec.get("units", {}), **{k: v[0] for k, v in SUMMARY_SPEC.items()}}

    def label(name):
        unit = units.get(name, "")
        return f"{name} ({unit})" if unit and unit != "1" else name

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, (g, pts) in enumerate(sorted(groups.items(), key=lambda kv: (kv[0] is None, kv[0]))):
        pts.sort()
        ax.plot(*zip(*pts, strict=True), "o-", color=f"C{k}", label=f"{label(hue)} = {g:g}" if hue else None)
    ax.set_xlabel(label(x))
    ax.set_ylabel(label(y))
    failed = len(rows) - len(ok)
    base = spec.get("scenario", {}).get("name", "")
    ax.set_title(f"{base}: {len(ok)} cases" + (f" ({failed} failed or without a value, not shown)" if failed else ""),
                 fontsize=10)
    ax.grid(alpha=0.3)
    if hue:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = Path(out) if out else Path(table).parent / f"{y}_vs_{x}.png"
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
