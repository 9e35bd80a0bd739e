"""Shipped scenarios that build on another (`base:`): the governed variants."""

import pytest

from fad_analysis.run_page import scenario_of
from fad_msgs_py import scenarios
from fad_msgs_py.params import ParamError, defaults
from fad_msgs_py.safe_yaml import load_path
from fad_msgs_py.scenarios import load_scenario, scenario_path

GOVERNED = ["cocontraction_governed", "operator_swap_governed", "stationary_governed"]


@pytest.mark.parametrize("name", GOVERNED)
def test_a_governed_scenario_is_its_base_with_the_governor_on_top(name):
    raw = load_path(scenario_path(name))
    base, own = load_scenario(raw["base"]), load_scenario(name)
    mine = {k: v for k, v in raw.items() if k not in ("base", "description")}
    assert own == {**base, **mine} and set(base) < set(own)
    # what the runner asks of a governed run: tracking and a perturbation
    assert own["governor"] is True and own["track_every"] > 0 and own["perturb_rms"] > 0
    # a bag of it is named after it, not after its base
    assert scenario_of({**defaults(), **own}) == name


def test_a_base_that_loops_or_is_not_a_name_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(scenarios, "SCENARIO_DIR", tmp_path)
    (tmp_path / "a.yaml").write_text("base: b\nKA: 100.0\n")
    (tmp_path / "b.yaml").write_text("base: a\n")
    (tmp_path / "c.yaml").write_text("base: [a, b]\n")
    (tmp_path / "d.yaml").write_text("base: nowhere\n")
    with pytest.raises(ParamError, match=r"scenario 'a' is its own base \(via a -> b\)"):
        load_scenario("a")
    with pytest.raises(ParamError, match="base must be a scenario name"):
        load_scenario("c")
    with pytest.raises(ParamError, match="unknown scenario 'nowhere'"):
        load_scenario("d")
