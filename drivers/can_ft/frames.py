"""ATI Net CAN OEM framing: identifiers, opcodes, argument enums, status word, protocol errors.

Frames use standard 11-bit identifiers ``(base_id << 4) | opcode`` with a 7-bit
``base_id``; requests and responses share the scheme. See :mod:`drivers.can_ft.protocol`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, IntEnum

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


def check_frame_base(base_id: int, frame: Frame) -> None:
    if frame.base_id != base_id:
        raise ProtocolError(f"frame id 0x{frame.arbitration_id:03x} is from base id 0x{frame.base_id:02x}, "
                            f"expected 0x{base_id:02x}", kind=ProtocolErrorKind.WRONG_BASE_ID, frame=frame)


def check_dlc(frame: Frame, want: int, what: str) -> None:
    if len(frame.data) != want:
        raise ProtocolError(f"{what} (id 0x{frame.arbitration_id:03x}) must have DLC {want}, got {len(frame.data)}",
                            kind=ProtocolErrorKind.WRONG_DLC, frame=frame)


def checked_enum(cls, value, what: str):
    try:
        return cls(value)
    except ValueError:
        raise InvalidCommandError(f"unknown {what} {value!r}; valid: "
                                  + ", ".join(f"{int(m)} ({m.name})" for m in cls)) from None
