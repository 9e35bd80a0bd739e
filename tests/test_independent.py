"""Independent delays: the direct-method chart, the crossing curves and the spectrum agree."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from fad_analysis.theory.characteristic import quasi_polynomial
from fad_analysis.theory.independent import crossing_curves, stability_chart
from fad_analysis.theory.paper import FIG4_POINTS
from fad_analysis.theory.spectrum import rightmost_roots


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
