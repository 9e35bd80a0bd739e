"""Reading `fad-analysis identify`'s intervals: JSON has no infinity, so an open end is None."""

import numpy as np


def holds(interval, value) -> bool:
    """Is `value` in `interval`? An end None is open; a value None is beyond every bound
    (a margin whose search found nothing up to its limit)."""
    if interval is None:
        return False
    low = -np.inf if interval[0] is None else interval[0]
    high = np.inf if interval[1] is None else interval[1]
    return low <= (np.inf if value is None else value) <= high


def close_or_wide(value, true, interval, tolerance: float = 0.1) -> bool:
    """Issue 10's rule: within `tolerance` of the truth, or an interval that says it
    cannot be that precise (wider than twice the tolerance, or open)."""
    if value is not None and true is not None and abs(value - true) <= tolerance * true:
        return True
    return interval is not None and (interval[1] is None or value is None
                                     or interval[1] - interval[0] > 2 * tolerance * abs(value))
