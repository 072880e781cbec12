"""`dlgjk dataset` across 2 and 3 real processes of one `jax.distributed` job on this
host (coordinator on localhost, CPU): the result is bit for bit the one-process
build, also after a process is SIGKILLed and the job rerun; one lock per index."""

import socket
import subprocess

import numpy as np
import pytest

from dlgjk_jax._src.learning import dataset as ds

from .helpers import assert_same_data, dataset_args, hold_locks, start_cli

pytestmark = pytest.mark.slow
TIMEOUT_S = 600


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _job(robot, out, n: int, kill=None):
    """Start the n processes of a job (`RUN_CLI`); `kill` maps a process index to the
    chunk after which it is SIGKILLed."""
    port = _free_port()
    return [
        start_cli(
            (kill or {}).get(i, -1),
            dataset_args(
                robot,
                out,
                "--coordinator",
                f"localhost:{port}",
                "--num-processes",
                n,
                "--process-id",
                i,
            ),  # fmt: skip
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for i in range(n)
    ]


def _wait(procs) -> list[tuple[int, str, str]]:
    """(exit code, stdout, stderr) of each process."""
    out = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=TIMEOUT_S)
        out.append((p.returncode, stdout.decode(), stderr.decode()))
    return out


@pytest.mark.parametrize("n", [3])  # 2 processes: the rerun job below
def test_processes_build_the_one_process_dataset(coarse, coarse_data, tmp_path, n):
    results = _wait(_job(coarse, tmp_path, n))
    assert [rc for rc, _, _ in results] == [0] * n, [err[-2000:] for _, _, err in results]
    reports = [[line for line in out.splitlines() if "states/s" in line] for _, out, _ in results]
    assert len(reports[0]) == 1 and not any(reports[1:])  # process 0 reports
    data = assert_same_data(ds.dataset_path(tmp_path, coarse, "LF-RF"), coarse, coarse_data)
    assert np.array_equal(data.distance, coarse_data.distance)
    assert np.array_equal(data.collision, coarse_data.collision)
    assert data.metadata["processes"] == n and data.metadata["devices_per_process"] == 1
    assert data.metadata["devices"] == n


def test_killed_process_and_rerun_job(coarse, coarse_data, tmp_path):
    """Process 1 is SIGKILLed after its first chunk; the job is stopped (as a cluster
    scheduler does) and rerun with the same command: bit for bit the same dataset."""
    procs = _job(coarse, tmp_path, 2, kill={1: 1})
    _, stderr = procs[1].communicate(timeout=TIMEOUT_S)
    assert procs[1].returncode == -9, stderr.decode()[-2000:]
    procs[0].kill()
    procs[0].communicate(timeout=TIMEOUT_S)
    partial = ds.dataset_path(tmp_path, coarse, "LF-RF").with_suffix(".partial")
    done = sorted(int(f.stem) for f in (partial / "chunks").glob("*.npz"))
    assert 1 in done and len(done) < 8  # process 1's chunks are 1, 3, 5, 7
    results = _wait(_job(coarse, tmp_path, 2))
    assert [rc for rc, _, _ in results] == [0, 0], [err[-2000:] for _, _, err in results]
    assert_same_data(ds.dataset_path(tmp_path, coarse, "LF-RF"), coarse, coarse_data)


def test_copies_of_a_process_index_refuse(coarse, tmp_path):
    """A job whose process indices are all held by another run: every process refuses
    at once with one line and exit code 2."""
    final = ds.dataset_path(tmp_path, coarse, "LF-RF")
    holder = hold_locks([final.with_suffix(f".partial.{i}.lock") for i in (0, 1)])
    try:
        results = _wait(_job(coarse, tmp_path, 2))
    finally:
        holder.communicate(b"", timeout=60)
    for i, (rc, _, err) in enumerate(results):
        assert rc == 2, err[-2000:]
        lines = [line for line in err.splitlines() if line.startswith("dlgjk dataset:")]
        assert len(lines) == 1 and f"(process index {i}) is building" in lines[0], err
    assert not final.exists()
