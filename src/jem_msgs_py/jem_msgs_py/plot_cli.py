"""``jem_plot BAG [BAG2] -o FIG.png``: the paper's panels (Figs 4/5) from one or two runs;
``jem_plot BAG --arm T [T ...] -o FIG.png``: the arm drawn at those instants (from ``/tf``).

Exit codes: 0 written, 1 a bag is unreadable or the figure cannot be written
(one line on stderr), 2 bad command line.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from jem_msgs_py.bag.errors import BagError

PROG = "jem_plot"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Plot deflection of joints 2/3, det A, switching measure, end-effector z, "
        "position/orientation error and momentum z of one run, or two runs overlaid.",
    )
    parser.add_argument("bags", metavar="BAG", nargs="+", help="one or two bag folders")
    parser.add_argument("-o", "--output", required=True, metavar="FIG", help="figure file")
    parser.add_argument("--labels", nargs="+", help="legend labels (default: bag names)")
    parser.add_argument("--title", help="figure title")
    parser.add_argument(
        "--arm",
        nargs="+",
        type=float,
        metavar="T",
        help="instead of the panels: draw the arm at these times [s from the start of the "
        "bag] from its /tf (side and top views, with the end-effector path); one bag",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if len(args.bags) > 2:
        parser.error("at most two bags")
    if args.arm is not None:
        if len(args.bags) != 1:
            parser.error("--arm draws one bag")
        try:
            from jem_msgs_py.arm_plot import plot_arm

            n = plot_arm(args.bags[0], args.arm, args.output, args.title)
        except BagError as exc:
            print(f"{PROG}: {exc}", file=sys.stderr)
            return 1
        except Exception as exc:  # a bug must still not print a traceback at the user
            print(f"{PROG}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        print(f"wrote {args.output} (the arm at {n} instants)")
        return 0
    try:
        from jem_msgs_py.plot import plot_runs

        runs = plot_runs(args.bags, args.output, args.labels, args.title)
    except BagError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug must still not print a traceback at the user
        print(f"{PROG}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    counts = ", ".join(f"{label}: {len(d['ee_z'].t)} samples" for label, d in runs.items())
    print(f"wrote {args.output} ({counts})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
