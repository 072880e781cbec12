"""URDF files become `Robot`s: a two-arm tree with a shared torso joint, a continuous,
a prismatic and a mimic joint. References: yourdfpy's forward kinematics (its own
parser and joint model) and coal's distances of the posed hulls."""

import numpy as np
import pytest

pytest.importorskip("yourdfpy", reason="yourdfpy is in the 'test' extra")
coal = pytest.importorskip("coal", reason="coal is in the 'test' extra")

import yourdfpy  # noqa: E402

import dlgjk_jax  # noqa: E402
from dlgjk_jax import RobotFileError  # noqa: E402
from dlgjk_jax._src.geometry import hull  # noqa: E402
from dlgjk_jax._src.robots.kinematics import motion_bounds  # noqa: E402
from dlgjk_jax.judges import coal_hull  # noqa: E402

from .robot_files import ARMS, SRDF, TWO_ARMS  # noqa: E402


def _random_q(robot, rng, n):
    lower = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    upper = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lower, upper, (n, robot.n_joints))


def _yourdfpy_frames(path, robot, q):
    """{link: (4, 4)} from yourdfpy for our q (its actuated joints are ours)."""
    model = yourdfpy.URDF.load(str(path), load_meshes=False, load_collision_meshes=False)
    model.update_cfg({name: v for name, v in zip(robot.joint_names, q, strict=True)})
    return {lk.name: model.get_transform(lk.name, "base") for lk in robot.links}


def test_the_whole_robot_is_checked_by_default(twin):
    """The base and the head, in no arm, form the body group; head_pan joins q. Every
    collider pair whose links can move apart is checked: not the same rigid body, not
    joined by one joint (closed form on the twin's tree: torso carries both shoulders
    and the head; l_fore-l_hand is one rigid body)."""
    robot = dlgjk_jax.load_robot(twin, arms=ARMS)
    assert robot.arm_names == ("left", "right", "body")
    assert robot.joint_names == (
        "waist", "head_pan", "l_shoulder", "l_elbow", "r_shoulder", "r_slide",
    )  # fmt: skip
    assert [c.arm for c in robot.colliders] == ["body"] + ["left"] * 3 + ["right"] * 3 + ["body"]

    def links(a, b):
        return {
            frozenset(robot.links[robot.colliders[k].link].name for k in ij)
            for ij in robot.collider_pairs(a, b)
        }

    assert robot.pairs == (
        ("left", "right"), ("left", "body"), ("right", "body"), ("right", "right"),
        ("body", "body"),
    )  # fmt: skip
    assert len(links("left", "right")) == 9
    # the upper arms hang from torso, torso from base: base-upper arm pairs are checked
    assert links("left", "body") == {
        frozenset(p) for p in [("base", "l_upper"), ("base", "l_fore"), ("base", "l_hand"),
                               ("head", "l_upper"), ("head", "l_fore"), ("head", "l_hand")]
    }  # fmt: skip
    assert links("right", "right") == {frozenset(("r_upper", "r_finger"))}
    assert links("body", "body") == {frozenset(("base", "head"))}  # base - torso - head
    assert "left" not in {a for a, b in robot.pairs if a == b}  # l_fore+l_hand: one body
    arms_only = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    assert robot.select_pairs("arms") == arms_only.pairs == (("left", "right"),)


def test_loads_arms_joints_and_pairs(twin):
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    # arms only: the head moves no arm collider and the base is not in an arm: left out
    assert robot.joint_names == ("waist", "l_shoulder", "l_elbow", "r_shoulder", "r_slide")
    assert robot.joint_types == ("revolute", "revolute", "continuous", "revolute", "prismatic")
    assert robot.lower[2] == -np.inf and robot.upper[2] == np.inf
    assert robot.pairs == (("left", "right"),)
    assert [c.arm for c in robot.colliders] == ["left"] * 3 + ["right"] * 3
    assert len(robot.collider_pairs("left", "right")) == 9
    assert all(len(c.points) <= hull.MAX_VERTICES for c in robot.colliders)
    # the waist moves both arms; r_grip follows l_shoulder (mimic): l_shoulder moves both
    moves = robot.arm_joints()
    assert moves[:, 0].all() and moves[:, 1].all()
    assert not moves[0, 4] and moves[1, 4]


def test_forward_kinematics_equals_yourdfpy(twin, rng):
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    for q in _random_q(robot, rng, 20):
        ours = np.asarray(dlgjk_jax.forward_kinematics(robot, q))
        theirs = _yourdfpy_frames(twin, robot, q)
        for i, link in enumerate(robot.links):
            np.testing.assert_allclose(ours[i], theirs[link.name], atol=1e-12)


@pytest.mark.parametrize("batch", [(), (1,), (3, 2)])
def test_forward_kinematics_jit_batches_and_gradient(twin, rng, batch):
    """Jitted over batch shapes, equal to the single-state frames; the gradient of a
    hand coordinate against central differences (prismatic, continuous, mimic)."""
    import jax
    import jax.numpy as jnp

    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    q = _random_q(robot, rng, int(np.prod(batch))).reshape(batch + (robot.n_joints,))
    got = np.asarray(jax.jit(lambda x: dlgjk_jax.forward_kinematics(robot, x))(q))
    assert got.shape == batch + (len(robot.links), 4, 4)
    for x, frames in zip(q.reshape(-1, robot.n_joints), got.reshape(-1, len(robot.links), 4, 4),
                         strict=True):  # fmt: skip
        np.testing.assert_allclose(frames, dlgjk_jax.forward_kinematics(robot, x), atol=1e-12)
    hand, finger = robot.link_index("l_hand"), robot.link_index("r_finger")

    def coordinate(x):
        frames = dlgjk_jax.forward_kinematics(robot, x)
        return frames[hand, 0, 3] + frames[finger, 1, 3]

    x0 = jnp.asarray(q.reshape(-1, robot.n_joints)[0], jnp.float64)  # x64 is on (conftest)
    grad = np.asarray(jax.grad(coordinate)(x0))
    eps = 1e-6
    fd = [
        (coordinate(x0.at[i].add(eps)) - coordinate(x0.at[i].add(-eps))) / (2 * eps)
        for i in range(robot.n_joints)
    ]
    np.testing.assert_allclose(grad, np.asarray(fd), atol=1e-8)
    assert np.count_nonzero(grad) >= 4  # the gradient reaches most joints


@pytest.mark.slow
def test_exact_check_equals_coal_on_posed_hulls(twin, rng):
    """Verdicts and distances against coal on the hulls posed by yourdfpy."""
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    q = _random_q(robot, rng, 300)
    q[:, robot.joint_names.index("waist")] = 0.0
    q[:100, 1], q[:100, 3] = 1.2, -1.2  # arms swung towards each other: contacts
    res = dlgjk_jax.exact_check(robot, q)

    pairs = robot.collider_pairs("left", "right")
    collided = 0
    for s in range(len(q)):
        frames = _yourdfpy_frames(twin, robot, q[s])
        posed = []
        for c in robot.colliders:
            t = frames[robot.links[c.link].name]
            posed.append(coal_hull(c.points @ t[:3, :3].T + t[:3, 3]))
        dists = [
            coal.distance(posed[i], coal.Transform3s(), posed[j], coal.Transform3s(),
                          coal.DistanceRequest(), coal.DistanceResult())
            for i, j in pairs
        ]  # fmt: skip
        d = min(dists)
        if abs(d) > 1e-6:
            assert bool(res.collision[s]) == (d < 0), (s, d)
        if d > 1e-6:
            np.testing.assert_allclose(res.distance[s], d, atol=1e-9)
        collided += d < 0
    assert 10 < collided < 290  # both verdicts occur


def test_srdf_disables_pairs_and_self_collision_skips_adjacent_links(twin, tmp_path):
    srdf = tmp_path / "twin.srdf"
    srdf.write_text(SRDF)
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms", srdf=srdf, self_collision=True)
    names = {(robot.links[robot.colliders[i].link].name,
              robot.links[robot.colliders[j].link].name)
             for a, b in robot.pairs for i, j in robot.collider_pairs(a, b)}  # fmt: skip
    assert ("l_upper", "r_upper") not in names
    assert len([n for n in names if n[0].startswith("l") and n[1].startswith("r")]) == 8
    # left: upper-fore adjacent, upper-hand disabled, fore-hand adjacent (fixed joint)
    assert not any(n[0].startswith("l") and n[1].startswith("l") for n in names)
    # right: upper-fore, fore-finger adjacent; upper-finger checked
    assert [n for n in names if n[0].startswith("r")] == [("r_upper", "r_finger")]


def test_motion_bound_holds_on_the_tree(twin, rng):
    """No collider point moves more than sum_k |dq_k| rho_k over a straight segment."""
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    rho = motion_bounds(robot)
    assert np.all(rho[[0, 1, 2, 3]] > 0) and rho[4] == 1.0
    for _ in range(20):
        qa, qb = _random_q(robot, rng, 2)
        bound = np.abs(qb - qa) @ rho
        fa = np.asarray(dlgjk_jax.forward_kinematics(robot, qa))
        for t in np.linspace(0, 1, 11):
            ft = np.asarray(dlgjk_jax.forward_kinematics(robot, qa + t * (qb - qa)))
            for c in robot.colliders:
                pa = c.points @ fa[c.link, :3, :3].T + fa[c.link, :3, 3]
                pt = c.points @ ft[c.link, :3, :3].T + ft[c.link, :3, 3]
                assert np.linalg.norm(pt - pa, axis=1).max() <= t * bound + 1e-9


@pytest.mark.parametrize(
    "options,message",
    [
        ({"arms": {"left": "x_*"}}, "no link matches 'x_\\*'"),
        ({"arms": {"left": "l_*", "right": ["l_fore"]}}, "'l_fore' is in arms"),
        ({"arms": {"left": "l_*", "right": ["torso"]}}, "no collision elements"),
        ({"arms": {"left": "l_*", "right": "r_*"}, "pairs": [("left", "up")]}, "pairs"),
    ],
)
def test_bad_arm_groups_name_the_problem(twin, options, message):
    with pytest.raises(RobotFileError, match=message):
        dlgjk_jax.load_robot(twin, **options)


def test_bad_srdf_and_joints_are_errors(twin, tmp_path):
    bad = tmp_path / "bad.srdf"
    bad.write_text('<robot><disable_collisions link1="l_upper" link2="nope"/></robot>')
    with pytest.raises(RobotFileError, match="no link 'nope'"):
        dlgjk_jax.load_robot(twin, arms=ARMS, srdf=bad)
    bad.write_text('<robot><disable_collisions link1="l_upper"')
    with pytest.raises(RobotFileError, match="not well-formed"):
        dlgjk_jax.load_robot(twin, arms=ARMS, srdf=bad)
    floating = tmp_path / "floating.urdf"
    floating.write_text(
        TWO_ARMS.replace('name="waist" type="revolute"', 'name="waist" type="floating"')
    )
    with pytest.raises(RobotFileError, match="'waist': type 'floating'"):
        dlgjk_jax.load_robot(floating, arms=ARMS)


@pytest.mark.slow
def test_out_of_range_and_nan_are_refused(twin):
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    q = np.zeros(robot.n_joints)
    q[robot.joint_names.index("r_slide")] = 0.2  # above 0.15
    with pytest.raises(ValueError, match="r_slide"):
        dlgjk_jax.exact_check(robot, q)
    assert dlgjk_jax.exact_check(robot, q, on_invalid="collision").collision
    q[robot.joint_names.index("r_slide")] = 0.0
    q[robot.joint_names.index("l_elbow")] = np.nan  # continuous: any finite value
    assert dlgjk_jax.exact_check(robot, q, on_invalid="collision").collision
    q[robot.joint_names.index("l_elbow")] = 40.0
    assert dlgjk_jax.exact_check(robot, q).collision.shape == ()


@pytest.mark.slow
def test_check_path_segments_on_a_urdf_robot(twin, rng):
    """Segment certification on the tree: no segment certified free holds a colliding
    state (40 interior states of each, by exact_check), and some segments are not."""
    robot = dlgjk_jax.load_robot(twin, arms=ARMS, pairs="arms")
    start = _random_q(robot, rng, 1)[0]
    steps = rng.normal(scale=0.08, size=(60, robot.n_joints))
    path = np.clip(start + np.cumsum(steps, 0), *robot.sample_range)
    path[:, 1] = np.linspace(-0.5, 1.6, 60)  # the left arm swings into the right one
    path[:, 3] = -1.2
    path = path.astype(np.float32)
    res = dlgjk_jax.check_path(robot, path, segments=True)
    np.testing.assert_array_equal(res.collision, dlgjk_jax.exact_check(robot, path).collision)
    t = np.linspace(0, 1, 40, dtype=np.float32)[None, :, None]
    done = np.flatnonzero(res.segment_certified)
    inner = path[done, None] + t * (path[done + 1, None] - path[done, None])
    assert not dlgjk_jax.exact_check(robot, inner).collision.any()
    assert 0 < len(done) < len(path) - 1


def test_a_remembered_hull_is_the_hull_and_no_caller_can_change_it():
    """`remembered_hull` gives `containing_hull`'s vertices and added distance, for each
    vertex bound; a caller that writes into its copy changes no later caller's hull."""
    from dlgjk_jax._src.robots.urdf_geometry import remembered_hull

    points = np.random.default_rng(3).normal(size=(400, 3)) * [0.1, 0.05, 0.2]
    for bound in (16, 32):
        want, added = hull.containing_hull(points, max_vertices=bound)
        got, got_added = remembered_hull(points, bound)
        np.testing.assert_array_equal(got, want)
        assert got_added == added and len(got) <= bound
        got[:] = 0.0  # the caller's copy
        again, _ = remembered_hull(points, bound)
        np.testing.assert_array_equal(again, want)
