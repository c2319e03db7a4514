//! Geometric paths in a local plane (x East, y North, angles
//! counter-clockwise from East, so a left turn has positive curvature):
//! straight legs joined by circular fillets the rover can actually drive.

use std::f64::consts::PI;

pub type Vec2 = (f64, f64);

fn sub(a: Vec2, b: Vec2) -> Vec2 {
    (a.0 - b.0, a.1 - b.1)
}
fn add(a: Vec2, b: Vec2) -> Vec2 {
    (a.0 + b.0, a.1 + b.1)
}
fn scale(a: Vec2, k: f64) -> Vec2 {
    (a.0 * k, a.1 * k)
}
fn dot(a: Vec2, b: Vec2) -> f64 {
    a.0 * b.0 + a.1 * b.1
}
fn cross(a: Vec2, b: Vec2) -> f64 {
    a.0 * b.1 - a.1 * b.0
}
pub fn norm(a: Vec2) -> f64 {
    a.0.hypot(a.1)
}

/// Wrap to (−π, π].
pub fn wrap(a: f64) -> f64 {
    crate::estimation::odometry::wrap_pi(a)
}

/// A path piece.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    Line { a: Vec2, b: Vec2 },
    /// Arc around `center` of `radius`, starting at angle `start` (of the
    /// radius vector), sweeping `sweep` rad (positive counter-clockwise).
    Arc { center: Vec2, radius: f64, start: f64, sweep: f64 },
}

/// Where a point is relative to a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Distance along the segment from its start (m), clamped to [0, length].
    pub along_m: f64,
    /// Unclamped distance along (negative before the start, > length after the end).
    pub along_raw_m: f64,
    /// Signed lateral offset, positive to the left of the direction of travel (m).
    pub left_m: f64,
    /// Path heading at the projection (rad, CCW from East).
    pub heading_rad: f64,
    /// Path curvature (1/m, positive left).
    pub curvature_1pm: f64,
    /// Euclidean distance to the nearest point.
    pub distance_m: f64,
}

impl Segment {
    pub fn length(&self) -> f64 {
        match *self {
            Segment::Line { a, b } => norm(sub(b, a)),
            Segment::Arc { radius, sweep, .. } => radius * sweep.abs(),
        }
    }

    pub fn end(&self) -> Vec2 {
        self.point_at(self.length())
    }

    pub fn curvature(&self) -> f64 {
        match *self {
            Segment::Line { .. } => 0.0,
            Segment::Arc { radius, sweep, .. } => sweep.signum() / radius,
        }
    }

    pub fn point_at(&self, s: f64) -> Vec2 {
        match *self {
            Segment::Line { a, b } => {
                let len = norm(sub(b, a));
                if len < 1e-12 {
                    return a;
                }
                add(a, scale(sub(b, a), s / len))
            }
            Segment::Arc { center, radius, start, sweep } => {
                let ang = start + sweep.signum() * s / radius;
                add(center, (radius * ang.cos(), radius * ang.sin()))
            }
        }
    }

    pub fn project(&self, p: Vec2) -> Projection {
        match *self {
            Segment::Line { a, b } => {
                let d = sub(b, a);
                let len = norm(d);
                let t = if len > 1e-12 { scale(d, 1.0 / len) } else { (1.0, 0.0) };
                let raw = dot(sub(p, a), t);
                let along = raw.clamp(0.0, len);
                let nearest = add(a, scale(t, along));
                Projection {
                    along_m: along,
                    along_raw_m: raw,
                    left_m: cross(t, sub(p, a)),
                    heading_rad: t.1.atan2(t.0),
                    curvature_1pm: 0.0,
                    distance_m: norm(sub(p, nearest)),
                }
            }
            Segment::Arc { center, radius, start, sweep } => {
                let r = sub(p, center);
                let dir = sweep.signum();
                let ang = r.1.atan2(r.0);
                // Angle travelled from the start, in the direction of travel.
                let mut travelled = wrap((ang - start) * dir);
                // Points "behind" the start by more than half the remaining circle count as before it.
                if travelled < -PI + (sweep.abs() / 2.0).min(PI) {
                    travelled += 2.0 * PI;
                }
                let raw = travelled * radius;
                let len = radius * sweep.abs();
                let along = raw.clamp(0.0, len);
                let at = start + dir * along / radius;
                let nearest = add(center, (radius * at.cos(), radius * at.sin()));
                let dist_c = norm(r);
                Projection {
                    along_m: along,
                    along_raw_m: raw,
                    left_m: if dir > 0.0 { radius - dist_c } else { dist_c - radius },
                    heading_rad: wrap(at + dir * PI / 2.0),
                    curvature_1pm: dir / radius,
                    distance_m: norm(sub(p, nearest)),
                }
            }
        }
    }
}

/// A circular fillet joining leg `prev → corner` to `corner → next`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fillet {
    pub arc: Segment,
    /// Tangent points on the incoming and outgoing legs.
    pub entry: Vec2,
    pub exit: Vec2,
    pub radius: f64,
    /// How close the arc passes to the corner (m).
    pub corner_miss_m: f64,
}

/// The fillet at `corner`, with radius `preferred_m` reduced so that the
/// arc passes within `max_miss_m` of the corner and fits on both legs
/// (uses at most half of each). `None` for a straight-through corner or
/// when no useful fillet fits.
pub fn fillet(prev: Vec2, corner: Vec2, next: Vec2, preferred_m: f64, max_miss_m: f64) -> Option<Fillet> {
    let d1 = sub(corner, prev);
    let d2 = sub(next, corner);
    let (l1, l2) = (norm(d1), norm(d2));
    if l1 < 1e-6 || l2 < 1e-6 {
        return None;
    }
    let u1 = scale(d1, 1.0 / l1);
    let u2 = scale(d2, 1.0 / l2);
    let turn = wrap(u2.1.atan2(u2.0) - u1.1.atan2(u1.0));
    if turn.abs() < 1e-3 || turn.abs() > PI - 1e-3 {
        return None;
    }
    let half = turn.abs() / 2.0;
    let miss_per_radius = 1.0 / half.cos() - 1.0;
    let mut r = preferred_m;
    if miss_per_radius > 1e-12 {
        r = r.min(max_miss_m / miss_per_radius);
    }
    r = r.min(0.5 * l1.min(l2) / half.tan());
    if r < 0.05 {
        return None;
    }
    let t = r * half.tan();
    let entry = sub(corner, scale(u1, t));
    let exit = add(corner, scale(u2, t));
    let dir = turn.signum();
    let left1 = (-u1.1, u1.0);
    let center = add(entry, scale(left1, r * dir));
    let rs = sub(entry, center);
    Some(Fillet {
        arc: Segment::Arc { center, radius: r, start: rs.1.atan2(rs.0), sweep: turn },
        entry,
        exit,
        radius: r,
        corner_miss_m: r * miss_per_radius,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_projection() {
        let s = Segment::Line { a: (0.0, 0.0), b: (10.0, 0.0) };
        let p = s.project((3.0, 2.0));
        assert_eq!(p.along_m, 3.0);
        assert_eq!(p.left_m, 2.0, "y>0 is left of an eastbound leg");
        assert_eq!(p.heading_rad, 0.0);
    }

    #[test]
    fn square_corner_fillet() {
        // East then North: a left (CCW) turn of 90°.
        let f = fillet((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), 2.0, 1.0).unwrap();
        assert!((f.radius - 2.0).abs() < 1e-12);
        assert!((f.entry.0 - 8.0).abs() < 1e-12 && (f.exit.1 - 2.0).abs() < 1e-12);
        // Passes √2·2 − 2 = 0.828 m from the corner.
        assert!((f.corner_miss_m - (2.0 * 2f64.sqrt() - 2.0)).abs() < 1e-12);
        assert!((f.arc.curvature() - 0.5).abs() < 1e-12);
        assert!((f.arc.length() - PI).abs() < 1e-12);
        let end = f.arc.end();
        assert!((end.0 - 10.0).abs() < 1e-9 && (end.1 - 2.0).abs() < 1e-9, "{end:?}");
        // The miss limit shrinks the radius.
        let f = fillet((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), 2.0, 0.5).unwrap();
        assert!((f.corner_miss_m - 0.5).abs() < 1e-9);
    }

    #[test]
    fn arc_projection() {
        let f = fillet((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), 2.0, 1.0).unwrap();
        let mid = f.arc.point_at(f.arc.length() / 2.0);
        let p = f.arc.project(mid);
        assert!((p.along_m - f.arc.length() / 2.0).abs() < 1e-9);
        assert!(p.left_m.abs() < 1e-9);
        assert!((p.heading_rad - PI / 4.0).abs() < 1e-9);
        // Inside the turn (towards the centre) is left.
        let c = match f.arc {
            Segment::Arc { center, .. } => center,
            _ => unreachable!(),
        };
        assert!(f.arc.project(((mid.0 + c.0) / 2.0, (mid.1 + c.1) / 2.0)).left_m > 0.0);
    }
}
