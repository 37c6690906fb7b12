"""The paper's published numbers, the key results of a run, and the side-by-side table.

Works on any result with the interface's output names as fields (a structured array from
:func:`skijump_fmu.simulate` or from ``fmpy.simulate_fmu``), so the harness, the docs and
the tests all compare the same quantities the same way.

Definitions (the paper gives no sampling rule, so these are the project's):

* *first-straight normal force*: at the end of the first straight, just before the toe
  reaches E1 (the paper: "almost constant, a small reduction because of lift");
* *end-of-curve normal force*: just before the toe reaches E2;
* *knee moment ratio*: knee moment at the end of the curve over that at the end of the straight;
* *curve angular momentum*: mean while both contacts are on the curve;
* *rate of moment change*: the paper's measure, the largest change within 10 ms divided by
  10 ms (N m/s). With exact curvature jumps the rigid dummy's joint moments step at the
  contact events, so a derivative alone would be unbounded there; the smooth-part rate
  (the derivative between events) is reported separately.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

#: Published numbers (MODEL.md section 8); units: m/s, s, N, 1.
PAPER = {
    "k120_hrs": {"takeoff_speed": 24.2, "inrun_time": 7.64, "normal_force_straight": 515.0,
                 "normal_force_curve_end": 970.0, "max_drag": 175.0, "knee_ratio": 1.96},
    "k120_lrs": {"takeoff_speed": 24.3, "inrun_time": 5.85, "max_drag": 46.5},
    "k90_lrs": {"angular_momentum_ratio": 1.10, "normal_force_ratio": 1.0},
}

#: (relative tolerance, or absolute where marked) for each reproduced quantity.
TOLERANCES = {
    ("k120_hrs", "takeoff_speed"): 0.04, ("k120_hrs", "inrun_time"): 0.04,
    ("k120_hrs", "normal_force_straight"): 0.04, ("k120_hrs", "normal_force_curve_end"): 0.04,
    ("k120_hrs", "max_drag"): 0.30, ("k120_hrs", "knee_ratio"): ("abs", 0.25),
    ("k120_lrs", "takeoff_speed"): 0.10, ("k120_lrs", "inrun_time"): 0.10, ("k120_lrs", "max_drag"): 0.30,
    ("k90_lrs", "angular_momentum_ratio"): ("abs", 0.05), ("k90_lrs", "normal_force_ratio"): 0.05,
}

#: The paper's scenarios as parameter overrides of the defaults (the defaults are K120 HRS).
LRS = {"c_d": 0.31, "c_f": 0.03}
K90 = {"straight_length": 82.0, "straight_angle": 34.0, "curve_radius": 90.0, "table_length": 6.25,
       "table_angle": 11.5}
SCENARIOS = {
    "k120_hrs": {"start_distance": 70.0},
    "k120_lrs": {**LRS, "start_distance": 47.0},
    "k90_lrs": {**LRS, **K90},  # start_distance solved: peak speed 1.11 m/s below K120 LRS
}
K90_SPEED_DEFICIT = 1.11  # m/s (4 km/h), the paper's choice
RATE_WINDOW = 0.010  # s, the paper's "within 10 ms"


def _last_before(result, events: int) -> int:
    """Index of the last row with fewer than ``events`` contact events passed."""
    idx = np.nonzero(result["contact_events"] < events)[0]
    return int(idx[-1])


def event_times(result) -> list[float]:
    """Times (s) of the first row after each contact event, in order (toe E1, back E1, toe E2, ...)."""
    ce = result["contact_events"]
    return [float(result["time"][np.argmax(ce >= k)]) for k in range(1, int(ce.max()) + 1)]


def segment_rates(time: np.ndarray, value: np.ndarray, contact_events: np.ndarray) -> np.ndarray:
    """d value / dt by differencing only inside runs of constant ``contact_events`` (NaN where undefined)."""
    rate = np.full(len(time), np.nan)
    if len(time) == 0:
        return rate
    breaks = np.flatnonzero(np.diff(contact_events) != 0) + 1
    for seg in np.split(np.arange(len(time)), breaks):
        if len(seg) >= 2:
            rate[seg] = np.gradient(value[seg], time[seg])
    return rate


def max_change_within(time: np.ndarray, value: np.ndarray, window: float = RATE_WINDOW) -> float:
    """Largest |value(t2) - value(t1)| with 0 < t2 - t1 <= window (spans the steps at events).

    NaN if there are fewer than 2 samples or the sampling is coarser than ``window`` (it cannot resolve it).
    """
    if len(time) < 2:
        return math.nan
    dt = float(np.median(np.diff(time)))
    if dt > window * (1 + 1e-9):
        return math.nan
    lags = max(1, int(round(window / dt)))
    best = 0.0
    for k in range(1, min(lags, len(value) - 1) + 1):
        best = max(best, float(np.max(np.abs(value[k:] - value[:-k]))))
    return best


def key_results(result) -> dict:
    """Key numbers of one run (SI units), for tables, summaries and tests."""
    r = result
    before_e1 = _last_before(r, 1)
    before_e2 = _last_before(r, 3)
    on_curve = (r["contact_events"] == 2)
    inrun = r["phase"] < 3
    out = {
        "takeoff_speed": float(r["takeoff_speed"][-1]),
        "inrun_time": float(r["takeoff_time"][-1]),
        "max_speed": float(r["speed"].max()),
        "max_drag": float(r["drag_force"].max()),
        "normal_force_straight": float(r["normal_force"][before_e1]),
        "normal_force_curve_end": float(r["normal_force"][before_e2]),
        "knee_ratio": float(r["knee_moment"][before_e2] / r["knee_moment"][before_e1]),
        "curve_angular_momentum": float(r["angular_momentum"][on_curve].mean()) if on_curve.any() else math.nan,
        "min_cop_arm": float(r["cop_arm"][inrun].min()),
        "cop_range": (float(r["cop_from_toe"][inrun].min()), float(r["cop_from_toe"][inrun].max())),
        "cop_always_on_base": bool(np.all(r["cop_on_base"][inrun] > 0.5)),
    }
    for joint in ("ankle", "knee", "hip"):
        m = r[f"{joint}_moment"]
        out[f"max_{joint}_moment"] = float(m[inrun].max())
        out[f"max_{joint}_rate_10ms"] = max_change_within(r["time"][inrun], m[inrun]) / RATE_WINDOW
        rate = segment_rates(r["time"], m, r["contact_events"])[inrun]
        out[f"max_{joint}_rate_smooth"] = float(np.nanmax(np.abs(rate)))
    return out


def solve_k90_release(k120_lrs_max_speed: float, simulate) -> float:
    """K90 LRS release distance (m) whose peak speed is 1.11 m/s below the K120 LRS run."""
    from scipy.optimize import brentq

    target = k120_lrs_max_speed - K90_SPEED_DEFICIT

    def gap(distance):
        r = simulate({**SCENARIOS["k90_lrs"], "start_distance": distance}, stop_time=10.0, output_interval=0.01)
        return float(r["speed"].max()) - target

    return brentq(gap, 5.0, 82.0, xtol=1e-4)


def reproduce(simulate=None, output_interval: float = 1e-3) -> dict:
    """Run the paper's three scenarios; returns {scenario: key results} (and the K90 release)."""
    if simulate is None:
        from .model import simulate
    runs = {}
    for name in ("k120_hrs", "k120_lrs"):
        runs[name] = key_results(simulate(SCENARIOS[name], stop_time=10.0, output_interval=output_interval))
    release = solve_k90_release(runs["k120_lrs"]["max_speed"], simulate)
    runs["k90_lrs"] = key_results(simulate({**SCENARIOS["k90_lrs"], "start_distance": release}, stop_time=10.0,
                                           output_interval=output_interval))
    runs["k90_lrs"]["start_distance"] = release
    runs["k90_lrs"]["angular_momentum_ratio"] = (runs["k90_lrs"]["curve_angular_momentum"]
                                                 / runs["k120_lrs"]["curve_angular_momentum"])
    runs["k90_lrs"]["normal_force_ratio"] = (runs["k90_lrs"]["normal_force_curve_end"]
                                             / runs["k120_lrs"]["normal_force_curve_end"])
    return runs


def comparison_rows(runs: dict) -> list[dict]:
    """Rows of the paper / ours / deviation table, with the tolerance and a pass flag."""
    rows = []
    for (scenario, quantity), tol in TOLERANCES.items():
        paper = PAPER[scenario][quantity]
        ours = runs[scenario][quantity]
        if isinstance(tol, tuple):
            deviation, ok, tol_text = ours - paper, abs(ours - paper) <= tol[1], f"±{tol[1]:g}"
        else:
            deviation, ok, tol_text = (ours - paper) / paper, abs(ours - paper) <= tol * abs(paper), f"±{tol:.0%}"
        rows.append({"scenario": scenario, "quantity": quantity, "paper": paper, "ours": ours,
                     "deviation": deviation, "relative": not isinstance(tol, tuple), "tolerance": tol_text, "ok": ok})
    return rows


def format_table(rows: list[dict], markdown: bool = False) -> str:
    """The comparison as a plain-text or Markdown table."""
    head = ("scenario", "quantity", "paper", "ours", "deviation", "tolerance", "within")
    lines = []
    for r in rows:
        dev = f"{r['deviation']:+.1%}" if r["relative"] else f"{r['deviation']:+.3f}"
        lines.append((r["scenario"], r["quantity"], f"{r['paper']:g}", f"{r['ours']:.4g}", dev, r["tolerance"],
                      "yes" if r["ok"] else "NO"))
    if markdown:
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        out += ["| " + " | ".join(line) + " |" for line in lines]
        return "\n".join(out)
    widths = [max(len(str(x)) for x in col) for col in zip(head, *lines)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head)] + [fmt.format(*line) for line in lines])


def main(argv=None) -> int:
    """Print the reproduction table (``--markdown`` for the docs)."""
    parser = argparse.ArgumentParser(description="Reproduce Ettema et al. (2005) with the model core.")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args(argv)
    rows = comparison_rows(reproduce())
    print(format_table(rows, markdown=args.markdown))
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
