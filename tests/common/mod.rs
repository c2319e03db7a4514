//! A vehicle endpoint on virtual time with its simulated board in memory,
//! and ground stations that speak MAVLink frames to it. No socket, no
//! thread, no clock.
#![allow(dead_code)]

use trikepilot::app::board::SimBackend;
use trikepilot::endpoint::{PersistRequest, StateFile, VehicleEndpoint};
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

/// The Unix time (µs) at which the rig's vehicle boots.
pub const UNIX_EPOCH_US: u64 = 1_700_000_000_000_000;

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
    /// Signed (MAVLink 2 signing).
    pub signed: bool,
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
    /// What the disk holds: the contents of each file's last completed
    /// write (`None`: removed).
    pub disk: std::collections::HashMap<StateFile, Option<Vec<u8>>>,
    /// A ground station's wall clock running at 1 / `speedup` of vehicle
    /// time, as SITL's links see it (`None`: no wall clock, as lockstep).
    pub speedup: Option<f64>,
}

impl Rig {
    pub fn new(params: ParamStore) -> Self {
        Rig::facing(params, 0.0)
    }

    /// The rover at home facing `heading_rad` (clockwise from North).
    pub fn facing(params: ParamStore, heading_rad: f64) -> Self {
        Rig::booted_at(params, heading_rad, UNIX_EPOCH_US)
    }

    /// Booted when the Unix clock read `unix_epoch_us` (a restart later on).
    pub fn booted_at(params: ParamStore, heading_rad: f64, unix_epoch_us: u64) -> Self {
        Rig::boot(params, HOME, heading_rad, unix_epoch_us)
    }

    /// The rover at `home` facing `heading_rad` (as `--home LAT,LON,ALT,HDG`).
    pub fn at(params: ParamStore, home: GeoPoint, heading_rad: f64) -> Self {
        Rig::boot(params, home, heading_rad, UNIX_EPOCH_US)
    }

    fn boot(params: ParamStore, home: GeoPoint, heading_rad: f64, unix_epoch_us: u64) -> Self {
        let board = SimBackend::boot(&params, heading_rad, 0.0).expect("sim");
        let mut v = VehicleEndpoint::new(params, home, heading_rad, unix_epoch_us);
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
            disk: std::collections::HashMap::new(),
            speedup: None,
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
        self.send_raw(link, &encode(h, &msg));
    }

    /// `msg` from `sysid`/`compid` on `link`, signed by `signer` (signed
    /// only if it holds a key).
    pub fn send_signed(
        &mut self,
        link: usize,
        sysid: u8,
        compid: u8,
        signer: &mut trikepilot::gcs::signing::Signing,
        msg: MavMessage,
    ) -> Vec<u8> {
        let h = mavlink::MavHeader {
            system_id: u32::from(sysid),
            component_id: compid,
            sequence: self.next_seq(),
        };
        let bytes = signer.encode(h, &msg);
        self.send_raw(link, &bytes);
        bytes
    }

    /// The next sequence number a ground station of the rig uses.
    pub fn next_seq(&mut self) -> u8 {
        let s = self.seq;
        self.seq = self.seq.wrapping_add(1);
        s
    }

    /// Bytes (whole frames, signed or patched by the caller) on `link`.
    pub fn send_raw(&mut self, link: usize, bytes: &[u8]) {
        let mut frames = Vec::new();
        FrameParser::new().push(bytes, &mut frames);
        for f in frames {
            self.v.handle_link_frame(self.t, link, f);
        }
        self.wall_clock();
        self.v.respond(self.t);
        self.collect();
    }

    pub fn tick(&mut self) {
        let period = self.v.period_s();
        self.board.exchange(&mut self.v, self.t, period);
        self.t += period;
        self.wall_clock();
        self.v.step(self.t);
        self.collect();
    }

    /// Give the vehicle the ground station's wall clock, if the rig has one.
    fn wall_clock(&mut self) {
        if let Some(x) = self.speedup {
            self.v.set_link_clock(self.t / x);
        }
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
                            compid: f.header.component_id,
                            v2: f.version == mavlink::MavlinkVersion::V2,
                            signed: f.signed,
                            dest: o.dest,
                            msg,
                        });
                    }
                }
            }
        }
        while let Some(r) = self.v.poll_persist() {
            if self.disk_always_succeeds {
                self.disk.insert(r.file, r.contents.clone());
                self.v.persist_done(r.id, r.file, Ok(()));
            } else {
                self.pending.push(r);
            }
        }
    }

    /// A COMMAND_LONG from the ground station, params 1–3.
    pub fn command(&mut self, command: MavCmd, p: [f32; 3]) {
        self.command_with(command, &p);
    }

    /// A COMMAND_LONG from the ground station with params 1.. (up to 7;
    /// the rest 0).
    pub fn command_with(&mut self, command: MavCmd, p: &[f32]) {
        let mut q = [0.0f32; 7];
        q[..p.len()].copy_from_slice(p);
        self.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: q[0],
            param2: q[1],
            param3: q[2],
            param4: q[3],
            param5: q[4],
            param6: q[5],
            param7: q[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }));
    }

    /// A COMMAND_LONG (params 1..) and the first COMMAND_ACK for it within
    /// `timeout_s` of vehicle time.
    pub fn ack_within(
        &mut self,
        command: MavCmd,
        p: &[f32],
        timeout_s: f64,
    ) -> Option<COMMAND_ACK_DATA> {
        let m0 = self.mark();
        self.command_with(command, p);
        match self.recv_since(
            m0,
            timeout_s,
            |m| matches!(m, MavMessage::COMMAND_ACK(a) if a.command == command),
        ) {
            Some(MavMessage::COMMAND_ACK(a)) => Some(a),
            _ => None,
        }
    }

    /// A position in what was sent (`got`), for `recv_since`.
    pub fn mark(&self) -> usize {
        self.got.len()
    }

    /// What was sent since `mark`.
    pub fn since(&self, mark: usize) -> Vec<MavMessage> {
        self.got
            .get(mark..)
            .unwrap_or_default()
            .iter()
            .map(|s| s.msg.clone())
            .collect()
    }

    /// The first message sent since `mark` that satisfies `cond`, ticking
    /// for up to `timeout_s` of vehicle time for it (nothing is taken).
    pub fn recv_since(
        &mut self,
        mark: usize,
        timeout_s: f64,
        cond: impl Fn(&MavMessage) -> bool,
    ) -> Option<MavMessage> {
        let end = self.t + timeout_s;
        let mut from = mark;
        loop {
            if let Some(s) = self
                .got
                .get(from..)
                .unwrap_or_default()
                .iter()
                .find(|s| cond(&s.msg))
            {
                return Some(s.msg.clone());
            }
            from = self.got.len().max(from);
            if self.t >= end {
                return None;
            }
            self.tick();
        }
    }

    /// The first message from now on that satisfies `cond`, within
    /// `timeout_s` of vehicle time.
    pub fn recv(
        &mut self,
        timeout_s: f64,
        cond: impl Fn(&MavMessage) -> bool,
    ) -> Option<MavMessage> {
        let m = self.mark();
        self.recv_since(m, timeout_s, cond)
    }

    /// The first STATUSTEXT chunk since `mark` containing `needle`, within
    /// `timeout_s`.
    pub fn text_since(
        &mut self,
        mark: usize,
        needle: &str,
        timeout_s: f64,
    ) -> Option<STATUSTEXT_DATA> {
        match self.recv_since(
            mark,
            timeout_s,
            |m| matches!(m, MavMessage::STATUSTEXT(s) if text_of(s).contains(needle)),
        ) {
            Some(MavMessage::STATUSTEXT(s)) => Some(s),
            _ => None,
        }
    }

    /// The whole text of a STATUSTEXT split into chunks (same `id`),
    /// starting from its first chunk, from what was sent.
    pub fn full_text(&self, first: &STATUSTEXT_DATA) -> String {
        if first.id == 0 {
            return text_of(first);
        }
        let mut chunks: std::collections::BTreeMap<u8, String> = std::collections::BTreeMap::new();
        for s in &self.got {
            if let MavMessage::STATUSTEXT(t) = &s.msg {
                if t.id == first.id {
                    chunks.insert(t.chunk_seq, text_of(t));
                }
            }
        }
        chunks.into_values().collect()
    }

    /// The first HEARTBEAT since `mark` satisfying `cond`, within `timeout_s`.
    pub fn heartbeat_since(
        &mut self,
        mark: usize,
        timeout_s: f64,
        cond: impl Fn(&HEARTBEAT_DATA) -> bool,
    ) -> Option<HEARTBEAT_DATA> {
        match self.recv_since(
            mark,
            timeout_s,
            |m| matches!(m, MavMessage::HEARTBEAT(h) if cond(h)),
        ) {
            Some(MavMessage::HEARTBEAT(h)) => Some(h),
            _ => None,
        }
    }

    /// A HEARTBEAT from the ground station (MAV_TYPE_GCS).
    pub fn send_gcs_heartbeat(&mut self) {
        self.send(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_UNINIT,
            mavlink_version: 3,
        }));
    }

    /// PARAM_SET (REAL32) and the PARAM_VALUE answering it within
    /// 3 s of vehicle time (pending disk writes completing as they come).
    pub fn set_param(&mut self, name: &str, value: f32) -> Option<PARAM_VALUE_DATA> {
        let m0 = self.mark();
        self.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
        let end = self.t + 3.0;
        loop {
            self.complete(true);
            if let Some(MavMessage::PARAM_VALUE(p)) = self.recv_since(
                m0,
                0.0,
                |m| matches!(m, MavMessage::PARAM_VALUE(p) if param_name(p) == name),
            ) {
                return Some(p);
            }
            if self.t >= end {
                return None;
            }
            self.tick();
        }
    }

    /// PARAM_REQUEST_READ by name; the PARAM_VALUE answering it.
    pub fn read_param(&mut self, name: &str) -> Option<PARAM_VALUE_DATA> {
        let m0 = self.mark();
        self.send(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
        }));
        match self.recv_since(
            m0,
            3.0,
            |m| matches!(m, MavMessage::PARAM_VALUE(p) if param_name(p) == name),
        ) {
            Some(MavMessage::PARAM_VALUE(p)) => Some(p),
            _ => None,
        }
    }

    /// Replace the mission as `--mission FILE` does at start.
    pub fn set_mission_file(&mut self, path: &std::path::Path) {
        let text = std::fs::read_to_string(path).expect("mission file");
        let items = trikepilot::mission::wpl::parse(&text).expect("a valid mission file");
        self.v.set_mission(items);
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
                self.disk.insert(r.file, r.contents.clone());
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
            let text = text_of(s);
            match out.last_mut() {
                Some((id, t)) if s.id != 0 && *id == s.id && s.chunk_seq > 0 => t.push_str(&text),
                _ => out.push((s.id, text)),
            }
        }
    }
    out.into_iter().map(|(_, t)| t).collect()
}

/// A STATUSTEXT chunk's text.
pub fn text_of(s: &STATUSTEXT_DATA) -> String {
    String::from_utf8_lossy(&s.text[..])
        .trim_end_matches('\0')
        .to_string()
}

/// A PARAM_VALUE's name.
pub fn param_name(p: &PARAM_VALUE_DATA) -> String {
    p.param_id
        .to_str()
        .unwrap_or("")
        .trim_end_matches('\0')
        .to_string()
}

/// The path of a file in the repository.
pub fn repo_file(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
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
