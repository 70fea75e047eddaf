"""nspi_sym.robots.urdf: what the parser reads, and the errors of bad files (each naming the element)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nspi_sym.errors import ModelError
from nspi_sym.robots import Robot, parse_urdf
from nspi_sym.robots.urdf import rpy_matrix

THREE_LINK = Path(__file__).parent / "data" / "three_link.urdf"


def urdf(body: str, name: str = "bad") -> str:
    return f'<?xml version="1.0"?>\n<robot name="{name}">\n{body}\n</robot>'


LINKS = '<link name="a"/><link name="b"/><link name="c"/>'


def joint(name, parent, child, jtype="revolute", extra='<limit lower="-1" upper="1" effort="1" velocity="1"/>'):
    return f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/><child link="{child}"/>{extra}</joint>'


def test_reads_the_tree_limits_inertials_and_geometry():
    d = parse_urdf(THREE_LINK)
    assert d.name == "three_link" and d.root == "base"
    assert [j.name for j in d.joints] == ["shoulder", "elbow", "extend", "tool_mount", "tip_mount"]
    elbow, extend = d.joint("elbow"), d.joint("extend")
    assert elbow.type == "continuous" and elbow.limits.lower == -np.inf and elbow.limits.velocity == 3.0
    assert (extend.limits.lower, extend.limits.upper, extend.limits.velocity, extend.limits.effort) == (
        -0.05,
        0.1,
        0.5,
        50.0,
    )
    np.testing.assert_allclose(extend.axis, [0.6, 0.0, 0.8])
    np.testing.assert_allclose(elbow.origin.R, rpy_matrix([0.2, -0.1, 0.0]))
    np.testing.assert_allclose(elbow.origin.p, [0, 0, 0.4])
    upper = d.links["upper"].inertial
    assert upper.mass == 2.0
    # the inertia is given in the inertial origin's axes (roll 0.1): rotated into the link axes
    R = rpy_matrix([0.1, 0, 0])
    local = np.array([[0.03, 0.001, 0], [0.001, 0.03, 0], [0, 0, 0.004]])
    np.testing.assert_allclose(upper.inertia, R @ local @ R.T)
    kinds = {name: [g.kind for g in link.collisions] for name, link in d.links.items()}
    assert kinds == {
        "base": ["box"],
        "upper": ["cylinder"],
        "fore": ["cylinder"],
        "slider": ["sphere"],
        "tool": ["box"],
        "tip": [],
    }


def test_rpy_is_fixed_axes_xyz():
    """R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = 0.3, -0.7, 1.1
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_matrix([r, p, y]), Rz @ Ry @ Rx, atol=1e-15)


def test_string_and_path_give_the_same_description():
    a, b = parse_urdf(THREE_LINK), parse_urdf(THREE_LINK.read_text())
    assert [j.name for j in a.joints] == [j.name for j in b.joints]
    assert a.source == str(THREE_LINK) and b.source == "<string>"


def test_depth_first_order_on_branches():
    text = urdf(
        '<link name="r"/><link name="l1"/><link name="l2"/><link name="r1"/>'
        + joint("left", "r", "l1")
        + joint("right", "r", "r1")
        + joint("left2", "l1", "l2")
    )
    assert [j.name for j in parse_urdf(text).joints] == ["left", "left2", "right"]


BAD = [
    ("<robot name='x'><link name='a'></robot>", "does not parse as XML"),
    ("<model name='x'/>", "root element is <model>"),
    (urdf(LINKS + joint("j1", "a", "missing_link")), "joint 'j1': its child link 'missing_link' is not a <link>"),
    (urdf(LINKS + joint("j1", "nowhere", "b")), "joint 'j1': its parent link 'nowhere' is not a <link>"),
    (
        urdf(LINKS + joint("j1", "a", "b") + joint("j2", "b", "c") + joint("j3", "c", "b")),
        "link 'b' is the child of both joints 'j1' and 'j3'",
    ),
    (
        urdf(LINKS + joint("j1", "a", "b") + joint("j2", "b", "c") + joint("j3", "c", "a")),
        "every link has a parent joint, so the joints form a cycle",
    ),
    (
        urdf(
            '<link name="a"/><link name="b"/><link name="c"/><link name="d"/>'
            + joint("j1", "a", "b")
            + joint("j2", "c", "d")
            + joint("j3", "d", "c")
        ),
        "joint 'j3'",
    ),
    (urdf(LINKS + joint("j1", "a", "a")), "joint 'j1' joins link 'a' to itself"),
    (urdf(LINKS + joint("base_free", "a", "b", "floating", "")), "joint 'base_free' has type 'floating'"),
    (
        urdf(LINKS + joint("slide2d", "a", "b", "planar", "")),
        "joint 'slide2d' has type 'planar', which is not supported",
    ),
    (urdf(LINKS + joint("j1", "a", "b", "spherical", "")), "joint 'j1' has unknown type 'spherical'"),
    (urdf(LINKS + joint("j1", "a", "b", "revolute", "")), "revolute joint 'j1' has no <limit>"),
    (
        urdf(LINKS + joint("j1", "a", "b", "revolute", '<axis xyz="0 0 0"/><limit lower="0" upper="1"/>')),
        "joint 'j1' has a zero axis",
    ),
    (urdf(LINKS + joint("j1", "a", "b", "revolute", '<limit lower="1" upper="0"/>')), "lower=1.0 > upper=0.0"),
    (urdf(LINKS + joint("j1", "a", "b") + joint("j2", "a", "c")).replace('"c"', '"b"', 1), "two links are named 'b'"),
    (urdf('<link name="a"/><link name="b"/>'), "several root links ['a', 'b']"),
    (
        urdf('<link name="a"><collision><geometry><cone/></geometry></collision></link>'),
        "link 'a' collision: unknown geometry <cone>",
    ),
    (urdf('<link name="a"><inertial><mass value="heavy"/></inertial></link>'), "link 'a' inertial: value='heavy'"),
]


@pytest.mark.parametrize("text, message", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_urdf_is_named(text, message):
    with pytest.raises(ModelError) as info:
        parse_urdf(text)
    assert message in str(info.value)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ModelError, match="no_such.urdf' does not exist"):
        Robot.from_urdf(tmp_path / "no_such.urdf")
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="broken.urdf' does not parse as XML"):
        Robot.from_urdf(str(bad))
