"""DBC codec: CRC, round trips of every message, strictness, error-frame interpretation."""

from __future__ import annotations

import math

import can
import cantools
import pytest

from bike_can_bridge.protocol import (
    CAN_ERR_BUSOFF,
    CAN_ERR_CNT,
    CAN_ERR_CRTL,
    CAN_ERR_CRTL_ACTIVE,
    CAN_ERR_CRTL_RX_PASSIVE,
    CAN_ERR_CRTL_TX_WARNING,
    CAN_ERR_RESTARTED,
    Codec,
    RxValidator,
    crc8_j1850,
    error_frame,
    frame_checksum,
    interpret_error_frame,
    load_dbc,
)


@pytest.fixture(scope="module")
def codec():
    return Codec()


def test_crc8_j1850_check_value():
    assert crc8_j1850(b"123456789") == 0x4B
    assert crc8_j1850(b"") == 0x00  # init 0xFF ^ xorout 0xFF


def test_dbc_ids_lengths_cycle_times(codec):
    expect = {"ESTOP": (0x010, 2, 100), "STEER_CMD": (0x100, 4, 10),
              "DRIVE_CMD": (0x101, 4, 20), "STEER_ENC": (0x180, 6, 10),
              "WHEEL_SPEED": (0x181, 6, 10), "IMU_GYRO": (0x190, 8, 10),
              "IMU_ACCEL": (0x191, 8, 10), "GNSS_LAT": (0x1A0, 8, 100),
              "GNSS_LON": (0x1A1, 8, 100), "GNSS_ACC": (0x1A2, 8, 100),
              "DRIVER_STATUS": (0x300, 4, 20), "BRIDGE_HEARTBEAT": (0x310, 4, 20),
              # simulation only (lockstep): the lowest priority, never on the bike
              "SIM_STEP": (0x7F0, 8, None), "SIM_TICK": (0x7F1, 8, None)}
    got = {m.name: (m.frame_id, m.length, m.cycle_time) for m in codec.db.messages}
    assert got == expect


def _values(m, which: str) -> dict:
    out = {}
    for s in m.signals:
        if s.name in ("Counter", "Checksum"):
            continue
        if s.choices:
            names = [str(v) for v in s.choices.values()]
            out[s.name] = names[0] if which == "lo" else names[-1]
        elif which == "lo":
            out[s.name] = s.minimum
        elif which == "hi":
            out[s.name] = s.maximum
        else:
            out[s.name] = round((s.minimum + 0.37 * (s.maximum - s.minimum)) / s.scale) * s.scale
    return out


@pytest.mark.parametrize("which", ["lo", "mid", "hi"])
def test_round_trip_every_message(codec, which):
    rx = RxValidator(codec, accept=tuple(codec.by_name))
    for m in codec.db.messages:
        vals = _values(m, which)
        for counter in (0, 7, 15):
            msg = codec.encode(m.name, vals, counter=counter, timestamp=counter)
            assert len(msg.data) == m.length and msg.dlc == m.length
            assert msg.data[-1] == frame_checksum(m.frame_id, msg.data)
            res = rx.check(msg)
            assert res.status == "ok", (m.name, which, res)
            assert res.values["Counter"] == counter
            for k, v in vals.items():
                got = res.values[k]
                if isinstance(v, str):
                    assert got == v, (m.name, k)
                else:
                    assert math.isclose(got, v, abs_tol=m.get_signal_by_name(k).scale / 2
                                        + 1e-12), (m.name, k, got, v)


def test_counter_rolls_and_wraps(codec):
    counters = [codec.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "ENABLED"}
                             ).data[2] >> 4 for _ in range(20)]
    assert all((b - a) % 16 == 1 for a, b in zip(counters, counters[1:], strict=False))


def test_strict_encode_refuses_out_of_range(codec):
    with pytest.raises(cantools.database.EncodeError):
        codec.encode("STEER_CMD", {"SteerRateCmd": 25.0, "SteerEnable": "ENABLED"})
    with pytest.raises(cantools.database.EncodeError):
        codec.encode("DRIVE_CMD", {"SpeedCmd": -1.0, "DriveMode": "RUN"})


def test_strict_decode_rejects_out_of_range_raw_value(codec):
    rx = RxValidator(codec, accept=("STEER_CMD",))
    data = bytearray(4)
    data[0:2] = (30000).to_bytes(2, "little", signed=True)  # 30 rad/s > 20
    data[2] = 0x01 | (3 << 4)
    data[3] = frame_checksum(0x100, data)
    res = rx.check(can.Message(arbitration_id=0x100, is_extended_id=False, data=data))
    assert res.status == "out_of_range"
    with pytest.raises(ValueError):
        codec.decode(can.Message(arbitration_id=0x100, is_extended_id=False, data=data))


def test_gnss_precision(codec):
    msg = codec.encode("GNSS_LAT", {"Latitude": 59.479791234, "FixStatus": "FIX"})
    assert abs(codec.decode(msg)["Latitude"] - 59.479791234) < 1e-9


def test_codec_refuses_a_dbc_without_protection():
    db = load_dbc()
    m = db.get_message_by_name("ESTOP")
    m.signals[:] = [s for s in m.signals if s.name != "Checksum"]
    with pytest.raises(ValueError, match="Counter and Checksum"):
        Codec(db)


def test_error_frames_interpreted():
    busoff = interpret_error_frame(error_frame(CAN_ERR_BUSOFF))
    assert busoff.bus_off and "bus_off" in busoff.describe()
    passive = interpret_error_frame(error_frame(CAN_ERR_CRTL | CAN_ERR_CNT,
                                                bytes([0, CAN_ERR_CRTL_RX_PASSIVE, 0, 0, 0, 0,
                                                       130, 140])))
    assert passive.error_passive and not passive.bus_off
    assert (passive.tx_errors, passive.rx_errors) == (130, 140)
    warn = interpret_error_frame(error_frame(CAN_ERR_CRTL, bytes([0, CAN_ERR_CRTL_TX_WARNING])))
    assert warn.warning and not warn.error_passive
    back = interpret_error_frame(error_frame(CAN_ERR_CRTL | CAN_ERR_RESTARTED,
                                             bytes([0, CAN_ERR_CRTL_ACTIVE])))
    assert back.restarted and back.back_to_active
    generic = interpret_error_frame(can.Message(is_error_frame=True))
    assert generic.classes == ("bus_error",)


def test_close_bus_reports_a_failed_shutdown_and_marks_the_bus_shut_down(monkeypatch):
    """As python-can-remote's bus when the server went first: its shutdown raises before the
    base class marks it shut down, and its __del__ then printed a traceback at exit."""
    import gc
    import sys

    import can

    from bike_can_bridge.protocol import close_bus

    class GoneRemote(can.BusABC):
        def __init__(self):
            super().__init__(channel="gone")

        def send(self, msg, timeout=None):
            raise can.CanOperationError("gone")

        def _recv_internal(self, timeout):
            return None, False

        def shutdown(self):
            if self._is_shutdown:
                return
            raise OSError(107, "Transport endpoint is not connected")

    unraisable = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    bus = GoneRemote()
    assert "Transport endpoint is not connected" in close_bus(bus)
    del bus
    gc.collect()
    assert unraisable == []
    ok = can.Bus(interface="virtual", channel="close_bus_test")
    assert close_bus(ok) is None
