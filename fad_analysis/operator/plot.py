"""`fad-analysis identify --plot`: the measured arm impedance beside the fitted model."""

from __future__ import annotations

import numpy as np

from fad_analysis.operator.arm_impedance import NAMES, measured_impedance
from fad_analysis.operator.fit import error_variance
from fad_analysis.operator.report import Identification

__all__ = ["plot_identification"]


def plot_identification(found: Identification, path):
    """Magnitude and phase of -la F_e / theta_h at the lines (with 95 % bars from the
    measured noise), the fitted model, the coherence and the normalised residuals, from
    the line spectra the identification fitted. `path`: a file name or a binary file (the
    run page's); returned as given."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    doc, p, spectra = found.doc, found.params, found.spectra
    theta = np.array([doc["best_fit"][n] for n in NAMES])
    la = p["la"]
    measured = -la * spectra.force / spectra.theta
    model = measured_impedance(theta, spectra.s, spectra.h, spectra.lag_ticks)
    spread = np.sqrt(error_variance(spectra, model, la)) / np.abs(spectra.theta)  # 1 sigma of Z
    residual = np.abs(la * spectra.force + model * spectra.theta) / np.sqrt(
        error_variance(spectra, model, la))
    f = spectra.frequencies
    fig, axes = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    axes[0].errorbar(f, np.abs(measured), yerr=1.96 * spread, fmt="o", ms=3, label="measured")
    axes[0].loglog(f, np.abs(model), label="fitted arm")
    axes[0].set_ylabel("|Z| (N m/rad)")
    axes[0].legend()
    axes[1].semilogx(f, np.degrees(np.unwrap(np.angle(measured))), "o", ms=3)
    axes[1].semilogx(f, np.degrees(np.unwrap(np.angle(model))))
    axes[1].set_ylabel("phase (deg)")
    axes[2].semilogx(f, spectra.coherence(), "o", ms=3)
    axes[2].set_ylabel("coherence")
    axes[2].set_ylim(0, 1.05)
    axes[3].semilogx(f, residual, "o", ms=3)
    axes[3].set_ylabel("|residual| / sigma")
    axes[3].set_xlabel("frequency (Hz)")
    estimate = ", ".join(f"{n} = {v:.3g}" if v is not None else f"{n} = ?"
                         for n, v in doc["estimate"].items())
    fig.suptitle(f"arm impedance: {estimate}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=120)
    plt.close(fig)
    return path
