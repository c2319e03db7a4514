#!/usr/bin/env python3
"""End-to-end performance figures of `trikepilot sitl`, measured with a
pymavlink client over TCP loopback. Prints the figures; it is not a test.

    python3 benches/e2e_bench.py [--only max,mission,params,command,pacing,pacing-run,footprint]
                                 [--duration SECONDS] [--bin PATH] [--instance 40]

Sections:
  max        sitl --speedup MAX driving the 20 m square (repeated by a DO_JUMP)
             with a client attached: achieved speed-up
  mission    mission upload and download, 100 / 500 / 10,000 items
  params     full parameter download, PARAM_SET round trip
  command    COMMAND_LONG -> COMMAND_ACK round trip
  pacing     tick lateness and period error at --speedup 1, measured by the
             vehicle (`--pacing-log`): idle, with two busy-loop processes,
             and under a MAVLink flood
  pacing-run the same for `trikepilot run` against `trikepilot sim-board --pty`
             (the loop is clocked by the board's telemetry: lateness is from
             the telemetry's arrival to the tick), idle and with two busy loops
  footprint  resident memory and CPU share at --speedup 1 with two clients
             receiving the telemetry streams

Instances 40 and up are used (TCP 5760+10N), so that a SITL at instance 0 and
the end-to-end tests are not disturbed; `run` listens on the TCP port of
instance 46. `--duration` is the length of each
pacing and footprint measurement (default 60 s).
"""

import argparse
import multiprocessing
import os
import platform
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("all")
mav = mavutil.mavlink

REPO = Path(__file__).resolve().parents[1]
GCS_SYS, GCS_COMP = 255, 190
HOLD, AUTO = 4, 10


def load():
    return "load %.2f %.2f %.2f" % os.getloadavg()


def pct(values, q):
    v = sorted(values)
    if not v:
        return float("nan")
    k = min(len(v) - 1, max(0, int(round(q * (len(v) - 1)))))
    return v[k]


def ms(x):
    return "%.3f ms" % (x * 1e3)


# --------------------------------------------------------------------------
# SITL processes


class Sitl:
    def __init__(self, binary, instance, speedup, extra=()):
        self.instance = instance
        self.port = 5760 + 10 * instance
        self.dir = tempfile.mkdtemp(prefix="trikepilot-bench-")
        self.log_path = Path(self.dir) / "sitl.log"
        args = [str(binary), "sitl", "--instance", str(instance), "--state-dir", self.dir,
                "--wipe", "--speedup", str(speedup)] + list(extra)
        if port_accepts(self.port):
            sys.exit(f"TCP {self.port} is in use: stop whatever listens there (instance {instance})")
        self.log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=self.log, stderr=self.log,
                                     start_new_session=True)
        deadline = time.monotonic() + 20
        while not port_accepts(self.port):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                sys.exit("SITL did not start:\n" + self.log_path.read_text()[-3000:])
            time.sleep(0.02)

    @property
    def pid(self):
        return self.proc.pid

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()

    def log_text(self):
        return self.log_path.read_text(errors="replace")


def port_accepts(port):
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def connect(port):
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=GCS_SYS,
                                   source_component=GCS_COMP, dialect="all", retries=5)
    hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
    if hb is None:
        sys.exit("no HEARTBEAT from SITL")
    c.target_system = hb.get_srcSystem()
    c.target_component = 1
    return c


def recv(c, types, timeout=5.0, cond=lambda m: True):
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        m = c.recv_match(type=types, blocking=True, timeout=left)
        if m is not None and m.get_srcSystem() == c.target_system and cond(m):
            return m


def command(c, cmd, *params):
    p = list(params) + [0.0] * (7 - len(params))
    c.mav.command_long_send(c.target_system, 1, cmd, 0, *p)
    return recv(c, "COMMAND_ACK", cond=lambda m: m.command == cmd)


# --------------------------------------------------------------------------
# sitl --speedup MAX


def bench_max(binary, inst, seconds):
    square = (REPO / "missions" / "square_20m.waypoints").read_text().strip().splitlines()
    n = len(square) - 1
    # Drive the square again and again: DO_JUMP to item 1, for ever.
    square.append(f"{n}\t0\t2\t177\t1.000000\t-1.000000\t0.000000\t0.000000\t0.000000\t0.000000\t0.000000\t1")
    mission = Path(tempfile.mkdtemp(prefix="trikepilot-bench-")) / "square_loop.waypoints"
    mission.write_text("\n".join(square) + "\n")
    s = Sitl(binary, inst, "MAX", ["--mission", str(mission)])
    try:
        c = connect(s.port)
        ack = command(c, mav.MAV_CMD_DO_SET_MODE, 1, AUTO)
        assert ack is not None and ack.result == 0, f"AUTO refused: {ack}"
        for _ in range(50):
            ack = command(c, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if ack is not None and ack.result == 0:
                break
            time.sleep(0.05)
        assert ack is not None and ack.result == 0, f"arming refused: {ack}"
        samples = []
        reached = 0
        msgs = 0
        t_end = time.monotonic() + 1.0 + seconds
        while time.monotonic() < t_end:
            m = c.recv_match(blocking=True, timeout=1.0)
            if m is None:
                continue
            msgs += 1
            if m.get_type() == "STATUSTEXT" and "Reached waypoint" in m.text:
                reached += 1
            if m.get_type() in ("SYSTEM_TIME", "ATTITUDE", "GLOBAL_POSITION_INT"):
                samples.append((time.monotonic(), m.time_boot_ms / 1000.0))
        # Skip the first second (start-up, arming).
        t0 = samples[0][0] + 1.0
        steady = [x for x in samples if x[0] >= t0]
        (w0, b0), (w1, b1) = steady[0], steady[-1]
        speedup = (b1 - b0) / (w1 - w0)
        print(f"  sitl --speedup MAX, 20 m square looped, one pymavlink client: {speedup:,.0f}x "
              f"({b1 - b0:,.0f} s simulated in {w1 - w0:.1f} s wall; {reached} waypoints reached "
              f"(texts seen); client read {msgs / (seconds + 1):,.0f} msg/s) [{load()}]")
        c.close()
        return speedup
    finally:
        s.stop()


# --------------------------------------------------------------------------
# mission protocol


def mission_items(n, home):
    lat0, lon0 = home
    items = [(lat0, lon0)]
    for k in range(1, n):
        items.append((lat0 + (k // 100) * 1e-5, lon0 + (k % 100) * 1e-5))
    return items


def upload(c, items):
    t0 = time.perf_counter()
    c.mav.mission_count_send(c.target_system, 1, len(items), 0)
    while True:
        m = recv(c, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
        if m is None:
            raise RuntimeError("upload stalled")
        if m.get_type() == "MISSION_ACK":
            break
        lat, lon = items[m.seq]
        c.mav.mission_item_int_send(c.target_system, 1, m.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                    mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                    int(lat * 1e7), int(lon * 1e7), 0, 0)
    dt = time.perf_counter() - t0
    if m.type != 0:
        raise RuntimeError(f"upload refused: {m}")
    return dt


def download(c):
    t0 = time.perf_counter()
    c.mav.mission_request_list_send(c.target_system, 1, 0)
    cnt = recv(c, "MISSION_COUNT")
    for seq in range(cnt.count):
        c.mav.mission_request_int_send(c.target_system, 1, seq, 0)
        it = recv(c, "MISSION_ITEM_INT", cond=lambda m, s=seq: m.seq == s)
        if it is None:
            raise RuntimeError(f"no item {seq}")
    c.mav.mission_ack_send(c.target_system, 1, 0, 0)
    return time.perf_counter() - t0, cnt.count


def bench_mission(binary, inst):
    s = Sitl(binary, inst, 1)
    try:
        c = connect(s.port)
        home = (22.3190, 87.3091)
        out = {}
        for n in (100, 500, 10_000):
            items = mission_items(n, home)
            reps = 3 if n <= 500 else 1
            ups = [upload(c, items) for _ in range(reps)]
            downs = []
            for _ in range(reps):
                dt, count = download(c)
                assert count == n, (count, n)
                downs.append(dt)
            up, down = statistics.median(ups), statistics.median(downs)
            out[n] = (up, down)
            print(f"  mission {n:>6} items: upload {up * 1e3:8.1f} ms, download {down * 1e3:8.1f} ms "
                  f"(median of {reps}; {n / up:,.0f} / {n / down:,.0f} items/s) [{load()}]")
        c.close()
        return out
    finally:
        s.stop()


# --------------------------------------------------------------------------
# parameters and commands


def round_trips(n, once):
    """Wall time of `once(k)` for k in 0..n: one request and its answer each."""
    rts = []
    for k in range(n):
        t0 = time.perf_counter()
        once(k)
        rts.append(time.perf_counter() - t0)
    return rts


def bench_params(binary, inst):
    s = Sitl(binary, inst, 1)
    try:
        c = connect(s.port)
        times = []
        count = None
        for _ in range(5):
            t0 = time.perf_counter()
            c.mav.param_request_list_send(c.target_system, 1)
            seen = set()
            while count is None or len(seen) < count:
                m = recv(c, "PARAM_VALUE")
                if m is None:
                    raise RuntimeError("parameter download stalled")
                count = m.param_count
                seen.add(m.param_index)
            times.append(time.perf_counter() - t0)
        full = statistics.median(times)
        print(f"  full parameter download ({count} parameters): {ms(full)} (median of 5) [{load()}]")

        def set_once(k):
            v = 2.0 + 0.1 * (k % 2)
            c.mav.param_set_send(c.target_system, 1, b"CRUISE_SPEED", v, mav.MAV_PARAM_TYPE_REAL32)
            m = recv(c, "PARAM_VALUE", cond=lambda m: m.param_id == "CRUISE_SPEED")
            assert m is not None and abs(m.param_value - v) < 1e-6

        rts = round_trips(300, set_once)
        print(f"  PARAM_SET -> PARAM_VALUE round trip: median {ms(statistics.median(rts))}, "
              f"p99 {ms(pct(rts, 0.99))} (300 sets) [{load()}]")
        c.close()
        return full, statistics.median(rts)
    finally:
        s.stop()


def bench_command(binary, inst):
    s = Sitl(binary, inst, 1)
    try:
        c = connect(s.port)

        def command_once(_):
            ack = command(c, mav.MAV_CMD_DO_SET_MODE, 1, HOLD)
            assert ack is not None and ack.result == 0

        rts = round_trips(500, command_once)
        print(f"  COMMAND_LONG (DO_SET_MODE) -> COMMAND_ACK: median {ms(statistics.median(rts))}, "
              f"p99 {ms(pct(rts, 0.99))}, max {ms(max(rts))} (500 commands) [{load()}]")
        c.close()
        return rts
    finally:
        s.stop()


# --------------------------------------------------------------------------
# real-time pacing


def busy(stop):
    while not stop.is_set():
        pass


def flood(port, sysid, stop, counter):
    """Send MAVLink frames as fast as the vehicle takes them; drain the replies."""
    m = mav.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
    frames = []
    for k in range(64):
        frames.append(m.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(m))
        frames.append(m.param_request_read_encode(sysid, 1, b"", k % 80).pack(m))
        frames.append(m.command_long_encode(sysid, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, HOLD, 0, 0, 0, 0, 0).pack(m))
    blob = b"".join(frames)
    sock = socket.create_connection(("127.0.0.1", port))

    def drain():
        sock.settimeout(0.5)
        while not stop.is_set():
            try:
                if not sock.recv(1 << 16):
                    return
            except socket.timeout:
                pass
            except OSError:
                return

    threading.Thread(target=drain, daemon=True).start()
    while not stop.is_set():
        sock.sendall(blob)
        counter.value += len(frames)
    sock.close()


def pacing_line(text):
    lines = [ln for ln in text.splitlines() if "pacing: ticks=" in ln]
    if not lines:
        return None
    f = {}
    part = lines[-1].split("pacing: ", 1)[1]
    key = None
    for tok in part.split():
        k, _, v = tok.partition("=")
        if not v:
            key = k
            continue
        name = k if k in ("ticks", "behind") else f"{key}_{k}"
        f[name] = int(v)
    return f


def bench_pacing(binary, inst, seconds):
    results = {}
    for scenario in ("idle", "two busy loops", "MAVLink flood"):
        s = Sitl(binary, inst, 1, ["--pacing-log", str(seconds)])
        stop = multiprocessing.Event()
        procs = []
        counter = multiprocessing.Value("q", 0, lock=False)
        try:
            c = connect(s.port)
            if scenario == "two busy loops":
                procs = [multiprocessing.Process(target=busy, args=(stop,)) for _ in range(2)]
            elif scenario == "MAVLink flood":
                procs = [multiprocessing.Process(target=flood, args=(s.port, inst + 1, stop, counter))]
            for p in procs:
                p.start()
            t0 = time.monotonic()
            # Keep the attached client reading meanwhile.
            while time.monotonic() - t0 < seconds + 1.5:
                c.recv_match(blocking=True, timeout=0.2)
            f = pacing_line(s.log_text())
            elapsed = time.monotonic() - t0
        finally:
            stop.set()
            for p in procs:
                p.join(timeout=5)
                if p.is_alive():
                    p.kill()
            s.stop()
        if f is None:
            print(f"  pacing ({scenario}): no pacing line in the log")
            continue
        extra = ""
        if scenario == "MAVLink flood":
            extra = f"; flood {counter.value / elapsed:,.0f} frames/s sent"
        print(f"  pacing at --speedup 1, {scenario}, {seconds:g} s ({f['ticks']} ticks): "
              f"lateness p50 {f['late_us_p50']} us, p99 {f['late_us_p99']} us, max {f['late_us_max']} us; "
              f"period error p50 {f['period_err_us_p50']} us, p99 {f['period_err_us_p99']} us, "
              f"max {f['period_err_us_max']} us; ticks > 1 period late: {f['behind']}{extra} [{load()}]")
        results[scenario] = f
    return results


class RunOnBoard:
    """`trikepilot sim-board --pty` and `trikepilot run` on its terminal, with
    a fresh state directory and a TCP link on 5760+10N."""

    def __init__(self, binary, instance, extra=()):
        self.port = 5760 + 10 * instance
        self.dir = tempfile.mkdtemp(prefix="trikepilot-bench-")
        if port_accepts(self.port):
            sys.exit(f"TCP {self.port} is in use: stop whatever listens there (instance {instance})")
        self.board_out = Path(self.dir) / "sim-board.out"
        self.log_path = Path(self.dir) / "run.log"
        self.board_log = open(self.board_out, "wb")
        self.board = subprocess.Popen([str(binary), "sim-board", "--pty", "--instance", str(instance)],
                                      stdin=subprocess.PIPE, stdout=self.board_log,
                                      stderr=subprocess.DEVNULL, start_new_session=True)
        self.proc = None
        self.log = None
        pty = None
        deadline = time.monotonic() + 10
        while pty is None:
            for line in self.board_out.read_text(errors="replace").splitlines():
                if line.startswith("PTY "):
                    pty = line.split(" ", 1)[1].strip()
            if pty is None:
                if self.board.poll() is not None or time.monotonic() > deadline:
                    self.stop()
                    sys.exit("sim-board did not start")
                time.sleep(0.02)
        self.log = open(self.log_path, "wb")
        args = [str(binary), "run", "--board", pty, "--state-dir", str(Path(self.dir) / "state"),
                "--link", f"tcpin:127.0.0.1:{self.port}"] + list(extra)
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=self.log, stderr=self.log,
                                     start_new_session=True)
        deadline = time.monotonic() + 20
        while not port_accepts(self.port):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                sys.exit("run did not start:\n" + self.log_path.read_text()[-3000:])
            time.sleep(0.02)

    def stop(self):
        for p in (self.proc, self.board):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        for f in (self.log, self.board_log):
            if f is not None:
                f.close()

    def log_text(self):
        return self.log_path.read_text(errors="replace")


def bench_pacing_run(binary, inst, seconds):
    results = {}
    for scenario in ("idle", "two busy loops"):
        r = RunOnBoard(binary, inst, ["--pacing-log", str(seconds)])
        stop = multiprocessing.Event()
        procs = []
        try:
            c = connect(r.port)
            # The window starts when the board is connected (the telemetry
            # clocks the loop from then on).
            t0 = time.monotonic()
            while "motor board connected" not in r.log_text() and time.monotonic() - t0 < 10:
                c.recv_match(blocking=True, timeout=0.2)
            if scenario == "two busy loops":
                procs = [multiprocessing.Process(target=busy, args=(stop,)) for _ in range(2)]
            for p in procs:
                p.start()
            t0 = time.monotonic()
            f = None
            while f is None and time.monotonic() - t0 < seconds + 5:
                c.recv_match(blocking=True, timeout=0.2)
                f = pacing_line(r.log_text())
        finally:
            stop.set()
            for p in procs:
                p.join(timeout=5)
                if p.is_alive():
                    p.kill()
            r.stop()
        if f is None:
            print(f"  run pacing ({scenario}): no pacing line in the log")
            continue
        print(f"  pacing of run on sim-board --pty, {scenario}, {seconds:g} s ({f['ticks']} ticks): "
              f"lateness after the telemetry p50 {f['late_us_p50']} us, p99 {f['late_us_p99']} us, "
              f"max {f['late_us_max']} us; period error p50 {f['period_err_us_p50']} us, "
              f"p99 {f['period_err_us_p99']} us, max {f['period_err_us_max']} us; "
              f"ticks > 1 period late: {f['behind']} [{load()}]")
        results[scenario] = f
    return results


# --------------------------------------------------------------------------
# footprint


def proc_status(pid):
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        k, _, v = line.partition(":")
        out[k] = v.strip()
    return out


def cpu_seconds(pid):
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    # utime and stime are fields 14 and 15 (1-based) of the whole line.
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def stream_client(port, stop, counts, i):
    c = connect(port)
    while not stop.is_set():
        if c.recv_match(blocking=True, timeout=0.2) is not None:
            counts[i] += 1
    c.close()


def bench_footprint(binary, inst, seconds):
    s = Sitl(binary, inst, 1)
    stop = threading.Event()
    counts = [0, 0]
    threads = [threading.Thread(target=stream_client, args=(s.port, stop, counts, i)) for i in range(2)]
    try:
        for t in threads:
            t.start()
        time.sleep(3.0)
        c0, w0, n0 = cpu_seconds(s.pid), time.monotonic(), list(counts)
        time.sleep(seconds)
        c1, w1, n1 = cpu_seconds(s.pid), time.monotonic(), list(counts)
        st = proc_status(s.pid)
        share = (c1 - c0) / (w1 - w0) * 100
        rates = [(b - a) / (w1 - w0) for a, b in zip(n0, n1)]
        print(f"  footprint at --speedup 1, two streaming clients ({rates[0]:.0f} and {rates[1]:.0f} msg/s), "
              f"{seconds:g} s: RSS {st['VmRSS']} (peak {st['VmHWM']}; anonymous {st.get('RssAnon', '?')}, "
              f"file {st.get('RssFile', '?')}), CPU {share:.2f} % of a core, "
              f"{st['Threads']} threads [{load()}]")
        return st["VmRSS"], share
    finally:
        stop.set()
        for t in threads:
            t.join(timeout=5)
        s.stop()


# --------------------------------------------------------------------------


def machine():
    model = "?"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            model = line.split(":", 1)[1].strip()
            break
    return f"{os.cpu_count()} CPUs, {model}, Linux {platform.release()}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default=os.environ.get("TRIKEPILOT_BIN") or str(REPO / "target" / "release" / "trikepilot"))
    ap.add_argument("--only", default="max,mission,params,command,pacing,pacing-run,footprint")
    ap.add_argument("--duration", type=float, default=60.0,
                    help="seconds of each pacing scenario and of the footprint measurement")
    ap.add_argument("--max-seconds", type=float, default=10.0, help="wall seconds of the MAX run")
    ap.add_argument("--instance", type=int, default=40, help="first SITL instance to use (uses up to 7)")
    a = ap.parse_args()
    if not Path(a.bin).exists():
        sys.exit(f"no binary at {a.bin}: cargo build --release")
    only = set(a.only.split(","))
    print(f"trikepilot end-to-end benchmarks on {machine()} [{load()}]")
    if "max" in only:
        bench_max(a.bin, a.instance, a.max_seconds)
    if "mission" in only:
        bench_mission(a.bin, a.instance + 1)
    if "params" in only:
        bench_params(a.bin, a.instance + 2)
    if "command" in only:
        bench_command(a.bin, a.instance + 3)
    if "pacing" in only:
        bench_pacing(a.bin, a.instance + 4, a.duration)
    if "pacing-run" in only:
        bench_pacing_run(a.bin, a.instance + 6, a.duration)
    if "footprint" in only:
        bench_footprint(a.bin, a.instance + 5, a.duration)


if __name__ == "__main__":
    main()
