"""Bringing one's own robot: the robot options every command shares, one-line errors,
forgiving package folders, the link lister and the unclaimed-link warning."""

import json
import warnings

import numpy as np
import pytest

import dlgjk_jax
from dlgjk_jax import cli
from dlgjk_jax._src.cli.options import parse_arms
from dlgjk_jax._src.robots.link_survey import survey_links
from dlgjk_jax._src.robots.types import RobotFileError
from dlgjk_jax._src.robots.urdf_arms import UnclaimedLinksWarning
from dlgjk_jax._src.robots.urdf_reader import urdf_colliders

from .helpers import path_file, run_cli
from .robot_files import ARMS, TWO_ARMS

pytest.importorskip("yourdfpy")

COMMANDS = [
    ["demo"],
    ["check", "path.csv"],
    ["dataset", "--samples", "10"],
    ["train"],
    ["verify"],
    ["bench", "gjk"],
    ["bench", "urdf"],
    ["bench", "paper"],
    ["bench", "guard"],
    ["bench", "dlnet"],
    ["bench", "motions"],
    ["figure"],
    ["robot"],
]

CUBE_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 5\n"


def _mesh_urdf(tmp_path, uri: str, *, extra_link: str = "") -> str:
    """A two-arm URDF whose left link carries the mesh `uri` (scaled to 5 cm)."""
    text = TWO_ARMS.replace(
        '<link name="l_hand"><collision><geometry><sphere radius="0.05"/></geometry>',
        f'<link name="l_hand"><collision><geometry><mesh filename="{uri}" '
        'scale="0.05 0.05 0.05"/></geometry>',
    )
    text = text.replace("</robot>", extra_link + "</robot>")
    path = tmp_path / "mesh_twin.urdf"
    path.write_text(text)
    return str(path)


@pytest.fixture
def twin_file(tmp_path):
    path = tmp_path / "twin.urdf"
    path.write_text(TWO_ARMS)
    return str(path)


def test_arms_syntax_groups_patterns_by_arm():
    assert parse_arms(["left=l_*,right=r_upper,r_fore", "right=r_finger"]) == {
        "left": ["l_*"],
        "right": ["r_upper", "r_fore", "r_finger"],
    }
    with pytest.raises(ValueError, match="before any NAME="):
        parse_arms(["l_*"])
    with pytest.raises(ValueError, match="before any NAME="):  # never joins the arm before
        parse_arms(["left=l_*", "r_*"])
    with pytest.raises(ValueError, match="empty pattern"):
        parse_arms(["left="])


GRID_ONLY = [["demo"], ["verify"], ["bench", "paper"], ["bench", "guard"], ["bench", "dlnet"]]
"""The commands that serve robots with a motor grid and shipped models only."""


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: "-".join(c))
def test_every_command_refuses_bad_robot_options_in_one_line(command, tmp_path, twin_file):
    """A URDF without --arms, URDF options on a TOML robot, an unknown example robot,
    a missing file: one line on stderr naming the file or option, exit 2."""
    # the commands that serve grid robots only refuse any URDF robot first, from its name
    grid_only = command in GRID_ONLY
    cases = [
        (["--robot", twin_file], "twin.urdf" if grid_only else "needs arms"),
        (["--robot", "four_arm", "--arms", "left=l_*"], "--arms apply to URDF robots only"),
        (["--robot", "example:no_such_robot"], "no example robot 'no_such_robot'"),
        (["--robot", str(tmp_path / "gone.urdf"), "--arms", "left=l_*"], "gone.urdf"),
        (["--robot", str(tmp_path / "gone.toml")], "gone.toml"),
    ]
    for options, message in cases[command == ["robot"] :]:  # robot lists without arms
        rc, _, err = run_cli([*command, *options, "--no-progress"])
        assert rc == 2, (options, err)
        assert err.count("\n") == 1 and message in err, err


@pytest.mark.parametrize("command", GRID_ONLY, ids=lambda c: "-".join(c))
def test_grid_only_commands_say_why_in_one_line_for_a_urdf_robot(command, twin_file):
    rc, _, err = run_cli([*command, "--robot", twin_file, "--arms", "left=l_*,right=r_*"])
    assert rc == 2 and err.count("\n") == 1 and f"--robot {twin_file} " in err, err


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(RobotFileError, match="gone.toml"):
        run_cli(["check", "x.csv", "--robot", str(tmp_path / "gone.toml"), "--debug"])


def test_a_missing_mesh_is_one_line_naming_file_and_link_once(tmp_path):
    urdf = _mesh_urdf(tmp_path, "package://toy/meshes/none.obj")
    rc, _, err = run_cli(["check", "x.csv", "--robot", urdf, "--arms", "left=l_*,right=r_*"])
    assert rc == 2 and err.count("\n") == 1, err
    assert "link 'l_hand' collision[0]" in err and err.count("mesh_twin.urdf") == 1, err


@pytest.mark.parametrize("form", ["str", "path", "list", "mapping"])
@pytest.mark.parametrize("slashes", ["//", "///"])
def test_package_dirs_forgive_their_form_and_triple_slash_uris(tmp_path, form, slashes):
    (tmp_path / "pkgs" / "toy" / "meshes").mkdir(parents=True)
    (tmp_path / "pkgs" / "toy" / "meshes" / "cube.obj").write_text(CUBE_OBJ)
    urdf = _mesh_urdf(tmp_path, f"package:{slashes}toy/meshes/cube.obj")
    folder = tmp_path / "pkgs"
    dirs = {"str": str(folder), "path": folder, "list": [str(folder)]}.get(
        form, {"toy": folder / "toy"}
    )
    cols = {c.name: c for c in urdf_colliders(urdf, package_dirs=dirs)}
    hand = cols["l_hand/collision[0]"].points
    np.testing.assert_allclose(hand.min(0), 0, atol=1e-9)  # the cube's corner, 5 cm
    np.testing.assert_allclose(hand.max(0), 0.05, atol=1e-9)


def test_meshes_of_links_outside_the_arms_are_not_read(tmp_path):
    bad = (
        '<link name="cart"><collision><geometry><mesh filename="missing.stl"/></geometry>'
        '</collision></link><joint name="cart_j" type="fixed"><parent link="base"/>'
        '<child link="cart"/></joint>'
    )
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    urdf = _mesh_urdf(tmp_path, "cube.obj", extra_link=bad)
    robot = dlgjk_jax.load_robot(urdf, arms=ARMS, pairs="arms")
    assert "cart" not in {robot.links[c.link].name for c in robot.colliders}
    with pytest.raises(RobotFileError, match="link 'cart'.*missing.stl"):
        urdf_colliders(urdf)  # every link: the broken mesh is found
    with pytest.raises(RobotFileError, match="link 'cart'.*missing.stl"):
        dlgjk_jax.load_robot(urdf, arms=ARMS)  # the whole robot checks the cart: read


def test_collision_links_below_an_arm_that_no_arm_claims_are_warned_about(twin_file):
    """Arms only, unclaimed links are not checked: warned. The whole robot checks them
    in the body group: no warning."""
    arms_only = {"pairs": "arms"}
    with pytest.warns(UnclaimedLinksWarning, match=r"1 collision link.*l_hand"):
        dlgjk_jax.load_robot(
            twin_file, arms={"left": ["l_upper", "l_fore"], "right": "r_*"}, **arms_only
        )
    with pytest.warns(UnclaimedLinksWarning, match=r"4 collision link.*l_upper, l_fore, r_upper"):
        dlgjk_jax.load_robot(twin_file, arms={"left": "l_hand", "right": "r_finger"}, **arms_only)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        dlgjk_jax.load_robot(twin_file, arms=ARMS, **arms_only)  # whole arms claimed
        whole = dlgjk_jax.load_robot(twin_file, arms={"left": "l_hand", "right": "r_finger"})
    assert {whole.links[c.link].name for c in whole.colliders if c.arm == "body"} >= {
        "l_upper",
        "l_fore",
        "r_upper",
        "r_fore",
    }


def test_the_link_lister_shows_chain_joint_and_arm(twin_file):
    rows = {r.link: r for r in survey_links(twin_file, {"left": ["l_upper", "l_fore"]})}
    assert set(rows) == {"base", "l_upper", "l_fore", "l_hand", "r_upper", "r_fore", "r_finger",
                         "head"}  # fmt: skip
    assert rows["l_hand"].chain == ("base", "torso", "l_upper", "l_fore", "l_hand")
    assert rows["l_hand"].joint == "l_wrist (fixed)"
    assert rows["l_hand"].arm is None and rows["l_hand"].below == "left"
    assert rows["l_fore"].arm == "left" and rows["r_fore"].arm is None
    assert rows["r_fore"].below is None and rows["base"].joint is None
    arms = ["--arms", "left=l_upper,l_fore"]
    rc, out, err = run_cli(["robot", twin_file, *arms, "--pairs", "arms", "--json"])
    assert rc == 0
    listed = {r["link"]: r for r in json.loads(out)["links"]}
    assert listed["l_hand"]["below"] == "left" and listed["r_finger"]["geometry"] == ["box"]
    rc, out, err = run_cli(["robot", twin_file, *arms, "--json"])  # the whole robot
    listed = {r["link"]: r for r in json.loads(out)["links"]}
    assert rc == 0 and listed["l_hand"]["arm"] == "body" and listed["l_hand"]["below"] is None


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: "-".join(c))
def test_every_command_refuses_bad_options_in_one_line(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main([*command, "--no-such-option"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--no-such-option" in err, err


@pytest.mark.parametrize(
    "args", [["dataset", "--chunk-size", "0"], ["bench", "gjk", "--states", "-3"],
             ["train", "--epochs", "x"]], ids=lambda a: a[0]
)  # fmt: skip
def test_counts_must_be_positive(args, capsys):
    with pytest.raises(SystemExit):
        cli.main(args)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and args[-2] in err, err


@pytest.mark.slow
def test_check_takes_a_urdf_file_with_arms(twin_file, tmp_path, rng):
    """`dlgjk check --robot FILE.urdf --arms ...` checks by exact GJK; its verdicts
    against coal's float64 distances wherever they are clear of contact."""
    from dlgjk_jax.judges import coal_pair_distances

    robot = dlgjk_jax.load_robot(twin_file, arms=ARMS)
    q = rng.uniform(*robot.sample_range, (60, robot.n_joints))
    csv = path_file(tmp_path / "twin.csv", robot, q)
    arms = ["--arms", "left=l_*", "--arms", "right=r_upper,r_fore,r_finger"]
    rc, out, err = run_cli(["check", str(csv), "--robot", twin_file, *arms, "--json"])
    res = json.loads(out)
    assert res["checker"] == "exact" and res["states"] == 60, err
    d = np.array([coal_pair_distances(robot, s).min() for s in q])
    clear = np.abs(d) > 1e-3
    np.testing.assert_array_equal(np.array(res["collision"], bool)[clear], d[clear] <= 0)
    assert rc == (3 if any(res["collision"]) else 0)


def test_a_forgotten_arm_name_is_an_error_not_one_merged_arm(twin_file):
    """`--arms left=l_*,r_*` (the `right=` forgotten) is one arm: arm against arm, no pair
    to check, an error; the whole robot checks the merged arm against itself, so the
    left-right link pairs are still checked."""
    arms = ["--arms", "left=l_*,r_*"]
    rc, _, err = run_cli(["check", "x.csv", "--robot", twin_file, *arms, "--pairs", "arms"])
    assert rc == 2 and err.count("\n") == 1 and "make no pair to check" in err, err
    merged = dlgjk_jax.load_robot(twin_file, arms={"left": ["l_*", "r_*"]})
    names = {
        frozenset(merged.links[merged.colliders[k].link].name for k in ij)
        for ij in merged.collider_pairs("left", "left")
    }
    assert frozenset(("l_hand", "r_finger")) in names


def test_a_flat_mesh_is_a_one_line_error(tmp_path):
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 3 4\n")
    urdf = _mesh_urdf(tmp_path, "flat.obj")
    rc, _, err = run_cli(["check", "x.csv", "--robot", urdf, "--arms", "left=l_*,right=r_*"])
    assert rc == 2 and err.count("\n") == 1 and "link 'l_hand' collision[0]" in err, err
