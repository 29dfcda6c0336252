"""``elle perception ...``: render the papers' perception figures (001 Fig. 6, 7, 8, 10, 11).

    elle perception figure all [--out docs/figures/perception]            synthetic scenes
    elle perception figure surface --cloud scan.npy --click 0.4 0.0 0.76  a saved scan (base frame)

Rendering from a fresh scan of the running sim goes through the service (it owns the scan
action); this command renders offline clouds with the same pipeline.
"""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("perception", help="perception figures (001 Fig. 6, 7, 8, 10, 11)")
    ss = p.add_subparsers(dest="perception_command", required=True)
    from services.perception.figures import KINDS

    s = ss.add_parser("figure", help="render a figure as PNG")
    s.add_argument("kind", choices=KINDS)
    s.add_argument("--out", default="docs/figures/perception")
    s.add_argument("--cloud", help=".npy float32[M, 3] cloud in base (default: synthetic scenes)")
    s.add_argument("--click", type=float, nargs=3, metavar=("X", "Y", "Z"))
    s.set_defaults(fn=_figure)


def _figure(args) -> int:
    from services.perception.figures import main

    argv = [args.kind, "--out", args.out]
    if args.cloud:
        argv += ["--cloud", args.cloud]
    if args.click:
        argv += ["--click", *map(str, args.click)]
    main(argv)
    return 0
