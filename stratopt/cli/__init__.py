"""stratopt: stratified manipulation planning with fingertip relocations (Harmati, Lantos, Payandeh).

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

#: sub-command name -> (module under ``stratopt.cli``, one-line help), in ``--help`` order.
COMMANDS: dict[str, tuple[str, str]] = {
    "check": ("stratopt.cli.check", "recompute every check of a plan (exit 1 if one fails)"),
    "demo": ("stratopt.cli.demo", "run the whole pipeline on the defaults (plan, check, optimise, figures, replay page)"),
    "hand": ("stratopt.cli.hand", "write the URDF of the paper's 4-finger hand"),
    "optimize": ("stratopt.cli.optimize", "optimise a plan's joint trajectory with IPOPT (warm or cold start)"),
    "plan": ("stratopt.cli.plan", "plan a reorientation of the egg and write plan.json"),
    "verify": ("stratopt.cli.verify", "compute Propositions 1, 2, Corollary 1 and Theorem 1 from the models"),
    "view": ("stratopt.cli.view", "replay a plan in meshcat: offline HTML page or a server on 127.0.0.1"),
}


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit code 2."""

    def error(self, message: str):  # noqa: D102
        sys.stderr.write(f"stratopt: error: {message}\n")
        raise SystemExit(2)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser.

    Only the sub-command ``only`` (when given) has its module imported and its full
    options registered; the others are listed with their help line.  That keeps a
    command from paying for the imports of all the others (Pinocchio, coal, meshcat).
    """
    parser = _Parser(prog="stratopt", description=__doc__.splitlines()[0])
    from stratopt import __version__

    parser.add_argument("--version", action="version", version=f"stratopt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (module, help_line) in COMMANDS.items():
        if only is None or name == only:
            importlib.import_module(module).add_parser(sub)
        else:
            sub.add_parser(name, help=help_line)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``stratopt`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in COMMANDS else "")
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
