"""The coordinates Q of a facility: their names and units, and the check of a vector of them."""
from __future__ import annotations

import numpy as np

from .engine import TABLE_JOINT

__all__ = ["COORDINATES", "coordinates", "state_vector"]

COORDINATES = ("Q1", "Q2", "Q3", "Q4")
_UNITS = {"Q1": "m", "Q2": "m", "Q3": "rad", "Q4": "m"}


def coordinates(facility) -> list:
    """``(name, unit)`` of each coordinate of ``facility``'s Q: Q1..Q4, then each further joint
    by its URDF name, [m] for a prismatic joint, [rad] for a revolute one."""
    model = facility.model
    extra = [(model.names[j], "m" if model.joints[j].shortname().startswith("JointModelP") else "rad")
             for j in range(TABLE_JOINT + 1, model.njoints)]
    return [(name, _UNITS[name]) for name in COORDINATES] + extra


def state_vector(value, name: str, size: int = 4) -> np.ndarray:
    """``value`` as ``size`` finite floats, one per coordinate Q1, Q2, Q3, Q4, ..., or a
    ValueError naming ``name``."""
    v = np.asarray(value, dtype=float)
    if v.shape != (size,):
        coordinates = ", ".join(f"Q{i + 1}" for i in range(size))
        raise ValueError(f"{name}: expected {size} values (one per {coordinates}), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} = {v.tolist()}: values must be finite")
    return v
