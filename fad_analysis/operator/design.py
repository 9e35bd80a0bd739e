"""`fad-analysis identify --design`: what a planned experiment can tell about an operator.

For a prior operator (its J, B, K, Gp, Gv, d1, d2 among the parameters) and an experiment
(the `perturb_*`, `noise_*` and `duration` parameters), the Cramer-Rao bound: the fit's
Fisher matrix at the true parameters, from the noise-free closed-loop response (the per-tick
scheme) at the multisine's lines and the sensors' white noise carried to the spectra
(theta_h = (y_e + F_e / E) / l_a, so the force sensor's noise reaches theta_h too). The
noise the loop feeds back (the controller acting on noisy samples) is left out: the bound
is a little optimistic where that matters. The margins' spread follows as for a fit.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping

import numpy as np

from fad_analysis.operator.arm_impedance import NAMES, gains_jacobian, to_linear
from fad_analysis.operator.fit import FisherEstimate, jacobian
from fad_analysis.operator.margins import operator_margins
from fad_analysis.operator.report import finite
from fad_analysis.operator.spectra import line_spectra
from fad_analysis.theory.scheme import run_scheme
from fad_core.tick import period_ns

__all__ = ["design"]

QUIET = {"noise_force": 0.0, "noise_position": 0.0, "noise_velocity": 0.0}


def design(p: Mapping[str, Any], KA: float | None = None) -> dict[str, Any]:
    """The predicted 1 sigma of each parameter and the margins' predicted intervals."""
    force, position = p["noise_force"]**2, p["noise_position"]**2
    if not (force or position):
        raise ValueError("the design needs sensor noise (noise_force, noise_position > 0): "
                         "without it any experiment determines everything")
    run = run_scheme({**p, **QUIET})
    spectra = line_spectra({**p, **QUIET}, run.t, run.force_sensor, run.y_e)
    samples = spectra.periods * int(round(p["perturb_period"] / (period_ns(p["rate"]) * 1e-9)))
    E, la = p["E"], p["la"]
    white = samples * np.array([[force, force / (E * la)],
                                [force / (E * la), (position + force / E**2) / la**2]])
    spectra = replace(spectra, noise=np.repeat(white[None, :, :].astype(complex),
                                               spectra.frequencies.size, axis=0))
    theta = np.array([float(p[n]) for n in NAMES])
    jac = jacobian(to_linear(theta), spectra, la)
    phi_covariance = np.linalg.pinv(jac.T @ jac, rcond=1e-14)
    T = gains_jacobian(to_linear(theta))
    fit = FisherEstimate(theta, T @ phi_covariance @ T.T, phi_covariance)
    sigma = dict(zip(NAMES, map(float, fit.sigma)))
    return {"experiment": {k: p[k] for k in ("perturb_rms", "perturb_period", "perturb_low_hz",
                                             "perturb_high_hz", "perturb_lines", "duration",
                                             "noise_force", "noise_position", "KA", "rate")},
            "window_s": list(spectra.window), "lines": int(spectra.frequencies.size),
            "operator": dict(zip(NAMES, map(float, theta))), "sigma": sigma,
            "relative_sigma": {n: sigma[n] / abs(v) if v else None
                               for n, v in zip(NAMES, theta)},
            "determined": fit.determined(),
            "confounded": [list(c) for c in fit.confounded()],
            "margins": finite(operator_margins(p, fit, KA))}
