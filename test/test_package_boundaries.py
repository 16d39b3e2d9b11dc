"""Each package imports only what it uses at run time (the layering of ROS bringup packages).

jem_description (the URDF and its loader) is the base; jem_msgs_py (wire, params, bags,
the transforms drawn from the URDF) sits on it; the plant (jem_dynamics_sim) and the
controller (jem_controller) use both and the compiled core, and never each other, as
ros2_control's controllers never import the hardware; only jem_bringup (the scenario
runner and the launch file) puts them together. Every import statement counts, including
those inside functions.
"""

from __future__ import annotations

import ast

import pytest
from helpers import REPO_ROOT

OURS = {
    "jem_msgs_py",
    "jem_description",
    "jem_dynamics_sim",
    "jem_controller",
    "jem_bringup",
    "jem_core",
}
ALLOWED = {
    "jem_description": set(),
    "jem_core": set(),
    "jem_msgs_py": {"jem_description"},
    "jem_dynamics_sim": {"jem_msgs_py", "jem_description", "jem_core"},
    "jem_controller": {"jem_msgs_py", "jem_description", "jem_core"},
    "jem_bringup": OURS - {"jem_bringup"},
}


def imported_packages(source: str) -> set[str]:
    """Our top-level packages that ``source`` imports (absolute imports only)."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found |= {name.split(".")[0] for name in names} & OURS
    return found


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_package_imports_only_what_it_may(package: str) -> None:
    root = REPO_ROOT / "src" / package / package
    sources = sorted(root.rglob("*.py"))
    assert sources, root
    wrong = {
        str(path.relative_to(REPO_ROOT)): sorted(used - ALLOWED[package] - {package})
        for path in sources
        if (used := imported_packages(path.read_text())) - ALLOWED[package] - {package}
    }
    assert wrong == {}


def test_the_scan_sees_imports_inside_functions() -> None:
    source = (
        "def f():\n    from jem_dynamics_sim.brakes import BrakedArm\n    import jem_bringup.runner"
    )
    assert imported_packages(source) == {"jem_dynamics_sim", "jem_bringup"}
    assert imported_packages("from .model import load_model\nimport numpy\n") == set()


def test_every_package_is_installed_by_make() -> None:
    makefile = (REPO_ROOT / "Makefile").read_text()
    for package in ALLOWED:
        assert f"src/{package}" in makefile
        assert (REPO_ROOT / "src" / package / "package.xml").is_file()
