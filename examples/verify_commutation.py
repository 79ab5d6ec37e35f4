"""Verify the Lie-bracket claims of [HLP] symbolically: Proposition 1 (Sigma_f cannot
switch strata), Proposition 2 (Sigma_fitted can), the bottom stratified fitted system
(eq. 34, rank 14) and Goodwine's Theorem 1 -- computed from the CasADi models.

    python examples/verify_commutation.py [--out DIR]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="also write verify.json into this directory")
    args = ap.parse_args(argv)

    from stratopt.cli.verify import format_report
    from stratopt.strata.analysis import proposition1_brackets, verify
    from stratopt.strata.models import palm_system

    reports = verify(("palm", "palm_so3", "fitted"))
    print(format_report(reports))

    print("\nProposition 1's proof, computed (1-based state numbers) vs the paper's e_9:")
    for b in proposition1_brackets(palm_system()):
        got = ", ".join(f"{v:+g} e_{i}" for i, v in b.entries)
        paper = ", ".join(f"{v:+g} e_{i}" for i, v in b.paper_entries)
        print(f"  {b.label} = [{b.moving_on.name}, {b.moving_off.name}]: computed {got}; paper {paper}; "
              f"{'agrees' if b.agrees else 'DISAGREES'}")
    for r in reports:
        print(f"{r.name:>9}: switching possible = {r.switching_possible}, "
              f"stratified controllable = {r.stratified_controllable}")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "verify.json").write_text(json.dumps({"systems": [r.to_json() for r in reports]}, indent=1))
        print(f"wrote {out / 'verify.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
