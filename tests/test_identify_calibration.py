"""Are `fad-analysis identify`'s intervals honest? Six operators spread over the issue's
ranges (equal and unequal delays, one unstable at K_A = 125 and recorded at K_A = 60), three
noise and phase seeds each, the full `identify` experiment on the per-tick scheme (which
the graph equals bit for bit: test_graph_lockstep.py). `slow`: about 20 minutes here."""

import numpy as np
import pytest

from fad_analysis.operator.arm_impedance import NAMES
from fad_analysis.operator.design import design
from fad_analysis.operator.margins import D_C_LIMIT, GAIN_TOLERANCE, HIGHEST_GAIN, RAY_LIMIT
from fad_analysis.operator.report import identify
from fad_analysis.theory.equal_delay import equal_delay
from fad_analysis.theory.margins import ray_margin
from fad_analysis.theory.sampled import largest_stable, sampled_stability
from fad_analysis.theory.scheme import run_scheme
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario
from interval_support import close_or_wide, holds

pytestmark = pytest.mark.slow

OPERATORS = {  # (arm, K_A of the experiment)
    "A": (dict(J=.1, d1=.09, d2=.07, Gp=2.5, Gv=.25, K=3.0, B=.7), 125.0),
    "B": (dict(J=.1, d1=.055, d2=.03, Gp=1.3, Gv=.45, K=5.0, B=1.1), 125.0),
    "C": (dict(J=.1, d1=.04, d2=.04, Gp=2.0, Gv=.3, K=4.0, B=.89), 125.0),  # the paper's
    "E": (dict(J=.1, d1=.02, d2=.11, Gp=4.0, Gv=.2, K=2.0, B=.5), 125.0),
    "G": (dict(J=.1, d1=.11, d2=.06, Gp=1.0, Gv=.6, K=5.0, B=1.2), 125.0),
    "U": (dict(J=.1, d1=.12, d2=.17, Gp=2.5, Gv=.25, K=3.0, B=.7), 60.0),  # unstable at 125
}
SEEDS = (1, 2, 3)


def experiment(name: str, seed: int) -> dict:
    arm, gain = OPERATORS[name]
    return {**defaults(), **load_scenario("identify"), **arm, "KA": gain, "noise_seed": seed,
            "perturb_seed": seed}


@pytest.fixture(scope="module")
def results():
    out = {}
    for name in OPERATORS:
        for seed in SEEDS:
            p = experiment(name, seed)
            run = run_scheme(p)
            out[name, seed] = identify(p, run.t, run.force_sensor, run.y_e, KA=125.0)
    return out


def true_margins(name: str) -> dict:
    arm, _ = OPERATORS[name]
    truth = {**experiment(name, 1), **arm, "KA": 125.0}
    return {"ray_margin": ray_margin(truth, arm["d1"], arm["d2"], RAY_LIMIT),
            "d_c": equal_delay(truth, D_C_LIMIT).sweep.critical_delay,
            "sampled_stable": bool(sampled_stability(truth, 1000.0, arm["d1"], arm["d2"]).stable)}


def test_every_record_is_identifiable_and_the_intervals_cover_the_truth(results):
    inside = total = 0
    for (name, _), doc in results.items():
        assert doc["identifiable"], (name, doc["reason"])
        arm, _ = OPERATORS[name]
        for key in NAMES:
            low, high = doc["ci95"][key]
            inside += low <= arm[key] <= high
            total += 1
        for key, true in true_margins(name).items():
            if key == "sampled_stable":
                continue
            inside += holds(doc["margins"]["ci95"][key], true)
            total += 1
    assert inside >= 0.9 * total, f"{inside} of {total} intervals hold the truth"


def test_equal_delays_are_reported_confounded_not_estimated(results):
    for seed in SEEDS:
        doc = results["C", seed]
        assert doc["estimate"]["d1"] is None and doc["estimate"]["Gv"] is None, doc["estimate"]
        assert "confounded" in doc["reason"] and "d1" in doc["reason"], doc["reason"]


def test_an_operator_unstable_at_125_is_recognised_from_a_run_at_60(results):
    assert true_margins("U")["sampled_stable"] is False
    for seed in SEEDS:
        margins = results["U", seed]["margins"]
        assert margins["KA"] == 125.0 and margins["sampled_stable"] is False, margins
        assert margins["max_stable_KA"]["sampled"] < 125.0


def test_the_margins_are_within_10_percent_or_the_interval_says_they_cannot_be(results):
    for (name, _), doc in results.items():
        for key, true in true_margins(name).items():
            if key == "sampled_stable":
                continue
            interval, value = doc["margins"]["ci95"][key], doc["margins"][key]
            assert close_or_wide(value, true, interval), (name, key, true, value, interval)


def test_the_design_bound_predicts_the_spread_of_the_estimates(results):
    """The Cramer-Rao bound of `--design` against the estimates' own scatter over seeds
    for the best-determined parameters (J, B, d2 of operator A): within a factor of 3 up
    (three seeds, and the bound leaves out the noise the loop feeds back) or 10 down."""
    bound = design(experiment("A", 1))["sigma"]
    arm, _ = OPERATORS["A"]
    for key in ("J", "B", "d2"):
        errors = np.array([results["A", s]["best_fit"][key] - arm[key] for s in SEEDS])
        scatter = np.sqrt(np.mean(errors**2))
        assert bound[key] / 10 < scatter < 3 * bound[key], (key, scatter, bound[key])


def test_the_largest_stable_gain_is_within_10_percent_or_its_interval_says_so(results):
    """Searched upward from the K_A the experiment ran at, on the sampled loop: the fitted
    arm's boundary against the true arm's (2026-12-17: within 0.2 % for all 18 records;
    A-G about 2810, U 92.03)."""
    for (name, _), doc in results.items():
        arm, gain = OPERATORS[name]
        q = {**experiment(name, 1), **arm}
        true = largest_stable(lambda g: sampled_stability({**q, "KA": g}, q["rate"], arm["d1"],
                                                          arm["d2"]).stable,
                              gain, HIGHEST_GAIN, GAIN_TOLERANCE)
        margins = doc["margins"]
        fitted = margins["max_stable_KA"]["sampled"]
        assert close_or_wide(fitted, true, margins["ci95"]["max_stable_KA"]["sampled"]), \
            (name, true, fitted)
