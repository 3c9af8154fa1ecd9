"""ATI Net CAN OEM protocol codec: pure functions from typed messages to CAN frames and back (no I/O).

Frames use standard 11-bit identifiers ``(base_id << 4) | opcode`` with a 7-bit
``base_id``; requests and responses share the scheme. Multi-byte fields are
big-endian. Requests carry no payload except the one-byte argument of 0x2 (row),
0x6 (calibration), 0x9 (ADC channel), 0xD (new base id) and 0xE (baud divisor).

Responses (payload length = DLC):

====  =========================================  ===
op    payload                                    DLC
====  =========================================  ===
0x0   status u16, sg0, sg2, sg4 int16            8
0x1   sg1, sg3, sg5 int16                        6
0x2   row[0], row[1] float32 (answer to 0x2)     8
0x3   row[2], row[3] float32                     8
0x4   row[4], row[5] float32                     8
0x5   serial number, 8 ASCII                     8
0x6   active calibration echo u8                 1
0x7   counts per force u32, per torque u32       8
0x8   force unit u8, torque unit u8              2
0x9   diagnostic ADC reading u16                 2
0xD   new base id echo u8                        1
0xE   baud divisor echo u8                       1
0xF   major u8, minor u8, build u16              4
====  =========================================  ===

0xC (reset) has no response. Decoding errors raise :class:`ProtocolError`, whose
``kind`` says what was wrong so a driver can count discarded frames by reason.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import ClassVar, Union

from drivers.can_ft.units import FORCE_UNITS, TORQUE_UNITS, ForceUnit, TorqueUnit, valid_codes
from lag_hw.errors import DeviceError, InvalidCommandError

MAX_BASE_ID = 0x7F
OPCODE_BITS = 4
N_GAUGES = 6
N_CALIBRATIONS = 16
MAX_ARBITRATION_ID = 0x7FF


class Opcode(IntEnum):
    READ_STRAIN_GAUGES = 0x0  # request; also response frame A
    STRAIN_GAUGES_B = 0x1  # response frame B only
    READ_MATRIX_ROW = 0x2  # request; also response part A
    MATRIX_ROW_B = 0x3  # response part B only
    MATRIX_ROW_C = 0x4  # response part C only
    READ_SERIAL_NUMBER = 0x5
    SET_ACTIVE_CALIBRATION = 0x6
    READ_COUNTS_PER_UNIT = 0x7
    READ_UNIT_CODES = 0x8
    READ_DIAGNOSTIC_ADC = 0x9
    RESET = 0xC
    SET_BASE_ID = 0xD
    SET_BAUD_RATE = 0xE
    READ_FIRMWARE_VERSION = 0xF


class DiagnosticChannel(IntEnum):
    """ADC channels readable with 0x9."""

    MID_VSG = 0
    THERMISTOR = 2
    POWER = 3
    DAC = 4
    GROUND = 5


class BaudDivisor(IntEnum):
    """Argument of 0xE (set baud rate)."""

    MBIT_2 = 0
    MBIT_1 = 1
    KBIT_500 = 3
    KBIT_250 = 7


BAUD_RATES: dict[BaudDivisor, int] = {
    BaudDivisor.MBIT_2: 2_000_000, BaudDivisor.MBIT_1: 1_000_000,
    BaudDivisor.KBIT_500: 500_000, BaudDivisor.KBIT_250: 250_000,
}

#: status word bit -> flag name
STATUS_FLAGS: dict[int, str] = {
    0: "watchdog_reset", 1: "dac_adc_high", 2: "dac_adc_low", 3: "analog_ground", 4: "supply_high",
    5: "supply_low", 6: "bad_active_calibration", 7: "eeprom_failure", 8: "invalid_configuration",
    11: "temperature_high", 12: "temperature_low", 14: "can_bus_error", 15: "any_error",
}
_FLAG_BITS = {name: bit for bit, name in STATUS_FLAGS.items()}


def decode_status(status: int) -> tuple[str, ...]:
    """Names of the bits set in a status word, lowest bit first (undocumented bits as ``reserved_bit_N``)."""
    if not 0 <= status <= 0xFFFF:
        raise ValueError(f"status word must be a u16, got {status}")
    return tuple(STATUS_FLAGS.get(b, f"reserved_bit_{b}") for b in range(16) if status >> b & 1)


def encode_status(flags: tuple[str, ...] | list[str]) -> int:
    """Status word with the named flags set (inverse of :func:`decode_status`)."""
    word = 0
    for name in flags:
        if name.startswith("reserved_bit_"):
            word |= 1 << int(name.removeprefix("reserved_bit_"))
        elif name in _FLAG_BITS:
            word |= 1 << _FLAG_BITS[name]
        else:
            raise InvalidCommandError(f"unknown status flag {name!r}; valid flags: {', '.join(STATUS_FLAGS.values())}")
    return word


class ProtocolErrorKind(str, Enum):
    WRONG_DLC = "wrong_dlc"
    UNKNOWN_OPCODE = "unknown_opcode"
    WRONG_BASE_ID = "wrong_base_id"
    BAD_VALUE = "bad_value"


class ProtocolError(DeviceError):
    """A frame that does not follow the protocol. ``kind`` says why; ``frame`` is the offending frame."""

    def __init__(self, message: str, *, kind: ProtocolErrorKind, frame: "Frame | None" = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.frame = frame


def check_base_id(base_id: int) -> int:
    if not (isinstance(base_id, int) and 0 <= base_id <= MAX_BASE_ID):
        raise InvalidCommandError(f"base id must be an integer in 0..{MAX_BASE_ID} (7 bits), got {base_id!r}")
    return base_id


def arbitration_id(base_id: int, opcode: int) -> int:
    """The 11-bit identifier ``(base_id << 4) | opcode``."""
    check_base_id(base_id)
    if not 0 <= opcode <= 0xF:
        raise InvalidCommandError(f"opcode must be in 0x0..0xF, got {opcode!r}")
    return (base_id << OPCODE_BITS) | opcode


@dataclass(frozen=True)
class Frame:
    """A classic CAN data frame with a standard 11-bit id: ``data`` is the payload (len = DLC, <= 8)."""

    arbitration_id: int
    data: bytes = b""

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", bytes(self.data))
        if not 0 <= self.arbitration_id <= MAX_ARBITRATION_ID:
            raise ValueError(f"standard CAN id must be in 0..0x7FF, got 0x{self.arbitration_id:x}")
        if len(self.data) > 8:
            raise ValueError(f"classic CAN payload is at most 8 bytes, got {len(self.data)}")

    @property
    def base_id(self) -> int:
        return self.arbitration_id >> OPCODE_BITS

    @property
    def opcode(self) -> int:
        return self.arbitration_id & 0xF


# --- requests -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReadStrainGauges:
    opcode: ClassVar[Opcode] = Opcode.READ_STRAIN_GAUGES


@dataclass(frozen=True)
class ReadMatrixRow:
    """Row 0..5 = Fx, Fy, Fz, Tx, Ty, Tz of the active calibration matrix."""

    row: int
    opcode: ClassVar[Opcode] = Opcode.READ_MATRIX_ROW

    def __post_init__(self) -> None:
        if not 0 <= self.row < N_GAUGES:
            raise InvalidCommandError(f"calibration matrix row must be in 0..5 (Fx..Tz), got {self.row}")


@dataclass(frozen=True)
class ReadSerialNumber:
    opcode: ClassVar[Opcode] = Opcode.READ_SERIAL_NUMBER


@dataclass(frozen=True)
class SetActiveCalibration:
    index: int
    opcode: ClassVar[Opcode] = Opcode.SET_ACTIVE_CALIBRATION

    def __post_init__(self) -> None:
        if not 0 <= self.index < N_CALIBRATIONS:
            raise InvalidCommandError(f"calibration index must be in 0..15, got {self.index}")


@dataclass(frozen=True)
class ReadCountsPerUnit:
    opcode: ClassVar[Opcode] = Opcode.READ_COUNTS_PER_UNIT


@dataclass(frozen=True)
class ReadUnitCodes:
    opcode: ClassVar[Opcode] = Opcode.READ_UNIT_CODES


@dataclass(frozen=True)
class ReadDiagnosticADC:
    channel: DiagnosticChannel
    opcode: ClassVar[Opcode] = Opcode.READ_DIAGNOSTIC_ADC

    def __post_init__(self) -> None:
        object.__setattr__(self, "channel", _enum(DiagnosticChannel, self.channel, "diagnostic ADC channel"))


@dataclass(frozen=True)
class Reset:
    opcode: ClassVar[Opcode] = Opcode.RESET


@dataclass(frozen=True)
class SetBaseId:
    new_base_id: int
    opcode: ClassVar[Opcode] = Opcode.SET_BASE_ID

    def __post_init__(self) -> None:
        check_base_id(self.new_base_id)


@dataclass(frozen=True)
class SetBaudRate:
    divisor: BaudDivisor
    opcode: ClassVar[Opcode] = Opcode.SET_BAUD_RATE

    def __post_init__(self) -> None:
        object.__setattr__(self, "divisor", _enum(BaudDivisor, self.divisor, "baud divisor"))


@dataclass(frozen=True)
class ReadFirmwareVersion:
    opcode: ClassVar[Opcode] = Opcode.READ_FIRMWARE_VERSION


Request = Union[ReadStrainGauges, ReadMatrixRow, ReadSerialNumber, SetActiveCalibration, ReadCountsPerUnit,
                ReadUnitCodes, ReadDiagnosticADC, Reset, SetBaseId, SetBaudRate, ReadFirmwareVersion]

_NO_ARG_REQUESTS = {cls.opcode: cls for cls in (ReadStrainGauges, ReadSerialNumber, ReadCountsPerUnit,
                                                  ReadUnitCodes, Reset, ReadFirmwareVersion)}
_ONE_BYTE_REQUESTS = {ReadMatrixRow.opcode: (ReadMatrixRow, "row"),
                      SetActiveCalibration.opcode: (SetActiveCalibration, "index"),
                      ReadDiagnosticADC.opcode: (ReadDiagnosticADC, "channel"),
                      SetBaseId.opcode: (SetBaseId, "new_base_id"),
                      SetBaudRate.opcode: (SetBaudRate, "divisor")}


def _enum(cls, value, what: str):
    try:
        return cls(value)
    except ValueError:
        raise InvalidCommandError(f"unknown {what} {value!r}; valid: "
                                  + ", ".join(f"{int(m)} ({m.name})" for m in cls)) from None


def encode_request(base_id: int, request: Request) -> Frame:
    """The frame that sends ``request`` to the sensor at ``base_id``."""
    arb = arbitration_id(base_id, request.opcode)
    if request.opcode in _ONE_BYTE_REQUESTS:
        _, field = _ONE_BYTE_REQUESTS[request.opcode]
        return Frame(arb, bytes([int(getattr(request, field))]))
    return Frame(arb, b"")


def decode_request(base_id: int, frame: Frame) -> Request:
    """The request carried by ``frame`` (device side). Raises ProtocolError."""
    _check_frame_base(base_id, frame)
    op = frame.opcode
    if op in _NO_ARG_REQUESTS:
        _check_dlc(frame, 0, f"request 0x{op:x}")
        return _NO_ARG_REQUESTS[op]()
    if op in _ONE_BYTE_REQUESTS:
        cls, _ = _ONE_BYTE_REQUESTS[op]
        _check_dlc(frame, 1, f"request 0x{op:x}")
        try:
            return cls(frame.data[0])
        except InvalidCommandError as exc:
            raise ProtocolError(f"request 0x{op:x}: {exc}", kind=ProtocolErrorKind.BAD_VALUE, frame=frame) from None
    raise ProtocolError(f"unknown request opcode 0x{op:x} (id 0x{frame.arbitration_id:03x})",
                        kind=ProtocolErrorKind.UNKNOWN_OPCODE, frame=frame)


# --- responses ------------------------------------------------------------------------------------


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


def _check_frame_base(base_id: int, frame: Frame) -> None:
    if frame.base_id != base_id:
        raise ProtocolError(f"frame id 0x{frame.arbitration_id:03x} is from base id 0x{frame.base_id:02x}, "
                            f"expected 0x{base_id:02x}", kind=ProtocolErrorKind.WRONG_BASE_ID, frame=frame)


def _check_dlc(frame: Frame, want: int, what: str) -> None:
    if len(frame.data) != want:
        raise ProtocolError(f"{what} (id 0x{frame.arbitration_id:03x}) must have DLC {want}, got {len(frame.data)}",
                            kind=ProtocolErrorKind.WRONG_DLC, frame=frame)


def _bad(frame: Frame, message: str) -> ProtocolError:
    return ProtocolError(f"id 0x{frame.arbitration_id:03x}: {message}", kind=ProtocolErrorKind.BAD_VALUE, frame=frame)


def decode_response(base_id: int, frame: Frame) -> Response:
    """The response carried by ``frame`` from the sensor at ``base_id``. Raises ProtocolError."""
    _check_frame_base(base_id, frame)
    try:
        op = Opcode(frame.opcode)
        want = RESPONSE_DLC[op]
    except (ValueError, KeyError):
        raise ProtocolError(f"unknown response opcode 0x{frame.opcode:x} (id 0x{frame.arbitration_id:03x}); "
                            f"responses use 0x0-0x9, 0xD, 0xE, 0xF", kind=ProtocolErrorKind.UNKNOWN_OPCODE,
                            frame=frame) from None
    _check_dlc(frame, want, f"response 0x{op:x} ({op.name.lower()})")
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
