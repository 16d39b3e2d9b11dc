"""``jem_plot BAG [BAG2] -o FIG.png``: the paper's panels (Figs 4/5) from one or two runs;
``jem_plot BAG --arm T [T ...] -o FIG.png``: the arm drawn at those instants (from ``/tf``).

Exit codes: 0 written, 1 a bag is unreadable or the figure cannot be written
(one line on stderr), 2 bad command line: a path that names no bag, an output
that is a folder, has no suffix or one matplotlib cannot write.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from jem_msgs_py.bag.errors import BagError
from jem_msgs_py.cli_errors import ArgumentParser, check_output_file, cli_main, one_line, out

PROG = "jem_plot"


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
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


def _figure_suffixes() -> list[str]:
    """File suffixes matplotlib's Agg canvas writes (``.png``, ``.pdf``, ``.svg``, ...)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    return [f".{ext}" for ext in FigureCanvasAgg.get_supported_filetypes()]


def _run(args: argparse.Namespace) -> int:
    # The file written must be the file named: no silent '.png' appended, no folder.
    output = check_output_file(args.output, "-o", _figure_suffixes())
    try:
        if args.arm is not None:
            from jem_msgs_py.arm_plot import plot_arm

            n = plot_arm(args.bags[0], args.arm, output, args.title)
        else:
            from jem_msgs_py.plot import plot_runs

            runs = plot_runs(args.bags, output, args.labels, args.title)
    except BagError as exc:
        print(f"{PROG}: {one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    if args.arm is not None:
        out(f"wrote {output} (the arm at {n} instants)")
        return 0
    counts = ", ".join(f"{label}: {len(d['ee_z'].t)} samples" for label, d in runs.items())
    out(f"wrote {output} ({counts})")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if len(args.bags) > 2:
        parser.error("at most two bags")
    if args.arm is not None and len(args.bags) != 1:
        parser.error("--arm draws one bag")
    if args.labels is not None and len(args.labels) != len(args.bags):
        parser.error(f"--labels: {len(args.labels)} labels for {len(args.bags)} bags")
    return cli_main(PROG, lambda: _run(args))


if __name__ == "__main__":
    sys.exit(main())
