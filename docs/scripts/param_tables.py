"""Regenerate the parameter tables of docs/interfaces.md from the nodes' ParamSpec lists.

    python docs/scripts/param_tables.py          # rewrite the tables in place
    python docs/scripts/param_tables.py --check  # exit 1 if the file is out of date
    python docs/scripts/param_tables.py --doc F  # the same for another copy of the file

Each table sits between ``<!-- BEGIN params NODE -->`` and
``<!-- END params NODE -->``; everything else in the file is left as written.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from pathlib import Path

from jem_msgs_py.params import format_parameter_markdown

DOC = Path(__file__).resolve().parents[1] / "interfaces.md"

# node name -> (module, attribute) of its ParamSpec sequence
SOURCES = {
    "jem_plant": ("jem_dynamics_sim.plant_config", "PLANT_SPECS"),
    "jem_controller": ("jem_controller.controller_params", "SPECS"),
    "jem_recorder": ("jem_msgs_py.recorder_node", "SPECS"),
    "jem_replay": ("jem_msgs_py.replay_node", "SPECS"),
    "jem_view": ("jem_msgs_py.view_node", "SPECS"),
    "jem_hil_bridge": ("jem_dynamics_sim.hil_config", "BRIDGE_SPECS"),
    "jem_hil_target": ("jem_dynamics_sim.hil_config", "TARGET_SPECS"),
}


def table(node: str) -> str:
    module, attr = SOURCES[node]
    specs = getattr(importlib.import_module(module), attr)
    return format_parameter_markdown(specs)


def render(text: str) -> str:
    """``text`` with every marked table regenerated."""

    def replace(match: re.Match[str]) -> str:
        node = match.group(1)
        return f"<!-- BEGIN params {node} -->\n{table(node)}\n<!-- END params {node} -->"

    return re.sub(
        r"<!-- BEGIN params (\w+) -->.*?<!-- END params \1 -->", replace, text, flags=re.S
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check, do not write")
    parser.add_argument("--doc", type=Path, default=DOC, help="the file (default: interfaces.md)")
    args = parser.parse_args(argv)
    old = args.doc.read_text()
    new = render(old)
    if args.check:
        if new != old:
            print(f"{args.doc.name}: parameter tables are out of date; run {Path(__file__).name}")
            return 1
        return 0
    if new != old:
        args.doc.write_text(new)
        print(f"{args.doc.name}: parameter tables regenerated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
