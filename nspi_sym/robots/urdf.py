"""URDF files parsed into a plain kinematic-tree description (no CasADi here).

:func:`parse_urdf` reads a URDF file or XML string with the standard library's
``xml.etree.ElementTree`` and returns a :class:`RobotDescription`: links (inertials, collision
geometry), joints (type, parent, child, origin, axis, limits, mimic), the root link and a
depth-first order of the joints (parents before children). Meshes are never opened.

Units are the URDF's: m, rad, kg, kg·m², N or N·m, m/s or rad/s. An origin is ``(xyz, rpy)``;
its rotation is R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes x, y, z), mapping child coordinates
to parent coordinates.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nspi_sym.codegen.derived import note_input
from nspi_sym.errors import ModelError

SUPPORTED_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
UNSUPPORTED_JOINT_TYPES = ("floating", "planar")


def rpy_matrix(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for rpy = (roll, pitch, yaw) in rad."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


@dataclass(frozen=True)
class Origin:
    """A placement: rotation ``R`` (3×3, child to parent coordinates) and translation ``p`` (m)."""

    R: np.ndarray
    p: np.ndarray

    @staticmethod
    def identity() -> Origin:
        return Origin(np.eye(3), np.zeros(3))

    def compose(self, other: Origin) -> Origin:
        """self ∘ other: the placement of ``other``'s frame given in ``self``'s child frame."""
        return Origin(self.R @ other.R, self.R @ other.p + self.p)


@dataclass(frozen=True)
class Inertial:
    """Mass ``mass`` (kg) at ``com`` (m, link frame), inertia ``inertia`` (kg·m², about the COM, link axes)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Geometry:
    """Collision geometry of a link: ``kind`` in {"sphere", "box", "cylinder", "capsule", "mesh"}.

    ``size``: sphere (radius,), box (x, y, z) full lengths, cylinder and capsule (radius, length)
    with the axis along z of ``origin``, mesh (sx, sy, sz) scale. ``origin``: placement in the link frame.
    """

    kind: str
    size: tuple
    origin: Origin
    filename: str = ""


@dataclass
class Link:
    name: str
    inertial: Inertial | None = None
    collisions: list[Geometry] = field(default_factory=list)


@dataclass(frozen=True)
class Limits:
    """Position (m or rad; ±inf when absent), velocity and effort limits (inf when absent)."""

    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf
    effort: float = np.inf


@dataclass(frozen=True)
class Mimic:
    """q_joint = multiplier · q_leader + offset."""

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass
class Joint:
    """A URDF joint; ``axis`` is a unit vector in the joint (= child link) frame."""

    name: str
    type: str
    parent: str
    child: str
    origin: Origin
    axis: np.ndarray
    limits: Limits
    mimic: Mimic | None = None

    @property
    def movable(self) -> bool:
        return self.type != "fixed"


@dataclass
class RobotDescription:
    """A kinematic tree: ``joints`` in depth-first order from ``root`` (every parent before its children)."""

    name: str
    root: str
    links: dict[str, Link]
    joints: list[Joint]
    source: str = "<string>"

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise ModelError(f"robot {self.name!r} has no joint {name!r}; joints are {[j.name for j in self.joints]}")

    def __post_init__(self):
        self._parent_of = {j.child: j for j in self.joints}

    def parent_joint(self, link: str) -> Joint | None:
        """The joint whose child is ``link`` (None for the root)."""
        return self._parent_of.get(link)


# ----------------------------------------------------------------------------- parsing helpers


def _floats(text, n: int, what: str, default=None) -> np.ndarray:
    if text is None:
        if default is None:
            raise ModelError(f"{what} is missing")
        return np.asarray(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise ModelError(f"{what}={text!r} must be {n} numbers") from None
    if values.size != n or not np.all(np.isfinite(values)):
        raise ModelError(f"{what}={text!r} must be {n} finite numbers")
    return values


def _float(
    element, attr: str, what: str, default=None, *, infinite: bool = False, minimum=None, positive: bool = False
) -> float:
    """The number ``attr`` of ``element``: never NaN, ±inf only if ``infinite``, ≥ ``minimum``, > 0 if ``positive``."""
    text = element.get(attr) if element is not None else None
    if text is None:
        if default is None:
            raise ModelError(f"{what}: attribute {attr!r} is missing")
        return float(default)
    try:
        value = float(text)
    except ValueError:
        raise ModelError(f"{what}: {attr}={text!r} is not a number") from None
    tag = f"<{element.tag} {attr}={text!r}>"
    if value != value or (not infinite and not np.isfinite(value)):
        kind = "a number (inf for no limit)" if infinite else "a finite number"
        raise ModelError(f"{what}: {tag} must be {kind}; fix the attribute")
    if positive and not value > 0:
        raise ModelError(f"{what}: {tag} must be > 0; fix the attribute")
    if minimum is not None and value < minimum:
        raise ModelError(f"{what}: {tag} must be ≥ {minimum:g}; fix the attribute")
    return value


def _origin(element, what: str) -> Origin:
    if element is None:
        return Origin.identity()
    xyz = _floats(element.get("xyz"), 3, f"{what} origin xyz", default=(0, 0, 0))
    rpy = _floats(element.get("rpy"), 3, f"{what} origin rpy", default=(0, 0, 0))
    return Origin(rpy_matrix(rpy), xyz)


def _inertial(element, link: str) -> Inertial | None:
    if element is None:
        return None
    what = f"link {link!r} inertial"
    mass = _float(element.find("mass"), "value", what, default=None) if element.find("mass") is not None else 0.0
    origin = _origin(element.find("origin"), what)
    ie = element.find("inertia")
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ixx, ixy, ixz, iyy, iyz, izz = (_float(ie, n, what, default=0.0) for n in names) if ie is not None else (0.0,) * 6
    local = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    # the inertia is given in the axes of the inertial origin: rotate it into the link axes
    return Inertial(mass, origin.p, origin.R @ local @ origin.R.T)


def _geometry(element, link: str) -> Geometry | None:
    what = f"link {link!r} collision"
    geo = element.find("geometry")
    if geo is None or len(geo) == 0:
        raise ModelError(f"{what} has no <geometry>")
    shape = geo[0]
    origin = _origin(element.find("origin"), what)
    if shape.tag == "sphere":
        return Geometry("sphere", (_float(shape, "radius", what, positive=True),), origin)
    if shape.tag == "box":
        size = _floats(shape.get("size"), 3, f"{what} box size")
        if not np.all(size > 0):
            raise ModelError(f"{what}: <box size={shape.get('size')!r}> must be 3 lengths > 0 (m); fix the attribute")
        return Geometry("box", tuple(size), origin)
    if shape.tag in ("cylinder", "capsule"):
        size = (_float(shape, "radius", what, positive=True), _float(shape, "length", what, minimum=0.0))
        return Geometry(shape.tag, size, origin)
    if shape.tag == "mesh":
        scale = tuple(_floats(shape.get("scale"), 3, f"{what} mesh scale", default=(1, 1, 1)))
        return Geometry("mesh", scale, origin, shape.get("filename", ""))
    raise ModelError(f"{what}: unknown geometry <{shape.tag}>; URDF knows sphere, box, cylinder, mesh")


def _joint(element, links: dict[str, Link]) -> Joint:
    name = element.get("name")
    if not name:
        raise ModelError("a <joint> has no name attribute; every URDF joint needs a unique name")
    jtype = element.get("type")
    if jtype in UNSUPPORTED_JOINT_TYPES:
        raise ModelError(
            f"joint {name!r} has type {jtype!r}, which is not supported; supported types are "
            f"{', '.join(SUPPORTED_JOINT_TYPES)} (a floating base needs a model of its own, lock or remove the joint)"
        )
    if jtype not in SUPPORTED_JOINT_TYPES:
        raise ModelError(f"joint {name!r} has unknown type {jtype!r}; supported types are {SUPPORTED_JOINT_TYPES}")
    ends = {}
    for tag in ("parent", "child"):
        sub = element.find(tag)
        link = sub.get("link") if sub is not None else None
        if link is None:
            raise ModelError(f"joint {name!r} has no <{tag} link=...>")
        if link not in links:
            raise ModelError(f"joint {name!r}: its {tag} link {link!r} is not a <link> of the robot")
        ends[tag] = link
    if ends["parent"] == ends["child"]:
        raise ModelError(f"joint {name!r} joins link {ends['parent']!r} to itself (a cycle)")
    axis = _floats(
        element.find("axis").get("xyz") if element.find("axis") is not None else None,
        3,
        f"joint {name!r} axis",
        default=(1, 0, 0),
    )
    norm = float(np.linalg.norm(axis))
    if jtype != "fixed" and norm < 1e-12:
        raise ModelError(f"joint {name!r} has a zero axis {axis.tolist()}; give a direction, e.g. '0 0 1'")
    axis = axis / norm if norm > 0 else axis
    lim = element.find("limit")
    if jtype in ("revolute", "prismatic") and lim is None:
        raise ModelError(f"{jtype} joint {name!r} has no <limit>; URDF requires one (or use type 'continuous')")
    what = f"joint {name!r} limit"
    limits = Limits()
    if lim is not None and jtype != "fixed":
        lower = _float(lim, "lower", what, default=0.0, infinite=True) if jtype != "continuous" else -np.inf
        upper = _float(lim, "upper", what, default=0.0, infinite=True) if jtype != "continuous" else np.inf
        if lower > upper:
            raise ModelError(f"{what}: lower={lower} > upper={upper}")
        velocity = _float(lim, "velocity", what, default=np.inf, infinite=True, minimum=0.0)
        effort = _float(lim, "effort", what, default=np.inf, infinite=True, minimum=0.0)
        limits = Limits(lower, upper, velocity, effort)
    mim = element.find("mimic")
    mimic = None
    if mim is not None and jtype != "fixed":
        leader = mim.get("joint")
        if not leader:
            raise ModelError(f"joint {name!r}: <mimic> needs a joint attribute")
        mimic = Mimic(
            leader,
            _float(mim, "multiplier", f"joint {name!r} mimic", 1.0),
            _float(mim, "offset", f"joint {name!r} mimic", 0.0),
        )
    return Joint(
        name,
        jtype,
        ends["parent"],
        ends["child"],
        _origin(element.find("origin"), f"joint {name!r}"),
        axis,
        limits,
        mimic,
    )


def _read(source) -> tuple[ET.Element, str]:
    if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip().startswith("<")):
        path = os.fspath(source)
        if not os.path.isfile(path):
            raise ModelError(f"URDF file {path!r} does not exist (give a path to a .urdf file or the XML text itself)")
        data = Path(path).read_bytes()
        note_input(data)  # part of the recipe of a build being recorded (nspi_sym.codegen.derived)
        try:
            return ET.fromstring(data), path
        except ET.ParseError as exc:
            raise ModelError(f"URDF file {path!r} does not parse as XML: {exc}") from None
    if not isinstance(source, str):
        raise ModelError(f"from_urdf needs a path or an XML string, got {type(source).__name__}")
    note_input(source.encode())
    try:
        return ET.fromstring(source), "<string>"
    except ET.ParseError as exc:
        raise ModelError(f"the URDF string does not parse as XML: {exc}") from None


def parse_urdf(source) -> RobotDescription:
    """Parse a URDF file path (str or Path) or XML string into a :class:`RobotDescription`.

    Raises :class:`ModelError` naming the element for: XML that does not parse, a root that is
    not ``<robot>``, duplicate names, a joint whose parent or child link is missing, a link with
    two parent joints, a cycle, several root links or an unsupported joint type. Mimic leaders
    are checked by :class:`~nspi_sym.robots.Robot` when mimic joints follow them.
    """
    root, origin = _read(source)
    if root.tag != "robot":
        raise ModelError(f"{origin}: the root element is <{root.tag}>, a URDF's root must be <robot>")
    links: dict[str, Link] = {}
    for el in root.findall("link"):
        name = el.get("name")
        if not name:
            raise ModelError(f"{origin}: a <link> has no name attribute")
        if name in links:
            raise ModelError(f"{origin}: two links are named {name!r}; link names must be unique")
        links[name] = Link(
            name, _inertial(el.find("inertial"), name), [_geometry(c, name) for c in el.findall("collision")]
        )
    if not links:
        raise ModelError(f"{origin}: the robot has no <link>")
    joints: list[Joint] = []
    joint_names: set[str] = set()
    for el in root.findall("joint"):
        j = _joint(el, links)
        if j.name in joint_names:
            raise ModelError(f"{origin}: two joints are named {j.name!r}; joint names must be unique")
        joint_names.add(j.name)
        joints.append(j)
    parent_of: dict[str, Joint] = {}
    for j in joints:
        if j.child in parent_of:
            raise ModelError(
                f"link {j.child!r} is the child of both joints {parent_of[j.child].name!r} and {j.name!r}; "
                f"a URDF must be a tree (each link has at most one parent joint)"
            )
        parent_of[j.child] = j
    roots = [name for name in links if name not in parent_of]
    if not roots:
        raise ModelError(f"{origin}: every link has a parent joint, so the joints form a cycle; a URDF must be a tree")
    children: dict[str, list[Joint]] = {name: [] for name in links}
    for j in joints:
        children[j.parent].append(j)
    ordered = _depth_first(roots[0], children)
    reached = {roots[0]} | {j.child for j in ordered}
    unreached = [name for name in links if name not in reached]
    if unreached:
        cyclic = [n for n in unreached if n in parent_of]
        if cyclic:
            raise ModelError(
                f"links {cyclic} are not reachable from the root link {roots[0]!r}: their joints form a cycle "
                f"(e.g. joint {parent_of[cyclic[0]].name!r}); a URDF must be a tree"
            )
        raise ModelError(f"{origin}: the robot has several root links {roots}; join them with joints into one tree")
    return RobotDescription(root.get("name", "robot"), roots[0], links, ordered, origin)


def _depth_first(root: str, children: dict[str, list[Joint]]) -> list[Joint]:
    out: list[Joint] = []
    stack = list(reversed(children[root]))
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(children[j.child]))
    return out
