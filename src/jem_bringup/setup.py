"""JEM-RMS/SFA bringup: the scenarios, jem_sim (ROS graph, offline, HIL), the launch file."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "jem_bringup"

# Params and scenarios live at the repository root (shared by all packages);
# the scenarios and sweep specs are installed into this package's share folder for ros2 launch.
PARAMS = "../../params"
DATA_FILES = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
    (f"share/{PACKAGE}/params/scenarios", sorted(glob(f"{PARAMS}/scenarios/*.yaml"))),
    (f"share/{PACKAGE}/params/sweeps", sorted(glob(f"{PARAMS}/sweeps/*.yaml"))),
    (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=DATA_FILES,
    install_requires=["setuptools", "numpy", "PyYAML", "distributed", "pyarrow"],
    zip_safe=False,
    maintainer="JEM-RMS/SFA control suite maintainers",
    maintainer_email="maintainers@jem-rms-sfa.invalid",
    description=__doc__,
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "jem_sim = jem_bringup.sim_cli:main",
            "jem_sweep = jem_bringup.sweep.cli:main",
            "jem_identify = jem_bringup.identify:main",
        ],
    },
)
