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

#[cfg(test)]
mod warning_tests {
    use super::*;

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
