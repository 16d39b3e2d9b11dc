"""``jem_hil_bridge``: the hardware-in-the-loop bridge (comes with the HIL issue).

It will stand in for the plant node on the same topics (``joint_states``,
``motor_states``, ``effort_command``, ``/diagnostics``), relaying them to a
target over a hardware link, so the controller runs unchanged. Until then the
console script answers ``--help`` and otherwise says it is not implemented.
"""

from __future__ import annotations

import argparse
import sys

from jem_msgs_py import topics
from jem_msgs_py.params import EXIT_USAGE, ParamSpec, node_main

NAME = "jem_hil_bridge"
DESCRIPTION = (
    "Hardware-in-the-loop bridge: the plant's topics relayed to and from a target "
    "(not implemented yet)."
)
SPECS: tuple[ParamSpec, ...] = ()  # declared with the HIL issue


def run(options: argparse.Namespace | None, argv: list[str]) -> int:
    print(f"{NAME}: not implemented yet (issue: hardware in the loop)", file=sys.stderr)
    return EXIT_USAGE


def main(argv: list[str] | None = None) -> int:
    """Console script ``jem_hil_bridge``."""
    return node_main(topics.HIL_BRIDGE_NODE, SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
