"""Privileged contact queries on a MujocoSimulation (read the simulator, not a sensor).

Call them under ``sim.lock`` or from a step listener (which already holds it).
"""

from __future__ import annotations

import drivers.mujoco  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

from collections.abc import Collection
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from drivers.mujoco.sim import MujocoSimulation


@dataclass(frozen=True)
class Contact:
    """One active contact between two geom sets.

    position: (3,) world frame (m), midway between the surfaces; normal: (3,) unit,
    world frame, pointing from the geom of set ``a`` towards the geom of set ``b``;
    normal_force: N (>= 0, the force pressing the two geoms together).
    """

    position: NDArray[np.float64]
    normal: NDArray[np.float64]
    normal_force: float


def contacts_between(sim: MujocoSimulation, a: Collection[int], b: Collection[int]) -> list[Contact]:
    """Active contacts between any geom id in ``a`` and any in ``b`` (either order in MuJoCo)."""
    m, d = sim.model, sim.data
    out: list[Contact] = []
    f = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 in a and g2 in b:
            sign = 1.0
        elif g2 in a and g1 in b:
            sign = -1.0  # MuJoCo's normal points from geom1 to geom2
        else:
            continue
        if c.efc_address < 0:  # excluded / inactive (beyond margin): no force
            continue
        mujoco.mj_contactForce(m, d, i, f)
        out.append(Contact(position=c.pos.copy(), normal=sign * c.frame[:3].copy(), normal_force=float(f[0])))
    return out


def geom_distance(sim: MujocoSimulation, g1: int, g2: int, distmax: float = 0.5) -> float:
    """Smallest signed distance (m) between two geoms (negative: penetration), capped at ``distmax``."""
    return float(mujoco.mj_geomDistance(sim.model, sim.data, g1, g2, distmax, None))
