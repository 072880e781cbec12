"""Batched motion and path checks: `check_motions` (N motions) and `check_paths`
(B paths), judged by coal on four_arm and by Pinocchio + coal on Baxter's original
geometry, and batched end to end (the number of `exact_check` calls does not grow with
the batch)."""

import numpy as np
import pytest

from dlgjk_jax._src.checking import motions, paths
from dlgjk_jax._src.checking.exact import exact_check
from dlgjk_jax._src.checking.limits import robot_home
from dlgjk_jax._src.robots import examples
from dlgjk_jax.judges import PinocchioReference, coal_pair_distances

JUDGE_STATES = 40  # interpolated states per certified motion that the reference checks
STEP_RAD = 0.25  # largest joint change of the random motions (a planner's step)
CONTACT_M = 2e-3  # coal distances within this of 0 are too close to call either way

# A motion between two free four_arm states whose middle collides (RF and RS
# penetrate by 5 cm at t = 0.2, by coal), from tests/test_path_segments.py.
START = [0.242, -0.147, -0.887, -1.371, 0.49, 1.397, 1.19, 0.653,
         0.388, 1.21, 0.428, 0.991, 0.171, -1.253, 0.003, -0.017]  # fmt: skip
END = [0.376, -1.306, -1.182, 1.448, 0.437, 0.981, -0.99, -1.31,
       0.136, -0.196, -0.906, 0.753, 0.448, 0.842, -1.366, -0.67]  # fmt: skip


def random_motions(robot, rng, n):
    """(n, n_joints) starts and ends: uniform starts, ends a step away, within limits."""
    lo, hi = robot.sample_range
    q0 = rng.uniform(lo, hi, (n, robot.n_joints))
    q1 = np.clip(q0 + rng.uniform(-STEP_RAD, STEP_RAD, q0.shape), lo, hi)
    return q0, q1


def along(q0, q1, n=JUDGE_STATES):
    """(n, n_joints) states on the straight motion q0 -> q1, ends included."""
    t = np.linspace(0, 1, n)[:, None]
    return q0 + t * (q1 - q0)


class CountingCheck:
    """Counts exact checks where motions and paths make them (`exact_check_validated`)."""

    def __init__(self, monkeypatch):
        self.exact_check, self.calls = motions.exact_check_validated, 0
        monkeypatch.setattr(motions, "exact_check_validated", self)
        monkeypatch.setattr(paths, "exact_check_validated", self)

    def __call__(self, robot, q, **kwargs):
        self.calls += 1
        return self.exact_check(robot, q, **kwargs)


@pytest.fixture(scope="module")
def four_arm_motions(robot):
    q0, q1 = random_motions(robot, np.random.default_rng(3), 48)
    return q0, q1, motions.check_motions(robot, q0, q1)


def test_certified_motions_are_free_by_coal(robot, four_arm_motions):
    q0, q1, res = four_arm_motions
    done = np.flatnonzero(res.certified)
    assert 0 < len(done) < len(q0)  # some certified, some not: the test can fail
    assert not res.colliding[done].any()
    for i in done:
        clearance = [coal_pair_distances(robot, s).min() for s in along(q0[i], q1[i])]
        assert min(clearance) > 0, i


def test_motions_with_a_colliding_end_are_not_certified_and_named(robot, four_arm_motions):
    q0, q1, res = four_arm_motions
    pairs = zip(q0, q1, strict=True)
    ends = np.array([[coal_pair_distances(robot, s).min() for s in (a, b)] for a, b in pairs])
    hit = (ends < -CONTACT_M).any(1)
    assert hit.any()
    assert not res.certified[hit].any()
    assert res.collision[ends < -CONTACT_M].all()  # the end states' own verdicts
    listed = {i for i, _, _ in res.uncertified}
    assert listed == set(np.flatnonzero(~res.certified).tolist())
    assert all(0 <= t0 < t1 <= 1 for _, t0, t1 in res.uncertified)


def test_a_motion_colliding_between_free_ends_is_not_certified(robot):
    q0, q1 = np.array([START]), np.array([END])
    assert coal_pair_distances(robot, q0[0] + 0.2 * (q1[0] - q0[0])).min() < 0
    assert max(coal_pair_distances(robot, q).min() for q in (q0[0], q1[0])) > 0
    res = motions.check_motions(robot, q0, q1)
    assert not res.collision.any() and not res.certified[0]
    assert res.colliding[0]  # a midpoint was found colliding, not only uncertified
    (i, t0, t1), *_ = res.uncertified
    assert i == 0 and t0 <= 0.2 <= t1


def test_the_rounds_do_not_grow_with_the_batch(robot, monkeypatch):
    """Batched end to end: one exact_check for the ends and one per round, for 64
    copies of a motion or for 256 (both bisected: the pieces fill the padded batch)."""
    q0, q1 = np.array([START]), np.array([END])
    counter = CountingCheck(monkeypatch)
    few = motions.check_motions(robot, np.repeat(q0, 64, 0), np.repeat(q1, 64, 0))
    rounds = counter.calls
    counter.calls = 0
    many = motions.check_motions(robot, np.repeat(q0, 256, 0), np.repeat(q1, 256, 0))
    assert counter.calls == rounds
    assert not many.certified.any() and many.colliding.all()
    first = [t for i, *t in few.uncertified if i == 0]
    assert [t for i, *t in many.uncertified if i == 255] == first


def test_check_paths_judged_by_coal(robot):
    """Three paths of 12 states: first collisions equal coal's, wherever coal is clear
    of contact, and every certified segment free by coal at dense samples."""
    rng = np.random.default_rng(5)
    starts, ends = random_motions(robot, rng, 3)
    ends = np.clip(starts + 4 * (ends - starts), robot.lower, robot.upper)  # longer paths
    batch = np.stack([along(a, b, 12) for a, b in zip(starts, ends, strict=True)])
    res = paths.check_paths(robot, batch)
    assert res.collision.shape == (3, 12) and res.segment_certified.shape == (3, 11)
    coal = np.array([[coal_pair_distances(robot, s).min() for s in p] for p in batch])
    clear = np.abs(coal) > CONTACT_M
    assert (res.collision[clear] == (coal[clear] < 0)).all()
    for b in range(3):
        hits = np.flatnonzero(res.collision[b])
        assert res.first_collision[b] == (hits[0] if len(hits) else -1)
        assert res.free[b] == (not hits.size and res.segment_certified[b].all())
        for i in np.flatnonzero(res.segment_certified[b]):
            assert min(coal_pair_distances(robot, s).min() for s in along(*batch[b, i : i + 2])) > 0
    assert {(b, i) for b, i, _, _ in res.uncertified} == set(
        zip(*np.nonzero(~res.segment_certified), strict=True)
    )


@pytest.mark.parametrize(
    "q0, q1, match",
    [
        (np.zeros((3, 16)), np.zeros((2, 16)), "shape"),
        (np.zeros(16), np.zeros(16), "shape"),
        (np.zeros((1, 15)), np.zeros((1, 15)), "joint"),
    ],
)
def test_check_motions_refuses_bad_shapes(robot, q0, q1, match):
    with pytest.raises(ValueError, match=match):
        motions.check_motions(robot, q0, q1)


@pytest.mark.parametrize("resolution", [0, -1e-3, float("nan"), float("inf"), "fine"])
def test_a_bad_resolution_is_refused(robot, resolution):
    q = robot_home(robot)[None]
    with pytest.raises(ValueError, match="resolution"):
        motions.check_motions(robot, q, q, resolution=resolution)
    with pytest.raises(ValueError, match="resolution"):
        paths.check_paths(robot, q[None], resolution=resolution)


def test_nan_motions_raise_or_are_not_certified(robot):
    q0 = np.array([START, START])
    q1 = np.array([START, END])
    q1[1, 3] = np.nan
    with pytest.raises(ValueError, match="invalid joint value nan for LS.wrist"):
        motions.check_motions(robot, q0, q1)
    res = motions.check_motions(robot, q0, q1, on_invalid="collision")
    assert res.certified[0] and not res.certified[1] and res.collision[1, 1]
    with pytest.raises(ValueError, match="hold no states"):
        paths.check_paths(robot, np.zeros((2, 0, 16)))


@pytest.mark.slow
def test_baxter_certified_motions_are_free_on_the_original_geometry():
    """The independent judge of a URDF robot: Pinocchio's kinematics and coal on the
    URDF's own collision meshes (our hulls enclose them: what we certify, they clear)."""
    baxter = examples.example_robot("baxter")
    judge = PinocchioReference(baxter, geometry="original")
    q0, q1 = random_motions(baxter, np.random.default_rng(7), 64)
    res = motions.check_motions(baxter, q0, q1)
    done = np.flatnonzero(res.certified)
    assert 0 < len(done) < len(q0)
    dense = np.concatenate([along(q0[i], q1[i], 20) for i in done])
    assert not judge.collides_any(dense).any()
    ends = judge.collides_any(np.concatenate([q0, q1])).reshape(2, -1).T
    assert not res.certified[ends.any(1)].any()


def test_resample_path_keeps_to_the_segments_at_even_spacing():
    """Closed form: an L-shaped path of legs 3 and 1 (arc length 4) at 9 states is
    spaced 0.5 apart, six pieces on the first leg and two on the second."""
    path = np.zeros((3, 16))
    path[1, 0] = 3.0
    path[2, 0], path[2, 1] = 3.0, 1.0
    out = paths.resample_path(path, 9)
    expected = np.zeros((9, 16))
    expected[:, 0] = [0, 0.5, 1, 1.5, 2, 2.5, 3, 3, 3]
    expected[:, 1] = [0, 0, 0, 0, 0, 0, 0, 0.5, 1]
    assert np.allclose(out, expected, atol=1e-12)
    assert np.array_equal(paths.resample_path(path[:1], 3), np.zeros((3, 16)))


def test_resample_path_keeps_every_waypoint_and_cuts_no_corner():
    """Legs of 1 and 1 at 4 states: even spacing would put no state on the corner and
    cut it; the corner is kept, and every new segment lies on one leg."""
    path = np.zeros((3, 16))
    path[1, 0] = 1.0
    path[2, 0], path[2, 1] = 1.0, 1.0
    out = paths.resample_path(path, 4)
    assert any(np.array_equal(s, path[1]) for s in out)
    on_first = (out[:, 1] == 0) & (out[:, 0] <= 1)
    on_second = out[:, 0] == 1
    assert (on_first | on_second).all()
    for a, b in zip(out[:-1], out[1:], strict=True):  # both ends on one leg
        assert (a[1] == 0 and b[1] == 0) or (a[0] == 1 and b[0] == 1), (a[:2], b[:2])
    for bad, n in ((np.zeros(16), 4), (path, 2), (np.full((2, 16), np.nan), 4)):
        with pytest.raises(ValueError):
            paths.resample_path(bad, n)


FAR_MM = 600_000.0  # the red team's cell: four_arm 600 m from the world origin


@pytest.fixture(scope="module")
def far_robot(tmp_path_factory):
    """four_arm with every arm's base moved 600 m along x: the same robot, far out."""
    import dlgjk_jax
    from tests.robot_files import SHIPPED

    text = SHIPPED.read_text().replace(
        "[[arms]]\n", f"[[arms]]\nbase = {{ xyz = [{FAR_MM}, 0.0, 0.0] }}\n"
    )
    path = tmp_path_factory.mktemp("far") / "far.toml"
    path.write_text(text)
    return dlgjk_jax.load_robot(path)


def near_contact_states(robot, rng, n):
    """(n, n_joints) free states within a few millimetres of contact by coal: the free
    ends of random motions bisected towards their colliding end (float64)."""
    q0, q1 = random_motions(robot, rng, 8 * n)
    out = []
    for a, b in zip(q0, q1, strict=True):
        d = [coal_pair_distances(robot, s).min() for s in (a, b)]
        if (d[0] > 0) == (d[1] > 0):
            continue
        free, hit = (a, b) if d[0] > 0 else (b, a)
        for _ in range(rng.integers(6, 15)):  # within about 4 mm .. 20 um of contact
            mid = (free + hit) / 2
            free, hit = (mid, hit) if coal_pair_distances(robot, mid).min() > 0 else (free, mid)
        out.append(free)
        if len(out) == n:
            break
    return np.array(out)


def test_far_from_the_origin_the_clearances_are_bounds_by_coal(robot, far_robot, kernel):
    """600 m out, the certified clearance of every arm pair that every motion and
    segment proof rests on (`end_clearances`) stays below coal's float64 distance, on
    near-contact and uniform states; GJK's distance estimate stays as close to it as
    at the origin (its tolerance does not grow with the distance from the origin)."""
    rng = np.random.default_rng(21)
    q = np.concatenate([near_contact_states(robot, rng, 40), random_motions(robot, rng, 40)[0]])
    coal = np.array([coal_pair_distances(far_robot, s) for s in q])
    collision, lower = motions.end_clearances(far_robot, q)
    assert np.all(lower <= coal), float(np.max(lower - coal))
    near = coal.min(1) < 5e-3
    assert near.sum() >= 20 and (~collision[near & (coal.min(1) > 1e-4)]).sum() >= 5
    res = exact_check(far_robot, q.astype(np.float32))
    free = ~res.pair_collision
    assert np.all(np.abs(res.pair_distance[free] - coal[free]) < 2e-4)
    _, at_origin = motions.end_clearances(robot, q)
    fine = np.isfinite(at_origin) & np.isfinite(lower)
    assert np.all(np.abs(lower[fine] - at_origin[fine]) < 5e-5)  # the same proofs


def test_far_from_the_origin_certified_motions_are_free_by_coal(robot, far_robot):
    """The motions certified 600 m out are those certified at the origin (within a
    few at the rounding boundary), and every one is free by coal in float64."""
    q0, q1 = random_motions(robot, np.random.default_rng(3), 48)
    far = motions.check_motions(far_robot, q0, q1)
    home = motions.check_motions(robot, q0, q1)
    done = np.flatnonzero(far.certified)
    assert len(done) > 0.9 * home.certified.sum()
    for i in done:
        clearance = [coal_pair_distances(far_robot, s).min() for s in along(q0[i], q1[i])]
        assert min(clearance) > 0, i
