"""The bag report's verdict is true: a stable run is never called unstable, however short,
and an unstable one still is. Bags of the exact per-tick scheme (no graph needed)."""

import numpy as np
import pytest

from bag_support import write_bag
from fad_analysis.bag.report import analyse
from fad_analysis.theory.scheme import run_scheme
from fad_core.tick import period_ns
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario
from fad_msgs_py.topics import FORCE_SENSOR, HUMAN_STATE, MOTOR_FORCE, PLANT_STATE


def scheme_bag(path, params: dict) -> dict:
    run = run_scheme(params)
    period = period_ns(params["rate"])
    stamps = np.arange(run.t.size, dtype=np.int64) * period
    write_bag(path, {PLANT_STATE: stamps, FORCE_SENSOR: stamps, MOTOR_FORCE: stamps,
                     HUMAN_STATE: stamps},
              params, {PLANT_STATE: run.y_e, FORCE_SENSOR: run.force_sensor,
                       MOTOR_FORCE: run.motor_force, HUMAN_STATE: run.y_h})
    return analyse(path)


@pytest.mark.parametrize("duration", [0.4, 2.2, 3.0])
def test_a_short_stable_run_is_not_called_unstable(tmp_path, duration):
    """Before, 0.4, 2.2 and 3 s paper runs read +32.5, +1.13 and +1.88 1/s: the lift's
    transient taken for free growth. Now: not enough quiet data, and no number."""
    params = {**defaults(), **load_scenario("paper"), "duration": duration}
    report = scheme_bag(tmp_path / "short", params)
    assert report["predicted"]["sampled"]["stable"]
    assert report["verdict"]["observed"] is None, report["verdict"]
    assert report["identified"]["growth_rate"] is None
    assert "not enough data where the input is quiet" in report["verdict"]["summary"]


def test_a_long_stable_run_is_identified_stable_at_its_predicted_rate(tmp_path):
    params = {**defaults(), **load_scenario("paper"), "duration": 8.0}
    report = scheme_bag(tmp_path / "long", params)
    predicted = report["predicted"]["sampled"]["growth_rate"]
    identified = report["identified"]
    assert report["verdict"]["observed"] == "stable", report["verdict"]
    assert abs(identified["growth_rate"] - predicted) <= max(0.1 * abs(predicted), 0.05)
    low, high = identified["growth_rate_range"]
    assert low <= identified["growth_rate"] <= high and high < 0
    assert identified["from_s"] == params["lift_start"] + params["lift_duration"]


# p1 (d2 alone, 28 s on a slow day), p4, p6, p8 (d1 = 0.6 s: 12-28 s each) and p5 (12 s;
# growing at 0.03 1/s, unstable as p2 and p7 are) only in `make test-all`
@pytest.mark.parametrize("point", ["p2", "p3", "p7"] + [
    pytest.param(point, marks=pytest.mark.slow) for point in ("p1", "p4", "p5", "p6", "p8")])
def test_every_fig4_point_is_observed_as_the_sampled_analysis_predicts(tmp_path, point):
    """The unstable points are still called unstable (p7: stable in continuous time, it
    grows at 1 kHz on the same-tick loop), the stable ones stable, each at its rate."""
    params = {**defaults(), **load_scenario(f"fig4_{point}"), "duration": 8.0}
    report = scheme_bag(tmp_path / point, params)
    verdict, sampled = report["verdict"], report["predicted"]["sampled"]
    assert verdict["observed"] == verdict["predicted_sampled"], verdict["summary"]
    tolerance = max(0.1 * abs(sampled["growth_rate"]), 0.05)
    assert abs(report["identified"]["growth_rate"] - sampled["growth_rate"]) <= tolerance
    if point == "p7":
        assert verdict["observed"] == "unstable" and sampled["stable"] is False
        assert "sampling at 1000 Hz changes the verdict" in verdict["summary"]


def test_a_long_record_is_fitted_with_a_bounded_pencil():
    """A minute of 1 kHz force (15 000 samples decimated): the matrix pencil, its length
    capped (with n / 3 the report took 226 s and 2.2 GB), still finds a known mode."""
    from fad_analysis.theory.identify import MAX_PENCIL, dominant_mode
    h = 1e-3
    t = np.arange(60_000) * h
    y = np.exp(-1.15 * t) * np.cos(2 * np.pi * 12.4 * t) + 0.3 * np.exp(-8.0 * t)
    mode = dominant_mode(y, h)
    assert 60_000 // 4 // 3 > MAX_PENCIL  # the cap is what this record meets
    assert mode.frequency_hz == pytest.approx(12.4, rel=1e-6)
    assert mode.growth_rate == pytest.approx(-1.15, rel=1e-6)


def test_a_perturbed_run_is_not_read_for_free_growth(tmp_path):
    """The `identify` experiment's multisine drives the loop to the end: a forced response
    (before, a 60 s record read `observed unstable (+0.0035 1/s)` against a stable
    prediction). The report says so and where to read the operator instead."""
    params = {**defaults(), **load_scenario("identify"), "duration": 8.0}
    report = scheme_bag(tmp_path / "perturbed", params)
    assert report["verdict"]["observed"] is None, report["verdict"]
    assert report["identified"]["growth_rate"] is None
    summary = report["verdict"]["summary"]
    assert "a perturbed run" in summary and "fad-analysis identify" in summary, summary
