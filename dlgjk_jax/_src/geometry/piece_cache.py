"""Convex pieces of meshes, kept on disk by mesh hash, and checked before use.

Cutting a mesh into pieces (`decompose.decomposition`) takes 0.1 to 1 s a mesh, so
loading a robot whose meshes are decomposed (`geometry="auto"`) would take seconds each
time. `cached_decomposition` keeps every decomposition in the cache folder's `pieces`
subfolder (`cache_dir()`: `$DLGJK_CACHE_DIR`, else
`~/.cache/dlgjk_jax/xla`), one file per mesh and options, named by the SHA-256 of its
key: the mesh's vertices and triangles, the tolerance, the vertex bound, the grids and
the source of `decompose.py` and `hull.py`.

Safety. A file is used only when it is this user's and writable by no one else, its
SHA-256 checksum covers its key and its pieces, its key is exactly the caller's, and
its pieces pass `decompose.covers` on the caller's mesh: every point of the mesh
surface in each cell lies in that cell's piece, which is what the pieces' containment
of the solid rests on. So a damaged, mixed-up or forged file can make a collider
larger, never smaller: it is never trusted for "free". A file that fails any of this is
decomposed again and written over, with one `PieceCacheWarning`.

Off with the compilation cache (`DLGJK_COMPILATION_CACHE=0`), or where the folder is
refused or takes no write: then every mesh is decomposed in the process.

File format: `files.write_keyed`'s (a checksum over a magic line, the key text and the
payload), with `MAGIC` and, as the payload, an `.npz` archive (no pickles) of the frame,
the k-d tree, and each piece's points, added metres and leaf.
"""

from __future__ import annotations

import hashlib
import io
import pathlib
import warnings

import numpy as np

from ..compilation_cache import cache_dir, cache_disabled
from ..files import read_keyed, untrusted, write_keyed
from . import cells, decompose, hull

MAGIC = b"dlgjk_jax mesh pieces 1\n"
_SOURCE: str | None = None


class PieceCacheWarning(UserWarning):
    """A cached decomposition was not used (damaged, another mesh's, or failing
    `decompose.covers`), or could not be written."""


def cached_decomposition(vertices, faces, *, tolerance: float, max_vertices: int,
                         grids=decompose.START) -> decompose.Decomposition:  # fmt: skip
    """`decompose.decomposition(vertices, faces, ...)`, from the cache when it holds
    this mesh's (checked, module docstring), else computed and stored.

    Args:
      vertices: (n, 3) mesh vertices, metres.
      faces: (f, 3) integer triangles into `vertices`.
      tolerance: metres (`decompose.decomposition`).
      max_vertices: vertex bound of each piece.
      grids: the cell grids to try.
    """
    v = np.ascontiguousarray(hull.check_lengths(vertices, "mesh vertices").reshape(-1, 3))
    f = np.ascontiguousarray(np.asarray(faces, np.int64).reshape(-1, 3))
    folder = _folder()
    text = _key_text(v, f, tolerance, max_vertices, grids)
    path = None if folder is None else folder / hashlib.sha256(text.encode()).hexdigest()
    if path is not None and path.exists():
        try:
            found = _read(path, text)
            why = _unsound(found, v, max_vertices) or decompose.covers(v, f, found)
        except Exception as err:  # a file from anywhere: any failure means "not used"
            why = f"{type(err).__name__}: {err}"
        if why is None:
            return found
        warnings.warn(f"dlgjk_jax: cached mesh pieces {path} are not used ({why}); "
                      "decomposing the mesh again", PieceCacheWarning, stacklevel=3)  # fmt: skip
    found = decompose.decomposition(v, f, tolerance=tolerance, max_vertices=max_vertices,
                                    grids=grids)  # fmt: skip
    if path is not None:
        _write(path, text, found)
    return found


def _unsound(found: decompose.Decomposition, v: np.ndarray, max_vertices: int) -> str | None:
    """Why a read decomposition's pieces are not colliders of the mesh `v` ((n, 3)
    vertices): none; one not a finite solid of 4 to `max_vertices` float points; one
    farther from the mesh than its diameter (where Qhull's rounding would hide a point
    outside it). None when every piece is sound."""
    if not found.pieces:
        return "it has no pieces"
    lo, hi = v.min(0), v.max(0)
    reach = float(np.max(hi - lo))
    for k, piece in enumerate(found.pieces):
        points = np.asarray(piece.points)
        if points.dtype.kind != "f" or points.ndim != 2 or points.shape[1] != 3:
            return f"piece {k} is {points.dtype} of shape {points.shape}, not (m, 3) floats"
        if not 4 <= len(points) <= max_vertices or not np.isfinite(points).all():
            return f"piece {k} is not 4 to {max_vertices} finite points"
        if np.any(points < lo - reach) or np.any(points > hi + reach):
            return f"piece {k} reaches farther from the mesh than its diameter"
        hull.check_solid(points.astype(np.float64))
    return None


def _folder() -> pathlib.Path | None:
    """The `pieces` folder, made if needed and trusted (this user's, writable by no one
    else), or None (the cache is off, or the folder is refused)."""
    if cache_disabled():
        return None
    folder = cache_dir() / "pieces"
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        if untrusted(folder) or untrusted(folder.parent):
            return None
    except OSError:
        return None
    return folder


def _source() -> str:
    """SHA-256 of `decompose.py`, `cells.py` and `hull.py` (changed code never reuses old
    pieces)."""
    global _SOURCE
    if _SOURCE is None:
        digest = hashlib.sha256()
        for module in (decompose, cells, hull):
            digest.update(pathlib.Path(module.__file__).read_bytes())
        _SOURCE = digest.hexdigest()
    return _SOURCE


def _key_text(v: np.ndarray, f: np.ndarray, tolerance, max_vertices, grids) -> str:
    """Everything a decomposition depends on, as text."""
    mesh = hashlib.sha256(v.astype("<f8").tobytes() + f.astype("<i8").tobytes()).hexdigest()
    options = (float(tolerance), int(max_vertices), tuple(map(tuple, grids)),
               decompose.SURFACE_SAMPLES, decompose.MAX_PIECES, decompose.SPLIT_AT)  # fmt: skip
    return repr(("mesh pieces", mesh, v.shape, f.shape, options, _source(), np.__version__))


def _write(path: pathlib.Path, text: str, found: decompose.Decomposition) -> None:
    """Store `found` under `path` (atomically, this user's only); a failure is one warning."""
    tree = np.array([tuple(node) for node in found.tree], np.float64).reshape(-1, 4)
    arrays = {"mean": found.mean, "axes": found.axes, "tree": tree}
    for k, piece in enumerate(found.pieces):
        arrays[f"points{k}"] = piece.points
        arrays[f"added{k}"] = np.float64(piece.added_m)
        arrays[f"leaf{k}"] = np.int64(piece.leaf)
    buffer = io.BytesIO()
    np.savez(buffer, count=np.int64(len(found.pieces)), **arrays)
    try:
        write_keyed(path, MAGIC, text, buffer.getvalue())
    except OSError as err:
        warnings.warn(f"dlgjk_jax: cannot write mesh pieces {path} ({err.strerror})",
                      PieceCacheWarning, stacklevel=4)  # fmt: skip


def _read(path: pathlib.Path, text: str) -> decompose.Decomposition:
    """The decomposition in `path`, if the file is this user's only, whole, and keyed
    exactly `text` (ValueError says which fails; `decompose.covers` is the caller's)."""
    payload = read_keyed(path, MAGIC, text, "mesh-pieces")
    with np.load(io.BytesIO(payload), allow_pickle=False) as data:
        rows = np.asarray(data["tree"], np.float64).reshape(-1, 4).tolist()
        tree = tuple(decompose.Node(int(r[0]), r[1], int(r[2]), int(r[3])) for r in rows)
        count = int(data["count"])
        points = [data[f"points{k}"] for k in range(count)]
        added = [float(data[f"added{k}"]) for k in range(count)]
        leaves = [int(data[f"leaf{k}"]) for k in range(count)]
        pieces = [decompose.Piece(*piece) for piece in zip(points, added, leaves, strict=True)]
        return decompose.Decomposition(data["mean"], data["axes"], tree, pieces)
