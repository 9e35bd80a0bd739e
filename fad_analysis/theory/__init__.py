"""The theory of the human arm and the FAD: numpy and scipy only, no ROS.

Model and characteristic equation
    quasi_polynomial, state_space, zero_delay_coefficients    (characteristic)
Without delays
    routh, routh_array                                           (routh)
One delay, or both equal
    crossing_frequencies, delay_sweep                            (single_delay)
    rekasius_crossings, hurwitz_minor                            (rekasius)
    equal_delay, critical_delays                                 (equal_delay)
Independent delays d1, d2
    crossing_curves, stability_chart, row_crossings              (independent)
The spectrum
    rightmost_roots, chebyshev_nodes                             (spectrum)
The loop as the graph samples it
    sampled_stability, transition_matrix, growth_rate, min_stable_rate, max_stable_gain,
    sampled_critical_delay, unstable_count_winding               (sampled)
    run_scheme                                                   (scheme: the per-tick run)
Continuous reference run, modes from data, margins
    simulate                                                     (simulate)
    matrix_pencil, dominant_mode                                 (identify)
    margins, ray_margin, safe_hold, one_tick_late, verdict       (margins)
The paper's numbers
    FIG4_POINTS, PAPER_EQUAL_DELAY                               (paper)

Each name is importable from here or from `fad_analysis`; the modules load on first use.
"""

from __future__ import annotations

import importlib

_MODULES = ("characteristic", "routh", "single_delay", "rekasius", "equal_delay",
            "independent", "spectrum", "sampled", "scheme", "simulate", "identify",
            "margins", "paper")


def _home() -> dict[str, str]:
    """Public name -> its module, read from each module's __all__ without importing it."""
    import ast
    from pathlib import Path
    names = {}
    for module in _MODULES:
        tree = ast.parse((Path(__file__).parent / f"{module}.py").read_text())
        for node in tree.body:
            if isinstance(node, ast.Assign) and any(
                    isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
                names.update({n: module for n in ast.literal_eval(node.value)})
    return names


_HOME = _home()
__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name in _HOME:
        return getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__ + list(_MODULES)
