"""Which geom pairs MuJoCo tests for collision: its collision filter, read from a
compiled `mujoco.MjModel`, so that an MJCF robot means here what it means in MuJoCo.

MuJoCo's rule (its documentation, "Collision detection"; `mj_collision` and
`filterBodyPair` in `engine_collision_driver.c`), for two geoms g1, g2 on bodies b1, b2:

- a `<pair>` of the model is always tested (it bypasses every filter below);
- otherwise the pair is skipped when
  - b1 and b2 are welded together (`body_weldid` equal: joined without a joint);
  - both weld bodies have no degree of freedom (static against static);
  - the parent filter is on (no `filterparent="disable"` flag) and, neither weld body
    being the world, one weld body is the weld body of the other's parent;
  - the body pair is in `<exclude>` (`exclude_signature`, body ids);
  - the bitmasks do not match: neither `contype1 & conaffinity2` nor
    `contype2 & conaffinity1`;
  - MuJoCo has no collision function for the two types (plane, height field).

MuJoCo's broad phase (bounding boxes) and margins only decide when a pair's distance
is computed, not which pairs count, so they do not enter. `tests/test_mjcf.py` checks
this rule against MuJoCo's own contacts with every margin made large.
"""

from __future__ import annotations

import itertools

import numpy as np

_NO_FUNCTION = {("plane", "plane"), ("hfield", "plane"), ("hfield", "hfield")}
"""Geom type pairs MuJoCo's collision table leaves empty."""
GEOM_TYPES = ("plane", "hfield", "sphere", "capsule", "ellipsoid", "cylinder", "box", "mesh",
              "sdf")  # fmt: skip
"""`mjtGeom` names by value."""


def geom_pairs(model) -> list[tuple[int, int]]:
    """The geom index pairs (g1 < g2) MuJoCo tests for collision in `model` (a
    `mujoco.MjModel`), sorted; see the module docstring for the rule."""
    import mujoco

    pairs = zip(model.pair_geom1, model.pair_geom2, strict=True)
    explicit = {(min(int(a), int(b)), max(int(a), int(b))) for a, b in pairs}
    excluded = {int(s) for s in model.exclude_signature}
    parent_filter = not model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    collidable = np.flatnonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0))
    out = set(explicit)
    for g1, g2 in itertools.combinations(collidable.tolist(), 2):
        if (g1, g2) not in out and _dynamic_pair(model, g1, g2, excluded, parent_filter):
            out.add((g1, g2))
    return sorted(p for p in out if _has_function(model, *p))


def _dynamic_pair(model, g1: int, g2: int, excluded: set[int], parent_filter: bool) -> bool:
    """Whether MuJoCo's filters let the geom pair through (no `<pair>` involved)."""
    b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
    w1, w2 = int(model.body_weldid[b1]), int(model.body_weldid[b2])
    if w1 == w2 or (model.body_dofnum[w1] == 0 and model.body_dofnum[w2] == 0):
        return False
    if parent_filter and w1 != 0 and w2 != 0:
        p1 = int(model.body_weldid[model.body_parentid[w1]])
        p2 = int(model.body_weldid[model.body_parentid[w2]])
        if w1 == p2 or w2 == p1:
            return False
    low, high = sorted((b1, b2))
    if (low << 16) + high in excluded:
        return False
    t1, a1 = int(model.geom_contype[g1]), int(model.geom_conaffinity[g1])
    t2, a2 = int(model.geom_contype[g2]), int(model.geom_conaffinity[g2])
    return bool(t1 & a2 or t2 & a1)


def _has_function(model, g1: int, g2: int) -> bool:
    types = tuple(sorted((GEOM_TYPES[model.geom_type[g1]], GEOM_TYPES[model.geom_type[g2]])))
    return types not in _NO_FUNCTION
