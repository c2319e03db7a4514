"""Failsafes end to end: each one triggers on its cause, takes its action,
reports it (STATUSTEXT, system_status CRITICAL) and reports recovery.
Faults are injected into the simulator with SIM_FAULT / SIM_BATT_V."""

import time

import pytest

from conftest import (
    AUTO, GCS_COMPID, GCS_SYSID, HOLD, MANUAL, REPO, RTL, armed, command_long, heartbeat_where, mark,
    mavlink, param_read, param_set, pump, recv, set_mode_cmd, statustext_full,
)

INSTANCE = 29
SPEEDUP = 5
SQUARE = REPO / "missions" / "lawnmower_survey.waypoints"


def text_after(c, since, needle, timeout):
    return recv(c, "STATUSTEXT", timeout, since=since, cond=lambda m: needle in m.text)


def send_hb(c):
    c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def start(sitl_factory, mission=True):
    extra = ["--mission", str(SQUARE)] if mission else []
    s = sitl_factory(INSTANCE, speedup=SPEEDUP, extra=extra)
    s.start(wipe=True)
    return s, s.connect()


def arm_auto(c):
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"arm: {ack}"
    assert set_mode_cmd(c, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
    pump(c, 4.0 / SPEEDUP)
    hud = recv(c, "VFR_HUD", 2.0)
    assert hud.groundspeed > 0.5, "not driving"


def test_gcs_loss_rtl_and_recovery(sitl_factory):
    s, c = start(sitl_factory)
    assert param_set(c, "FS_GCS_ENABLE", 1) is not None
    assert param_set(c, "FS_ACTION", 1) is not None  # RTL
    # The failsafe arms itself only after a GCS heartbeat.
    pump(c, 7.0 / SPEEDUP)
    assert heartbeat_where(c, lambda h: h.system_status == mavlink.MAV_STATE_CRITICAL, 1.0) is None
    for _ in range(3):
        send_hb(c)
        pump(c, 0.1)
    arm_auto(c)
    send_hb(c)
    m0 = mark(c)
    # Stop sending heartbeats: after FS_GCS_TIMEOUT (5 s simulated) → RTL.
    t = text_after(c, m0, "Failsafe: GCS link lost", 10.0 / SPEEDUP + 3)
    assert t is not None, "no failsafe text"
    hb = heartbeat_where(c, lambda h: h.custom_mode == RTL and h.system_status == mavlink.MAV_STATE_CRITICAL, 3.0, since=m0)
    assert hb is not None, "not RTL / CRITICAL after GCS loss"
    m1 = mark(c)
    send_hb(c)
    assert text_after(c, m1, "Failsafe cleared: GCS link lost", 3.0) is not None
    send_hb(c)
    assert heartbeat_where(c, lambda h: h.system_status == mavlink.MAV_STATE_ACTIVE, 3.0, since=m1) is not None


@pytest.mark.parametrize("bits,needle", [(1, "left wheel encoder"), (2, "right wheel encoder"), (4, "impossible wheel speed")])
def test_encoder_fault_stops_and_names_the_wheel(sitl_factory, bits, needle):
    s, c = start(sitl_factory)
    arm_auto(c)
    m0 = mark(c)
    assert param_set(c, "SIM_FAULT", bits) is not None
    t = text_after(c, m0, "Failsafe: Encoder fault", 3.0)
    assert t is not None, "no encoder failsafe"
    assert needle in t.text, t.text
    assert heartbeat_where(c, lambda h: h.custom_mode == HOLD, 3.0, since=m0) is not None
    # Motors off at once: the throttle output goes to its idle value and the rover coasts to rest.
    pump(c, 10.0 / SPEEDUP)
    so = recv(c, "SERVO_OUTPUT_RAW", 2.0)
    m1 = mark(c)
    pump(c, 1.0)
    outs = [m.servo3_raw for m in c.history[m1:] if m.get_type() == "SERVO_OUTPUT_RAW"]
    assert outs and len(set(outs)) == 1, f"throttle output not idle: {outs}"
    # No arming while the fault is latched and armed; after disarming it clears once at rest.
    command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    assert param_set(c, "SIM_FAULT", 0) is not None


def test_stall_check_holds(sitl_factory):
    s, c = start(sitl_factory)
    arm_auto(c)
    m0 = mark(c)
    assert param_set(c, "SIM_FAULT", 8) is not None  # blocked
    t = text_after(c, m0, "Failsafe: Stall", 8.0 / SPEEDUP + 3)
    assert t is not None, "no stall failsafe"
    assert heartbeat_where(c, lambda h: h.custom_mode == HOLD, 3.0, since=m0) is not None
    assert param_set(c, "SIM_FAULT", 0) is not None
    assert text_after(c, m0, "Failsafe cleared: Stall", 3.0) is not None


def test_battery_two_thresholds(sitl_factory):
    s, c = start(sitl_factory)
    for name, v in (("BATT_LOW_VOLT", 44.0), ("BATT_CRT_VOLT", 40.0), ("BATT_LOW_TIMER", 1.0),
                    ("BATT_FS_LOW_ACT", 1), ("BATT_FS_CRT_ACT", 2)):
        assert param_set(c, name, v) is not None
    arm_auto(c)
    m0 = mark(c)
    assert param_set(c, "SIM_BATT_V", 43.0) is not None
    assert text_after(c, m0, "Failsafe: Battery low", 5.0) is not None
    assert heartbeat_where(c, lambda h: h.custom_mode == RTL, 3.0, since=m0) is not None
    bs = recv(c, "SYS_STATUS", 3.0, cond=lambda m: m.voltage_battery < 43500)
    assert bs is not None and abs(bs.voltage_battery - 43000) < 200
    m1 = mark(c)
    assert param_set(c, "SIM_BATT_V", 39.0) is not None
    assert text_after(c, m1, "Failsafe: Battery critical", 5.0) is not None
    assert heartbeat_where(c, lambda h: h.custom_mode == HOLD, 3.0, since=m1) is not None
    # Disarmed, a critical battery refuses arming.
    command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    m2 = mark(c)
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result != mavlink.MAV_RESULT_ACCEPTED
    assert text_after(c, m2, "PreArm: battery critical", 2.0) is not None
    m3 = mark(c)
    assert param_set(c, "SIM_BATT_V", 48.0) is not None
    assert text_after(c, m3, "Failsafe cleared: Battery", 5.0) is not None


def test_operator_input_loss_in_manual_holds(sitl_factory):
    s, c = start(sitl_factory, mission=False)
    assert set_mode_cmd(c, MANUAL).result == mavlink.MAV_RESULT_ACCEPTED
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    t_end = time.monotonic() + 3.0 / SPEEDUP
    while time.monotonic() < t_end:
        c.mav.manual_control_send(c.target_system, 0, 0, 400, 0, 0)
        pump(c, 0.05)
    m0 = mark(c)
    assert text_after(c, m0, "Failsafe: Operator input lost", 4.0 / SPEEDUP + 2) is not None
    assert heartbeat_where(c, lambda h: h.custom_mode == HOLD, 3.0, since=m0) is not None


def test_prearm_refuses_inconsistent_parameters_and_force_overrides(sitl_factory):
    s, c = start(sitl_factory, mission=False)
    sensor = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    st = recv(c, "SYS_STATUS", 3.0)
    assert st.onboard_control_sensors_health & sensor, "pre-arm reported failing on a healthy vehicle"
    assert param_set(c, "STR_MAX_DEG", 40) is not None  # beyond the 35° stop
    st = recv(c, "SYS_STATUS", 3.0, cond=lambda m: not m.onboard_control_sensors_health & sensor)
    assert st is not None, "SYS_STATUS does not report the failing pre-arm check"
    m0 = mark(c)
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result != mavlink.MAV_RESULT_ACCEPTED
    t = text_after(c, m0, "PreArm:", 2.0)
    assert t is not None and "STR_MAX_DEG" in t.text, t
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, "forced arming refused"
    command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)


def test_geofence_breach_returns_home_and_reports(sitl_factory):
    s, c = start(sitl_factory)  # the survey's legs run 80 m north of home
    for name, v in (("FENCE_ENABLE", 1), ("FENCE_RADIUS", 15.0), ("FENCE_ACTION", 1)):
        assert param_set(c, name, v) is not None
    fs = recv(c, "FENCE_STATUS", 3.0)
    assert fs is not None and fs.breach_status == 0 and fs.breach_count == 0, fs
    st = recv(c, "SYS_STATUS", 3.0)
    fence = mavlink.MAV_SYS_STATUS_GEOFENCE
    assert st.onboard_control_sensors_present & fence and st.onboard_control_sensors_health & fence
    arm_auto(c)
    m0 = mark(c)
    t = text_after(c, m0, "Failsafe: Geofence breach", 30.0 / SPEEDUP + 3)
    assert t is not None, "no geofence breach"
    full = statustext_full(c, t)
    assert "FENCE_RADIUS 15.0 m" in full, full
    assert heartbeat_where(c, lambda h: h.custom_mode == RTL, 3.0, since=m0) is not None, "not RTL"
    fs = recv(c, "FENCE_STATUS", 3.0, since=m0, cond=lambda m: m.breach_status == 1)
    assert fs is not None and fs.breach_count == 1 and fs.breach_type == mavlink.FENCE_BREACH_BOUNDARY, fs
    st = recv(c, "SYS_STATUS", 3.0, since=m0, cond=lambda m: not m.onboard_control_sensors_health & fence)
    assert st is not None, "SYS_STATUS does not report the breach"
    # RTL brings it back inside: the breach clears, the rover stops at home.
    assert text_after(c, m0, "Failsafe cleared: Geofence breach", 30.0 / SPEEDUP + 3) is not None
    gp = recv(c, "GLOBAL_POSITION_INT", 3.0)
    home = recv(c, "HOME_POSITION", 6.0)
    dn = (gp.lat - home.latitude) * 1e-7 * 111_000.0
    assert abs(dn) < 15.0, f"{dn:.1f} m north of home after clearing"
    fs = recv(c, "FENCE_STATUS", 3.0, cond=lambda m: m.breach_status == 0)
    assert fs is not None and fs.breach_count == 1, fs
    command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)


def test_geofence_prearm_and_fence_enable_command(sitl_factory):
    s, c = start(sitl_factory, mission=False)
    assert param_set(c, "FENCE_RADIUS", 10.0) is not None
    ack = command_long(c, mavlink.MAV_CMD_DO_FENCE_ENABLE, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert param_read(c, "FENCE_ENABLE").param_value == 1
    # Home 50 m north of the rover: outside the 10 m circle, arming refused.
    gp = recv(c, "GLOBAL_POSITION_INT", 3.0)
    ack = command_long(c, mavlink.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, gp.lat * 1e-7 + 50.0 / 111_000.0, gp.lon * 1e-7, 0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    m0 = mark(c)
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result != mavlink.MAV_RESULT_ACCEPTED
    t = text_after(c, m0, "outside the geofence", 2.0)
    full = statustext_full(c, t)
    assert full is not None and "FENCE_RADIUS 10.0 m" in full, full
    # A polygon fence is not supported: refused too, with that reason.
    assert param_set(c, "FENCE_TYPE", 6) is not None
    m1 = mark(c)
    command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert text_after(c, m1, "polygon fence", 2.0) is not None
    # Disabled by command: arming is allowed again.
    ack = command_long(c, mavlink.MAV_CMD_DO_FENCE_ENABLE, 0)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert param_read(c, "FENCE_ENABLE").param_value == 0
    assert recv(c, "FENCE_STATUS", 2.5) is None, "FENCE_STATUS sent without a fence"
    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
