"""`dlgjk view`: `scene_state` against coal and `exact_check`, and the page in a real
headless browser (chromium through playwright): it loads, renders WebGL, its slider
switches states, and its verdicts and distances are exact_check's and coal's."""

import io
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import dlgjk_jax
from dlgjk_jax._src.checking.path_files import read_path_csv
from dlgjk_jax._src.cli.view import path_states
from dlgjk_jax._src.tools.viewer import MAX_VIEW_STATES, scene_state, shown_indices
from dlgjk_jax.judges import coal_pair_distances

from .helpers import run_cli

WITNESS_ATOL_M = 1e-5  # float32 witness points of metre-scale shapes
DISTANCE_ATOL_M = 2e-4  # GJK's stopping rule (5e-5 m + 1e-4 d) plus float32 kinematics
SHOWN_ATOL_MM = 1.0  # the page rounds to 0.1 mm; 1 mm against coal covers that and GJK
DEMO_STATES = (0, 3, 320, 330, 500, 700)  # demo_path states: free and colliding (RF-RS)
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",  # WebGL in software, no GPU
    "--enable-unsafe-swiftshader",
]


def demo_states(robot, which=DEMO_STATES):
    return dlgjk_jax.demo_path(robot)[list(which)].astype(np.float32)


@pytest.mark.slow  # compiles exact_check and the scene kernel: ~10 s
def test_scene_state_agrees_with_coal_and_exact_check(robot):
    q = demo_states(robot)
    scene = scene_state(robot, q)
    exact = dlgjk_jax.exact_check(robot, q)
    coal = np.stack([coal_pair_distances(robot, x) for x in q])
    assert exact.collision.any() and not exact.collision.all()  # both kinds of state
    # the verdicts are exact_check's, and coal agrees on them
    np.testing.assert_array_equal(scene.pair_collision, exact.pair_collision)
    np.testing.assert_array_equal(scene.pair_collision, coal <= 0)
    # witness points: |a - b| is the distance, and it is coal's
    gap = np.linalg.norm(scene.point_a - scene.point_b, axis=-1)
    np.testing.assert_allclose(gap, scene.nearest_distance, atol=WITNESS_ATOL_M)
    np.testing.assert_allclose(scene.nearest_distance, np.maximum(coal, 0), atol=DISTANCE_ATOL_M)
    np.testing.assert_allclose(scene.pair_distance, np.maximum(coal, 0), atol=DISTANCE_ATOL_M)
    # each witness point lies on (within) its collider's hull
    for t in range(len(q)):
        for p in range(len(robot.pairs)):
            for point, c in ((scene.point_a, 0), (scene.point_b, 1)):
                verts = scene.vertices[t, scene.nearest[t, p, c]].astype(np.float64)
                hull = ConvexHull(verts)
                outside = hull.equations[:, :3] @ point[t, p] + hull.equations[:, 3]
                assert outside.max() < WITNESS_ATOL_M
    # GJK's own per-collider-pair verdicts give exact_check's arm-pair verdicts...
    owner = [robot.pairs.index((c_a.arm, c_b.arm)) for c_a, c_b in _collider_pairs(robot)]
    gjk_pairs = np.zeros_like(exact.pair_collision)
    for k, p in enumerate(owner):
        gjk_pairs[:, p] |= scene.collider_pair_collision[:, k]
    np.testing.assert_array_equal(gjk_pairs, exact.pair_collision)
    # ...and colliders are red exactly in the arm pairs that collide
    for t in range(len(q)):
        red = {robot.colliders[c].arm for c in np.flatnonzero(scene.collider_collision[t])}
        hit = {a for p in np.flatnonzero(exact.pair_collision[t]) for a in robot.pairs[p]}
        assert red == hit
    # one configuration is a one-state scene, the same
    one = scene_state(robot, q[2])
    assert one.n_states == 1
    np.testing.assert_allclose(one.vertices[0], scene.vertices[2], atol=WITNESS_ATOL_M)
    np.testing.assert_array_equal(one.collision, exact.collision[2:3])


def _collider_pairs(robot):
    return [
        (robot.colliders[i], robot.colliders[j])
        for a, b in robot.pairs
        for i, j in robot.collider_pairs(a, b)
    ]


def test_scene_state_refuses_nan(robot):
    q = demo_states(robot, (0, 1))
    q[1, 3] = np.nan
    with pytest.raises(ValueError, match=robot.joint_names[3]):
        scene_state(robot, q)


def test_long_paths_are_shown_at_evenly_spaced_states_and_the_first_collision():
    collision = np.zeros(3 * MAX_VIEW_STATES + 7, bool)
    collision[[1001, 1002, 5000]] = True  # 1001 lies between the evenly spaced states
    index = shown_indices(collision)
    assert 1001 in index and index[0] == 0 and index[-1] == len(collision) - 1
    assert len(index) <= MAX_VIEW_STATES + 1 and np.all(np.diff(index) > 0)
    assert np.diff(index).max() <= -(-len(collision) // (MAX_VIEW_STATES - 1))
    np.testing.assert_array_equal(shown_indices(collision[:50]), np.arange(50))


def test_view_without_viser_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "viser", None)  # import viser raises ImportError
    rc, out, err = run_cli(["view", "--duration", "0"])
    assert rc == 2 and out == ""
    assert err.strip() == "dlgjk view: error: dlgjk view needs viser: pip install -e '.[view]'"


def test_view_refuses_a_path_with_nan(robot, tmp_path):
    pytest.importorskip("viser")
    path = write_path_csv(robot, demo_states(robot, (0, 1)), tmp_path / "nan.csv")
    lines = path.read_text().splitlines()
    cells = lines[2].split(",")
    cells[5] = "nan"
    path.write_text("\n".join([lines[0], lines[1], ",".join(cells)]) + "\n")
    rc, out, err = run_cli(["view", str(path), "--port", "0", "--duration", "0"])
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and robot.joint_names[5] in err


def write_path_csv(robot, q, path) -> pathlib.Path:
    lines = [",".join(robot.joint_names)] + [",".join(f"{v:.9g}" for v in row) for row in q]
    path.write_text("\n".join(lines) + "\n")
    return path


CHROMIUM_INSTALL_WAIT_S = 600  # the most the browser test waits for CI's background install


def _wait_for_chromium_install() -> None:
    """Wait until the background install of chromium that `.ci/run` starts has ended:
    it names, in DLGJK_CHROMIUM_INSTALL, a file it writes then (nothing to wait for
    where the variable is unset)."""
    done = os.environ.get("DLGJK_CHROMIUM_INSTALL")
    deadline = time.monotonic() + CHROMIUM_INSTALL_WAIT_S
    while done and not os.path.exists(done):
        if time.monotonic() > deadline:
            pytest.fail(f"chromium's install did not end in {CHROMIUM_INSTALL_WAIT_S} s ({done})")
        time.sleep(1.0)


def _browser():
    """A playwright-driven headless chromium, or a skip (never in CI: there it fails)."""
    _wait_for_chromium_install()
    reason = None
    if not os.path.exists(CHROMIUM):
        reason = f"{CHROMIUM} is missing (apt-get install chromium)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            reason = "playwright is missing (pip install -e '.[test]')"
    if reason:
        if os.environ.get("CI"):
            pytest.fail(f"the browser test needs chromium in CI: {reason}")
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    return sync_playwright


VERDICT = re.compile(r"state (\d+)/(\d+): (COLLISION \((.*)\)|free \(min ([0-9.]+) mm, (\S+)\))")
PAIR_LINE = re.compile(r"^(\S+): ([0-9.]+) mm( COLLISION)?$", re.M)


def _check_panel(robot, panel: str, q, i, n):
    """The panel's verdict and per-pair distances of state i against exact_check and coal."""
    exact = dlgjk_jax.exact_check(robot, q[i])
    coal_mm = np.maximum(coal_pair_distances(robot, q[i]), 0) * 1000
    names = ["-".join(p) for p in robot.pairs]
    m = VERDICT.search(panel)
    assert m, panel
    assert (int(m[1]), int(m[2])) == (i, n - 1)
    assert m[3].startswith("COLLISION") == bool(exact.collision)
    if exact.collision:
        shown = [item.split()[0] for item in m[4].split(", ")]
        assert shown == [names[p] for p in np.flatnonzero(exact.pair_collision)]
    else:
        assert abs(float(m[5]) - coal_mm.min()) < SHOWN_ATOL_MM
        assert m[6] == names[int(np.argmin(coal_mm))]
    rows = {name: (float(mm), bool(hit)) for name, mm, hit in PAIR_LINE.findall(panel)}
    assert sorted(rows) == sorted(names), panel
    for p, name in enumerate(names):
        assert abs(rows[name][0] - coal_mm[p]) < SHOWN_ATOL_MM
        assert rows[name][1] == bool(exact.pair_collision[p])
    return bool(exact.collision)


def _canvas_pixels(page) -> np.ndarray:
    """(h, w, 3) uint8 screenshot of the page's largest canvas (the 3D view)."""
    from PIL import Image

    box = page.evaluate(
        """() => { const cs = Array.from(document.querySelectorAll('canvas'));
        const c = cs.reduce((a, b) => a.width * a.height >= b.width * b.height ? a : b);
        const gl = c.getContext('webgl2') || c.getContext('webgl');
        const r = c.getBoundingClientRect();
        return {x: r.x, y: r.y, width: r.width, height: r.height,
                gl: gl ? gl.getParameter(gl.VERSION) : null}; }"""
    )
    assert box["gl"] and "WebGL" in box["gl"], box  # the view's own WebGL context
    assert box["width"] > 100 and box["height"] > 100, box
    clip = {k: box[k] for k in ("x", "y", "width", "height")}
    png = page.screenshot(clip=clip)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def _colours(pixels) -> int:
    return len(np.unique(pixels.reshape(-1, 3), axis=0))


@pytest.mark.slow  # a dlgjk process and a browser: ~15 s
def test_view_page_in_a_headless_browser(robot, tmp_path):
    sync_playwright = _browser()
    pytest.importorskip("viser")
    q = demo_states(robot, (0, 320, 500))  # free, colliding (RF-RS), free
    path = write_path_csv(robot, q, tmp_path / "path.csv")
    q = read_path_csv(robot, path).astype(np.float32)
    command = [sys.executable, "-m", "dlgjk_jax.cli", "view", str(path)]
    command += ["--robot", "four_arm", "--port", "0", "--duration", "120", "--json"]
    errors = open(tmp_path / "stderr.txt", "w+")  # a file: a full pipe cannot block it
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=errors, text=True, preexec_fn=_interruptible
    )
    try:
        first = json.loads(proc.stdout.readline() or "{}")
        assert "url" in first, (tmp_path / "stderr.txt").read_text()
        assert first["url"].startswith("http://127.0.0.1:")  # loopback by default
        assert first["states"] == 3 and first["colliding_states"] == 1
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 800, "height": 600})
            page.goto(first["url"])
            verdict = page.get_by_text(re.compile(r"^state \d+/\d+"))
            verdict.wait_for(timeout=30_000)
            panel = page.locator("body").inner_text()
            assert not _check_panel(robot, panel, q, 0, len(q))  # state 0 is free
            before = _wait_rendered(page)
            # the real slider: the thumb inside the element its "state" label points to
            label = page.locator("label", has_text=re.compile(r"^state$"))
            thumb = page.locator(f'[id="{label.get_attribute("for")}"] [role="slider"]')
            thumb.focus()
            page.keyboard.press("ArrowRight")
            page.get_by_text(re.compile(r"^state 1/2")).wait_for(timeout=10_000)
            assert thumb.get_attribute("aria-valuenow") == "1"
            assert _check_panel(robot, page.locator("body").inner_text(), q, 1, len(q))
            after = _wait_changed(page, before)
            assert np.abs(after.astype(int) - before.astype(int)).max() > 0
            browser.close()
        proc.send_signal(signal.SIGINT)  # Ctrl-C: a clean stop
        assert proc.wait(timeout=30) == 0, (tmp_path / "stderr.txt").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        errors.close()


def _interruptible() -> None:
    """In the child: SIGINT back to its default, so Python turns Ctrl-C into
    KeyboardInterrupt. A suite started in the background by a non-interactive shell
    inherits SIGINT ignored, and the view would then never see the test's Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_rendered(page, timeout=20.0):
    """The canvas pixels once they show more than a background (> 2 colours)."""
    deadline = time.monotonic() + timeout
    while True:
        pixels = _canvas_pixels(page)
        if _colours(pixels) > 2 or time.monotonic() > deadline:
            assert _colours(pixels) > 2, "the 3D canvas stayed blank"
            return pixels
        time.sleep(0.25)


def _wait_changed(page, before, timeout=10.0):
    deadline = time.monotonic() + timeout
    while True:
        pixels = _canvas_pixels(page)
        if not np.array_equal(pixels, before) or time.monotonic() > deadline:
            return pixels
        time.sleep(0.25)


def test_view_reads_ros_trajectories_with_their_time_stamps(robot, tmp_path):
    """`dlgjk view plan.yaml`: the states and time stamps written, `--fixed` as for check."""
    q = np.random.default_rng(2).uniform(robot.lower, robot.upper, (3, robot.n_joints))
    target = tmp_path / "plan.yaml"
    dlgjk_jax.save_trajectory(robot, target, q, times=[0.0, 0.5, 1.25])
    states, times = path_states(robot, target)
    assert np.array_equal(states, q) and times.tolist() == [0.0, 0.5, 1.25]
    with pytest.raises(ValueError, match="--fixed"):
        path_states(robot, target, [f"{robot.joint_names[0]}=0.1"])  # the file gives it


@pytest.mark.parametrize("lf_y_mm", [0.0, -400.0])
def test_the_view_opens_on_a_free_state(robot, tmp_path, lf_y_mm):
    """Without a path the view opens on the mid-range home where it is free (four_arm),
    and otherwise on a free state near it, saying so: four_arm with LF's base 400 mm
    towards LS, where the mid-range home has LF and LS in contact (coal agrees). The
    state shown is free by coal."""
    from dlgjk_jax._src.checking.limits import robot_home
    from dlgjk_jax._src.tools.viewer import view_home

    from .robot_files import SHIPPED

    text = SHIPPED.read_text().replace(
        '[[arms]]\nname = "LF"\n',
        f'[[arms]]\nname = "LF"\nbase = {{ xyz = [0.0, {lf_y_mm}, 0.0] }}\n',
    )
    path = tmp_path / "cell.toml"
    path.write_text(text)
    cell = dlgjk_jax.load_robot(path)
    home_clear = coal_pair_distances(cell, robot_home(cell, np.float64)).min()
    q, title = view_home(cell)
    assert coal_pair_distances(cell, q.astype(np.float64)).min() > 0, title
    if lf_y_mm == 0.0:
        assert home_clear > 0 and np.array_equal(q, robot_home(cell)) and "free" in title
    else:
        assert home_clear < 0  # the mid-range home collides: it is not what opens
        assert not np.array_equal(q, robot_home(cell))
        assert "nearest the home" in title and "LF-LS" in title, title
