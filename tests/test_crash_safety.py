"""Killed writers (SIGKILL at several points) never leave a torn file that loads, and
two writers of one model file never both run."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from dlgjk_jax._src.files import LockedError, atomic_write, exclusive_lock
from dlgjk_jax._src.learning.model_file import load_model

from .robot_files import coarse_toml

PAYLOAD_BYTES = 8 << 20  # large enough that a write takes many system calls
KILL_AFTER_S = (0.0, 0.01, 0.03, 0.07, 0.15)

WRITER = """
import sys
from dlgjk_jax._src.files import atomic_write
target, a, b = sys.argv[1:]
payloads = [open(a, "rb").read(), open(b, "rb").read()]
atomic_write(target, payloads[0])
print("ready", flush=True)
k = 1
while True:
    atomic_write(target, payloads[k % 2])
    k += 1
"""


def _kill_when_ready(proc, after_s: float) -> None:
    assert proc.stdout.readline().strip() == b"ready"
    time.sleep(after_s)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.mark.parametrize("after_s", KILL_AFTER_S)
def test_a_killed_atomic_write_leaves_the_old_or_the_new_file(tmp_path, after_s):
    rng = np.random.default_rng(int(after_s * 1000))
    payloads = [rng.bytes(PAYLOAD_BYTES), rng.bytes(PAYLOAD_BYTES // 2)]
    for name, data in zip("ab", payloads, strict=True):
        (tmp_path / name).write_bytes(data)
    target = tmp_path / "out.bin"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(target), str(tmp_path / "a"), str(tmp_path / "b")],
        stdout=subprocess.PIPE,
    )
    _kill_when_ready(proc, after_s)
    assert target.read_bytes() in payloads, "a torn file"
    with exclusive_lock(target, "test file"):  # the next writer removes the leftovers
        pass
    assert not list(tmp_path.glob(".out.bin.*.tmp"))


def test_atomic_write_replaces_and_cleans_up_on_error(tmp_path):
    target = atomic_write(tmp_path / "x.json", "old")
    with pytest.raises(ZeroDivisionError):
        from dlgjk_jax._src.files import atomic_path

        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise ZeroDivisionError("the writer failed")
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_a_second_writer_is_refused_while_the_first_holds_the_lock(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(tmp_path / "m.dlnet")], stdout=subprocess.PIPE
    )
    try:
        assert holder.stdout.readline().strip() == b"locked"
        with pytest.raises(LockedError, match=r"m\.dlnet: another process is writing"):
            with exclusive_lock(tmp_path / "m.dlnet", "model file"):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
    with exclusive_lock(tmp_path / "m.dlnet", "model file"):  # a killed holder frees it
        pass


HOLDER = """
import sys, time
from dlgjk_jax._src.files import exclusive_lock
with exclusive_lock(sys.argv[1], "model file"):
    print("locked", flush=True)
    time.sleep(600)
"""


def _train_command(robot_file, data_dir, out_dir, seed: int):
    return [
        sys.executable, "-m", "dlgjk_jax.cli", "train", "--robot", str(robot_file),
        "--pair", "LF-RF", "--data", str(data_dir), "--out-dir", str(out_dir), "--epochs", "3",
        "--hard-rounds", "0", "--samples", "2000", "--seed", str(seed), "--no-progress",
    ]  # fmt: skip


@pytest.mark.slow
def test_a_killed_train_leaves_the_old_model_or_a_complete_new_one(tmp_path, coarse_data):
    """`dlgjk train` killed at several points: the model path holds the previous
    file or a complete new model (it loads and passes its checksum); a second trainer
    of the same model is refused in one line while the first runs; a rerun succeeds."""
    robot_file = tmp_path / "coarse.toml"
    robot_file.write_text(coarse_toml())
    data_dir = coarse_data.path.parent
    out = tmp_path / "models"
    model = out / "four_arm_LF-RF.dlnet"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    old = atomic_write(model, b"the previous model").read_bytes()
    for k, after_s in enumerate((3.0, 8.0)):
        proc = subprocess.Popen(_train_command(robot_file, data_dir, out, k + 1), env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
        if k == 0:  # while it runs, a second trainer of the same file is refused
            time.sleep(after_s / 2)
            second = subprocess.run(_train_command(robot_file, data_dir, out, 9), env=env,
                                    capture_output=True, text=True, timeout=600)  # fmt: skip
            assert second.returncode == 2 and "another process is writing" in second.stderr
            assert second.stderr.count("\n") == 1, second.stderr
        time.sleep(after_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        now = model.read_bytes()
        if now != old:  # the kill came after the write: the new model is complete
            load_model(model)
            old = now
    again = subprocess.run(_train_command(robot_file, data_dir, out, 5), env=env,
                           capture_output=True, text=True, timeout=600)  # fmt: skip
    assert again.returncode == 0, again.stderr
    load_model(model)
    assert not list(out.glob(".*.tmp"))


def test_atomic_files_get_the_permissions_open_would_give(tmp_path):
    mask = os.umask(0o022)
    try:
        assert (atomic_write(tmp_path / "f", b"x").stat().st_mode & 0o777) == 0o644
    finally:
        os.umask(mask)
