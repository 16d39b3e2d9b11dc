"""JEM-RMS/SFA robot description: the URDF and its loader (joint names, q0, checks)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "jem_description"

DATA_FILES = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
    (f"share/{PACKAGE}/urdf", glob(f"{PACKAGE}/urdf/*.urdf")),
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["urdf/*.urdf", "py.typed"]},
    data_files=DATA_FILES,
    install_requires=["setuptools", "numpy"],
    zip_safe=False,
    maintainer="JEM-RMS/SFA control suite maintainers",
    maintainer_email="maintainers@jem-rms-sfa.invalid",
    description=__doc__,
    license="Apache-2.0",
    python_requires=">=3.10",
)
