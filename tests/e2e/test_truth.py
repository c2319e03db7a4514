"""The simulator's truth published: SITL sends SIMSTATE and SIM_STATE with
where the rover really is, so that any ground-station tool can compare the
vehicle's estimate (GLOBAL_POSITION_INT) with it. On the RTK world (2 %
slip, radius mismatch, undulation, RTK fixes fused by the EKF) the two
agree to decimetres while a mission runs.
"""

import math
import time

from conftest import AUTO, REPO, command_long, mark, mavlink, pump, set_mode_cmd

INSTANCE = 47
MISSION = REPO / "missions" / "square_20m.waypoints"
RTK = REPO / "params" / "sim-rtk.parm"


def dist_m(lat1, lon1, lat2, lon2):
    n = (lat2 - lat1) * 111_320.0
    e = (lon2 - lon1) * 111_320.0 * math.cos(math.radians(lat1))
    return math.hypot(n, e)


def test_simstate_and_the_estimate_agree_while_a_mission_runs(sitl_factory):
    s = sitl_factory(INSTANCE, speedup=5, defaults=RTK, extra=["--mission", str(MISSION)])
    s.start(wipe=True)
    c = s.connect()
    # The estimate must be usable (aligned to the RTK fixes) before arming.
    deadline = time.monotonic() + 20
    while True:
        ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED:
            break
        assert time.monotonic() < deadline, f"never armed: {ack}"
        pump(c, 0.5)
    m0 = mark(c)
    assert set_mode_cmd(c, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
    pump(c, 8.0)  # 40 s of the 48 s square at 5×
    truth, est, sim_state = [], [], []
    for m in c.history[m0:]:
        t = m.get_type()
        if t == "SIMSTATE":
            truth.append((m.lat * 1e-7, m.lng * 1e-7))
        elif t == "GLOBAL_POSITION_INT":
            est.append((m.lat * 1e-7, m.lon * 1e-7))
        elif t == "SIM_STATE":
            sim_state.append((m.lat_int * 1e-7, m.lon_int * 1e-7))
    assert len(truth) >= 20 and len(est) >= 20 and len(sim_state) >= 20, (len(truth), len(est), len(sim_state))
    # The rover really drove.
    assert dist_m(*truth[0], *truth[-1]) > 5.0 or max(dist_m(*truth[0], *p) for p in truth) > 10.0
    # Both streams are sent on the same ticks: pair them in order.
    n = min(len(truth), len(est))
    errors = [dist_m(*truth[k], *est[k]) for k in range(n)]
    assert max(errors) < 0.5, f"estimate off the truth by up to {max(errors):.2f} m"
    assert max(dist_m(*a, *b) for a, b in zip(truth, sim_state)) < 0.05, "SIMSTATE and SIM_STATE disagree"
    s.stop()
