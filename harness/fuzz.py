"""Fuzz the FMU through its FMI 2.0 interface, as an adversarial importer or optimiser would.

Usage::

    python -m harness.fuzz [--fmu dist/skijump_inrun.fmu] [--cases 300] [--seed 1] [--budget 600]

Each case draws a parameter set (mostly valid, sometimes out of range, non-finite or inconsistent), then a
sequence of calls: inputs (mostly in range, sometimes huge or non-finite), doStep with ordinary, huge,
zero, negative, non-finite or misplaced times, state get/set/serialise/deserialise (also of garbage) and
reset. After every call it checks what an FMU must never do:

* return fmi2Fatal, crash the process or hang;
* return fmi2OK from doStep with a non-finite output, or with an outcome that was undone;
* create energy: in still air the mechanical energy may not exceed the initial one plus the joint work
  (the free-fall bound of the take-off speed, with the athlete's own work allowed for).

The cases run in a child process (a crash or a hang there is reported with the case that caused it); the
report ends with the counts of statuses and outcomes. Exit status 1 if any violation was found.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from collections import Counter

import numpy as np

OK, DISCARD, ERROR, FATAL = 0, 2, 3, 4
MOMENTS = ("ankle_moment_offset", "knee_moment_offset", "hip_moment_offset")


def _parameters(rng, variables) -> dict:
    """A parameter set: each parameter at its default, a random valid value, or (rarely) an invalid one."""
    params = {}
    for name, var in variables.items():
        if var.causality != "parameter" or rng.random() > 0.08:
            continue
        if rng.random() < 0.05:
            bad = [-1e9, 1e9, (var.max or 1.0) * 3 + 1] + ([math.nan, math.inf] if var.kind == "Real" else [])
            params[name] = bad[int(rng.integers(len(bad)))]
            continue
        low = var.min if var.min is not None else -10.0
        high = var.max if var.max is not None else 10.0
        value = rng.uniform(low, high)
        params[name] = int(round(value)) if var.kind == "Integer" else float(value)
    if "internal_step" in params and rng.random() < 0.8:
        params["internal_step"] = float(rng.choice([0.005, 0.0025, 0.01]))  # small ones only cost time
    return params


def _inputs(rng) -> dict:
    kind = rng.random()
    if kind < 0.05:
        return {str(rng.choice(MOMENTS + ("wind_x", "wind_y"))): float(rng.choice([math.nan, math.inf, 1e7]))}
    values = {}
    for name in MOMENTS:
        if rng.random() < 0.5:
            values[name] = float(rng.normal(0.0, 150.0) if rng.random() < 0.9 else rng.uniform(-5000.0, 5000.0))
    for name in ("wind_x", "wind_y"):
        if rng.random() < 0.3:
            values[name] = float(rng.normal(0.0, 8.0) if rng.random() < 0.9 else rng.uniform(-70.0, 70.0))
    return values


def _check_step(out: dict, first: dict, state: dict, still_air: bool) -> list[str]:
    """Violations after an OK doStep."""
    problems = [f"non-finite output {n} = {v!r}" for n, v in out.items()
                if isinstance(v, float) and not math.isfinite(v)]
    if state.get("outcome") and out["outcome"] != state["outcome"]:
        problems.append(f"outcome changed from {state['outcome']} to {out['outcome']} without a reset")
    state["outcome"] = out["outcome"]
    if still_air:
        gain = out["mechanical_energy"] - first["mechanical_energy"] - max(out["joint_work"], 0.0)
        scale = 1e-6 * (abs(first["mechanical_energy"]) + out["dissipated_energy"] + abs(out["joint_work"]) + 1.0)
        if gain > scale + 1e-3:
            problems.append(f"energy created: {gain:.4g} J above E(0) + joint work (take-off speed "
                            f"{out['takeoff_speed']:.4g} m/s)")
    return problems


def _step(inst, rng, t: float, first: dict, state: dict, still_air: bool, problems: list[str]) -> tuple[int, float]:
    """One doStep, mostly valid, sometimes with a bad step size or time; returns its status and the new time (s)."""
    h = float(rng.choice([1e-3, 0.01, 0.1, 0.5, 2.0])) if rng.random() < 0.9 else float(
        rng.choice([math.nan, math.inf, 0.0, -0.1, 1e9]))
    start = t if rng.random() < 0.95 else t + float(rng.choice([1.0, -0.5, math.nan]))
    began = time.monotonic()
    status = inst.do_step(start, h)
    if time.monotonic() - began > 60.0:
        problems.append(f"doStep({start!r}, {h!r}) took {time.monotonic() - began:.0f} s")
    if status == FATAL:
        problems.append(f"fmi2Fatal from doStep({start!r}, {h!r})")
    elif status == OK:
        if not (math.isfinite(h) and h > 0.0 and start == t):
            problems.append(f"doStep({start!r}, {h!r}) at t = {t!r} returned OK")
        t = start + h
        problems += _check_step(inst.get(), first, state, still_air)
    return status, t


def _case(fmu_path: str, seed: int, ops: int) -> dict:
    """One fuzz case (in the child): its statuses, outcome and the violations found."""
    from harness.fmu import FmuInstance

    rng = np.random.default_rng(seed)
    statuses: Counter = Counter()
    problems: list[str] = []
    with FmuInstance(fmu_path, f"fuzz{seed}") as inst:
        params = _parameters(rng, inst.variables)
        status = inst.setup(0.0, params)
        statuses[status] += 1
        if status == FATAL:
            problems.append("fmi2Fatal from initialisation")
        if status != OK:
            return {"statuses": dict(statuses), "outcome": None, "problems": problems, "params": params}
        first = inst.get()
        t, still_air, saved, state = 0.0, True, None, {}
        for _ in range(ops):
            op = rng.random()
            if op < 0.25:
                values = _inputs(rng)
                still_air &= all(values.get(w, 0.0) == 0.0 for w in ("wind_x", "wind_y"))
                statuses[inst.set(values)] += 1
                continue
            if op < 0.33:
                saved = (inst.get_state(), t, dict(state), still_air)
                data = inst.serialize(saved[0])
                other = inst.deserialize(data)
                statuses[inst.set_state(other)] += 1
                inst.free_state(other)
                continue
            if op < 0.37 and saved is not None:
                statuses[inst.set_state(saved[0])] += 1
                t, state, still_air = saved[1], dict(saved[2]), saved[3]  # the saved run's history, wind included
                continue
            if op < 0.39:
                garbage = bytes(rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8))
                try:
                    inst.deserialize(garbage)
                    problems.append("garbage bytes deserialised as a state")
                except Exception:  # noqa: BLE001 - fmpy raises for the refused call: what we want
                    statuses[ERROR] += 1
                continue
            if op < 0.41:
                statuses[inst.reset()] += 1
                status = inst.setup(0.0, params)
                statuses[status] += 1
                first, t, still_air, state = inst.get(), 0.0, True, {}
                continue
            status, t = _step(inst, rng, t, first, state, still_air, problems)
            statuses[status] += 1
            if status == FATAL:
                break
        outcome = inst.get(["outcome"])["outcome"]
    return {"statuses": dict(statuses), "outcome": outcome, "problems": problems, "params": params}


def _child(fmu_path: str, seed: int, cases: int, ops: int) -> None:
    """Run the cases, one JSON line each (so the parent knows which case a crash or hang hit)."""
    for k in range(cases):
        print(json.dumps({"case": k, "started": True}), flush=True)
        result = _case(fmu_path, seed * 100_003 + k, ops)
        print(json.dumps({"case": k, **result}, default=str), flush=True)


def fuzz(fmu_path: str, cases: int = 300, seed: int = 1, ops: int = 25, budget: float = 600.0) -> dict:
    """Run ``cases`` fuzz cases in a child process within ``budget`` seconds; return the report."""
    cmd = [sys.executable, "-m", "harness.fuzz", "--child", "--fmu", fmu_path, "--cases", str(cases), "--seed",
           str(seed), "--ops", str(ops)]
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    started = time.monotonic()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=budget, env=env, check=False)
        stdout, stderr, hung = proc.stdout, proc.stderr, False
        code = proc.returncode
    except subprocess.TimeoutExpired as err:
        stdout = err.stdout.decode() if isinstance(err.stdout, bytes) else (err.stdout or "")
        stderr, hung, code = "", True, None
    records = [json.loads(line) for line in stdout.splitlines() if line.startswith("{")]
    done = [r for r in records if "statuses" in r]
    report = {"cases": len(done), "seconds": round(time.monotonic() - started, 1), "statuses": Counter(),
              "outcomes": Counter(), "violations": []}
    for r in done:
        report["statuses"].update({int(k): v for k, v in r["statuses"].items()})
        report["outcomes"][r["outcome"]] += 1
        report["violations"] += [f"case {r['case']} ({r['params']}): {p}" for p in r["problems"]]
    if hung or len(done) < cases:
        last = records[-1]["case"] if records else 0
        what = "hung (budget exhausted)" if hung and len(done) < cases else f"crashed (exit {code})"
        if hung and len(done) == cases:
            what = None
        if what:
            report["violations"].append(f"case {last}: the process {what}: {stderr[-500:]}")
    elif code not in (0, None):
        report["violations"].append(f"the fuzz process exited with {code} after its last case: {stderr[-500:]}")
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m harness.fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--fmu", default=None, help="the FMU (default: as the harness finds it)")
    parser.add_argument("--cases", type=int, default=300, help="number of cases (default 300)")
    parser.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    parser.add_argument("--ops", type=int, default=25, help="FMI calls per case (default 25)")
    parser.add_argument("--budget", type=float, default=600.0, help="seconds for all cases (default 600)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.cases < 1 or args.ops < 1 or not args.budget > 0:
        print("error: --cases and --ops must be >= 1 and --budget > 0", file=sys.stderr)
        return 2
    from harness.backend import FmuNotFoundError, find_fmu

    try:
        fmu = str(find_fmu(args.fmu))
    except FmuNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.child:
        _child(fmu, args.seed, args.cases, args.ops)
        return 0
    report = fuzz(fmu, args.cases, args.seed, args.ops, args.budget)
    names = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal"}
    print(f"{report['cases']} cases in {report['seconds']} s; statuses: "
          + ", ".join(f"{names.get(k, k)} {v}" for k, v in sorted(report["statuses"].items())))
    print("outcomes: " + ", ".join(f"{k}: {v}" for k, v in sorted(report["outcomes"].items(), key=str)))
    for v in report["violations"][:50]:
        print(f"VIOLATION {v}")
    print(f"{len(report['violations'])} violations")
    return 1 if report["violations"] else 0


if __name__ == "__main__":
    from harness.fmu_exit import exit_now

    exit_now(main())
