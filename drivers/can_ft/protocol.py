"""ATI Net CAN OEM protocol codec: pure functions from typed messages to CAN frames and back (no I/O).

One import for the whole codec; the parts live in :mod:`~drivers.can_ft.frames` (ids, opcodes,
status word, errors), :mod:`~drivers.can_ft.requests` and :mod:`~drivers.can_ft.responses`.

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

from drivers.can_ft.frames import (
    MAX_ARBITRATION_ID,
    MAX_BASE_ID,
    N_CALIBRATIONS,
    N_GAUGES,
    OPCODE_BITS,
    BAUD_RATES,
    STATUS_FLAGS,
    BaudDivisor,
    DiagnosticChannel,
    Frame,
    Opcode,
    ProtocolError,
    ProtocolErrorKind,
    arbitration_id,
    check_base_id,
    decode_status,
    encode_status,
)
from drivers.can_ft.requests import (
    ReadCountsPerUnit,
    ReadDiagnosticADC,
    ReadFirmwareVersion,
    ReadMatrixRow,
    ReadSerialNumber,
    ReadStrainGauges,
    ReadUnitCodes,
    Request,
    Reset,
    SetActiveCalibration,
    SetBaseId,
    SetBaudRate,
    decode_request,
    encode_request,
)
from drivers.can_ft.responses import (
    RESPONSE_DLC,
    ActiveCalibration,
    BaseIdEcho,
    BaudRateEcho,
    CountsPerUnit,
    DiagnosticReading,
    FirmwareVersion,
    MatrixRowPart,
    Response,
    SerialNumber,
    StrainGaugeReading,
    StrainGaugesA,
    StrainGaugesB,
    UnitCodes,
    combine_matrix_row,
    combine_strain_gauges,
    decode_response,
    encode_matrix_row,
    encode_response,
    encode_strain_gauges,
    split_matrix_row,
)

__all__ = [
    "ActiveCalibration",
    "BAUD_RATES",
    "BaseIdEcho",
    "BaudDivisor",
    "BaudRateEcho",
    "CountsPerUnit",
    "DiagnosticChannel",
    "DiagnosticReading",
    "FirmwareVersion",
    "Frame",
    "MAX_ARBITRATION_ID",
    "MAX_BASE_ID",
    "MatrixRowPart",
    "N_CALIBRATIONS",
    "N_GAUGES",
    "OPCODE_BITS",
    "Opcode",
    "ProtocolError",
    "ProtocolErrorKind",
    "RESPONSE_DLC",
    "ReadCountsPerUnit",
    "ReadDiagnosticADC",
    "ReadFirmwareVersion",
    "ReadMatrixRow",
    "ReadSerialNumber",
    "ReadStrainGauges",
    "ReadUnitCodes",
    "Request",
    "Reset",
    "Response",
    "STATUS_FLAGS",
    "SerialNumber",
    "SetActiveCalibration",
    "SetBaseId",
    "SetBaudRate",
    "StrainGaugeReading",
    "StrainGaugesA",
    "StrainGaugesB",
    "UnitCodes",
    "arbitration_id",
    "check_base_id",
    "combine_matrix_row",
    "combine_strain_gauges",
    "decode_request",
    "decode_response",
    "decode_status",
    "encode_matrix_row",
    "encode_request",
    "encode_response",
    "encode_status",
    "encode_strain_gauges",
    "split_matrix_row",
]
