"""Mass, centre of mass and inertia of one object part."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from haoi_envs.errors import InvalidArgumentError


@dataclass(frozen=True, eq=False)
class PartMassProperties:
    """Rigid-body mass properties of one part, in its part frame.

    Attributes:
        mass: kg.
        com: ``(3,)`` centre of mass in the part frame, metres.
        inertia: ``(3, 3)`` inertia tensor about the centre of mass, part-frame axes, kg m^2.
        volume: mesh volume, m^3.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    volume: float


def mesh_mass_properties(mesh, mass: float | None, density: float | None) -> PartMassProperties:
    """Mass properties of a watertight mesh of given total mass or density.

    Args:
        mesh: watertight ``trimesh.Trimesh`` in the part frame.
        mass: total mass, kg (takes precedence), or ``None``.
        density: kg/m^3, used when ``mass`` is ``None``.
    """
    mp = mesh.mass_properties  # computed at density 1
    volume = float(abs(mp.volume))
    if mass is not None:
        rho = mass / volume
    elif density is not None:
        rho = float(density)
    else:
        raise InvalidArgumentError("mesh_mass_properties needs a mass or a density")
    inertia = np.asarray(mp.inertia, dtype=np.float64) * rho
    if mp.volume < 0:  # inverted winding
        inertia = -inertia
    inertia = 0.5 * (inertia + inertia.T)
    return PartMassProperties(
        float(rho * volume), np.asarray(mp.center_mass, dtype=np.float64), inertia, volume
    )
