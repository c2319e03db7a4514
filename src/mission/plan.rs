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
//! Geofence and rally points are not supported and are reported as warnings.

use super::item::{MissionItem, FRAME_GLOBAL, MAX_ITEMS};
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
}

/// An imported mission: items (0 = home) and what was left out.
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    pub items: Vec<MissionItem>,
    pub warnings: Vec<String>,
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
    let mut warnings = Vec::new();
    let non_empty = |v: Option<&Value>| v.and_then(Value::as_array).is_some_and(|a| !a.is_empty());
    if let Some(f) = root.get("geoFence") {
        if non_empty(f.get("polygons")) || non_empty(f.get("circles")) {
            warnings.push("the plan's geofence is not supported and was left out".into());
        }
    }
    if let Some(r) = root.get("rallyPoints") {
        if non_empty(r.get("points")) {
            warnings.push("the plan's rally points are not supported and were left out".into());
        }
    }
    Ok(Imported { items, warnings })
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

    #[test]
    fn fences_and_rally_points_are_reported() {
        let text = PLAN.replace(r#""points": []"#, r#""points": [[22.3, 87.3, 10]]"#);
        let m = parse(&text).unwrap();
        assert_eq!(m.warnings.len(), 1);
    }
}
