"""Who is at the handles: the operator's arm identified from a recorded perturbation run."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bag_support import write_bag
from interval_support import close_or_wide, holds
from fad_analysis.operator.arm_impedance import NAMES, measured_impedance
from fad_analysis.operator.design import design
from fad_analysis.operator.margins import D_C_LIMIT, RAY_LIMIT, stable_probability
from fad_analysis.operator.report import bag_series, identify
from fad_analysis.operator.spectra import line_spectra
from fad_analysis.theory.equal_delay import equal_delay
from fad_analysis.theory.margins import ray_margin
from fad_analysis.theory.scheme import run_scheme
from fad_core.perturbation import excited_lines, multisine_for
from fad_core.tick import period_ns
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario
from fad_msgs_py.topics import FORCE_SENSOR, PLANT_STATE

OPERATOR = {"J": 0.1, "B": 0.7, "K": 3.0, "Gp": 2.5, "Gv": 0.25, "d1": 0.09, "d2": 0.07}


def test_the_multisine_has_its_rms_and_lines_on_the_period_grid():
    p = {**defaults(), "perturb_rms": 20.0, "perturb_start": 1.0, "perturb_period": 4.0}
    signal = multisine_for(p)
    assert signal is not None and multisine_for(defaults()) is None
    t = np.arange(0, 8000) * 1e-3 + 1.0  # two whole periods
    x = signal.at(t)
    assert abs(np.sqrt(np.mean(x**2)) - 20.0) < 1e-9
    spectrum = np.abs(np.fft.rfft(x))
    lines = signal.harmonics * 2
    assert np.all(spectrum[lines] > 1e3) and np.max(np.delete(spectrum, lines)) < 1e-6 * 1e3
    assert signal(0.999) == 0.0
    harmonics = excited_lines(0.5, 20.0, 30, 10.0)
    assert harmonics[0] == 5 and harmonics[-1] == 200 and np.all(np.diff(harmonics) > 0)


def test_the_sampled_arm_model_is_the_scheme_line_by_line():
    """The impedance the graph's sampling shows (zero-order hold of F_e, the hand heard a
    pipeline tick late) against the per-tick scheme in the time domain: within 1e-4."""
    for pipeline, lead in ((1, 2.0), (0, 0.5)):
        p = {**defaults(), **OPERATOR, "lift_height": 0.0, "pipeline": pipeline,
             "zoh_lead": lead, "perturb_rms": 20.0, "perturb_start": 1.0, "perturb_period": 4.0}
        run = run_scheme(p, 1.0 + 3 * 4.0)
        spectra = line_spectra(p, run.t, run.force_sensor, run.y_e)
        theta = np.array([OPERATOR[n] for n in NAMES])
        model = measured_impedance(theta, spectra.s, spectra.h, pipeline)
        measured = -p["la"] * spectra.force / spectra.theta
        assert np.max(np.abs(measured / model - 1.0)) < 1e-4, pipeline


def test_the_design_bound_falls_with_the_periods_and_grows_with_the_noise():
    """Planning an experiment: the Cramer-Rao bound of `--design` scales as the noise over
    the root of the periods averaged: twice the noise over four periods instead of two is
    sqrt(2) times the 1 sigma of every parameter and of every margin's interval. (Its
    level against the estimates' own scatter is the calibration's slow test.)"""
    # the scenario's experiment on a 4 s period from t = 3 s (its lift ends at 2.5 s), so
    # that the scheme simulates 15 and 23 s, not 35 and 55 (50 s of the suite on a slow day)
    p = {**defaults(), **load_scenario("identify"), "perturb_start": 3.0, "perturb_period": 4.0}
    two = design({**p, "duration": 15.0})
    noisier = {"noise_force": 2 * p["noise_force"], "noise_position": 2 * p["noise_position"]}
    four = design({**p, "duration": 23.0, **noisier})
    assert (two["window_s"], four["window_s"]) == ([7.0, 15.0], [7.0, 23.0])
    for name in NAMES:
        assert four["sigma"][name] / two["sigma"][name] == pytest.approx(np.sqrt(2), 1e-6)
    for key in ("d_c", "ray_margin"):
        (a, b), (c, d) = two["margins"]["ci95"][key], four["margins"]["ci95"][key]
        assert (d - c) / (b - a) == pytest.approx(np.sqrt(2), 1e-3), key
    with pytest.raises(ValueError, match="needs sensor noise"):
        design({**p, "noise_force": 0.0, "noise_position": 0.0})


def test_the_stable_probability_is_as_sure_as_the_growth_rates_interval():
    """P(stable) follows the reported 95 % interval of the sampled growth rate, widened or
    not: an interval that reaches the boundary exactly is 97.5 % (2.5 % if unstable)."""
    from scipy.stats import norm
    assert stable_probability(-1.0, [-2.0, 1.0], True) == pytest.approx(
        norm.cdf(1.0 / (2.0 / 1.96)), rel=1e-12)
    assert stable_probability(-1.0, [-1.5, 0.0], True) == pytest.approx(0.975, rel=1e-4)
    assert stable_probability(0.5, [0.0, 3.0], False) == pytest.approx(0.025, rel=1e-3)
    assert stable_probability(-1.0, [-1.0, -1.0], True) == 1.0  # no spread: the verdict
    assert stable_probability(None, None, False) == 0.0


def test_a_run_without_perturbation_or_excitation_is_not_identifiable():
    p = {**defaults(), "duration": 40.0}
    t = np.arange(40000) * 1e-3
    rng = np.random.default_rng(3)
    force, y_e = 1.9 + 0.05 * rng.standard_normal(t.size), 1e-5 * rng.standard_normal(t.size)
    plain = identify(p, t, force, y_e)
    assert plain["identifiable"] is False and "no perturbation" in plain["reason"]
    assert all(v is None for v in plain["estimate"].values()) and plain["margins"] is None
    noise = identify({**p, "perturb_rms": 20.0}, t, force, y_e)  # said to perturb; did not
    assert noise["identifiable"] is False and "no excitation" in noise["reason"], noise
    short = identify({**p, "perturb_rms": 20.0}, t[:20000], force[:20000], y_e[:20000])
    assert short["identifiable"] is False and "too short" in short["reason"]
    # a realtime run that skipped ticks: 250 ticks after 20 s
    kept = np.r_[0:20001, 20251:40000]
    gaps = identify({**p, "perturb_rms": 20.0}, t[kept], force[kept], y_e[kept])
    assert gaps["identifiable"] is False and gaps["reason"].startswith(
        "not identifiable: the record has gaps: 250 ticks missing between 15.000 and "), gaps
    assert "the first after 20.000 s" in gaps["reason"], gaps


def test_a_realtime_bag_is_read_on_the_plants_time_from_its_first_state(tmp_path):
    """A realtime run stamps with the wall clock, from its first state's; the perturbation
    follows the plant's time from there, and so must the analysis window."""
    p = {**defaults(), "mode": "realtime", "perturb_rms": 20.0}
    first = 1_797_529_217_342_000_000  # a wall-clock stamp (ns)
    stamps = first + np.arange(2000, dtype=np.int64) * period_ns(p["rate"])
    write_bag(tmp_path / "rt", {PLANT_STATE: stamps, FORCE_SENSOR: stamps[5:]}, p,
              {PLANT_STATE: np.arange(2000.0), FORCE_SENSOR: np.arange(5.0, 2000.0)})
    params, t, force, y_e = bag_series(tmp_path / "rt")
    assert params["mode"] == "realtime" and t.size == 1995
    assert t[0] == pytest.approx(0.005) and np.allclose(np.diff(t), 1e-3)
    assert np.array_equal(force, y_e)  # each pair from one tick
    write_bag(tmp_path / "ls", {PLANT_STATE: stamps - first, FORCE_SENSOR: stamps - first},
              {**p, "mode": "lockstep"})
    assert bag_series(tmp_path / "ls")[1][0] == 0.0  # a lockstep run's stamps are its time


# The end-to-end record (a 35 s scheme run, then the fit and the margins' chain: 70 s on
# a slow day) is `slow`: `make test-all`.
@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The `identify` experiment cut to two periods after the transient, as a bag with
    only what a device records (force sensor, carriage)."""
    p = {**defaults(), **load_scenario("identify"), "duration": 35.0}
    run = run_scheme(p)
    stamps = np.arange(run.t.size, dtype=np.int64) * period_ns(p["rate"])
    bag = tmp_path_factory.mktemp("identify") / "bag"
    write_bag(bag, {PLANT_STATE: stamps, FORCE_SENSOR: stamps}, p,
              {PLANT_STATE: run.y_e, FORCE_SENSOR: run.force_sensor})
    return p, bag


def identify_cli(*args):
    return subprocess.run([sys.executable, "-m", "fad_analysis.cli", "identify", *args],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def identified(recorded, tmp_path_factory):
    _, bag = recorded
    plot = tmp_path_factory.mktemp("plot") / "frf.png"
    result = identify_cli(str(bag), "--json", "--plot", str(plot))
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout), plot


@pytest.mark.slow
def test_identify_finds_the_operator_within_its_intervals(identified):
    doc, plot = identified
    assert doc["identifiable"] is True, doc["reason"]
    assert set(doc) >= {"identifiable", "reason", "estimate", "ci95", "fit", "margins"}
    # one record: each parameter in its interval (their coverage over many records:
    # test_identify_calibration.py)
    for name in NAMES:
        assert holds(doc["ci95"][name], OPERATOR[name]), (name, doc["ci95"][name])
        if doc["estimate"][name] is not None:  # called determined: within 15 % / 3 ms
            assert doc["fit"]["sigma"][name] <= max(0.15 * OPERATOR[name], 0.003)
    assert doc["estimate"]["J"] is not None and doc["fit"]["vaf"] > 0.99
    margins = doc["margins"]
    for key in ("ray_margin", "d_c"):
        assert holds(margins["ci95"][key], margins[key]), (key, margins)
    assert margins["sampled_stable"] and margins["stable_probability"] > 0.9
    # the band holding the run's K_A ends where the search upward from it stops
    band = next(b for b in margins["stable_KA_bands"] if b[0] <= margins["KA"] <= b[1])
    assert band[1] == pytest.approx(margins["max_stable_KA"]["sampled"], rel=2e-3), margins
    assert plot.stat().st_size > 10_000


@pytest.mark.slow
def test_identify_margins_are_within_10_percent_or_say_they_cannot_be(recorded, identified):
    p, _ = recorded
    doc, _ = identified
    truth = {**p, **OPERATOR}
    margins = doc["margins"]
    d1, d2 = OPERATOR["d1"], OPERATOR["d2"]
    for key, true in (("ray_margin", ray_margin(truth, d1, d2, RAY_LIMIT)),
                      ("d_c", equal_delay(truth, D_C_LIMIT).sweep.critical_delay)):
        assert holds(margins["ci95"][key], true), (key, true, margins)
        assert close_or_wide(margins[key], true, margins["ci95"][key]), (key, true, margins)
    # the largest stable K_A upward from the run's: the interval holds the true boundary
    # (once it did not: [2808.36, 2810.33] against 2811.8, narrower than the search's step)
    from fad_analysis.operator.margins import GAIN_TOLERANCE, HIGHEST_GAIN
    from fad_analysis.theory.sampled import largest_stable, sampled_stability
    true_gain = largest_stable(
        lambda g: sampled_stability({**truth, "KA": g}, p["rate"], d1, d2).stable, p["KA"],
        HIGHEST_GAIN, GAIN_TOLERANCE)
    assert holds(margins["ci95"]["max_stable_KA"]["sampled"], true_gain), (true_gain, margins)


def test_identify_refuses_bad_input_in_one_line(tmp_path, capsys):
    """In process (each subprocess costs seconds of imports); the CLI's own subprocess
    path is the slow end-to-end test's."""
    from fad_analysis.cli import main
    bag = tmp_path / "junk"
    bag.mkdir()
    (bag / "junk.mcap").write_bytes(b"not an mcap file at all")
    for args, words in ((["--fix", "Q=1"], "--fix 'Q=1'"), (["--fix", "d1=abc"], "not a number"),
                        (["--fix", "d1=-1"], "d1"), (["--KA", "-3"], "KA"), ([], "identify"),
                        (["--design", "--fix", "d1=0.1"], "--design"),
                        (["--set", "KA=3"], "--set and --params are for --design")):
        code = main(["identify", *([] if not args or args[0] == "--design" else [str(bag)]),
                     *args])
        err = capsys.readouterr().err
        assert code == 2 and words in err and len(err.strip().splitlines()) == 1, (args, err)
    assert main(["identify", str(bag)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.slow
def test_fixing_what_is_known_narrows_the_rest(recorded, identified):
    """--fix holds a parameter: the delays known, the arm's stiffness K is pinned far
    better than when the record must also tell the delays."""
    _, bag = recorded
    free, _ = identified
    result = identify_cli(str(bag), "--json", "--fix", "d1=0.09", "--fix", "d2=0.07")
    assert result.returncode == 0, result.stderr
    fixed = json.loads(result.stdout)
    assert fixed["best_fit"]["d1"] == 0.09 and fixed["fixed"] == {"d1": 0.09, "d2": 0.07}
    assert fixed["fit"]["sigma"]["K"] < 0.7 * free["fit"]["sigma"]["K"]
    # the intervals too: a fixed delay is its value, and K's interval is narrower (before,
    # plausible sets free in all seven kept d1 at [0.046, 0.106] and K's as wide)
    assert fixed["ci95"]["d1"] == [0.09, 0.09] and fixed["ci95"]["d2"] == [0.07, 0.07]
    width = {doc is fixed: doc["ci95"]["K"][1] - doc["ci95"]["K"][0] for doc in (free, fixed)}
    assert width[True] < 0.7 * width[False], width
    for doc in (free, fixed):  # what is called determined is what has an estimate
        assert {n: v is not None for n, v in doc["estimate"].items()} == \
            doc["fit"]["determined"], doc["fit"]["determined"]


@pytest.mark.slow
def test_a_fully_fixed_operator_has_no_interval(recorded):
    _, bag = recorded
    truth = {**OPERATOR}
    result = identify_cli(str(bag), "--json", *[f"--fix={n}={v}" for n, v in truth.items()])
    assert result.returncode == 0, result.stderr
    doc = json.loads(result.stdout)
    assert doc["estimate"] == truth and doc["reason"] == ""
    assert all(doc["ci95"][n] == [v, v] for n, v in truth.items()), doc["ci95"]
    text = identify_cli(str(bag), *[f"--fix={n}={v}" for n, v in truth.items()]).stdout
    assert text.count("fixed") == 7 and "[" not in text.split("margins")[0], text


@pytest.mark.slow
def test_the_graphs_own_bag_gives_the_same_identification(recorded, identified, tmp_path):
    """The experiment run by the node graph and recorded by its analysis node gives the
    very answer the scheme's record gives (the graph equals the scheme bit for bit; the
    bag adds /fad/human/joint_states, which identify never reads)."""
    p, _ = recorded
    from graph_support import launch
    bag = tmp_path / "graph"
    run = launch("--scenario", "identify", "--duration", "35", "--bag", str(bag),
                 timeout=600)
    assert run.returncode == 0, run.stderr
    result = identify_cli(str(bag), "--json")
    assert result.returncode == 0, result.stderr
    from_graph, (from_scheme, _) = json.loads(result.stdout), identified
    for doc in (from_graph, from_scheme):
        doc.pop("bag"), doc.pop("plot", None)
    assert from_graph == from_scheme
    # the live margins never took the multisine's forced response for growth (before:
    # "data disagree: identified +0.610 1/s" in 77 of 91 reports of a 65 s run)
    from fad_analysis.bag.report import read_bag
    margins = read_bag(bag).margins
    driven = [values for stamp, _, values in margins if stamp * 1e-9 > p["perturb_start"] + 1]
    assert len(driven) >= 10, len(margins)
    assert not any("identified_growth_rate" in values for values in driven), driven[-1]


@pytest.mark.slow
def test_a_realtime_bag_of_the_same_samples_gives_the_same_operator(recorded, identified,
                                                                   tmp_path):
    """The record as a realtime run would stamp it (wall clock from its first state):
    the same fit, said to assume the lockstep timing."""
    p, bag = recorded
    from fad_analysis.operator.report import identify_bag
    _, t, force, y_e = bag_series(bag)
    stamps = 1_797_529_217_342_000_000 + np.round(t * 1e9).astype(np.int64)
    realtime = tmp_path / "realtime"
    write_bag(realtime, {PLANT_STATE: stamps, FORCE_SENSOR: stamps}, {**p, "mode": "realtime"},
              {PLANT_STATE: y_e, FORCE_SENSOR: force})
    doc, (lockstep, _) = identify_bag(realtime), identified
    assert doc["best_fit"] == pytest.approx(lockstep["best_fit"], rel=1e-9), doc
    assert "a realtime record: the fit assumes the lockstep timing" in doc["reason"]
