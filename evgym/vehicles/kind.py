"""Which powertrain a vehicle parameter object is: one answer for the whole package."""

from __future__ import annotations

from evgym.vehicles.bev import BEVParams
from evgym.vehicles.volt import VoltParams


def vehicle_kind(vehicle) -> str:
    """``"bev"`` for :class:`~evgym.vehicles.bev.BEVParams`, ``"volt"`` for a Volt-type
    PHEV (:class:`~evgym.vehicles.volt.VoltParams`); TypeError for anything else."""
    if isinstance(vehicle, BEVParams):
        return "bev"
    if isinstance(vehicle, VoltParams):
        return "volt"
    raise TypeError(f"{type(vehicle).__name__} is not a vehicle of evgym "
                    "(expected BEVParams or VoltParams)")
