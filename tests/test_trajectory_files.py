"""ROS / MoveIt trajectory files in `dlgjk check` (`checking.path_files`).

The files are written here as literal text, as `rostopic echo` (ROS 1: secs/nsecs),
`ros2 topic echo` (ROS 2: sec/nanosec) and rosbridge (JSON) print them; the values
read are judged against the numbers in that text. Verdicts are judged by coal on our
hulls (four_arm) and by Pinocchio + coal on the URDF's original geometry (Baxter): our
hulls contain the original shapes, so we may find a collision the original geometry
does not have, never the reverse. Hostile files end in exit code 2 and one line
naming the file and the field.
"""

import json
from collections import Counter

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax._src.checking.documents import MAX_FILE_BYTES
from dlgjk_jax._src.checking.path_files import (
    parse_fixed,
    read_path_file,
    read_trajectory,
)

from .helpers import BAXTER_YAML, FOUR_ARM_FIXED, FOUR_ARM_JSON, FOUR_ARM_YAML, run_cli

CLEAR_M = 0.01  # the states of the verdict tests are this far from contact, either side


# four_arm, ROS 1 `rostopic echo`: joints out of order, a gripper joint the robot lacks,
# RS.wrist missing (pinned with --fixed). The front shoulders swing towards each other:
# free, free, then LF-RF in contact (coal: LF-RF distance 0.082, 0.038, -0.042 m).
def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def _four_arm_expected(robot):
    """(3, 16) the FOUR_ARM_* files' states, written out joint by joint."""
    q = np.zeros((3, robot.n_joints))
    for name, value in [("LS.lift", 0.25), ("RS.lift", 0.25), ("LF.lift", 0.2), ("RF.lift", 0.2),
                        ("RS.wrist", 0.1)]:  # fmt: skip
        q[:, robot.joint_names.index(name)] = value
    for arm in ("LF", "RF"):
        q[:, robot.joint_names.index(f"{arm}.shoulder")] = [0.0, -0.8, -1.2]
    return q


@pytest.mark.parametrize("name, text", [("t.yaml", FOUR_ARM_YAML), ("t.json", FOUR_ARM_JSON)])
def test_four_arm_trajectory_reads_as_written(robot, tmp_path, name, text):
    path = _write(tmp_path, name, text)
    got = read_trajectory(robot, path, fixed={"RS.wrist": 0.1})
    np.testing.assert_array_equal(got.positions, _four_arm_expected(robot))
    np.testing.assert_array_equal(got.time_from_start, [0.0, 1.5, 2.25])
    assert got.joint_names == robot.joint_names and got.ignored_joints == ("gripper_joint",)
    assert got.time_at(1, 0.5) == 1.875  # halfway between 1.5 s and 2.25 s
    again = read_path_file(robot, path, fixed={"RS.wrist": 0.1})
    np.testing.assert_array_equal(again.positions, got.positions)


def test_baxter_trajectory_reads_as_written(tmp_path):
    baxter = dlgjk_jax.load_robot("example:baxter")
    path = _write(tmp_path, "display.yml", BAXTER_YAML)
    got = read_trajectory(baxter, path, fixed={"r_gripper_l_finger_joint": 0.02})
    want = {
        "left_s0": [-0.6, -0.95, -1.1, -1.2],
        "right_s0": [0.6, 0.95, 1.1, 1.2],
        "left_s1": -0.3,
        "right_s1": -0.3,
        "left_e1": 1.0,
        "right_e1": 1.0,
        "l_gripper_l_finger_joint": 0.01,
        "r_gripper_l_finger_joint": 0.02,
        "head_pan": 0.1,
    }  # fmt: skip  (the head is checked against the arms: read)
    for k, name in enumerate(baxter.joint_names):
        np.testing.assert_array_equal(got.positions[:, k], np.broadcast_to(want.get(name, 0.0), 4))
    np.testing.assert_allclose(got.time_from_start, [0.0, 0.8, 1.2, 1.6], rtol=0, atol=1e-15)
    assert got.ignored_joints == ("l_gripper_r_finger_joint",)  # mimic: ignored


def test_times_as_plain_seconds_and_an_unparameterized_path(robot, tmp_path):
    """Plain seconds are read as such; MoveIt leaves an unparameterized path at t = 0
    everywhere (equal times are allowed); a file without times has none."""
    names = ", ".join(robot.joint_names)
    zeros = ", ".join(["0.25", "0", "0", "0"] * 4)
    point = "  - {{positions: [{z}], time_from_start: {t}}}\n"
    text = f"joint_names: [{names}]\npoints:\n" + "".join(
        point.format(z=zeros, t=t) for t in ("0", "0.0", "1.25e-1")
    )
    got = read_trajectory(robot, _write(tmp_path, "p.yaml", text))
    np.testing.assert_array_equal(got.time_from_start, [0.0, 0.0, 0.125])
    text = f"joint_names: [{names}]\npoints:\n  - positions: [{zeros}]\n"
    got = read_trajectory(robot, _write(tmp_path, "p.yaml", text))
    assert got.time_from_start is None and got.time_at(0) is None


def test_fixed_works_for_csv_files_in_si_units(robot, tmp_path):
    names = [n for n in robot.joint_names if n != "LF.elbow"]
    row = ["250" if n.endswith("lift") else "10" for n in names]  # mm and degrees
    path = _write(tmp_path, "p.csv", ",".join(names + ["time"]) + "\n" + ",".join(row + ["x"]))
    got = read_path_file(robot, path, motor_units=True, fixed={"LF.elbow": 0.5})
    k = robot.joint_names.index
    assert got.positions[0, k("LF.elbow")] == 0.5  # SI (radians), not degrees
    assert got.positions[0, k("LF.lift")] == 0.25
    assert got.positions[0, k("LS.wrist")] == np.radians(10)
    assert got.ignored_joints == ("time",) and got.time_from_start is None


@pytest.mark.slow
def test_four_arm_verdict_and_first_collision_time_agree_with_coal(robot, tmp_path):
    from dlgjk_jax.judges import coal_pair_distances

    q = _four_arm_expected(robot)
    distance = np.array([coal_pair_distances(robot, s).min() for s in q])
    assert np.all(np.abs(distance) > CLEAR_M)  # clear of contact: verdicts cannot differ
    first = int(np.argmax(distance < 0))
    assert distance[first] < 0 and first == 2  # the file passes from free into collision
    # the shipped DLGJK models on the states; exact GJK with segments (which need every
    # state's exact clearance: --segments alone checks with exact GJK too)
    runs = [
        ("t.yaml", FOUR_ARM_YAML, [], "dlgjk"),
        ("t.json", FOUR_ARM_JSON, ["--segments", "--exact"], "exact"),
        ("t.json", FOUR_ARM_JSON, ["--segments"], "exact"),
    ]
    for name, text, flags, checker in runs:
        path = _write(tmp_path, name, text)
        rc, out, err = run_cli(
            ["check", str(path), "--json", "--no-progress", *flags, *FOUR_ARM_FIXED]
        )
        res = json.loads(out)
        assert rc == 3 and res["checker"] == checker, err
        assert res["collision"] == (distance < 0).astype(int).tolist()
        assert res["first_collision"] == first and res["first_collision_time"] == 2.25
        assert res["ignored_joints"] == ["gripper_joint"] and res["fixed"] == {"RS.wrist": 0.1}
        if "--segments" not in flags:
            continue
        # the segment into the colliding state is not certified: from <= 2.25 s, in [0, 2.25]
        t0, t1 = res["first_uncertified_time_interval"]
        assert 0.0 <= t0 <= t1 <= 2.25 and t0 == res["first_uncertified_time"]
        i, f0, f1 = res["uncertified_segments"][0]
        times = [0.0, 1.5, 2.25]
        assert t0 == pytest.approx(times[i] + f0 * (times[i + 1] - times[i]), abs=1e-12)
        assert t1 == pytest.approx(times[i] + f1 * (times[i + 1] - times[i]), abs=1e-12)
    rc, out, _ = run_cli(["check", str(path), "--no-progress", "--exact", *FOUR_ARM_FIXED])
    assert rc == 3 and "t = 2.25 s" in out and "gripper_joint" in out


@pytest.mark.slow
def test_baxter_verdict_judged_by_pinocchio_on_the_original_geometry(tmp_path):
    pytest.importorskip("pinocchio", reason="Pinocchio is in the 'test' extra")
    from dlgjk_jax.judges import PinocchioReference

    baxter = dlgjk_jax.load_robot("example:baxter", pairs="arms")  # arm against arm
    path = _write(tmp_path, "display.yaml", BAXTER_YAML)
    fixed = {"r_gripper_l_finger_joint": 0.02}
    q = read_trajectory(baxter, path, fixed=fixed).positions
    ref = PinocchioReference(baxter, geometry="original")
    hit = ref.collides_any(q)
    distance = ref.distances(q).min(1)
    assert np.all(np.where(hit, distance < -CLEAR_M, distance > CLEAR_M))  # clear verdicts
    assert hit.tolist() == [False, False, True, True]  # free into collision
    rc, out, err = run_cli(
        ["check", str(path), "--robot", "example:baxter", "--pairs", "arms", "--json"]
        + ["--no-progress", "--fixed", "r_gripper_l_finger_joint=0.02"]
    )
    res = json.loads(out)
    ours = np.array(res["collision"], bool)
    assert rc == 3, err
    assert not (hit & ~ours).any()  # never "free" where the original geometry collides
    assert res["first_collision"] <= int(np.argmax(hit))
    times = [0.0, 0.8, 1.2, 1.6]
    assert res["first_collision_time"] == pytest.approx(times[res["first_collision"]], abs=1e-12)
    assert res["first_collision_time"] <= 1.2
    assert res["ignored_joints"] == ["head_pan", "l_gripper_r_finger_joint"]


# --- hostile files ----------------------------------------------------------------------

NAMES = (
    "[LS.lift, LS.shoulder, LS.elbow, LS.wrist, LF.lift, LF.shoulder, LF.elbow, LF.wrist, "
    "RF.lift, RF.shoulder, RF.elbow, RF.wrist, RS.lift, RS.shoulder, RS.elbow, RS.wrist]"
)
ZEROS = "[" + ", ".join(["0.25", "0", "0", "0"] * 4) + "]"


def _doc(
    names=NAMES, positions=(ZEROS, ZEROS), times=("{secs: 0, nsecs: 0}", "{secs: 1, nsecs: 0}")
):
    points = "".join(
        f"  - positions: {p}\n    time_from_start: {t}\n"
        for p, t in zip(positions, times, strict=True)
    )
    return f"joint_names: {names}\npoints:\n{points}"


SHORT = "[" + ", ".join(["0"] * 15) + "]"
UNTIMED = f"joint_names: {NAMES}\npoints:\n  - positions: {ZEROS}\n"
MULTI_DOF = (
    f"joint_trajectory:\n  joint_names: {NAMES}\n  points: []\n"
    "multi_dof_joint_trajectory:\n  joint_names: [base]\n  points:\n    - transforms: []\n"
)
EMPTY_ROBOT_TRAJECTORY = "- {joint_trajectory: {joint_names: [], points: []}}\n"
INF_JSON = json.dumps({"joint_names": ["LS.lift"], "points": [{"positions": [1e400]}]})
FIX = "--fixed"
HOSTILE = {  # case: (file name, text, options, what the message says after "FILE: ")
    "no-joint-names": ("p.yaml", "points:\n  - positions: [0]\n", [], "joint_names: missing"),
    "short-positions": (
        "p.yaml",
        _doc(positions=(ZEROS, SHORT)),
        [],
        "points[1].positions: 15 values where joint_names has 16",
    ),
    "nan": ("p.yaml", _doc(positions=(ZEROS, ZEROS.replace("0.25", ".nan", 1))), [], "[1]."),
    "inf": ("p.json", INF_JSON, [], "points[0].positions[0]: inf is not a finite number"),
    "string": (
        "p.yaml",
        _doc(positions=(ZEROS.replace("0.25", "'0.25'", 1), ZEROS)),
        [],
        "points[0].positions[0]: '0.25' is not a number",
    ),
    "bool": (
        "p.yaml",
        _doc(positions=(ZEROS.replace("0.25", "true", 1), ZEROS)),
        [],
        "points[0].positions[0]: True is not a number",
    ),
    "negative-time": ("p.yaml", _doc(times=("-0.5", "1")), [], "[0].time_from_start: -0.5 s"),
    "decreasing-time": (
        "p.yaml",
        _doc(times=("{sec: 2, nanosec: 0}", "{sec: 1, nanosec: 5}")),
        [],
        "points[1].time_from_start: 1.000000005 s is before the 2 s of points[0]",
    ),
    "nanoseconds-out-of-range": (
        "p.yaml",
        _doc(times=("{sec: 0, nanosec: 1000000000}", "1")),
        [],
        "points[0].time_from_start.nanosec: 1000000000 is not in [0, 1000000000)",
    ),
    "mixed-duration": (
        "p.yaml",
        _doc(times=("{secs: 0, nanosec: 0}", "1")),
        [],
        "points[0].time_from_start: fields ['nanosec', 'secs']",
    ),
    "time-on-some-points": (
        "p.yaml",
        UNTIMED + f"  - positions: {ZEROS}\n    time_from_start: 1\n",
        [],
        "points[1].time_from_start: given on some points and not on others",
    ),
    "duplicate-names": (
        "p.yaml",
        _doc(names=NAMES.replace("RS.wrist", "RS.elbow")),
        [],
        "joint_names: ['RS.elbow'] appear more than once",
    ),
    "empty-points": ("p.yaml", f"joint_names: {NAMES}\npoints: []\n", [], "points: no points"),
    "missing-joint": (
        "p.yaml",
        _doc(names=NAMES.replace("RS.wrist", "gripper")),
        [],
        "joint_names lacks robot joint(s) ['RS.wrist']",
    ),
    "fixed-unknown-name": ("p.yaml", _doc(), [FIX, "elbow=0"], "--fixed elbow: not a joint"),
    "fixed-not-a-number": ("p.yaml", _doc(), [FIX, "RS.wrist=abc"], "'abc' is not a number"),
    "fixed-infinite": ("p.yaml", _doc(), [FIX, "RS.wrist=inf"], "'inf' is not a finite number"),
    "fixed-no-equals": ("p.yaml", _doc(), [FIX, "RS.wrist"], "expected NAME=VALUE"),
    "fixed-given-in-file": (
        "p.yaml",
        _doc(),
        [FIX, "RS.wrist=0"],
        "--fixed RS.wrist: joint_names gives this joint",
    ),
    "fixed-twice": (
        "p.yaml",
        _doc(names=NAMES.replace("RS.wrist", "x")),
        [FIX, "RS.wrist=0", FIX, "RS.wrist=1"],
        "--fixed RS.wrist: given twice",
    ),
    "motor-units": ("p.yaml", _doc(), ["--motor-units"], "--motor-units is for CSV files"),
    "unknown-suffix": ("p.txt", _doc(), [], "suffix '.txt' is not a path file's"),
    "no-suffix": ("p", _doc(), [], "suffix '(none)'"),
    "several-documents": ("p.yaml", _doc() + "---\n" + _doc(), [], "2 YAML documents"),
    "top-level-list": ("p.yaml", "- 1\n- 2\n", [], "top level: a list, not a message"),
    "top-level-scalar": ("p.json", "3.5", [], "top level: float 3.5, not a message"),
    "top-level-string": ("p.yaml", "hello\n", [], "top level: str 'hello'"),
    "unknown-message": ("p.yaml", "name: [a]\nposition: [0]\n", [], "none of joint_names"),
    "one-byte": ("p.yaml", "x", [], "top level: str 'x'"),
    "empty": ("p.json", "", [], "empty file"),
    "only-a-separator": ("p.yaml", "---\n", [], "no YAML documents"),
    "not-yaml": ("p.yaml", "joint_names: [a\npoints: {", [], "not YAML"),
    "not-json": ("p.json", '{"joint_names": [1,', [], "not JSON"),
    "deep-nesting": ("p.json", "[" * 100_000 + "]" * 100_000, [], "nested too deeply"),
    "deep-yaml": ("p.yaml", "[" * 5000 + "]" * 5000, [], "not YAML"),
    "multi-dof-points": ("p.yaml", MULTI_DOF, [], "multi_dof_joint_trajectory.points: a multi"),
    "two-robot-trajectories": (
        "p.yaml",
        "trajectory:\n" + EMPTY_ROBOT_TRAJECTORY * 2,
        [],
        "trajectory: 2 RobotTrajectory entries",
    ),
    "points-not-a-list": ("p.yaml", f"joint_names: {NAMES}\npoints: 3\n", [], "points: int 3"),
    "name-not-a-string": (
        "p.yaml",
        _doc(names=NAMES.replace("RS.wrist", "1")),
        [],
        "joint_names[15]: 1 is not a joint name",
    ),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_trajectory_file_is_one_line_naming_file_and_field(robot, tmp_path, case):
    name, text, options, message = HOSTILE[case]
    path = _write(tmp_path, name, text)
    rc, out, err = run_cli(["check", str(path), "--exact", "--no-progress", *options])
    assert rc == 2 and out == "", (out, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"{path}: " in err and message in err, err


@pytest.mark.parametrize(
    "data, message",
    [
        (b"\x00\xff\xfe\x80garbage\x01", "not UTF-8 text"),
        (b"\xff\xfe" + "joint_names: [a".encode("utf-16-le"), "not YAML"),
        (bytes(range(256)) * 4, "not UTF-8 text"),
    ],
    ids=["binary", "utf16-bom-broken-yaml", "all-bytes"],
)
def test_binary_garbage_is_refused_in_one_line(robot, tmp_path, data, message):
    for suffix in (".yaml", ".json"):
        path = tmp_path / f"g{suffix}"
        path.write_bytes(data)
        rc, _, err = run_cli(["check", str(path), "--no-progress"])
        assert (
            rc == 2
            and err.count("\n") == 1
            and f"{path}: " in err
            and (message in err or "not JSON" in err)
        ), err


def test_a_file_over_the_size_bound_is_refused_before_parsing(robot, tmp_path, monkeypatch):
    from dlgjk_jax._src.checking import documents

    monkeypatch.setattr(documents, "MAX_FILE_BYTES", 64)
    path = _write(tmp_path, "big.yaml", _doc())
    with pytest.raises(ValueError, match=r"big\.yaml: larger than"):
        read_trajectory(robot, path)
    assert MAX_FILE_BYTES == 256 * 2**20


def test_yaml_alias_bomb_is_refused_quickly(robot, tmp_path):
    """Billion-laughs aliases: refused before the document is built (their expansion
    is counted on the node graph)."""
    bomb = "a: &a [0, 0, 0, 0, 0, 0, 0, 0, 0]\n"
    for level in "bcdefgh":
        prev = chr(ord(level) - 1)
        bomb += f"{level}: &{level} [" + ", ".join([f"*{prev}"] * 9) + "]\n"
    bomb += f"joint_names: {NAMES}\npoints:\n  - positions: *h\n"
    with pytest.raises(ValueError, match=r"p\.yaml: YAML aliases \(\*name\) repeat more than"):
        read_trajectory(robot, _write(tmp_path, "p.yaml", bomb))


@pytest.mark.parametrize("name", ["plan.yaml", "plan.json"])
def test_save_trajectory_writes_a_ros2_joint_trajectory(robot, tmp_path, name):
    """The file holds what ROS 2 writes (checked field by field as text is parsed by
    PyYAML / json, not by our reader), and reads back to the same states and times."""
    import yaml

    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, (3, robot.n_joints))
    target = tmp_path / name
    dlgjk_jax.save_trajectory(robot, target, q, times=[0.0, 1.5, 2.25])
    message = (json.loads if name.endswith("json") else yaml.safe_load)(target.read_text())
    assert message["joint_names"] == list(robot.joint_names)
    assert [p["time_from_start"] for p in message["points"]] == [
        {"sec": 0, "nanosec": 0},
        {"sec": 1, "nanosec": 500_000_000},
        {"sec": 2, "nanosec": 250_000_000},
    ]
    assert np.array_equal([p["positions"] for p in message["points"]], q)
    back = read_path_file(robot, target)
    assert np.array_equal(back.positions, q) and back.time_from_start.tolist() == [0, 1.5, 2.25]


@pytest.mark.parametrize(
    "name, q, times, match",
    [
        ("p.csv", None, None, "not CSV"),
        ("p.txt", None, None, "suffix"),
        ("p.yaml", np.zeros((0, 16)), None, "shape"),
        ("p.yaml", np.full((2, 16), np.nan), None, "finite"),
        ("p.yaml", None, [0.0, -1.0], "times"),
        ("p.yaml", None, [1.0, 0.5], "decrease"),
        ("p.yaml", None, [0.0], "times"),
    ],
)
def test_save_trajectory_refuses_what_it_cannot_write(robot, tmp_path, name, q, times, match):
    q = np.zeros((2, robot.n_joints)) if q is None else q
    with pytest.raises(ValueError, match=match):
        dlgjk_jax.save_trajectory(robot, tmp_path / name, q, times=times)
    assert not (tmp_path / name).exists()


def test_exponent_floats_without_a_dot_are_numbers(robot, tmp_path):
    """`1e-05` is a float in YAML 1.2 (C++ writers print it so); PyYAML's 1.1 rules
    alone would read it as text and refuse the file."""
    values = ["1e-05", "-2E-3", "+3e+0"] + ["0.0"] * (robot.n_joints - 3)
    text = "joint_names: [{}]\npoints:\n  - positions: [{}]\n".format(
        ", ".join(robot.joint_names), ", ".join(values)
    )
    target = tmp_path / "exp.yaml"
    target.write_text(text)
    q = read_path_file(robot, target).positions
    assert q[0, :3].tolist() == [1e-05, -2e-3, 3.0] and (q[0, 3:] == 0).all()


def _display_trajectory(robot, q, start: dict, dropped: list[str]):
    """A MoveIt DisplayTrajectory (ROS 2 JSON) of the (T, n_joints) states q without
    the `dropped` joints, its trajectory_start.joint_state holding `start`."""
    names = [n for n in robot.joint_names if n not in dropped]
    cols = [robot.joint_names.index(n) for n in names]
    points = [
        {"positions": [float(x) for x in s[cols]], "time_from_start": {"sec": i, "nanosec": 0}}
        for i, s in enumerate(q)
    ]
    state = {"name": list(start), "position": list(start.values())}
    return {
        "model_id": robot.name,
        "trajectory_start": {"joint_state": state},
        "trajectory": [{"joint_trajectory": {"joint_names": names, "points": points}}],
    }


def test_display_trajectory_start_state_pins_the_joints_its_points_lack(robot, tmp_path):
    """The gripper-like joint RS.wrist is in trajectory_start, not in the points: it is
    read from there (no --fixed), reported, and refused naming that field when it is
    out of its limits; a malformed start state names its field."""
    q = dlgjk_jax.demo_path(robot)[::100]
    file = tmp_path / "display.json"
    message = _display_trajectory(robot, q, {"RS.wrist": 0.1, "gripper": 0.02}, ["RS.wrist"])
    file.write_text(json.dumps(message))
    path = read_path_file(robot, file)
    wrist = robot.joint_names.index("RS.wrist")
    assert (path.positions[:, wrist] == 0.1).all() and path.pinned == {
        "RS.wrist": "trajectory_start"
    }
    rc, out, _ = run_cli(["check", str(file), "--exact", "--json", "--no-progress"])
    res = json.loads(out)
    assert res["pinned_joints"] == {"RS.wrist": "trajectory_start"} and res["states"] == len(q)
    want = dlgjk_jax.exact_check(robot, np.where(np.arange(robot.n_joints) == wrist, 0.1, q))
    assert res["collision"] == want.collision.astype(int).tolist()
    assert rc == (3 if want.collision.any() else 0)
    explicit = read_path_file(robot, file, fixed={"RS.wrist": 0.2})  # --fixed wins
    assert (explicit.positions[:, wrist] == 0.2).all() and explicit.pinned["RS.wrist"] == "--fixed"
    message["trajectory_start"]["joint_state"]["position"][0] = 99.0
    file.write_text(json.dumps(message))
    rc, _, err = run_cli(["check", str(file), "--exact", "--no-progress"])
    assert rc == 2 and "trajectory_start.joint_state RS.wrist" in err
    message["trajectory_start"]["joint_state"]["position"] = [0.1]
    file.write_text(json.dumps(message))
    with pytest.raises(ValueError, match=r"trajectory_start\.joint_state\.position: 1 values"):
        read_path_file(robot, file)


def test_fixed_home_pins_every_missing_joint_at_the_robot_home(robot, tmp_path):
    """`--fixed home` and `--fixed NAME=home` (mid-range of the limits), in the CLI and
    the reader; without them the missing joints are refused, naming `--fixed home`."""
    q = dlgjk_jax.demo_path(robot)[::200]
    dropped = ["RS.wrist", "LS.wrist"]
    keep = [n for n in robot.joint_names if n not in dropped]
    file = tmp_path / "path.csv"
    rows = [",".join(keep)] + [
        ",".join(f"{s[robot.joint_names.index(n)]:.9g}" for n in keep) for s in q
    ]
    file.write_text("\n".join(rows) + "\n")
    home = 0.5 * (robot.lower + robot.upper)
    path = read_path_file(robot, file, fixed=parse_fixed(["home"], file))
    for name in dropped:
        j = robot.joint_names.index(name)
        assert np.allclose(path.positions[:, j], home[j]) and path.pinned[name] == "home"
    one = read_path_file(robot, file, fixed=parse_fixed(["RS.wrist=home", "LS.wrist=0.3"], file))
    assert np.allclose(
        one.positions[:, robot.joint_names.index("RS.wrist")],
        home[robot.joint_names.index("RS.wrist")],
    )
    assert np.allclose(one.positions[:, robot.joint_names.index("LS.wrist")], 0.3)
    rc, out, _ = run_cli(
        ["check", str(file), "--fixed", "home", "--exact", "--json", "--no-progress"]
    )
    assert rc in (0, 3) and json.loads(out)["pinned_joints"] == {n: "home" for n in dropped}
    with pytest.raises(ValueError, match="--fixed home"):
        read_path_file(robot, file)
    with pytest.raises(ValueError, match="given twice"):
        parse_fixed(["home", "home"], file)


def test_a_mimic_joint_is_never_required(tmp_path):
    """Baxter's finger twins follow their leaders by <mimic>: a file with the leaders and
    without the followers is read (the followers are no robot joints). This held before
    `--fixed home` too; it is written down here so that it stays so."""
    baxter = dlgjk_jax.load_robot("example:baxter")
    movers = Counter(lk.joint for lk in baxter.links if lk.joint >= 0)
    assert any(count > 1 for count in movers.values())  # a follower moves with its leader
    q = np.tile(0.5 * (baxter.lower + baxter.upper), (3, 1))
    file = tmp_path / "baxter.csv"
    file.write_text(
        ",".join(baxter.joint_names) + "\n" + "\n".join(",".join(map(str, s)) for s in q)
    )
    path = read_path_file(baxter, file)
    assert path.positions.shape == (3, baxter.n_joints) and not path.pinned
    np.testing.assert_allclose(path.positions, q)
