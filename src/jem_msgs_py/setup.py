"""Wire contract of the JEM-RMS/SFA suite: topics, QoS, conversions, params, bag tools."""

from setuptools import find_packages, setup

PACKAGE = "jem_msgs_py"

# Params and scenarios live at the repository root (shared by all packages);
# they are installed into this package's share folder for ros2 run/launch.
PARAMS = "../../params"
DATA_FILES = [
    (
        f"share/{PACKAGE}/params",
        [f"{PARAMS}/{f}" for f in ["recorder.yaml", "replay.yaml", "view.yaml"]],
    ),
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed", "bag/share/*/msg/*"]},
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
            "jem_recorder = jem_msgs_py.recorder_node:main",
            "jem_replay = jem_msgs_py.replay_node:main",
            "jem_bag = jem_msgs_py.bag_cli:main",
            "jem_plot = jem_msgs_py.plot_cli:main",
            "jem_view = jem_msgs_py.view_node:main",
        ],
    },
)
