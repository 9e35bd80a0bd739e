"""Independent delays: the direct-method chart, the crossing curves and the spectrum agree."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_analysis.theory.characteristic import quasi_polynomial
from fad_analysis.theory.independent import crossing_curves, row_crossings, stability_chart
from fad_analysis.theory.paper import FIG4_POINTS
from fad_analysis.theory.spectrum import frequency_bound, rightmost_roots


@pytest.fixture(scope="module")
def chart():
    from fad_msgs_py.params import defaults
    return stability_chart(defaults(), 0.8, 0.45, 41, 31)


def test_chart_matches_spectral_method_on_a_grid(paper, chart):
    disagreements = []
    for i in range(0, chart.d2.size, 5):  # 49 points of the 41 x 31 chart (121: 22 s)
        for j in range(0, chart.d1.size, 6):
            spectrum = rightmost_roots(paper, chart.d1[j], chart.d2[i], count=8)
            if abs(spectrum.spectral_abscissa) < 1e-3:
                continue  # on a crossing curve: the grid point is marginal
            if spectrum.unstable_count() != chart.unstable[i, j]:
                disagreements.append((chart.d1[j], chart.d2[i]))
    assert disagreements == []


def test_chart_origin_is_stable_and_has_unstable_regions(chart):
    assert chart.unstable[0, 0] == 0
    assert {0, 2, 4} <= set(np.unique(chart.unstable))


def test_crossing_curve_points_are_roots_on_the_imaginary_axis(paper):
    q = quasi_polynomial(paper)
    curves = crossing_curves(paper, 0.8, 0.45)
    points = np.concatenate([b[~np.isnan(b[:, 0])] for b in curves.branches])
    assert len(points) > 500
    for d1, d2, w in points[:: max(1, len(points) // 200)]:
        residual = abs(q(1j * w, d1, d2))
        assert residual < 1e-7 * abs(np.polyval(q.a, 1j * w))


def test_equal_delay_critical_point_lies_on_a_crossing_curve(paper):
    curves = crossing_curves(paper, 0.8, 0.45, samples=20000)
    points = np.concatenate([b[~np.isnan(b[:, 0])] for b in curves.branches])
    nearest = np.min(np.hypot(points[:, 0] - 0.159933, points[:, 1] - 0.159933))
    assert nearest < 2e-3


def test_fig4_points_verdicts_by_two_methods(paper):
    chart = stability_chart(paper, 0.8, 0.45, 801, 451)
    for name, (d1, d2) in FIG4_POINTS.items():
        if name == "p0":
            continue  # on the boundary by construction
        i, j = int(round(d2 / 0.001)), int(round(d1 / 0.001))
        assert_allclose((chart.d1[j], chart.d2[i]), (d1, d2), atol=1e-12)
        assert rightmost_roots(paper, d1, d2).unstable_count() == chart.unstable[i, j], name


def test_ray_margin_brackets_a_sign_change_of_the_abscissa(paper):
    from fad_analysis.theory.margins import ray_margin
    for name, (d1, d2) in FIG4_POINTS.items():
        m = ray_margin(paper, d1, d2)
        before = rightmost_roots(paper, 0.995 * m * d1, 0.995 * m * d2).spectral_abscissa
        after = rightmost_roots(paper, 1.005 * m * d1, 1.005 * m * d2).spectral_abscissa
        assert before * after < 0, name
    assert_allclose(ray_margin(paper, 0.04, 0.04), 0.159933 / 0.04, rtol=1e-3)


def drawn_segments(curves) -> np.ndarray:
    """Every segment a plot draws: rows (d1a, d2a, wa, d1b, d2b, wb), NaN gaps left out."""
    pairs = [np.hstack([b[:-1], b[1:]]) for b in curves.branches]
    segments = np.concatenate(pairs)
    return segments[np.all(np.isfinite(segments), axis=1)]


@pytest.mark.parametrize("gain", [60.0, 125.0, 200.0])
def test_every_drawn_segment_lies_on_a_crossing_curve(paper, gain):
    """Its midpoint is a root on the imaginary axis (to 1e-3 of the terms' size), or it is
    shorter than 1 ms. The curves once joined two points across a 2 pi / w wrap of d1: a
    false line along d2 = 0.189 s from d1 = 0 to 0.476 s (residual 0.35 at its middle)."""
    p = {**paper, "KA": gain}
    q = quasi_polynomial(p)
    segments = drawn_segments(crossing_curves(p, 0.8, 0.45))
    assert len(segments) > 300
    middle = (segments[:, :3] + segments[:, 3:]) / 2
    s = 1j * middle[:, 2]
    size = sum(np.abs(np.polyval(poly, s)) for poly in (q.a, q.b, q.c))
    residual = np.abs([q(si, d1, d2) for si, d1, d2 in zip(s, middle[:, 0], middle[:, 1])])
    length = np.hypot(segments[:, 3] - segments[:, 0], segments[:, 4] - segments[:, 1])
    assert np.all((residual < 1e-3 * size) | (length < 1e-3))


def test_mirror_branches_meet_at_every_fold(paper):
    """Where the phasor triangle degenerates, the two mirror branches end at the same
    point: every branch end inside the window is another branch's end (no gaps)."""
    ends = np.array([b[i, :2] for b in crossing_curves(paper, 0.8, 0.45).branches
                     for i in (0, -1) if np.isfinite(b[i, 0])])
    assert len(ends) >= 4
    distance = np.hypot(*(ends[:, None, :] - ends[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(distance, np.inf)
    assert np.all(distance.min(axis=1) < 1e-9)


def crossings_between(segments: np.ndarray, level: float, axis: int, grid: np.ndarray
                      ) -> np.ndarray:
    """How many drawn segments cross the line {axis'th delay = level} between each pair
    of neighbouring grid values of the other delay."""
    other = 1 - axis
    a, b = segments[:, axis] - level, segments[:, 3 + axis] - level
    cut = a * b < 0
    t = a[cut] / (a[cut] - b[cut])
    where = segments[cut, other] + t * (segments[cut, 3 + other] - segments[cut, other])
    return np.histogram(where, bins=grid)[0]


def test_the_curves_separate_exactly_the_chart_cells_whose_counts_differ(paper, chart):
    """Two neighbouring chart points (in d1 or in d2) have different unstable counts if a
    drawn curve passes between them once (a count changes by 2), and equal ones if none
    does; twice, near a fold, either. Not along the window's edges, which a curve inside
    it cannot cross."""
    segments = drawn_segments(crossing_curves(paper, 0.8, 0.45))
    seen = {0: 0, 1: 0, 2: 0}
    for axis, lines, grid, counts in ((1, chart.d2, chart.d1, chart.unstable),
                                      (0, chart.d1, chart.d2, chart.unstable.T)):
        for k in range(1, len(lines) - 1):
            cuts = crossings_between(segments, lines[k], axis, grid)
            differ = np.diff(counts[k]) != 0
            assert not np.any(differ & (cuts == 0)), (axis, lines[k], counts[k], cuts)
            assert np.all(differ[cuts == 1]), (axis, lines[k], counts[k], cuts)
            for n in seen:
                seen[n] += int(np.sum(np.minimum(cuts, 2) == n))
    assert seen[0] > 2000 and seen[1] > 40  # the test saw both kinds


@pytest.mark.parametrize("d2", [0.05, 0.15, 0.19, 0.315, 0.4])
def test_the_drawn_curves_cross_a_row_where_the_direct_method_does(paper, d2):
    """Where the drawn curves cross the row d2 = const is where the chart's single-delay
    sweep along d1 (|p(jw)| = |b(jw)|, an independent derivation) puts a crossing."""
    q = quasi_polynomial(paper)
    segments = drawn_segments(crossing_curves(paper, 0.8, 0.45))
    a, b = segments[:, 1] - d2, segments[:, 4] - d2
    cut = a * b < 0
    t = a[cut] / (a[cut] - b[cut])
    drawn = np.sort(segments[cut, 0] + t * (segments[cut, 3] - segments[cut, 0]))
    direct = [d1 for d1, _, _ in row_crossings(q, d2, 0.8, frequency_bound(paper))]
    assert len(drawn) == len(direct) and len(direct) >= 1, (drawn, direct)
    assert_allclose(drawn, direct, atol=2e-4)
