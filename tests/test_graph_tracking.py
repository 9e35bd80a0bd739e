"""The live operator estimate of a lockstep graph (track_every): each update is what the
tracker makes of the scheme's record over the same window, so two runs give the same."""

import json

import numpy as np
import pytest

from fad_analysis.operator.tracking import track
from fad_analysis.theory.sampled import sampled_stability
from fad_analysis.theory.scheme import run_scheme
from fad_msgs_py.names import DIAGNOSTICS, OPERATOR_ESTIMATE, OPERATOR_JSON, OPERATOR_STATUS
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario
from bag_support import statuses
from graph_support import launch_json

# a multisine of 2 s periods from 1 s, sensor noise; an update every 4 s over 4 s
EXPERIMENT = {"perturb_rms": 20.0, "perturb_start": 1.0, "perturb_period": 2.0,
              "noise_force": 0.05, "noise_position": 1e-5, "track_every": 4.0,
              "track_window": 4.0, "duration": 10.0}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    bag = tmp_path_factory.mktemp("tracking") / "bag"
    launch_json("--scenario", "paper", "--bag", str(bag),
                *[arg for k, v in EXPERIMENT.items() for arg in ("--set", f"{k}={v}")],
                timeout=240.0)
    return bag


@pytest.mark.slow  # 53-57 s of a worker: CI reached 356 s of its 6 minutes (2026-12-24)
def test_each_update_is_the_trackers_answer_for_its_window(recorded):
    updates = statuses(recorded, OPERATOR_ESTIMATE, OPERATOR_STATUS)
    assert [stamp for stamp, _ in updates] == [4 * 10**9, 8 * 10**9]  # the windows' ends
    p = {**defaults(), **load_scenario("paper"), **EXPERIMENT}
    scheme = run_scheme(p)  # the lockstep graph publishes exactly the scheme's samples
    t = np.arange(scheme.t.size, dtype=np.int64) * 1_000_000 * 1e-9  # from the stamps
    docs = []
    for stamp, values in updates:
        doc = json.loads(values[OPERATOR_JSON])
        end = doc["tick"] + 1
        expected = track(p, t[:end], scheme.force_sensor[:end], scheme.y_e[:end], p["KA"])
        assert doc == json.loads(json.dumps({**expected, "tick": doc["tick"]}))
        docs.append(doc)
    assert not docs[0]["identifiable"] and "two whole periods" in docs[0]["reason"]
    assert docs[1]["identifiable"] and docs[1]["window_s"] == [4.001, 8.0]
    # the paper's operator's true growth, by the transition matrix, is in the interval
    truth = sampled_stability(p, p["rate"], p["d1"], p["d2"]).growth_rate
    low, high = docs[1]["margins"]["ci95"]["sampled_growth_rate"]
    assert low <= truth <= high
    # the same updates on /diagnostics, for rqt and `ros2 topic echo /diagnostics`; the
    # bag has them as its own reader got them: not the last, published as the bag closes
    on_diagnostics = [v[OPERATOR_JSON] for _, v in statuses(recorded, DIAGNOSTICS, OPERATOR_STATUS)]
    assert on_diagnostics and on_diagnostics == [v[OPERATOR_JSON] for _, v in
                                                 updates][:len(on_diagnostics)]
