"""ATI Net CAN OEM requests: typed messages and their frames (both directions, for driver and device)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Union

from drivers.can_ft.frames import (
    N_CALIBRATIONS,
    N_GAUGES,
    BaudDivisor,
    DiagnosticChannel,
    Frame,
    Opcode,
    ProtocolError,
    ProtocolErrorKind,
    arbitration_id,
    check_base_id,
    check_dlc,
    check_frame_base,
    checked_enum,
)
from lag_hw.errors import InvalidCommandError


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
        object.__setattr__(self, "channel", checked_enum(DiagnosticChannel, self.channel, "diagnostic ADC channel"))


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
        object.__setattr__(self, "divisor", checked_enum(BaudDivisor, self.divisor, "baud divisor"))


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


def encode_request(base_id: int, request: Request) -> Frame:
    """The frame that sends ``request`` to the sensor at ``base_id``."""
    arb = arbitration_id(base_id, request.opcode)
    if request.opcode in _ONE_BYTE_REQUESTS:
        _, field = _ONE_BYTE_REQUESTS[request.opcode]
        return Frame(arb, bytes([int(getattr(request, field))]))
    return Frame(arb, b"")


def decode_request(base_id: int, frame: Frame) -> Request:
    """The request carried by ``frame`` (device side). Raises ProtocolError."""
    check_frame_base(base_id, frame)
    op = frame.opcode
    if op in _NO_ARG_REQUESTS:
        check_dlc(frame, 0, f"request 0x{op:x}")
        return _NO_ARG_REQUESTS[op]()
    if op in _ONE_BYTE_REQUESTS:
        cls, _ = _ONE_BYTE_REQUESTS[op]
        check_dlc(frame, 1, f"request 0x{op:x}")
        try:
            return cls(frame.data[0])
        except InvalidCommandError as exc:
            raise ProtocolError(f"request 0x{op:x}: {exc}", kind=ProtocolErrorKind.BAD_VALUE, frame=frame) from None
    raise ProtocolError(f"unknown request opcode 0x{op:x} (id 0x{frame.arbitration_id:03x})",
                        kind=ProtocolErrorKind.UNKNOWN_OPCODE, frame=frame)
