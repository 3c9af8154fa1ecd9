"""Protocol codec: hand-written byte vectors from the protocol table, and encode/decode round trips."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.can_ft import protocol as p
from drivers.can_ft.calibration import Calibration, default_calibration
from drivers.can_ft.units import FORCE_UNITS, TORQUE_UNITS, ForceUnit, TorqueUnit
from lag_hw.errors import DeviceError, InvalidCommandError

BASE = 0x20

# --- arbitration ids -------------------------------------------------------------------------------


def test_arbitration_id_is_base_id_shifted_by_four_or_opcode():
    assert p.arbitration_id(0x20, 0x0) == 0x200
    assert p.arbitration_id(0x20, 0xF) == 0x20F
    assert p.arbitration_id(0x7F, 0x1) == 0x7F1
    assert p.arbitration_id(0x00, 0x5) == 0x005
    assert p.Frame(0x7F1).base_id == 0x7F and p.Frame(0x7F1).opcode == 0x1


@pytest.mark.parametrize("bad", [-1, 0x80, 255, 1.5])
def test_base_id_must_fit_seven_bits(bad):
    with pytest.raises(InvalidCommandError, match="0..127"):
        p.arbitration_id(bad, 0)


def test_frame_refuses_extended_ids_and_long_payloads():
    with pytest.raises(ValueError):
        p.Frame(0x800)
    with pytest.raises(ValueError):
        p.Frame(0x200, bytes(9))


# --- requests: known bytes --------------------------------------------------------------------------

REQUEST_VECTORS = [
    (p.ReadStrainGauges(), 0x200, b""),
    (p.ReadMatrixRow(5), 0x202, b"\x05"),
    (p.ReadSerialNumber(), 0x205, b""),
    (p.SetActiveCalibration(15), 0x206, b"\x0f"),
    (p.ReadCountsPerUnit(), 0x207, b""),
    (p.ReadUnitCodes(), 0x208, b""),
    (p.ReadDiagnosticADC(p.DiagnosticChannel.THERMISTOR), 0x209, b"\x02"),
    (p.Reset(), 0x20C, b""),
    (p.SetBaseId(0x11), 0x20D, b"\x11"),
    (p.SetBaudRate(p.BaudDivisor.KBIT_250), 0x20E, b"\x07"),
    (p.ReadFirmwareVersion(), 0x20F, b""),
]


@pytest.mark.parametrize("request_, arb, data", REQUEST_VECTORS, ids=lambda x: type(x).__name__)
def test_request_encodes_to_known_bytes_and_back(request_, arb, data):
    frame = p.encode_request(BASE, request_)
    assert frame == p.Frame(arb, data)
    assert p.decode_request(BASE, frame) == request_


@pytest.mark.parametrize("make", [lambda: p.ReadMatrixRow(6), lambda: p.SetActiveCalibration(16),
                                  lambda: p.ReadDiagnosticADC(1), lambda: p.SetBaseId(0x80),
                                  lambda: p.SetBaudRate(2)])
def test_request_arguments_are_validated_with_valid_choices(make):
    with pytest.raises(InvalidCommandError):
        make()


def test_diagnostic_channel_error_lists_valid_channels():
    with pytest.raises(InvalidCommandError, match="THERMISTOR"):
        p.ReadDiagnosticADC(1)


def test_decode_request_rejects_wrong_dlc_unknown_opcode_and_other_base():
    with pytest.raises(p.ProtocolError) as info:
        p.decode_request(BASE, p.Frame(0x200, b"\x00"))
    assert info.value.kind is p.ProtocolErrorKind.WRONG_DLC
    with pytest.raises(p.ProtocolError) as info:
        p.decode_request(BASE, p.Frame(0x20A))
    assert info.value.kind is p.ProtocolErrorKind.UNKNOWN_OPCODE
    with pytest.raises(p.ProtocolError) as info:
        p.decode_request(BASE, p.Frame(0x210))
    assert info.value.kind is p.ProtocolErrorKind.WRONG_BASE_ID
    with pytest.raises(p.ProtocolError) as info:
        p.decode_request(BASE, p.Frame(0x202, b"\x09"))  # row 9
    assert info.value.kind is p.ProtocolErrorKind.BAD_VALUE


# --- responses: known bytes -------------------------------------------------------------------------


def test_strain_gauge_frames_known_bytes():
    # status 0x8001 (any_error + watchdog_reset), sg0..sg5 = 1, -2, 3, -4, 0x7fff, -0x8000
    reading = p.StrainGaugeReading(0x8001, (1, -2, 3, -4, 0x7FFF, -0x8000))
    a, b = p.encode_strain_gauges(BASE, reading)
    assert a == p.Frame(0x200, bytes.fromhex("8001 0001 0003 7fff"))  # status, sg0, sg2, sg4
    assert b == p.Frame(0x201, bytes.fromhex("fffe fffc 8000"))  # sg1, sg3, sg5
    da, db = p.decode_response(BASE, a), p.decode_response(BASE, b)
    assert da == p.StrainGaugesA(0x8001, (1, 3, 0x7FFF))
    assert db == p.StrainGaugesB((-2, -4, -0x8000))
    combined = p.combine_strain_gauges(da, db)
    assert combined == reading
    assert combined.flags == ("watchdog_reset", "any_error")


def test_matrix_row_frames_known_bytes():
    row = [1.0, -2.0, 0.5, 0.0, 1024.0, -0.25]
    frames = p.encode_matrix_row(BASE, row)
    assert frames[0] == p.Frame(0x202, bytes.fromhex("3f800000 c0000000"))
    assert frames[1] == p.Frame(0x203, bytes.fromhex("3f000000 00000000"))
    assert frames[2] == p.Frame(0x204, bytes.fromhex("44800000 be800000"))
    parts = [p.decode_response(BASE, f) for f in frames]
    assert [x.part for x in parts] == [0, 1, 2]
    assert p.combine_matrix_row(parts) == tuple(row)


RESPONSE_VECTORS = [
    (p.SerialNumber("FT123456"), 0x205, b"FT123456"),
    (p.SerialNumber("FT12"), 0x205, b"FT12\0\0\0\0"),
    (p.ActiveCalibration(3), 0x206, b"\x03"),
    (p.CountsPerUnit(1_000_000, 0x01020304), 0x207, bytes.fromhex("000f4240 01020304")),
    (p.UnitCodes(ForceUnit.N, TorqueUnit.N_M), 0x208, b"\x02\x03"),
    (p.UnitCodes(ForceUnit.LBF, TorqueUnit.LBF_IN), 0x208, b"\x01\x01"),
    (p.DiagnosticReading(0xABCD), 0x209, b"\xab\xcd"),
    (p.BaseIdEcho(0x11), 0x20D, b"\x11"),
    (p.BaudRateEcho(1), 0x20E, b"\x01"),
    (p.FirmwareVersion(2, 10, 0x0102), 0x20F, b"\x02\x0a\x01\x02"),
]


@pytest.mark.parametrize("response, arb, data", RESPONSE_VECTORS, ids=lambda x: type(x).__name__)
def test_response_encodes_to_known_bytes_and_back(response, arb, data):
    frame = p.encode_response(BASE, response)
    assert frame == p.Frame(arb, data)
    assert p.decode_response(BASE, frame) == response


@pytest.mark.parametrize("opcode, dlc", sorted(p.RESPONSE_DLC.items()))
def test_every_response_with_a_wrong_dlc_is_a_protocol_error(opcode, dlc):
    for n in (0, dlc - 1, dlc + 1):
        if n < 0 or n > 8 or n == dlc:
            continue
        with pytest.raises(p.ProtocolError, match=f"DLC {dlc}, got {n}") as info:
            p.decode_response(BASE, p.Frame(p.arbitration_id(BASE, opcode), bytes(n)))
        assert info.value.kind is p.ProtocolErrorKind.WRONG_DLC
        assert isinstance(info.value, DeviceError)


@pytest.mark.parametrize("opcode", [0xA, 0xB, 0xC])
def test_opcodes_without_a_response_are_unknown(opcode):
    with pytest.raises(p.ProtocolError, match="unknown response opcode") as info:
        p.decode_response(BASE, p.Frame(p.arbitration_id(BASE, opcode), bytes(8)))
    assert info.value.kind is p.ProtocolErrorKind.UNKNOWN_OPCODE


def test_response_from_another_base_id_is_refused():
    with pytest.raises(p.ProtocolError, match="base id 0x21, expected 0x20") as info:
        p.decode_response(BASE, p.Frame(0x211, bytes(6)))
    assert info.value.kind is p.ProtocolErrorKind.WRONG_BASE_ID


@pytest.mark.parametrize("frame", [
    p.Frame(0x202, struct.pack(">ff", math.nan, 1.0)),  # NaN matrix element
    p.Frame(0x204, struct.pack(">ff", 1.0, math.inf)),
    p.Frame(0x205, b"FT\xff\x00\x00\x00\x00\x00"),  # non-ASCII serial
    p.Frame(0x207, bytes.fromhex("00000000 00000001")),  # zero counts per force
    p.Frame(0x208, b"\x07\x03"),  # unknown force unit
    p.Frame(0x208, b"\x02\x00"),  # unknown torque unit
])
def test_invalid_values_are_protocol_errors(frame):
    with pytest.raises(p.ProtocolError) as info:
        p.decode_response(BASE, frame)
    assert info.value.kind is p.ProtocolErrorKind.BAD_VALUE


# --- status word ------------------------------------------------------------------------------------

STATUS_BITS = {0: "watchdog_reset", 1: "dac_adc_high", 2: "dac_adc_low", 3: "analog_ground", 4: "supply_high",
               5: "supply_low", 6: "bad_active_calibration", 7: "eeprom_failure", 8: "invalid_configuration",
               11: "temperature_high", 12: "temperature_low", 14: "can_bus_error", 15: "any_error"}


@pytest.mark.parametrize("bit, name", sorted(STATUS_BITS.items()))
def test_each_status_bit_has_its_name(bit, name):
    assert p.decode_status(1 << bit) == (name,)
    assert p.encode_status((name,)) == 1 << bit


def test_status_zero_has_no_flags_and_reserved_bits_are_named():
    assert p.decode_status(0) == ()
    assert p.decode_status(1 << 9 | 1 << 15) == ("reserved_bit_9", "any_error")


@given(st.integers(0, 0xFFFF))
def test_status_word_round_trip(word):
    assert p.encode_status(p.decode_status(word)) == word


def test_unknown_status_flag_lists_valid_flags():
    with pytest.raises(InvalidCommandError, match="supply_high"):
        p.encode_status(("on_fire",))


# --- round trips (hypothesis) -----------------------------------------------------------------------

base_ids = st.integers(0, p.MAX_BASE_ID)
int16 = st.integers(-0x8000, 0x7FFF)
float32 = st.floats(width=32, allow_nan=False, allow_infinity=False)

requests = st.one_of(
    st.just(p.ReadStrainGauges()), st.builds(p.ReadMatrixRow, st.integers(0, 5)), st.just(p.ReadSerialNumber()),
    st.builds(p.SetActiveCalibration, st.integers(0, 15)), st.just(p.ReadCountsPerUnit()),
    st.just(p.ReadUnitCodes()), st.builds(p.ReadDiagnosticADC, st.sampled_from(list(p.DiagnosticChannel))),
    st.just(p.Reset()), st.builds(p.SetBaseId, base_ids), st.builds(p.SetBaudRate, st.sampled_from(list(p.BaudDivisor))),
    st.just(p.ReadFirmwareVersion()),
)

serial_text = st.text(st.characters(min_codepoint=0x21, max_codepoint=0x7E), min_size=1, max_size=8)
responses = st.one_of(
    st.builds(p.StrainGaugesA, st.integers(0, 0xFFFF), st.tuples(int16, int16, int16)),
    st.builds(p.StrainGaugesB, st.tuples(int16, int16, int16)),
    st.builds(p.MatrixRowPart, st.integers(0, 2), st.tuples(float32, float32)),
    st.builds(p.SerialNumber, serial_text),
    st.builds(p.ActiveCalibration, st.integers(0, 255)),
    st.builds(p.CountsPerUnit, st.integers(1, 0xFFFFFFFF), st.integers(1, 0xFFFFFFFF)),
    st.builds(p.UnitCodes, st.sampled_from(list(ForceUnit)), st.sampled_from(list(TorqueUnit))),
    st.builds(p.DiagnosticReading, st.integers(0, 0xFFFF)),
    st.builds(p.BaseIdEcho, st.integers(0, 255)),
    st.builds(p.BaudRateEcho, st.integers(0, 255)),
    st.builds(p.FirmwareVersion, st.integers(0, 255), st.integers(0, 255), st.integers(0, 0xFFFF)),
)


@given(base_ids, requests)
def test_every_request_round_trips(base_id, request_):
    frame = p.encode_request(base_id, request_)
    assert frame.base_id == base_id and frame.opcode == request_.opcode
    assert p.decode_request(base_id, frame) == request_


@given(base_ids, responses)
def test_every_response_round_trips(base_id, response):
    frame = p.encode_response(base_id, response)
    assert frame.base_id == base_id and len(frame.data) == p.RESPONSE_DLC[p.Opcode(frame.opcode)]
    assert p.decode_response(base_id, frame) == response


@given(base_ids, st.integers(0, 0xFFFF), st.tuples(*[int16] * 6))
def test_strain_gauge_reading_round_trips_through_two_frames(base_id, status, gauges):
    reading = p.StrainGaugeReading(status, gauges)
    a, b = p.encode_strain_gauges(base_id, reading)
    assert (a.opcode, b.opcode) == (0x0, 0x1)
    assert p.combine_strain_gauges(p.decode_response(base_id, a), p.decode_response(base_id, b)) == reading


@given(base_ids, st.lists(float32, min_size=6, max_size=6))
def test_matrix_row_round_trips_through_three_frames(base_id, row):
    parts = [p.decode_response(base_id, f) for f in p.encode_matrix_row(base_id, row)]
    assert p.combine_matrix_row(parts) == tuple(row)


@given(base_ids, st.binary(max_size=8), st.integers(0, 0xF))
def test_decoding_arbitrary_bytes_gives_a_response_or_a_protocol_error(base_id, data, opcode):
    try:
        p.decode_response(base_id, p.Frame(p.arbitration_id(base_id, opcode), data))
    except p.ProtocolError as exc:
        assert exc.kind in set(p.ProtocolErrorKind)


# --- units and calibration maths ----------------------------------------------------------------------


def test_unit_tables_cover_every_code_with_si_factors():
    assert set(FORCE_UNITS) == set(ForceUnit) and set(TORQUE_UNITS) == set(TorqueUnit)
    assert FORCE_UNITS[ForceUnit.N].factor == 1.0 and TORQUE_UNITS[TorqueUnit.N_M].factor == 1.0
    assert FORCE_UNITS[ForceUnit.LBF].factor == pytest.approx(4.4482216152605)
    assert FORCE_UNITS[ForceUnit.KGF].factor == pytest.approx(9.80665)
    assert TORQUE_UNITS[TorqueUnit.LBF_IN].factor == pytest.approx(0.112984829)
    assert TORQUE_UNITS[TorqueUnit.LBF_FT].factor == pytest.approx(1.355817948)
    assert TORQUE_UNITS[TorqueUnit.N_MM].factor == 1e-3


@pytest.mark.parametrize("units", [(ForceUnit.N, TorqueUnit.N_M), (ForceUnit.LBF, TorqueUnit.LBF_IN),
                                   (ForceUnit.KGF, TorqueUnit.KGF_CM), (ForceUnit.GF, TorqueUnit.N_MM)])
def test_default_calibration_is_non_trivial_and_resolves_better_than_1e_3(units):
    cal = default_calibration(*units)
    off_diagonal = cal.gain - np.diag(np.diag(cal.gain))
    assert np.abs(off_diagonal).max() > 0.05 * np.abs(np.diag(cal.gain)).min()
    assert np.all(cal.resolution() < 1e-3)
    assert np.all(cal.full_scale()[:3] > 20) and np.all(cal.full_scale()[3:] > 5)


def test_calibration_gauges_and_wrench_are_inverse():
    cal = default_calibration(ForceUnit.LBF, TorqueUnit.LBF_FT)
    w = np.array([3.0, -7.5, 12.0, 0.4, -1.2, 2.5])
    np.testing.assert_allclose(cal.wrench(cal.gauges(w)), w, atol=1e-9)
    bias = np.arange(6.0)
    np.testing.assert_allclose(cal.wrench(cal.gauges(w) + bias, bias), w, atol=1e-9)


def test_calibration_keeps_float32_matrix_and_refuses_bad_shapes():
    cal = default_calibration()
    assert np.array_equal(cal.matrix, cal.matrix.astype(np.float32))
    with pytest.raises(ValueError):
        Calibration(np.eye(5), cal.counts, cal.units)
    with pytest.raises(ValueError):
        Calibration(np.full((6, 6), np.nan), cal.counts, cal.units)
