//! QGroundControl `.plan` files (JSON) imported as mission items.
//!
//! A plan's `mission.items` holds `SimpleItem`s — one MAVLink mission item
//! each: `command`, `frame`, `params` (seven numbers: param1–4, latitude,
//! longitude, altitude; `null` where QGroundControl leaves one unset),
//! `autoContinue` and `doJumpId` — and `ComplexItem`s (surveys, corridor
//! scans, structure scans), which QGroundControl expands into waypoints
//! only when it uploads. Those are refused with a clear error: expand them
//! in QGroundControl first (upload, then download the mission, then save).
//! `plannedHomePosition` becomes item 0 (home). A DO_JUMP's param1 in a
//! plan is the target's `doJumpId`, translated here into a sequence number.
//!
//! The plan's `geoFence` (`polygons` of `[lat, lon]` vertices and `circles`
//! with a `center` and `radius`, each with an `inclusion` flag, and an
//! optional `breachReturn`) becomes a fence list and its `rallyPoints`
//! (`points` of `[lat, lon, alt]`) a rally list, as QGroundControl uploads
//! them (MAV_MISSION_TYPE_FENCE and RALLY); both are checked as the vehicle
//! checks an upload. [`render`] writes the three lists back as a plan.

use super::fence::{
    Fence, FenceError, CMD_FENCE_CIRCLE_EXCLUSION, CMD_FENCE_CIRCLE_INCLUSION,
    CMD_FENCE_POLYGON_EXCLUSION, CMD_FENCE_POLYGON_INCLUSION, CMD_FENCE_RETURN_POINT,
    CMD_RALLY_POINT, MAX_FENCE_ITEMS, MAX_RALLY_POINTS,
};
use super::item::{MissionItem, FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, MAX_ITEMS};
use crate::navigation::geo::{GeoPoint, LocalFrame};
use serde_json::Value;
use thiserror::Error;

/// Why a plan could not be imported.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum PlanError {
    #[error("not JSON: {0}")]
    Json(String),
    #[error("not a QGroundControl plan: {0}")]
    NotAPlan(String),
    #[error("mission item {index}: {reason}")]
    Item { index: usize, reason: String },
    #[error(
        "mission item {index} is a ComplexItem ({kind}); only SimpleItems can be imported: \
         expand it into waypoints in QGroundControl (upload the plan to a vehicle or SITL, \
         download it again and save) and import that"
    )]
    Complex { index: usize, kind: String },
    #[error("too many items ({0})")]
    TooMany(usize),
    /// A geofence shape the vehicle would refuse; `zone` names it in the plan.
    #[error("geoFence {zone}: {}", .error.problem)]
    Fence { zone: String, error: FenceError },
    #[error("geoFence: {0}")]
    FenceFormat(String),
    #[error("rallyPoints: {0}")]
    Rally(String),
}

/// An imported plan: the mission (item 0 = home), the fence and rally
/// lists (empty when the plan has none), and what was left out.
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    pub items: Vec<MissionItem>,
    pub fence: Vec<MissionItem>,
    pub rally: Vec<MissionItem>,
    pub warnings: Vec<String>,
}

/// A fence or rally item at `lat`, `lon` (degrees).
fn list_item(command: u16, frame: u8, p1: f32, lat: f64, lon: f64, alt: f64) -> MissionItem {
    MissionItem {
        command,
        frame,
        params: [p1, 0.0, 0.0, 0.0],
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: alt as f32,
        autocontinue: true,
    }
}

/// `[lat, lon]` or `[lat, lon, alt]` as numbers on the globe.
fn lat_lon(v: &Value) -> Option<(f64, f64, f64)> {
    let a = v.as_array()?;
    let lat = a.first()?.as_f64()?;
    let lon = a.get(1)?.as_f64()?;
    let alt = a.get(2).and_then(Value::as_f64).unwrap_or(0.0);
    (lat.is_finite()
        && lon.is_finite()
        && alt.is_finite()
        && lat.abs() <= 90.0
        && lon.abs() <= 180.0)
        .then_some((lat, lon, alt))
}

/// The plan's `geoFence` as a fence list, each shape checked; `home` is
/// the frame the shapes are checked in.
fn parse_fence(f: &Value, home: GeoPoint) -> Result<Vec<MissionItem>, PlanError> {
    let bad = |what: String| PlanError::FenceFormat(what);
    let mut items = Vec::new();
    // The plan's name of the zone each fence item belongs to.
    let mut names: Vec<String> = Vec::new();
    let empty = Vec::new();
    let polygons = match f.get("polygons") {
        None | Some(Value::Null) => &empty,
        Some(v) => v
            .as_array()
            .ok_or_else(|| bad("polygons is not a list".into()))?,
    };
    for (k, p) in polygons.iter().enumerate() {
        let inclusion = p.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let vertices = p
            .get("polygon")
            .and_then(Value::as_array)
            .ok_or_else(|| bad(format!("polygon {k} has no \"polygon\" list of vertices")))?;
        let cmd = if inclusion {
            CMD_FENCE_POLYGON_INCLUSION
        } else {
            CMD_FENCE_POLYGON_EXCLUSION
        };
        for (i, v) in vertices.iter().enumerate() {
            let (lat, lon, _) = lat_lon(v)
                .ok_or_else(|| bad(format!("polygon {k} vertex {i} is not [lat, lon]")))?;
            items.push(list_item(
                cmd,
                FRAME_GLOBAL,
                vertices.len() as f32,
                lat,
                lon,
                0.0,
            ));
            names.push(format!("polygon {k}"));
        }
        if vertices.is_empty() {
            return Err(bad(format!("polygon {k} has no vertices")));
        }
    }
    let circles = match f.get("circles") {
        None | Some(Value::Null) => &empty,
        Some(v) => v
            .as_array()
            .ok_or_else(|| bad("circles is not a list".into()))?,
    };
    for (k, c) in circles.iter().enumerate() {
        let inclusion = c.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
        let circle = c.get("circle").unwrap_or(c);
        let (lat, lon, _) = circle
            .get("center")
            .and_then(lat_lon)
            .ok_or_else(|| bad(format!("circle {k} has no center [lat, lon]")))?;
        let radius = circle
            .get("radius")
            .and_then(Value::as_f64)
            .ok_or_else(|| bad(format!("circle {k} has no radius")))?;
        let cmd = if inclusion {
            CMD_FENCE_CIRCLE_INCLUSION
        } else {
            CMD_FENCE_CIRCLE_EXCLUSION
        };
        items.push(list_item(cmd, FRAME_GLOBAL, radius as f32, lat, lon, 0.0));
        names.push(format!("circle {k}"));
    }
    if let Some(r) = f.get("breachReturn").filter(|v| !v.is_null()) {
        let (lat, lon, alt) =
            lat_lon(r).ok_or_else(|| bad("breachReturn is not [lat, lon, alt]".into()))?;
        // QGroundControl writes [0, 0, 0] when there is none.
        if !(lat == 0.0 && lon == 0.0) {
            items.push(list_item(
                CMD_FENCE_RETURN_POINT,
                FRAME_GLOBAL,
                0.0,
                lat,
                lon,
                alt,
            ));
            names.push("breachReturn".into());
        }
    }
    if items.len() > MAX_FENCE_ITEMS {
        return Err(bad(format!(
            "{} fence items, the vehicle holds at most {MAX_FENCE_ITEMS}",
            items.len()
        )));
    }
    Fence::from_items(items.clone(), &LocalFrame::new(home)).map_err(|error| PlanError::Fence {
        zone: names.get(error.item).cloned().unwrap_or_default(),
        error,
    })?;
    Ok(items)
}

/// The plan's `rallyPoints` as a rally list.
fn parse_rally(r: &Value) -> Result<Vec<MissionItem>, PlanError> {
    let Some(points) = r.get("points").filter(|v| !v.is_null()) else {
        return Ok(Vec::new());
    };
    let points = points
        .as_array()
        .ok_or_else(|| PlanError::Rally("points is not a list".into()))?;
    if points.len() > MAX_RALLY_POINTS {
        return Err(PlanError::Rally(format!(
            "{} points, the vehicle holds at most {MAX_RALLY_POINTS}",
            points.len()
        )));
    }
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (lat, lon, alt) = lat_lon(p)
                .ok_or_else(|| PlanError::Rally(format!("point {i} is not [lat, lon, alt]")))?;
            Ok(list_item(
                CMD_RALLY_POINT,
                FRAME_GLOBAL_RELATIVE_ALT,
                0.0,
                lat,
                lon,
                alt,
            ))
        })
        .collect()
}

fn number(v: Option<&Value>, what: &str, index: usize) -> Result<Option<f64>, PlanError> {
    match v {
        None | Some(Value::Null) => Ok(None),
        Some(Value::Number(n)) => n.as_f64().map(Some).ok_or_else(|| PlanError::Item {
            index,
            reason: format!("{what} is not a number"),
        }),
        Some(other) => Err(PlanError::Item {
            index,
            reason: format!("{what} is not a number: {other}"),
        }),
    }
}

fn deg_to_e7(d: f64, what: &str, index: usize) -> Result<i32, PlanError> {
    if !d.is_finite() || d.abs() > 180.0 {
        return Err(PlanError::Item {
            index,
            reason: format!("{what} {d} is not a valid angle"),
        });
    }
    Ok((d * 1e7).round() as i32)
}

/// Parse a `.plan` file's text into mission items (item 0 = home), each validated.
pub fn parse(text: &str) -> Result<Imported, PlanError> {
    let root: Value = serde_json::from_str(text).map_err(|e| PlanError::Json(e.to_string()))?;
    match root.get("fileType").and_then(Value::as_str) {
        Some("Plan") => {}
        Some(other) => {
            return Err(PlanError::NotAPlan(format!(
                "fileType is {other:?}, not \"Plan\""
            )))
        }
        None => return Err(PlanError::NotAPlan("no \"fileType\": \"Plan\"".into())),
    }
    let mission = root
        .get("mission")
        .ok_or_else(|| PlanError::NotAPlan("no \"mission\" object".into()))?;
    let home = mission
        .get("plannedHomePosition")
        .and_then(Value::as_array)
        .ok_or_else(|| PlanError::NotAPlan("no \"plannedHomePosition\" [lat, lon, alt]".into()))?;
    let home_num = |i: usize, what: &str| -> Result<f64, PlanError> {
        home.get(i)
            .and_then(Value::as_f64)
            .filter(|v| v.is_finite())
            .ok_or_else(|| PlanError::NotAPlan(format!("plannedHomePosition has no {what}")))
    };
    let (hlat, hlon, halt) = (
        home_num(0, "latitude")?,
        home_num(1, "longitude")?,
        home_num(2, "altitude")?,
    );
    if hlat.abs() > 90.0 || hlon.abs() > 180.0 {
        return Err(PlanError::NotAPlan(format!(
            "plannedHomePosition {hlat}, {hlon} is not a position"
        )));
    }
    let mut items = vec![MissionItem {
        command: 16,
        frame: FRAME_GLOBAL,
        params: [0.0; 4],
        x: (hlat * 1e7).round() as i32,
        y: (hlon * 1e7).round() as i32,
        z: halt as f32,
        autocontinue: true,
    }];
    let list = mission
        .get("items")
        .and_then(Value::as_array)
        .ok_or_else(|| PlanError::NotAPlan("no \"mission.items\" list".into()))?;
    if list.len() + 1 > MAX_ITEMS {
        return Err(PlanError::TooMany(list.len() + 1));
    }
    // doJumpId → sequence number, for DO_JUMP targets.
    let mut jump_ids = std::collections::HashMap::new();
    for (k, entry) in list.iter().enumerate() {
        let index = k + 1;
        let kind = entry.get("type").and_then(Value::as_str).unwrap_or("");
        match kind {
            "SimpleItem" => {}
            "ComplexItem" => {
                let what = entry
                    .get("complexItemType")
                    .and_then(Value::as_str)
                    .unwrap_or("unknown")
                    .to_string();
                return Err(PlanError::Complex { index, kind: what });
            }
            other => {
                return Err(PlanError::Item {
                    index,
                    reason: format!("unknown item type {other:?}"),
                })
            }
        }
        let int = |key: &str, max: f64| -> Result<f64, PlanError> {
            match number(entry.get(key), key, index)? {
                Some(v) if v.fract() == 0.0 && (0.0..=max).contains(&v) => Ok(v),
                Some(v) => Err(PlanError::Item {
                    index,
                    reason: format!("{key} {v} is out of range"),
                }),
                None => Err(PlanError::Item {
                    index,
                    reason: format!("no {key}"),
                }),
            }
        };
        let command = int("command", u16::MAX as f64)? as u16;
        let frame = int("frame", u8::MAX as f64)? as u8;
        let params = entry
            .get("params")
            .and_then(Value::as_array)
            .filter(|p| p.len() == 7)
            .ok_or_else(|| PlanError::Item {
                index,
                reason: "params must be a list of 7 numbers".into(),
            })?;
        let mut p = [0f64; 7];
        for (i, v) in params.iter().enumerate() {
            // QGroundControl writes null for a value it leaves unset (NaN on the wire).
            p[i] = number(Some(v), &format!("params[{i}]"), index)?.unwrap_or(0.0);
        }
        let autocontinue = entry
            .get("autoContinue")
            .and_then(Value::as_bool)
            .unwrap_or(true);
        if let Some(id) = entry.get("doJumpId").and_then(Value::as_u64) {
            jump_ids.insert(id, index);
        }
        items.push(MissionItem {
            command,
            frame,
            params: [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32],
            x: deg_to_e7(p[4], "latitude", index)?,
            y: deg_to_e7(p[5], "longitude", index)?,
            z: p[6] as f32,
            autocontinue,
        });
    }
    for (index, item) in items.iter_mut().enumerate().skip(1) {
        if item.command == 177 {
            let id = item.params[0];
            let seq = (id.fract() == 0.0 && id >= 0.0)
                .then(|| jump_ids.get(&(id as u64)))
                .flatten()
                .ok_or_else(|| PlanError::Item {
                    index,
                    reason: format!("DO_JUMP to doJumpId {id}, which no item has"),
                })?;
            item.params[0] = *seq as f32;
        }
    }
    let count = items.len();
    for (index, item) in items.iter().enumerate().skip(1) {
        item.validate(count).map_err(|e| PlanError::Item {
            index,
            reason: e.to_string(),
        })?;
    }
    let home = GeoPoint::new(hlat, hlon, halt);
    let fence = match root.get("geoFence") {
        Some(f) if !f.is_null() => parse_fence(f, home)?,
        _ => Vec::new(),
    };
    let rally = match root.get("rallyPoints") {
        Some(r) if !r.is_null() => parse_rally(r)?,
        _ => Vec::new(),
    };
    Ok(Imported {
        items,
        fence,
        rally,
        warnings: Vec::new(),
    })
}

/// Render a mission (item 0 = home), a fence list and a rally list as a
/// QGroundControl plan (`SimpleItem`s with `doJumpId` = sequence number,
/// so a DO_JUMP's target reads back unchanged).
pub fn render(items: &[MissionItem], fence: &[MissionItem], rally: &[MissionItem]) -> String {
    use serde_json::json;
    let deg = |e7: i32| f64::from(e7) * 1e-7;
    let home = items
        .first()
        .map(|h| json!([deg(h.x), deg(h.y), h.z]))
        .unwrap_or_else(|| json!([0.0, 0.0, 0.0]));
    let mission_items: Vec<Value> = items
        .iter()
        .enumerate()
        .skip(1)
        .map(|(seq, it)| {
            json!({
                "type": "SimpleItem",
                "autoContinue": it.autocontinue,
                "command": it.command,
                "doJumpId": seq,
                "frame": it.frame,
                "params": [it.params[0], it.params[1], it.params[2], it.params[3],
                           deg(it.x), deg(it.y), it.z],
            })
        })
        .collect();
    let mut polygons = Vec::new();
    let mut circles = Vec::new();
    let mut breach_return = json!([0.0, 0.0, 0.0]);
    let mut i = 0;
    while i < fence.len() {
        let it = &fence[i];
        match it.command {
            CMD_FENCE_POLYGON_INCLUSION | CMD_FENCE_POLYGON_EXCLUSION => {
                let n = (it.params[0].max(1.0) as usize).min(fence.len() - i);
                let vertices: Vec<Value> = fence[i..i + n]
                    .iter()
                    .map(|v| json!([deg(v.x), deg(v.y)]))
                    .collect();
                polygons.push(json!({
                    "inclusion": it.command == CMD_FENCE_POLYGON_INCLUSION,
                    "polygon": vertices,
                    "version": 1,
                }));
                i += n;
            }
            CMD_FENCE_CIRCLE_INCLUSION | CMD_FENCE_CIRCLE_EXCLUSION => {
                circles.push(json!({
                    "circle": {"center": [deg(it.x), deg(it.y)], "radius": it.params[0]},
                    "inclusion": it.command == CMD_FENCE_CIRCLE_INCLUSION,
                    "version": 1,
                }));
                i += 1;
            }
            CMD_FENCE_RETURN_POINT => {
                breach_return = json!([deg(it.x), deg(it.y), it.z]);
                i += 1;
            }
            _ => i += 1,
        }
    }
    let points: Vec<Value> = rally
        .iter()
        .map(|p| json!([deg(p.x), deg(p.y), p.z]))
        .collect();
    let plan = json!({
        "fileType": "Plan",
        "groundStation": "trikepilot",
        "version": 1,
        "geoFence": {
            "breachReturn": breach_return,
            "circles": circles,
            "polygons": polygons,
            "version": 2,
        },
        "mission": {
            "cruiseSpeed": 2,
            "firmwareType": 3,
            "hoverSpeed": 5,
            "items": mission_items,
            "plannedHomePosition": home,
            "vehicleType": 10,
            "version": 2,
        },
        "rallyPoints": {"points": points, "version": 2},
    });
    let mut text = serde_json::to_string_pretty(&plan).unwrap_or_default();
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLAN: &str = r#"{
      "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
      "geoFence": {"circles": [], "polygons": [], "version": 2},
      "rallyPoints": {"points": [], "version": 2},
      "mission": {
        "cruiseSpeed": 2, "firmwareType": 3, "hoverSpeed": 5, "vehicleType": 10, "version": 2,
        "plannedHomePosition": [22.319, 87.3091, 40],
        "items": [
          {"type": "SimpleItem", "autoContinue": true, "command": 16, "doJumpId": 1, "frame": 3,
           "params": [0, 0, 0, null, 22.3191809, 87.3091, 0], "Altitude": 0, "AltitudeMode": 1, "AMSLAltAboveTerrain": null},
          {"type": "SimpleItem", "autoContinue": true, "command": 178, "doJumpId": 2, "frame": 2,
           "params": [1, 1.5, -1, 0, 0, 0, 0]},
          {"type": "SimpleItem", "autoContinue": true, "command": 16, "doJumpId": 3, "frame": 3,
           "params": [0, 0, 0, null, 22.3191809, 87.3092942, 0]},
          {"type": "SimpleItem", "autoContinue": true, "command": 177, "doJumpId": 4, "frame": 2,
           "params": [3, 2, 0, 0, 0, 0, 0]}
        ]
      }
    }"#;

    #[test]
    fn simple_items_become_mission_items() {
        let m = parse(PLAN).unwrap();
        assert!(m.warnings.is_empty());
        assert_eq!(m.items.len(), 5);
        assert_eq!(m.items[0].x, 223_190_000);
        assert_eq!(m.items[0].z, 40.0);
        assert_eq!(m.items[1].x, 223_191_809);
        assert_eq!(m.items[1].frame, 3);
        assert_eq!(m.items[1].params[3], 0.0);
        assert_eq!(m.items[2].command, 178);
        assert_eq!(m.items[2].params[1], 1.5);
        assert_eq!(m.items[4].params[0], 3.0);
    }

    #[test]
    fn do_jump_targets_are_translated_from_jump_ids() {
        let text = PLAN
            .replace("\"doJumpId\": 3", "\"doJumpId\": 7")
            .replace("[3, 2, 0, 0, 0, 0, 0]", "[7, 2, 0, 0, 0, 0, 0]");
        let m = parse(&text).unwrap();
        assert_eq!(m.items[4].params[0], 3.0);
        let bad = PLAN.replace("[3, 2, 0, 0, 0, 0, 0]", "[9, 2, 0, 0, 0, 0, 0]");
        assert!(matches!(parse(&bad), Err(PlanError::Item { index: 4, .. })));
    }

    #[test]
    fn complex_items_and_bad_files_are_refused_clearly() {
        let text = PLAN.replace(
            r#"{"type": "SimpleItem", "autoContinue": true, "command": 178"#,
            r#"{"type": "ComplexItem", "complexItemType": "survey", "command": 178"#,
        );
        let e = parse(&text).unwrap_err();
        assert!(
            matches!(&e, PlanError::Complex { index: 2, kind } if kind == "survey"),
            "{e}"
        );
        assert!(e.to_string().contains("expand it into waypoints"));
        assert!(matches!(parse("{"), Err(PlanError::Json(_))));
        assert!(matches!(
            parse(r#"{"fileType": "GeoFence"}"#),
            Err(PlanError::NotAPlan(_))
        ));
        let unsupported = PLAN.replace("\"command\": 178", "\"command\": 206");
        assert!(matches!(
            parse(&unsupported),
            Err(PlanError::Item { index: 2, .. })
        ));
    }

    /// A field boundary, a pond and a tree (a circle), a breach return
    /// point and two rally points, as QGroundControl 4 writes them.
    const FIELD: &str = r#""geoFence": {
        "breachReturn": [22.3189, 87.3091, 40],
        "circles": [{"circle": {"center": [22.319, 87.3094], "radius": 5}, "inclusion": false, "version": 1}],
        "polygons": [
          {"inclusion": true, "polygon": [[22.3185, 87.3086], [22.3185, 87.3096], [22.3195, 87.3096], [22.3195, 87.3086]], "version": 1},
          {"inclusion": false, "polygon": [[22.3192, 87.3090], [22.3192, 87.3092], [22.3194, 87.3092], [22.3194, 87.3090]], "version": 1}
        ],
        "version": 2},
      "rallyPoints": {"points": [[22.3190, 87.3087, 40], [22.3194, 87.3095, 41.5]], "version": 2},"#;

    fn field_plan() -> String {
        PLAN.replace(
            r#""geoFence": {"circles": [], "polygons": [], "version": 2},
      "rallyPoints": {"points": [], "version": 2},"#,
            FIELD,
        )
    }

    #[test]
    fn a_plans_fence_and_rally_points_are_imported() {
        let m = parse(&field_plan()).unwrap();
        assert!(m.warnings.is_empty());
        let cmds: Vec<u16> = m.fence.iter().map(|i| i.command).collect();
        assert_eq!(
            cmds,
            vec![5001, 5001, 5001, 5001, 5002, 5002, 5002, 5002, 5004, 5000]
        );
        assert!(m.fence[..8].iter().all(|i| i.params[0] == 4.0));
        assert_eq!(m.fence[8].params[0], 5.0);
        assert_eq!((m.fence[8].x, m.fence[8].y), (223_190_000, 873_094_000));
        assert_eq!(m.fence[9].x, 223_189_000);
        assert_eq!(m.rally.len(), 2);
        assert_eq!(m.rally[1].command, 5100);
        assert_eq!((m.rally[1].x, m.rally[1].z), (223_194_000, 41.5));
        let f = Fence::from_items(
            m.fence.clone(),
            &LocalFrame::new(GeoPoint::new(22.319, 87.3091, 0.0)),
        )
        .unwrap();
        assert_eq!(f.zones.len(), 3);
        // No fence, no rally points: empty lists.
        let plain = parse(PLAN).unwrap();
        assert!(plain.fence.is_empty() && plain.rally.is_empty());
    }

    #[test]
    fn a_bad_fence_in_a_plan_names_its_shape() {
        // The pond's last two vertices swapped: a bow tie.
        let bow = field_plan().replace(
            "[22.3194, 87.3092], [22.3194, 87.3090]",
            "[22.3194, 87.3090], [22.3194, 87.3092]",
        );
        let e = parse(&bow).unwrap_err();
        assert_eq!(
            e.to_string(),
            "geoFence polygon 1: edges 1 and 3 cross (the polygon is self-intersecting)"
        );
        let two = field_plan().replace(
            "[[22.3192, 87.3090], [22.3192, 87.3092], [22.3194, 87.3092], [22.3194, 87.3090]]",
            "[[22.3192, 87.3090], [22.3192, 87.3092]]",
        );
        assert_eq!(
            parse(&two).unwrap_err().to_string(),
            "geoFence polygon 1: a polygon needs at least 3 vertices, it has 2"
        );
        let r0 = field_plan().replace(r#""radius": 5"#, r#""radius": 0"#);
        assert!(parse(&r0)
            .unwrap_err()
            .to_string()
            .starts_with("geoFence circle 0: "));
        let junk = field_plan().replace("[22.3190, 87.3087, 40]", "\"here\"");
        assert_eq!(
            parse(&junk).unwrap_err().to_string(),
            "rallyPoints: point 0 is not [lat, lon, alt]"
        );
    }

    #[test]
    fn a_rendered_plan_reads_back_the_same() {
        let m = parse(&field_plan()).unwrap();
        let text = render(&m.items, &m.fence, &m.rally);
        let again = parse(&text).unwrap();
        assert_eq!(again, m);
        // A mission alone: empty fence and rally sections.
        let plain = parse(PLAN).unwrap();
        let again = parse(&render(&plain.items, &[], &[])).unwrap();
        assert_eq!(again, plain);
    }
}
