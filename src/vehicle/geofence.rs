//! The geofence as the vehicle enforces it: the circle of `FENCE_RADIUS`
//! around home and the uploaded inclusion and exclusion zones, measured
//! against the rover's position and the way to where it would stop, and
//! against the legs it is asked to drive. Plain functions over the zones
//! (`mission::fence`) and the failsafe's configuration; the autopilot calls
//! them and the failsafe monitor decides on what they measure.

use super::failsafe::{Config, FenceBoundary, FenceCheck};
use super::refusal::LegConflict;
use crate::mission::fence::{Fence, Zone};
use crate::mission::{Command, MissionItem};
use crate::navigation::fence::{Circle, Shape};
use crate::navigation::follower::{FollowerConfig, STOP_LAG_S};
use crate::navigation::geo::{GeoPoint, LocalFrame};
use crate::navigation::path::Vec2;

/// What the fence holds the rover to this tick: the home circle (if its
/// bit is set) and the uploaded zones (if theirs is).
pub struct Enforced<'a> {
    pub circle: Option<Circle>,
    pub zones: &'a [Zone],
}

impl<'a> Enforced<'a> {
    /// `None` when the fence is off or holds nothing.
    pub fn new(cfg: &Config, fence: &'a Fence, home_xy: Option<Vec2>) -> Option<Enforced<'a>> {
        if !cfg.fence_enable {
            return None;
        }
        let circle = home_xy
            .filter(|_| cfg.fence_circle())
            .and_then(|c| Circle::new(c, cfg.fence_radius_m).ok());
        let zones: &[Zone] = if cfg.fence_polygon() {
            &fence.zones
        } else {
            &[]
        };
        (circle.is_some() || !zones.is_empty()).then_some(Enforced { circle, zones })
    }

    /// The uploaded zones, whatever the parameters say (`mission check`).
    pub fn zones_only(fence: &'a Fence) -> Enforced<'a> {
        Enforced {
            circle: None,
            zones: &fence.zones,
        }
    }

    /// Every boundary with its room along `a`–`b` (a point when equal).
    fn rooms(&self, a: Vec2, b: Vec2) -> impl Iterator<Item = (f64, FenceBoundary)> + '_ {
        let circle = self.circle.map(|c| {
            let room = Shape::Circle(c).segment_signed_clearance_m(a, b);
            let d = (a.0 - c.center.0).hypot(a.1 - c.center.1);
            (
                room,
                FenceBoundary::HomeCircle {
                    distance_m: d,
                    radius_m: c.radius_m,
                },
            )
        });
        let zones = self.zones.iter().map(move |z| {
            let room = if a == b {
                z.room_m(a)
            } else {
                z.segment_room_m(a, b)
            };
            (room, boundary_of(z))
        });
        circle.into_iter().chain(zones)
    }

    /// The fence at position `pos` for a rover that would stop at `stop_at`,
    /// `stop_m` ahead: the boundary with the least room on the way there.
    pub fn check(&self, pos: Vec2, stop_at: Vec2, stop_m: f64) -> Option<FenceCheck> {
        let now = least(self.rooms(pos, pos))?;
        let ahead = least(self.rooms(pos, stop_at))?;
        Some(FenceCheck {
            room_m: now.0,
            room_ahead_m: ahead.0.min(now.0),
            stop_m,
            boundary: if ahead.0 < now.0 { ahead.1 } else { now.1 },
        })
    }

    /// The first uploaded zone the leg `a`–`b` comes closer to than
    /// `margin_m` (or crosses), with the leg's room. The circle around home
    /// is not a reason to refuse a leg: as in ArduPilot it only acts when
    /// the rover reaches it.
    pub fn leg_conflict(&self, a: Vec2, b: Vec2, margin_m: f64) -> Option<(f64, FenceBoundary)> {
        let zones = Enforced {
            circle: None,
            zones: self.zones,
        };
        least(zones.rooms(a, b)).filter(|(room, _)| *room < margin_m)
    }
}

fn least(it: impl Iterator<Item = (f64, FenceBoundary)>) -> Option<(f64, FenceBoundary)> {
    it.fold(None, |best, (r, b)| match best {
        Some((br, _)) if br <= r => best,
        _ => Some((r, b)),
    })
}

fn boundary_of(z: &Zone) -> FenceBoundary {
    FenceBoundary::Zone {
        item: z.first_item,
        inclusion: z.inclusion,
        polygon: matches!(z.shape, Shape::Polygon(_)),
    }
}

/// The first leg of a mission (`items`, item 0 home; between consecutive
/// positions, a return to launch going `home`) that crosses one of the
/// zones or comes closer to it than `margin_m` (with `routes`: and cannot
/// be routed round them). `frame` is the local frame the zones are in.
pub fn mission_conflict(
    items: &[MissionItem],
    fence: &Enforced<'_>,
    frame: &LocalFrame,
    home: Option<GeoPoint>,
    margin_m: f64,
    routes: bool,
) -> Option<LegConflict> {
    let local = |p: &GeoPoint| {
        let (n, e) = frame.ne_to(p);
        (e, n)
    };
    let mut last: Option<Vec2> = None;
    for (seq, it) in items.iter().enumerate().skip(1) {
        let to = match it.kind() {
            Some(Command::ReturnToLaunch) => home.map(|h| local(&h)),
            Some(c) if c.is_nav() && c.has_position() && !(it.x == 0 && it.y == 0) => {
                Some(local(&GeoPoint::new(it.lat_deg(), it.lon_deg(), 0.0)))
            }
            _ => None,
        };
        let Some(to) = to else {
            continue;
        };
        let from = last.unwrap_or(to);
        let conflict = fence.leg_conflict(from, to, margin_m);
        let routed = || routes && super::route::plan(fence, from, to, margin_m).is_some();
        if let Some((room_m, boundary)) = conflict.filter(|_| !routed()) {
            return Some(LegConflict {
                seq: Some(seq),
                room_m,
                margin_m,
                boundary,
            });
        }
        last = Some(to);
    }
    None
}

/// How far the rover travels before it stands still if it starts braking
/// now at `speed_mps` (m): the speed loop's lag at full speed, then the
/// planned deceleration where the board can brake, or the coasting slope
/// (1 m/s lost per `stop_time_s` metres) where it cannot.
pub fn stopping_distance_m(speed_mps: f64, cfg: &FollowerConfig) -> f64 {
    let v = speed_mps.abs();
    if !v.is_finite() {
        return 0.0;
    }
    let brake = if cfg.stop_decel_mps2 > 0.0 {
        v * v / (2.0 * cfg.stop_decel_mps2)
    } else {
        v * cfg.stop_time_s.max(0.0)
    };
    v * STOP_LAG_S + brake
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::fence::{CMD_FENCE_POLYGON_EXCLUSION, CMD_FENCE_POLYGON_INCLUSION};

    const O: GeoPoint = GeoPoint {
        lat_deg: 22.319,
        lon_deg: 87.3091,
        alt_m: 0.0,
    };

    fn square(cmd: u16, n0: f64, e0: f64, side: f64) -> Vec<MissionItem> {
        [(0.0, 0.0), (0.0, side), (side, side), (side, 0.0)]
            .iter()
            .map(|(dn, de)| {
                let g = O.offset(n0 + dn, e0 + de);
                let mut it = MissionItem::waypoint(g.lat_deg, g.lon_deg);
                it.command = cmd;
                it.params[0] = 4.0;
                it
            })
            .collect()
    }

    fn cfg() -> Config {
        crate::vehicle::config::VehicleConfig::from_params(&crate::params::ParamStore::new())
            .failsafe
    }

    /// A 100 m field around the origin with a 20 m pond in its middle.
    fn field() -> Fence {
        let mut items = square(CMD_FENCE_POLYGON_INCLUSION, -50.0, -50.0, 100.0);
        items.extend(square(CMD_FENCE_POLYGON_EXCLUSION, -10.0, -10.0, 20.0));
        Fence::from_items(items, &LocalFrame::new(O)).unwrap()
    }

    #[test]
    fn the_way_to_the_stop_is_checked_against_every_boundary() {
        let fence = field();
        let on = Config {
            fence_enable: true,
            ..cfg()
        };
        assert!(
            Enforced::new(&cfg(), &fence, Some((0.0, 0.0))).is_none(),
            "off"
        );
        let e = Enforced::new(&on, &fence, Some((0.0, -30.0))).unwrap();
        assert!(e.circle.is_some() && e.zones.len() == 2);
        // Heading north at (0, -25) (x East, y North), 15 m south of the
        // pond: stopping in 12 m leaves 3 m; in 16 m it would reach it.
        let c = e.check((0.0, -25.0), (0.0, -13.0), 12.0).unwrap();
        assert!((c.room_m - 15.0).abs() < 0.01, "{c:?}");
        assert!((c.room_ahead_m - 3.0).abs() < 0.01, "{c:?}");
        assert!(matches!(
            c.boundary,
            FenceBoundary::Zone {
                item: 4,
                inclusion: false,
                polygon: true
            }
        ));
        let c = e.check((0.0, -25.0), (0.0, -9.0), 16.0).unwrap();
        assert_eq!(c.room_ahead_m, 0.0);
        // Legs: across the pond, beside it, and out of the field.
        let margin = on.fence_margin_m;
        assert!(e.leg_conflict((-30.0, 0.0), (30.0, 0.0), margin).is_some());
        assert!(e
            .leg_conflict((-30.0, 15.0), (30.0, 15.0), margin)
            .is_none());
        let (room, b) = e.leg_conflict((-30.0, 11.0), (30.0, 11.0), margin).unwrap();
        assert!((room - 1.0).abs() < 0.01 && matches!(b, FenceBoundary::Zone { item: 4, .. }));
        let (_, b) = e.leg_conflict((0.0, 30.0), (0.0, 60.0), margin).unwrap();
        assert!(matches!(b, FenceBoundary::Zone { item: 0, .. }), "{b:?}");
        // Polygon bit off: only the circle (300 m) is left.
        let circle_only = Config {
            fence_type: super::super::failsafe::FENCE_CIRCLE,
            ..on
        };
        let e = Enforced::new(&circle_only, &fence, Some((0.0, 0.0))).unwrap();
        assert!(e.zones.is_empty());
        let c = e.check((0.0, 290.0), (0.0, 295.0), 5.0).unwrap();
        assert!((c.room_m - 10.0).abs() < 1e-9 && (c.room_ahead_m - 5.0).abs() < 1e-9);
        assert!(matches!(c.boundary, FenceBoundary::HomeCircle { .. }));
    }

    #[test]
    fn stopping_distance_brakes_or_coasts() {
        let mut f =
            crate::vehicle::config::VehicleConfig::from_params(&crate::params::ParamStore::new())
                .follower;
        f.stop_decel_mps2 = 1.5;
        // 2 m/s: 0.9 m of lag, then 4/3 m braking.
        let d = stopping_distance_m(2.0, &f);
        assert!((d - (2.0 * STOP_LAG_S + 4.0 / 3.0)).abs() < 1e-9, "{d}");
        f.stop_decel_mps2 = 0.0;
        f.stop_time_s = 0.8;
        assert!((stopping_distance_m(-2.0, &f) - (2.0 * STOP_LAG_S + 1.6)).abs() < 1e-9);
        assert_eq!(stopping_distance_m(0.0, &f), 0.0);
        assert_eq!(stopping_distance_m(f64::NAN, &f), 0.0);
    }
}
