"""The work an analysis may take on: beyond it, one clear refusal instead of hours or GBs."""

from __future__ import annotations

__all__ = ["BeyondBudget", "MAX_CROSSINGS"]

#: Imaginary-axis crossings a delay sweep lists (each is one root pair crossing)
MAX_CROSSINGS = 20_000


class BeyondBudget(ValueError):
    """Inputs that would need more work than the stated budget; one line saying why."""
