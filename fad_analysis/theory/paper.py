"""Reference points from Gadi et al. (2017), for plots and tests."""

__all__ = ["FIG4_POINTS", "PAPER_EQUAL_DELAY"]

#: Section 7: the delay pairs (d1, d2) simulated in Fig. 4, at K_A = 125.
FIG4_POINTS = {
    "p0": (0.1599, 0.1599), "p1": (0.0, 0.15), "p2": (0.1, 0.15), "p3": (0.2, 0.15),
    "p4": (0.6, 0.15), "p5": (0.7, 0.15), "p6": (0.6, 0.05), "p7": (0.6, 0.35),
    "p8": (0.6, 0.375),
}

#: Section 5, as printed (rounded): Rekasius T, crossing frequency, critical delay.
PAPER_EQUAL_DELAY = {"T": 0.11131, "omega": 11.1765, "d_c": 0.1599}
