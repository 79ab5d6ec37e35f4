"""``stratopt view``: review a plan in meshcat (a self-contained HTML page, or a local server).

``stratopt view plan.json --html out.html`` writes a page that replays the plan offline
(no server, nothing fetched); ``stratopt view plan.json --serve`` serves it on
http://127.0.0.1:PORT/static/ until Ctrl-C.  One of the two is required.  See
``docs/viewer.md``.
"""

from __future__ import annotations

import argparse

from stratopt.cli._args import count, number

#: keep in step with stratopt.viz.meshcat_scene.DEFAULT_MAX_FRAMES (a test checks it);
#: not imported here so that ``stratopt --help`` does not load meshcat and Pinocchio.
_DEFAULT_MAX_FRAMES = 240


def add_parser(sub) -> None:
    """Register ``stratopt view``."""
    p = sub.add_parser(
        "view",
        help="review a plan in meshcat: a self-contained HTML page (--html) or a local server (--serve)",
        description=__doc__.splitlines()[0].split(": ", 1)[1],
    )
    p.add_argument("plan", metavar="PLAN", help="plan file (JSON, schema stratopt.plan/1)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--html", metavar="FILE",
                      help="write a self-contained page that replays the plan offline (no server needed)")
    mode.add_argument("--serve", action="store_true",
                      help="serve the scene on http://127.0.0.1:PORT/static/ until Ctrl-C (loopback only)")
    p.add_argument("--max-frames", type=count("", 2), default=_DEFAULT_MAX_FRAMES, metavar="N",
                   help=f"at most N animation keyframes (default {_DEFAULT_MAX_FRAMES}); "
                        "contact changes are always kept")
    p.add_argument("--playback", type=number("", positive=True, kind="number of seconds"), default=None, metavar="SECONDS",
                   help="length of the animation (default: the plan's duration clipped to [8, 60] s)")
    p.add_argument("--sample", type=int, default=0, metavar="K",
                   help="sample shown before playback starts (default 0; negative counts from the end)")
    p.add_argument("--no-autoplay", action="store_true", help="do not start playing when the page loads")
    p.add_argument("--once", action="store_true", help="play once instead of looping")
    p.add_argument("--port", type=count("", 1, 65535, kind="integer port"), default=None, help="--serve: web port (default: first free from 7000)")
    p.add_argument("--timeout", type=number("", positive=True, kind="number of seconds"), default=None, metavar="SECONDS",
                   help="--serve: stop after SECONDS (default: run until Ctrl-C)")
    p.set_defaults(func=run)


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 1e6:.2f} MB" if n_bytes >= 1e5 else f"{n_bytes / 1e3:.1f} kB"


def run(args: argparse.Namespace) -> int:
    """Write the page or serve the scene."""
    from stratopt.errors import InvalidInputError
    from stratopt.plan import Plan

    if args.html is not None and (args.port is not None or args.timeout is not None):
        raise InvalidInputError("--port and --timeout apply to --serve only; drop them or use --serve")
    plan = Plan.load(args.plan)
    from stratopt.viz.meshcat_scene import export_html, serve

    options = dict(sample=args.sample, autoplay=not args.no_autoplay, loop=not args.once,
                   max_frames=args.max_frames, playback_seconds=args.playback)
    if args.html is not None:
        res = export_html(plan, args.html, **options)
        print(f"wrote {res.path} ({_size(res.n_bytes)}; {res.n_keyframes} keyframes of {res.n_samples} samples, "
              f"{res.playback_seconds:.1f} s playback); self-contained, opens offline in a browser")
    else:
        serve(plan, port=args.port, timeout=args.timeout, **options)
        print("stopped serving")
    return 0
