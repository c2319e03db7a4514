"""MAVProxy, unmodified, scripted through its standard input against SITL.

MAVProxy reads commands from standard input when it is not started with
`--non-interactive`; everything it prints is collected and matched. What it
claims is then checked on the vehicle with a separate pymavlink link: the
parameter really changed, the mission really is the file, the vehicle really
drove it.
"""

import json
import math
import os
import re
import signal
import subprocess
import threading
import time

import pytest

from conftest import (
    AUTO, BIN, HOLD, MANUAL, REPO, armed, make_sitl, mavlink, param_set, param_value, recv, wait_mode,
)

INSTANCE = 10
SPEEDUP = 5
MISSIONS = sorted((REPO / "missions").glob("*.waypoints"))


class MavProxy:
    """One `mavproxy.py` process; its output collected line by line."""

    def __init__(self, port, workdir):
        workdir.mkdir(parents=True, exist_ok=True)
        home = workdir / "home"
        home.mkdir(exist_ok=True)
        # Its own HOME: no user start-up script or cached state is read.
        env = dict(os.environ, HOME=str(home))
        self.proc = subprocess.Popen(
            ["mavproxy.py", "--master", f"tcp:127.0.0.1:{port}", "--state-basedir", str(workdir)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            cwd=str(workdir),
            env=env,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        self.started = time.monotonic()
        self.lines = []
        self.times = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            with self._lock:
                self.lines.append(line.rstrip("\n"))
                self.times.append(time.monotonic())

    def time_of(self, pattern):
        """When the first line matching `pattern` was printed."""
        rx = re.compile(pattern)
        with self._lock:
            for line, t in zip(self.lines, self.times):
                if rx.search(line):
                    return t
        return None

    def last_time_of(self, pattern):
        """When the last line matching `pattern` was printed."""
        rx = re.compile(pattern)
        with self._lock:
            for line, t in zip(reversed(self.lines), reversed(self.times)):
                if rx.search(line):
                    return t
        return None

    def mark(self):
        with self._lock:
            return len(self.lines)

    def text(self, since=0):
        with self._lock:
            return "\n".join(self.lines[since:])

    def send(self, cmd):
        assert self.proc.poll() is None, f"MAVProxy exited:\n{self.text()}"
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern, timeout=10.0, since=0):
        """The first match of `pattern` in the output after `since`; fails on timeout."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            m = rx.search(self.text(since))
            if m:
                return m
            if time.monotonic() > deadline or self.proc.poll() is not None:
                pytest.fail(f"MAVProxy never printed /{pattern}/ within {timeout} s; it printed:\n{self.text(since)[-4000:]}")
            time.sleep(0.05)

    def command(self, cmd, pattern, timeout=10.0):
        m0 = self.mark()
        self.send(cmd)
        return self.expect(pattern, timeout, since=m0)

    def stop(self):
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=3)
            except (subprocess.TimeoutExpired, ProcessLookupError, PermissionError):
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            pass


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    s = make_sitl(tmp_path_factory.mktemp("mavproxy_sitl"), INSTANCE, speedup=SPEEDUP)
    s.start(wipe=True)
    yield s
    s.stop()


@pytest.fixture(scope="module")
def mavproxy(sitl, tmp_path_factory):
    mp = MavProxy(sitl.tcp_port, tmp_path_factory.mktemp("mavproxy"))
    yield mp
    mp.stop()


@pytest.fixture(scope="module")
def vehicle(sitl):
    """A pymavlink link to check what MAVProxy did."""
    c = sitl.connect()
    yield c
    sitl.close_conn(c)


def param_count():
    out = subprocess.run([str(BIN), "params", "metadata"], check=True, capture_output=True, text=True).stdout
    return sum(len(group) for name, group in json.loads(out).items() if name != "json")


def parm_entries(path):
    entries = {}
    for line in path.read_text().splitlines():
        body = line.split("#", 1)[0].strip()
        if body:
            name, value = re.split(r"[,\s]+", body)[:2]
            entries[name] = float(value)
    return entries


def test_full_parameter_fetch_set_and_load(mavproxy, vehicle):
    n = param_count()
    # It first asks for @PARAM/param.pck over MAVLink FTP; the NAK must send it
    # straight to PARAM_REQUEST_LIST, not through its retries.
    mavproxy.expect(rf"Received {n} parameters", timeout=30)
    # A fetch by the parameter protocol takes well under a second here; the
    # FTP attempt before it must not add its retries (seconds each).
    took = mavproxy.time_of(r"Received \d+ parameters") - mavproxy.time_of(r"Detected vehicle")
    assert took < 5, f"{took:.1f} s from connection to the full parameter list:\n{mavproxy.text()}"

    mavproxy.send("param set CRUISE_SPEED 1.5")
    deadline = time.monotonic() + 5
    while param_value(vehicle, "CRUISE_SPEED") != pytest.approx(1.5) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert param_value(vehicle, "CRUISE_SPEED") == pytest.approx(1.5)
    mavproxy.command("param show CRUISE_SPEED", r"CRUISE_SPEED\s+1\.5")

    parm = REPO / "params" / "example-rover.parm"
    mavproxy.command(f"param load {parm}", r"Loaded \d+ parameters from")
    expected = parm_entries(parm)
    assert expected
    deadline = time.monotonic() + 10
    while True:
        wrong = {k: (v, param_value(vehicle, k)) for k, v in expected.items()
                 if param_value(vehicle, k) != pytest.approx(v, rel=1e-6, abs=1e-6)}
        if not wrong or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert not wrong, f"not loaded (file value, vehicle value): {wrong}"

    # The generated metadata gives MAVProxy's `param help` our descriptions.
    mavproxy.send(f"param set_xml_filepath {REPO / 'params' / 'metadata.xml'}")
    m = mavproxy.command("param help CRUISE_SPEED", r"Default speed in AUTO, GUIDED and RTL")
    assert m
    mavproxy.command("param help VEL_KP", r"Range : 0 200")

    # Back to the defaults for the tests that share this vehicle (the example
    # rover's encoder resolution does not match the simulated board's).
    defaults = parm_entries(REPO / "params" / "defaults.parm")
    for k in expected:
        assert param_set(vehicle, k, defaults[k]) is not None, k
    assert param_value(vehicle, "ENC_CPR") == 2048 and param_value(vehicle, "FS_GCS_ENABLE") == 0


def wpl_rows(text):
    """Rows of a WPL file without the `current` column (that is the vehicle's state, not the file's)."""
    rows = []
    for line in text.splitlines()[1:]:
        if line.strip() and not line.startswith("#"):
            f = line.split("\t")
            rows.append(f[:1] + f[2:])
    return rows


@pytest.mark.parametrize("mission", MISSIONS, ids=[p.stem for p in MISSIONS])
def test_wp_load_list_and_save_give_the_file_back(mavproxy, vehicle, mission, tmp_path):
    mavproxy.expect(r"Received \d+ parameters", timeout=30)
    text = mission.read_text()
    n = len(wpl_rows(text))
    # MAVProxy prints a STATUSTEXT equal to the previous one only 2 s after
    # it; missions of the same length give the same "Mission received".
    last = mavproxy.last_time_of(r"Mission received")
    if last is not None:
        time.sleep(max(0.0, last + 2.2 - time.monotonic()))
    m0 = mavproxy.mark()
    mavproxy.send(f"wp load {mission}")
    mavproxy.expect(rf"Sent all {n} waypoints", since=m0)
    mavproxy.expect(r"MISSION_ACK: TYPE_MISSION: ACCEPTED", since=m0)
    mavproxy.expect(rf"Mission received: {n - 1} items", since=m0)
    mavproxy.command("wp list", rf"Requesting {n} waypoints")
    out = tmp_path / "saved.waypoints"
    mavproxy.command(f"wp save {out}", rf"Saved {n} waypoints to {re.escape(str(out))}")
    # What MAVProxy downloaded and wrote is the shipped file, digit for digit.
    assert wpl_rows(out.read_text()) == wpl_rows(text)


def test_mode_by_name_arm_and_drive_the_mission(mavproxy, vehicle, sitl):
    mavproxy.expect(r"Received \d+ parameters", timeout=30)
    square = REPO / "missions" / "square_20m.waypoints"
    mavproxy.command(f"wp load {square}", r"MISSION_ACK: TYPE_MISSION: ACCEPTED")

    mavproxy.command("mode HOLD", r"DO_SET_MODE: ACCEPTED")
    assert wait_mode(vehicle, HOLD, timeout=5) is not None
    mavproxy.command("mode AUTO", r"DO_SET_MODE: ACCEPTED")
    assert wait_mode(vehicle, AUTO, timeout=5) is not None

    m0 = mavproxy.mark()
    mavproxy.send("arm throttle")
    mavproxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", since=m0)
    hb = recv(vehicle, "HEARTBEAT", 5, cond=armed)
    assert hb is not None and hb.custom_mode == AUTO

    # 48 s of simulated driving at 5x; MAVProxy shows the vehicle's texts.
    for k in range(1, 5):
        mavproxy.expect(rf"Reached waypoint #{k}\b", timeout=40, since=m0)
    mavproxy.expect(r"Mission complete", timeout=20, since=m0)
    mc = recv(vehicle, "MISSION_CURRENT", 5, cond=lambda m: m.mission_state == mavlink.MISSION_STATE_COMPLETE)
    assert mc is not None
    pos = recv(vehicle, "GLOBAL_POSITION_INT", 5)
    # The square ends at home (within the waypoint radius and the coast to a stop).
    north = (pos.lat - 223190000) * 1e-7 * 111_320
    east = (pos.lon - 873091000) * 1e-7 * 111_320 * math.cos(math.radians(22.319))
    assert math.hypot(north, east) < 2.5, (north, east)

    mavproxy.command("disarm", r"COMPONENT_ARM_DISARM: ACCEPTED")
    assert recv(vehicle, "HEARTBEAT", 5, cond=lambda h: not armed(h)) is not None
    mavproxy.command("mode MANUAL", r"DO_SET_MODE: ACCEPTED")
    assert wait_mode(vehicle, MANUAL, timeout=5) is not None

    # Nothing alarming that is not true.
    everything = mavproxy.text()
    assert "fence breach" not in everything
    assert "Arming checks disabled" not in everything


def list_rows(text):
    """A fence or rally file's items as numbers (seq, frame, command, p1–p4, lat, lon, alt)."""
    rows = []
    for line in text.splitlines()[1:]:
        if line.strip():
            f = line.split()
            rows.append([float(v) for v in f[:1] + f[2:11]])
    return rows


@pytest.mark.parametrize("kind,count", [("fence", 10), ("rally", 2)])
def test_fence_and_rally_load_list_and_save(mavproxy, vehicle, kind, count, tmp_path):
    """MAVProxy's `fence` and `rally` modules load the lists `mission import`
    writes from the field-with-a-pond plan, list them back and save them."""
    mavproxy.expect(r"Received \d+ parameters", timeout=30)
    mission, fence, rally = tmp_path / "m.waypoints", tmp_path / "f.txt", tmp_path / "r.txt"
    r = subprocess.run([str(BIN), "mission", "import", str(REPO / "missions" / "field_with_pond.plan"),
                        "-o", str(mission), "--fence", str(fence), "--rally", str(rally)],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    path = fence if kind == "fence" else rally
    m0 = mavproxy.mark()
    mavproxy.send(f"{kind} load {path}")
    mavproxy.expect(rf"Loaded {count} {kind} items from", since=m0)
    mavproxy.expect(rf"MISSION_ACK: TYPE_{kind.upper()}: ACCEPTED", since=m0)
    mavproxy.command(f"{kind} list", rf"Requesting {count} {kind} items")
    out = tmp_path / f"saved.{kind}"
    time.sleep(1.0)
    mavproxy.command(f"{kind} save {out}", rf"Saved {count} {kind} items to {re.escape(str(out))}")
    got, want = list_rows(out.read_text()), list_rows(path.read_text())
    assert len(got) == len(want) == count
    for g, w in zip(got, want):
        assert g[:7] == pytest.approx(w[:7], abs=1e-5), (g, w)
        assert g[7:9] == pytest.approx(w[7:9], abs=2e-7), (g, w)
