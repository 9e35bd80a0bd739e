"""The K_A governor on a lockstep graph: each decision takes effect at the tick its window
and governor_delay fix, so the run is the governed scheme's (run_governed) bit for bit."""

import numpy as np
import pytest

from fad_analysis.bag.report import analyse, read_bag
from fad_analysis.operator.governed import run_governed
from bag_support import statuses
from fad_msgs_py.names import (FORCE_SENSOR, GOVERNOR, GOVERNOR_STATUS, KA_TARGET,
                               MOTOR_FORCE)
from graph_support import launch_json

# The paper's device with a 1 s multisine from 2 s; updates every second over 2 s windows.
# sigma_min 1.5 is more decay than K_A 125 gives the paper's operator (-1.15 1/s), so the
# first estimate (window 3-5 s) moves the gain, at 5.5 s.
GOVERNED = {"perturb_rms": 20.0, "perturb_start": 2.0, "perturb_period": 1.0,
            "perturb_low_hz": 1.0, "perturb_lines": 20, "noise_force": 0.05,
            "noise_position": 1e-5, "track_every": 1.0, "track_window": 2.0,
            "governor": True, "sigma_min": 1.5, "d1": 0.04, "d2": 0.04, "zoh_lead": 2.0,
            "pipeline": 1, "duration": 6.0}


@pytest.fixture(scope="module")
def governed(tmp_path_factory):
    bag = tmp_path_factory.mktemp("governor") / "bag"
    summary = launch_json("--bag", str(bag), *[arg for k, v in GOVERNED.items()
                                               for arg in ("--set", f"{k}={v}")],
                          timeout=240.0)
    return bag, summary


def test_the_lockstep_run_is_the_governed_scheme_tick_for_tick(governed):
    bag, summary = governed
    assert "error" not in summary, summary["error"]
    data = read_bag(bag)
    reference = run_governed(data.params)
    n = int(round(data.params["duration"] * data.params["rate"]))
    assert len(data.values[MOTOR_FORCE]) == n
    for topic, series in ((MOTOR_FORCE, reference.run.motor_force),
                          (FORCE_SENSOR, reference.run.force_sensor)):
        assert np.array_equal(np.asarray(data.values[topic]), series[:n]), topic
    # the gain moved once the first window could tell, and only then
    assert reference.KA[5499] == 125.0 < reference.KA[5500] < reference.KA[-1]
    decisions = [(stamp, values[KA_TARGET]) for stamp, values in statuses(bag, GOVERNOR, GOVERNOR_STATUS)]
    assert [stamp for stamp, _ in decisions] == [k * 10**9 + 5 * 10**8 for k in range(1, 6)]
    expected = [repr(u.decision.KA) for u in reference.updates[:5]]
    assert [target for _, target in decisions] == expected
    assert float(expected[-1]) == reference.KA[-1] != 125.0
    # the bag's report lists the one change, and the true operator's growth at the new gain
    # (the bag's parameters are its truth) keeps the margin
    change, = analyse(bag, data)["governor"]
    assert (change["t_s"], change["KA_from"], change["KA"]) == (5.5, 125.0, reference.KA[-1])
    assert change["true_growth_after"] <= -1.5 + 1e-6 < change["true_growth_before"]


def test_the_run_page_draws_the_governor(governed):
    from fad_analysis.run_page import run_page
    bag, _ = governed
    page, doc = run_page(bag)
    assert doc["figures"] == ["governor", "margins", "run"]
    assert "<h2>K_A governor</h2>" in page and 'alt="the K_A governor"' in page
