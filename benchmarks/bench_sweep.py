"""Benchmark: a 100-case sweep on a local Dask cluster at 1 and 2 workers, in one run; prints the speed-up.

    python benchmarks/bench_sweep.py [--cases 100] [--fmu dist/skijump_inrun.fmu]

The cases are a random sample (seed 0) of release distance x c_d x c_f on the K120, at a 10 ms output
interval (the finest at which every summary key, the 10-ms joint-moment metric included, is defined;
``--output-interval`` changes it). Without an FMU (``--fmu``, ``$SKIJUMP_FMU`` or
``./dist/skijump_inrun.fmu``) it builds one into a temporary directory with ``build_fmu.py``. Every sweep
writes into a fresh temporary directory, so nothing is reused between the two measurements. Cluster
start-up is timed separately from the sweep itself.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from harness import backend  # noqa: E402
from harness.scenario import load  # noqa: E402
from harness.sweep import _local_cluster, make_cases, run_sweep  # noqa: E402


def fmu_path(arg, tmp: Path) -> str:
    try:
        return str(backend.find_fmu(arg))
    except backend.FmuNotFoundError:
        print("no FMU found: building one with build_fmu.py ...", flush=True)
        subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--out-dir", str(tmp)], check=True, cwd=tmp,
                       env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}, capture_output=True)
        return str(tmp / "skijump_inrun.fmu")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--fmu")
    ap.add_argument("--output-interval", type=float, default=0.01, help="s (default 0.01)")
    args = ap.parse_args()
    from dask.distributed import Client

    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmpdir:
        tmp = Path(tmpdir)
        fmu = fmu_path(args.fmu, tmp)
        sc = load("k120-hrs", backend.variables(fmu)).with_overrides(output_interval=args.output_interval)
        cases = make_cases(ranges={"start_distance": (50.0, 90.0), "c_d": (0.31, 0.93), "c_f": (0.03, 0.08)},
                           samples=args.cases, seed=0)
        print(f"{len(cases)} cases of {sc.name} (stop_time {sc.stop_time:g} s, output every "
              f"{sc.output_interval:g} s), FMU {fmu}, {os.cpu_count()} CPUs")
        times = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            with _local_cluster(workers) as cluster, Client(cluster) as client:
                t_up = time.perf_counter() - t0
                t1 = time.perf_counter()
                rep = run_sweep(sc, cases, tmp / f"w{workers}", client=client, fmu_path=fmu, progress=False)
                times[workers] = time.perf_counter() - t1
            ok = rep.n_cases - rep.failed
            print(f"{workers} worker(s): {times[workers]:7.2f} s for {rep.computed} cases ({ok} ok, {rep.failed} "
                  f"failed), {times[workers] / max(1, rep.computed):.3f} s per case; cluster start {t_up:.1f} s")
        print(f"speed-up 2 vs 1 workers: {times[1] / times[2]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
