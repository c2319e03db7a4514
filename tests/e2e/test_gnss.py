"""The GNSS receiver end to end: `trikepilot sim-board --pty --gnss-pty`
serves the simulated board and a simulated u-blox receiver on the same
simulated rover, each on a pseudo-terminal; `trikepilot run --board …
--gnss …` finds the receiver (protocol and baud searched), reports its fix
in GPS_RAW_INT and SYS_STATUS, takes RTK corrections as GPS_RTCM_DATA from
pymavlink and writes them to the receiver, and survives the receiver's
cable being pulled and plugged back in under another device name (found
again through a stable symbolic link, as through /dev/serial/by-id/).
"""

import signal
import subprocess
import time
from pathlib import Path

from conftest import AUTO, BIN, mark, mavlink, port_accepts, recv, set_mode_cmd, statustext_after
from test_board import HOME, SimBoard, stopped_on_failure, arm, free_tcp_port, offset, procs, upload_mission, wait_board_healthy  # noqa: F401

GPS = mavlink.MAV_SYS_STATUS_SENSOR_GPS


class GnssRover:
    """`trikepilot run --board … --gnss … --link tcpin:…`."""

    def __init__(self, board_path, gnss_path, state_dir, log_path):
        self.port = free_tcp_port()
        self.log_path = Path(log_path)
        self.args = [str(BIN), "run", "--board", str(board_path), "--gnss", str(gnss_path),
                     "--link", f"tcpin:127.0.0.1:{self.port}", "--state-dir", str(state_dir),
                     "--home=" + ",".join(str(x) for x in HOME)]
        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(self.args, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                         start_new_session=True)
        with stopped_on_failure(self):
            deadline = time.monotonic() + 10
            while not port_accepts(self.port):
                assert self.proc.poll() is None, f"run exited with {self.proc.returncode}"
                assert time.monotonic() < deadline, "run not listening"
                time.sleep(0.05)

    def connect(self):
        from conftest import command_long, connect, wait_heartbeat
        conn = connect(self.port, target_system=1)
        assert wait_heartbeat(conn, timeout=5) is not None
        for msg in (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT):
            command_long(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg, 200000)
        return conn

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)


def crc24q(data):
    crc = 0
    for b in data:
        crc ^= b << 16
        for _ in range(8):
            crc <<= 1
            if crc & 0x1000000:
                crc ^= 0x1864CFB
    return crc & 0xFFFFFF


def rtcm3(payload):
    n = len(payload)
    frame = bytes([0xD3, (n >> 8) & 0x03, n & 0xFF]) + payload
    c = crc24q(frame)
    return frame + bytes([c >> 16, (c >> 8) & 0xFF, c & 0xFF])


class Rtk:
    """Sends one RTCM 3 message of 300 bytes as MAVProxy does: two
    GPS_RTCM_DATA fragments with one sequence id."""

    def __init__(self, conn):
        self.conn = conn
        self.seq = 0
        self.next = 0.0
        self.sent = 0

    def tick(self):
        if time.monotonic() < self.next:
            return
        self.next = time.monotonic() + 0.5
        msg = rtcm3(bytes((i * 7 + self.seq) & 0xFF for i in range(294)))
        assert len(msg) == 300
        chunks = [msg[:180], msg[180:]]
        for i, c in enumerate(chunks):
            flags = 1 | (i << 1) | ((self.seq & 0x1F) << 3)
            self.conn.mav.gps_rtcm_data_send(flags, len(c), c.ljust(180, b"\0"))
        self.seq += 1
        self.sent += 1


def wait(conn, rtk, pred, timeout):
    """Read for up to `timeout` s, sending corrections, until `pred(msg)`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rtk.tick()
        m = conn.recv_match(blocking=True, timeout=0.1)
        if m is not None and pred(m):
            return m
    return None


def fix_type_at_least(t):
    return lambda m: m.get_type() == "GPS_RAW_INT" and m.fix_type >= t


def gps_health(ok):
    return lambda m: m.get_type() == "SYS_STATUS" and bool(m.onboard_control_sensors_health & GPS) == ok


def text(t):
    return lambda m: m.get_type() == "STATUSTEXT" and t in m.text


def test_mission_with_rtk_and_a_receiver_pull(tmp_path, procs):  # noqa: F811
    link = tmp_path / "usb-u-blox_GNSS_receiver-if00"
    board = SimBoard(tmp_path / "board.log", "--gnss-pty", "--gnss-symlink", link,
                     "--home=" + ",".join(str(x) for x in HOME))
    procs.append(board)
    first = board.wait_line(r"^GNSS_PTY (\S+)$")
    assert first is not None, board.text()
    rover = GnssRover(board.path, link, tmp_path / "state", tmp_path / "run.log")
    procs.append(rover)
    conn = rover.connect()
    rtk = Rtk(conn)

    # Found at its baud (115200, after 9600), a 3D fix, healthy.
    assert wait(conn, rtk, fix_type_at_least(3), 15) is not None, "no 3D fix in GPS_RAW_INT"
    assert wait(conn, rtk, gps_health(True), 5) is not None, "SYS_STATUS GPS never healthy"
    # Corrections reach the receiver: RTK fixed.
    rtk_fix = wait(conn, rtk, fix_type_at_least(6), 10)
    assert rtk_fix is not None, "no RTK fix after GPS_RTCM_DATA"
    assert abs(rtk_fix.lat / 1e7 - HOME[0]) < 1e-4 and abs(rtk_fix.lon / 1e7 - HOME[1]) < 1e-4
    # The correction age travels in GPS_RTK (GPS_RAW_INT has no field for it):
    # the fix's time less the time of the corrections it used.
    rtk_status = wait(conn, rtk, lambda m: m.get_type() == "GPS_RTK", 5)
    assert rtk_status is not None, "no GPS_RTK with the correction age"
    raw = conn.messages["GPS_RAW_INT"]
    age_ms = raw.time_usec // 1000 - rtk_status.time_last_baseline_ms
    assert 0 <= age_ms <= 5000, f"correction age {age_ms} ms"

    assert upload_mission(conn, [offset(12, 0), offset(24, 8)]), "mission upload failed"
    assert wait_board_healthy(conn) is not None
    ack = arm(conn)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    m0 = mark(conn)
    assert set_mode_cmd(conn, AUTO).result == mavlink.MAV_RESULT_ACCEPTED
    assert wait(conn, rtk, text("Reached waypoint #1"), 30) is not None

    # Pull the receiver's cable on the way to waypoint 2: reported.
    b1 = board.mark()
    board.command("gnss-disconnect")
    assert wait(conn, rtk, text("GNSS: serial port closed"), 5) is not None, "pull not reported"
    assert wait(conn, rtk, gps_health(False), 3) is not None, "SYS_STATUS GPS still healthy"
    # Plugged back in: a new pseudo-terminal behind the same link (the
    # kernel may hand out the number just freed); found again.
    board.command("gnss-connect")
    again = board.wait_line(r"^GNSS_PTY (\S+)$", since=b1)
    assert again is not None, board.text()
    assert wait(conn, rtk, text("GNSS: fix"), 10) is not None, "receiver not found again"
    assert wait(conn, rtk, gps_health(True), 5) is not None
    assert wait(conn, rtk, fix_type_at_least(6), 10) is not None, "no RTK fix after the re-plug"
    done = wait(conn, rtk, text("Mission complete"), 40)
    assert done is not None, "mission not completed"
    # The receiver got the corrections (framed RTCM 3 with good CRCs).
    b2 = board.mark()
    board.command("gnss-status")
    st = board.wait_line(r"^GNSS_STATUS .*rtcm_messages=(\d+)", since=b2)
    assert st is not None and int(st.group(1)) >= 4, board.text()
    assert [m for m in conn.history[m0:] if m.get_type() == "STATUSTEXT" and m.text == "Reached waypoint #2"]


class UdpRtcm:
    """A base station's RTCM 3 stream into MAVProxy's DGPS module, over UDP
    as a local NTRIP client or base receiver would send it."""

    def __init__(self, port):
        import socket
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.addr = ("127.0.0.1", port)
        self.next = 0.0
        self.seq = 0

    def tick(self):
        if time.monotonic() < self.next:
            return
        self.next = time.monotonic() + 0.5
        self.sock.sendto(rtcm3(bytes((i * 5 + self.seq) & 0xFF for i in range(250))), self.addr)
        self.seq += 1


def test_mavproxy_dgps_module_brings_the_receiver_to_rtk(tmp_path, procs):  # noqa: F811
    # The path a MAVProxy user takes: `module load DGPS`, RTCM on its UDP
    # port, GPS_RTCM_DATA to the rover, written to the receiver: RTK fixed.
    from test_mavproxy import MavProxy
    link = tmp_path / "usb-u-blox_GNSS_receiver-if00"
    board = SimBoard(tmp_path / "board.log", "--gnss-pty", "--gnss-symlink", link,
                     "--home=" + ",".join(str(x) for x in HOME))
    procs.append(board)
    assert board.wait_line(r"^GNSS_PTY (\S+)$") is not None, board.text()
    rover = GnssRover(board.path, link, tmp_path / "state", tmp_path / "run.log")
    procs.append(rover)
    conn = rover.connect()
    idle = Rtk(conn)
    idle.next = float("inf")  # this client sends no corrections itself
    fix = wait(conn, idle, fix_type_at_least(3), 15)
    assert fix is not None and fix.fix_type < 5, "no plain 3D fix before corrections"
    mp = MavProxy(rover.port, tmp_path / "mavproxy")
    try:
        mp.send("module load DGPS")
        m = mp.expect(r"DGPS: Listening for RTCM packets on UDP://127\.0\.0\.1:(\d+)", 20)
        base = UdpRtcm(int(m.group(1)))
        rtk_fix = wait(conn, base, fix_type_at_least(6), 20)
        assert rtk_fix is not None, "no RTK fix from MAVProxy's corrections:\n" + mp.text()[-2000:]
    finally:
        mp.stop()
    b = board.mark()
    board.command("gnss-status")
    # Whole frames with good CRCs arrived: 256 bytes each (250 + framing).
    st = board.wait_line(r"^GNSS_STATUS .*rtcm_messages=(\d+) rtcm_bytes=(\d+)", since=b)
    assert st is not None and int(st.group(1)) >= 1, board.text()
    assert int(st.group(2)) == 256 * int(st.group(1)), st.group(0)
