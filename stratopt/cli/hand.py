"""``stratopt hand``: write the URDF of the paper's hand (section 2 of [HLP]_)."""

from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    """Register ``stratopt hand``."""
    p = sub.add_parser("hand", help="write the URDF of the paper's 4-finger hand")
    p.add_argument("--urdf", metavar="FILE", required=True, help="output URDF path ('-' for stdout)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Write the generated URDF."""
    from hand_models import paper_hand_urdf
    from stratopt.io import write_text_atomic

    text = paper_hand_urdf()
    if args.urdf == "-":
        print(text, end="")
    else:
        write_text_atomic(args.urdf, text)
        print(f"wrote {args.urdf} (4 fingers x 3 revolute joints, frames finger1_tip..finger4_tip)")
    return 0
