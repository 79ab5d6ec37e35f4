"""argparse value types shared by the sub-commands: each error names what is allowed.

``what`` starts the message (e.g. the flag, ``"--knots must be ..."``); with ``what=""``
the message is only ``"must be ..."`` after argparse's own ``argument --flag:`` prefix.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["number", "count"]


def _error(what: str, allowed: str, text: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(f"{what + ' ' if what else ''}must be {allowed}, got {text!r}")


def number(what: str, *, min_value: float | None = None, positive: bool = False, kind: str = "finite number"):
    """An argparse type: a finite float, optionally ``> 0`` or ``>= min_value``; ``kind`` names it (``a <kind>``)."""
    allowed = f"a {kind}" + (" > 0" if positive else f" >= {min_value:g}" if min_value is not None else "")

    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise _error(what, allowed, text) from None
        if not math.isfinite(x) or (positive and not x > 0) or (min_value is not None and x < min_value):
            raise _error(what, allowed, text)
        return x

    return parse


def count(what: str, low: int = 1, high: int | None = None, *, kind: str = "integer"):
    """An argparse type: an integer ``>= low`` (and ``<= high``); ``kind`` names it (``an <kind>``)."""
    allowed = f"an {kind} >= {low}" if high is None else f"an {kind} in [{low}, {high}]"

    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise _error(what, allowed, text) from None
        if n < low or (high is not None and n > high):
            raise _error(what, allowed, text)
        return n

    return parse
