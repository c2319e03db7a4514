//! A vehicle endpoint on virtual time with its simulated board in memory,
//! and ground stations that speak MAVLink frames to it. No socket, no
//! thread, no clock.
#![allow(dead_code)]

use trikepilot::app::board::SimBackend;
use trikepilot::endpoint::{PersistRequest, VehicleEndpoint};
use trikepilot::gcs::frame::{encode, FrameParser};
use trikepilot::gcs::mav::*;
use trikepilot::gcs::server::Dest;
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::ParamStore;

/// Where the vehicle boots.
pub const HOME: GeoPoint = GeoPoint {
    lat_deg: 22.319,
    lon_deg: 87.3091,
    alt_m: 40.0,
};

/// ArduPilot Rover's custom mode numbers.
pub const HOLD: f32 = 4.0;
pub const AUTO: f32 = 10.0;
pub const GUIDED: f32 = 15.0;

/// The ground station's system and component ids (as the e2e suite's).
pub const GCS: (u8, u8) = (255, 190);

/// One frame the vehicle sent: who sent it, where it went, what it says.
#[derive(Debug, Clone)]
pub struct Sent {
    /// Vehicle time when it was sent (s).
    pub time_s: f64,
    pub sysid: u8,
    pub compid: u8,
    pub v2: bool,
    pub dest: Dest,
    pub msg: MavMessage,
}

/// A vehicle, its simulated board and a ground station on link 0.
pub struct Rig {
    pub v: VehicleEndpoint,
    pub board: SimBackend,
    pub t: f64,
    seq: u8,
    parser: FrameParser,
    /// Everything the vehicle sent since the last `take`.
    pub got: Vec<Sent>,
    pub pending: Vec<PersistRequest>,
    /// Every disk write succeeds at once (for tests about driving).
    pub disk_always_succeeds: bool,
}

impl Rig {
    pub fn new(params: ParamStore) -> Self {
        Rig::facing(params, 0.0)
    }

    /// The rover at home facing `heading_rad` (clockwise from North).
    pub fn facing(params: ParamStore, heading_rad: f64) -> Self {
        let board = SimBackend::boot(&params, heading_rad, 0.0).expect("sim");
        let mut v = VehicleEndpoint::new(params, HOME, heading_rad, 1_700_000_000_000_000);
        v.link_up(0, false);
        Rig {
            v,
            board,
            t: 0.0,
            seq: 0,
            parser: FrameParser::new(),
            got: Vec::new(),
            pending: Vec::new(),
            disk_always_succeeds: false,
        }
    }

    /// Ticks until the board is connected and healthy (default parameters).
    pub fn connected() -> Self {
        Self::connected_with(ParamStore::new())
    }

    pub fn connected_with(params: ParamStore) -> Self {
        let mut r = Rig::new(params);
        r.run(2.0);
        assert!(r.v.autopilot().board_healthy(), "board connects in 2 s");
        r.complete(true);
        r
    }

    /// A message from the ground station on link 0.
    pub fn send(&mut self, msg: MavMessage) {
        self.send_from(0, GCS.0, GCS.1, msg);
    }

    /// A message from system `sysid`, component `compid`, on `link`.
    pub fn send_from(&mut self, link: usize, sysid: u8, compid: u8, msg: MavMessage) {
        let h = mavlink::MavHeader {
            system_id: u32::from(sysid),
            component_id: compid,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut frames = Vec::new();
        FrameParser::new().push(&encode(h, &msg), &mut frames);
        for f in frames {
            self.v.handle_link_frame(self.t, link, f);
        }
        self.v.respond(self.t);
        self.collect();
    }

    pub fn tick(&mut self) {
        let period = self.v.period_s();
        self.board.exchange(&mut self.v, self.t, period);
        self.t += period;
        self.v.step(self.t);
        self.collect();
    }

    pub fn run(&mut self, s: f64) {
        let end = self.t + s;
        while self.t < end {
            self.tick();
        }
    }

    fn collect(&mut self) {
        while let Some(out) = self.v.poll_link_transmit() {
            for o in out {
                let mut frames = Vec::new();
                self.parser.push(&o.bytes, &mut frames);
                for f in frames {
                    if let Some(msg) = f.decode() {
                        self.got.push(Sent {
                            time_s: self.t,
                            sysid: f.header.system_id as u8,
                            compid: f.header.component_id as u8,
                            v2: f.version == mavlink::MavlinkVersion::V2,
                            dest: o.dest,
                            msg,
                        });
                    }
                }
            }
        }
        while let Some(r) = self.v.poll_persist() {
            if self.disk_always_succeeds {
                self.v.persist_done(r.id, r.file, Ok(()));
            } else {
                self.pending.push(r);
            }
        }
    }

    /// A COMMAND_LONG from the ground station, params 1–3.
    pub fn command(&mut self, command: MavCmd, p: [f32; 3]) {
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

    /// DO_SET_MODE to a custom mode number.
    pub fn set_mode(&mut self, custom: f32) {
        self.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, custom, 0.0]);
    }

    /// Upload `items` (seq 0 is home) as MISSION_ITEM_INTs: the command,
    /// its offset from home (m north, east) and params 1–2.
    pub fn upload_local(&mut self, items: &[(MavCmd, f64, f64, [f32; 2])]) {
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

    /// The simulated rover's true speed (m/s).
    pub fn true_speed_mps(&self) -> f64 {
        self.board.board.sim().truth().speed_mps
    }

    /// The disk finishes every pending write (or fails them all).
    pub fn complete(&mut self, ok: bool) {
        for r in std::mem::take(&mut self.pending) {
            let result = if ok {
                Ok(())
            } else {
                Err("No space left on device".to_string())
            };
            self.v.persist_done(r.id, r.file, result);
        }
        self.collect();
    }

    /// What was sent since the last call, with its addressing.
    pub fn take_sent(&mut self) -> Vec<Sent> {
        std::mem::take(&mut self.got)
    }

    /// The messages sent since the last call.
    pub fn take(&mut self) -> Vec<MavMessage> {
        self.take_sent().into_iter().map(|s| s.msg).collect()
    }
}

/// STATUSTEXTs with the chunks of a long one (same id) joined.
pub fn whole_texts(msgs: &[MavMessage]) -> Vec<String> {
    let mut out: Vec<(u16, String)> = Vec::new();
    for m in msgs {
        if let MavMessage::STATUSTEXT(s) = m {
            let text = String::from_utf8_lossy(&s.text[..])
                .trim_end_matches('\0')
                .to_string();
            match out.last_mut() {
                Some((id, t)) if s.id != 0 && *id == s.id && s.chunk_seq > 0 => t.push_str(&text),
                _ => out.push((s.id, text)),
            }
        }
    }
    out.into_iter().map(|(_, t)| t).collect()
}

/// The HEARTBEATs among `msgs`.
pub fn heartbeats(msgs: &[MavMessage]) -> Vec<HEARTBEAT_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .collect()
}
