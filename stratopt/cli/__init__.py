"""The ``stratopt`` command line.

Each sub-command lives in its own module ``stratopt/cli/<name>.py`` exposing
``add_parser(subparsers)`` and ``run(args) -> int``.  Any :class:`StratoptError`
(and malformed arguments) end as one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from stratopt.errors import StratoptError

__all__ = ["main"]

#: sub-command name -> module under ``stratopt.cli``, in the order ``--help`` lists them.
COMMANDS: dict[str, str] = {
    "check": "stratopt.cli.check",
    "demo": "stratopt.cli.demo",
    "hand": "stratopt.cli.hand",
    "plan": "stratopt.cli.plan",
    "verify": "stratopt.cli.verify",
    "view": "stratopt.cli.view",
}


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit code 2."""

    def error(self, message: str):  # noqa: D102
        sys.stderr.write(f"stratopt: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every registered sub-command."""
    parser = _Parser(prog="stratopt", description=__doc__.splitlines()[0])
    from stratopt import __version__

    parser.add_argument("--version", action="version", version=f"stratopt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, module in COMMANDS.items():
        importlib.import_module(module).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``stratopt`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except StratoptError as err:
        sys.stderr.write(f"stratopt {args.command}: error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("stratopt: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
