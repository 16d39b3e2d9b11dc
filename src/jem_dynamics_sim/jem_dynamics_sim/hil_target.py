"""``jem_hil_target``: the target side of the hardware-in-the-loop link (HIL issue).

It will run the plant physics behind the hardware link that
``jem_hil_bridge`` talks to. Until then the console script answers ``--help``
and otherwise says it is not implemented.
"""

from __future__ import annotations

import argparse
import sys

from jem_msgs_py.params import EXIT_USAGE, ParamSpec, node_main

NAME = "jem_hil_target"
DESCRIPTION = (
    "Hardware-in-the-loop target: the simulated arm behind the HIL link (not implemented yet)."
)
SPECS: tuple[ParamSpec, ...] = ()  # declared with the HIL issue


def run(options: argparse.Namespace | None, argv: list[str]) -> int:
    print(f"{NAME}: not implemented yet (issue: hardware in the loop)", file=sys.stderr)
    return EXIT_USAGE


def main(argv: list[str] | None = None) -> int:
    """Console script ``jem_hil_target``."""
    return node_main(NAME, SPECS, DESCRIPTION, run, argv)


if __name__ == "__main__":
    sys.exit(main())
