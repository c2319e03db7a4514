//! One mission item, stored as the protocol carries it (command number,
//! frame, four parameters, x/y as 1e7 degrees, z), validated once at upload
//! so that nothing unsupported is discovered while driving.

use thiserror::Error;

/// The most items a mission may hold.
pub const MAX_ITEMS: usize = 20_000;

/// Frames we accept for positions (global, altitude ignored) and for commands without one.
pub const FRAME_GLOBAL: u8 = 0;
pub const FRAME_MISSION: u8 = 2;
pub const FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;
pub const FRAME_GLOBAL_INT: u8 = 5;
pub const FRAME_GLOBAL_RELATIVE_ALT_INT: u8 = 6;
pub const FRAME_GLOBAL_TERRAIN_ALT: u8 = 10;
pub const FRAME_GLOBAL_TERRAIN_ALT_INT: u8 = 11;

/// The commands a mission may contain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// 16: drive to a point; p1 hold time (s), p2 acceptance radius (m, 0 = WP_RADIUS).
    Waypoint,
    /// 17: hold position forever.
    LoiterUnlimited,
    /// 19: hold position for p1 seconds.
    LoiterTime,
    /// 20: drive home.
    ReturnToLaunch,
    /// 93: wait p1 seconds (−1: until a time of day, unsupported here).
    NavDelay,
    /// 112: delay the next DO command by p1 seconds.
    ConditionDelay,
    /// 114: delay the next DO command until within p1 metres of the next waypoint.
    ConditionDistance,
    /// 177: jump to item p1, p2 times (−1 forever).
    DoJump,
    /// 178: p2 speed (m/s).
    DoChangeSpeed,
    /// 179: p1 = 1 current position, else x/y.
    DoSetHome,
}

impl Command {
    pub fn from_id(id: u16) -> Option<Command> {
        Some(match id {
            16 => Command::Waypoint,
            17 => Command::LoiterUnlimited,
            19 => Command::LoiterTime,
            20 => Command::ReturnToLaunch,
            93 => Command::NavDelay,
            112 => Command::ConditionDelay,
            114 => Command::ConditionDistance,
            177 => Command::DoJump,
            178 => Command::DoChangeSpeed,
            179 => Command::DoSetHome,
            _ => return None,
        })
    }

    /// Navigation commands move (or hold) the vehicle; others act at once.
    pub fn is_nav(self) -> bool {
        matches!(
            self,
            Command::Waypoint
                | Command::LoiterUnlimited
                | Command::LoiterTime
                | Command::ReturnToLaunch
                | Command::NavDelay
        )
    }

    /// Commands whose x/y are a position.
    pub fn has_position(self) -> bool {
        matches!(
            self,
            Command::Waypoint | Command::LoiterUnlimited | Command::LoiterTime | Command::DoSetHome
        )
    }
}

/// A mission item. Positions are 1e7 degrees, as MISSION_ITEM_INT carries them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    pub command: u16,
    pub frame: u8,
    pub params: [f32; 4],
    pub x: i32,
    pub y: i32,
    pub z: f32,
    pub autocontinue: bool,
}

impl MissionItem {
    pub fn waypoint(lat_deg: f64, lon_deg: f64) -> Self {
        MissionItem {
            command: 16,
            frame: FRAME_GLOBAL_RELATIVE_ALT,
            params: [0.0; 4],
            x: (lat_deg * 1e7).round() as i32,
            y: (lon_deg * 1e7).round() as i32,
            z: 0.0,
            autocontinue: true,
        }
    }

    pub fn lat_deg(&self) -> f64 {
        self.x as f64 * 1e-7
    }

    pub fn lon_deg(&self) -> f64 {
        self.y as f64 * 1e-7
    }

    pub fn kind(&self) -> Option<Command> {
        Command::from_id(self.command)
    }

    /// Check the item as the mission protocol would; `count` is the mission's length.
    pub fn validate(&self, count: usize) -> Result<Command, ItemError> {
        let cmd = Command::from_id(self.command).ok_or(ItemError::Unsupported(self.command))?;
        for (i, p) in self.params.iter().enumerate() {
            if !p.is_finite() {
                return Err(ItemError::InvalidParam(i as u8 + 1));
            }
        }
        if !self.z.is_finite() {
            return Err(ItemError::InvalidParam(7));
        }
        if cmd.has_position() {
            let ok_frame = matches!(
                self.frame,
                FRAME_GLOBAL
                    | FRAME_GLOBAL_RELATIVE_ALT
                    | FRAME_GLOBAL_INT
                    | FRAME_GLOBAL_RELATIVE_ALT_INT
                    | FRAME_GLOBAL_TERRAIN_ALT
                    | FRAME_GLOBAL_TERRAIN_ALT_INT
            );
            if !ok_frame {
                return Err(ItemError::UnsupportedFrame(self.frame));
            }
            if self.x.unsigned_abs() > 900_000_000 {
                return Err(ItemError::InvalidX);
            }
            if self.y.unsigned_abs() > 1_800_000_000 {
                return Err(ItemError::InvalidY);
            }
        } else if !matches!(
            self.frame,
            FRAME_MISSION
                | FRAME_GLOBAL
                | FRAME_GLOBAL_RELATIVE_ALT
                | FRAME_GLOBAL_INT
                | FRAME_GLOBAL_RELATIVE_ALT_INT
        ) {
            return Err(ItemError::UnsupportedFrame(self.frame));
        }
        let p = self.params;
        match cmd {
            Command::Waypoint => {
                if p[0] < 0.0 {
                    return Err(ItemError::InvalidParam(1));
                }
                if p[1] < 0.0 {
                    return Err(ItemError::InvalidParam(2));
                }
            }
            Command::LoiterTime | Command::ConditionDelay => {
                if p[0] < 0.0 {
                    return Err(ItemError::InvalidParam(1));
                }
            }
            Command::NavDelay => {
                if p[0] < 0.0 {
                    return Err(ItemError::InvalidParam(1));
                }
            }
            Command::ConditionDistance => {
                if p[0] < 0.0 {
                    return Err(ItemError::InvalidParam(1));
                }
            }
            Command::DoJump => {
                let target = p[0];
                if target < 1.0 || target.fract() != 0.0 || target as usize >= count {
                    return Err(ItemError::InvalidParam(1));
                }
                if p[1] < -1.0 || p[1].fract() != 0.0 {
                    return Err(ItemError::InvalidParam(2));
                }
            }
            Command::DoChangeSpeed => {
                if p[1] < -2.0 || p[1] > 50.0 {
                    return Err(ItemError::InvalidParam(2));
                }
            }
            Command::DoSetHome | Command::LoiterUnlimited | Command::ReturnToLaunch => {}
        }
        Ok(cmd)
    }
}

/// Why an item is refused, mapped one-to-one onto MAV_MISSION_RESULT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ItemError {
    #[error("command {0} is not supported")]
    Unsupported(u16),
    #[error("frame {0} is not supported")]
    UnsupportedFrame(u8),
    #[error("param{0} is invalid")]
    InvalidParam(u8),
    #[error("latitude is out of range")]
    InvalidX,
    #[error("longitude is out of range")]
    InvalidY,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation() {
        let wp = MissionItem::waypoint(22.3, 87.3);
        assert_eq!(wp.validate(2), Ok(Command::Waypoint));
        let mut bad = wp;
        bad.params[1] = f32::NAN;
        assert_eq!(bad.validate(2), Err(ItemError::InvalidParam(2)));
        let mut bad = wp;
        bad.x = 950_000_000;
        assert_eq!(bad.validate(2), Err(ItemError::InvalidX));
        let mut bad = wp;
        bad.y = -1_850_000_000;
        assert_eq!(bad.validate(2), Err(ItemError::InvalidY));
        let mut bad = wp;
        bad.command = 22; // takeoff
        assert_eq!(bad.validate(2), Err(ItemError::Unsupported(22)));
        let mut bad = wp;
        bad.frame = 1; // local NED
        assert_eq!(bad.validate(2), Err(ItemError::UnsupportedFrame(1)));
        let jump = MissionItem {
            command: 177,
            frame: FRAME_MISSION,
            params: [1.0, 2.0, 0.0, 0.0],
            x: 0,
            y: 0,
            z: 0.0,
            autocontinue: true,
        };
        assert!(jump.validate(3).is_ok());
        assert_eq!(
            MissionItem {
                params: [5.0, 2.0, 0.0, 0.0],
                ..jump
            }
            .validate(3),
            Err(ItemError::InvalidParam(1))
        );
    }
}

/// Latitude beyond which a mission point is warned about (deg): about 11 km
/// from a pole, where legs planned on one local plane bend around the pole.
pub const POLE_WARN_LAT_DEG: f64 = 89.9;

/// Things in a valid mission a user probably did not mean, for `mission
/// check`: a positioned item at exactly latitude 0, longitude 0 (which the
/// rover takes as "here", its position when the item starts), and points
/// near a pole. Item 0 (home) is not checked for 0,0.
pub fn mission_warnings(items: &[MissionItem]) -> Vec<String> {
    let mut out = Vec::new();
    for (n, it) in items.iter().enumerate() {
        let Some(cmd) = it.kind() else { continue };
        if !cmd.has_position() {
            continue;
        }
        if n > 0 && it.x == 0 && it.y == 0 {
            out.push(format!(
                "item {n}: latitude 0, longitude 0 is taken as the rover's position when the item starts, not the point 0°N 0°E"
            ));
        } else if it.lat_deg().abs() > POLE_WARN_LAT_DEG {
            out.push(format!(
                "item {n}: latitude {:.5}° is within {:.0} km of a pole; legs there are not driven as straight lines",
                it.lat_deg(),
                (90.0 - it.lat_deg().abs()) * 111.32
            ));
        }
    }
    out
}

/// Closest a mission may come to a pole (m). Navigation works in a plane
/// tangent at home, with each point's east offset taken at its own
/// latitude; near a pole the meridians converge so fast that a straight leg
/// in that plane is a long curve on the ground (a 20 m chord through the
/// pole was driven as 31.4 m, and reported as tracked). Missions that come
/// this close are refused rather than driven wrong.
pub const POLE_LIMIT_M: f64 = 10_000.0;

/// Mean Earth radius for the distance to a pole (m).
const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// A mission leg that passes closer to a pole than [`POLE_LIMIT_M`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolarLeg {
    /// The item the leg leads to (its start is the positioned item before).
    pub to_seq: usize,
    /// Closest approach of the leg's great circle to the pole (m).
    pub distance_m: f64,
    pub north: bool,
}

impl std::fmt::Display for PolarLeg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the leg to item {} passes {:.1} km from the {} pole (closer than {:.0} km is not driven)",
            self.to_seq,
            self.distance_m / 1000.0,
            if self.north { "North" } else { "South" },
            POLE_LIMIT_M / 1000.0
        )
    }
}

fn unit_vector(lat_deg: f64, lon_deg: f64) -> [f64; 3] {
    let (la, lo) = (lat_deg.to_radians(), lon_deg.to_radians());
    [la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin()]
}

/// Highest |latitude| (rad, signed: + north) on the great-circle arc from
/// `a` to `b` (unit vectors): an end point, or the arc's vertex when it
/// lies between them.
fn arc_extreme_lat_rad(a: [f64; 3], b: [f64; 3]) -> f64 {
    let cross = |u: [f64; 3], v: [f64; 3]| {
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    };
    let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    let lat = |u: [f64; 3]| u[2].clamp(-1.0, 1.0).asin();
    let mut best = if lat(a).abs() >= lat(b).abs() {
        lat(a)
    } else {
        lat(b)
    };
    let n = cross(a, b);
    let nn = dot(n, n).sqrt();
    if nn < 1e-15 {
        return best;
    }
    let n = [n[0] / nn, n[1] / nn, n[2] / nn];
    // The points of the circle nearest each pole: the pole's direction
    // projected onto the circle's plane.
    for sign in [1.0, -1.0] {
        let z = [0.0, 0.0, sign];
        let zn = dot(z, n);
        let p = [-zn * n[0], -zn * n[1], z[2] - zn * n[2]];
        let pn = dot(p, p).sqrt();
        if pn < 1e-15 {
            continue;
        }
        let p = [p[0] / pn, p[1] / pn, p[2] / pn];
        // On the arc when it lies between a and b, turning the same way.
        if dot(cross(a, p), n) >= 0.0 && dot(cross(p, b), n) >= 0.0 && lat(p).abs() > best.abs() {
            best = lat(p);
        }
    }
    best
}

/// The first leg of a mission (home included) that passes within
/// [`POLE_LIMIT_M`] of a pole, if any. Items without a position, and
/// positioned ones at 0,0 (which mean "here"), do not start or end legs.
pub fn leg_near_pole(items: &[MissionItem]) -> Option<PolarLeg> {
    let mut prev: Option<[f64; 3]> = None;
    for (n, it) in items.iter().enumerate() {
        let Some(cmd) = it.kind() else { continue };
        if !cmd.has_position() || (n > 0 && it.x == 0 && it.y == 0) {
            continue;
        }
        let (lat, lon) = (it.lat_deg(), it.lon_deg());
        if !(lat.is_finite() && lon.is_finite()) {
            continue;
        }
        let here = unit_vector(lat, lon);
        let extreme = arc_extreme_lat_rad(prev.unwrap_or(here), here);
        let distance_m = (std::f64::consts::FRAC_PI_2 - extreme.abs()) * EARTH_RADIUS_M;
        if distance_m < POLE_LIMIT_M {
            return Some(PolarLeg {
                to_seq: n,
                distance_m,
                north: extreme > 0.0,
            });
        }
        prev = Some(here);
    }
    None
}

#[cfg(test)]
mod warning_tests {
    use super::*;

    /// Issue 15 item 8: a leg through a pole was driven as a curve and
    /// reported as tracked; now it is found, with its closest approach.
    #[test]
    fn legs_near_a_pole_are_found() {
        // A 44 km chord across the pole: both ends 22 km from it (89.8°N),
        // 180° apart in longitude; the arc passes over the pole.
        let through = vec![
            MissionItem::waypoint(89.8, 0.0),
            MissionItem::waypoint(89.8, 180.0),
        ];
        let leg = leg_near_pole(&through).expect("through the pole");
        assert_eq!(leg.to_seq, 1);
        assert!(leg.north);
        assert!(leg.distance_m < 1.0, "{}", leg.distance_m);
        // Both ends 20 km from the South pole, the arc between them closer.
        let south = vec![
            MissionItem::waypoint(-89.82, 0.0),
            MissionItem::waypoint(-89.82, 130.0),
        ];
        let leg = leg_near_pole(&south).expect("near the South pole");
        assert!(!leg.north);
        // The arc's vertex: 20.0 km from the pole at the ends, and
        // cos(65°) · 20.0 km = 8.46 km in the middle (a straight line in the
        // pole's plane, which the great circle is to first order there).
        assert!(
            (leg.distance_m - 8_455.0).abs() < 60.0,
            "{}",
            leg.distance_m
        );
        // The same ends 90° apart stay outside the limit: 14.1 km.
        let wide = vec![
            MissionItem::waypoint(-89.82, 0.0),
            MissionItem::waypoint(-89.82, 90.0),
        ];
        assert_eq!(leg_near_pole(&wide), None);
        // The 2 km chord starting 1 km from the pole: its first
        // point (home here) is already too close.
        let chord = vec![
            MissionItem::waypoint(89.991, 0.0),
            MissionItem::waypoint(89.991, 180.0),
        ];
        assert_eq!(leg_near_pole(&chord).map(|l| l.to_seq), Some(0));
        // A point itself within the limit.
        let point = vec![
            MissionItem::waypoint(70.0, 10.0),
            MissionItem::waypoint(89.95, 10.0),
        ];
        assert_eq!(leg_near_pole(&point).map(|l| l.to_seq), Some(1));
        // A long leg at high latitude that stays far from the pole: 80°N.
        let far = vec![
            MissionItem::waypoint(80.0, 0.0),
            MissionItem::waypoint(80.0, 20.0),
        ];
        assert_eq!(leg_near_pole(&far), None);
        // The campus missions are nowhere near.
        let campus = vec![
            MissionItem::waypoint(22.319, 87.3091),
            MissionItem::waypoint(22.3192, 87.3091),
            MissionItem::waypoint(0.0, 0.0),
        ];
        assert_eq!(leg_near_pole(&campus), None);
        assert!(leg_near_pole(&through)
            .unwrap()
            .to_string()
            .contains("from the North pole"));
    }

    /// Issue 15 item 8: a 0,0 waypoint was silently taken as "here".
    #[test]
    fn warns_about_zero_zero_and_polar_points() {
        let items = vec![
            MissionItem::waypoint(22.319, 87.3091),
            MissionItem::waypoint(22.3192, 87.3091),
            MissionItem::waypoint(0.0, 0.0),
            MissionItem::waypoint(89.95, 10.0),
        ];
        let w = mission_warnings(&items);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].starts_with("item 2: latitude 0, longitude 0"), "{w:?}");
        // 0.05° from the pole: 5.566 km, printed as 6 km.
        assert!(w[1].starts_with("item 3: latitude 89.95000°"), "{w:?}");
        assert!(w[1].contains("within 6 km"), "{w:?}");
        // Home at 0,0 is not warned about.
        assert!(mission_warnings(&[MissionItem::waypoint(0.0, 0.0)]).is_empty());
    }
}
