"""ATI Net CAN OEM responses: typed messages, their frames, and the multi-frame readings they form."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import ClassVar, Union

from drivers.can_ft.frames import (
    N_GAUGES,
    Frame,
    Opcode,
    ProtocolError,
    ProtocolErrorKind,
    arbitration_id,
    check_dlc,
    check_frame_base,
    decode_status,
)
from drivers.can_ft.units import FORCE_UNITS, TORQUE_UNITS, ForceUnit, TorqueUnit, valid_codes

def _int16(x: int, what: str) -> int:
    if not -0x8000 <= x <= 0x7FFF:
        raise ValueError(f"{what} must be an int16, got {x}")
    return int(x)


@dataclass(frozen=True)
class StrainGaugesA:
    """Frame 0x0 of a strain-gauge reading: status word and gauges (sg0, sg2, sg4)."""

    status: int
    gauges: tuple[int, int, int]
    opcode: ClassVar[Opcode] = Opcode.READ_STRAIN_GAUGES

    def __post_init__(self) -> None:
        if not 0 <= self.status <= 0xFFFF:
            raise ValueError(f"status must be a u16, got {self.status}")
        object.__setattr__(self, "gauges", tuple(_int16(g, "strain gauge") for g in self.gauges))
        if len(self.gauges) != 3:
            raise ValueError("frame A carries three gauges (sg0, sg2, sg4)")


@dataclass(frozen=True)
class StrainGaugesB:
    """Frame 0x1 of a strain-gauge reading: gauges (sg1, sg3, sg5)."""

    gauges: tuple[int, int, int]
    opcode: ClassVar[Opcode] = Opcode.STRAIN_GAUGES_B

    def __post_init__(self) -> None:
        object.__setattr__(self, "gauges", tuple(_int16(g, "strain gauge") for g in self.gauges))
        if len(self.gauges) != 3:
            raise ValueError("frame B carries three gauges (sg1, sg3, sg5)")


@dataclass(frozen=True)
class StrainGaugeReading:
    """A complete reading: status word and the six gauges sg0..sg5 in gauge order (counts)."""

    status: int
    gauges: tuple[int, int, int, int, int, int]

    @property
    def flags(self) -> tuple[str, ...]:
        return decode_status(self.status)

    def frames(self) -> tuple[StrainGaugesA, StrainGaugesB]:
        g = self.gauges
        return StrainGaugesA(self.status, (g[0], g[2], g[4])), StrainGaugesB((g[1], g[3], g[5]))


def combine_strain_gauges(a: StrainGaugesA, b: StrainGaugesB) -> StrainGaugeReading:
    """Interleave the two frames into sg0..sg5."""
    (s0, s2, s4), (s1, s3, s5) = a.gauges, b.gauges
    return StrainGaugeReading(a.status, (s0, s1, s2, s3, s4, s5))


@dataclass(frozen=True)
class MatrixRowPart:
    """One of the three frames answering 0x2: ``part`` 0, 1, 2 carries row elements 2*part, 2*part + 1."""

    part: int
    values: tuple[float, float]

    def __post_init__(self) -> None:
        if self.part not in (0, 1, 2):
            raise ValueError(f"matrix row part must be 0, 1 or 2, got {self.part}")

    @property
    def opcode(self) -> Opcode:
        return Opcode(Opcode.READ_MATRIX_ROW + self.part)


def split_matrix_row(row: tuple[float, ...] | list[float]) -> tuple[MatrixRowPart, MatrixRowPart, MatrixRowPart]:
    """The three response parts of a row of six elements."""
    if len(row) != N_GAUGES:
        raise ValueError(f"a calibration matrix row has 6 elements, got {len(row)}")
    return tuple(MatrixRowPart(p, (float(row[2 * p]), float(row[2 * p + 1]))) for p in range(3))  # type: ignore[return-value]


def combine_matrix_row(parts: tuple[MatrixRowPart, ...] | list[MatrixRowPart]) -> tuple[float, ...]:
    """Row elements 0..5 from parts 0, 1, 2 (in that order)."""
    if [p.part for p in parts] != [0, 1, 2]:
        raise ValueError(f"matrix row parts must be 0, 1, 2 in order, got {[p.part for p in parts]}")
    return tuple(v for p in parts for v in p.values)


@dataclass(frozen=True)
class SerialNumber:
    text: str
    opcode: ClassVar[Opcode] = Opcode.READ_SERIAL_NUMBER

    def __post_init__(self) -> None:
        if len(self.text) > 8 or not all(0x20 <= ord(c) < 0x7F for c in self.text):
            raise ValueError(f"serial number must be at most 8 printable ASCII characters, got {self.text!r}")


@dataclass(frozen=True)
class ActiveCalibration:
    index: int
    opcode: ClassVar[Opcode] = Opcode.SET_ACTIVE_CALIBRATION

    def __post_init__(self) -> None:
        if not 0 <= self.index <= 0xFF:
            raise ValueError(f"calibration echo is a u8, got {self.index}")


@dataclass(frozen=True)
class CountsPerUnit:
    """Counts per force unit and per torque unit of the active calibration (u32 each)."""

    force: int
    torque: int
    opcode: ClassVar[Opcode] = Opcode.READ_COUNTS_PER_UNIT

    def __post_init__(self) -> None:
        for v in (self.force, self.torque):
            if not 0 <= v <= 0xFFFFFFFF:
                raise ValueError(f"counts per unit are u32, got {v}")


@dataclass(frozen=True)
class UnitCodes:
    force: ForceUnit
    torque: TorqueUnit
    opcode: ClassVar[Opcode] = Opcode.READ_UNIT_CODES

    def __post_init__(self) -> None:
        object.__setattr__(self, "force", ForceUnit(self.force))
        object.__setattr__(self, "torque", TorqueUnit(self.torque))


@dataclass(frozen=True)
class DiagnosticReading:
    """Raw ADC reading (u16) of the channel that was asked for (the response does not say which)."""

    value: int
    opcode: ClassVar[Opcode] = Opcode.READ_DIAGNOSTIC_ADC

    def __post_init__(self) -> None:
        if not 0 <= self.value <= 0xFFFF:
            raise ValueError(f"ADC reading is a u16, got {self.value}")


@dataclass(frozen=True)
class BaseIdEcho:
    base_id: int
    opcode: ClassVar[Opcode] = Opcode.SET_BASE_ID

    def __post_init__(self) -> None:
        if not 0 <= self.base_id <= 0xFF:
            raise ValueError(f"base id echo is a u8, got {self.base_id}")


@dataclass(frozen=True)
class BaudRateEcho:
    divisor: int
    opcode: ClassVar[Opcode] = Opcode.SET_BAUD_RATE

    def __post_init__(self) -> None:
        if not 0 <= self.divisor <= 0xFF:
            raise ValueError(f"baud divisor echo is a u8, got {self.divisor}")


@dataclass(frozen=True)
class FirmwareVersion:
    major: int
    minor: int
    build: int
    opcode: ClassVar[Opcode] = Opcode.READ_FIRMWARE_VERSION

    def __post_init__(self) -> None:
        if not (0 <= self.major <= 0xFF and 0 <= self.minor <= 0xFF and 0 <= self.build <= 0xFFFF):
            raise ValueError(f"firmware version is u8.u8 build u16, got {self.major}.{self.minor} build {self.build}")

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}.{self.build}"


Response = Union[StrainGaugesA, StrainGaugesB, MatrixRowPart, SerialNumber, ActiveCalibration, CountsPerUnit,
                 UnitCodes, DiagnosticReading, BaseIdEcho, BaudRateEcho, FirmwareVersion]

#: response opcode -> payload length (DLC)
RESPONSE_DLC: dict[Opcode, int] = {
    Opcode.READ_STRAIN_GAUGES: 8, Opcode.STRAIN_GAUGES_B: 6, Opcode.READ_MATRIX_ROW: 8, Opcode.MATRIX_ROW_B: 8,
    Opcode.MATRIX_ROW_C: 8, Opcode.READ_SERIAL_NUMBER: 8, Opcode.SET_ACTIVE_CALIBRATION: 1,
    Opcode.READ_COUNTS_PER_UNIT: 8, Opcode.READ_UNIT_CODES: 2, Opcode.READ_DIAGNOSTIC_ADC: 2,
    Opcode.SET_BASE_ID: 1, Opcode.SET_BAUD_RATE: 1, Opcode.READ_FIRMWARE_VERSION: 4,
}


def encode_response(base_id: int, response: Response) -> Frame:
    """The frame the sensor at ``base_id`` sends for ``response``."""
    r = response
    if isinstance(r, StrainGaugesA):
        data = struct.pack(">Hhhh", r.status, *r.gauges)
    elif isinstance(r, StrainGaugesB):
        data = struct.pack(">hhh", *r.gauges)
    elif isinstance(r, MatrixRowPart):
        data = struct.pack(">ff", *r.values)
    elif isinstance(r, SerialNumber):
        data = r.text.encode("ascii").ljust(8, b"\0")
    elif isinstance(r, ActiveCalibration):
        data = bytes([r.index])
    elif isinstance(r, CountsPerUnit):
        data = struct.pack(">II", r.force, r.torque)
    elif isinstance(r, UnitCodes):
        data = bytes([int(r.force), int(r.torque)])
    elif isinstance(r, DiagnosticReading):
        data = struct.pack(">H", r.value)
    elif isinstance(r, BaseIdEcho):
        data = bytes([r.base_id])
    elif isinstance(r, BaudRateEcho):
        data = bytes([r.divisor])
    elif isinstance(r, FirmwareVersion):
        data = struct.pack(">BBH", r.major, r.minor, r.build)
    else:
        raise TypeError(f"not a protocol response: {r!r}")
    return Frame(arbitration_id(base_id, r.opcode), data)


def encode_strain_gauges(base_id: int, reading: StrainGaugeReading) -> tuple[Frame, Frame]:
    """Frames 0x0 then 0x1 of a strain-gauge reading."""
    a, b = reading.frames()
    return encode_response(base_id, a), encode_response(base_id, b)


def encode_matrix_row(base_id: int, row: tuple[float, ...] | list[float]) -> tuple[Frame, Frame, Frame]:
    """Frames 0x2, 0x3, 0x4 of a calibration matrix row (values are sent as float32)."""
    return tuple(encode_response(base_id, p) for p in split_matrix_row(row))  # type: ignore[return-value]


def _bad(frame: Frame, message: str) -> ProtocolError:
    return ProtocolError(f"id 0x{frame.arbitration_id:03x}: {message}", kind=ProtocolErrorKind.BAD_VALUE, frame=frame)


def decode_response(base_id: int, frame: Frame) -> Response:
    """The response carried by ``frame`` from the sensor at ``base_id``. Raises ProtocolError."""
    check_frame_base(base_id, frame)
    try:
        op = Opcode(frame.opcode)
        want = RESPONSE_DLC[op]
    except (ValueError, KeyError):
        raise ProtocolError(f"unknown response opcode 0x{frame.opcode:x} (id 0x{frame.arbitration_id:03x}); "
                            f"responses use 0x0-0x9, 0xD, 0xE, 0xF", kind=ProtocolErrorKind.UNKNOWN_OPCODE,
                            frame=frame) from None
    check_dlc(frame, want, f"response 0x{op:x} ({op.name.lower()})")
    d = frame.data
    if op == Opcode.READ_STRAIN_GAUGES:
        status, *g = struct.unpack(">Hhhh", d)
        return StrainGaugesA(status, tuple(g))
    if op == Opcode.STRAIN_GAUGES_B:
        return StrainGaugesB(struct.unpack(">hhh", d))
    if op in (Opcode.READ_MATRIX_ROW, Opcode.MATRIX_ROW_B, Opcode.MATRIX_ROW_C):
        values = struct.unpack(">ff", d)
        if not all(math.isfinite(v) for v in values):
            raise _bad(frame, f"calibration matrix element is not finite: {values}")
        return MatrixRowPart(op - Opcode.READ_MATRIX_ROW, values)
    if op == Opcode.READ_SERIAL_NUMBER:
        text = d.rstrip(b"\0 ")
        if not all(0x20 <= c < 0x7F for c in text):
            raise _bad(frame, f"serial number is not printable ASCII: {d!r}")
        return SerialNumber(text.decode("ascii"))
    if op == Opcode.SET_ACTIVE_CALIBRATION:
        return ActiveCalibration(d[0])
    if op == Opcode.READ_COUNTS_PER_UNIT:
        force, torque = struct.unpack(">II", d)
        if force == 0 or torque == 0:
            raise _bad(frame, f"counts per unit must be positive, got force {force}, torque {torque}")
        return CountsPerUnit(force, torque)
    if op == Opcode.READ_UNIT_CODES:
        if d[0] not in FORCE_UNITS.keys():
            raise _bad(frame, f"unknown force unit code {d[0]}; valid: {valid_codes(FORCE_UNITS)}")
        if d[1] not in TORQUE_UNITS.keys():
            raise _bad(frame, f"unknown torque unit code {d[1]}; valid: {valid_codes(TORQUE_UNITS)}")
        return UnitCodes(ForceUnit(d[0]), TorqueUnit(d[1]))
    if op == Opcode.READ_DIAGNOSTIC_ADC:
        return DiagnosticReading(struct.unpack(">H", d)[0])
    if op == Opcode.SET_BASE_ID:
        return BaseIdEcho(d[0])
    if op == Opcode.SET_BAUD_RATE:
        return BaudRateEcho(d[0])
    major, minor, build = struct.unpack(">BBH", d)
    return FirmwareVersion(major, minor, build)
