"""``jem_sweep``: parameter sweeps and Monte Carlo studies of the scenarios, on Dask.

``jem_sweep run SPEC.yaml --out DIR [--workers N | --address tcp://HOST:8786] [--quiet]``
expands the spec (:mod:`jem_bringup.sweep.spec`) and runs every sample offline on a
local Dask cluster (one worker per core) or the cluster at ``--address``; rows go to
``DIR/rows.jsonl`` as they finish and ``DIR/table.parquet`` at the end. A rerun with the
same spec and DIR runs only the samples not yet in the rows.

``jem_sweep report DIR [--by NAME ...]`` writes ``DIR/report/``: success rate per law
against the size of each varied error, deflection and error distributions, the samples
in parameter space coloured by outcome, and ``report.md`` (the tables).

Exit codes: 0 done (whatever the samples' outcomes), 2 a bad spec or argument, 1 the
engine could not run; every failure is one line (:mod:`jem_msgs_py.cli_errors`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from jem_msgs_py.cli_errors import ArgumentParser, UserError, check_output_dir, cli_main

EXIT_OK, EXIT_ENGINE, EXIT_USAGE = 0, 1, 2


def _parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="jem_sweep",
        description="Sweeps and Monte Carlo studies of JEM-RMS/SFA scenarios on a Dask cluster.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run the samples of a sweep spec into a folder")
    run.add_argument("spec", help="sweep spec (YAML, see params/sweeps/)")
    run.add_argument("--out", required=True, help="folder of the table (resumed if it exists)")
    where = run.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, default=None, help="local workers (default: one per core)"
    )
    where.add_argument(
        "--address", default=None, help="a running Dask scheduler, e.g. tcp://head:8786"
    )
    run.add_argument("--quiet", action="store_true", help="no progress lines")
    rep = sub.add_parser("report", help="figures and tables of a finished sweep folder")
    rep.add_argument("dirs", nargs="+", help="sweep folders (their tables are combined)")
    rep.add_argument("--out", default=None, help="report folder (default: DIR/report)")
    rep.add_argument("--title", default="", help="title of report.md")
    return p


def _run(args: argparse.Namespace) -> int:
    from jem_bringup.sweep.engine import SAMPLES_FILE, EngineError, sweep
    from jem_bringup.sweep.spec import expand, load_spec

    if args.workers is not None and args.workers < 1:
        print(f"jem_sweep: --workers must be at least 1, got {args.workers}", file=sys.stderr)
        return EXIT_USAGE
    out = check_output_dir(args.out, "--out")
    spec = load_spec(args.spec)  # SpecError: one line, exit 2
    samples = expand(spec, out)
    previous = out / SAMPLES_FILE
    if previous.is_file():  # resuming: only the same sweep may continue in a folder
        try:
            before = json.loads(previous.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError):
            before = None
        if before != json.loads(json.dumps(samples)):
            print(
                f"jem_sweep: {out} holds another sweep (its {SAMPLES_FILE} differs); "
                "choose a new --out",
                file=sys.stderr,
            )
            return EXIT_USAGE
    try:
        rows = sweep(
            samples, out, address=args.address, workers=args.workers, progress=not args.quiet
        )
    except EngineError as exc:
        print(f"jem_sweep: {exc}", file=sys.stderr)
        return EXIT_ENGINE
    counts: dict[str, int] = {}
    for r in rows:
        counts[str(r.get("outcome"))] = counts.get(str(r.get("outcome")), 0) + 1
    text = ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
    print(f"jem_sweep: {spec.name}: {len(rows)} samples ({text}) -> {out / 'table.parquet'}")
    return EXIT_OK


def _report(args: argparse.Namespace) -> int:
    from jem_bringup.sweep.report import ReportError, write_report

    if args.out is not None:
        check_output_dir(args.out, "--out")
    try:
        path = write_report([Path(d) for d in args.dirs], args.out, title=args.title)
    except ReportError as exc:
        raise UserError(str(exc)) from None
    print(f"jem_sweep: report in {path}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    def body() -> int:
        args = _parser().parse_args(argv)
        if args.command == "run":
            return _run(args)
        return _report(args)

    return cli_main("jem_sweep", body)


if __name__ == "__main__":
    sys.exit(main())
