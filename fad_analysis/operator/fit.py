"""Fit the arm's impedance to the line spectra: a global grid over the delays, then the
sample maximum-likelihood refinement, its covariance and what the data cannot separate.

The equation error at line i, e_i = la F_i + Z_m(s_i) Theta_i (`arm_impedance`), has the
variance v_i = [la, Z_m] C_i [la, Z_m]^H from the measured noise covariance C_i of the two
spectra there; sum |e_i|^2 / v_i is the sample maximum-likelihood cost of Pintelon and
Schoukens ("System Identification: A Frequency Domain Approach", 2012, ch. 10): consistent
with noise on both the force and the position, and chi-square with 2 lines - 7 degrees of
freedom at the truth, which is the fit's residual test. For fixed delays Z_m is linear in
(J, B, K, K Gp, K Gv), so the whole (d1, d2) grid is solved in closed form (weights at the
nonparametric impedance); every local minimum of that grid is refined, so a wrong phase
wrap of a delay is never returned silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize, stats

from fad_analysis.operator.arm_impedance import (NAMES, from_linear, gains_jacobian,
                                                 linear_jacobian, measured_impedance,
                                                 regressors, to_linear)
from fad_analysis.operator.spectra import NEIGHBOURS, LineSpectra

__all__ = ["ArmFit", "FisherEstimate", "fit_arm", "cost", "error_variance", "jacobian",
           "LOWER", "UPPER", "GRID_DELAYS"]

LOWER = np.array([1e-4, 0.0, 1e-3, 0.0, 0.0, 0.0, 0.0])  # of theta, as the parameter table
UPPER = np.array([100.0, 1e4, 1e5, 1e3, 100.0, 0.5, 0.5])
PHI_LOWER = LOWER.copy()  # of (J, B, K, K Gp, K Gv, d1, d2)
PHI_UPPER = np.array([100.0, 1e4, 1e5, 1e6, 1e6, 0.5, 0.5])
GRID_DELAYS = np.arange(0.0, 0.2501, 0.002)  # s: the grid over d1 and over d2
STARTS = 6  # grid minima refined
PLAUSIBLE = 24  # parameter sets the intervals are widened to hold
# a parameter is determined when its 1 sigma is within these (relative for the gains)
DETERMINED_RELATIVE, DETERMINED_DELAY = 0.15, 0.003
CONFOUNDED_CORRELATION = 0.95


@dataclass(frozen=True)
class FisherEstimate:
    """Parameters and their first-order covariance: a fit's, or a planned experiment's
    Cramer-Rao bound at a prior operator (`design`). What the margins' spread needs."""

    theta: np.ndarray  # J, B, K, Gp, Gv, d1, d2
    covariance: np.ndarray  # 7 x 7 of theta (first order)
    phi_covariance: np.ndarray  # the same of (J, B, K, K Gp, K Gv, d1, d2)

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def determined(self) -> dict[str, bool]:
        """Per parameter: is its 1 sigma small enough to call the value an estimate?"""
        out = {}
        for i, name in enumerate(NAMES):
            if name.startswith("d"):
                out[name] = bool(self.sigma[i] <= DETERMINED_DELAY)
            else:
                out[name] = bool(self.sigma[i] <= DETERMINED_RELATIVE * abs(self.theta[i]))
        return out

    def correlation(self) -> np.ndarray:
        sigma = np.where(self.sigma > 0, self.sigma, 1.0)
        return self.covariance / np.outer(sigma, sigma)

    def fits(self) -> tuple[FisherEstimate, ...]:
        """The fits whose Fisher matrices `confounded` reads."""
        return (self,)

    def confounded(self, determined: dict[str, bool] | None = None
                   ) -> list[tuple[str, str, float]]:
        """Pairs the data move together (|correlation| > 0.95) at this fit or at a rival
        minimum, each with its strongest correlation, one of them not `determined`
        (default: by each fit's own Fisher matrix): (name, name, correlation). A best fit
        on a bound alone would hide them: at G_p = 0 the paper's equal-delay operator's d1
        has no effect, while the rival near the truth shows d1 with G_v (-0.99)."""
        strongest: dict[tuple[int, int], float] = {}
        for estimate in self.fits():
            rho = estimate.correlation()
            ok = estimate.determined() if determined is None else determined
            for i in range(7):
                for j in range(i + 1, 7):
                    if abs(rho[i, j]) > max(CONFOUNDED_CORRELATION,
                                            abs(strongest.get((i, j), 0.0))) \
                            and not (ok[NAMES[i]] and ok[NAMES[j]]):
                        strongest[i, j] = float(rho[i, j])
        return [(NAMES[i], NAMES[j], rho) for (i, j), rho in sorted(strongest.items())]


@dataclass(frozen=True)
class ArmFit(FisherEstimate):
    """The best fit of a record: its covariance scaled by max(1, cost / mean), the
    residual test, and the other parameter sets the record cannot reject."""

    cost: float  # sum |e|^2 / v at theta
    dof: int
    p_value: float  # of the cost under chi2(dof)
    alternatives: list = field(default_factory=list)  # (theta, cost) of other minima
    la: float = 0.0
    inflation: float = 1.0  # the cost's mean over its dof at the truth
    plausible: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))  # `_plausible`
    rivals: tuple = ()  # FisherEstimate of each other refined minimum the record cannot reject
    unrejected: float = math.inf  # the largest cost the record cannot reject (95 %)
    spectra: LineSpectra | None = None  # what was fitted

    def fits(self) -> tuple[FisherEstimate, ...]:
        return (self, *self.rivals)

    def allows(self, theta: np.ndarray) -> bool:
        """Whether the record cannot reject the parameter set `theta`: its cost within the
        chi-square 95 % quantile of 7 dof of the best, as for `plausible`. True where the
        fit has no record."""
        return self.spectra is None or cost(theta, self.spectra, self.la) <= self.unrejected


def error_variance(spectra: LineSpectra, z: np.ndarray, la: float) -> np.ndarray:
    c = spectra.noise
    return (la**2 * c[:, 0, 0].real + 2 * la * np.real(z * c[:, 1, 0])
            + np.abs(z)**2 * c[:, 1, 1].real)


def _residuals(theta: np.ndarray, spectra: LineSpectra, la: float) -> np.ndarray:
    z = measured_impedance(theta, spectra.s, spectra.h, spectra.lag_ticks)
    e = la * spectra.force + z * spectra.theta
    scale = np.sqrt(2.0 / error_variance(spectra, z, la))
    return np.concatenate([e.real * scale, e.imag * scale])


def jacobian(phi: np.ndarray, spectra: LineSpectra, la: float) -> np.ndarray:
    """d residuals / d phi with the weights held (the Gauss-Newton Fisher matrix)."""
    z = measured_impedance(from_linear(phi), spectra.s, spectra.h, spectra.lag_ticks)
    de = linear_jacobian(phi, spectra.s, spectra.h, spectra.lag_ticks) * spectra.theta[:, None]
    scale = np.sqrt(2.0 / error_variance(spectra, z, la))[:, None]
    return np.concatenate([de.real * scale, de.imag * scale])


def cost(theta, spectra: LineSpectra, la: float):
    """The sample maximum-likelihood cost at `theta`, or at each row of an n x 7 one."""
    z = measured_impedance(theta, spectra.s, spectra.h, spectra.lag_ticks)
    e = la * spectra.force + z * spectra.theta
    total = 2.0 * np.sum(np.abs(e)**2 / error_variance(spectra, z, la), axis=-1)
    return float(total) if np.ndim(total) == 0 else total


def _grid(spectra: LineSpectra, la: float, delays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cost and linear parameters (J, B, K, K Gp, K Gv) at every (d1, d2) of the grid."""
    nonparametric = -la * spectra.force / spectra.theta
    w = 1.0 / error_variance(spectra, nonparametric, la)
    fixed, position, velocity = regressors(spectra.s, spectra.h, spectra.lag_ticks,
                                           delays, delays)
    a = fixed * spectra.theta[:, None]  # lines x 3
    b1 = position * spectra.theta  # n x lines
    b2 = velocity * spectra.theta
    y = -la * spectra.force

    def inner(x, v):  # Re sum w conj(x) v over the lines (the last axis)
        return np.real(np.einsum("...i,...i->...", np.conj(x) * w, v))

    n = delays.size
    gram = np.empty((n, n, 5, 5))
    gram[:, :, :3, :3] = np.real((np.conj(a) * w[:, None]).T @ a)
    g13 = np.real(b1.conj() * w @ a)  # n x 3: <b1, a>
    g23 = np.real(b2.conj() * w @ a)
    gram[:, :, 3, :3] = gram[:, :, :3, 3] = g13[:, None, :]
    gram[:, :, 4, :3] = gram[:, :, :3, 4] = g23[None, :, :]
    gram[:, :, 3, 3] = inner(b1, b1)[:, None]
    gram[:, :, 4, 4] = inner(b2, b2)[None, :]
    gram[:, :, 3, 4] = gram[:, :, 4, 3] = np.real((b1.conj() * w) @ b2.T)
    rhs = np.empty((n, n, 5))
    rhs[:, :, :3] = inner(a.T, y)
    rhs[:, :, 3] = inner(b1, y)[:, None]
    rhs[:, :, 4] = inner(b2, y)[None, :]
    ridge = 1e-12 * np.trace(gram, axis1=2, axis2=3)[..., None, None] * np.eye(5)
    beta = np.linalg.solve(gram + ridge, rhs[..., None])[..., 0]
    costs = 2.0 * (inner(y, y) - np.einsum("...i,...i->...", rhs, beta))
    return costs, beta


def _grid_minima(costs: np.ndarray, count: int) -> list[tuple[int, int]]:
    padded = np.pad(costs, 1, constant_values=np.inf)
    centre = padded[1:-1, 1:-1]
    local = np.ones_like(centre, dtype=bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                local &= centre <= padded[1 + di:padded.shape[0] - 1 + di,
                                          1 + dj:padded.shape[1] - 1 + dj]
    found = np.argwhere(local)
    order = np.argsort(costs[local])[:count]
    return [tuple(found[k]) for k in order]


def _start(beta: np.ndarray, d1: float, d2: float) -> np.ndarray:
    phi = np.array([*beta, d1, d2])
    return np.clip(phi, PHI_LOWER + 1e-9, PHI_UPPER - 1e-9)


def _refine(phi0: np.ndarray, spectra: LineSpectra, la: float, fixed: dict[str, float],
            free: np.ndarray, gains_fixed: bool) -> tuple[np.ndarray, float]:
    """(theta, cost) of the local minimum from a grid point. In (J, B, K, K Gp, K Gv, d1,
    d2), or in theta when a gain is held (then it is a coordinate to hold)."""
    if gains_fixed:
        start = np.clip(from_linear(phi0), LOWER + 1e-9, UPPER - 1e-9)
        low, high, to_theta = LOWER, UPPER, (lambda x: x)
    else:
        start, low, high, to_theta = phi0, PHI_LOWER, PHI_UPPER, from_linear
    for name, value in fixed.items():  # J, B, K and the delays are both coordinates
        start[NAMES.index(name)] = value

    def full(x):
        point = start.copy()
        point[free] = x
        return point

    def jac(x):
        point = full(x)
        if gains_fixed:
            phi = to_linear(point)
            return (jacobian(phi, spectra, la) @ np.linalg.inv(gains_jacobian(phi)))[:, free]
        return jacobian(point, spectra, la)[:, free]
    result = optimize.least_squares(
        lambda x: _residuals(to_theta(full(x)), spectra, la), start[free], jac=jac,
        bounds=(low[free], high[free]), x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12,
        max_nfev=200)
    return to_theta(full(result.x)), 2.0 * result.cost


def _covariances(theta: np.ndarray, spectra: LineSpectra, la: float, free: np.ndarray,
                 gains_fixed: bool, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(of theta, of phi) from the Gauss-Newton Fisher matrix of the free coordinates."""
    phi = to_linear(theta)
    T = gains_jacobian(phi)
    jac_phi = jacobian(phi, spectra, la)
    basis = jac_phi @ np.linalg.inv(T) if gains_fixed else jac_phi
    inner = np.zeros((7, 7))
    inner[np.ix_(free, free)] = scale * np.linalg.pinv(basis[:, free].T @ basis[:, free],
                                                       rcond=1e-14)
    if gains_fixed:
        return inner, np.linalg.inv(T) @ inner @ np.linalg.inv(T).T
    return T @ inner @ T.T, inner


def fit_arm(spectra: LineSpectra, la: float, fixed: dict[str, float] | None = None) -> ArmFit:
    """The best fit of the seven parameters, those in `fixed` held at their values."""
    fixed = dict(fixed or {})
    gains_fixed = bool({"Gp", "Gv"} & set(fixed))
    free = np.array([name not in fixed for name in NAMES])
    costs, beta = _grid(spectra, la, GRID_DELAYS)
    solutions = sorted((_refine(_start(beta[i, j], GRID_DELAYS[i], GRID_DELAYS[j]), spectra,
                                la, fixed, free, gains_fixed)
                        for i, j in _grid_minima(costs, STARTS)), key=lambda s: s[1])
    theta, best = solutions[0]
    dof = 2 * spectra.frequencies.size - int(free.sum())
    # each term's variance is estimated from NEIGHBOURS complex bins, so a term is
    # 2 F(2, 2 NEIGHBOURS) rather than chi2(2): its mean is larger by M / (M - 1)
    inflation = NEIGHBOURS / (NEIGHBOURS - 1.0)
    scale = max(1.0, best / (inflation * max(dof, 1)))
    covariance, phi_covariance = _covariances(theta, spectra, la, free, gains_fixed, scale)
    # another minimum is a rival only outside the best one's confidence region: points
    # along a valley the data do not pin down (equal delays) are the same answer
    sigma = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    apart = np.maximum(3.0 * sigma[5:], DETERMINED_DELAY)
    distinct = [(t, c) for t, c in solutions[1:] if np.any(np.abs(t[5:] - theta[5:]) > apart)]
    p_value = float(stats.chi2.sf(best / inflation, max(dof, 1)))
    unrejected = best + scale * inflation * stats.chi2.ppf(0.95, 7)
    rivals = tuple(FisherEstimate(t, *_covariances(t, spectra, la, free, gains_fixed, scale))
                   for t, c in solutions[1:]
                   if c <= unrejected and np.all((t >= LOWER) & (t <= UPPER)))
    return ArmFit(theta, covariance, phi_covariance, cost=best, dof=dof, p_value=p_value,
                  alternatives=distinct, la=la, inflation=inflation,
                  plausible=_plausible(costs, beta, [t for t, c in solutions
                                                     if c <= unrejected],
                                       scale * inflation, bool(fixed)), rivals=rivals,
                  unrejected=unrejected, spectra=spectra)


def _plausible(costs: np.ndarray, beta: np.ndarray, refined: list, scale: float,
               held: bool = False, count: int = PLAUSIBLE) -> np.ndarray:
    """Parameter sets the record cannot reject: the grid's closed-form fits whose cost is
    within the chi-square 95 % quantile of 7 dof of the grid's best (physical ones only),
    and the refined minima within it of the best (`refined`, chosen so by `fit_arm`: every
    refined minimum, whatever its cost, had let a 2 s window "allow" K = 2431 N m/rad and
    J = 0.39 kg m^2, and a governor find no gain); at most `count`, the extremes of each
    delay first. Where the best fit sits on a bound (Gp = 0) or in a curved valley, its
    Fisher matrix knows nothing of the far side; these sets do, and the intervals are
    widened to hold them.
    `held`: some parameters are fixed; the grid's fits, free in all seven, are not among
    the sets that hold them, and only the refined minima (which do) are."""
    refined = [t for t in refined if np.all((t >= LOWER) & (t <= UPPER))]
    if held:
        return np.array(refined) if refined else np.zeros((0, 7))
    threshold = costs.min() + scale * stats.chi2.ppf(0.95, 7)
    i, j = np.nonzero(costs <= threshold)
    b = beta[i, j]
    ok = (b[:, 0] > 0) & (b[:, 1] >= 0) & (b[:, 2] > 0) & (b[:, 3] >= 0) & (b[:, 4] >= 0)
    phi = np.column_stack([b[ok], GRID_DELAYS[i[ok]], GRID_DELAYS[j[ok]]])
    theta = from_linear(phi) if phi.size else np.zeros((0, 7))
    theta = theta[np.all((theta >= LOWER) & (theta <= UPPER), axis=1)]
    if theta.shape[0] > count:
        d1, d2 = theta[:, 5], theta[:, 6]
        extremes = {int(np.argmin(x)) for x in (d1, d2, d1 + d2, d1 - d2)} | \
                   {int(np.argmax(x)) for x in (d1, d2, d1 + d2, d1 - d2)}
        rest = [k for k in np.linspace(0, theta.shape[0] - 1, count).astype(int)
                if k not in extremes][:max(0, count - len(extremes))]
        theta = theta[sorted(extremes) + rest]
    return np.vstack([theta, *refined]) if refined else theta
