"""The serial motor board end to end: `trikepilot sim-board --pty` serves the
simulated board on a pseudo-terminal, `trikepilot run --board <pty>` drives
it exactly as on the rover, and pymavlink plays the ground station.

A cable pull (or a stall of the board's telemetry, or the board process
dying) in the middle of a drive (MANUAL, or an AUTO mission) must stop the
motor within one command timeout, make the vehicle report the fault, hold,
disarm and refuse to arm, and the vehicle must recover once the board is
back (it stays disarmed in HOLD until the operator arms again).
"""

import contextlib
import math
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

from conftest import (
    AUTO, BIN, HOLD, MANUAL, armed, command_long, connect, heartbeat_where, mark, mavlink, param_set,
    port_accepts, pump, recv, set_mode_cmd, statustext_after, wait_heartbeat,
)

MOTOR = mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
# The command timeout `run` (and SITL) asks for at the default 0.05 s loop
# period: five periods.
TIMEOUT_S = 0.25
THROTTLE = 0.5


def free_tcp_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def stopped_on_failure(process):
    """Stop `process` if the block fails: a process whose start failed never
    reaches the test's `procs` list, and would otherwise outlive the test
    (holding its pty or port for the next one)."""
    try:
        yield
    except BaseException:
        process.stop()
        raise


class SimBoard:
    """One `trikepilot sim-board --pty` process; its stdout lines are kept."""

    def __init__(self, log_path, *args, symlink=None):
        self.args = [str(BIN), "sim-board", "--pty", *map(str, args)]
        if symlink is not None:
            self.args += ["--symlink", str(symlink)]
        self.log = open(log_path, "ab")
        self.log.write(("\n===== start: " + " ".join(self.args) + "\n").encode())
        self.log.flush()
        self.proc = subprocess.Popen(
            self.args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log,
            start_new_session=True, text=True, bufsize=1,
        )
        self.lines = []
        self.lock = threading.Lock()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()
        # A start that fails is not handed to the test's cleanup: stop it here.
        with stopped_on_failure(self):
            m = self.wait_line(r"^PTY (\S+)$", timeout=10)
            assert m is not None, f"sim-board printed no PTY line: {self.lines[:5]}"
        self.path = m.group(1)

    def _read(self):
        for line in self.proc.stdout:
            with self.lock:
                self.lines.append(line.rstrip("\n"))
                if not line.startswith("STATUS") and not self.log.closed:
                    self.log.write(line.encode())
                    self.log.flush()

    def mark(self):
        with self.lock:
            return len(self.lines)

    def wait_line(self, pattern, timeout=5.0, since=0):
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        i = since
        while True:
            with self.lock:
                new = self.lines[i:]
            for line in new:
                m = rx.search(line)
                if m:
                    return m
            i += len(new)
            if time.monotonic() > deadline or self.proc.poll() is not None and not new:
                return None
            time.sleep(0.02)

    def event_time(self, what, since=0, timeout=5.0):
        m = self.wait_line(rf"^EVENT t=([\d.]+) {what}", timeout=timeout, since=since)
        return None if m is None else float(m.group(1))

    def statuses(self, since=0):
        with self.lock:
            lines = self.lines[since:]
        out = []
        for line in lines:
            if line.startswith("STATUS "):
                out.append({k: float(int(v, 0)) if v.startswith("0x") else float(v)
                            for k, v in (kv.split("=") for kv in line.split()[1:])})
        return out

    def command(self, line):
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def text(self):
        with self.lock:
            return "\n".join(self.lines[-40:])

    def stop(self, sig=signal.SIGTERM):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self.reader.join(timeout=2)
        with self.lock:
            self.log.close()


class Rover:
    """One `trikepilot run --board … --link tcpin:…` process."""

    def __init__(self, board_path, state_dir, log_path, home=None, config=None, port=None):
        self.port = port or free_tcp_port()
        self.log_path = Path(log_path)
        if config is not None:
            # Everything from the rover file.
            self.args = [str(BIN), "run", "--config", str(config)]
        else:
            self.args = [str(BIN), "run", "--board", str(board_path),
                         "--link", f"tcpin:127.0.0.1:{self.port}", "--state-dir", str(state_dir)]
        if home is not None:
            self.args.append("--home=" + ",".join(str(x) for x in home))
        with open(self.log_path, "ab") as log:
            log.write(("\n===== start: " + " ".join(self.args) + "\n").encode())
            log.flush()
            self.proc = subprocess.Popen(self.args, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                         start_new_session=True)
        with stopped_on_failure(self):
            deadline = time.monotonic() + 10
            while not port_accepts(self.port):
                assert self.proc.poll() is None, f"run exited with {self.proc.returncode}:\n{self.log_tail()}"
                assert time.monotonic() < deadline, f"run not listening on {self.port}:\n{self.log_tail()}"
                time.sleep(0.05)

    def connect(self):
        conn = connect(self.port, target_system=1)
        assert wait_heartbeat(conn, timeout=5) is not None, "no HEARTBEAT from `run`"
        # SYS_STATUS at 10 Hz.
        command_long(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SYS_STATUS, 100000)
        return conn

    def log_tail(self, n=60):
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


@pytest.fixture
def procs():
    made = []
    yield made
    for p in reversed(made):
        p.stop()


def motor_healthy(s):
    return bool(s.onboard_control_sensors_health & MOTOR)


def wait_board_healthy(conn, timeout=5.0, since=None):
    return recv(conn, "SYS_STATUS", timeout, cond=motor_healthy, since=since)


def drive(conn, duration, throttle=THROTTLE):
    """MANUAL_CONTROL at 10 Hz for `duration` s (reading everything into history)."""
    end = time.monotonic() + duration
    while time.monotonic() < end:
        conn.mav.manual_control_send(conn.target_system, 0, 0, int(throttle * 1000), 0, 0)
        pump(conn, 0.1)


def arm(conn):
    return command_long(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)


def arm_and_drive(conn, board):
    assert wait_board_healthy(conn) is not None, "motor board never healthy (SYS_STATUS MOTOR_OUTPUTS)"
    ack = arm(conn)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    b0 = board.mark()
    drive(conn, 2.0)
    st = board.statuses(b0)
    assert st, board.text()
    last = st[-1]
    assert last["armed"] == 1 and abs(last["duty"] - THROTTLE) < 0.01, last
    assert last["speed"] > 0.2, last


def assert_fault_handled(conn, m0, board=None):
    """After a fault (since mark m0): reported, HOLD, disarmed, motor health cleared, arming refused."""
    txt = statustext_after(conn, m0, timeout=3, cond=lambda m: "Motor board lost" in m.text)
    assert txt is not None, "no STATUSTEXT about the lost motor board"
    assert txt.severity <= mavlink.MAV_SEVERITY_CRITICAL, txt
    hb = heartbeat_where(conn, lambda h: h.custom_mode == HOLD and not armed(h), timeout=3, since=m0)
    assert hb is not None, "vehicle did not switch to HOLD, disarmed"
    st = recv(conn, "SYS_STATUS", 3, cond=lambda s: not motor_healthy(s), since=m0)
    assert st is not None, "SYS_STATUS still reports the motor outputs healthy"
    assert st.onboard_control_sensors_present & MOTOR
    m1 = mark(conn)
    ack = arm(conn)
    assert ack is not None and ack.result != mavlink.MAV_RESULT_ACCEPTED, f"armed without a board: {ack}"
    pre = statustext_after(conn, m1, timeout=2, cond=lambda m: m.text.startswith("PreArm: motor board"))
    assert pre is not None, "no PreArm STATUSTEXT naming the motor board"


def assert_recovered(conn, board, m0):
    txt = statustext_after(conn, m0, timeout=6, cond=lambda m: "Motor board connected" in m.text)
    assert txt is not None, "no STATUSTEXT about the motor board coming back"
    assert wait_board_healthy(conn, timeout=3, since=m0) is not None
    # Recovery leaves the vehicle disarmed in HOLD: the operator re-arms.
    pump(conn, 0.3)
    hb = heartbeat_where(conn, lambda h: True, timeout=3)
    assert hb.custom_mode == HOLD and not armed(hb), hb
    ack = set_mode_cmd(conn, MANUAL)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    ack = arm(conn)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    b0 = board.mark()
    drive(conn, 1.5)
    last = board.statuses(b0)[-1]
    assert last["armed"] == 1 and abs(last["duty"] - THROTTLE) < 0.01, last


def test_run_records_the_loop_log_as_sitl_does(tmp_path, procs):
    # LOG_LOOP defaults to 1: the rover records every tick in
    # <state dir>/logs/loop-*.tplog, as SITL does (the paper's pipeline needs
    # logs from the real rover).
    board = SimBoard(tmp_path / "board.log")
    procs.append(board)
    state = tmp_path / "state"
    rover = Rover(board.path, state, tmp_path / "run.log")
    procs.append(rover)
    conn = rover.connect()
    assert wait_board_healthy(conn) is not None, rover.log_tail()
    pump(conn, 2.0)
    rover.stop()
    logs = sorted((state / "logs").glob("loop-*.tplog"))
    assert logs, f"no loop log in {state / 'logs'}:\n{rover.log_tail()}"
    out = subprocess.run([str(BIN), "log", "export", str(logs[-1]), "--csv"],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    rows = [l for l in out.stdout.splitlines()[1:] if l.strip()]
    # About 20 ticks a second for the 2 s (and more) that it ran.
    assert len(rows) >= 30, f"{len(rows)} rows"


def test_run_takes_everything_from_the_rover_file(tmp_path, procs):
    # `run --config rover.toml`: board port, links, state dir and log level
    # from one file, checked first by `config check`.
    board = SimBoard(tmp_path / "board.log")
    procs.append(board)
    port = free_tcp_port()
    state = tmp_path / "state"
    cfg = tmp_path / "rover.toml"
    cfg.write_text(f'board = "{board.path}"\nstate_dir = "{state}"\n\n'
                   f'[[link]]\nurl = "tcpin:127.0.0.1:{port}"\n\n[log]\nlevel = "debug"\n')
    check = subprocess.run([str(BIN), "config", "check", str(cfg)], capture_output=True, text=True, timeout=30)
    assert check.returncode == 0 and ": ok:" in check.stdout, check.stdout + check.stderr
    rover = Rover(None, None, tmp_path / "run.log", config=cfg, port=port)
    procs.append(rover)
    conn = rover.connect()
    assert wait_board_healthy(conn) is not None, rover.log_tail()
    rover.stop()
    assert (state / "params.parm").exists(), rover.log_tail()
    assert "DEBUG" in rover.log_tail(200000), "the file's log level was not applied"

    # A broken file: refused at once, with the line of each problem.
    bad = tmp_path / "bad.toml"
    bad.write_text(f'board = "{board.path}"\nstate_dir = "{state}"\n[[link]]\nurl = "tcpin:nowhere"\n')
    for cmd in (["config", "check", str(bad)], ["run", "--config", str(bad)]):
        out = subprocess.run([str(BIN), *cmd], capture_output=True, text=True, timeout=30)
        assert out.returncode != 0, cmd
        assert f"{bad}:4:7:" in out.stderr, out.stderr


def test_cable_pull_mid_drive_stops_motor_holds_reports_and_recovers(tmp_path, procs):
    board = SimBoard(tmp_path / "board.log")
    procs.append(board)
    rover = Rover(board.path, tmp_path / "state", tmp_path / "run.log")
    procs.append(rover)
    conn = rover.connect()
    arm_and_drive(conn, board)

    m0 = mark(conn)
    b0 = board.mark()
    board.command("disconnect")
    pulled = board.event_time("disconnect", since=b0)
    assert pulled is not None, board.text()
    drive(conn, 1.0)  # the operator keeps pushing the stick
    trip = board.wait_line(r"^EVENT t=([\d.]+) watchdog tripped.*duty=([\d.]+)", since=b0)
    assert trip is not None, board.text()
    cut = float(trip.group(1))
    assert cut - pulled <= TIMEOUT_S + 0.02, f"motor cut {cut - pulled:.3f} s after the cable pull"
    assert float(trip.group(2)) == 0.0
    after = [s for s in board.statuses(b0) if s["t"] > cut]
    assert after and all(s["duty"] == 0.0 and s["armed"] == 0 for s in after), after
    assert_fault_handled(conn, m0)

    m1 = mark(conn)
    board.command("connect")
    assert_recovered(conn, board, m1)
    # Nothing was corrupted, but the frames the board sent into the pulled
    # cable show up as sequence gaps, in the recent drop rate.
    s = recv(conn, "SYS_STATUS", 2)
    assert s.errors_comm == 0, s
    assert s.drop_rate_comm > 0, s


def test_telemetry_stall_is_a_fault(tmp_path, procs):
    board = SimBoard(tmp_path / "board.log")
    procs.append(board)
    rover = Rover(board.path, tmp_path / "state", tmp_path / "run.log")
    procs.append(rover)
    conn = rover.connect()
    arm_and_drive(conn, board)

    m0 = mark(conn)
    b0 = board.mark()
    board.command("stall")
    stalled = board.event_time("stall", since=b0)
    # The board still hears the autopilot, which now commands duty 0, disarmed.
    off = board.event_time("disarmed", since=b0, timeout=3)
    assert stalled is not None and off is not None, board.text()
    # Stale after 3 telemetry periods (0.15 s), noticed at the next fallback
    # tick (0.075 s), plus slack for a busy machine.
    assert off - stalled <= 0.15 + 0.075 + 0.15, f"motor off {off - stalled:.3f} s after the stall"
    assert_fault_handled(conn, m0)
    txt = statustext_after(conn, m0, timeout=1, cond=lambda m: "stale" in m.text)
    assert txt is not None, "the fault is not named"

    m1 = mark(conn)
    board.command("unstall")
    assert_recovered(conn, board, m1)


def test_board_process_dies_and_restarts_on_the_same_path(tmp_path, procs):
    link = tmp_path / "motorboard"
    board = SimBoard(tmp_path / "board.log", symlink=link)
    procs.append(board)
    rover = Rover(link, tmp_path / "state", tmp_path / "run.log")
    procs.append(rover)
    conn = rover.connect()
    arm_and_drive(conn, board)

    m0 = mark(conn)
    board.stop(sig=signal.SIGKILL)
    assert_fault_handled(conn, m0)

    m1 = mark(conn)
    board2 = SimBoard(tmp_path / "board2.log", "--instance", 1, symlink=link)
    procs.append(board2)
    assert_recovered(conn, board2, m1)


def test_line_errors_are_counted_and_tolerated(tmp_path, procs):
    # 3 % frame loss: a drop in every few seconds is near certain (the rate is a
    # 5 s window), three in a row (a stale-telemetry fault) very unlikely.
    board = SimBoard(tmp_path / "board.log", "--drop", 0.03, "--corrupt", 0.0005)
    procs.append(board)
    rover = Rover(board.path, tmp_path / "state", tmp_path / "run.log")
    procs.append(rover)
    conn = rover.connect()
    m0 = mark(conn)
    arm_and_drive(conn, board)
    drive(conn, 6.0)
    lost = [m for m in conn.history[m0:] if m.get_type() == "STATUSTEXT" and "Motor board lost" in m.text]
    assert not lost, [m.text for m in lost]
    s = recv(conn, "SYS_STATUS", 2)
    assert s is not None and motor_healthy(s)
    assert s.errors_comm > 0, s
    rates = [m.drop_rate_comm for m in conn.history[m0:] if m.get_type() == "SYS_STATUS"]
    assert max(rates) > 0 and max(rates) < 2000, rates  # c%: some, not most
    hb = heartbeat_where(conn, lambda h: True, timeout=2)
    assert armed(hb)


# --- a mission over the serial board ----------------------------------------

HOME = (22.3190, 87.3091, 40.0, 0.0)


def offset(north_m, east_m):
    lat = HOME[0] + north_m / 111_320.0
    lon = HOME[1] + east_m / (111_320.0 * math.cos(math.radians(HOME[0])))
    return lat, lon


def upload_mission(conn, points, timeout=10.0):
    """Home plus NAV_WAYPOINTs at `points` (lat, lon); True once MISSION_ACK ACCEPTED."""
    items = [(HOME[0], HOME[1])] + list(points)
    m0 = mark(conn)
    conn.mav.mission_count_send(conn.target_system, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    seen = m0
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        conn.recv_match(blocking=True, timeout=0.2)
        new = conn.history[seen:]
        seen = len(conn.history)
        for m in new:
            t = m.get_type()
            if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.seq < len(items):
                lat, lon = items[m.seq]
                conn.mav.mission_item_int_send(
                    conn.target_system, 1, m.seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                    int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, mavlink.MAV_MISSION_TYPE_MISSION)
            elif t == "MISSION_ACK" and m.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
                return m.type == mavlink.MAV_MISSION_ACCEPTED
    return False


def test_mission_with_a_cable_pull_on_the_way(tmp_path, procs):
    board = SimBoard(tmp_path / "board.log")
    procs.append(board)
    rover = Rover(board.path, tmp_path / "state", tmp_path / "run.log", home=HOME)
    procs.append(rover)
    conn = rover.connect()
    # This rover has no GNSS receiver: it navigates on wheel odometry.
    assert param_set(conn, "EK3_ENABLE", 0) is not None
    assert upload_mission(conn, [offset(12, 0), offset(24, 8)]), "mission upload failed"
    assert wait_board_healthy(conn) is not None
    ack = arm(conn)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    m0 = mark(conn)
    assert set_mode_cmd(conn, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
    wp1 = recv(conn, "STATUSTEXT", 30, since=m0, cond=lambda m: m.text == "Reached waypoint #1")
    assert wp1 is not None, "waypoint 1 not reached over the serial board"

    # On the way to waypoint 2, once the rover drives forward again (it
    # may still be braking out of the corner): pull the cable.
    deadline = time.monotonic() + 8.0
    while True:
        pump(conn, 0.1)
        b1 = board.mark()
        recent = board.statuses(max(0, b1 - 20))
        if recent and recent[-1]["duty"] > 0.05:
            break
        assert time.monotonic() < deadline, "not driving forward towards waypoint 2"
    m1 = mark(conn)
    board.command("disconnect")
    pulled = board.event_time("disconnect", since=b1)
    trip = board.wait_line(r"^EVENT t=([\d.]+) watchdog tripped", since=b1)
    assert pulled is not None and trip is not None, board.text()
    assert float(trip.group(1)) - pulled <= TIMEOUT_S + 0.02
    assert_fault_handled(conn, m1)
    done = [m for m in conn.history[m0:] if m.get_type() == "STATUSTEXT" and m.text == "Mission complete"]
    assert not done, "mission completed while the board was away"

    # Plug it back in, re-arm and carry on.
    m2 = mark(conn)
    board.command("connect")
    txt = statustext_after(conn, m2, timeout=6, cond=lambda m: "Motor board connected" in m.text)
    assert txt is not None
    ack = arm(conn)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert set_mode_cmd(conn, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
    done = recv(conn, "STATUSTEXT", 40, since=m2, cond=lambda m: m.text == "Mission complete")
    assert done is not None, "mission not completed after the board came back"
    reached = [m.text for m in conn.history[m2:] if m.get_type() == "STATUSTEXT" and m.text.startswith("Reached")]
    assert reached == ["Reached waypoint #2"], reached
