"""URDF collision elements become bounded convex colliders that contain the shapes
(checked against the shapes' closed forms: box corners, cylinder rims, sphere points,
mesh vertices), in the link frame; bad references fail naming the file and link."""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

pytest.importorskip("yourdfpy", reason="yourdfpy is in the 'test' extra")
trimesh = pytest.importorskip("trimesh", reason="trimesh is in the 'test' extra")

from dlgjk_jax import RobotFileError  # noqa: E402
from dlgjk_jax.urdf import urdf_colliders  # noqa: E402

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


CHAIN_URDF = """<?xml version="1.0"?>
<robot name="chain">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
  <link name="other"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0.1 0 0.2" rpy="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.3 0" rpy="0.2 0.1 0"/><axis xyz="0.6 0 0.8"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="j3" type="fixed">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.15" rpy="1.0 -0.5 0.25"/><axis xyz="0 0 0"/>
  </joint>
  <joint name="j4" type="continuous">
    <parent link="l3"/><child link="tip"/>
    <origin xyz="0.05 0.05 0"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="j5" type="revolute">
    <parent link="base"/><child link="other"/>
    <axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def chain_file(tmp_path):
    path = tmp_path / "chain.urdf"
    path.write_text(CHAIN_URDF)
    return path


def test_chain_reads_joints_in_order_and_names_bad_links(tmp_path):
    from dlgjk_jax.urdf import urdf_chain

    path = chain_file(tmp_path)
    chain = urdf_chain(path, "base", "tip")
    assert [j.name for j in chain] == ["j1", "j2", "j3", "j4"]
    assert [j.type for j in chain] == ["revolute", "prismatic", "fixed", "continuous"]
    assert (chain[1].lower, chain[1].upper) == (0.0, 0.5)
    assert (chain[3].lower, chain[3].upper) == (-np.pi, np.pi)  # continuous
    with pytest.raises(RobotFileError, match="not below"):
        urdf_chain(path, "l1", "other")
    with pytest.raises(RobotFileError, match="no link"):
        urdf_chain(path, "base", "hand")


@pytest.mark.parametrize("batch", [(), (1,), (3, 2)])
def test_chain_frames_equal_yourdfpy(tmp_path, batch):
    """`kinematics.chain_frames` (jitted, vmapped) against yourdfpy's forward kinematics;
    its gradient against central differences."""
    import jax
    import jax.numpy as jnp
    import yourdfpy

    from dlgjk_jax.kinematics import chain_frames
    from dlgjk_jax.urdf import chain_arrays, urdf_chain

    path = chain_file(tmp_path)
    chain = urdf_chain(path, "base", "tip")
    origins, axes, prismatic = (jnp.asarray(a) for a in chain_arrays(chain))
    moving = np.array([j.type != "fixed" for j in chain])
    rng = np.random.default_rng(1)
    q_moving = rng.uniform([-2, 0, -np.pi], [2, 0.5, np.pi], batch + (3,))
    q = np.zeros(batch + (len(chain),))
    q[..., moving] = q_moving

    fn = jax.jit(lambda x: chain_frames(origins, axes, prismatic, x))
    for _ in batch:
        fn = jax.vmap(fn)
    got = np.asarray(fn(jnp.asarray(q, jnp.float64)))  # x64 is on (conftest)
    ref = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    flat_q, flat_got = q_moving.reshape(-1, 3), got.reshape(-1, len(chain) + 1, 4, 4)
    for x, frames in zip(flat_q, flat_got, strict=True):
        ref.update_cfg({"j1": x[0], "j2": x[1], "j4": x[2], "j5": 0.0})
        np.testing.assert_allclose(frames[0], np.eye(4))
        for link, frame in zip(["l1", "l2", "l3", "tip"], frames[1:], strict=True):
            want = ref.get_transform(frame_to=link, frame_from="base")
            np.testing.assert_allclose(frame, want, atol=1e-12)

    def tip_x(x):
        return chain_frames(origins, axes, prismatic, x)[-1, 0, 3]

    x0 = jnp.asarray(q.reshape(-1, len(chain))[0], jnp.float64)
    grad = np.asarray(jax.grad(tip_x)(x0))
    eps = 1e-6
    fd = [
        (tip_x(x0.at[i].add(eps)) - tip_x(x0.at[i].add(-eps))) / (2 * eps)
        for i in range(len(chain))
    ]
    np.testing.assert_allclose(grad[moving], np.asarray(fd)[moving], atol=1e-8)
