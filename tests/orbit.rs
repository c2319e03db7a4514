#![allow(deprecated)]
//! Issue 15 item 1, the field failure, on the whole vehicle endpoint on
//! virtual time (the simulated board and GNSS receiver in memory, MAVLink
//! frames from a ground station): GUIDED, `MAV_CMD_DO_CHANGE_SPEED` 3 m/s,
//! HOLD, then a mission whose first waypoint is 8 m north (home, wp1 8 m N,
//! wp2 8 m N + 8 m E, DO_JUMP back to 1 once, wp3 8 m E) in AUTO. The rover
//! used to circle wp1 for minutes; every waypoint must now be reached or
//! passed within a bounded time, and the mission complete.

use trikepilot::app::board::SimBackend;
use trikepilot::endpoint::VehicleEndpoint;
use trikepilot::gcs::frame::{encode, FrameParser};
use trikepilot::gcs::mav::*;
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::ParamStore;

const HOME: GeoPoint = GeoPoint {
    lat_deg: 22.319,
    lon_deg: 87.3091,
    alt_m: 40.0,
};

/// ArduPilot Rover's custom mode numbers.
const HOLD: f32 = 4.0;
const AUTO: f32 = 10.0;
const GUIDED: f32 = 15.0;

struct Rig {
    v: VehicleEndpoint,
    board: SimBackend,
    t: f64,
    seq: u8,
    parser: FrameParser,
    /// Status texts with the time they were sent.
    texts: Vec<(f64, String)>,
}

impl Rig {
    /// The rover at home facing `heading_rad` (clockwise from North).
    fn new(params: ParamStore, heading_rad: f64) -> Self {
        let board = SimBackend::boot(&params, heading_rad, 0.0).expect("sim");
        let mut v = VehicleEndpoint::new(params, HOME, heading_rad, 1_700_000_000_000_000);
        v.link_up(0, false);
        Rig {
            v,
            board,
            t: 0.0,
            seq: 0,
            parser: FrameParser::new(),
            texts: Vec::new(),
        }
    }

    fn send(&mut self, msg: MavMessage) {
        let h = mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut frames = Vec::new();
        FrameParser::new().push(&encode(h, &msg), &mut frames);
        for f in frames {
            self.v.handle_link_frame(self.t, 0, f);
        }
        self.v.respond(self.t);
        self.collect();
    }

    /// Keep the status texts; every disk write succeeds.
    fn collect(&mut self) {
        while let Some(out) = self.v.poll_link_transmit() {
            for o in out {
                let mut frames = Vec::new();
                self.parser.push(&o.bytes, &mut frames);
                for f in frames {
                    if let Some(MavMessage::STATUSTEXT(s)) = f.decode() {
                        let text = String::from_utf8_lossy(&s.text[..])
                            .trim_end_matches('\0')
                            .to_string();
                        self.texts.push((self.t, text));
                    }
                }
            }
        }
        while let Some(r) = self.v.poll_persist() {
            self.v.persist_done(r.id, r.file, Ok(()));
        }
    }

    fn tick(&mut self) {
        let period = self.v.period_s();
        self.board.exchange(&mut self.v, self.t, period);
        self.t += period;
        self.v.step(self.t);
        self.collect();
    }

    fn run(&mut self, s: f64) {
        let end = self.t + s;
        while self.t < end {
            self.tick();
        }
    }

    fn command(&mut self, command: MavCmd, p: [f32; 3]) {
        self.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            command,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }));
    }

    fn mode(&mut self, custom: f32) {
        self.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, custom, 0.0]);
    }

    /// Upload `items` (seq 0 is home) as MISSION_ITEM_INTs.
    fn upload(&mut self, items: &[(MavCmd, f64, f64, [f32; 2])]) {
        self.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }));
        for (seq, &(command, north_m, east_m, p)) in items.iter().enumerate() {
            let at = HOME.offset(north_m, east_m);
            let nav = command == MavCmd::MAV_CMD_NAV_WAYPOINT;
            self.send(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                seq: seq as u16,
                command,
                frame: if nav {
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                } else {
                    MavFrame::MAV_FRAME_MISSION
                },
                current: u8::from(seq == 0),
                autocontinue: 1,
                param1: p[0],
                param2: p[1],
                x: if nav { (at.lat_deg * 1e7) as i32 } else { 0 },
                y: if nav { (at.lon_deg * 1e7) as i32 } else { 0 },
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }));
        }
    }
}

/// The waypoint numbers reached or passed, in order, with the time.
fn waypoint_reports(texts: &[(f64, String)]) -> Vec<(f64, usize)> {
    texts
        .iter()
        .filter_map(|(t, s)| {
            let rest = s
                .strip_prefix("Reached waypoint #")
                .or_else(|| s.strip_prefix("Passed waypoint #"))?;
            let n = rest.split(' ').next()?.parse().ok()?;
            Some((*t, n))
        })
        .collect()
}

/// From every starting heading (the field rover's was not recorded).
/// Without the earlier fixes (a mode change dropping DO_CHANGE_SPEED, the
/// slow-down for a point inside the turning circle, a waypoint passed
/// counted as reached), facing East the rover drove 308 m in 120 s around
/// wp1 without reaching it; facing North it passed by luck.
#[test]
fn the_field_orbit_completes() {
    for heading_deg in [0.0, 90.0, 180.0, 270.0] {
        orbit_from(heading_deg);
    }
}

fn orbit_from(heading_deg: f64) {
    eprintln!("facing {heading_deg}°");
    let mut r = Rig::new(ParamStore::new(), f64::to_radians(heading_deg));
    // The board connects and the GNSS estimate aligns before GUIDED is allowed.
    let mut guided = false;
    while r.t < 60.0 && !guided {
        r.run(1.0);
        r.mode(GUIDED);
        guided = r.v.autopilot().snapshot().mode == trikepilot::vehicle::Mode::Guided;
    }
    assert!(guided, "GUIDED accepted: {:?}", r.texts);
    r.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0]);
    assert!(r.v.autopilot().armed(), "armed: {:?}", r.texts);
    r.command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, [1.0, 3.0, -1.0]);
    r.run(1.0);
    r.mode(HOLD);
    r.run(2.0);
    use MavCmd::*;
    r.upload(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0; 2]),
        (MAV_CMD_NAV_WAYPOINT, 8.0, 0.0, [0.0; 2]),
        (MAV_CMD_NAV_WAYPOINT, 8.0, 8.0, [0.0; 2]),
        (MAV_CMD_DO_JUMP, 0.0, 0.0, [1.0, 1.0]),
        (MAV_CMD_NAV_WAYPOINT, 0.0, 8.0, [0.0; 2]),
    ]);
    r.run(0.5);
    let start = r.t;
    r.mode(AUTO);
    assert_eq!(
        r.v.autopilot().snapshot().mode,
        trikepilot::vehicle::Mode::Auto,
        "{:?}",
        r.texts
    );
    let mut complete = None;
    let mut driven_m = 0.0;
    while r.t - start < 120.0 && complete.is_none() {
        r.tick();
        driven_m += r.board.board.sim().truth().speed_mps.abs() * r.v.period_s();
        complete = r
            .texts
            .iter()
            .find(|(_, s)| s == "Mission complete")
            .map(|(t, _)| t - start);
    }
    for (t, s) in r.texts.iter().filter(|(t, _)| *t >= start) {
        eprintln!("{:7.2} s {s}", t - start);
    }
    eprintln!("driven {driven_m:.1} m");
    let reports = waypoint_reports(&r.texts);
    let order: Vec<usize> = reports.iter().map(|(_, n)| *n).collect();
    // wp1, wp2, the jump back, wp1, wp2, then wp3 (item 4).
    assert_eq!(order, vec![1, 2, 1, 2, 4], "{:?}", r.texts);
    // Each within 20 s of the one before: the legs are 8 m, and the two
    // after the jump begin with a U-turn, planned as a Dubins path at
    // NAV_TURN_SPEED (1 m/s), which takes about 17 s; an orbit never ends.
    let mut prev = start;
    for (t, n) in &reports {
        assert!(t - prev < 20.0, "waypoint {n} after {:.1} s", t - prev);
        prev = *t;
    }
    let done = complete.expect("mission complete within 120 s");
    assert!(done < 60.0, "mission took {done:.1} s");
    // 4 legs of 8 m and 3 of 8–11 m, with the turns: not circling.
    assert!(driven_m < 90.0, "drove {driven_m:.1} m");
}
