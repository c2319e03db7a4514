#![allow(deprecated)]
//! Telemetry keeps simulated time at every speed-up: streams, heartbeats
//! and answers counted per link over simulated time, with a ground
//! station's wall clock running at 1 / speed-up of it (as SITL's links
//! see it). Below a link's budget every message goes out exactly as asked;
//! above it every stream of the link is thinned by the same factor, the
//! heartbeat last, once announced, and MESSAGE_INTERVAL says so.
//!
//! MAX is modelled as a speed-up of 20,000 (what `sitl --speedup MAX`
//! reaches on a quiet client, `docs/performance.md`).

mod common;

use common::{Rig, GCS};
use trikepilot::gcs::budget::DEFAULT_BUDGET_MSGS_PER_S;
use trikepilot::gcs::mav::*;
use trikepilot::gcs::server::Dest;
use trikepilot::params::ParamStore;
use MavCmd::*;

const MAX: f64 = 20_000.0;

/// A vehicle at rest with a ground station on link 0 whose wall clock
/// runs at 1 / `speedup` of vehicle time.
fn vehicle(speedup: f64) -> Rig {
    let mut r = Rig::new(ParamStore::new());
    r.disk_always_succeeds = true;
    r.speedup = Some(speedup);
    r.run(2.0);
    assert!(r.v.autopilot().board_healthy(), "board connects in 2 s");
    r.complete(true);
    r
}

fn name(m: &MavMessage) -> &'static str {
    use mavlink::Message;
    m.message_name()
}

/// What link `link` received since `mark` (index into `r.got`): each
/// message with the vehicle time it was sent.
fn on_link(r: &Rig, mark: usize, link: usize) -> Vec<(f64, MavMessage)> {
    r.got[mark..]
        .iter()
        .filter(|s| match s.dest {
            Dest::All => true,
            Dest::Link(l) => l == link,
            Dest::AllExcept(l) => l != link,
        })
        .map(|s| (s.time_s, s.msg.clone()))
        .collect()
}

fn count(msgs: &[(f64, MavMessage)], what: &str) -> usize {
    msgs.iter().filter(|(_, m)| name(m) == what).count()
}

/// Streams of the default set that flow at rest, with their rates (Hz).
const DEFAULTS: [(&str, f64); 7] = [
    ("HEARTBEAT", 1.0),
    ("SYS_STATUS", 1.0),
    ("SYSTEM_TIME", 1.0),
    ("ATTITUDE", 4.0),
    ("GLOBAL_POSITION_INT", 4.0),
    ("VFR_HUD", 4.0),
    ("SERVO_OUTPUT_RAW", 2.0),
];

/// Within one message of `span_s × rate`.
fn exact(n: usize, span_s: f64, rate_hz: f64) -> bool {
    (n as f64 - span_s * rate_hz).abs() <= 1.0
}

#[test]
fn default_streams_are_exact_on_simulated_time_up_to_100x() {
    for speedup in [1.0, 10.0, 100.0] {
        let mut r = vehicle(speedup);
        let m0 = r.mark();
        r.run(60.0);
        let got = on_link(&r, m0, 0);
        for (what, hz) in DEFAULTS {
            let n = count(&got, what);
            assert!(
                exact(n, 60.0, hz),
                "{speedup}×: {what} {n} in 60 s, expected {}",
                60.0 * hz
            );
        }
        assert!(
            !got.iter()
                .any(|(_, m)| matches!(m, MavMessage::STATUSTEXT(t) if common::text_of(t).contains("thinned"))),
            "{speedup}×: nothing is thinned below the budget"
        );
    }
}

#[test]
fn heartbeats_are_one_simulated_second_apart_at_10x_and_100x() {
    for speedup in [10.0, 100.0] {
        let mut r = vehicle(speedup);
        let m0 = r.mark();
        r.run(60.0);
        let stamps: Vec<f64> = on_link(&r, m0, 0)
            .into_iter()
            .filter(|(_, m)| matches!(m, MavMessage::HEARTBEAT(_)))
            .map(|(t, _)| t)
            .collect();
        assert!(exact(stamps.len(), 60.0, 1.0), "{speedup}×: {stamps:?}");
        for w in stamps.windows(2) {
            let gap = w[1] - w[0];
            assert!((gap - 1.0).abs() < 1e-6, "{speedup}×: gap {gap} s");
        }
    }
}

fn set_interval(r: &mut Rig, link: usize, id: u32, interval_us: f32) {
    let m0 = r.mark();
    r.send_from(
        link,
        GCS.0,
        GCS.1,
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            command: MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: id as f32,
            param2: interval_us,
            ..Default::default()
        }),
    );
    let acked = on_link(r, m0, link).iter().any(|(_, m)| {
        matches!(m, MavMessage::COMMAND_ACK(a) if a.command == MAV_CMD_SET_MESSAGE_INTERVAL
            && a.result == MavResult::MAV_RESULT_ACCEPTED)
    });
    assert!(
        acked,
        "SET_MESSAGE_INTERVAL {id} {interval_us} on link {link}"
    );
}

fn get_interval(r: &mut Rig, link: usize, id: u32) -> i32 {
    let m0 = r.mark();
    r.send_from(
        link,
        GCS.0,
        GCS.1,
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: 1,
            command: MAV_CMD_GET_MESSAGE_INTERVAL,
            param1: id as f32,
            ..Default::default()
        }),
    );
    on_link(r, m0, link)
        .into_iter()
        .find_map(|(_, m)| match m {
            MavMessage::MESSAGE_INTERVAL(i) if u32::from(i.message_id) == id => Some(i.interval_us),
            _ => None,
        })
        .expect("MESSAGE_INTERVAL")
}

#[test]
fn ten_hz_and_twenty_hz_requests_are_exact_at_10x() {
    // The loop runs at 20 Hz (LOOP_PERIOD 0.05 s): a 50 Hz request goes out
    // once a tick, and MESSAGE_INTERVAL says so.
    let mut r = vehicle(10.0);
    set_interval(&mut r, 0, 33, 100_000.0); // GLOBAL_POSITION_INT 10 Hz
    set_interval(&mut r, 0, 164, 100_000.0); // SIMSTATE 10 Hz
    set_interval(&mut r, 0, 74, 20_000.0); // VFR_HUD 50 Hz asked
    r.run(1.0);
    let m0 = r.mark();
    r.run(60.0);
    let got = on_link(&r, m0, 0);
    for (what, hz) in [
        ("GLOBAL_POSITION_INT", 10.0),
        ("SIMSTATE", 10.0),
        ("VFR_HUD", 20.0),
        ("ATTITUDE", 4.0),
        ("HEARTBEAT", 1.0),
    ] {
        let n = count(&got, what);
        assert!(exact(n, 60.0, hz), "{what}: {n} in 60 s at {hz} Hz");
    }
    assert_eq!(get_interval(&mut r, 0, 33), 100_000);
    assert_eq!(get_interval(&mut r, 0, 74), 50_000, "once a tick");
}

#[test]
fn ten_streams_at_the_loop_rate_fit_the_budget_at_10x() {
    let mut r = vehicle(10.0);
    let ids = [1u32, 2, 24, 30, 32, 33, 36, 62, 74, 164];
    for id in ids {
        set_interval(&mut r, 0, id, 20_000.0);
    }
    r.run(1.0);
    let m0 = r.mark();
    r.run(60.0);
    let got = on_link(&r, m0, 0);
    for what in [
        "SYS_STATUS",
        "SYSTEM_TIME",
        "GPS_RAW_INT",
        "ATTITUDE",
        "LOCAL_POSITION_NED",
        "GLOBAL_POSITION_INT",
        "SERVO_OUTPUT_RAW",
        "NAV_CONTROLLER_OUTPUT",
        "VFR_HUD",
        "SIMSTATE",
    ] {
        let n = count(&got, what);
        assert!(exact(n, 60.0, 20.0), "{what}: {n} in 60 s");
    }
}

#[test]
fn two_clients_each_get_their_own_rates() {
    let mut r = vehicle(10.0);
    r.v.link_up(1, false);
    set_interval(&mut r, 0, 30, 100_000.0); // link 0: ATTITUDE 10 Hz
    set_interval(&mut r, 1, 30, 1_000_000.0); // link 1: ATTITUDE 1 Hz
    r.run(1.0);
    let m0 = r.mark();
    r.run(60.0);
    let a = on_link(&r, m0, 0);
    let b = on_link(&r, m0, 1);
    assert!(
        exact(count(&a, "ATTITUDE"), 60.0, 10.0),
        "{}",
        count(&a, "ATTITUDE")
    );
    assert!(
        exact(count(&b, "ATTITUDE"), 60.0, 1.0),
        "{}",
        count(&b, "ATTITUDE")
    );
    for l in [&a, &b] {
        assert!(
            exact(count(l, "HEARTBEAT"), 60.0, 1.0),
            "{}",
            count(l, "HEARTBEAT")
        );
        assert!(exact(count(l, "VFR_HUD"), 60.0, 4.0));
    }
}

/// Counts per stream on link 0 over `span_s` of simulated time after a
/// warm-up, at `speedup`.
fn thinned_counts(speedup: f64, warm_up_s: f64, span_s: f64) -> (Rig, Vec<(f64, MavMessage)>) {
    let mut r = vehicle(speedup);
    r.run(warm_up_s);
    let m0 = r.mark();
    r.run(span_s);
    let got = on_link(&r, m0, 0);
    (r, got)
}

#[test]
fn above_the_budget_every_stream_is_thinned_by_the_same_factor() {
    for (speedup, warm_up_s, span_s) in [(1000.0, 60.0, 600.0), (MAX, 400.0, 6000.0)] {
        let (mut r, got) = thinned_counts(speedup, warm_up_s, span_s);
        let keep = r.v.link_budget(0).expect("link 0").stream_keep();
        assert!(keep < 1.0, "{speedup}×: thinned ({keep})");
        // Every stream keeps the same fraction of what was asked: the
        // ratios stay (4 Hz streams four times the 1 Hz ones).
        let fractions: Vec<f64> = DEFAULTS[1..]
            .iter()
            .map(|(what, hz)| count(&got, what) as f64 / (span_s * hz))
            .collect();
        for (f, (what, _)) in fractions.iter().zip(&DEFAULTS[1..]) {
            assert!(
                (f - keep).abs() <= keep * 0.1 + 1.0 / span_s,
                "{speedup}×: {what} kept {f:.4}, the link {keep:.4}"
            );
        }
        // The whole stays within the budget per wall second.
        let wall_s = span_s / speedup;
        let total = got.len() as f64;
        assert!(
            total <= DEFAULT_BUDGET_MSGS_PER_S * wall_s * 1.05 + 50.0,
            "{speedup}×: {total} messages in {wall_s} s of wall time"
        );
        // The heartbeat is thinned last: whole at 1,000×, and at MAX still
        // far more often than any stream; simulated time keeps advancing.
        let heartbeats = count(&got, "HEARTBEAT") as f64 / span_s;
        if speedup <= 1000.0 {
            assert!(exact(count(&got, "HEARTBEAT"), span_s, 1.0), "{heartbeats}");
        } else {
            assert!(heartbeats > 10.0 * keep, "{heartbeats} vs {keep}");
            let stamps: Vec<u32> = got
                .iter()
                .filter_map(|(_, m)| match m {
                    MavMessage::SYSTEM_TIME(s) => Some(s.time_boot_ms),
                    _ => None,
                })
                .collect();
            assert!(stamps.len() >= 2 && stamps.windows(2).all(|w| w[1] > w[0]));
        }
        // Announced once on the link, and MESSAGE_INTERVAL says what is
        // really sent.
        let texts: Vec<String> = r.got[..]
            .iter()
            .filter_map(|s| match &s.msg {
                MavMessage::STATUSTEXT(t) => Some(common::text_of(t)),
                _ => None,
            })
            .filter(|t| t.contains("Telemetry thinned"))
            .collect();
        assert_eq!(texts.len(), 1, "{speedup}×: {texts:?}");
        let interval = get_interval(&mut r, 0, 30);
        let keep = r.v.link_budget(0).expect("link 0").stream_keep();
        let expected = 250_000.0 / keep;
        assert!(
            (f64::from(interval) - expected).abs() <= expected * 0.01 + 1.0,
            "{speedup}×: ATTITUDE interval {interval} µs, expected {expected:.0}"
        );
    }
}

#[test]
fn answers_are_never_thinned() {
    let mut r = vehicle(MAX);
    r.run(600.0);
    assert!(r.v.link_budget(0).expect("link 0").stream_keep() < 0.05);
    for i in 0..20 {
        let m0 = r.mark();
        let v = r.set_param("CRUISE_SPEED", 1.0 + 0.05 * i as f32);
        assert!(v.is_some(), "PARAM_SET {i} echoed");
        let m1 = r.mark();
        r.command(MAV_CMD_REQUEST_MESSAGE, [148.0, 0.0, 0.0]);
        let got = on_link(&r, m1, 0);
        assert!(
            got.iter()
                .any(|(_, m)| matches!(m, MavMessage::AUTOPILOT_VERSION(_))),
            "REQUEST_MESSAGE {i} answered"
        );
        assert!(
            got.iter()
                .any(|(_, m)| matches!(m, MavMessage::COMMAND_ACK(_))),
            "COMMAND_ACK {i}"
        );
        let _ = m0;
    }
}

#[test]
fn a_slow_radio_gets_a_small_budget() {
    let mut r = vehicle(1.0);
    // 20 messages a second for a link that asks 38 of them.
    r.v.set_link_budget(0, 20.0);
    r.run(5.0);
    let m0 = r.mark();
    r.run(60.0);
    let got = on_link(&r, m0, 0);
    let per_s = got
        .iter()
        .filter(|(_, m)| !matches!(m, MavMessage::STATUSTEXT(_)))
        .count() as f64
        / 60.0;
    assert!(per_s <= 20.5, "{per_s} a second");
    assert!(exact(count(&got, "HEARTBEAT"), 60.0, 1.0));
    let att = count(&got, "ATTITUDE") as f64;
    let sys = count(&got, "SYS_STATUS") as f64;
    assert!((att / sys - 4.0).abs() < 0.5, "ratios kept: {att} / {sys}");
}
