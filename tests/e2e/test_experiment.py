"""Open-loop experiments commanded over MAVLink (MAV_CMD_USER_1): refused
while disarmed, run in MANUAL and return to HOLD, abort to HOLD above
EXP_SPEED_MAX, and the loop log they leave identifies to the SITL plant."""

import csv
import json
import subprocess

from conftest import (
    BIN, HOLD, MANUAL, REPO, command_long, heartbeat_where, mark, mavlink, param_set, recv,
)

INSTANCE = 50
SPEEDUP = 10
SETTLE_S = 12.0
PRBS, STEP = 4, 1


def text_after(c, since, needle, timeout):
    return recv(c, "STATUSTEXT", timeout, since=since, cond=lambda m: needle in m.text)


def experiment(c, kind, amplitude, freq, duration, op_v=0.0, offset=0.0):
    return command_long(c, mavlink.MAV_CMD_USER_1, kind, amplitude, freq, duration, op_v, offset, 0)


def loop_rows(state_dir):
    logs = sorted((state_dir / "logs").glob("loop-*.tplog"))
    assert logs, "no loop log"
    rows = []
    for f in logs:
        out = subprocess.run([str(BIN), "log", "export", str(f), "--csv"], check=True, capture_output=True, text=True).stdout
        rows += list(csv.DictReader(out.splitlines()))
    return rows


def test_experiment_over_mavlink_identifies_the_plant(sitl_factory, tmp_path):
    defaults = tmp_path / "exp.parm"
    # The paper's identification experiment: the plant alone, on flat ground.
    ideal = (REPO / "params" / "sim-ideal.parm").read_text()
    defaults.write_text(ideal + f"\nEXP_SETTLE {SETTLE_S}\n")
    s = sitl_factory(INSTANCE, speedup=SPEEDUP, defaults=defaults)
    s.start(wipe=True)
    c = s.connect()

    # Disarmed: refused, with the reason.
    m0 = mark(c)
    ack = experiment(c, PRBS, 3, 5, 40, 11, 3)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_DENIED, ack
    assert text_after(c, m0, "Experiment refused: not armed", 2.0) is not None

    ack = command_long(c, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    # A PRBS 11…17 V (starting on its lower level, 11 V) at a 0.2 s clock.
    m1 = mark(c)
    ack = experiment(c, PRBS, 3, 5, 40, 11, 3)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert heartbeat_where(c, lambda h: h.custom_mode == MANUAL, 2.0, since=m1) is not None
    done = text_after(c, m1, "Experiment complete", (SETTLE_S + 40) / SPEEDUP + 10)
    assert done is not None, "experiment did not complete"
    assert heartbeat_where(c, lambda h: h.custom_mode == HOLD, 2.0, since=mark(c)) is not None

    # Above EXP_SPEED_MAX: aborted to HOLD. (+8 V → 3.4 m/s.)
    assert param_set(c, "EXP_SPEED_MAX", 1.5) is not None
    assert param_set(c, "EXP_SETTLE", 1.0) is not None
    m2 = mark(c)
    ack = experiment(c, STEP, 8, 0, 20)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    t = text_after(c, m2, "Experiment aborted", 20 / SPEEDUP + 10)
    assert t is not None and t.severity == mavlink.MAV_SEVERITY_CRITICAL, t
    assert heartbeat_where(c, lambda h: h.custom_mode == HOLD, 2.0, since=m2) is not None
    s.stop()

    # The loop log: the PRBS experiment's excitation plus the last 2 s of
    # its settling stretch, identified.
    rows = loop_rows(s.state_dir)
    phase = [int(float(r["experiment"])) for r in rows]
    first = phase.index(2)
    last = first
    while last < len(phase) and phase[last] == 2:
        last += 1
    assert all(p == 1 for p in phase[first - 40:first]), "no settling stretch before the excitation"
    cut = rows[first - 40:last]
    assert len(cut) > 700, len(cut)
    log = tmp_path / "exp.csv"
    with open(log, "w") as f:
        f.write("time_s,voltage_v,speed_mps\n")
        t0 = float(cut[0]["time_s"])
        for k, r in enumerate(cut):
            # The loop's own sample times jitter with the host; the loop period is nominal.
            f.write(f"{k * 0.05:.4f},{float(r['voltage_v']):.5f},{float(r['speed_mps']):.5f}\n")
        assert abs(float(cut[-1]["time_s"]) - t0 - (len(cut) - 1) * 0.05) < 0.5
    out = subprocess.run([str(BIN), "identify", str(log), "--json"], check=True, capture_output=True, text=True).stdout
    j = json.loads(out)
    print(json.dumps({k: j[k] for k in ("dc_gain", "zeros", "poles", "delay_s", "fit_pct")}))

    def near(got, want, tol=0.10):
        return abs(got - want) <= tol * want

    assert near(j["dc_gain"], 0.3), j["dc_gain"]
    assert len(j["poles"]) == 2 and near(min(j["poles"]), 0.44) and near(max(j["poles"]), 5.0), j["poles"]
    assert near(j["zeros"][0], 2.8), j["zeros"]
    # The plant's 0.3 s plus the odometry's half-period lag (0.025 s).
    assert near(j["delay_s"], 0.325), j["delay_s"]
    assert j["fit_pct"] > 90, j["fit_pct"]
