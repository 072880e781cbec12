"""MuJoCo as the judge of an MJCF robot: its own kinematics, its own geoms, its own
distance, in float64.

`MujocoJudge` compiles the robot's MJCF file with MuJoCo, sets each state's joints
(`qpos`, by joint name), runs `mj_kinematics` and takes `mj_geomDistance` of every geom
pair MuJoCo tests for collision among the geoms the robot checks. Which pairs those
are comes from MuJoCo itself, not from `robots.mjcf_pairs`: the pairs `mj_collision`
reports as contacts once every margin is made larger than the model
(`mujoco_tested_pairs`). A pair collides at a distance <= 0 (touching or deeper).

Only the tests and the benchmarks import this module; the product never does.
"""

from __future__ import annotations

import numpy as np

from .robots.types import Robot

_MARGIN_M = 100.0
"""A margin larger than any robot model here: every tested pair becomes a contact."""


def mujoco_tested_pairs(model, states=None) -> set[tuple[int, int]]:
    """Geom index pairs (g1 < g2) MuJoCo tests, from its own contacts: on a copy of
    `model` with every margin (geoms' and `<pair>`s') `_MARGIN_M` and the midphase off
    (its bounding-volume tree does not widen boxes by the margin), `mj_collision` at
    `qpos0` and at each row of `states` ((B, nq) qpos, optional) reports every such
    pair."""
    import mujoco

    copy = model.__copy__()
    copy.geom_margin[:] = _MARGIN_M
    copy.geom_gap[:] = 0.0
    copy.pair_margin[:] = _MARGIN_M  # a <pair> has its own margin
    copy.pair_gap[:] = 0.0
    copy.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MIDPHASE)
    data = mujoco.MjData(copy)
    out = set()
    rows = [copy.qpos0] + ([] if states is None else list(states))
    for qpos in rows:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(copy, data)
        mujoco.mj_collision(copy, data)
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            out.add((min(g1, g2), max(g1, g2)))
    return out


class MujocoJudge:
    """MuJoCo's float64 verdicts on a `Robot` read from an MJCF file (`robot.source`)."""

    def __init__(self, robot: Robot, path=None):
        import mujoco

        self.mujoco = mujoco
        self.model = mujoco.MjModel.from_xml_path(str(path or robot.source))
        self.data = mujoco.MjData(self.model)
        self.qpos_adr = np.array(
            [self.model.joint(name).qposadr[0] for name in robot.joint_names], int
        )
        self._named = {self.model.geom(g).name: g for g in range(self.model.ngeom)}
        checked = set()
        for a, b in robot.pairs:
            for i, j in robot.collider_pairs(a, b):
                checked |= {self.geom(robot.colliders[i].name), self.geom(robot.colliders[j].name)}
        self.pairs = sorted(p for p in mujoco_tested_pairs(self.model)
                            if p[0] in checked and p[1] in checked)  # fmt: skip
        """(g1, g2) geom pairs judged: MuJoCo's, among the geoms the robot checks."""

    def geom(self, collider_name: str) -> int:
        """The geom id a collider stands for: a piece `NAME#k` stands for `NAME`, an
        unnamed geom's collider `BODY/geomK` for its body's K-th geom."""
        base = collider_name.split("#", 1)[0]
        if base in self._named:
            return self._named[base]
        body, _, k = base.rpartition("/geom")
        return int(self.model.body(body).geomadr[0]) + int(k)

    def distances(self, q) -> np.ndarray:
        """(B, n_pairs) float64 `mj_geomDistance` of `self.pairs` at (B, n_joints) q,
        metres (negative: penetration), capped at 1 m."""
        q = np.asarray(q, np.float64).reshape(-1, len(self.qpos_adr))
        out = np.empty((len(q), len(self.pairs)))
        fromto = np.zeros(6)
        for b, row in enumerate(q):
            self.data.qpos[:] = self.model.qpos0
            self.data.qpos[self.qpos_adr] = row
            self.mujoco.mj_kinematics(self.model, self.data)
            for k, (g1, g2) in enumerate(self.pairs):
                out[b, k] = self.mujoco.mj_geomDistance(self.model, self.data, g1, g2, 1.0,
                                                        fromto)  # fmt: skip
        return out

    def colliding(self, q) -> np.ndarray:
        """(B,) bool: some judged pair at distance <= 0."""
        return np.asarray((self.distances(q) <= 0.0).any(axis=1))
