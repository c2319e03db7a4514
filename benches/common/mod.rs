//! Shared set-up for the benchmarks: the autopilot in AUTO on the endurance
//! mission against the simulator, in lockstep (as `sim mission` runs it), and
//! an in-memory MAVLink vehicle for the protocol benchmarks.
#![allow(dead_code)]

use trikepilot::gcs::frame::{Frame, FrameParser};
use trikepilot::gcs::server::{Effect, GcsServer, LinkId, Outgoing};
use trikepilot::mission::{wpl, Command, MissionItem};
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::{ParamStore, P};
use trikepilot::sim::{Actuation, RoverSim, SensorSample, SimConfig};
use trikepilot::vehicle::{Autopilot, Mode};

pub const MISSION: &str = include_str!("../../missions/endurance_loop.waypoints");

pub fn mission() -> Vec<MissionItem> {
    wpl::parse(MISSION).expect("endurance mission parses")
}

/// Simulator + autopilot, stepped exactly as `sim mission` does.
pub struct Lockstep {
    pub sim: RoverSim,
    pub ap: Autopilot,
    pub act: Actuation,
    pub t: f64,
    pub period: f64,
}

/// Home and the starting heading (facing the first waypoint, as `sim mission`).
fn start(items: &[MissionItem]) -> (GeoPoint, f64) {
    let home = GeoPoint::new(items[0].lat_deg(), items[0].lon_deg(), items[0].z as f64);
    let yaw = items
        .iter()
        .skip(1)
        .find(|i| i.kind() == Some(Command::Waypoint) && (i.x != 0 || i.y != 0))
        .map(|w| {
            let (n, e) = home.ne_to(&GeoPoint::new(w.lat_deg(), w.lon_deg(), 0.0));
            e.atan2(n)
        })
        .unwrap_or(0.0);
    (home, yaw)
}

fn boot_autopilot() -> (Autopilot, f64, f64) {
    let params = ParamStore::new();
    let items = mission();
    let (home, yaw) = start(&items);
    let period = params.get(P::LOOP_PERIOD);
    let mut ap = Autopilot::new(params, home, yaw);
    ap.load_mission(items);
    (ap, yaw, period)
}

impl Lockstep {
    /// Booted with the mission loaded, not yet armed, at t = 0.
    pub fn boot() -> Self {
        let (ap, yaw, period) = boot_autopilot();
        let mut sim = RoverSim::new(SimConfig::from_params(ap.params())).unwrap();
        sim.set_pose(0.0, 0.0, yaw);
        Lockstep {
            sim,
            ap,
            act: Actuation::default(),
            t: 0.0,
            period,
        }
    }

    /// Armed and in AUTO on the endurance mission, after `warmup_s` of driving.
    pub fn new(warmup_s: f64) -> Self {
        let mut ls = Self::boot();
        ls.tick();
        ls.ap.arm(false).expect("arms");
        ls.ap.set_mode(Mode::Auto).expect("AUTO");
        while ls.t < warmup_s {
            ls.tick();
        }
        ls
    }

    /// One period: the plant with the last command, then the autopilot.
    #[inline]
    pub fn tick(&mut self) -> SensorSample {
        let sample = self.sim.step(&self.act, self.period);
        self.t += self.period;
        self.act = self.ap.step(self.t, Some(&sample));
        self.drain();
        sample
    }

    /// What a caller does after each step: take the events and texts.
    #[inline]
    pub fn drain(&mut self) {
        let _ = self.ap.drain_nav_events();
        let _ = self.ap.drain_announcements().count();
    }
}

/// The sensor samples of a lockstep run, to replay into a fresh autopilot:
/// the core is deterministic, so it takes exactly the same path as in the
/// closed loop while only its own step is timed.
pub fn record(ticks: usize) -> Vec<SensorSample> {
    let mut ls = Lockstep::boot();
    let mut v = Vec::with_capacity(ticks);
    v.push(ls.tick());
    ls.ap.arm(false).expect("arms");
    ls.ap.set_mode(Mode::Auto).expect("AUTO");
    while v.len() < ticks {
        v.push(ls.tick());
    }
    v
}

/// A fresh autopilot, armed in AUTO after `samples[0]`, ready to replay
/// `samples[k]` at time `(k + 1) · period`.
pub fn replay_start(samples: &[SensorSample]) -> (Autopilot, f64) {
    let (mut ap, _, period) = boot_autopilot();
    ap.step(period, Some(&samples[0]));
    let _ = ap.drain_announcements().count();
    ap.arm(false).expect("arms");
    ap.set_mode(Mode::Auto).expect("AUTO");
    (ap, period)
}

// ----- an in-memory MAVLink vehicle ------------------------------------------

pub const GCS_SYS: u8 = 255;
pub const GCS_COMP: u8 = 190;
pub const LINK: LinkId = 1;

/// The GCS server and autopilot with frames handled the way the service does
/// (route, then the mission item path or the message handler).
pub struct Vehicle {
    pub gcs: GcsServer,
    pub ap: Autopilot,
    pub out: Vec<Outgoing>,
    pub effects: Vec<Effect>,
    parser: FrameParser,
    frames: Vec<Frame>,
    pub now_s: f64,
}

impl Vehicle {
    pub fn new() -> Self {
        let mut ap = Autopilot::new(ParamStore::new(), GeoPoint::new(22.319, 87.3091, 40.0), 0.0);
        ap.step(0.05, None);
        Vehicle {
            gcs: GcsServer::new(0),
            ap,
            out: Vec::with_capacity(64),
            effects: Vec::new(),
            parser: FrameParser::new(),
            frames: Vec::new(),
            now_s: 0.05,
        }
    }

    /// Bytes from the GCS in; the vehicle's replies left in `self.out`.
    pub fn deliver(&mut self, bytes: &[u8]) {
        self.frames.clear();
        self.parser.push(bytes, &mut self.frames);
        let our = self.ap.params().get(P::SYSID_THISMAV) as u8;
        for f in std::mem::take(&mut self.frames).iter() {
            let msg = f.decode();
            if self.gcs.route(LINK, f, msg.as_ref(), our, &mut self.out) {
                if let Some(w) = trikepilot::gcs::mission::WireItem::parse(f) {
                    self.gcs.handle_mission_item(
                        self.now_s,
                        LINK,
                        f.header,
                        &w,
                        &mut self.ap,
                        &mut self.out,
                    );
                } else if let Some(m) = msg {
                    self.gcs.handle(
                        self.now_s,
                        LINK,
                        f.header,
                        &m,
                        &mut self.ap,
                        &mut self.out,
                        &mut self.effects,
                    );
                }
            }
        }
    }
}
