"""The K_A governor's choice, against the eigenvalues of the loop at the gain it picks."""

import pytest

from fad_analysis.theory import sampled
from fad_analysis.theory.governor import choose_gain, intersect, nearest
from fad_core.operator_schedule import OPERATOR, operator_at, parse_schedule
from fad_msgs_py.params import defaults
from fad_msgs_py.scenarios import load_scenario

SIGMA = 0.5  # 1/s


def final_operator(scenario):
    p = {**defaults(), **load_scenario(scenario)}
    return operator_at(p, parse_schedule(p["operator_schedule"]), 1e9)


PAPER = {name: defaults()[name] for name in OPERATOR}
CO_CONTRACTED = final_operator("cocontraction")
NEWCOMER = final_operator("operator_swap")


def growth(operator, gain):
    q = {**defaults(), **operator, "KA": gain}
    return sampled.growth_rate(q, 1000.0, q["d1"], q["d2"])


def test_intersect_and_nearest():
    assert intersect([(1, 5), (10, 20)], [(4, 12), (15, 30)]) == [(4, 5), (10, 12), (15, 20)]
    assert intersect([(1, 5)], [(6, 9)]) == []
    assert nearest([(1, 5), (10, 20)], 7.5) == 10  # 7.5/5 = 1.5 > 10/7.5
    assert nearest([(1, 5), (10, 20)], 7.0) == 5
    assert nearest([(1, 5), (10, 20)], 12.0) == 12.0
    assert nearest([], 3.0) is None


@pytest.mark.parametrize("operators, direction", [
    ([CO_CONTRACTED], "up"), ([NEWCOMER], "down"), ([PAPER, CO_CONTRACTED], "up")])
def test_the_gain_chosen_keeps_the_margin_for_every_operator_and_is_the_nearest(
        operators, direction):
    """The chosen gain grows at most -sigma for each operator (eigenvalues, to 1e-6), and
    0.1 % nearer the request one of them grows faster: no nearer gain would do."""
    choice = choose_gain(defaults(), operators, 125.0, (5.0, 400.0), SIGMA)
    gain = choice.gain
    assert gain is not None and (gain > 125.0 if direction == "up" else gain < 125.0), choice
    assert all(growth(op, gain) <= -SIGMA + 1e-6 for op in operators), choice
    closer = gain / 1.001 if direction == "up" else gain * 1.001
    assert max(growth(op, closer) for op in operators) > -SIGMA, choice
    assert "125 requested" in choice.reason


def test_the_request_stands_where_it_keeps_the_margin():
    choice = choose_gain(defaults(), [PAPER], 125.0, (5.0, 400.0), SIGMA)
    assert choice.gain == 125.0 and choice.reason == "" and growth(PAPER, 125.0) < -SIGMA


def test_no_gain_for_both_a_stiff_and_a_slow_operator_says_which():
    """The co-contracted arm needs K_A above about 157, the newcomer below about 61."""
    choice = choose_gain(defaults(), [CO_CONTRACTED, NEWCOMER], 125.0, (5.0, 400.0), SIGMA)
    assert choice.gain is None and choice.allowed == []
    assert "for operator 1 of 2" in choice.reason, choice.reason
