"""The argument types and the one usage error of `fad-analysis` (fad_analysis.cli)."""

from __future__ import annotations

import argparse
import math
from typing import Callable

from fad_msgs_py.params import ParamError, validate_one

__all__ = ["Parser", "UsageError", "ruled", "positive", "bounded"]


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit code 2
        raise UsageError(f"{self.prog}: {message}")


class UsageError(Exception):
    pass


def ruled(name: str) -> Callable[[str], float]:
    """An argparse type that applies the parameter table's rule for `name` (d1, rate...)."""
    def read(text: str) -> float:
        try:
            return float(validate_one(name, float(text)))
        except (ValueError, ParamError) as exc:
            reason = str(exc) if isinstance(exc, ParamError) else f"not a number: {text!r}"
            raise argparse.ArgumentTypeError(reason.replace(f"parameter '{name}' ", "")) \
                from None
    return read


def positive(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0 (got {text})")
    return value


def bounded(low: float, high: float, above: bool = False) -> Callable[[str], float]:
    """An argparse type: a number in [low, high] (in (low, high] when `above`)."""
    def read(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not (math.isfinite(value) and (value > low if above else value >= low)
                and value <= high):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if above else '>='} {low:g} and <= {high:g} (got {text})")
        return value
    return read
