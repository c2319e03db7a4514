"""Who the vehicle says it is, as only a real process shows it: the HEARTBEAT's
rate and latency in wall time, pymavlink's view of the mode, arming.

The HEARTBEAT's fields, modes, standard modes and forced arming are tested
frame by frame on virtual time in `tests/gcs_protocol.rs`.
"""

import time

import pytest

from conftest import (
    HOLD, MANUAL, STEERING,
    armed, collect, drain, ensure_manual_disarmed, heartbeat_where, make_sitl, mark,
    mavlink, result_name, send_command_long, single_ack, wait_heartbeat, wait_mode,
)

INSTANCE = 2


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("identity"), INSTANCE)
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def conn(sitl):
    return sitl.connect()


@pytest.fixture
def vehicle(conn):
    """The shared vehicle, in MANUAL and disarmed before and after the test."""
    ensure_manual_disarmed(conn)
    yield conn
    ensure_manual_disarmed(conn)


# --- HEARTBEAT -------------------------------------------------------------


def test_heartbeat_rate_is_1hz(conn):
    """1 Hz in simulated time (speedup 1 here), and never a gap MAVSDK would call a disconnect."""
    t0 = time.monotonic()
    msgs = collect(conn, ["HEARTBEAT", "SYSTEM_TIME"], 4.2)
    times = []
    boot = []
    for m in msgs:
        if m.get_type() == "HEARTBEAT":
            times.append(m._wall)
        else:
            boot.append(m.time_boot_ms)
    assert len(boot) >= 2, "SYSTEM_TIME not flowing"
    sim_s = (boot[-1] - boot[0]) / 1000.0
    assert sim_s > 2.5, f"SYSTEM_TIME advanced only {sim_s:.2f} s in {time.monotonic() - t0:.1f} s wall"
    rate = len(times) / sim_s
    assert 0.6 <= rate <= 1.5, f"{len(times)} HEARTBEATs in {sim_s:.2f} s of sim time ({rate:.2f} Hz), expected ≈1 Hz"
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert gaps and max(gaps) < 1.6, f"largest HEARTBEAT gap {max(gaps or [0]):.2f} s"


def test_flightmode_name_via_pymavlink(conn):
    wait_heartbeat(conn, 3)
    assert conn.flightmode == "MANUAL"
    mapping = conn.mode_mapping()
    assert mapping is not None and mapping.get("HOLD") == HOLD, f"pymavlink mode mapping {mapping}"


# --- modes -------------------------------------------------------------------


def test_heartbeat_sent_right_after_mode_change(vehicle):
    """Heartbeats are 1 Hz, so only an immediate one arrives within 0.3 s each time."""
    latencies = []
    for mode in (HOLD, STEERING, MANUAL):
        drain(vehicle)
        m0 = mark(vehicle)
        t0 = time.monotonic()
        send_command_long(vehicle, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)
        hb = wait_mode(vehicle, mode, 2.5, since=m0)
        assert hb is not None, f"mode {mode} never shown"
        latencies.append(hb._wall - t0)
    assert max(latencies) < 0.3, f"HEARTBEAT latencies after mode changes {['%.2f' % x for x in latencies]} s"


# --- arming -------------------------------------------------------------------


def test_arm_and_disarm_in_manual(vehicle):
    m0 = mark(vehicle)
    t0 = time.monotonic()
    vehicle.arducopter_arm()
    ack = single_ack(vehicle, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, m0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"arm: {result_name(ack.result)}"
    hb = heartbeat_where(vehicle, armed, 3, since=m0)
    assert hb is not None, "HEARTBEAT never showed SAFETY_ARMED"
    assert hb._wall - t0 < 0.5, f"first armed HEARTBEAT {hb._wall - t0:.2f} s after the request; expected one right away"
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE, f"armed system_status {hb.system_status}, expected ACTIVE"
    assert hb.custom_mode == MANUAL
    assert vehicle.motors_armed()

    m1 = mark(vehicle)
    vehicle.arducopter_disarm()
    ack = single_ack(vehicle, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, m1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"disarm: {result_name(ack.result)}"
    hb = heartbeat_where(vehicle, lambda h: not armed(h), 3, since=m1)
    assert hb is not None, "HEARTBEAT never cleared SAFETY_ARMED"
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    assert not vehicle.motors_armed()
