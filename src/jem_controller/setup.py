"""JEM-RMS/SFA path tracking: rmc, vsc and mcc laws, det A switching, controller node."""

from setuptools import find_packages, setup

PACKAGE = "jem_controller"

# Params live at the repository root (shared by all packages); the controller's is
# installed into this package's share folder for ros2 run.
PARAMS = "../../params"
DATA_FILES = [
    (f"share/{PACKAGE}/params", [f"{PARAMS}/{f}" for f in ["controller.yaml"]]),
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
            "jem_controller = jem_controller.controller_node:main",
        ],
    },
)
