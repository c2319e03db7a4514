//! Shared set-up for the benchmarks: the autopilot in AUTO on the endurance
//! mission against the simulator and its GNSS receiver, in lockstep (as
//! `sim mission` runs it, in the default world), and
//! an in-memory MAVLink vehicle for the protocol benchmarks.
#![allow(dead_code)]

use trikepilot::gcs::frame::{Frame, FrameParser};
use trikepilot::gcs::server::{Effect, GcsServer, LinkId, Outgoing};
use trikepilot::gnss::GnssDriver;
use trikepilot::interfaces::GnssFix;
use trikepilot::mission::{wpl, Command, MissionItem};
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::{ParamStore, P};
use trikepilot::sim::gnss_receiver::WiredGnss;
use trikepilot::sim::{Actuation, GnssConfig, RoverSim, SensorSample, SimConfig};
use trikepilot::vehicle::{Autopilot, Mode};

pub const MISSION: &str = include_str!("../../missions/endurance_loop.waypoints");

pub fn mission() -> Vec<MissionItem> {
    wpl::parse(MISSION).expect("endurance mission parses")
}

/// Simulator, GNSS receiver and driver + autopilot, stepped exactly as
/// `sim mission` does (`sim::scenario::run_mission`).
pub struct Lockstep {
    pub sim: RoverSim,
    pub ap: Autopilot,
    pub act: Actuation,
    pub t: f64,
    pub period: f64,
    gnss: WiredGnss,
    driver: GnssDriver,
    /// The fixes the driver decoded in the last `world` call.
    pub fixes: Vec<GnssFix>,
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

fn boot_autopilot() -> (Autopilot, GeoPoint, f64, f64) {
    let params = ParamStore::new();
    let items = mission();
    let (home, yaw) = start(&items);
    let period = params.get(P::LOOP_PERIOD);
    let mut ap = Autopilot::new(params, home, yaw);
    ap.load_mission(items);
    (ap, home, yaw, period)
}

/// Whether the autopilot may be armed in AUTO: with GNSS fusion on, once
/// the estimate is usable (as `sim mission` waits).
fn ready(ap: &Autopilot) -> bool {
    !ap.estimator_on() || ap.ekf().usable()
}

/// Longest wait for a usable estimate (s).
const READY_WAIT_S: f64 = 30.0;

fn arm_auto(ap: &mut Autopilot) {
    ap.arm(false).expect("arms");
    ap.set_mode(Mode::Auto).expect("AUTO");
}

impl Lockstep {
    /// Booted with the mission loaded, not yet armed, at t = 0.
    pub fn boot() -> Self {
        let (ap, home, yaw, period) = boot_autopilot();
        let mut sim = RoverSim::new(SimConfig::from_params(ap.params())).unwrap();
        sim.set_pose(0.0, 0.0, yaw);
        let gnss = WiredGnss::new(GnssConfig::from_params(ap.params()), home);
        let mut driver = GnssDriver::new(ap.config().gnss);
        if gnss.present() {
            driver.on_port_opened(0.0);
        }
        Lockstep {
            sim,
            ap,
            act: Actuation::default(),
            t: 0.0,
            period,
            gnss,
            driver,
            fixes: Vec::new(),
        }
    }

    /// Armed and in AUTO on the endurance mission once the estimate is
    /// usable, after `warmup_s` of driving.
    pub fn new(warmup_s: f64) -> Self {
        let mut ls = Self::boot();
        ls.tick();
        while !ready(&ls.ap) {
            assert!(ls.t < READY_WAIT_S, "no usable estimate");
            ls.tick();
        }
        arm_auto(&mut ls.ap);
        while ls.t < warmup_s {
            ls.tick();
        }
        ls
    }

    /// The world for one period: the plant with the last command, and the
    /// receiver's bytes through the driver (its fixes in `self.fixes`).
    #[inline]
    pub fn world(&mut self) -> SensorSample {
        let sample = self.sim.step(&self.act, self.period);
        self.t += self.period;
        self.fixes.clear();
        if self.gnss.present() {
            while let Some(b) = self.driver.poll_transmit(self.t) {
                self.gnss.on_bytes(&b);
            }
            for (at_s, bytes) in self.gnss.step(self.t, self.sim.truth()) {
                self.driver.on_bytes(at_s, &bytes);
            }
            self.driver.update(self.t);
            while let Some(f) = self.driver.poll_fix() {
                self.fixes.push(f);
            }
        }
        sample
    }

    /// The autopilot for one period: the new fixes, then its step.
    #[inline]
    pub fn autopilot(&mut self, sample: &SensorSample) {
        for f in &self.fixes {
            self.ap.gnss_fix(f);
        }
        self.act = self.ap.step(self.t, Some(sample));
    }

    /// One period: the world, then the autopilot.
    #[inline]
    pub fn tick(&mut self) -> SensorSample {
        let sample = self.world();
        self.autopilot(&sample);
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

/// What the autopilot received in one period of a closed-loop run.
pub struct TraceTick {
    pub sample: SensorSample,
    pub fixes: Vec<GnssFix>,
}

/// The inputs of a lockstep run, to replay into a fresh autopilot: the
/// core is deterministic, so it takes exactly the same path as in the
/// closed loop while only its own work is timed.
pub struct Trace {
    pub ticks: Vec<TraceTick>,
    /// Armed in AUTO after this many ticks (once the estimate was usable).
    pub armed_after: usize,
}

pub fn record(ticks: usize) -> Trace {
    let mut ls = Lockstep::boot();
    let mut trace = Trace {
        ticks: Vec::with_capacity(ticks),
        armed_after: 0,
    };
    let mut armed = false;
    while trace.ticks.len() < ticks {
        let sample = ls.tick();
        trace.ticks.push(TraceTick {
            sample,
            fixes: ls.fixes.clone(),
        });
        if !armed && ready(&ls.ap) {
            arm_auto(&mut ls.ap);
            armed = true;
            trace.armed_after = trace.ticks.len();
        }
        assert!(armed || ls.t < READY_WAIT_S, "no usable estimate");
    }
    trace
}

/// One recorded period into `ap` at time `t_s`.
#[inline]
pub fn replay_tick(ap: &mut Autopilot, t_s: f64, tick: &TraceTick) -> Actuation {
    for f in &tick.fixes {
        ap.gnss_fix(f);
    }
    ap.step(t_s, Some(&tick.sample))
}

/// A fresh autopilot that has replayed the trace up to where it was armed,
/// and armed in AUTO: returns it, the time of the last tick replayed, the
/// period and the index of the next tick to replay.
pub fn replay_start(trace: &Trace) -> (Autopilot, f64, f64, usize) {
    let (mut ap, _, _, period) = boot_autopilot();
    let mut t = 0.0;
    for tick in &trace.ticks[..trace.armed_after] {
        t += period;
        replay_tick(&mut ap, t, tick);
        let _ = ap.drain_nav_events();
        let _ = ap.drain_announcements().count();
    }
    arm_auto(&mut ap);
    (ap, t, period, trace.armed_after)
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
