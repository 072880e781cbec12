"""Everyday inputs that used to cost minutes, memory or a misleading message: long name
lists, YAML aliases, a port out of range, options out of range, colliding or invalid
plan ends, and what `dlgjk check`, `dlgjk view` and `dlgjk robot` print about them.

Each refusal is judged by what it names (the file, line or field, the argument, the
flag) and by how long it takes: a bound, not a benchmark, set far above the time the
linear code takes and far below the time the quadratic or unbounded code took.
"""

import contextlib
import json
import signal

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import cli
from dlgjk_jax._src.checking import documents, path_files, ros_messages
from dlgjk_jax._src.checking.path_files import read_path_file

from .helpers import run_cli

MANY_NAMES = 80_000  # a 1 MB header: 3.2e9 string comparisons for a quadratic check
LINEAR_S = 10.0  # the linear checks take well under a second here; the quadratic minutes
QUICK_S = 5.0  # refused before any work: a parse of a few kB or MB at most
MESSAGE_CHARS = 400  # a one-line message with its values cut short


@contextlib.contextmanager
def within(seconds: float):
    """Fail with TimeoutError if the block runs longer than `seconds` (SIGALRM: it
    interrupts Python code and blocking lock waits, not one long C call)."""

    def expired(*_):
        raise TimeoutError(f"took longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def home(robot) -> np.ndarray:
    lower, upper = robot.sample_range
    return (lower + upper) / 2


def write_csv(robot, q, path):
    rows = [",".join(robot.joint_names)] + [",".join(f"{v:.9g}" for v in row) for row in q]
    path.write_text("\n".join(rows) + "\n")
    return path


# 1. duplicate names: linear


def test_a_csv_header_of_80000_names_is_checked_in_linear_time(robot, tmp_path):
    names = [*robot.joint_names, *(f"extra_{i}" for i in range(MANY_NAMES)), "extra_7"]
    path = tmp_path / "wide.csv"
    path.write_text(",".join(names) + "\n" + ",".join(["0"] * len(names)) + "\n")
    with within(LINEAR_S), pytest.raises(ValueError) as err:
        read_path_file(robot, path)
    assert str(err.value) == f"{path}: line 1: column(s) ['extra_7'] appear more than once"


def test_ros_joint_names_of_80000_are_checked_in_linear_time(robot, tmp_path):
    names = [*robot.joint_names, *(f"extra_{i}" for i in range(MANY_NAMES)), "extra_7"]
    path = tmp_path / "wide.json"
    path.write_text(json.dumps({"joint_names": names, "points": [{"positions": [0] * 3}]}))
    with within(LINEAR_S), pytest.raises(ValueError) as err:
        read_path_file(robot, path)
    assert str(err.value) == f"{path}: joint_names: ['extra_7'] appear more than once"


def test_many_duplicate_names_are_listed_in_a_short_message(robot, tmp_path):
    names = [f"twice_{i}" for i in range(5000)] * 2
    path = tmp_path / "twice.csv"
    path.write_text(",".join(names) + "\n" + ",".join(["0"] * len(names)) + "\n")
    with pytest.raises(ValueError, match=r"\['twice_0', .*\] and 4,996 more") as err:
        read_path_file(robot, path)
    assert len(str(err.value)) < MESSAGE_CHARS


# 2. YAML aliases and the size of a path


def alias_bomb(levels: str) -> str:
    """YAML anchors a..LAST, each a list of nine aliases of the one before: 9^k zeros."""
    text = "a: &a [0, 0, 0, 0, 0, 0, 0, 0, 0]\n"
    for level in levels:
        text += f"{level}: &{level} [" + ", ".join([f"*{chr(ord(level) - 1)}"] * 9) + "]\n"
    return text


def test_a_right_length_alias_bomb_is_refused_quickly(robot, tmp_path):
    """Sixteen positions, each an alias of 43 million zeros: the old reader wrote the
    first one out whole (130 MB) to say that it is not a number."""
    names = list(robot.joint_names)
    text = alias_bomb("bcdefgh") + f"joint_names: {names}\npoints:\n  - positions: ["
    text += ", ".join(["*h"] * len(names)) + "]\n"
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    with within(QUICK_S), pytest.raises(ValueError, match="aliases") as err:
        read_path_file(robot, path)
    assert str(err.value).startswith(f"{path}: ") and len(str(err.value)) < MESSAGE_CHARS


def test_a_flat_list_of_aliases_is_refused(robot, tmp_path):
    """300,000 aliases of one point (0.9 MB) used to read as 300,000 states."""
    point = {"positions": [float(x) for x in home(robot)]}
    text = f"joint_names: {list(robot.joint_names)}\np: &p {json.dumps(point)}\npoints: ["
    text += ",".join(["*p"] * 300_000) + "]\n"
    path = tmp_path / "flat.yaml"
    path.write_text(text)
    with within(QUICK_S), pytest.raises(ValueError, match="aliases") as err:
        read_path_file(robot, path)
    assert f"{documents.MAX_ALIAS_NODES:,}" in str(err.value)


def test_a_node_holding_itself_is_refused_naming_the_line(robot, tmp_path):
    path = tmp_path / "loop.yaml"
    path.write_text(f"joint_names: {list(robot.joint_names)}\npoints: &p [*p]\n")
    with pytest.raises(ValueError, match=r"loop\.yaml: line 2: a YAML alias inside the node"):
        read_path_file(robot, path)


def test_aliases_of_shared_lists_read_as_written(robot, tmp_path):
    """`yaml.safe_dump` writes a list used twice as an anchor and aliases: read as the
    values it stands for."""
    import yaml

    q = home(robot).tolist()
    message = {"joint_names": list(robot.joint_names), "points": [{"positions": q}] * 3}
    text = yaml.safe_dump(message)
    assert "*id" in text
    path = tmp_path / "shared.yaml"
    path.write_text(text)
    np.testing.assert_array_equal(read_path_file(robot, path).positions, np.tile(q, (3, 1)))


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_more_states_than_the_bound_are_refused(robot, tmp_path, monkeypatch, suffix):
    """The bound (1,000,000 states) made small here, so that the file stays small."""
    bound = 5
    monkeypatch.setattr(ros_messages, "MAX_STATES", bound)
    monkeypatch.setattr(path_files, "MAX_STATES", bound)
    q = np.tile(home(robot), (bound + 1, 1))
    path = tmp_path / f"long{suffix}"
    if suffix == ".csv":
        write_csv(robot, q, path)
        match = r"line 7: more than 5 states"
    else:
        dlgjk_jax.save_trajectory(robot, path, q)
        match = r"points: 6 points, more than the 5"
    with pytest.raises(ValueError, match=match):
        read_path_file(robot, path)
    monkeypatch.setattr(ros_messages, "MAX_STATES", bound + 1)
    monkeypatch.setattr(path_files, "MAX_STATES", bound + 1)
    assert read_path_file(robot, path).positions.shape == q.shape  # at the bound: read


def test_more_values_than_the_bound_are_refused_before_any_point_is_read(
    robot, tmp_path, monkeypatch
):
    monkeypatch.setattr(ros_messages, "MAX_VALUES", 4 * robot.n_joints)
    q = np.tile(home(robot), (5, 1))
    path = tmp_path / "wide.json"
    dlgjk_jax.save_trajectory(robot, path, q)
    with pytest.raises(ValueError, match=r"points: 5 points of 16 joint names hold more than"):
        read_path_file(robot, path)


@pytest.mark.parametrize(
    "field, value",
    [
        ("joint_names", [[0] * 10_000]),  # a joint name that is a long list
        ("positions", [[0] * 10_000] * 16),  # a position that is one
        ("duplicate key", None),
    ],
)
def test_values_in_messages_are_cut_short(robot, tmp_path, field, value):
    path = tmp_path / "long.json"
    if field == "duplicate key":
        key = "k" * 100_000
        path.write_text(f'{{"{key}": 1, "{key}": 2}}')
    else:
        message = {"joint_names": list(robot.joint_names), "points": [{"positions": [0] * 16}]}
        if field == "joint_names":
            message["joint_names"] = value
        else:
            message["points"][0]["positions"] = value
        path.write_text(json.dumps(message))
    with pytest.raises(ValueError) as err:
        read_path_file(robot, path)
    assert str(err.value).startswith(f"{path}: ") and len(str(err.value)) < MESSAGE_CHARS


def test_a_csv_cell_over_the_csv_modules_limit_is_one_line_naming_the_line(robot, tmp_path):
    path = tmp_path / "huge_cell.csv"
    cells = ["0"] * robot.n_joints
    cells[3] = "1" * 200_000
    path.write_text(",".join(robot.joint_names) + "\n" + ",".join(cells) + "\n")
    with pytest.raises(ValueError, match=r"huge_cell\.csv: line 2: not CSV: field larger"):
        read_path_file(robot, path)


def test_a_fixed_value_that_is_not_a_number_is_a_value_error(robot, tmp_path):
    q = np.tile(home(robot), (2, 1))
    path = write_csv(robot, q, tmp_path / "p.csv")
    lines = path.read_text().splitlines()
    cut = [",".join(line.split(",")[:-1]) for line in lines]  # RS.wrist dropped
    path.write_text("\n".join(cut) + "\n")
    for value in ([1.0], "0.1", None, 10**400):
        with pytest.raises(ValueError, match="--fixed RS.wrist: .* is not a finite number"):
            read_path_file(robot, path, fixed={"RS.wrist": value})


# 3. dlgjk view --port


@pytest.mark.parametrize("port", ["70000", "65536", "-1", "http"])
def test_a_port_out_of_range_is_refused_by_the_parser(port, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.build_parser().parse_args(["view", "--port", port])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--port" in err, err


def test_ports_zero_and_65535_pass_the_parser():
    for port in (0, 1, 65535):
        assert cli.build_parser().parse_args(["view", "--port", str(port)]).port == port


def test_a_host_that_is_not_this_machines_is_one_line_not_a_hang():
    pytest.importorskip("viser")
    with within(30.0):  # viser tried 1,000 ports on it, then waited for ever
        rc, out, err = run_cli(["view", "--host", "192.0.2.1", "--duration", "0"])
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert "--host 192.0.2.1" in err, err


# 4. arguments of the Python API


@pytest.fixture(scope="module")
def colliding_path(robot):
    from .helpers import colliding_path

    return colliding_path(robot, np.random.default_rng(12345))


@pytest.mark.parametrize(
    "option, value",
    [
        ("learning_rate", np.inf),
        ("learning_rate", 0.0),
        ("steps", 0),
        ("steps", 2.5),
        ("steps", True),
        ("rounds", 0),
        ("smoothness", -1.0),
        ("fidelity", np.nan),
        ("target_factor", 0.0),
        ("clearance", np.inf),
    ],
)
def test_repair_options_out_of_range_are_refused_naming_them(robot, colliding_path, option, value):
    with within(QUICK_S), pytest.raises(ValueError, match=f"^{option} must be "):
        dlgjk_jax.repair_path(robot, colliding_path, **{option: value})


@pytest.fixture(scope="module")
def planning(robot):
    pytest.importorskip("ompl", reason="OMPL is in the 'planning' and 'test' extras")
    from dlgjk_jax.planning import StateChecker

    states = StateChecker(robot)
    try:
        from dlgjk_jax.judges import reference_checker

        reference = reference_checker(robot)
    except ImportError:  # no coal: the dlgjk checker's cases only
        reference = None
    rng = np.random.default_rng(0)
    while True:  # a state where exact GJK (and coal) find an arm pair in contact
        q = rng.uniform(*robot.sample_range)
        if not states.free(q) and (reference is None or reference.collides(q)):
            return states, q


@pytest.mark.parametrize("end", ["start", "goal"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, 3.0])  # 3 m: beyond LS.lift's 0.5
def test_plan_refuses_an_invalid_start_or_goal_at_once(robot, planning, end, bad):
    """It used to search for the whole time limit and say `solved=False`."""
    from dlgjk_jax.planning import plan

    states, _ = planning
    q = home(robot)
    q[0] = bad
    ends = {"start": home(robot), "goal": home(robot), end: q}
    with pytest.raises(ValueError, match=f"^{end}: LS.lift = "):
        plan(robot, ends["start"], ends["goal"], states=states, time_limit=3.0)


@pytest.mark.parametrize("checker", ["dlgjk", "discrete-reference"])
@pytest.mark.parametrize("end", ["start", "goal"])
def test_plan_refuses_a_colliding_start_or_goal_naming_it_and_the_pair(
    robot, planning, checker, end
):
    from dlgjk_jax._src.checking.exact import exact_check
    from dlgjk_jax.planning import plan

    states, hit = planning
    judge = {}
    if checker != "dlgjk":
        pytest.importorskip("coal", reason="the reference needs the 'test' extra")
        from dlgjk_jax.judges import reference_checker

        judge = {"reference": reference_checker(robot)}
        with pytest.raises(ValueError, match="needs reference="):
            plan(robot, home(robot), home(robot), checker=checker, time_limit=3.0)
    ends = {"start": home(robot), "goal": home(robot), end: hit}
    pairs = np.asarray(exact_check(robot, hit[None].astype(np.float32)).pair_collision)[0]
    first = "-".join(robot.pairs[int(np.flatnonzero(pairs)[0])])
    with pytest.raises(ValueError, match=f"^{end} collides .*arm pair\\(s\\) .*{first}"):
        plan(robot, ends["start"], ends["goal"], states=states, checker=checker, time_limit=3.0,
             **judge)  # fmt: skip


def test_plan_lists_the_planners_it_takes(robot, planning):
    from ompl import geometric

    from dlgjk_jax.planning import plan, planner_names

    states, _ = planning
    with pytest.raises(ValueError, match="RRTConnect") as err:
        plan(robot, home(robot), home(robot), planner="LazyPRM", states=states)
    assert "'LazyPRM' is not" in str(err.value) and "PRM" in planner_names()
    named = {w.strip('`",.()') for w in plan.__doc__.split()}  # what the docstring offers
    assert {n for n in named if n in dir(geometric) or n.endswith("PRM")} <= set(planner_names())


@pytest.mark.parametrize("time_limit", [0.0, -1.0, np.nan, np.inf, "10"])
def test_plan_refuses_a_bad_time_limit(robot, planning, time_limit):
    from dlgjk_jax.planning import plan

    states, _ = planning
    with within(QUICK_S), pytest.raises(ValueError, match="time_limit"):
        plan(robot, home(robot), home(robot), states=states, time_limit=time_limit)


# 5. messages of the command line


def test_check_names_state_line_joint_value_limits_and_the_flag(robot, tmp_path):
    q = np.tile(home(robot), (3, 1))
    j = robot.joint_names.index("LF.lift")
    q[2, j] = 0.9
    path = write_csv(robot, q, tmp_path / "p.csv")
    rc, out, err = run_cli(["check", str(path), "--no-progress"])
    assert rc == 2 and out == "" and err.count("\n") == 1, err
    assert (
        f"{path}: state 2 (line 4): LF.lift = 0.9 m is outside its limits [0, 0.5] m; "
        "1 invalid state(s). Pass --on-invalid collision" in err
    ), err
    assert "on_invalid=" not in err and "(0, 2)" not in err


def test_check_names_the_point_of_a_ros_file_and_the_fixed_item(robot, tmp_path):
    q = np.tile(home(robot), (3, 1))
    q[1, robot.joint_names.index("RS.shoulder")] = 2.0
    path = tmp_path / "p.yaml"
    dlgjk_jax.save_trajectory(robot, path, q)
    rc, _, err = run_cli(["check", str(path), "--no-progress"])
    assert rc == 2 and "state 1 (points[1]): RS.shoulder = 2 rad is outside its limits" in err
    message = {"joint_names": list(robot.joint_names[:-1]), "points": [{"positions": [0.25] * 15}]}
    path = tmp_path / "fixed.json"
    path.write_text(json.dumps(message))
    rc, _, err = run_cli(["check", str(path), "--no-progress", "--fixed", "RS.wrist=4"])
    assert rc == 2 and f"{path}: --fixed RS.wrist: RS.wrist = 4 rad is outside" in err, err


def test_check_with_motor_units_shows_the_files_value(robot, tmp_path):
    q = np.tile(home(robot), (2, 1))
    q[:, robot.joint_names.index("LS.lift")] = 250.0  # mm
    q[:, robot.joint_names.index("LF.shoulder")] = 10.0  # degrees
    q[1, robot.joint_names.index("LS.lift")] = 900.0
    path = write_csv(robot, q, tmp_path / "mm.csv")
    rc, _, err = run_cli(["check", str(path), "--no-progress", "--motor-units"])
    assert rc == 2 and "LS.lift = 0.9 m is outside its limits [0, 0.5] m (the file's 900 mm)" in err


def test_check_text_output_of_a_free_path_has_no_first_at_none(robot, tmp_path):
    path = write_csv(robot, np.tile(home(robot), (2, 1)), tmp_path / "free.csv")
    rc, out, err = run_cli(["check", str(path), "--no-progress", "--exact"])
    assert rc == 0, err
    assert "None" not in out and f"{path}: 2 states, 0 colliding; GJK calls" in out, out


def test_the_python_api_keeps_its_own_spelling(robot):
    q = np.tile(home(robot), (3, 1))
    q[2, 0] = 3.0
    with pytest.raises(ValueError, match=r"LS.lift in state \(2,\): .*on_invalid='collision'"):
        dlgjk_jax.validate_q(robot, q)


def test_view_names_the_state_without_a_flag_it_does_not_have(robot, tmp_path):
    pytest.importorskip("viser")
    q = np.tile(home(robot), (2, 1))
    q[1, 5] = np.nan
    path = write_csv(robot, q, tmp_path / "nan.csv")
    rc, out, err = run_cli(["view", str(path), "--port", "0", "--duration", "0"])
    assert rc == 2 and out == "" and err.count("\n") == 1, err
    assert f"state 1 (line 3): {robot.joint_names[5]} = nan is not a finite number" in err, err
    assert "on_invalid" not in err and "--on-invalid" not in err


def test_robot_without_arms_suggests_them_from_the_tree(twin):
    """Every link was "none" with no hint; now the subtrees below the tree's branching
    at the torso are suggested, by their names' prefixes, and the suggestion loads and
    claims every moving collision link."""
    from dlgjk_jax._src.cli.options import parse_arms
    from dlgjk_jax._src.robots.link_survey import survey_links

    rc, out, err = run_cli(["robot", str(twin)])
    assert rc == 0, err
    last = out.strip().splitlines()[-1]
    assert "no --arms" in last and "branches at 'torso' into head, l_upper, r_upper" in last
    assert last.endswith("--arms 'head=head,l=l_*,r=r_*'"), out
    rc, out, _ = run_cli(["robot", str(twin), "--json"])
    suggested = json.loads(out)["suggested_arms"]
    assert rc == 0 and suggested == "head=head,l=l_*,r=r_*"
    arms = parse_arms([suggested])
    rows = survey_links(twin, arms)
    assert {r.link: r.arm for r in rows if r.arm is None} == {"base": None}  # the fixed root
    assert not any(r.below for r in rows)
    assert len(dlgjk_jax.robot_from_urdf(twin, arms=arms, pairs="arms").pairs) == 3
    assert ("body", "body") not in dlgjk_jax.robot_from_urdf(twin, arms=arms).pairs  # base only
    rc, out, _ = run_cli(["robot", str(twin), "--arms", "left=l_*", "--arms", "right=r_*"])
    assert rc == 0 and "no --arms" not in out
