"""Unit codes of the ATI Net CAN OEM (command 0x8) and their factors to SI units.

The device reports its calibrated output in the units of the active calibration;
multiply by ``factor`` to get newtons (force) or newton-metres (torque).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class ForceUnit(IntEnum):
    """Force unit codes (first byte of the 0x8 response)."""

    LBF = 1
    N = 2
    KLBF = 3
    KN = 4
    KGF = 5
    GF = 6


class TorqueUnit(IntEnum):
    """Torque unit codes (second byte of the 0x8 response)."""

    LBF_IN = 1
    LBF_FT = 2
    N_M = 3
    N_MM = 4
    KGF_CM = 5
    KN_M = 6


@dataclass(frozen=True)
class UnitInfo:
    """A unit's display name and its factor to SI (N or N m per unit)."""

    name: str
    factor: float


_LBF = 4.4482216152605  # N per lbf (exact by definition of the avoirdupois pound and g0)
_G0 = 9.80665  # m/s^2, standard gravity (kgf, gf)

FORCE_UNITS: dict[ForceUnit, UnitInfo] = {
    ForceUnit.LBF: UnitInfo("lbf", _LBF),
    ForceUnit.N: UnitInfo("N", 1.0),
    ForceUnit.KLBF: UnitInfo("klbf", 1e3 * _LBF),
    ForceUnit.KN: UnitInfo("kN", 1e3),
    ForceUnit.KGF: UnitInfo("kgf", _G0),
    ForceUnit.GF: UnitInfo("gf", 1e-3 * _G0),
}

TORQUE_UNITS: dict[TorqueUnit, UnitInfo] = {
    TorqueUnit.LBF_IN: UnitInfo("lbf-in", _LBF * 0.0254),
    TorqueUnit.LBF_FT: UnitInfo("lbf-ft", _LBF * 0.3048),
    TorqueUnit.N_M: UnitInfo("N m", 1.0),
    TorqueUnit.N_MM: UnitInfo("N mm", 1e-3),
    TorqueUnit.KGF_CM: UnitInfo("kgf cm", _G0 * 1e-2),
    TorqueUnit.KN_M: UnitInfo("kN m", 1e3),
}


def valid_codes(table: dict) -> str:
    """``"1 (lbf), 2 (N), ..."`` for error messages."""
    return ", ".join(f"{int(code)} ({info.name})" for code, info in table.items())
