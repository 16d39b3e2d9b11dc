"""The arm model with its unknown numbers as parameters: a URDF from a parameter vector.

The public-estimate URDF (``urdf/jem_rms_sfa.urdf``) fixes one estimate of every per-link number
(``docs/model.md``). What is public about the arm is a handful of facts: the total main-arm
length (the x offsets from the shoulder-yaw axis to the SFA shoulder sum to 9.85 m), the
SFA length (1.74 m from j7 to the tool point, inside the public 1.5-2.2 m), the masses
(780 kg main arm, 190 kg SFA), the joint sequence and axes, z6 parallel to z7 and "only
slightly displaced", the paper's q0 and path. :data:`PARAMETERS` are the numbers in between,
each with bounds that keep all of those facts true anywhere in the box:

- length splits move length between two segments (the sums are kept exactly);
- mass splits move mass between links of the same arm (the totals are kept exactly);
- lateral joint offsets (y and z of a joint origin, perpendicular to the link) leave the
  x sums, every axis direction and so every parallelism as they are;
- the z6/z7 displacement is a distance and a direction in the plane normal to z6;
- CoM offsets of link 6 (the end-effector hardware).

Inertias stay the solid cylinders of ``docs/model.md``: a link's inertia about its CoM is
the estimate's value scaled, per axis, by the ratio of the cylinder inertia with the new mass
and length to the one with the estimate's mass and length (same radius), so the nominal vector
reproduces the estimate's numbers exactly. CoMs on the link axis move with the link length.

Pure Python and numpy (the URDF is generated as text; loading it is
:func:`jem_description.model.load_model`'s job)::

    from jem_description import geometry
    x = geometry.nominal()                       # the public estimate
    text = geometry.urdf_text(x)                 # the URDF of a parameter vector
    u = geometry.to_unit(x)                      # the normalised box [0, 1]^n
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from xml.etree import ElementTree

import numpy as np

from jem_description.files import estimate_urdf_path


@dataclass(frozen=True)
class Param:
    """One free number of the model: name, the estimate's value, bounds, unit and meaning."""

    name: str
    nominal: float
    lower: float
    upper: float
    unit: str
    what: str


# The bounds: lateral offsets up to 0.10 m (a housing's radius: 0.18-0.25 m); length splits
# up to 0.3 m of a boom and 0.1 m of a wrist segment (every segment stays >= 0.1 m long);
# mass splits up to 30 kg of a main-arm link and 10 kg of an SFA link (every link keeps
# >= 15 kg). "Slightly displaced" z6/z7: 0.03-0.20 m. The direction angle covers a half
# turn: the other half mirrors the arm (docs/model.md).
PARAMETERS: tuple[Param, ...] = (
    Param("boom_split", 0.0, -0.3, 0.3, "m", "j3 origin x = 4.10 + s, j4 origin x = 4.20 - s"),
    Param("wrist_split_5", 0.0, -0.1, 0.1, "m", "j5 origin x = 0.35 + s (taken from j7's 0.75)"),
    Param("wrist_split_6", 0.0, -0.15, 0.15, "m", "j6 origin x = 0.45 + s (taken from j7's)"),
    Param("z67_distance", 0.10, 0.03, 0.20, "m", "distance between the parallel z6 and z7"),
    Param(
        "z67_angle",
        0.0,
        -math.pi / 2,
        math.pi / 2,
        "rad",
        "direction of the z7 displacement in link 6's y-z plane: (y, z) = d (cos a, sin a)",
    ),
    Param("j5_offset_y", 0.0, -0.1, 0.1, "m", "j5 (wrist yaw) origin y"),
    Param("j5_offset_z", 0.0, -0.1, 0.1, "m", "j5 (wrist yaw) origin z"),
    Param("j8_offset_y", 0.0, -0.1, 0.1, "m", "j8 (SFA shoulder pitch) origin y"),
    Param("j8_offset_z", 0.0, -0.1, 0.1, "m", "j8 (SFA shoulder pitch) origin z"),
    Param("j11_offset_y", 0.0, -0.05, 0.05, "m", "j11 (SFA wrist yaw) origin y"),
    Param("j11_offset_z", 0.0, -0.05, 0.05, "m", "j11 (SFA wrist yaw) origin z"),
    Param("sfa_boom_split", 0.0, -0.1, 0.1, "m", "j9 origin x = 0.55 + s, j10 origin x = 0.55 - s"),
    Param("boom_mass_split", 0.0, -30.0, 30.0, "kg", "link 2 = 190 + m, link 3 = 170 - m"),
    Param(
        "wrist_mass_split",
        0.0,
        -30.0,
        30.0,
        "kg",
        "link 6 = 180 + m, links 4 and 5 = 60 - m/2 each",
    ),
    Param("sfa_mass_split", 0.0, -10.0, 10.0, "kg", "link 8 = 35 + m, link 9 = 30 - m"),
    Param("link6_com_y", 0.0, -0.05, 0.05, "m", "link 6 CoM y"),
    Param("link6_com_z", 0.02, -0.05, 0.05, "m", "link 6 CoM z"),
)
NAMES: tuple[str, ...] = tuple(p.name for p in PARAMETERS)
N_PARAMS = len(PARAMETERS)

# Cylinder radii of the links (docs/model.md, "Inertias") and the axis each is drawn along.
_RADIUS = {1: 0.25, 2: 0.18, 3: 0.18, 4: 0.20, 5: 0.20, 6: 0.22, 7: 0.10}
_RADIUS.update({8: 0.08, 9: 0.08, 10: 0.08, 11: 0.08, 12: 0.10})
_AXIAL = {1: 2}  # link 1 is the vertical shoulder housing (z); the others lie along x (0)


def nominal() -> np.ndarray:
    """The parameter vector of the public-estimate URDF."""
    return np.array([p.nominal for p in PARAMETERS])


def lower() -> np.ndarray:
    return np.array([p.lower for p in PARAMETERS])


def upper() -> np.ndarray:
    return np.array([p.upper for p in PARAMETERS])


def to_unit(x: Sequence[float]) -> np.ndarray:
    """Parameters -> the normalised box [0, 1]^n."""
    lo, hi = lower(), upper()
    return (np.asarray(x, dtype=float) - lo) / (hi - lo)


def from_unit(u: Sequence[float]) -> np.ndarray:
    """The normalised box [0, 1]^n -> parameters (clipped to the bounds)."""
    lo, hi = lower(), upper()
    return lo + np.clip(np.asarray(u, dtype=float), 0.0, 1.0) * (hi - lo)


def as_dict(x: Sequence[float]) -> dict[str, float]:
    return {n: float(v) for n, v in zip(NAMES, x, strict=True)}


def vector(values: Mapping[str, float] | Sequence[float]) -> np.ndarray:
    """A parameter vector from a dict (missing names take the estimate's value) or a sequence.

    Raises:
        ValueError: an unknown name, a wrong length, a value out of its bounds.
    """
    if isinstance(values, Mapping):
        unknown = set(values) - set(NAMES)
        if unknown:
            raise ValueError(f"model parameter {sorted(unknown)[0]!r}: unknown")
        x = np.array([float(values.get(p.name, p.nominal)) for p in PARAMETERS])
    else:
        x = np.asarray(values, dtype=float).reshape(-1)
        if x.size != N_PARAMS:
            raise ValueError(f"model parameters: {x.size} values, expected {N_PARAMS}")
    for p, v in zip(PARAMETERS, x, strict=True):
        if not (math.isfinite(v) and p.lower - 1e-12 <= v <= p.upper + 1e-12):
            raise ValueError(f"model parameter {p.name} = {v}: outside [{p.lower}, {p.upper}]")
    return x


def _template() -> ElementTree.ElementTree:
    return ElementTree.ElementTree(ElementTree.fromstring(estimate_urdf_path().read_text()))


def _floats(text: str) -> list[float]:
    return [float(v) for v in text.split()]


def _text(values: Sequence[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def _cylinder(m: float, length: float, r: float, axial: int) -> np.ndarray:
    """Principal inertias (x, y, z) of a solid cylinder along axis ``axial``."""
    transverse = m * (3.0 * r * r + length * length) / 12.0
    out = np.full(3, transverse)
    out[axial] = m * r * r / 2.0
    return out


def urdf_text(x: Sequence[float] | Mapping[str, float]) -> str:
    """The URDF of parameter vector ``x`` (the estimate's URDF with its free numbers replaced).

    Raises:
        ValueError: as :func:`vector`.
    """
    v = as_dict(vector(x))
    tree = _template()
    root = tree.getroot()
    joints = {j.get("name"): j for j in root.iter("joint")}
    links = {ln.get("name"): ln for ln in root.iter("link")}

    def origin(joint: str) -> list[float]:
        return _floats(joints[joint].find("origin").get("xyz"))

    # Shipped segment lengths (the x offsets) and link data, before any change.
    seg0 = {i: origin(f"j{i + 1}")[0] for i in range(1, 12)}  # link i runs to joint i + 1
    seg0[12] = origin("tool_joint")[0]
    seg0[1] = origin("j2")[2]  # the vertical housing
    xyz = {name: origin(name) for name in joints}
    xyz["j3"][0] += v["boom_split"]
    xyz["j4"][0] -= v["boom_split"]
    xyz["j5"][0] += v["wrist_split_5"]
    xyz["j6"][0] += v["wrist_split_6"]
    xyz["j7"][0] -= v["wrist_split_5"] + v["wrist_split_6"]
    d, a = v["z67_distance"], v["z67_angle"]
    xyz["j7"][1], xyz["j7"][2] = d * math.cos(a), d * math.sin(a)
    for j in ("j5", "j8", "j11"):
        xyz[j][1], xyz[j][2] = v[f"{j}_offset_y"], v[f"{j}_offset_z"]
    xyz["j9"][0] += v["sfa_boom_split"]
    xyz["j10"][0] -= v["sfa_boom_split"]
    for name, joint in joints.items():
        if xyz[name] != origin(name):
            joint.find("origin").set("xyz", _text(xyz[name]))

    seg = {i: xyz[f"j{i + 1}"][0] for i in range(1, 12)}
    seg[12] = xyz["tool_joint"][0]
    seg[1] = xyz["j2"][2]
    dm = {i: 0.0 for i in range(1, 13)}
    dm[2], dm[3] = v["boom_mass_split"], -v["boom_mass_split"]
    dm[6], dm[4], dm[5] = (
        v["wrist_mass_split"],
        -v["wrist_mass_split"] / 2,
        -v["wrist_mass_split"] / 2,
    )
    dm[8], dm[9] = v["sfa_mass_split"], -v["sfa_mass_split"]
    for i in range(1, 13):
        inertial = links[f"link{i}"].find("inertial")
        mass_el, inertia_el, com_el = (inertial.find(t) for t in ("mass", "inertia", "origin"))
        m0 = float(mass_el.get("value"))
        m = m0 + dm[i]
        axial = _AXIAL.get(i, 0)
        com = _floats(com_el.get("xyz"))
        new_com = list(com)
        new_com[axial] = com[axial] * seg[i] / seg0[i]  # CoM moves with the link length
        if i == 6:
            new_com[1], new_com[2] = v["link6_com_y"], v["link6_com_z"]
        ratio = _cylinder(m, seg[i], _RADIUS[i], axial) / _cylinder(m0, seg0[i], _RADIUS[i], axial)
        if m != m0:
            mass_el.set("value", repr(m))
        if new_com != com:
            com_el.set("xyz", _text(new_com))
        if not np.all(ratio == 1.0):
            for k, key in enumerate(("ixx", "iyy", "izz")):
                inertia_el.set(key, repr(float(inertia_el.get(key)) * float(ratio[k])))
        # The visual is the cylinder the inertia is computed from.
        visual = links[f"link{i}"].find("visual")
        if visual is not None and seg[i] != seg0[i]:
            vo = visual.find("origin")
            vxyz = _floats(vo.get("xyz"))
            vxyz[axial] = seg[i] / 2.0
            vo.set("xyz", _text(vxyz))
            visual.find("geometry/cylinder").set("length", repr(seg[i]))
    body = ElementTree.tostring(root, encoding="unicode")
    comment = (
        "<!-- Generated by jem_description.geometry from the parameters: "
        + ", ".join(f"{k}={val:.6g}" for k, val in v.items())
        + " -->"
    )
    return f'<?xml version="1.0"?>\n{comment}\n{body}\n'
