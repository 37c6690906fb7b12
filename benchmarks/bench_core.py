"""Benchmark of the model core: a full K120 HRS rigid-dummy run with every output at 1 ms.

Prints wall times (best of N) and ratios measured in this one run, never asserted in tests:

* ``simulate()``: the whole-run function (outputs evaluated in vectorised passes);
* the incremental API as the FMU uses it: ``advance`` + ``outputs()`` every 1 ms;
* a plain Python loop doing nothing but the same number of calls (the interpreter floor).

Usage: python benchmarks/bench_core.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

from skijump_fmu import InrunModel, simulate

STOP, DT = 8.0, 1e-3


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def incremental():
    model = InrunModel()
    model.initialize()
    for i in range(1, int(STOP / DT) + 1):
        model.advance(i * DT)
        model.outputs()


class _Null:
    def advance(self, t):
        pass

    def outputs(self):
        return {}


def floor():
    null = _Null()
    for i in range(1, int(STOP / DT) + 1):
        null.advance(i * DT)
        null.outputs()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    r = simulate({}, stop_time=STOP, output_interval=DT)
    n = len(r)
    steps_inrun = int((r["phase"] < 3).sum())
    t_sim = best(lambda: simulate({}, stop_time=STOP, output_interval=DT), args.repeat)
    t_inc = best(incremental, args.repeat)
    t_floor = best(floor, args.repeat)
    print(f"K120 HRS rigid dummy, {n} output rows at {DT * 1e3:g} ms ({steps_inrun} before take-off at "
          f"{r['takeoff_time'][-1]:.3f} s), internal step {InrunModel().parameters['internal_step'] * 1e3:g} ms")
    print(f"  simulate() whole run          {t_sim * 1e3:8.1f} ms   {t_sim / n * 1e6:6.2f} us per output step")
    print(f"  advance()+outputs() per 1 ms  {t_inc * 1e3:8.1f} ms   {t_inc / n * 1e6:6.2f} us per output step")
    print(f"  empty Python loop, same calls {t_floor * 1e3:8.1f} ms   {t_floor / n * 1e6:6.2f} us per output step")
    print(f"  ratios: incremental / simulate = {t_inc / t_sim:.2f}, incremental / empty loop = {t_inc / t_floor:.1f}")


if __name__ == "__main__":
    main()
