"""Who the vehicle says it is: HEARTBEAT, modes, arming, standard modes."""

import time

import pytest

from conftest import (
    AUTO, GUIDED, HOLD, MANUAL, RTL, STEERING,
    armed, collect, command_long, drain, ensure_manual_disarmed, heartbeat_where, make_sitl, mark,
    mavlink, recv, result_name, send_command_long, set_mode_cmd, single_ack, wait_heartbeat, wait_mode,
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


def test_heartbeat_fields(sitl, conn):
    hb = wait_heartbeat(conn, 5)
    assert hb is not None, "no HEARTBEAT"
    assert hb.get_srcSystem() == sitl.sysid == INSTANCE + 1, f"system id {hb.get_srcSystem()}, expected {INSTANCE + 1}"
    assert hb.get_srcComponent() == mavlink.MAV_COMP_ID_AUTOPILOT1
    assert hb.type == mavlink.MAV_TYPE_GROUND_ROVER, f"type {hb.type}"
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, f"autopilot {hb.autopilot}"
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, f"base_mode {hb.base_mode:#x} lacks CUSTOM_MODE_ENABLED"
    assert not armed(hb), "armed at start"
    assert hb.system_status == mavlink.MAV_STATE_STANDBY, f"system_status {hb.system_status}, expected STANDBY"
    assert hb.custom_mode == MANUAL, f"initial mode {hb.custom_mode}, expected MANUAL (0)"
    assert hb.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V2, "HEARTBEAT not framed as MAVLink 2"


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


@pytest.mark.parametrize("name,number", [("HOLD", HOLD), ("STEERING", STEERING), ("MANUAL", MANUAL)])
def test_set_mode_by_name(vehicle, name, number):
    if number == MANUAL:
        assert set_mode_cmd(vehicle, HOLD) is not None
        assert wait_mode(vehicle, HOLD) is not None
    m0 = mark(vehicle)
    vehicle.set_mode(name)  # DO_SET_MODE via COMMAND_LONG
    ack = single_ack(vehicle, mavlink.MAV_CMD_DO_SET_MODE, m0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"{name}: {result_name(ack.result)}"
    hb = wait_mode(vehicle, number, 3, since=m0)
    assert hb is not None, f"HEARTBEAT never showed custom_mode {number} after set_mode({name!r})"
    assert vehicle.flightmode == name


def test_set_mode_target_component_zero(vehicle):
    m0 = mark(vehicle)
    send_command_long(vehicle, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD, target_component=0)
    ack = single_ack(vehicle, mavlink.MAV_CMD_DO_SET_MODE, m0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, result_name(ack.result)
    assert wait_mode(vehicle, HOLD, since=m0) is not None


def test_set_mode_message(vehicle):
    m0 = mark(vehicle)
    vehicle.mav.set_mode_send(vehicle.target_system, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, HOLD)
    assert wait_mode(vehicle, HOLD, 3, since=m0) is not None, "SET_MODE (message 11) to HOLD not obeyed"
    m1 = mark(vehicle)
    vehicle.mav.set_mode_send(vehicle.target_system, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, STEERING)
    assert wait_mode(vehicle, STEERING, 3, since=m1) is not None, "SET_MODE (message 11) to STEERING not obeyed"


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


def test_unknown_mode_refused(vehicle):
    m0 = mark(vehicle)
    send_command_long(vehicle, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99)
    ack = single_ack(vehicle, mavlink.MAV_CMD_DO_SET_MODE, m0)
    assert ack.result != mavlink.MAV_RESULT_ACCEPTED, "mode 99 accepted"
    hbs = collect(vehicle, "HEARTBEAT", 1.2, since=m0)
    assert hbs and all(h.custom_mode == MANUAL for h in hbs), f"mode changed: {[h.custom_mode for h in hbs]}"


@pytest.mark.parametrize("name,number", [("AUTO", AUTO), ("RTL", RTL), ("GUIDED", GUIDED)])
def test_navigation_modes_get_one_ack(vehicle, name, number):
    m0 = mark(vehicle)
    send_command_long(vehicle, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
    single_ack(vehicle, mavlink.MAV_CMD_DO_SET_MODE, m0)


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


def test_force_arm_and_disarm(vehicle):
    ack = command_long(vehicle, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"force arm: {ack and result_name(ack.result)}"
    assert heartbeat_where(vehicle, armed, 3) is not None
    ack = command_long(vehicle, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"force disarm: {ack and result_name(ack.result)}"
    assert heartbeat_where(vehicle, lambda h: not armed(h), 3) is not None


def test_mode_change_with_armed_bit_is_not_an_arm_request(vehicle):
    """MAVSDK sets SAFETY_ARMED in DO_SET_MODE's param1 while armed; it must neither arm nor disarm."""
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # Disarmed: the bit must not arm.
    m0 = mark(vehicle)
    ack = set_mode_cmd(vehicle, HOLD, base=flags)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"{ack and result_name(ack.result)}"
    hbs = collect(vehicle, "HEARTBEAT", 1.2, since=m0)
    assert any(h.custom_mode == HOLD for h in hbs), "mode not changed to HOLD"
    assert not any(armed(h) for h in hbs), "DO_SET_MODE with the SAFETY_ARMED bit armed the vehicle"
    # Armed: the bit (MAVSDK's usual case) keeps it armed.
    assert set_mode_cmd(vehicle, MANUAL).result == mavlink.MAV_RESULT_ACCEPTED
    ack = command_long(vehicle, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert heartbeat_where(vehicle, armed, 3) is not None
    m1 = mark(vehicle)
    ack = set_mode_cmd(vehicle, HOLD, base=flags)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"armed HOLD: {ack and result_name(ack.result)}"
    hb = wait_mode(vehicle, HOLD, 3, since=m1)
    assert hb is not None and armed(hb), "changing mode while armed disarmed the vehicle"
    m2 = mark(vehicle)
    ack = set_mode_cmd(vehicle, HOLD, base=mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    hbs = collect(vehicle, "HEARTBEAT", 1.2, since=m2)
    assert hbs and all(armed(h) for h in hbs), "DO_SET_MODE without the SAFETY_ARMED bit disarmed the vehicle"


# --- standard modes ----------------------------------------------------------


def _request_message(conn, msg_id, p2=0):
    m0 = mark(conn)
    send_command_long(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id, p2)
    ack = single_ack(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, m0, settle=0.5)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"REQUEST_MESSAGE {msg_id}: {result_name(ack.result)}"
    return m0


def test_available_modes_all(vehicle):
    m0 = _request_message(vehicle, mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES, 0)
    msgs = collect(vehicle, "AVAILABLE_MODES", 1.5, since=m0)
    assert msgs, "no AVAILABLE_MODES"
    n = msgs[0].number_modes
    assert all(m.number_modes == n for m in msgs), f"number_modes varies: {[m.number_modes for m in msgs]}"
    idx = sorted(m.mode_index for m in msgs)
    assert idx == list(range(1, n + 1)), f"mode_index values {idx}, expected 1..{n} once each"
    customs = {m.custom_mode: m.standard_mode for m in msgs}
    assert len(customs) == n, f"duplicate custom modes: {[m.custom_mode for m in msgs]}"
    assert {MANUAL, STEERING, HOLD} <= set(customs), f"custom modes {sorted(customs)} lack MANUAL/STEERING/HOLD"
    assert set(customs) <= {MANUAL, STEERING, HOLD, AUTO, RTL, GUIDED}, f"unexpected custom modes {sorted(customs)}"
    assert customs[HOLD] == mavlink.MAV_STANDARD_MODE_POSITION_HOLD, f"HOLD maps to standard mode {customs[HOLD]}"
    # AUTO and RTL have standard equivalents too, but their numbers moved between
    # MAVLink releases (pymavlink 2.4.49's dialect: RETURN_HOME 5, MISSION 7;
    # current common.xml: SAFE_RECOVERY 5, MISSION 6), so only check that no two
    # modes claim the same standard mode.
    std = [v for v in customs.values() if v != mavlink.MAV_STANDARD_MODE_NON_STANDARD]
    assert len(std) == len(set(std)), f"two modes claim the same standard mode: {customs}"


def test_available_modes_one_by_index(vehicle):
    m0 = _request_message(vehicle, mavlink.MAVLINK_MSG_ID_AVAILABLE_MODES, 2)
    msgs = collect(vehicle, "AVAILABLE_MODES", 1.0, since=m0)
    assert [m.mode_index for m in msgs] == [2], f"asked for mode index 2, got indices {[m.mode_index for m in msgs]}"


def test_current_mode_on_request_and_on_change(vehicle):
    m0 = _request_message(vehicle, mavlink.MAVLINK_MSG_ID_CURRENT_MODE)
    cm = recv(vehicle, "CURRENT_MODE", 2, since=m0)
    assert cm is not None, "no CURRENT_MODE after REQUEST_MESSAGE"
    assert cm.custom_mode == MANUAL, f"CURRENT_MODE custom_mode {cm.custom_mode}, expected MANUAL"
    m1 = mark(vehicle)
    assert set_mode_cmd(vehicle, HOLD).result == mavlink.MAV_RESULT_ACCEPTED
    cm = recv(vehicle, "CURRENT_MODE", 1.0, cond=lambda m: m.custom_mode == HOLD, since=m1)
    assert cm is not None, "no CURRENT_MODE showing HOLD within 1 s of the mode change"
    assert cm.standard_mode == mavlink.MAV_STANDARD_MODE_POSITION_HOLD, f"standard_mode {cm.standard_mode}"


def test_set_standard_mode_position_hold(vehicle):
    m0 = mark(vehicle)
    send_command_long(vehicle, mavlink.MAV_CMD_DO_SET_STANDARD_MODE, mavlink.MAV_STANDARD_MODE_POSITION_HOLD)
    ack = single_ack(vehicle, mavlink.MAV_CMD_DO_SET_STANDARD_MODE, m0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, result_name(ack.result)
    assert wait_mode(vehicle, HOLD, 3, since=m0) is not None, "standard POSITION_HOLD did not give custom_mode 4"


def test_set_standard_mode_invalid_refused(vehicle):
    m0 = mark(vehicle)
    send_command_long(vehicle, mavlink.MAV_CMD_DO_SET_STANDARD_MODE, 200)
    ack = single_ack(vehicle, mavlink.MAV_CMD_DO_SET_STANDARD_MODE, m0)
    assert ack.result != mavlink.MAV_RESULT_ACCEPTED, "standard mode 200 accepted"
    hbs = collect(vehicle, "HEARTBEAT", 1.2, since=m0)
    assert hbs and all(h.custom_mode == MANUAL for h in hbs)

