"""``stratopt verify``: Propositions 1, 2, Corollary 1 and Theorem 1 of [HLP]_, computed.

Prints, for each system, every (moving-on, moving-off) pair of Corollary 1 with its
bracket at the initial grasp and whether it commutes, then summary lines: switching
possible, ranks of S_1234 and of its involutive closure, the bottom stratified system,
Theorem 1, and (for Sigma_f) the three brackets of the proof of Proposition 1 against
the paper's printed value.  ``--json`` prints the same as one object (documented in
``docs/lie_and_strata.md``).  The claims are reported, not enforced: the exit code is 0
whenever the computation ran.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

CHOICES = ("palm", "palm_so3", "fitted", "all")


def add_parser(sub) -> None:
    """Register ``stratopt verify``."""
    p = sub.add_parser(
        "verify",
        help="compute Propositions 1, 2, Corollary 1 and Theorem 1 from the models",
        description=__doc__.splitlines()[0],
    )
    p.add_argument(
        "--system",
        choices=CHOICES,
        default="all",
        help="palm: Sigma_f as printed (eq. 19); palm_so3: Sigma_f in SO(3) exponential "
        "coordinates; fitted: Sigma_fitted (eqs. 28, 31); all (default): the three",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.set_defaults(func=run)


def _yes(b: bool) -> str:
    return "yes" if b else "no"


def format_report(reports) -> str:
    """The human-readable table and summary lines for a list of SystemReport."""
    lines: list[str] = []
    w_sys = max(len("system"), *(len(r.name) for r in reports))
    for r in reports:
        S = r.system
        lines.append("")
        lines.append(
            f"== {r.name}: {r.title} [{S.n} states; strata {', '.join(S.stratum_names)}; "
            f"{S.metadata.get('equations', '')}]"
        )
        rows = [("system", "stratum", "moving-on field", "moving-off field", "bracket at x0 (1-based)", "commute", "decided")]
        for p in r.pairs:
            rows.append(
                (
                    r.name,
                    p.stratum,
                    f"{p.moving_on.name} ({p.on_stratum})",
                    p.moving_off.name,
                    p.entries_str(),
                    _yes(p.commute),
                    p.zero_test.method,
                )
            )
        widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
        widths[0] = max(widths[0], w_sys)
        for j, row in enumerate(rows):
            lines.append("  ".join(c.ljust(widths[i]) for i, c in enumerate(row)).rstrip())
            if j == 0:
                lines.append("  ".join("-" * w for w in widths))
        if r.prop1 is not None:
            lines.append("Proposition 1, brackets of its proof (F_on eq. 26, G_off eq. 27, at the initial grasp):")
            for b in r.prop1:
                verdict = "agrees" if b.agrees else "DISAGREES with the paper (the computation stands)"
                lines.append(
                    f"  {b.label} = [{b.moving_on.name},{b.moving_off.name}] = {b.entries_str()}"
                    f"   paper: {b.paper_str()}   {verdict}"
                )
        n_bad = sum(not p.commute for p in r.pairs)
        per = {}
        for p in r.pairs:
            per.setdefault(p.stratum, [0, 0])
            per[p.stratum][0] += 1
            per[p.stratum][1] += not p.commute
        lines.append("summary:")
        if r.switching_possible:
            lines.append(f"  switching possible (Corollary 1): yes, all {len(r.pairs)} moving-on/moving-off brackets are zero")
        else:
            strata_txt = ", ".join(f"{k} {v[1]}/{v[0]}" for k, v in per.items())
            lines.append(
                f"  switching possible (Corollary 1): no, {n_bad} of {len(r.pairs)} pairs do not commute "
                f"(non-commuting/pairs per higher stratum: {strata_txt})"
            )
        cl = r.s1234_closure
        added = ", ".join(cl.added_labels()) or "none"
        lines.append(
            f"  {r.bottom.stratum.name}: distribution rank {r.s1234.rank}, involutive closure rank {cl.rank} "
            f"(bracket depth {cl.depth}; brackets adding directions: {added})"
        )
        b = r.bottom
        cut = ", ".join(S.state_names[j] for j in b.cut_indices) or "none"
        lines.append(
            f"  bottom stratified system (eq. 17): {len(b.fields)} fields on {b.system.n} states (cut: {cut}), "
            f"rank {r.bottom_rank.rank}, involutive closure rank {r.bottom_closure.rank}"
            + (" (spans; no extension needed)" if r.bottom_rank.rank == b.system.n else "")
        )
        tp, ta = r.theorem1_paper, r.theorem1_all
        lines.append(
            f"  Theorem 1 on the paper's strata: best nested chain {tp.chain_str()}, rank {tp.rank} of {tp.n}: "
            + ("spans" if tp.holds else "does not span")
        )
        lines.append(
            f"  Theorem 1 with the strata completed down to S_0: {ta.chain_str()}, rank {ta.rank} of {ta.n}: "
            + ("holds" if ta.holds else "does not hold")
        )
        lines.append(f"  stratified controllable (Theorem 1): {_yes(r.stratified_controllable)}")
        lines.append(f"  computed in {r.seconds:.2f} s")
    return "\n".join(lines).lstrip("\n")


def run(args: argparse.Namespace) -> int:
    """Compute and print the report."""
    from stratopt.strata.analysis import verify

    t0 = time.perf_counter()
    names = ("palm", "palm_so3", "fitted") if args.system == "all" else (args.system,)
    reports = verify(names)
    if args.json:
        json.dump({"systems": [r.to_json() for r in reports]}, sys.stdout, indent=1)
        sys.stdout.write("\n")
    else:
        print(
            "stratopt verify: Corollary 1 pairs [moving-on, moving-off] (eq. A2), ranks and Theorem 1, "
            "computed from the models of [HLP]; state entries numbered from 1 as in the paper"
        )
        print(format_report(reports))
        print(f"total {time.perf_counter() - t0:.2f} s")
    return 0
