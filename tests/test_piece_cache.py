"""Mesh pieces kept on disk: a second load reads them instead of decomposing, and no
file, however it was written, makes a piece smaller than the solid needs. Judged by the
closed form of a U-shaped block (`helpers.in_u`), not by the pieces' own records."""

import hashlib
import os
import warnings

import numpy as np
import pytest

pytest.importorskip("trimesh")

import dlgjk_jax  # noqa: E402
from dlgjk_jax._src.geometry import decompose, piece_cache  # noqa: E402

from .helpers import covered, in_u, u_block  # noqa: E402

OPTIONS = {"tolerance": 0.0, "max_vertices": 64, "grids": ((1, 1), (2, 2))}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder; returns its `pieces` subfolder."""
    monkeypatch.setenv("DLGJK_CACHE_DIR", str(tmp_path / "xla"))
    monkeypatch.delenv("DLGJK_COMPILATION_CACHE", raising=False)
    return tmp_path / "xla" / "pieces"


@pytest.fixture(scope="module")
def block():
    solid = u_block()
    rng = np.random.default_rng(4)
    p = rng.uniform(-0.16, 0.16, (30_000, 3))
    return np.asarray(solid.vertices), np.asarray(solid.faces), p[in_u(p)]


def no_decomposing(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("decomposed although the cache holds the pieces")

    monkeypatch.setattr(decompose, "decomposition", refuse)


def test_the_second_decomposition_is_read_from_the_cache(cache, block, monkeypatch):
    v, f, inside = block
    first = piece_cache.cached_decomposition(v, f, **OPTIONS)
    assert len(first.pieces) > 1 and len(list(cache.iterdir())) == 1
    assert (os.stat(next(cache.iterdir())).st_mode & 0o077) == 0  # this user's only
    no_decomposing(monkeypatch)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        second = piece_cache.cached_decomposition(v, f, **OPTIONS)
    assert len(second.pieces) == len(first.pieces)
    for a, b in zip(first.pieces, second.pieces, strict=True):
        np.testing.assert_array_equal(a.points, b.points)
        assert a.leaf == b.leaf and a.added_m == b.added_m
    assert covered(second.pieces, inside).all()


def test_other_options_or_another_mesh_are_other_entries(cache, block):
    v, f, _ = block
    piece_cache.cached_decomposition(v, f, **OPTIONS)
    piece_cache.cached_decomposition(v, f, **{**OPTIONS, "max_vertices": 32})
    piece_cache.cached_decomposition(v * 1.01, f, **OPTIONS)
    assert len(list(cache.iterdir())) == 3


def forge(path, found):
    """Write `found` into `path` as a writer who knows the format would: the right key
    and a valid checksum."""
    blob = path.read_bytes()
    body = blob[64:]
    length, _, rest = body[len(piece_cache.MAGIC) :].partition(b"\n")
    text = rest[: int(length)].decode()
    piece_cache._write(path, text, found)


def shrunk(found, factor=0.9):
    """`found` with every piece shrunk about its centroid."""
    pieces = [
        p._replace(points=p.points.mean(0) + factor * (p.points - p.points.mean(0)))
        for p in found.pieces
    ]
    return found._replace(pieces=pieces)


@pytest.mark.parametrize(
    "poison, reason",
    [("shrunk pieces", "outside its piece"), ("a piece left out", "has no piece"),
     ("a cut outside its cell", "outside its cell"), ("a cycle in the tree", "not a tree"),
     ("skewed axes", "not orthonormal"), ("a flipped byte", "checksum"),
     ("another mesh's", "key is another"), ("a NaN vertex", "finite points"),
     ("a NaN origin", "origin"), ("a far origin", "origin"), ("no pieces", "no pieces"),
     ("a piece 1e20 m away", "farther"), ("a flat extra piece", "flat"),
     ("a piece twice", "distinct leaves"), ("a broken archive", "(BadZipFile|ValueError)")],
)  # fmt: skip
def test_a_poisoned_file_is_never_used(cache, block, poison, reason):
    """Each poison is refused for its own reason (the checksum and key alone would pass
    a forged file: `forge` writes valid ones), and the mesh is decomposed again."""
    v, f, inside = block
    fresh = piece_cache.cached_decomposition(v, f, **OPTIONS)
    (path,) = cache.iterdir()
    if poison == "shrunk pieces":
        forge(path, shrunk(fresh))
        assert not covered(shrunk(fresh).pieces, inside).all()  # it would have lied
    elif poison == "a piece left out":
        forge(path, fresh._replace(pieces=fresh.pieces[1:]))
    elif poison == "a cut outside its cell":
        node = next(i for i, n in enumerate(fresh.tree) if n.axis >= 0)
        tree = list(fresh.tree)
        tree[node] = tree[node]._replace(at=float("inf"))
        forge(path, fresh._replace(tree=tuple(tree)))
    elif poison == "a cycle in the tree":
        node = next(i for i, n in enumerate(fresh.tree) if n.axis >= 0)
        tree = list(fresh.tree)
        tree[node] = tree[node]._replace(left=0)
        forge(path, fresh._replace(tree=tuple(tree)))
    elif poison == "skewed axes":
        forge(path, fresh._replace(axes=fresh.axes * 0.9))
    elif poison == "a flipped byte":
        blob = bytearray(path.read_bytes())
        blob[len(blob) // 2] ^= 0xFF
        path.write_bytes(bytes(blob))
    elif poison == "another mesh's":
        piece_cache.cached_decomposition(v * 0.5, f, **OPTIONS)
        other = next(p for p in cache.iterdir() if p != path)
        path.write_bytes(other.read_bytes())
    elif poison == "a NaN vertex":
        bad = fresh.pieces[0]._replace(points=np.where(True, np.nan, fresh.pieces[0].points))
        forge(path, fresh._replace(pieces=[bad, *fresh.pieces[1:]]))
    elif poison == "a NaN origin":
        forge(path, fresh._replace(mean=np.full(3, np.nan)))
    elif poison == "a far origin":
        forge(path, fresh._replace(mean=np.full(3, 1e20)))
    elif poison == "no pieces":
        forge(path, fresh._replace(pieces=[]))
    elif poison == "a piece 1e20 m away":
        far = fresh.pieces[0]._replace(points=fresh.pieces[0].points * 1e20)
        forge(path, fresh._replace(pieces=[far, *fresh.pieces[1:]]))
    elif poison == "a flat extra piece":
        flat = fresh.pieces[0]._replace(points=np.eye(3)[[0, 1, 0, 1]] * 0.01, leaf=10_000)
        forge(path, fresh._replace(pieces=[*fresh.pieces, flat]))
    elif poison == "a piece twice":
        forge(path, fresh._replace(pieces=[*fresh.pieces, fresh.pieces[0]]))
    else:  # a valid checksum and key over bytes that are no archive
        blob = path.read_bytes()
        length, _, rest = blob[64 + len(piece_cache.MAGIC) :].partition(b"\n")
        body = piece_cache.MAGIC + length + b"\n" + rest[: int(length)] + b"PK not a zip"
        path.write_bytes(hashlib.sha256(body).hexdigest().encode() + body)
    with pytest.warns(piece_cache.PieceCacheWarning, match=f"not used.*{reason}"):
        again = piece_cache.cached_decomposition(v, f, **OPTIONS)
    assert covered(again.pieces, inside).all()  # the closed form's solid, all of it
    for a, b in zip(fresh.pieces, again.pieces, strict=True):
        np.testing.assert_array_equal(a.points, b.points)
    with warnings.catch_warnings():  # written over: the next read is clean
        warnings.simplefilter("error")
        piece_cache.cached_decomposition(v, f, **OPTIONS)


def test_larger_pieces_from_a_file_are_used(cache, block, monkeypatch):
    """A file can make a collider larger, never smaller: grown pieces pass the check
    (they still contain the surface of each cell) and are what the caller gets."""
    v, f, inside = block
    fresh = piece_cache.cached_decomposition(v, f, **OPTIONS)
    (path,) = cache.iterdir()
    forge(path, shrunk(fresh, factor=1.1))
    no_decomposing(monkeypatch)
    got = piece_cache.cached_decomposition(v, f, **OPTIONS)
    np.testing.assert_allclose(got.pieces[0].points, shrunk(fresh, 1.1).pieces[0].points)
    assert covered(got.pieces, inside).all()


def test_no_cache_when_off_or_when_the_folder_is_not_private(cache, block, monkeypatch):
    v, f, _ = block
    monkeypatch.setenv("DLGJK_COMPILATION_CACHE", "0")
    piece_cache.cached_decomposition(v, f, **OPTIONS)
    assert not cache.exists()
    monkeypatch.delenv("DLGJK_COMPILATION_CACHE")
    cache.mkdir(parents=True)
    os.chmod(cache, 0o777)
    piece_cache.cached_decomposition(v, f, **OPTIONS)
    assert not list(cache.iterdir())  # a folder others can write is never read or written


def test_a_file_another_user_could_write_is_not_read(cache, block):
    v, f, _ = block
    piece_cache.cached_decomposition(v, f, **OPTIONS)
    (path,) = cache.iterdir()
    os.chmod(path, 0o666)
    with pytest.warns(piece_cache.PieceCacheWarning, match="writable by group or others"):
        piece_cache.cached_decomposition(v, f, **OPTIONS)


def test_a_robot_loads_its_pieces_from_the_cache(cache, monkeypatch, tmp_path):
    """`load_robot(geometry="decomposed")` twice: the second load decomposes nothing and
    gives the same colliders."""
    solid = u_block()
    mesh = tmp_path / "u.stl"
    solid.export(mesh)
    urdf = tmp_path / "u.urdf"
    urdf.write_text(U_ROBOT.format(mesh=mesh))
    arms = {"a": "a*", "b": "b*"}
    first = dlgjk_jax.load_robot(urdf, arms=arms, geometry="decomposed")
    assert len(list(cache.iterdir())) == 1
    no_decomposing(monkeypatch)
    second = dlgjk_jax.load_robot(urdf, arms=arms, geometry="decomposed")
    assert len(first.colliders) == len(second.colliders) > 2
    for a, b in zip(first.colliders, second.colliders, strict=True):
        np.testing.assert_array_equal(a.points, b.points)


LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>'
U_ROBOT = (
    """<robot name="u">
  <link name="base"/>
  <link name="a_link"><collision><geometry><mesh filename="{mesh}"/></geometry></collision>
  </link>
  <link name="b_link"><collision><geometry><box size="0.05 0.05 0.05"/></geometry></collision>
  </link>
  <joint name="ja" type="revolute"><parent link="base"/><child link="a_link"/>
    <axis xyz="0 0 1"/>LIMIT</joint>
  <joint name="jb" type="revolute"><parent link="base"/><child link="b_link"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>LIMIT</joint>
</robot>
"""
).replace("LIMIT", LIMIT)
