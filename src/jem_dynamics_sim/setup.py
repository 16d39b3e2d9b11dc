"""Simulated JEM-RMS/SFA plant: flexible-joint dynamics, sensors, plant node, HIL bridge."""

from setuptools import find_packages, setup

PACKAGE = "jem_dynamics_sim"

# Params and scenarios live at the repository root (shared by all packages);
# they are installed into this package's share folder for ros2 run/launch.
PARAMS = "../../params"
DATA_FILES = [
    (
        f"share/{PACKAGE}/params",
        [f"{PARAMS}/{f}" for f in ["plant.yaml", "hil_bridge.yaml", "hil_target.yaml"]],
    ),
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=DATA_FILES,
    install_requires=["setuptools", "numpy", "PyYAML"],
    zip_safe=False,
    maintainer="JEM-RMS/SFA control suite maintainers",
    maintainer_email="maintainers@jem-rms-sfa.invalid",
    description=__doc__,
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "jem_plant = jem_dynamics_sim.plant_node:main",
            "jem_hil_bridge = jem_dynamics_sim.hil_bridge_node:main",
            "jem_hil_target = jem_dynamics_sim.hil_target:main",
        ],
    },
)
