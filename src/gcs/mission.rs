#![allow(deprecated)]

//! The MAVLink mission microservice (mission type MISSION), sans-IO.
//!
//! Uploads are atomic: items are collected into a new list and the running
//! mission is replaced only when every item has arrived and passed
//! validation. A failed, cancelled or abandoned upload changes nothing.
//! Item 0 is home, as in ArduPilot: on upload it is stored as sent, on
//! download it carries the current home position.
//!
//! Mission items are read straight from the frame's payload rather than via
//! the dialect's decoder, so that an item with a command or frame number the
//! dialect does not know is answered with MAV_MISSION_UNSUPPORTED instead of
//! being dropped (which would stall the upload until its timeout).

use super::frame::Frame;
use super::mav::*;
use super::server::{Dest, GcsServer, LinkId, Outgoing};
use crate::mission::{ItemError, MissionItem, MAX_ITEMS};
use crate::navigation::geo::GeoPoint;
use crate::vehicle::nav::NavEvent;
use crate::vehicle::{Autopilot, Mode, Severity};
use mavlink::MavHeader;
use num_traits::FromPrimitive;

/// Re-request a missing item after this long without it (s).
pub const ITEM_RETRY_S: f64 = 1.0;
/// Abandon an upload after this long without progress (s).
pub const UPLOAD_TIMEOUT_S: f64 = 6.0;

/// MISSION_ITEM (39) and MISSION_ITEM_INT (73) share this payload layout;
/// only x/y differ (float degrees vs 1e7 integer degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireItem {
    pub is_int: bool,
    pub params: [f32; 4],
    /// 1e7 degrees (converted from float degrees for MISSION_ITEM).
    pub x: i32,
    pub y: i32,
    /// x/y as sent, for range checks of float items before conversion.
    pub x_raw: f64,
    pub y_raw: f64,
    pub z: f32,
    pub seq: u16,
    pub command: u16,
    pub target_system: u8,
    pub target_component: u8,
    pub frame: u8,
    pub current: u8,
    pub autocontinue: u8,
    pub mission_type: u8,
}

impl WireItem {
    /// Parse a MISSION_ITEM or MISSION_ITEM_INT payload (MAVLink 2 trailing
    /// zeros restored). None for any other message.
    pub fn parse(frame: &Frame) -> Option<WireItem> {
        let is_int = match frame.msgid {
            73 => true,
            39 => false,
            _ => return None,
        };
        let mut b = [0u8; 38];
        let p = frame.payload();
        let n = p.len().min(b.len());
        b[..n].copy_from_slice(&p[..n]);
        let f32_at = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let i32_at = |o: usize| i32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
        let (x, y, x_raw, y_raw) = if is_int {
            let (x, y) = (i32_at(16), i32_at(20));
            (x, y, x as f64 * 1e-7, y as f64 * 1e-7)
        } else {
            let (xf, yf) = (f32_at(16) as f64, f32_at(20) as f64);
            let to_e7 = |d: f64| {
                if d.is_finite() {
                    (d * 1e7).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
                } else {
                    i32::MAX
                }
            };
            (to_e7(xf), to_e7(yf), xf, yf)
        };
        Some(WireItem {
            is_int,
            params: [f32_at(0), f32_at(4), f32_at(8), f32_at(12)],
            x,
            y,
            x_raw,
            y_raw,
            z: f32_at(24),
            seq: u16_at(28),
            command: u16_at(30),
            target_system: b[32],
            target_component: b[33],
            frame: b[34],
            current: b[35],
            autocontinue: b[36],
            mission_type: b[37],
        })
    }

    pub fn item(&self) -> MissionItem {
        MissionItem {
            command: self.command,
            frame: self.frame,
            params: self.params,
            x: self.x,
            y: self.y,
            z: self.z,
            autocontinue: self.autocontinue != 0,
        }
    }
}

/// MAV_MISSION_RESULT for a refused item.
pub fn result_for(e: ItemError) -> MavMissionResult {
    use MavMissionResult::*;
    match e {
        ItemError::Unsupported(_) => MAV_MISSION_UNSUPPORTED,
        ItemError::UnsupportedFrame(_) => MAV_MISSION_UNSUPPORTED_FRAME,
        ItemError::InvalidParam(1) => MAV_MISSION_INVALID_PARAM1,
        ItemError::InvalidParam(2) => MAV_MISSION_INVALID_PARAM2,
        ItemError::InvalidParam(3) => MAV_MISSION_INVALID_PARAM3,
        ItemError::InvalidParam(4) => MAV_MISSION_INVALID_PARAM4,
        ItemError::InvalidParam(5) | ItemError::InvalidX => MAV_MISSION_INVALID_PARAM5_X,
        ItemError::InvalidParam(6) | ItemError::InvalidY => MAV_MISSION_INVALID_PARAM6_Y,
        ItemError::InvalidParam(_) => MAV_MISSION_INVALID_PARAM7,
    }
}

/// A 32-bit FNV-1a digest of the mission, sent as its `opaque_id` so that a
/// ground station can tell whether its cached copy is current.
pub fn mission_id(items: &[MissionItem]) -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= *b as u32;
            h = h.wrapping_mul(0x0100_0193);
        }
    };
    for it in items.iter().skip(1) {
        eat(&it.command.to_le_bytes());
        eat(&[it.frame, it.autocontinue as u8]);
        for p in it.params {
            eat(&p.to_le_bytes());
        }
        eat(&it.x.to_le_bytes());
        eat(&it.y.to_le_bytes());
        eat(&it.z.to_le_bytes());
    }
    if items.len() <= 1 {
        0
    } else {
        h.max(1)
    }
}

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    partner: (u8, u8),
    link: LinkId,
    count: usize,
    items: Vec<MissionItem>,
    /// Ask with MISSION_REQUEST_INT (false once the partner answers with legacy MISSION_ITEM).
    use_int: bool,
    last_request_s: f64,
    last_progress_s: f64,
}

/// Mission-protocol state kept by the GCS server.
#[derive(Debug, Clone, Default)]
pub struct MissionService {
    upload: Option<Upload>,
    /// What the last MISSION_CURRENT said, to send another at once on change.
    last_current: Option<(u16, u16, u8)>,
}

impl MissionService {
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }
}

fn mission_type_of(v: MavMissionType) -> u8 {
    v as u8
}

const TYPE_MISSION: u8 = 0;
const TYPE_ALL: u8 = 255;

impl GcsServer {
    /// The mission an upload delivered could not be saved: the uploader
    /// gets MISSION_ACK ERROR instead of ACCEPTED (the new mission runs, but
    /// would be gone after a restart).
    pub fn mission_save_failed(
        &mut self,
        ap: &Autopilot,
        link: super::server::LinkId,
        from: MavHeader,
        out: &mut Vec<Outgoing>,
    ) {
        self.mission_ack(
            ap,
            Dest::Link(link),
            (from.system_id as u8, from.component_id),
            TYPE_MISSION,
            MavMissionResult::MAV_MISSION_ERROR,
            out,
        );
    }

    fn mission_ack(
        &mut self,
        ap: &Autopilot,
        dest: Dest,
        to: (u8, u8),
        mission_type: u8,
        result: MavMissionResult,
        out: &mut Vec<Outgoing>,
    ) {
        let msg = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: to.0,
            target_component: to.1,
            mavtype: result,
            mission_type: MavMissionType::from_u8(mission_type).unwrap_or_default(),
            opaque_id: if result == MavMissionResult::MAV_MISSION_ACCEPTED {
                mission_id(ap.mission())
            } else {
                0
            },
        });
        self.send(ap, dest, &msg, out);
    }

    fn request_item(&mut self, ap: &Autopilot, out: &mut Vec<Outgoing>) {
        let Some(u) = self.mission.upload.as_ref() else {
            return;
        };
        let seq = u.items.len() as u16;
        let (to, link, use_int) = (u.partner, u.link, u.use_int);
        let msg = if use_int {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: to.0,
                target_component: to.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            })
        } else {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: to.0,
                target_component: to.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            })
        };
        self.send(ap, Dest::Link(link), &msg, out);
    }

    /// MISSION_COUNT: start an upload.
    pub(super) fn mission_count(
        &mut self,
        now_s: f64,
        link: LinkId,
        header: MavHeader,
        m: &MISSION_COUNT_DATA,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        use MavMissionResult::*;
        let from = (header.system_id as u8, header.component_id);
        let reply = Dest::Link(link);
        let mtype = mission_type_of(m.mission_type);
        if mtype != TYPE_MISSION {
            self.mission_ack(ap, reply, from, mtype, MAV_MISSION_UNSUPPORTED, out);
            return;
        }
        if let Some(u) = &self.mission.upload {
            if u.partner != from {
                // Someone else is mid-upload: refuse, and leave theirs alone.
                self.mission_ack(ap, reply, from, mtype, MAV_MISSION_DENIED, out);
                return;
            }
        }
        let count = m.count as usize;
        if count > MAX_ITEMS {
            self.mission.upload = None;
            ap.say(
                Severity::Warning,
                format!("Mission upload refused: {count} items, at most {MAX_ITEMS}"),
            );
            self.mission_ack(ap, reply, from, mtype, MAV_MISSION_NO_SPACE, out);
            return;
        }
        if count == 0 {
            // An empty upload clears the mission (keeping home).
            self.mission.upload = None;
            ap.set_mission(Vec::new());
            self.mission_ack(ap, reply, from, mtype, MAV_MISSION_ACCEPTED, out);
            return;
        }
        let t = self.protocol_time(now_s);
        self.mission.upload = Some(Upload {
            partner: from,
            link,
            count,
            items: Vec::with_capacity(count),
            use_int: true,
            last_request_s: t,
            last_progress_s: t,
        });
        self.request_item(ap, out);
    }

    /// MISSION_ITEM or MISSION_ITEM_INT, parsed from the raw frame.
    pub fn handle_mission_item(
        &mut self,
        now_s: f64,
        link: LinkId,
        header: MavHeader,
        w: &WireItem,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        use MavMissionResult::*;
        let now_s = self.protocol_time(now_s);
        let from = (header.system_id as u8, header.component_id);
        let reply = Dest::Link(link);
        if !self.control_allowed(header, ap) {
            return;
        }
        if w.current == 2 {
            self.guided_item(link, from, w, ap, out);
            return;
        }
        if w.mission_type != TYPE_MISSION {
            self.mission_ack(
                ap,
                reply,
                from,
                w.mission_type,
                MAV_MISSION_UNSUPPORTED,
                out,
            );
            return;
        }
        let Some(u) = self.mission.upload.as_mut() else {
            // Not uploading: a late duplicate after the final ACK is ignored,
            // anything else is out of sequence.
            if w.seq as usize + 1 != ap.mission().len() {
                self.mission_ack(
                    ap,
                    reply,
                    from,
                    TYPE_MISSION,
                    MAV_MISSION_INVALID_SEQUENCE,
                    out,
                );
            }
            return;
        };
        if u.partner != from {
            self.mission_ack(ap, reply, from, TYPE_MISSION, MAV_MISSION_DENIED, out);
            return;
        }
        let expected = u.items.len();
        if w.seq as usize != expected {
            // A duplicate (a retry crossing our re-request) or one from the
            // future: ignore it and ask again for the one we need.
            if (w.seq as usize) > expected {
                u.last_request_s = now_s;
                self.request_item(ap, out);
            }
            return;
        }
        if !w.is_int {
            u.use_int = false;
            if !w.x_raw.is_finite() || w.x_raw.abs() > 90.0 {
                self.abort_upload(ap, MAV_MISSION_INVALID_PARAM5_X, out);
                return;
            }
            if !w.y_raw.is_finite() || w.y_raw.abs() > 180.0 {
                self.abort_upload(ap, MAV_MISSION_INVALID_PARAM6_Y, out);
                return;
            }
        }
        let item = w.item();
        // Item 0 is home and is not checked as a command.
        if expected > 0 {
            if let Err(e) = item.validate(u.count) {
                ap.say(
                    Severity::Warning,
                    format!("Mission item {expected} refused: {e}"),
                );
                self.abort_upload(ap, result_for(e), out);
                return;
            }
        }
        u.items.push(item);
        u.last_progress_s = now_s;
        u.last_request_s = now_s;
        if u.items.len() < u.count {
            self.request_item(ap, out);
            return;
        }
        let Some(done) = self.mission.upload.take() else {
            return;
        };
        let n = done.count;
        ap.set_mission(done.items);
        ap.say(
            Severity::Info,
            format!("Mission received: {} items", n.saturating_sub(1)),
        );
        self.mission_ack(
            ap,
            Dest::Link(done.link),
            done.partner,
            TYPE_MISSION,
            MAV_MISSION_ACCEPTED,
            out,
        );
        self.mission.last_current = None;
    }

    fn abort_upload(&mut self, ap: &Autopilot, result: MavMissionResult, out: &mut Vec<Outgoing>) {
        if let Some(u) = self.mission.upload.take() {
            self.mission_ack(ap, Dest::Link(u.link), u.partner, TYPE_MISSION, result, out);
        }
    }

    /// MISSION_ITEM_INT with current = 2: a GUIDED target, as in ArduPilot.
    fn guided_item(
        &mut self,
        link: LinkId,
        from: (u8, u8),
        w: &WireItem,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        use MavMissionResult::*;
        let reply = Dest::Link(link);
        let target = GeoPoint::new(w.x as f64 * 1e-7, w.y as f64 * 1e-7, w.z as f64);
        let result = if ap.mode() != Mode::Guided {
            ap.say(Severity::Warning, "Guided waypoint refused: not in GUIDED");
            MAV_MISSION_ERROR
        } else if w.command != 16 {
            MAV_MISSION_UNSUPPORTED
        } else {
            match ap.guided_goto(target) {
                Ok(()) => MAV_MISSION_ACCEPTED,
                Err(_) => MAV_MISSION_INVALID_PARAM5_X,
            }
        };
        self.mission_ack(ap, reply, from, TYPE_MISSION, result, out);
    }

    /// MISSION_REQUEST_LIST: start a download.
    pub(super) fn mission_request_list(
        &mut self,
        link: LinkId,
        header: MavHeader,
        mission_type: MavMissionType,
        ap: &Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        let mtype = mission_type_of(mission_type);
        let count = if mtype == TYPE_MISSION {
            ap.mission().len().max(1) as u16
        } else {
            0 // no fence or rally points
        };
        let msg = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: header.system_id as u8,
            target_component: header.component_id,
            mission_type,
            opaque_id: if mtype == TYPE_MISSION {
                mission_id(ap.mission())
            } else {
                0
            },
        });
        self.send(ap, Dest::Link(link), &msg, out);
    }

    /// The stored item `seq` as it goes on the wire (item 0 = current home).
    fn stored_item(ap: &Autopilot, seq: usize) -> Option<MissionItem> {
        let items = ap.mission();
        if seq == 0 {
            let mut home = items
                .first()
                .copied()
                .unwrap_or(MissionItem::waypoint(0.0, 0.0));
            home.command = 16;
            home.frame = crate::mission::item::FRAME_GLOBAL;
            if let Some(h) = ap.home() {
                home.x = (h.lat_deg * 1e7).round() as i32;
                home.y = (h.lon_deg * 1e7).round() as i32;
                home.z = h.alt_m as f32;
            }
            return Some(home);
        }
        items.get(seq).copied()
    }

    /// MISSION_REQUEST_INT (or legacy MISSION_REQUEST): send one item.
    pub(super) fn mission_request(
        &mut self,
        link: LinkId,
        header: MavHeader,
        seq: u16,
        mission_type: MavMissionType,
        as_int: bool,
        ap: &Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        use MavMissionResult::*;
        let from = (header.system_id as u8, header.component_id);
        let reply = Dest::Link(link);
        let mtype = mission_type_of(mission_type);
        if mtype != TYPE_MISSION {
            self.mission_ack(ap, reply, from, mtype, MAV_MISSION_UNSUPPORTED, out);
            return;
        }
        let Some(it) = Self::stored_item(ap, seq as usize) else {
            self.mission_ack(ap, reply, from, mtype, MAV_MISSION_INVALID_SEQUENCE, out);
            return;
        };
        let current = u8::from(seq as usize == ap.mission_current() && seq != 0);
        let command = MavCmd::from_u16(it.command).unwrap_or(MavCmd::MAV_CMD_NAV_WAYPOINT);
        let frame = MavFrame::from_u8(it.frame).unwrap_or(MavFrame::MAV_FRAME_GLOBAL);
        let msg = if as_int {
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                param1: it.params[0],
                param2: it.params[1],
                param3: it.params[2],
                param4: it.params[3],
                x: it.x,
                y: it.y,
                z: it.z,
                seq,
                command,
                target_system: from.0,
                target_component: from.1,
                frame,
                current,
                autocontinue: it.autocontinue as u8,
                mission_type,
            })
        } else {
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                param1: it.params[0],
                param2: it.params[1],
                param3: it.params[2],
                param4: it.params[3],
                x: it.lat_deg() as f32,
                y: it.lon_deg() as f32,
                z: it.z,
                seq,
                command,
                target_system: from.0,
                target_component: from.1,
                frame,
                current,
                autocontinue: it.autocontinue as u8,
                mission_type,
            })
        };
        self.send(ap, reply, &msg, out);
    }

    /// MISSION_CLEAR_ALL.
    pub(super) fn mission_clear_all(
        &mut self,
        link: LinkId,
        header: MavHeader,
        mission_type: MavMissionType,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) {
        let from = (header.system_id as u8, header.component_id);
        let mtype = mission_type_of(mission_type);
        if mtype == TYPE_MISSION || mtype == TYPE_ALL {
            if self
                .mission
                .upload
                .as_ref()
                .is_some_and(|u| u.partner != from)
            {
                self.mission_ack(
                    ap,
                    Dest::Link(link),
                    from,
                    mtype,
                    MavMissionResult::MAV_MISSION_DENIED,
                    out,
                );
                return;
            }
            self.mission.upload = None;
            ap.set_mission(Vec::new());
            ap.say(Severity::Info, "Mission cleared");
        }
        // Fence and rally: there is nothing to clear.
        self.mission_ack(
            ap,
            Dest::Link(link),
            from,
            mtype,
            MavMissionResult::MAV_MISSION_ACCEPTED,
            out,
        );
    }

    /// MISSION_SET_CURRENT (and DO_SET_MISSION_CURRENT through `command`).
    pub(super) fn mission_set_current(
        &mut self,
        seq: u16,
        ap: &mut Autopilot,
        out: &mut Vec<Outgoing>,
    ) -> bool {
        let ok = ap.set_mission_current(seq as usize).is_ok();
        self.mission.last_current = None;
        self.send_mission_current(ap, Dest::All, out);
        ok
    }

    /// A ground station ACKed or cancelled; an ACK from our upload partner
    /// with an error is a cancellation.
    pub(super) fn mission_ack_in(&mut self, header: MavHeader, m: &MISSION_ACK_DATA) {
        let from = (header.system_id as u8, header.component_id);
        if self
            .mission
            .upload
            .as_ref()
            .is_some_and(|u| u.partner == from)
            && m.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED
        {
            self.mission.upload = None;
        }
    }

    pub(super) fn mission_current_msg(ap: &Autopilot) -> MavMessage {
        let items = ap.mission();
        let total = items.len().saturating_sub(1) as u16;
        let state = if items.len() <= 1 {
            MissionState::MISSION_STATE_NO_MISSION
        } else if ap.mission_complete() {
            MissionState::MISSION_STATE_COMPLETE
        } else if ap.mission_running() {
            MissionState::MISSION_STATE_ACTIVE
        } else if ap.mission_current() > 1 {
            MissionState::MISSION_STATE_PAUSED
        } else {
            MissionState::MISSION_STATE_NOT_STARTED
        };
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: ap.mission_current() as u16,
            total,
            mission_state: state,
            mission_mode: u8::from(ap.mode() == Mode::Auto),
            mission_id: mission_id(items),
            fence_id: 0,
            rally_points_id: 0,
        })
    }

    pub(super) fn send_mission_current(
        &mut self,
        ap: &Autopilot,
        dest: Dest,
        out: &mut Vec<Outgoing>,
    ) {
        let msg = Self::mission_current_msg(ap);
        if let MavMessage::MISSION_CURRENT(d) = &msg {
            self.mission.last_current = Some((d.seq, d.total, d.mission_state as u8));
        }
        self.send(ap, dest, &msg, out);
    }

    /// Per tick: upload retries and timeout, reached/current notifications.
    pub(super) fn mission_tick(&mut self, now_s: f64, ap: &mut Autopilot, out: &mut Vec<Outgoing>) {
        let now_s = self.protocol_time(now_s);
        if let Some(u) = self.mission.upload.as_mut() {
            if now_s - u.last_progress_s > UPLOAD_TIMEOUT_S {
                let n = u.items.len();
                ap.say(
                    Severity::Warning,
                    format!("Mission upload timed out at item {n}; mission unchanged"),
                );
                self.abort_upload(ap, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED, out);
            } else if now_s - u.last_request_s > ITEM_RETRY_S {
                u.last_request_s = now_s;
                self.request_item(ap, out);
            }
        }
        for e in ap.drain_nav_events() {
            if let NavEvent::Reached(seq) = e {
                let msg =
                    MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: seq as u16 });
                self.send(ap, Dest::All, &msg, out);
            }
        }
        if let MavMessage::MISSION_CURRENT(d) = Self::mission_current_msg(ap) {
            if self.mission.last_current != Some((d.seq, d.total, d.mission_state as u8)) {
                self.send_mission_current(ap, Dest::All, out);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn upload_started(server: &mut GcsServer, ap: &mut Autopilot, t: f64) {
        let header = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 3,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        });
        let (mut out, mut fx) = (Vec::new(), Vec::new());
        server.handle(t, 0, header, &count, ap, &mut out, &mut fx);
        assert!(server.mission.upload.is_some());
    }

    fn timed_out(ap: &mut Autopilot) -> bool {
        ap.drain_texts().any(|m| m.text.contains("timed out"))
    }

    #[test]
    fn upload_timeout_runs_on_the_ground_station_clock() {
        use crate::navigation::geo::GeoPoint;
        use crate::params::ParamStore;
        let home = GeoPoint::new(22.319, 87.3091, 40.0);
        // Vehicle time alone (lockstep, tests): 6 s of it without progress.
        let mut ap = Autopilot::new(ParamStore::new(), home, 0.0);
        let mut server = GcsServer::new(0);
        upload_started(&mut server, &mut ap, 0.0);
        let mut out = Vec::new();
        server.tick(UPLOAD_TIMEOUT_S + 0.1, &mut ap, &mut out);
        assert!(timed_out(&mut ap) && server.mission.upload.is_none());
        // With a link clock: 100 s of vehicle time in 1 s of the ground
        // station's (a fast SITL) is no timeout; 6 s of its own is.
        let mut ap = Autopilot::new(ParamStore::new(), home, 0.0);
        let mut server = GcsServer::new(0);
        server.set_link_clock(50.0);
        upload_started(&mut server, &mut ap, 0.0);
        server.set_link_clock(51.0);
        server.tick(100.0, &mut ap, &mut out);
        assert!(!timed_out(&mut ap) && server.mission.upload.is_some());
        server.set_link_clock(50.0 + UPLOAD_TIMEOUT_S + 0.1);
        server.tick(100.05, &mut ap, &mut out);
        assert!(timed_out(&mut ap) && server.mission.upload.is_none());
    }

    #[test]
    fn item_errors_map_to_mission_results() {
        use MavMissionResult::*;
        assert_eq!(
            result_for(ItemError::Unsupported(22)),
            MAV_MISSION_UNSUPPORTED
        );
        assert_eq!(
            result_for(ItemError::UnsupportedFrame(1)),
            MAV_MISSION_UNSUPPORTED_FRAME
        );
        assert_eq!(
            result_for(ItemError::InvalidParam(2)),
            MAV_MISSION_INVALID_PARAM2
        );
        assert_eq!(
            result_for(ItemError::InvalidX),
            MAV_MISSION_INVALID_PARAM5_X
        );
        assert_eq!(
            result_for(ItemError::InvalidY),
            MAV_MISSION_INVALID_PARAM6_Y
        );
        assert_eq!(
            result_for(ItemError::InvalidParam(7)),
            MAV_MISSION_INVALID_PARAM7
        );
    }

    #[test]
    fn mission_id_changes_with_content_and_ignores_home() {
        let a = vec![
            MissionItem::waypoint(1.0, 2.0),
            MissionItem::waypoint(22.3, 87.3),
        ];
        let mut b = a.clone();
        b[0] = MissionItem::waypoint(5.0, 5.0);
        assert_eq!(mission_id(&a), mission_id(&b));
        b[1].x += 1;
        assert_ne!(mission_id(&a), mission_id(&b));
        assert_eq!(mission_id(&a[..1]), 0);
    }
}
