"""URDF collision elements become bounded convex colliders that contain the shapes
(checked against the shapes' closed forms: box corners, cylinder rims, sphere points,
mesh vertices), in the link frame; bad references fail naming the file and link."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

pytest.importorskip("yourdfpy", reason="yourdfpy is in the 'test' extra")
trimesh = pytest.importorskip("trimesh", reason="trimesh is in the 'test' extra")

from dlgjk_jax import RobotFileError  # noqa: E402
from dlgjk_jax._src.robots.urdf_reader import urdf_colliders  # noqa: E402

CONTAIN_ATOL_M = 1e-9  # rounding of hull planes and of the origin transform

URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="base">
    <collision name="plate">
      <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.5"/>
      <geometry><box size="0.4 0.2 0.1"/></geometry>
    </collision>
  </link>
  <link name="arm">
    <collision>
      <origin xyz="0 0 0.25" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </collision>
    <collision name="knob">
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
    <collision name="shell">
      <origin xyz="0 0.1 0" rpy="0 0 0"/>
      <geometry><mesh filename="package://toy_pkg/meshes/ball.stl" scale="0.5 0.5 2.0"/></geometry>
    </collision>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def rpy_matrix(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))  # fmt: skip
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx  # URDF: fixed-axis roll, pitch, yaw


def outside_distance(vertices, points):
    eq = ConvexHull(vertices).equations
    return float((points @ eq[:, :3].T + eq[:, 3]).max())


@pytest.fixture
def toy(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.1)  # 642 vertices
    (tmp_path / "pkg" / "meshes").mkdir(parents=True)
    mesh.export(tmp_path / "pkg" / "meshes" / "ball.stl")
    path = tmp_path / "toy.urdf"
    path.write_text(URDF)
    stored = trimesh.load(tmp_path / "pkg" / "meshes" / "ball.stl", force="mesh")  # float32
    return path, stored, {"toy_pkg": str(tmp_path / "pkg")}


def test_colliders_contain_their_shapes_in_the_link_frame(toy):
    path, mesh, dirs = toy
    cols = {c.name: c for c in urdf_colliders(path, package_dirs=dirs, max_vertices=64)}
    assert set(cols) == {"plate", "arm/collision[0]", "knob", "shell"}
    assert [c.link for c in cols.values()] == ["base", "arm", "arm", "arm"]

    # Box: exactly its 8 corners, moved by the origin.
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    want = corners * [0.2, 0.1, 0.05] @ rpy_matrix(0.3, -0.2, 0.5).T + [0.1, 0.2, 0.3]
    got = cols["plate"].points
    assert len(got) == 8
    np.testing.assert_allclose(np.sort(got, 0), np.sort(want, 0), atol=1e-12)

    # Cylinder along z, turned onto x by the origin: its rims are inside the prism.
    t = np.linspace(0, 2 * np.pi, 1000)
    rim = np.stack([0.05 * np.cos(t), 0.05 * np.sin(t)], -1)
    rims = np.concatenate([np.c_[rim, np.full_like(t, s)] for s in (-0.25, 0.25)])
    rims = rims @ rpy_matrix(0, np.pi / 2, 0).T + [0, 0, 0.25]
    assert outside_distance(cols["arm/collision[0]"].points, rims) <= CONTAIN_ATOL_M
    assert np.ptp(cols["arm/collision[0]"].points[:, 0]) == pytest.approx(0.5)

    # Sphere: bounded vertex count, contains points of the sphere.
    knob = cols["knob"].points
    assert len(knob) <= 64
    u = np.random.default_rng(0).normal(size=(5000, 3))
    assert outside_distance(knob, 0.04 * u / np.linalg.norm(u, axis=1, keepdims=True)) <= 1e-12

    # Mesh: scaled, simplified to <= 64 vertices, contains every scaled mesh vertex.
    shell = cols["shell"].points
    assert len(shell) <= 64 < len(mesh.vertices)
    scaled = mesh.vertices * [0.5, 0.5, 2.0] + [0, 0.1, 0]
    assert outside_distance(shell, scaled) <= CONTAIN_ATOL_M
    assert np.ptp(shell[:, 2]) >= 0.4 - 1e-9  # the z scale (2 x 0.2 m) was applied


def test_package_dirs_as_a_list_of_folders(toy, tmp_path):
    path, _, dirs = toy
    (tmp_path / "toy_pkg").symlink_to(tmp_path / "pkg")
    cols = urdf_colliders(path, package_dirs=[str(tmp_path)])
    assert len(cols) == 4


def test_missing_mesh_and_package_name_the_link(toy, tmp_path):
    path, _, _ = toy
    with pytest.raises(RobotFileError, match=r"link 'arm' collision\[2\].*package_dirs"):
        urdf_colliders(path)
    with pytest.raises(RobotFileError, match="not found"):
        urdf_colliders(path, package_dirs={"toy_pkg": str(tmp_path / "nowhere")})
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(RobotFileError, match="bad.urdf: not well-formed"):
        urdf_colliders(bad)  # truncated: never "no colliders, nothing collides"
    empty = tmp_path / "empty.urdf"
    empty.write_text("<robot name='x'><link name='a'/></robot>")
    with pytest.raises(RobotFileError, match="no <collision> elements"):
        urdf_colliders(empty)
    with pytest.raises(RobotFileError, match="no such URDF"):
        urdf_colliders(tmp_path / "none.urdf")
