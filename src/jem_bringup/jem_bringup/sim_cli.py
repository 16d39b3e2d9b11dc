"""``jem_sim``: run a scenario of the paper end to end and summarise it.

``jem_sim run SCENARIO.yaml --out DIR [--offline] [--plant sim|hil] [--end-time S] [--quiet]``

- default: plant, controller and recorder as three ROS 2 processes with the
  scenario file (as ``ros2 launch jem_bringup jem_sim.launch.py`` would), the
  plant in lockstep; the run ends at the plant's ``end_time`` or at the
  controller's divergence exit;
- ``--offline``: the same plant and controller code in this one process, no ROS
  graph; same bag layout, same topics, log time = sim time.
- ``--plant hil``: ``jem_hil_target`` and ``jem_hil_bridge`` in place of the plant
  (the target seeded from the scenario's ``jem_plant`` section, stepped; see
  ``runner/hil.py`` and ``docs/hil-protocol.md``).

Output (``DIR`` is the bag folder; its name names the bag)::

    DIR/DIR_NAME_0.mcap     rosbag2 MCAP (``ros2 bag info DIR`` reads it)
    DIR/metadata.yaml
    DIR/summary.json        computed from the bag (see runner/summary.py)
    DIR/logs/<node>.log     node output of a ROS-graph run

so ``--out bags/sim2`` gives ``bags/sim2/sim2_0.mcap``. A previous run's bag,
summary and logs in ``DIR`` are replaced.

Exit codes: 0 completed, 3 the controller detected a divergence (the summary
says when and why; Sim 1 and Sim 3 of the paper end so), 1 a node failed or the
run did not reach its end, 2 bad command line or scenario, 130 interrupted. The
outcome is decided when the run ends: a node that then fails as it is stopped
is named, with its exit code and last log line, under ``shutdown`` in the
summary (and on stderr), but does not change the exit code.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from jem_bringup.runner.scenario import ScenarioError, check_end_time, load_scenario
from jem_msgs_py.cli_errors import ArgumentParser, UserError, check_output_dir, cli_main, one_line

EXIT_COMPLETED = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="jem_sim",
        description="Run a JEM-RMS/SFA scenario (plant + controller + recorder) and summarise it.",
        epilog="exit codes: 0 completed, 1 a node failed, 2 bad input, 3 divergence, "
        "130 interrupted",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario params file")
    run.add_argument("scenario", help="scenario params file (e.g. params/scenarios/sim4.yaml)")
    run.add_argument(
        "--out", required=True, help="bag folder to write (e.g. bags/sim4); its name names the bag"
    )
    run.add_argument(
        "--offline", action="store_true", help="one process, no ROS graph (same bag and summary)"
    )
    run.add_argument(
        "--plant", choices=("sim", "hil"), default="sim", help="plant: simulation (default) or HIL"
    )
    run.add_argument("--end-time", type=float, default=None, help="stop at this sim time [s]")
    run.add_argument("--quiet", action="store_true", help="no progress, no summary text")
    return parser


class Progress:
    """Progress of a run on stderr: a tqdm bar of sim seconds on a terminal; otherwise a
    plain ``  sim 12.300 / 40.000 s`` line every 10 % (parseable in logs and by tests)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self._last_decile = -1
        self._bar: Any = None

    def __call__(self, sim_s: float, end_s: float) -> None:
        if not self.enabled:
            return
        if self.tty:
            if self._bar is None:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=round(end_s, 3),
                    unit="sim s",
                    desc="  sim",
                    file=sys.stderr,
                    bar_format="{desc} {bar} {n:.3f}/{total:.3f} s [{elapsed}<{remaining}]",
                )
            self._bar.update(round(sim_s, 3) - self._bar.n)
            return
        decile = int(10 * sim_s / end_s) if end_s > 0 else 10
        if decile > self._last_decile:
            self._last_decile = decile
            print(f"  sim {sim_s:.3f} / {end_s:.3f} s", file=sys.stderr, flush=True)

    def done(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _clear_previous(bag_dir: Path) -> None:
    """Remove what a previous run wrote in ``bag_dir`` (only the runner's own files)."""
    for p in [*bag_dir.glob(f"{bag_dir.name}_*.mcap"), bag_dir / "metadata.yaml"]:
        p.unlink(missing_ok=True)
    (bag_dir / "summary.json").unlink(missing_ok=True)
    shutil.rmtree(bag_dir / "logs", ignore_errors=True)


def run(args: argparse.Namespace) -> int:
    from jem_bringup.runner import summary as sm
    from jem_bringup.runner.plant_setup import plant_setup
    from jem_bringup.runner.recording import recorded_topics
    from jem_controller.controller_params import build_config, resolve_values
    from jem_msgs_py.bag import BagError
    from jem_msgs_py.params import ParamError

    if args.plant == "hil" and args.offline:
        print("jem_sim: --plant hil needs the ROS graph; drop --offline", file=sys.stderr)
        return EXIT_USAGE
    try:
        end_override = check_end_time(args.end_time)
        scenario = load_scenario(args.scenario)
        config = build_config(resolve_values(scenario.controller))
        setup = plant_setup(scenario.plant, end_override)
        recorded_topics(scenario.recorder)  # the recorder's section, checked as the node will
        if args.plant == "hil":
            from jem_bringup.runner.hil import check_hil_sections

            check_hil_sections(scenario)
    except (ScenarioError, ParamError) as exc:
        print(f"jem_sim: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    bag_dir = check_output_dir(args.out, "--out")
    try:
        bag_dir.mkdir(parents=True, exist_ok=True)
        _clear_previous(bag_dir)
    except OSError as exc:
        raise UserError(f"--out '{bag_dir}': cannot prepare the folder ({exc.strerror})") from None

    progress = Progress(not args.quiet)
    if not args.quiet:
        mode = "offline" if args.offline else "ROS graph, lockstep"
        if args.plant == "hil":
            mode = "ROS graph, HIL target and bridge"
        print(
            f"jem_sim: {scenario.name} ({config.law}, {config.path.length_m:g} m), "
            f"{setup.end_time_s:g} s, {mode} -> {bag_dir}",
            file=sys.stderr,
        )
    failure = ""
    shutdown: list[str] = []
    if args.offline:
        from jem_bringup.runner.offline import run_offline

        t0 = time.monotonic()
        try:
            result = run_offline(scenario, bag_dir, setup=setup, config=config, progress=progress)
            outcome, failure = result.outcome, result.message
        except KeyboardInterrupt:
            outcome = "interrupted"
        wall_s = time.monotonic() - t0
    else:
        from jem_bringup.runner.graph import run_graph

        graph = run_graph(
            scenario,
            bag_dir,
            end_time_s=setup.end_time_s,
            end_time_override=end_override,
            progress=None if args.quiet else progress,
            plant=args.plant,
        )
        outcome, wall_s, failure = graph.outcome, graph.wall_s, graph.message
        # The outcome was decided before the stop: a node failing as it is stopped does
        # not undo a completed run; the summary names the node and why.
        shutdown = list(graph.stop_failures.values())
    progress.done()

    try:
        summary = sm.summarize(
            sm.collect_bag(bag_dir),
            scenario=scenario.name,
            law=config.law,
            path_length_m=config.path.length_m,
            end_time_s=setup.end_time_s,
            dt_s=setup.dt_s,
            wall_s=wall_s,
            outcome=outcome,
            failure=failure.splitlines()[0] if failure else "",
            shutdown=shutdown,
        )
    except BagError as exc:  # a bag that cannot be read: say so in one line
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"jem_sim: no summary, the bag in {bag_dir} is unreadable: {first}", file=sys.stderr)
        if failure:
            print(f"jem_sim: {failure}", file=sys.stderr)
        return EXIT_INTERRUPTED if outcome == "interrupted" else EXIT_FAILED
    sm.write_summary(bag_dir / sm.SUMMARY_FILE, summary)
    if failure:
        print(f"jem_sim: {failure}", file=sys.stderr)
    for note in shutdown:
        print(f"jem_sim: at shutdown: {note}", file=sys.stderr)
    if not args.quiet:
        print(sm.format_summary(summary))
        print(f"  bag and summary: {bag_dir}")
    if outcome == "interrupted":
        return EXIT_INTERRUPTED
    if summary["completed"]:
        return EXIT_COMPLETED
    if summary["diverged_at"] is not None:
        return EXIT_DIVERGED
    return EXIT_FAILED


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt()


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    # SIGTERM like Ctrl-C: the bag is closed and the summary written either way.
    signal.signal(signal.SIGTERM, _interrupt)
    return cli_main("jem_sim", lambda: run(args))


if __name__ == "__main__":
    sys.exit(main())
