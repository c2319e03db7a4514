#![allow(deprecated)]

//! GUIDED targets from SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED, as
//! ArduPilot Rover takes them: acted on only in GUIDED, position unless its
//! bits are masked out, else velocity (which lapses after 3 s without a
//! refresh). These messages have no acknowledgement; a refusal is a status text.

use super::mav::*;
use super::texts::EdgeTexts;
use crate::navigation::geo::GeoPoint;
use crate::vehicle::{Autopilot, Mode, VehicleCommand};

const IGNORE_X: u16 = 1;
const IGNORE_Y: u16 = 2;
const IGNORE_VX: u16 = 8;
const IGNORE_VY: u16 = 16;

enum Target {
    Position { north_m: f64, east_m: f64 },
    Velocity { north_mps: f64, east_mps: f64 },
    None,
}

fn decode(mask: u16, x: f64, y: f64, vx: f64, vy: f64) -> Target {
    if mask & (IGNORE_X | IGNORE_Y) == 0 {
        Target::Position {
            north_m: x,
            east_m: y,
        }
    } else if mask & (IGNORE_VX | IGNORE_VY) == 0 {
        Target::Velocity {
            north_mps: vx,
            east_mps: vy,
        }
    } else {
        Target::None
    }
}

/// Rotate a body-frame vector (forward, right) to (north, east); yaw is clockwise from North.
fn body_to_ne(yaw_rad: f64, fwd: f64, right: f64) -> (f64, f64) {
    let (s, c) = yaw_rad.sin_cos();
    (fwd * c - right * s, fwd * s + right * c)
}

/// SET_POSITION_TARGET_GLOBAL_INT.
pub fn position_target_global(
    t: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
    ap: &mut Autopilot,
    texts: &mut EdgeTexts,
) {
    if ap.mode() != Mode::Guided {
        return;
    }
    use MavFrame::*;
    if !matches!(
        t.coordinate_frame,
        MAV_FRAME_GLOBAL
            | MAV_FRAME_GLOBAL_INT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT
            | MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
    ) {
        texts.say(
            ap,
            crate::vehicle::Severity::Warning,
            format!("Position target refused: frame {:?}", t.coordinate_frame),
        );
        return;
    }
    match decode(
        t.type_mask.bits(),
        t.lat_int as f64 * 1e-7,
        t.lon_int as f64 * 1e-7,
        t.vx as f64,
        t.vy as f64,
    ) {
        Target::Position {
            north_m: lat,
            east_m: lon,
            ..
        } => {
            let _ = ap.apply(VehicleCommand::GuidedGoto(GeoPoint::new(
                lat,
                lon,
                t.alt as f64,
            )));
        }
        Target::Velocity {
            north_mps,
            east_mps,
        } => {
            let _ = ap.apply(VehicleCommand::GuidedVelocity {
                north_mps,
                east_mps,
            });
        }
        Target::None => {}
    }
}

/// SET_POSITION_TARGET_LOCAL_NED: local, offset or body frame.
pub fn position_target_local(
    t: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    ap: &mut Autopilot,
    texts: &mut EdgeTexts,
) {
    if ap.mode() != Mode::Guided {
        return;
    }
    use MavFrame::*;
    let s = ap.snapshot();
    let target = decode(
        t.type_mask.bits(),
        t.x as f64,
        t.y as f64,
        t.vx as f64,
        t.vy as f64,
    );
    let (relative, body) = match t.coordinate_frame {
        MAV_FRAME_LOCAL_NED => (false, false),
        MAV_FRAME_LOCAL_OFFSET_NED => (true, false),
        MAV_FRAME_BODY_NED | MAV_FRAME_BODY_OFFSET_NED | MAV_FRAME_BODY_FRD => (true, true),
        other => {
            texts.say(
                ap,
                crate::vehicle::Severity::Warning,
                format!("Position target refused: frame {other:?}"),
            );
            return;
        }
    };
    match target {
        Target::Position {
            north_m, east_m, ..
        } => {
            let (n, e) = if body {
                body_to_ne(s.yaw_rad, north_m, east_m)
            } else {
                (north_m, east_m)
            };
            let p = if relative {
                s.position.offset(n, e)
            } else {
                s.origin.offset(n, e)
            };
            let _ = ap.apply(VehicleCommand::GuidedGoto(p));
        }
        Target::Velocity {
            north_mps,
            east_mps,
        } => {
            let (n, e) = if body {
                body_to_ne(s.yaw_rad, north_mps, east_mps)
            } else {
                (north_mps, east_mps)
            };
            let _ = ap.apply(VehicleCommand::GuidedVelocity {
                north_mps: n,
                east_mps: e,
            });
        }
        Target::None => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn body_rotation() {
        // Facing East (yaw 90° clockwise from North): forward is East, right is South.
        let (n, e) = body_to_ne(std::f64::consts::FRAC_PI_2, 1.0, 0.0);
        assert!(n.abs() < 1e-12 && (e - 1.0).abs() < 1e-12);
        let (n, e) = body_to_ne(std::f64::consts::FRAC_PI_2, 0.0, 1.0);
        assert!((n + 1.0).abs() < 1e-12 && e.abs() < 1e-12);
    }

    #[test]
    fn mask_selects_position_then_velocity() {
        assert!(matches!(
            decode(0, 1.0, 2.0, 0.0, 0.0),
            Target::Position { .. }
        ));
        assert!(matches!(
            decode(IGNORE_X | IGNORE_Y | 4, 0.0, 0.0, 1.0, 0.0),
            Target::Velocity { .. }
        ));
        assert!(matches!(decode(0xFFF, 0.0, 0.0, 0.0, 0.0), Target::None));
    }
}
