"""The benchmarks of `dlgjk bench`: one module per benchmark, each a function that
measures and returns a typed, frozen record of its figures (`result.BenchResult`:
`to_json()` is what `--json` prints, `text()` the table). They print figures and bounds;
they are never timed tests. Nothing in the package's core imports them.

`gjk` (pair queries and `exact_check` against coal), `dlnet` (DLNet over a whole grid),
`guard` and `soak` (the real-time gate, back to back and at 50 Hz), `urdf` (a URDF robot
against Pinocchio + coal), `paper` (the paper's tables and Fig. 18), `motions`
(certified motions against OMPL-style discrete checks), `plan` (OMPL planning),
`peers` (an MJCF robot against MuJoCo and MJX);
`timing` and `coal_peer` hold what they share.

Public names: the benchmark functions and their result records, imported on first use.
"""

_HOMES = {
    "BenchResult": "result",
    "bench_gjk": "gjk",
    "GjkResult": "gjk",
    "bench_dlnet": "dlnet",
    "DlnetResult": "dlnet",
    "bench_guard": "guard",
    "GuardResult": "guard",
    "soak_guard": "soak",
    "SoakResult": "soak_result",
    "bench_urdf": "urdf",
    "UrdfResult": "urdf",
    "bench_paper": "paper",
    "PaperResult": "paper",
    "bench_motions": "motions",
    "MotionsResult": "motions",
    "bench_plan": "plan",
    "PlanResult": "plan",
    "bench_peers": "peers",
    "PeersResult": "peers",
}
__all__ = list(_HOMES)
"""The public names, for `import *` and the API reference."""


def __getattr__(name: str):
    """The public names, from their modules on first use (PEP 562)."""
    if name not in _HOMES:
        raise AttributeError(f"module 'dlgjk_jax.bench' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
