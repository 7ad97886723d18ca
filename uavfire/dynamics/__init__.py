"""Drone models with their low-level controllers, behind one small interface.

``load_dynamics("f450")`` gives the default plug-in.  To add a model, write its
MJCF under ``assets/drones/`` and register a ``DroneDynamics`` factory here.
"""

from __future__ import annotations

from collections.abc import Callable

from uavfire.dynamics.base import DroneDynamics
from uavfire.dynamics.quadrotor import QuadrotorDynamics, QuadrotorGains, QuadrotorParams

REGISTRY: dict[str, Callable[[], DroneDynamics]] = {
    "f450": QuadrotorDynamics,
}


def load_dynamics(name: str = "f450") -> DroneDynamics:
    """A fresh plug-in instance by registry name."""
    if name not in REGISTRY:
        raise ValueError(f"unknown dynamics {name!r}; registered: {sorted(REGISTRY)}")
    return REGISTRY[name]()


__all__ = [
    "DroneDynamics",
    "QuadrotorDynamics",
    "QuadrotorGains",
    "QuadrotorParams",
    "REGISTRY",
    "load_dynamics",
]
