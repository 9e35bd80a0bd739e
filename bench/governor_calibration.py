"""The K_A governor's calibration over operators and seeds (by hand; issue 28).

    python bench/governor_calibration.py [--seconds S] [--every S] [--seeds N] [--jobs J]

For each operator below and each seed (the multisine's phases and the sensor noise), the
governed scheme (`run_governed`, lockstep's own reference) of a stationary operator with
the request K_A 125: at each decision with an estimate, whether its 95 % interval of the
sampled growth at the gain it chose holds the true operator's growth there (the transition
matrix's eigenvalues at the true parameters, a second route to the same number); and, over
the run, the true growth at the effective gain of every tick once the first verified
decision's gain is in force, its slew done (the governor's promise: <= -sigma_min). Prints
a markdown table.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# name: the operator's parameters (the rest the paper's); growth at K_A 125, 1 kHz, from
# `fad-analysis sampled`, in the docs
OPERATORS = {
    "paper": {},
    "co-contracted": {"Gp": 3.2, "Gv": 0.7, "K": 6.5, "B": 1.6},
    "newcomer (120 ms)": {"d1": 0.12, "d2": 0.12, "Gv": 0.5},
    "unequal delays": {"d1": 0.06, "d2": 0.03},
    "slower (80 ms)": {"d1": 0.08, "d2": 0.08},
    "stiffer": {"Gp": 2.5, "Gv": 0.4, "K": 5.0, "B": 1.1, "d1": 0.05, "d2": 0.05},
}
SETUP = {"pulse_force": 0.0, "perturb_rms": 20.0, "perturb_start": 3.0, "perturb_period": 1.0,
         "perturb_low_hz": 1.0, "perturb_high_hz": 20.0, "perturb_lines": 20,
         "noise_force": 0.05, "noise_position": 1e-5, "track_window": 2.0, "governor": True,
         "sigma_min": 0.5, "KA": 125.0, "KA_min": 1.0, "KA_max": 1e4}


def one_run(name: str, seed: int, seconds: float, every: float) -> dict:
    import numpy as np

    from fad_analysis.bag.governor_log import true_growth as growth_at
    from fad_analysis.operator.governed import run_governed
    from fad_msgs_py.params import defaults
    from fad_msgs_py.scenarios import load_scenario
    p = {**defaults(), **load_scenario("stationary"), **SETUP, **OPERATORS[name],
         "perturb_seed": seed, "noise_seed": seed, "duration": seconds, "track_every": every}

    def true_growth(KA: float) -> float:  # a stationary operator: the same at every time
        return growth_at(p, 0.0, KA)

    governed = run_governed(p)
    held = checked = 0
    first_verified = None
    for update in governed.updates:
        decision = update.decision
        if decision.growth_ci95 is None or decision.KA is None:
            continue
        low, high = decision.growth_ci95
        checked += 1
        held += low <= true_growth(decision.KA) <= high
        if decision.verified and first_verified is None:
            first_verified = update
    gains = governed.KA
    # governed from when the first verified gain is in force: its slew's end (on the way
    # from an unstable request the gain passes through the gains between)
    governed_from = gains.size
    if first_verified is not None:
        reached = np.nonzero(gains[first_verified.effective_tick:]
                             == first_verified.decision.KA)[0]
        if reached.size:
            governed_from = first_verified.effective_tick + int(reached[0])
    worst = max((true_growth(float(KA)) for KA in np.unique(gains[governed_from:])),
                default=None)
    return {"operator": name, "seed": seed, "held": held, "checked": checked,
            "request_growth": true_growth(125.0), "worst_governed_growth": worst,
            "governed_from_s": governed_from * 1e-3, "final_KA": float(gains[-1]),
            "safe_state": governed.safe_state}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=12.0)
    parser.add_argument("--every", type=float, default=1.0)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--only", default="", help="operators, comma-separated (default all)")
    args = parser.parse_args()
    names = [n for n in OPERATORS if not args.only or n in args.only.split(",")]
    cases = [(name, seed) for name in names for seed in range(1, args.seeds + 1)]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(one_run, *zip(*cases), [args.seconds] * len(cases),
                             [args.every] * len(cases)))
    print("| operator | seed | growth at 125 (1/s) | intervals holding the truth | governed "
          "from (s) | worst true growth governed (1/s) | final K_A | safe state |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        worst = "-" if r["worst_governed_growth"] is None else f"{r['worst_governed_growth']:+.3f}"
        safe = "" if not r["safe_state"] else f"{r['safe_state']['t']:.1f} s: " \
            f"{r['safe_state']['reason']}"
        print(f"| {r['operator']} | {r['seed']} | {r['request_growth']:+.3f} | {r['held']} of "
              f"{r['checked']} | {r['governed_from_s']:.1f} | {worst} | {r['final_KA']:.4g} | "
              f"{safe} |", flush=True)
    held, checked = sum(r["held"] for r in rows), sum(r["checked"] for r in rows)
    kept = sum(r["worst_governed_growth"] is not None and r["worst_governed_growth"]
               <= -SETUP["sigma_min"] + 1e-6 for r in rows)
    print(f"\nIntervals holding the truth: {held} of {checked}; runs whose governed growth "
          f"stayed <= -{SETUP['sigma_min']:g}: {kept} of {len(rows)}")


if __name__ == "__main__":
    main()
