"""argparse value types shared by the sub-commands: each error names the flag and what is allowed."""

from __future__ import annotations

import argparse
import math

__all__ = ["number", "count"]


def number(what: str, *, min_value: float | None = None, positive: bool = False):
    """An argparse type: a finite float, optionally ``> 0`` or ``>= min_value``."""
    allowed = "a finite number" + (" > 0" if positive else f" >= {min_value:g}" if min_value is not None else "")

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be {allowed}, got {text!r}") from None
        if not math.isfinite(x) or (positive and not x > 0) or (min_value is not None and x < min_value):
            raise argparse.ArgumentTypeError(f"{what} must be {allowed}, got {text!r}")
        return x

    return parse


def count(what: str, low: int = 1):
    """An argparse type: an integer ``>= low``."""

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be an integer >= {low}, got {text!r}") from None
        if n < low:
            raise argparse.ArgumentTypeError(f"{what} must be an integer >= {low}, got {text!r}")
        return n

    return parse
