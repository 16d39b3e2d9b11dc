"""The URDF files of the package and how a ``urdf_path`` parameter names one.

Two models ship in ``urdf/``:

- ``jem_rms_sfa_identified.urdf``, the default: the geometry identified from the paper's
  section 5 outcomes within the public bounds (``docs/identification.md``; generated with
  ``jem_identify urdf --params params/models/identified_g006c10.json``);
- ``jem_rms_sfa.urdf``, the public estimate (``docs/model.md``), which
  :mod:`jem_description.geometry` parametrises.

A ``urdf_path`` is a file path or a ROS package URI, ``package://PACKAGE/RELATIVE``:
``package://jem_description/urdf/jem_rms_sfa.urdf`` selects the estimate without naming
where the package is installed. No Pinocchio here: the drawing tools read the text only.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

IDENTIFIED_URDF = "jem_rms_sfa_identified.urdf"
ESTIMATE_URDF = "jem_rms_sfa.urdf"
DEFAULT_URDF = IDENTIFIED_URDF
PACKAGE_SCHEME = "package://"


def packaged_urdf_path(name: str) -> Path:
    """Path of the URDF ``name`` in this package's ``urdf/`` folder."""
    return Path(str(resources.files("jem_description") / "urdf" / name))


def default_urdf_path() -> Path:
    """The default model: the identified geometry."""
    return packaged_urdf_path(DEFAULT_URDF)


def estimate_urdf_path() -> Path:
    """The public-estimate model (docs/model.md), the base of the parametrised geometry."""
    return packaged_urdf_path(ESTIMATE_URDF)


def resolve_urdf_path(urdf_path: str | os.PathLike[str] | None) -> Path:
    """The file a ``urdf_path`` names: empty or None is the default model, a
    ``package://PACKAGE/RELATIVE`` URI is looked up first as an installed Python package,
    then in the ament index; anything else is a file path (not checked here).

    Raises:
        ValueError: a package URI without a relative path or of an unknown package.
    """
    if urdf_path is None or not str(urdf_path):
        return default_urdf_path()
    text = str(urdf_path)
    if not text.startswith(PACKAGE_SCHEME):
        return Path(text)
    package, _, relative = text[len(PACKAGE_SCHEME) :].partition("/")
    if not package or not relative:
        raise ValueError(f"model file {text}: expected package://PACKAGE/RELATIVE/PATH")
    return _package_root(package, text) / relative


def _package_root(package: str, uri: str) -> Path:
    try:
        return Path(str(resources.files(package)))
    except (ModuleNotFoundError, TypeError, ValueError):
        pass
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(package))
    except Exception:  # not installed, AMENT_PREFIX_PATH unset, or no such package
        raise ValueError(f"model file {uri}: no package {package!r} found") from None
