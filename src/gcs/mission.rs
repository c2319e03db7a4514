#![allow(deprecated)]

//! The MAVLink mission microservice, sans-IO, for the three lists a
//! ground station keeps on the vehicle: the mission, the fence
//! (MAV_MISSION_TYPE_FENCE) and the rally points (MAV_MISSION_TYPE_RALLY).
//! One transfer state machine serves them all, as in ArduPilot.
//!
//! Uploads are atomic: items are collected into a new list and the stored
//! list is replaced only when every item has arrived and the vehicle
//! accepted the whole (a fence's shapes are checked then). A failed,
//! cancelled or abandoned upload changes nothing. Mission item 0 is home,
//! as in ArduPilot: on upload it is stored as sent, on download it carries
//! the current home position; fence and rally lists have no home item.
//!
//! [`MissionService`] owns the transfers' state and answers with messages
//! and where they go ([`Reply`]); the server encodes and sends them, and
//! gives it the ground station's clock for retries and timeouts.
//!
//! Mission items are read straight from the frame's payload rather than via
//! the dialect's decoder, so that an item with a command or frame number the
//! dialect does not know is answered with MAV_MISSION_UNSUPPORTED instead of
//! being dropped (which would stall the upload until its timeout).

use super::frame::Frame;
use super::link::{Dest, LinkId};
use super::mav::*;
use super::texts::EdgeTexts;
use crate::mission::fence::{FenceProblem, MAX_FENCE_ITEMS, MAX_RALLY_POINTS};
use crate::mission::{ItemError, MissionItem, MAX_ITEMS};
use crate::navigation::geo::GeoPoint;
use crate::vehicle::nav::NavEvent;
use crate::vehicle::{Autopilot, Mode, RefusalReason, Severity, VehicleCommand};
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

/// MAV_MISSION_RESULT for a fence or rally item the vehicle refused.
pub fn result_for_fence(p: FenceProblem) -> MavMissionResult {
    use MavMissionResult::*;
    match p {
        FenceProblem::NotFence(_) | FenceProblem::NotRally(_) => MAV_MISSION_UNSUPPORTED,
        FenceProblem::BadPosition => MAV_MISSION_INVALID_PARAM5_X,
        FenceProblem::BadVertexCount(_)
        | FenceProblem::CountMismatch { .. }
        | FenceProblem::Shape(crate::navigation::fence::ShapeError::TooFewVertices(_))
        | FenceProblem::Shape(crate::navigation::fence::ShapeError::BadRadius(_)) => {
            MAV_MISSION_INVALID_PARAM1
        }
        FenceProblem::TooMany(_) => MAV_MISSION_NO_SPACE,
        FenceProblem::Shape(_) | FenceProblem::SecondReturnPoint | FenceProblem::NotFinite => {
            MAV_MISSION_INVALID
        }
    }
}

/// A 32-bit FNV-1a digest of a fence or rally list, its `opaque_id`.
pub fn list_id(items: &[MissionItem]) -> u32 {
    if items.is_empty() {
        return 0;
    }
    digest(items.iter()).max(1)
}

fn digest<'a>(items: impl Iterator<Item = &'a MissionItem>) -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= *b as u32;
            h = h.wrapping_mul(0x0100_0193);
        }
    };
    for it in items {
        eat(&it.command.to_le_bytes());
        eat(&[it.frame, it.autocontinue as u8]);
        for p in it.params {
            eat(&p.to_le_bytes());
        }
        eat(&it.x.to_le_bytes());
        eat(&it.y.to_le_bytes());
        eat(&it.z.to_le_bytes());
    }
    h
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

pub use super::link::Reply;

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    /// Which list (MAV_MISSION_TYPE).
    mtype: u8,
    partner: (u8, u8),
    link: LinkId,
    count: usize,
    items: Vec<MissionItem>,
    /// Ask with MISSION_REQUEST_INT (false once the partner answers with legacy MISSION_ITEM).
    use_int: bool,
    last_request_s: f64,
    last_progress_s: f64,
}

/// The mission protocol: uploads (atomic, with retries and a timeout),
/// downloads, clearing, the current item. Times are the ground station's
/// clock (see `GcsServer::set_link_clock`).
#[derive(Debug, Clone, Default)]
pub struct MissionService {
    upload: Option<Upload>,
    /// What the last MISSION_CURRENT said, to send another at once on change.
    last_current: Option<(u16, u16, u8)>,
}

fn mission_type_of(v: MavMissionType) -> u8 {
    v as u8
}

const TYPE_MISSION: u8 = 0;
const TYPE_FENCE: u8 = 1;
const TYPE_RALLY: u8 = 2;
const TYPE_ALL: u8 = 255;

/// The stored list of a mission type, as it goes on the wire (`None`:
/// a type the vehicle does not keep).
fn stored_list(ap: &Autopilot, mtype: u8) -> Option<&[MissionItem]> {
    match mtype {
        TYPE_MISSION => Some(ap.mission()),
        TYPE_FENCE => Some(ap.fence_items()),
        TYPE_RALLY => Some(ap.rally_items()),
        _ => None,
    }
}

/// The `opaque_id` of a stored list.
fn stored_id(ap: &Autopilot, mtype: u8) -> u32 {
    match mtype {
        TYPE_MISSION => mission_id(ap.mission()),
        TYPE_FENCE => list_id(ap.fence_items()),
        TYPE_RALLY => list_id(ap.rally_items()),
        _ => 0,
    }
}

/// Items a download reports (a mission has at least home).
fn stored_count(ap: &Autopilot, mtype: u8) -> usize {
    match mtype {
        TYPE_MISSION => ap.mission().len().max(1),
        t => stored_list(ap, t).map_or(0, |l| l.len()),
    }
}

/// The most items an upload of the type may have.
fn max_items(mtype: u8) -> usize {
    match mtype {
        TYPE_FENCE => MAX_FENCE_ITEMS,
        TYPE_RALLY => MAX_RALLY_POINTS,
        _ => MAX_ITEMS,
    }
}

/// The list's name in the operator's messages ("Mission", "Fence", "Rally").
fn list_name(mtype: u8) -> &'static str {
    match mtype {
        TYPE_FENCE => "Fence",
        TYPE_RALLY => "Rally",
        _ => "Mission",
    }
}

/// The vehicle command that installs a list of the type.
fn replace(mtype: u8, items: Vec<MissionItem>) -> VehicleCommand {
    match mtype {
        TYPE_FENCE => VehicleCommand::ReplaceFence(items),
        TYPE_RALLY => VehicleCommand::ReplaceRally(items),
        _ => VehicleCommand::ReplaceMission(items),
    }
}

/// The upload's result when the vehicle refused the whole list.
fn result_for_refusal(r: &crate::vehicle::Refusal) -> MavMissionResult {
    match r.reason() {
        RefusalReason::FenceItem { error, .. } => result_for_fence(error.problem),
        _ => MavMissionResult::MAV_MISSION_INVALID,
    }
}

/// Check a fence or rally item as it arrives: a command of the list,
/// finite parameters, a position on the globe (shapes are checked once
/// the list is complete).
fn check_list_item(mtype: u8, it: &MissionItem) -> Result<(), MavMissionResult> {
    use MavMissionResult::*;
    let known = match mtype {
        TYPE_FENCE => (5000..=5004).contains(&it.command),
        _ => it.command == crate::mission::fence::CMD_RALLY_POINT,
    };
    if !known {
        return Err(MAV_MISSION_UNSUPPORTED);
    }
    if let Some(i) = it.params.iter().position(|p| !p.is_finite()) {
        return Err(result_for(ItemError::InvalidParam(i as u8 + 1)));
    }
    if !it.z.is_finite() {
        return Err(MAV_MISSION_INVALID_PARAM7);
    }
    if it.lat_deg().abs() > 90.0 {
        return Err(MAV_MISSION_INVALID_PARAM5_X);
    }
    if it.lon_deg().abs() > 180.0 {
        return Err(MAV_MISSION_INVALID_PARAM6_Y);
    }
    Ok(())
}

fn partner_of(header: MavHeader) -> (u8, u8) {
    (header.system_id as u8, header.component_id)
}

fn mission_ack(
    ap: &Autopilot,
    dest: Dest,
    to: (u8, u8),
    mission_type: u8,
    result: MavMissionResult,
) -> Reply {
    let msg = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.0,
        target_component: to.1,
        mavtype: result,
        mission_type: MavMissionType::from_u8(mission_type).unwrap_or_default(),
        opaque_id: if result == MavMissionResult::MAV_MISSION_ACCEPTED {
            stored_id(ap, mission_type)
        } else {
            0
        },
    });
    (dest, msg)
}

impl MissionService {
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// The list (`mission_type`) an upload delivered could not be saved:
    /// the uploader gets MISSION_ACK ERROR instead of ACCEPTED (the new
    /// list is in use, but would be gone after a restart).
    pub fn save_failed(
        &mut self,
        ap: &Autopilot,
        link: LinkId,
        from: MavHeader,
        mission_type: MavMissionType,
        out: &mut Vec<Reply>,
    ) {
        out.push(mission_ack(
            ap,
            Dest::Link(link),
            partner_of(from),
            mission_type_of(mission_type),
            MavMissionResult::MAV_MISSION_ERROR,
        ));
    }

    fn request_item(&self, out: &mut Vec<Reply>) {
        let Some(u) = self.upload.as_ref() else {
            return;
        };
        let seq = u.items.len() as u16;
        let to = u.partner;
        let mission_type = MavMissionType::from_u8(u.mtype).unwrap_or_default();
        let msg = if u.use_int {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: to.0,
                target_component: to.1,
                mission_type,
            })
        } else {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: to.0,
                target_component: to.1,
                mission_type,
            })
        };
        out.push((Dest::Link(u.link), msg));
    }

    /// MISSION_COUNT: start an upload.
    pub fn count(
        &mut self,
        now_s: f64,
        link: LinkId,
        header: MavHeader,
        m: &MISSION_COUNT_DATA,
        ap: &mut Autopilot,
        texts: &mut EdgeTexts,
        out: &mut Vec<Reply>,
    ) {
        use MavMissionResult::*;
        let from = partner_of(header);
        let reply = Dest::Link(link);
        let mtype = mission_type_of(m.mission_type);
        if stored_list(ap, mtype).is_none() {
            out.push(mission_ack(ap, reply, from, mtype, MAV_MISSION_UNSUPPORTED));
            return;
        }
        if let Some(u) = &self.upload {
            if u.partner != from {
                // Someone else is mid-upload: refuse, and leave theirs alone.
                out.push(mission_ack(ap, reply, from, mtype, MAV_MISSION_DENIED));
                return;
            }
        }
        let count = m.count as usize;
        let max = max_items(mtype);
        if count > max {
            self.upload = None;
            texts.say(
                ap,
                Severity::Warning,
                format!(
                    "{} upload refused: {count} items, at most {max}",
                    list_name(mtype)
                ),
            );
            out.push(mission_ack(ap, reply, from, mtype, MAV_MISSION_NO_SPACE));
            return;
        }
        if count == 0 {
            // An empty upload clears the list (a mission keeps home).
            self.upload = None;
            let result = match ap.apply(replace(mtype, Vec::new())) {
                Ok(_) => MAV_MISSION_ACCEPTED,
                Err(r) => result_for_refusal(&r),
            };
            out.push(mission_ack(ap, reply, from, mtype, result));
            return;
        }
        self.upload = Some(Upload {
            mtype,
            partner: from,
            link,
            count,
            items: Vec::with_capacity(count),
            use_int: true,
            last_request_s: now_s,
            last_progress_s: now_s,
        });
        self.request_item(out);
    }

    /// MISSION_ITEM or MISSION_ITEM_INT, parsed from the raw frame (the
    /// caller has checked the sender may control the vehicle).
    pub fn item(
        &mut self,
        now_s: f64,
        link: LinkId,
        header: MavHeader,
        w: &WireItem,
        ap: &mut Autopilot,
        texts: &mut EdgeTexts,
        out: &mut Vec<Reply>,
    ) {
        use MavMissionResult::*;
        let from = partner_of(header);
        let reply = Dest::Link(link);
        if w.current == 2 && w.mission_type == TYPE_MISSION {
            out.push(guided_item(reply, from, w, ap, texts));
            return;
        }
        let Some(stored_len) = stored_list(ap, w.mission_type).map(|l| l.len()) else {
            out.push(mission_ack(
                ap,
                reply,
                from,
                w.mission_type,
                MAV_MISSION_UNSUPPORTED,
            ));
            return;
        };
        let Some(u) = self.upload.as_mut().filter(|u| u.mtype == w.mission_type) else {
            // Not uploading this list: a late duplicate after the final ACK
            // is ignored, anything else is out of sequence.
            if w.seq as usize + 1 != stored_len {
                out.push(mission_ack(
                    ap,
                    reply,
                    from,
                    w.mission_type,
                    MAV_MISSION_INVALID_SEQUENCE,
                ));
            }
            return;
        };
        let mtype = u.mtype;
        if u.partner != from {
            out.push(mission_ack(ap, reply, from, mtype, MAV_MISSION_DENIED));
            return;
        }
        let expected = u.items.len();
        if w.seq as usize != expected {
            // A duplicate (a retry crossing our re-request) or one from the
            // future: ignore it and ask again for the one we need.
            if (w.seq as usize) > expected {
                u.last_request_s = now_s;
                self.request_item(out);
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
        if mtype != TYPE_MISSION {
            if let Err(result) = check_list_item(mtype, &item) {
                texts.say(
                    ap,
                    Severity::Warning,
                    format!(
                        "{} item {expected} refused: command {} {}",
                        list_name(mtype),
                        item.command,
                        if result == MAV_MISSION_UNSUPPORTED {
                            "is not supported in this list"
                        } else {
                            "has an invalid parameter or position"
                        }
                    ),
                );
                self.abort_upload(ap, result, out);
                return;
            }
        } else if expected > 0 {
            // Mission item 0 is home and is not checked as a command.
            if let Err(e) = item.validate(u.count) {
                texts.say(
                    ap,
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
            self.request_item(out);
            return;
        }
        let Some(done) = self.upload.take() else {
            return;
        };
        let n = done.count;
        // The vehicle checks the whole list (a fence's shapes, a mission's
        // legs against the fence) and says why it refuses one.
        let result = match ap.apply(replace(mtype, done.items)) {
            Ok(_) => {
                let text = match mtype {
                    TYPE_MISSION => format!("Mission received: {} items", n.saturating_sub(1)),
                    TYPE_FENCE => format!("Fence received: {n} items"),
                    _ => format!("Rally points received: {n}"),
                };
                texts.say(ap, Severity::Info, text);
                MAV_MISSION_ACCEPTED
            }
            Err(r) => result_for_refusal(&r),
        };
        out.push(mission_ack(
            ap,
            Dest::Link(done.link),
            done.partner,
            mtype,
            result,
        ));
        self.last_current = None;
    }

    fn abort_upload(&mut self, ap: &Autopilot, result: MavMissionResult, out: &mut Vec<Reply>) {
        if let Some(u) = self.upload.take() {
            out.push(mission_ack(
                ap,
                Dest::Link(u.link),
                u.partner,
                u.mtype,
                result,
            ));
        }
    }

    /// MISSION_REQUEST_LIST: start a download.
    pub fn request_list(
        &self,
        link: LinkId,
        header: MavHeader,
        mission_type: MavMissionType,
        ap: &Autopilot,
        out: &mut Vec<Reply>,
    ) {
        let mtype = mission_type_of(mission_type);
        let msg = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: stored_count(ap, mtype) as u16,
            target_system: header.system_id as u8,
            target_component: header.component_id,
            mission_type,
            opaque_id: stored_id(ap, mtype),
        });
        out.push((Dest::Link(link), msg));
    }

    /// MISSION_REQUEST_INT (or legacy MISSION_REQUEST): send one item.
    #[allow(clippy::too_many_arguments)]
    pub fn request(
        &self,
        link: LinkId,
        header: MavHeader,
        seq: u16,
        mission_type: MavMissionType,
        as_int: bool,
        ap: &Autopilot,
        out: &mut Vec<Reply>,
    ) {
        use MavMissionResult::*;
        let from = partner_of(header);
        let reply = Dest::Link(link);
        let mtype = mission_type_of(mission_type);
        let stored = match mtype {
            TYPE_MISSION => stored_item(ap, seq as usize),
            t => match stored_list(ap, t) {
                Some(list) => list.get(seq as usize).copied(),
                None => {
                    out.push(mission_ack(ap, reply, from, mtype, MAV_MISSION_UNSUPPORTED));
                    return;
                }
            },
        };
        let Some(it) = stored else {
            out.push(mission_ack(
                ap,
                reply,
                from,
                mtype,
                MAV_MISSION_INVALID_SEQUENCE,
            ));
            return;
        };
        let current =
            u8::from(mtype == TYPE_MISSION && seq as usize == ap.mission_current() && seq != 0);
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
        out.push((reply, msg));
    }

    /// MISSION_CLEAR_ALL.
    pub fn clear_all(
        &mut self,
        link: LinkId,
        header: MavHeader,
        mission_type: MavMissionType,
        ap: &mut Autopilot,
        texts: &mut EdgeTexts,
        out: &mut Vec<Reply>,
    ) {
        let from = partner_of(header);
        let mtype = mission_type_of(mission_type);
        let types: &[u8] = match mtype {
            TYPE_ALL => &[TYPE_MISSION, TYPE_FENCE, TYPE_RALLY],
            TYPE_MISSION => &[TYPE_MISSION],
            TYPE_FENCE => &[TYPE_FENCE],
            TYPE_RALLY => &[TYPE_RALLY],
            _ => &[],
        };
        if types.is_empty() {
            out.push(mission_ack(
                ap,
                Dest::Link(link),
                from,
                mtype,
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
            ));
            return;
        }
        if self
            .upload
            .as_ref()
            .is_some_and(|u| u.partner != from && types.contains(&u.mtype))
        {
            out.push(mission_ack(
                ap,
                Dest::Link(link),
                from,
                mtype,
                MavMissionResult::MAV_MISSION_DENIED,
            ));
            return;
        }
        let mut result = MavMissionResult::MAV_MISSION_ACCEPTED;
        for &t in types {
            if self.upload.as_ref().is_some_and(|u| u.mtype == t) {
                self.upload = None;
            }
            match ap.apply(replace(t, Vec::new())) {
                Ok(_) => {
                    let text = match t {
                        TYPE_MISSION => "Mission cleared",
                        TYPE_FENCE => "Fence cleared",
                        _ => "Rally points cleared",
                    };
                    if t == TYPE_MISSION || mtype == t {
                        texts.say(ap, Severity::Info, text);
                    }
                }
                Err(r) => result = result_for_refusal(&r),
            }
        }
        out.push(mission_ack(ap, Dest::Link(link), from, mtype, result));
    }

    /// MISSION_SET_CURRENT (and DO_SET_MISSION_CURRENT): every link hears
    /// the current item, changed or not.
    pub fn set_current(&mut self, seq: u16, ap: &mut Autopilot, out: &mut Vec<Reply>) -> bool {
        let ok = ap
            .apply(VehicleCommand::SetMissionCurrent { seq: seq as usize })
            .is_ok();
        self.last_current = None;
        self.send_current(ap, Dest::All, out);
        ok
    }

    /// A ground station ACKed or cancelled; an ACK from our upload partner
    /// with an error is a cancellation.
    pub fn ack_in(&mut self, header: MavHeader, m: &MISSION_ACK_DATA) {
        let from = partner_of(header);
        if self.upload.as_ref().is_some_and(|u| u.partner == from)
            && m.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED
        {
            self.upload = None;
        }
    }

    fn send_current(&mut self, ap: &Autopilot, dest: Dest, out: &mut Vec<Reply>) {
        let msg = current_msg(ap);
        if let MavMessage::MISSION_CURRENT(d) = &msg {
            self.last_current = Some((d.seq, d.total, d.mission_state as u8));
        }
        out.push((dest, msg));
    }

    /// Per tick: upload retries and timeout, reached/current notifications.
    pub fn tick(
        &mut self,
        now_s: f64,
        ap: &mut Autopilot,
        texts: &mut EdgeTexts,
        out: &mut Vec<Reply>,
    ) {
        if let Some(u) = self.upload.as_mut() {
            if now_s - u.last_progress_s > UPLOAD_TIMEOUT_S {
                let n = u.items.len();
                let name = list_name(u.mtype);
                texts.say(
                    ap,
                    Severity::Warning,
                    format!(
                        "{name} upload timed out at item {n}; {} unchanged",
                        name.to_lowercase()
                    ),
                );
                self.abort_upload(ap, MavMissionResult::MAV_MISSION_OPERATION_CANCELLED, out);
            } else if now_s - u.last_request_s > ITEM_RETRY_S {
                u.last_request_s = now_s;
                self.request_item(out);
            }
        }
        for e in ap.drain_nav_events() {
            if let NavEvent::Reached(seq) = e {
                let msg =
                    MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq: seq as u16 });
                out.push((Dest::All, msg));
            }
        }
        if let MavMessage::MISSION_CURRENT(d) = current_msg(ap) {
            if self.last_current != Some((d.seq, d.total, d.mission_state as u8)) {
                self.send_current(ap, Dest::All, out);
            }
        }
    }
}

/// MISSION_ITEM_INT with current = 2: a GUIDED target, as in ArduPilot.
fn guided_item(
    reply: Dest,
    from: (u8, u8),
    w: &WireItem,
    ap: &mut Autopilot,
    texts: &mut EdgeTexts,
) -> Reply {
    use MavMissionResult::*;
    let target = GeoPoint::new(w.x as f64 * 1e-7, w.y as f64 * 1e-7, w.z as f64);
    let result = if ap.mode() != Mode::Guided {
        texts.say(
            ap,
            Severity::Warning,
            "Guided waypoint refused: not in GUIDED",
        );
        MAV_MISSION_ERROR
    } else if w.command != 16 {
        MAV_MISSION_UNSUPPORTED
    } else {
        match ap.apply(VehicleCommand::GuidedGoto(target)) {
            Ok(_) => MAV_MISSION_ACCEPTED,
            Err(_) => MAV_MISSION_INVALID_PARAM5_X,
        }
    };
    mission_ack(ap, reply, from, TYPE_MISSION, result)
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

/// MISSION_CURRENT as it is now.
pub fn current_msg(ap: &Autopilot) -> MavMessage {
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
        fence_id: list_id(ap.fence_items()),
        rally_points_id: list_id(ap.rally_items()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamStore;

    const HOME: GeoPoint = GeoPoint {
        lat_deg: 22.319,
        lon_deg: 87.3091,
        alt_m: 40.0,
    };
    const GCS: MavHeader = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    const OTHER: MavHeader = MavHeader {
        system_id: 254,
        component_id: 190,
        sequence: 0,
    };

    fn count(n: u16) -> MISSION_COUNT_DATA {
        MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }
    }

    /// Item `seq` of an upload, as MISSION_ITEM_INT carries it.
    fn wire(seq: u16, it: MissionItem) -> WireItem {
        WireItem {
            is_int: true,
            params: it.params,
            x: it.x,
            y: it.y,
            x_raw: it.lat_deg(),
            y_raw: it.lon_deg(),
            z: it.z,
            seq,
            command: it.command,
            target_system: 1,
            target_component: 1,
            frame: it.frame,
            current: 0,
            autocontinue: 1,
            mission_type: TYPE_MISSION,
        }
    }

    fn plan() -> Vec<MissionItem> {
        vec![
            MissionItem::waypoint(HOME.lat_deg, HOME.lon_deg),
            MissionItem::waypoint(22.3192, 87.3091),
            MissionItem::waypoint(22.3192, 87.3094),
        ]
    }

    fn requested(out: &[Reply]) -> Vec<u16> {
        out.iter()
            .filter_map(|(_, m)| match m {
                MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
                _ => None,
            })
            .collect()
    }

    fn acks(out: &[Reply]) -> Vec<(Dest, MavMissionResult)> {
        out.iter()
            .filter_map(|(d, m)| match m {
                MavMessage::MISSION_ACK(a) => Some((*d, a.mavtype)),
                _ => None,
            })
            .collect()
    }

    fn said(tx: &mut EdgeTexts, ap: &mut Autopilot) -> Vec<String> {
        tx.drain(ap).into_iter().map(|(_, t)| t).collect()
    }

    /// An autopilot with a one-waypoint mission already stored.
    fn with_mission() -> Autopilot {
        let mut ap = Autopilot::new(ParamStore::new(), HOME, 0.0);
        ap.load_mission(plan()[..2].to_vec());
        ap
    }

    #[test]
    fn upload_then_download() {
        let mut ap = Autopilot::new(ParamStore::new(), HOME, 0.0);
        let mut ms = MissionService::default();
        let mut tx = EdgeTexts::default();
        let mut out = Vec::new();
        ms.count(0.0, 3, GCS, &count(3), &mut ap, &mut tx, &mut out);
        assert_eq!(requested(&out), vec![0]);
        assert_eq!(out[0].0, Dest::Link(3));
        for (seq, it) in plan().into_iter().enumerate() {
            out.clear();
            ms.item(
                0.1,
                3,
                GCS,
                &wire(seq as u16, it),
                &mut ap,
                &mut tx,
                &mut out,
            );
        }
        assert_eq!(
            acks(&out),
            vec![(Dest::Link(3), MavMissionResult::MAV_MISSION_ACCEPTED)]
        );
        assert!(!ms.uploading());
        assert_eq!(ap.mission(), &plan()[..]);
        assert!(ap.take_mission_dirty(), "the new mission is to be saved");
        assert!(said(&mut tx, &mut ap).contains(&"Mission received: 2 items".to_string()));

        // Download: the count with the mission's id, then each item.
        out.clear();
        ms.request_list(
            4,
            GCS,
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            &ap,
            &mut out,
        );
        let MavMessage::MISSION_COUNT(c) = &out[0].1 else {
            panic!("{out:?}");
        };
        assert_eq!((c.count, c.opaque_id), (3, mission_id(&plan())));
        assert_ne!(c.opaque_id, 0);
        for seq in 0..3u16 {
            out.clear();
            let t = MavMissionType::MAV_MISSION_TYPE_MISSION;
            ms.request(4, GCS, seq, t, true, &ap, &mut out);
            let MavMessage::MISSION_ITEM_INT(it) = &out[0].1 else {
                panic!("{out:?}");
            };
            assert_eq!(out[0].0, Dest::Link(4));
            assert_eq!(
                (it.seq, it.x, it.y),
                (seq, plan()[seq as usize].x, plan()[seq as usize].y)
            );
        }
        out.clear();
        let t = MavMissionType::MAV_MISSION_TYPE_MISSION;
        ms.request(4, GCS, 3, t, true, &ap, &mut out);
        assert_eq!(
            acks(&out),
            vec![(
                Dest::Link(4),
                MavMissionResult::MAV_MISSION_INVALID_SEQUENCE
            )]
        );
    }

    #[test]
    fn a_lost_item_is_asked_again_then_the_upload_times_out() {
        let mut ap = with_mission();
        let before = ap.mission().to_vec();
        let mut ms = MissionService::default();
        let mut tx = EdgeTexts::default();
        let mut out = Vec::new();
        ms.count(0.0, 0, GCS, &count(3), &mut ap, &mut tx, &mut out);
        ms.item(0.1, 0, GCS, &wire(0, plan()[0]), &mut ap, &mut tx, &mut out);
        assert_eq!(requested(&out), vec![0, 1]);
        // Item 1 is lost: nothing before ITEM_RETRY_S, then asked again.
        out.clear();
        ms.tick(0.1 + ITEM_RETRY_S - 0.05, &mut ap, &mut tx, &mut out);
        assert!(requested(&out).is_empty(), "{out:?}");
        ms.tick(0.1 + ITEM_RETRY_S + 0.05, &mut ap, &mut tx, &mut out);
        assert_eq!(requested(&out), vec![1]);
        // One from the future is no progress: ask again for the one missing.
        out.clear();
        ms.item(1.3, 0, GCS, &wire(2, plan()[2]), &mut ap, &mut tx, &mut out);
        assert_eq!(requested(&out), vec![1]);
        // No progress for UPLOAD_TIMEOUT_S since item 0: cancelled, mission unchanged.
        out.clear();
        ms.tick(0.1 + UPLOAD_TIMEOUT_S + 0.05, &mut ap, &mut tx, &mut out);
        assert_eq!(
            acks(&out),
            vec![(
                Dest::Link(0),
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
            )]
        );
        assert!(!ms.uploading());
        assert_eq!(ap.mission(), &before[..]);
        assert!(said(&mut tx, &mut ap)
            .contains(&"Mission upload timed out at item 1; mission unchanged".to_string()));
    }

    #[test]
    fn a_partial_or_foreign_upload_changes_nothing() {
        use MavMissionResult::*;
        let mut ap = with_mission();
        let before = ap.mission().to_vec();
        let mut ms = MissionService::default();
        let mut tx = EdgeTexts::default();
        let mut out = Vec::new();
        ms.count(0.0, 0, GCS, &count(3), &mut ap, &mut tx, &mut out);
        ms.item(0.1, 0, GCS, &wire(0, plan()[0]), &mut ap, &mut tx, &mut out);
        // Another ground station is refused while this upload runs.
        out.clear();
        ms.count(0.2, 1, OTHER, &count(2), &mut ap, &mut tx, &mut out);
        ms.item(
            0.2,
            1,
            OTHER,
            &wire(1, plan()[1]),
            &mut ap,
            &mut tx,
            &mut out,
        );
        assert_eq!(
            acks(&out),
            vec![
                (Dest::Link(1), MAV_MISSION_DENIED),
                (Dest::Link(1), MAV_MISSION_DENIED)
            ]
        );
        assert!(ms.uploading());
        // An item the vehicle cannot fly ends the upload; nothing changed.
        out.clear();
        let mut bad = plan()[1];
        bad.command = 9999;
        ms.item(0.3, 0, GCS, &wire(1, bad), &mut ap, &mut tx, &mut out);
        assert_eq!(acks(&out), vec![(Dest::Link(0), MAV_MISSION_UNSUPPORTED)]);
        assert!(!ms.uploading());
        assert_eq!(ap.mission(), &before[..]);
        assert!(!ap.take_mission_dirty());
        // A cancellation from the uploader drops its upload too.
        ms.count(1.0, 0, GCS, &count(3), &mut ap, &mut tx, &mut out);
        assert!(ms.uploading());
        let cancel = MISSION_ACK_DATA {
            mavtype: MAV_MISSION_OPERATION_CANCELLED,
            ..Default::default()
        };
        ms.ack_in(OTHER, &cancel);
        assert!(ms.uploading(), "only the uploader can cancel");
        ms.ack_in(GCS, &cancel);
        assert!(!ms.uploading());
        assert_eq!(ap.mission(), &before[..]);
    }

    #[test]
    fn too_many_items_and_clearing() {
        use MavMissionResult::*;
        let mut ap = with_mission();
        let mut ms = MissionService::default();
        let mut tx = EdgeTexts::default();
        let mut out = Vec::new();
        ms.count(
            0.0,
            0,
            GCS,
            &count(MAX_ITEMS as u16 + 1),
            &mut ap,
            &mut tx,
            &mut out,
        );
        assert_eq!(acks(&out), vec![(Dest::Link(0), MAV_MISSION_NO_SPACE)]);
        assert_eq!(ap.mission().len(), 2);
        out.clear();
        ms.clear_all(
            0,
            GCS,
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            &mut ap,
            &mut tx,
            &mut out,
        );
        assert_eq!(acks(&out), vec![(Dest::Link(0), MAV_MISSION_ACCEPTED)]);
        assert!(ap.mission().len() <= 1);
        assert!(said(&mut tx, &mut ap).contains(&"Mission cleared".to_string()));
    }

    #[test]
    fn upload_timeout_runs_on_the_ground_station_clock() {
        use crate::gcs::server::GcsServer;
        fn upload_started(server: &mut GcsServer, ap: &mut Autopilot, t: f64) {
            let msg = MavMessage::MISSION_COUNT(count(3));
            let (mut out, mut fx) = (Vec::new(), Vec::new());
            server.handle(t, 0, GCS, &msg, ap, &mut out, &mut fx);
            assert!(server.mission().uploading());
        }
        fn timed_out(server: &mut GcsServer, ap: &mut Autopilot) -> bool {
            server
                .drain_texts(ap)
                .iter()
                .any(|(_, t)| t.contains("timed out"))
        }
        // Vehicle time alone (lockstep, tests): 6 s of it without progress.
        let mut ap = Autopilot::new(ParamStore::new(), HOME, 0.0);
        let mut server = GcsServer::new(0);
        upload_started(&mut server, &mut ap, 0.0);
        let mut out = Vec::new();
        server.tick(UPLOAD_TIMEOUT_S + 0.1, &mut ap, &mut out);
        assert!(timed_out(&mut server, &mut ap) && !server.mission().uploading());
        // With a link clock: 100 s of vehicle time in 1 s of the ground
        // station's (a fast SITL) is no timeout; 6 s of its own is.
        let mut ap = Autopilot::new(ParamStore::new(), HOME, 0.0);
        let mut server = GcsServer::new(0);
        server.set_link_clock(50.0);
        upload_started(&mut server, &mut ap, 0.0);
        server.set_link_clock(51.0);
        server.tick(100.0, &mut ap, &mut out);
        assert!(!timed_out(&mut server, &mut ap) && server.mission().uploading());
        server.set_link_clock(50.0 + UPLOAD_TIMEOUT_S + 0.1);
        server.tick(100.05, &mut ap, &mut out);
        assert!(timed_out(&mut server, &mut ap) && !server.mission().uploading());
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
