//! The fence and rally lists as the mission protocol carries them
//! (MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_RALLY), checked once when they
//! arrive, and the zones in the vehicle's local frame that positions and
//! legs are measured against.
//!
//! As ArduPilot does by default, the rover must be inside every inclusion
//! zone and outside every exclusion zone. A zone's "room" at a point is how
//! far the point is from leaving the allowed side (negative once it has).

use super::MissionItem;
use crate::navigation::fence::{Circle, Polygon, Shape, ShapeError};
use crate::navigation::geo::{GeoPoint, LocalFrame};
use crate::navigation::path::Vec2;
use thiserror::Error;

/// MAV_CMD_NAV_FENCE_RETURN_POINT.
pub const CMD_FENCE_RETURN_POINT: u16 = 5000;
/// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION (param1: vertex count).
pub const CMD_FENCE_POLYGON_INCLUSION: u16 = 5001;
/// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION (param1: vertex count).
pub const CMD_FENCE_POLYGON_EXCLUSION: u16 = 5002;
/// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION (param1: radius, m).
pub const CMD_FENCE_CIRCLE_INCLUSION: u16 = 5003;
/// MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION (param1: radius, m).
pub const CMD_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
/// MAV_CMD_NAV_RALLY_POINT.
pub const CMD_RALLY_POINT: u16 = 5100;

/// The most fence items held (each vertex is one; checks are quadratic
/// in a polygon's vertices only at upload).
pub const MAX_FENCE_ITEMS: usize = 256;
/// The most rally points held.
pub const MAX_RALLY_POINTS: usize = 64;

/// What is wrong with a fence or rally item.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum FenceProblem {
    #[error("command {0} is not a fence item")]
    NotFence(u16),
    #[error("command {0} is not a rally point")]
    NotRally(u16),
    #[error("latitude/longitude out of range")]
    BadPosition,
    #[error("param1 (vertex count) {0} is not a whole number of at least 3")]
    BadVertexCount(f32),
    #[error("polygon of {declared} vertices, but {found} follow")]
    CountMismatch { declared: usize, found: usize },
    #[error("{0}")]
    Shape(ShapeError),
    #[error("a second return point")]
    SecondReturnPoint,
    #[error("parameters must be finite numbers")]
    NotFinite,
    #[error("more than {0} items")]
    TooMany(usize),
}

/// A refused item, by its index in the list.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
#[error("item {item}: {problem}")]
pub struct FenceError {
    pub item: usize,
    pub problem: FenceProblem,
}

fn err(item: usize, problem: FenceProblem) -> FenceError {
    FenceError { item, problem }
}

/// One zone in local metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// The rover must stay inside (true) or outside (false).
    pub inclusion: bool,
    pub shape: Shape,
    /// Index of the zone's first item in the fence list (for messages).
    pub first_item: usize,
}

impl Zone {
    /// How far `p` is from leaving the allowed side (m, negative beyond).
    pub fn room_m(&self, p: Vec2) -> f64 {
        let d = self.shape.signed_distance_m(p);
        if self.inclusion {
            d
        } else {
            -d
        }
    }

    /// The least room anywhere on the segment `a`–`b` (0 if it meets the
    /// boundary, negative if it lies wholly on the wrong side).
    pub fn segment_room_m(&self, a: Vec2, b: Vec2) -> f64 {
        let d = self.shape.segment_signed_clearance_m(a, b);
        if self.inclusion {
            d
        } else {
            -d
        }
    }

    /// "inclusion polygon", "exclusion circle", …, for messages.
    pub fn describe(&self) -> String {
        let kind = if self.inclusion {
            "inclusion"
        } else {
            "exclusion"
        };
        let shape = match self.shape {
            Shape::Polygon(_) => "polygon",
            Shape::Circle(_) => "circle",
        };
        format!("{kind} {shape} (fence item {})", self.first_item)
    }
}

/// A checked fence list and its zones in the vehicle's local frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Fence {
    /// The items as uploaded (for download and the state file).
    pub items: Vec<MissionItem>,
    pub zones: Vec<Zone>,
    /// MAV_CMD_NAV_FENCE_RETURN_POINT, if one was given.
    pub return_point: Option<GeoPoint>,
}

/// The least room of a set of zones, and which zone (index) has it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Room {
    pub room_m: f64,
    pub zone: Option<usize>,
}

impl Room {
    pub const UNBOUNDED: Room = Room {
        room_m: f64::INFINITY,
        zone: None,
    };
}

fn position(it: &MissionItem, idx: usize) -> Result<GeoPoint, FenceError> {
    let p = GeoPoint::new(it.lat_deg(), it.lon_deg(), 0.0);
    if !p.is_valid() || (it.x == 0 && it.y == 0) {
        return Err(err(idx, FenceProblem::BadPosition));
    }
    Ok(p)
}

fn finite(it: &MissionItem, idx: usize) -> Result<(), FenceError> {
    if it.params.iter().all(|p| p.is_finite()) && it.z.is_finite() {
        Ok(())
    } else {
        Err(err(idx, FenceProblem::NotFinite))
    }
}

impl Fence {
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// Check a fence list and place its zones in `frame`. Polygons must
    /// have at least 3 vertices, as many as param1 says, and no crossing
    /// edges; circles a positive radius.
    pub fn from_items(items: Vec<MissionItem>, frame: &LocalFrame) -> Result<Fence, FenceError> {
        let local = |p: &GeoPoint| {
            let (n, e) = frame.ne_to(p);
            (e, n)
        };
        let mut zones = Vec::new();
        let mut return_point = None;
        let mut i = 0;
        while i < items.len() {
            let it = &items[i];
            finite(it, i)?;
            match it.command {
                CMD_FENCE_RETURN_POINT => {
                    if return_point.is_some() {
                        return Err(err(i, FenceProblem::SecondReturnPoint));
                    }
                    return_point = Some(position(it, i)?);
                    i += 1;
                }
                CMD_FENCE_CIRCLE_INCLUSION | CMD_FENCE_CIRCLE_EXCLUSION => {
                    let c = local(&position(it, i)?);
                    let circle = Circle::new(c, it.params[0] as f64)
                        .map_err(|e| err(i, FenceProblem::Shape(e)))?;
                    zones.push(Zone {
                        inclusion: it.command == CMD_FENCE_CIRCLE_INCLUSION,
                        shape: Shape::Circle(circle),
                        first_item: i,
                    });
                    i += 1;
                }
                CMD_FENCE_POLYGON_INCLUSION | CMD_FENCE_POLYGON_EXCLUSION => {
                    let declared = it.params[0];
                    if declared.fract() != 0.0 || declared < 3.0 {
                        let problem = if declared.fract() == 0.0 && declared >= 0.0 {
                            FenceProblem::Shape(ShapeError::TooFewVertices(declared as usize))
                        } else {
                            FenceProblem::BadVertexCount(declared)
                        };
                        return Err(err(i, problem));
                    }
                    let n = declared as usize;
                    let mut vertices = Vec::with_capacity(n.min(items.len()));
                    let mut k = i;
                    while k < items.len()
                        && vertices.len() < n
                        && items[k].command == it.command
                        && items[k].params[0] == declared
                    {
                        finite(&items[k], k)?;
                        vertices.push(local(&position(&items[k], k)?));
                        k += 1;
                    }
                    if vertices.len() != n {
                        return Err(err(
                            i,
                            FenceProblem::CountMismatch {
                                declared: n,
                                found: vertices.len(),
                            },
                        ));
                    }
                    let poly =
                        Polygon::new(vertices).map_err(|e| err(i, FenceProblem::Shape(e)))?;
                    zones.push(Zone {
                        inclusion: it.command == CMD_FENCE_POLYGON_INCLUSION,
                        shape: Shape::Polygon(poly),
                        first_item: i,
                    });
                    i = k;
                }
                c => return Err(err(i, FenceProblem::NotFence(c))),
            }
        }
        Ok(Fence {
            items,
            zones,
            return_point,
        })
    }

    /// The least room at `p` over every zone.
    pub fn room(&self, p: Vec2) -> Room {
        least(self.zones.iter().map(|z| z.room_m(p)))
    }

    /// The least room along the segment `a`–`b` over every zone.
    pub fn segment_room(&self, a: Vec2, b: Vec2) -> Room {
        least(self.zones.iter().map(|z| z.segment_room_m(a, b)))
    }
}

fn least(rooms: impl Iterator<Item = f64>) -> Room {
    rooms.enumerate().fold(Room::UNBOUNDED, |best, (i, r)| {
        if r < best.room_m {
            Room {
                room_m: r,
                zone: Some(i),
            }
        } else {
            best
        }
    })
}

/// Check a rally list: every item a MAV_CMD_NAV_RALLY_POINT with a valid
/// position. Returns the points.
pub fn rally_points(items: &[MissionItem]) -> Result<Vec<GeoPoint>, FenceError> {
    items
        .iter()
        .enumerate()
        .map(|(i, it)| {
            if it.command != CMD_RALLY_POINT {
                return Err(err(i, FenceProblem::NotRally(it.command)));
            }
            finite(it, i)?;
            let mut p = position(it, i)?;
            p.alt_m = it.z as f64;
            Ok(p)
        })
        .collect()
}

/// Where RTL goes, as ArduPilot chooses: the nearest rally point, unless
/// it is beyond `limit_m` (0: no limit) or, with `include_home`, home is
/// nearer; then home. `None` without rally points or home.
pub fn rtl_destination(
    here: &GeoPoint,
    rally: &[GeoPoint],
    home: Option<GeoPoint>,
    limit_m: f64,
    include_home: bool,
) -> Option<GeoPoint> {
    let dist = |p: &GeoPoint| {
        let (n, e) = here.ne_to(p);
        n.hypot(e)
    };
    let nearest = rally
        .iter()
        .map(|p| (dist(p), *p))
        .filter(|(d, _)| d.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0));
    match (nearest, home) {
        (Some((d, _)), Some(h)) if limit_m > 0.0 && d > limit_m => Some(h),
        (Some((d, _)), Some(h)) if include_home && dist(&h) <= d => Some(h),
        (Some((_, p)), _) => Some(p),
        (None, h) => h,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const O: GeoPoint = GeoPoint {
        lat_deg: 22.319,
        lon_deg: 87.3091,
        alt_m: 0.0,
    };

    /// A fence item at `north_m`, `east_m` from the origin.
    fn at(cmd: u16, p1: f32, north_m: f64, east_m: f64) -> MissionItem {
        let g = O.offset(north_m, east_m);
        let mut it = MissionItem::waypoint(g.lat_deg, g.lon_deg);
        it.command = cmd;
        it.params[0] = p1;
        it
    }

    fn square(cmd: u16, n0: f64, e0: f64, side: f64) -> Vec<MissionItem> {
        vec![
            at(cmd, 4.0, n0, e0),
            at(cmd, 4.0, n0, e0 + side),
            at(cmd, 4.0, n0 + side, e0 + side),
            at(cmd, 4.0, n0 + side, e0),
        ]
    }

    /// A 100 m field with a 20 m pond in its middle.
    fn field() -> Fence {
        let mut items = square(CMD_FENCE_POLYGON_INCLUSION, -50.0, -50.0, 100.0);
        items.extend(square(CMD_FENCE_POLYGON_EXCLUSION, -10.0, -10.0, 20.0));
        items.push(at(CMD_FENCE_CIRCLE_EXCLUSION, 5.0, 30.0, 30.0));
        Fence::from_items(items, &LocalFrame::new(O)).unwrap()
    }

    #[test]
    fn a_field_with_a_pond() {
        let f = field();
        assert_eq!(f.zones.len(), 3);
        assert_eq!(
            f.zones.iter().map(|z| z.first_item).collect::<Vec<_>>(),
            vec![0, 4, 8]
        );
        // (x East, y North). In the field, 20 m from the pond's edge.
        let r = f.room((0.0, 30.0));
        assert!((r.room_m - 20.0).abs() < 0.01 && r.zone == Some(0), "{r:?}");
        let r = f.room((0.0, 12.0));
        assert!((r.room_m - 2.0).abs() < 0.01 && r.zone == Some(1), "{r:?}");
        let r = f.room((0.0, 0.0));
        assert!((r.room_m + 10.0).abs() < 0.01, "in the pond: {r:?}");
        let r = f.room((0.0, 55.0));
        assert!((r.room_m + 5.0).abs() < 0.01, "out of the field: {r:?}");
        let r = f.room((30.0, 33.0));
        assert!((r.room_m + 2.0).abs() < 0.01 && r.zone == Some(2), "{r:?}");
        // A leg across the pond meets it; one beside it keeps 5 m.
        assert_eq!(f.segment_room((-30.0, 0.0), (30.0, 0.0)).room_m, 0.0);
        let r = f.segment_room((-30.0, 15.0), (30.0, 15.0));
        assert!((r.room_m - 5.0).abs() < 0.01 && r.zone == Some(1), "{r:?}");
        assert_eq!(f.segment_room((0.0, 40.0), (0.0, 60.0)).room_m, 0.0);
        assert_eq!(Fence::default().room((1e6, 0.0)), Room::UNBOUNDED);
    }

    #[test]
    fn bad_items_are_refused_by_index() {
        let frame = LocalFrame::new(O);
        let refuse = |items: Vec<MissionItem>| Fence::from_items(items, &frame).unwrap_err();
        let mut short = square(CMD_FENCE_POLYGON_INCLUSION, 0.0, 0.0, 10.0);
        short.pop();
        assert_eq!(
            refuse(short.clone()),
            err(
                0,
                FenceProblem::CountMismatch {
                    declared: 4,
                    found: 3
                }
            )
        );
        for it in short.iter_mut() {
            it.params[0] = 2.0;
        }
        short.truncate(2);
        assert_eq!(
            refuse(short),
            err(0, FenceProblem::Shape(ShapeError::TooFewVertices(2)))
        );
        let mut bow = square(CMD_FENCE_POLYGON_EXCLUSION, 0.0, 0.0, 10.0);
        bow.swap(2, 3);
        let mut items = vec![at(CMD_FENCE_RETURN_POINT, 0.0, 1.0, 1.0)];
        items.extend(bow);
        assert_eq!(
            refuse(items),
            err(1, FenceProblem::Shape(ShapeError::SelfIntersecting(1, 3)))
        );
        assert_eq!(
            refuse(vec![at(CMD_FENCE_CIRCLE_INCLUSION, -1.0, 0.0, 0.0)]),
            err(0, FenceProblem::Shape(ShapeError::BadRadius(-1.0)))
        );
        assert_eq!(
            refuse(vec![at(16, 0.0, 0.0, 0.0)]),
            err(0, FenceProblem::NotFence(16))
        );
        let mut half = at(CMD_FENCE_POLYGON_INCLUSION, 3.5, 0.0, 0.0);
        assert_eq!(
            refuse(vec![half]),
            err(0, FenceProblem::BadVertexCount(3.5))
        );
        half.params[0] = 3.0;
        half.x = 95 * 10_000_000;
        assert_eq!(refuse(vec![half]), err(0, FenceProblem::BadPosition));
        assert_eq!(
            refuse(vec![
                at(CMD_FENCE_RETURN_POINT, 0.0, 1.0, 1.0),
                at(CMD_FENCE_RETURN_POINT, 0.0, 2.0, 1.0)
            ]),
            err(1, FenceProblem::SecondReturnPoint)
        );
        assert!(Fence::from_items(Vec::new(), &frame).unwrap().is_empty());
    }

    #[test]
    fn rtl_goes_to_the_nearest_rally_point_or_home() {
        let here = O.offset(100.0, 0.0);
        let home = Some(O);
        let a = O.offset(120.0, 0.0); // 20 m away
        let b = O.offset(100.0, -50.0); // 50 m away
        let pick = |limit_m, incl| rtl_destination(&here, &[b, a], home, limit_m, incl);
        assert_eq!(pick(300.0, true), Some(a));
        assert_eq!(pick(0.0, true), Some(a), "no limit");
        assert_eq!(pick(10.0, true), home, "every rally point beyond the limit");
        let near_home = O.offset(10.0, 0.0);
        assert_eq!(
            rtl_destination(&near_home, &[a], home, 0.0, true),
            home,
            "home is nearer"
        );
        assert_eq!(
            rtl_destination(&near_home, &[a], home, 0.0, false),
            Some(a),
            "home not a rally point"
        );
        assert_eq!(rtl_destination(&here, &[], home, 300.0, true), home);
        assert_eq!(rtl_destination(&here, &[], None, 300.0, true), None);
        let mut it = at(CMD_RALLY_POINT, 0.0, 20.0, 0.0);
        it.z = 3.0;
        let pts = rally_points(&[it]).unwrap();
        assert_eq!(pts.len(), 1);
        assert_eq!(pts[0].alt_m, 3.0);
        assert_eq!(
            rally_points(&[at(5001, 3.0, 0.0, 0.0)]),
            Err(err(0, FenceProblem::NotRally(5001)))
        );
    }
}
