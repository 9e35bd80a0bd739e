"""The K_A governor: its choice against the eigenvalues of the loop at the gain it picks, its
decisions across updates, the bounded slew of the gain, and the scheme's per-tick hook."""

import numpy as np
import pytest

from fad_analysis.operator.arm_impedance import NAMES
from fad_analysis.operator.fit import ArmFit
from fad_analysis.operator.governor import Governor
from fad_analysis.theory import sampled
from fad_analysis.theory.governor import choose_gain, intersect, nearest
from fad_analysis.theory.scheme import run_scheme
from fad_control.gain_slew import GainSlew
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


def known(operator) -> ArmFit:
    """A fit that knows the operator exactly: its region is the operator alone."""
    zero = np.zeros((7, 7))
    return ArmFit(np.array([operator[n] for n in NAMES]), zero, zero, cost=1.0, dof=10,
                  p_value=0.5)


def test_the_governor_moves_away_at_once_and_back_only_after_the_hold():
    p = {**defaults(), "KA_min": 1.0, "KA_max": 1e4, "sigma_min": 0.5, "governor_hold": 2.0}
    governor = Governor(p)
    assert governor.first().KA == 125.0 and not governor.first().verified
    stiff = governor.decide(known(CO_CONTRACTED), 10.0)
    assert stiff.KA > 125.0 and stiff.verified
    assert growth(CO_CONTRACTED, stiff.KA) <= -0.5 + 1e-6 < growth(CO_CONTRACTED, stiff.KA / 1.001)
    # the window cannot tell: the gain in force stays
    assert governor.decide(None, 10.5, "not identifiable: ...").KA == stiff.KA
    # the paper's operator again allows the request: only after governor_hold
    assert governor.decide(known(PAPER), 11.0).KA == stiff.KA
    assert governor.decide(known(PAPER), 12.5).KA == stiff.KA
    assert governor.decide(known(PAPER), 13.0).KA == 125.0


def test_no_gain_in_the_band_is_the_safe_state_with_the_reason():
    governor = Governor({**defaults(), "KA_min": 1.0, "KA_max": 100.0, "sigma_min": 0.5})
    decision = governor.decide(known(CO_CONTRACTED), 10.0)
    assert decision.KA is None
    assert decision.reason == ("no K_A from 1 to 100 keeps a growth of -0.5 1/s for "
                               "operator 0 of 1 the estimate allows")


def test_the_slew_bounds_each_step_of_the_gain():
    slew = GainSlew({"KA_slew": 100.0, "rate": 1000.0}, 125.0)
    slew.target = 160.0
    gains = [slew.step() for _ in range(400)]
    assert np.max(np.diff([125.0, *gains])) <= 0.1 + 1e-12
    assert gains[348] == pytest.approx(159.9, abs=1e-9)  # 0.1 a tick: 35 in 0.35 s
    assert gains[351:] == [160.0] * 49  # there, exactly, once within a step


def test_the_scheme_hook_changes_nothing_unless_it_acts_and_can_end_the_run():
    p = {**defaults(), "duration": 0.5}
    plain = run_scheme(p)
    seen = []
    hooked = run_scheme(p, each_tick=lambda k, loop, series: seen.append(k) or True)
    assert seen == list(range(501))
    for name in ("y_e", "force_sensor", "motor_force", "y_h"):
        assert np.array_equal(getattr(plain, name), getattr(hooked, name))
    ended = run_scheme(p, each_tick=lambda k, loop, series: k < 200)
    assert ended.t.size == 201 and np.array_equal(ended.y_e, plain.y_e[:201])



def test_before_any_estimate_the_request_stands_clipped_to_the_band():
    governor = Governor({**defaults(), "KA_min": 150.0})
    assert governor.first().KA == 150.0 and not governor.first().verified
    held = governor.decide(None, 1.0, "not yet two whole periods")
    assert (held.KA, held.verified, held.held) == (150.0, False, True)
    assert held.reason == "holding K_A 150 (unverified): not yet two whole periods"


def test_a_window_that_holds_the_governors_own_move_is_not_used():
    p = {**defaults(), "sigma_min": 0.5, "governor_delay": 0.5, "KA_slew": 100.0}
    governor = Governor(p)
    moved = governor.decide(known(CO_CONTRACTED), 10.0, window_start=8.0)
    settled = 10.0 + 0.5 + (moved.KA - 125.0) / 100.0  # delay, then the slew
    inside = governor.decide(known(PAPER), 10.5, window_start=settled - 0.01)
    assert inside.KA == moved.KA and inside.held
    assert inside.reason == (f"holding K_A {moved.KA:g}: the window holds the gain's own "
                             f"change (settled at {settled:.3f} s)")
    # the first window wholly after it is an estimate again (here: back toward the request
    # only after governor_hold)
    after = governor.decide(known(PAPER), 13.0, window_start=settled + 0.01)
    assert after.KA == moved.KA and "nearer the request allowed for 0.0" in after.reason


def test_the_region_holds_only_operators_the_record_cannot_reject():
    """The first-order extremes are kept only where the window's cost allows them."""
    import dataclasses

    from scipy import stats

    from fad_analysis.operator.fit import cost
    from fad_analysis.operator.governor import region_of
    from fad_analysis.operator.report import fit_record
    p = {**defaults(), **load_scenario("stationary"), "perturb_rms": 20.0, "perturb_start": 3.0,
         "perturb_period": 1.0, "perturb_low_hz": 1.0, "perturb_high_hz": 20.0,
         "perturb_lines": 20, "noise_force": 0.05, "noise_position": 1e-5, "duration": 8.0,
         "KA_min": 1.0, "KA_max": 1e4, "sigma_min": SIGMA}
    run = run_scheme(p)
    record = fit_record(p, run.t[6000:8000], run.force_sensor[6000:8000], run.y_e[6000:8000],
                        drift=2)
    fit = record.fit
    # the threshold again, from the chi-square quantile: best cost + 95 % of chi2(7), in
    # the fit's scale
    scale = max(1.0, fit.cost / (fit.inflation * fit.dof))
    limit = fit.cost + scale * fit.inflation * stats.chi2.ppf(0.95, 7)
    assert fit.unrejected == pytest.approx(limit, rel=1e-12) and fit.allows(fit.theta)
    heavy = fit.theta * np.array([3.0, 1, 1, 1, 1, 1, 1])  # three times the inertia
    assert cost(heavy, record.spectra, fit.la) > limit and not fit.allows(heavy)
    # a region 100 times as wide (sigma) reaches operators the record rejects: left out
    wide = dataclasses.replace(fit, phi_covariance=fit.phi_covariance * 1e4)
    unfiltered = region_of(p, dataclasses.replace(wide, spectra=None), 125.0)
    assert len(unfiltered) == 2 and any(cost(theta, record.spectra, fit.la) > limit
                                        for theta in unfiltered)
    kept = region_of(p, wide, 125.0)
    assert len(kept) < 2 and all(cost(theta, record.spectra, fit.la) <= limit
                                 for theta in kept)
    assert len(region_of(p, fit, 125.0)) == 2  # the fit's own: near enough to be linear


def test_a_decisions_growths_from_each_others_roots_are_the_eigenvalues():
    """The governor finds each gain's growth from the last gain's dominant root (Newton,
    proved dominant) and its interval from one gradient; both equal what the eigenvalues
    give at each gain alone, for a fit of a real window (its plausible sets included)."""
    from fad_analysis.operator.governor import _Growths
    from fad_analysis.operator.margins import growth_interval
    from fad_analysis.operator.report import fit_record
    p = {**defaults(), **load_scenario("cocontraction_governed"), "duration": 8.0}
    run = run_scheme(p)
    fit = fit_record(p, run.t[6000:8000], run.force_sensor[6000:8000], run.y_e[6000:8000],
                     drift=2).fit
    assert fit.plausible.shape[0] > 0
    growths = _Growths(p, fit)
    for gain in (125.0, 140.0, 90.0, 300.0):
        at = growths.at(gain)
        assert at.growth == pytest.approx(growth(dict(zip(NAMES, fit.theta)), gain), abs=1e-9)
        assert growths.interval(gain) == pytest.approx(growth_interval(p, fit, gain), abs=1e-6)
    assert growths.near is not None and len(growths.found) == 4


def test_an_estimate_too_wide_to_verify_any_gain_cannot_tell_and_is_not_the_safe_state():
    """A stationary stiffer arm (growth -1.398 at K_A 125): one 2 s window's Fisher matrix
    was nearly singular (1 sigma of d1 49 s), its growth at 125 -1.36 +- 16.5 1/s first
    order, so no gain could be verified, while every parameter set that window cannot
    reject grows at -1.57 to -1.21 there, and the windows either side gave intervals
    0.2-0.3 wide. It is a window that cannot tell: the verified gain stands for
    governor_patience, as for an unidentifiable window, where it used to be the safe state
    (1 of 60 calibration runs of stationary operators)."""
    from fad_analysis.operator.margins import growth_interval, sampled_growth
    from fad_analysis.operator.report import fit_record
    arm = {"Gp": 2.5, "Gv": 0.4, "K": 5.0, "B": 1.1, "d1": 0.05, "d2": 0.05}
    p = {**defaults(), **load_scenario("stationary"), **arm, "pulse_force": 0.0,
         "perturb_rms": 20.0, "perturb_start": 3.0, "perturb_period": 1.0,
         "perturb_low_hz": 1.0, "perturb_high_hz": 20.0, "perturb_lines": 20,
         "noise_force": 0.05, "noise_position": 1e-5, "perturb_seed": 4, "noise_seed": 4,
         "duration": 8.001, "KA_min": 1.0, "KA_max": 1e4, "sigma_min": SIGMA,
         "governor_patience": 2.0}
    run = run_scheme(p)

    def window_fit(end):
        window = slice(end - 2000, end)
        return fit_record(p, np.arange(end - 2000, end) * 1e-3, run.force_sensor[window],
                          run.y_e[window], drift=2).fit
    told, wide = window_fit(7001), window_fit(8001)
    assert told is not None and wide is not None
    interval = growth_interval(p, wide, 125.0)
    assert interval[1] - interval[0] > 20.0  # the premise: a first-order spread gone wild
    plausible = [sampled_growth({**p, "KA": 125.0}, theta) for theta in wide.plausible]
    assert plausible and max(plausible) < -1.0
    governor = Governor(p)
    first = governor.decide(told, 7.0, window_start=5.0)
    assert (first.KA, first.verified) == (125.0, True)
    held = governor.decide(wide, 8.0, window_start=6.0)
    assert (held.KA, held.verified, held.held) == (125.0, True, True)
    assert held.reason.startswith("holding K_A 125 (verified): the estimate cannot verify "
                                  "a gain: no K_A keeps a growth of -0.5"), held.reason
    # as long as no window tells: then the safe state, saying why
    gone = governor.decide(wide, 9.5, window_start=7.5)
    assert gone.KA is None and gone.reason.startswith("the operator is not known: no "
                                                      "window has told for 2.5 s")
