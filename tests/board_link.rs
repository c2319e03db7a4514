//! The motor-board driver (`BoardLink`) against the simulated board
//! (`SimBoard`) over an in-memory byte pipe, in lockstep: handshake, Hello
//! retries, stale telemetry, the board's command watchdog, cable pull and
//! replug, board restart, version mismatch, line errors and latency; and
//! the autopilot's reaction (HOLD, disarm, refusal to arm, recovery).

use trikepilot::app::board::{control_tick, BoardPipe};
use trikepilot::board::{
    BoardLink, FaultInjection, LinkConfig, LinkState, LostReason, SimBoard, SimBoardConfig,
    ToBoard, ToBoardDecoder,
};
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::ParamStore;
use trikepilot::sim::{RoverSim, SimConfig};
use trikepilot::vehicle::{Autopilot, Mode};

const PERIOD: f64 = 0.05;

fn sim_board(cfg: SimBoardConfig) -> SimBoard {
    let params = ParamStore::new();
    let sim = RoverSim::new(SimConfig::from_params(&params)).expect("simulator");
    SimBoard::new(sim, cfg)
}

fn pipe_with(cfg: SimBoardConfig) -> BoardPipe {
    BoardPipe::new(
        BoardLink::new(LinkConfig::for_loop_period(PERIOD)),
        sim_board(cfg),
    )
}

/// The autopilot, its link and a simulated board, stepped in lockstep.
struct Rig {
    ap: Autopilot,
    pipe: BoardPipe,
    t: f64,
    texts: Vec<String>,
}

impl Rig {
    fn new(cfg: SimBoardConfig) -> Self {
        Rig {
            ap: Autopilot::new(ParamStore::new(), GeoPoint::new(22.3, 87.3, 40.0), 0.0),
            pipe: pipe_with(cfg),
            t: 0.0,
            texts: Vec::new(),
        }
    }

    fn tick(&mut self) {
        self.pipe.exchange(self.t, PERIOD);
        self.t += PERIOD;
        control_tick(&mut self.ap, &mut self.pipe.link, self.t);
        self.texts
            .extend(self.ap.drain_announcements().map(|a| a.to_string()));
    }

    /// Run for `secs`, refreshing the operator's sticks every tick.
    fn drive(&mut self, secs: f64, throttle: f64) {
        let n = (secs / PERIOD).round() as usize;
        for _ in 0..n {
            self.ap.operator_input(throttle, 0.0);
            self.tick();
        }
    }

    fn until(&mut self, max_s: f64, mut cond: impl FnMut(&Rig) -> bool) -> Option<f64> {
        let start = self.t;
        while self.t - start < max_s {
            self.ap.operator_input(0.3, 0.0);
            self.tick();
            if cond(self) {
                return Some(self.t - start);
            }
        }
        None
    }

    fn said(&self, needle: &str) -> bool {
        self.texts.iter().any(|t| t.contains(needle))
    }
}

/// Decode what the link sends during `f`.
fn sent_by_link(link: &mut BoardLink, times: impl Iterator<Item = f64>) -> Vec<(f64, ToBoard)> {
    let mut dec = ToBoardDecoder::new();
    let mut out = Vec::new();
    for t in times {
        if let Some(bytes) = link.poll_transmit(t) {
            for item in dec.push(&bytes) {
                let (_, msg) = item.expect("the link sends valid frames");
                out.push((t, msg));
            }
        }
    }
    out
}

#[test]
fn handshake_connects_and_becomes_healthy() {
    let mut p = pipe_with(SimBoardConfig::default());
    let mut t = 0.0;
    let mut healthy_at = None;
    for _ in 0..10 {
        p.exchange(t, PERIOD);
        t += PERIOD;
        p.link.set_drive(0.0, 0.0, false);
        if p.link.healthy() && healthy_at.is_none() {
            healthy_at = Some(t);
        }
    }
    // Hello → HelloAck in the first period; BOARD_RESET cleared in the second.
    let at = healthy_at.expect("never healthy");
    assert!(at <= 3.0 * PERIOD + 1e-9, "healthy only at {at} s");
    let info = p.link.board_info().expect("connected");
    assert_eq!(info.encoder_cpr, 2048);
    assert_eq!(info.cmd_timeout_ms, 250);
    assert_eq!(info.telemetry_rate_hz, 40);
    assert!(p.board.configured());
    assert!((p.board.cmd_timeout_s() - 0.25).abs() < 1e-9);
    assert!(p.board.fault_flags().is_empty());
    assert!(p.link.take_sample().is_some());
    let s = p.link.stats(t);
    assert_eq!(s.handshakes, 1);
    assert_eq!(s.losses, 0);
    assert_eq!(s.receive_errors(), 0);
}

#[test]
fn hello_is_retried_every_200_ms_and_nothing_else_is_sent() {
    let mut link = BoardLink::new(LinkConfig::default());
    link.set_drive(0.5, 0.0, true);
    let sent = sent_by_link(&mut link, (0..100).map(|i| f64::from(i) * 0.01));
    let hellos: Vec<f64> = sent
        .iter()
        .filter(|(_, m)| matches!(m, ToBoard::Hello(_)))
        .map(|(t, _)| *t)
        .collect();
    assert_eq!(
        sent.len(),
        hellos.len(),
        "only Hello before a HelloAck: {sent:?}"
    );
    assert_eq!(hellos.len(), 5, "{hellos:?}");
    for w in hellos.windows(2) {
        assert!((w[1] - w[0] - 0.2).abs() < 1e-6, "{hellos:?}");
    }
    assert_eq!(*link.state(), LinkState::Connecting);
    assert!(!link.healthy());
    assert_eq!(
        link.problem(),
        Some(trikepilot::board::link::LinkProblem::NotConnected)
    );
    assert!(link
        .problem()
        .is_some_and(|p| p.to_string() == "not connected (no answer to Hello)"));
}

#[test]
fn stale_telemetry_is_a_fault_and_drive_goes_to_zero() {
    let mut r = Rig::new(SimBoardConfig::default());
    r.tick();
    r.tick();
    r.ap.arm(false).expect("arms with a healthy board");
    r.drive(1.0, 0.5);
    assert!(r.pipe.board.duty_applied() > 0.4);
    let mut f = r.pipe.board.faults_injected();
    f.stall_telemetry = true;
    r.pipe.board.set_faults(f);
    let lost_after = r
        .until(1.0, |r| !r.pipe.link.healthy())
        .expect("stale telemetry not detected");
    // Three loop periods (150 ms; at least max(3 / 40 Hz, 100 ms)) plus
    // one tick of granularity.
    assert!(
        lost_after <= 3.0 * PERIOD + 2.0 * PERIOD + 1e-9,
        "{lost_after}"
    );
    assert!(matches!(
        r.pipe.link.state(),
        LinkState::Lost {
            reason: LostReason::TelemetryStale,
            ..
        }
    ));
    assert!(r.said("Motor board lost: telemetry stale"), "{:?}", r.texts);
    assert_eq!(r.ap.mode(), Mode::Hold);
    assert!(!r.ap.armed());
    // The board still hears us: the link now commands duty 0, disarmed.
    r.drive(0.2, 0.5);
    assert_eq!(r.pipe.board.duty_applied(), 0.0);
    assert!(!r.pipe.board.armed());
    let sent = sent_by_link(
        &mut r.pipe.link,
        (0..20).map(|i| 10.0 + f64::from(i) * 0.01),
    );
    assert!(sent.iter().all(|(_, m)| match m {
        ToBoard::Drive(d) => d.duty == 0.0 && !d.armed,
        _ => true,
    }));
}

#[test]
fn cable_pull_cuts_the_motor_within_one_timeout_holds_and_recovers() {
    let mut r = Rig::new(SimBoardConfig::default());
    r.tick();
    r.tick();
    r.ap.arm(false).expect("arm");
    r.drive(3.0, 0.5);
    assert!(r.pipe.board.armed());
    assert!(r.pipe.board.duty_applied() > 0.4);
    let speed_before = r.pipe.board.sim().truth().speed_mps;
    assert!(speed_before > 0.3, "{speed_before}");

    // Pull the cable.
    let pulled_at = r.t;
    let timeout = r.pipe.board.cmd_timeout_s();
    r.pipe.board.set_faults(FaultInjection {
        disconnected: true,
        ..FaultInjection::default()
    });
    let mut cut_at = None;
    for _ in 0..40 {
        r.drive(PERIOD, 0.5);
        if cut_at.is_none() && r.pipe.board.duty_applied() == 0.0 {
            // The board's own clock is the link's here (epoch 0).
            cut_at = Some(r.pipe.board.time_s());
        }
    }
    let cut_at = cut_at.expect("the board never cut the motor");
    assert!(
        cut_at - pulled_at <= timeout + 0.01,
        "motor cut {:.3} s after the pull, timeout {timeout} s",
        cut_at - pulled_at
    );
    assert!(!r.pipe.board.armed());
    assert!(r.pipe.board.stats().watchdog_trips >= 1);
    assert!(r.said("Motor board lost"), "{:?}", r.texts);
    assert_eq!(r.ap.mode(), Mode::Hold);
    assert!(!r.ap.armed());
    let refusal =
        r.ap.arm(false)
            .expect_err("must refuse to arm without the board");
    assert!(refusal.to_string().contains("motor board"), "{refusal}");
    // The link went back to the handshake after a second of silence.
    r.drive(1.0, 0.0);
    assert_eq!(*r.pipe.link.state(), LinkState::Connecting);

    // Plug it back in.
    r.texts.clear();
    r.pipe.board.set_faults(FaultInjection::default());
    let back = r
        .until(1.0, |r| r.pipe.link.healthy())
        .expect("no recovery after replug");
    assert!(back <= 0.5, "healthy {back} s after the replug");
    r.tick();
    assert!(r.said("Motor board connected"), "{:?}", r.texts);
    // Recovery leaves the vehicle disarmed in HOLD until the operator acts.
    assert_eq!(r.ap.mode(), Mode::Hold);
    assert!(!r.ap.armed());
    assert!(
        r.pipe.board.fault_flags().is_empty(),
        "WATCHDOG_TRIPPED cleared"
    );
    r.ap.set_mode(Mode::Manual).expect("manual");
    r.ap.arm(false).expect("arms again with the board back");
    r.drive(1.0, 0.5);
    assert!(r.pipe.board.armed());
    assert!(r.pipe.board.duty_applied() > 0.4);
    let s = r.pipe.link.stats(r.t);
    assert_eq!(s.losses, 1);
    assert_eq!(s.handshakes, 2);
}

#[test]
fn one_way_failure_is_caught_by_the_board_watchdog() {
    // Telemetry keeps flowing but nothing reaches the board: the board trips
    // its watchdog and reports it; the link treats that as a loss.
    let mut r = Rig::new(SimBoardConfig::default());
    r.tick();
    r.tick();
    r.ap.arm(false).expect("arm");
    r.drive(1.0, 0.5);
    let mut lost = false;
    for _ in 0..20 {
        // Throw away what the link sends; the board runs on.
        let _ = r.pipe.link.poll_transmit(r.t);
        r.pipe.exchange(r.t, PERIOD);
        r.t += PERIOD;
        control_tick(&mut r.ap, &mut r.pipe.link, r.t);
        r.texts
            .extend(r.ap.drain_announcements().map(|a| a.to_string()));
        if matches!(
            r.pipe.link.state(),
            LinkState::Connecting
                | LinkState::Lost {
                    reason: LostReason::WatchdogTripped,
                    ..
                }
        ) {
            lost = true;
        }
    }
    assert!(lost, "state {:?}", r.pipe.link.state());
    assert!(r.said("Motor board"), "{:?}", r.texts);
    assert!(!r.ap.armed());
    assert_eq!(r.pipe.board.duty_applied(), 0.0);
    assert!(r.pipe.link.stats(r.t).losses >= 1);
}

#[test]
fn board_restart_is_detected_and_encoder_counts_stay_continuous() {
    let mut r = Rig::new(SimBoardConfig::default());
    r.tick();
    r.tick();
    r.ap.arm(false).expect("arm");
    r.drive(2.0, 0.5);
    let before = r.ap.snapshot().left_distance_m;
    assert!(before > 0.5, "{before}");
    // The board browns out and comes back: counters and clock restart at 0.
    let t = r.t;
    r.pipe
        .replace_board(sim_board(SimBoardConfig::default()), t);
    r.until(1.0, |r| !r.pipe.link.healthy())
        .expect("restart not noticed");
    assert!(!r.ap.armed());
    r.until(1.0, |r| r.pipe.link.healthy())
        .expect("no re-handshake after the restart");
    let after = r.ap.snapshot().left_distance_m;
    // The odometry did not see the counters drop back to zero.
    assert!(
        (after - before).abs() < 0.2,
        "distance jumped from {before} to {after}"
    );
    assert_eq!(r.pipe.link.stats(r.t).handshakes, 2);
}

#[test]
fn version_mismatch_is_fatal_and_sends_no_drive() {
    let mut p = pipe_with(SimBoardConfig {
        protocol_version: 2,
        ..SimBoardConfig::default()
    });
    let mut t = 0.0;
    for _ in 0..60 {
        p.link.set_drive(0.5, 0.0, true);
        p.exchange(t, PERIOD);
        t += PERIOD;
    }
    match p.link.state() {
        LinkState::Incompatible { board_version, .. } => assert_eq!(*board_version, 2),
        s => panic!("state {s:?}"),
    }
    assert!(matches!(
        p.link.problem(),
        Some(trikepilot::board::link::LinkProblem::Incompatible { .. })
    ));
    assert!(p.link.problem().is_some_and(|s| s
        .to_string()
        .starts_with("protocol version mismatch: board 0x")));
    assert!(!p.board.configured());
    // Only Hellos (one per second after the mismatch): the board Nacks
    // nothing because it was sent nothing else.
    assert_eq!(p.board.stats().nacks_sent, 0);
    let sent = sent_by_link(&mut p.link, (0..300).map(|i| t + f64::from(i) * 0.01));
    assert!(sent.iter().all(|(_, m)| matches!(m, ToBoard::Hello(_))));
    assert!(sent.len() <= 3, "{}", sent.len());
}

#[test]
fn line_errors_are_counted_and_tolerated() {
    let mut r = Rig::new(SimBoardConfig {
        faults: FaultInjection {
            drop: 0.02,
            corrupt: 0.002,
            ..FaultInjection::default()
        },
        seed: 7,
        ..SimBoardConfig::default()
    });
    r.until(2.0, |r| r.pipe.link.healthy()).expect("connects");
    r.ap.arm(false).expect("arm");
    r.drive(30.0, 0.4);
    let s = r.pipe.link.stats(r.t);
    assert!(s.decoder.crc_errors > 0, "{s:?}");
    assert!(s.decoder.seq_gaps > s.decoder.crc_errors, "{s:?}");
    assert!(s.receive_errors() >= s.decoder.crc_errors);
    assert!(s.drop_rate > 0.02 && s.drop_rate < 0.2, "{}", s.drop_rate);
    assert_eq!(s.losses, 0, "{s:?}");
    assert!(r.ap.armed());
    let snap = r.ap.snapshot();
    assert!(snap.board.errors_comm > 0);
    assert!(
        snap.board.drop_rate_comm > 200,
        "{}",
        snap.board.drop_rate_comm
    );
}

#[test]
fn latency_and_round_trip_are_measured() {
    let mut r = Rig::new(SimBoardConfig::default());
    r.drive(5.0, 0.0);
    let s = r.pipe.link.stats(r.t);
    // In lockstep a command goes out at the start of a period and its echo
    // comes back at the end of it.
    let p50 = s.latency_p50_s.expect("command age");
    assert!((p50 - PERIOD).abs() < 1e-6, "{p50}");
    let rtt = s.rtt_p50_s.expect("round trip");
    assert!((rtt - PERIOD).abs() < 1e-6, "{rtt}");
    assert!(s.telemetry_age_s.is_some_and(|a| a < PERIOD));
}

#[test]
fn lockstep_is_deterministic() {
    let run = || {
        let mut r = Rig::new(SimBoardConfig {
            faults: FaultInjection {
                drop: 0.05,
                corrupt: 0.001,
                ..FaultInjection::default()
            },
            ..SimBoardConfig::default()
        });
        r.until(2.0, |r| r.pipe.link.healthy()).expect("connects");
        r.ap.arm(false).expect("arm");
        r.drive(10.0, 0.5);
        let s = r.ap.snapshot();
        (s.north_m, s.east_m, s.speed_mps, r.pipe.link.stats(r.t))
    };
    assert_eq!(run(), run());
}

#[test]
fn the_simulated_board_tells_when_its_next_telemetry_goes_out() {
    // `sim-board --pty` wakes for it, so that telemetry leaves on time.
    let mut p = pipe_with(SimBoardConfig::default());
    assert_eq!(p.board.next_telemetry_s(), None);
    let mut t = 0.0;
    for _ in 0..4 {
        p.exchange(t, PERIOD);
        t += PERIOD;
    }
    assert!(p.board.configured());
    let _ = p.board.take_output();
    for _ in 0..5 {
        let next = p.board.next_telemetry_s().expect("configured");
        assert!(next > p.board.time_s());
        p.board.advance_to(next - 1e-4);
        assert!(
            p.board.take_output().is_empty(),
            "telemetry before {next} s"
        );
        p.board.advance_to(next);
        assert!(
            !p.board.take_output().is_empty(),
            "no telemetry at {next} s"
        );
    }
}

/// The last complete Telemetry frame (with its delimiter) in `bytes`.
fn last_telemetry_frame(bytes: &[u8]) -> Option<Vec<u8>> {
    bytes
        .split_inclusive(|&b| b == trikepilot::board::DELIMITER)
        .rfind(|frame| {
            let mut dec = trikepilot::board::FromBoardDecoder::new();
            let is_telemetry = dec
                .push(frame)
                .any(|d| matches!(d, Ok((_, trikepilot::board::FromBoard::Telemetry(_)))));
            is_telemetry
        })
        .map(<[u8]>::to_vec)
}

#[test]
fn frozen_telemetry_is_stale_and_cuts_the_motor() {
    // A man in the middle (or a hung board firmware) repeats one Telemetry
    // frame: same sequence number, same board clock, same encoder counts.
    // It carries no news, so it must not keep the board "fresh".
    let mut r = Rig::new(SimBoardConfig::default());
    r.tick();
    r.tick();
    r.ap.arm(false).expect("arm");
    r.drive(1.0, 0.5);
    assert!(r.pipe.board.duty_applied() > 0.4);
    // Record one period of the board's output (the board's clock is the
    // link's here, epoch 0) and keep one Telemetry frame of it.
    if let Some(bytes) = r.pipe.link.poll_transmit(r.t) {
        r.pipe.board.on_bytes(&bytes);
    }
    r.pipe.board.advance_to(r.t + PERIOD);
    let frozen = last_telemetry_frame(&r.pipe.board.take_output()).expect("a telemetry frame");
    let frozen_at = r.t;
    let mut lost_at = None;
    for _ in 0..20 {
        r.t += PERIOD;
        r.pipe.link.on_bytes(r.t, &frozen);
        r.ap.operator_input(0.5, 0.0);
        control_tick(&mut r.ap, &mut r.pipe.link, r.t);
        r.texts
            .extend(r.ap.drain_announcements().map(|a| a.to_string()));
        if lost_at.is_none() && !r.pipe.link.healthy() {
            lost_at = Some(r.t);
        }
        // What the link sends goes nowhere (the man in the middle eats it).
        let _ = r.pipe.link.poll_transmit(r.t);
    }
    let lost_at = lost_at.expect("frozen telemetry taken as fresh");
    // The stale limit, max(3 / 40 Hz, 100 ms), plus one tick of granularity.
    assert!(
        lost_at - frozen_at <= 0.1 + 2.0 * PERIOD + 1e-9,
        "lost {:.3} s after the freeze",
        lost_at - frozen_at
    );
    assert!(r.said("Motor board lost: telemetry stale"), "{:?}", r.texts);
    assert!(!r.ap.armed());
    assert_eq!(r.ap.mode(), Mode::Hold);
    let sent = sent_by_link(&mut r.pipe.link, (0..20).map(|i| r.t + f64::from(i) * 0.01));
    assert!(sent.iter().all(|(_, m)| match m {
        ToBoard::Drive(d) => d.duty == 0.0 && !d.armed,
        _ => true,
    }));
}

/// A board-side frame with the sequence number `seq`, as a board (or a man
/// in the middle) would put it on the line.
fn board_frame(msg: &trikepilot::board::FromBoard, seq: u16) -> Vec<u8> {
    trikepilot::board::encode(msg, seq)
}

#[test]
fn a_nack_not_configured_holds_disarms_and_stays_disarmed() {
    // The board says it is not configured (it restarted, or someone on the
    // line says so): the driver re-handshakes within a period, but the
    // vehicle must not drive on as if nothing happened.
    use trikepilot::board::{FromBoard, Nack, NackReason};
    let mut r = Rig::new(SimBoardConfig::default());
    r.tick();
    r.tick();
    r.ap.arm(false).expect("arm");
    r.drive(1.0, 0.5);
    assert!(r.pipe.board.armed());
    assert!(r.pipe.board.duty_applied() > 0.4);
    r.texts.clear();
    let nack = FromBoard::Nack(Nack {
        rejected_seq: 0,
        rejected_type: 0x02,
        reason: NackReason::NotConfigured,
    });
    r.pipe.link.on_bytes(r.t, &board_frame(&nack, 40_000));
    r.drive(PERIOD, 0.5);
    assert!(r.said("Motor board lost: board restarted"), "{:?}", r.texts);
    assert!(!r.ap.armed());
    assert_eq!(r.ap.mode(), Mode::Hold);
    // The link is back in a few periods; the vehicle stays disarmed and the
    // board is never armed again without the operator.
    let mut board_armed = false;
    for _ in 0..40 {
        r.drive(PERIOD, 0.5);
        board_armed |= r.pipe.board.armed() || r.pipe.board.duty_applied() != 0.0;
    }
    assert!(r.pipe.link.healthy(), "{:?}", r.pipe.link.state());
    assert!(!r.ap.armed());
    assert_eq!(r.ap.mode(), Mode::Hold);
    assert!(!board_armed, "the board was armed again by itself");
    assert_eq!(r.pipe.link.stats(r.t).losses, 1);
}

/// The sensor extension: a board with a gyro and a Hall speed sends them
/// once the Drive asks (the link asks because HelloAck says the board has
/// them); a board without them (an old one) still connects and drives, its
/// samples carrying neither.
#[test]
fn the_sensor_extension_is_asked_for_and_old_boards_still_work() {
    use trikepilot::board::Capabilities;
    let with = SimBoardConfig::from_params(&ParamStore::new());
    assert!(with.capabilities.contains(Capabilities::HAS_YAW_GYRO));
    assert!(with.capabilities.contains(Capabilities::HAS_DRIVE_SPEED));
    let old = SimBoardConfig::default();
    assert!(!old.capabilities.contains(Capabilities::HAS_YAW_GYRO));
    for (cfg, extended) in [(with, true), (old, false)] {
        let mut rig = Rig::new(cfg);
        rig.drive(1.0, 0.0);
        assert!(rig.pipe.link.healthy());
        let mut last = None;
        for _ in 0..40 {
            rig.pipe.exchange(rig.t, PERIOD);
            rig.t += PERIOD;
            rig.pipe.link.set_drive(0.3, 0.2, true);
            if let Some(s) = rig.pipe.link.take_sample() {
                last = Some(s);
            }
        }
        let s = last.expect("samples");
        assert_eq!(s.yaw_rate_rad_s.is_some(), extended, "{s:?}");
        assert_eq!(s.drive_wheel_rad_s.is_some(), extended, "{s:?}");
        assert!(s.left_counts > 0, "it drove: {s:?}");
        if extended {
            // Turning left at speed: a positive (counter-clockwise) rate
            // beside the turn-on bias, and a wheel turning forwards.
            assert!(s.yaw_rate_rad_s.unwrap_or(0.0) > 0.05, "{s:?}");
            assert!(s.drive_wheel_rad_s.unwrap_or(0.0) > 1.0, "{s:?}");
            assert!((19.0..45.0).contains(&s.imu_temp_c.unwrap_or(0.0)));
        }
        assert_eq!(rig.pipe.link.stats(rig.t).receive_errors(), 0);
    }
}
