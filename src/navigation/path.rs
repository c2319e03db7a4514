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
/// Length of a vector (m). Positions here are metres to kilometres, far
/// from where `hypot`'s overflow guard matters, and it costs several times
/// the square root on every tick.
pub fn norm(a: Vec2) -> f64 {
    (a.0 * a.0 + a.1 * a.1).sqrt()
}

/// Wrap to (−π, π].
pub fn wrap(a: f64) -> f64 {
    crate::maths::wrap_pi(a)
}

/// A path piece.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    Line {
        a: Vec2,
        b: Vec2,
    },
    /// Arc around `center` of `radius`, starting at angle `start` (of the
    /// radius vector), sweeping `sweep` rad (positive counter-clockwise).
    Arc {
        center: Vec2,
        radius: f64,
        start: f64,
        sweep: f64,
    },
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
            Segment::Arc {
                center,
                radius,
                start,
                sweep,
            } => {
                let ang = start + sweep.signum() * s / radius;
                add(center, (radius * ang.cos(), radius * ang.sin()))
            }
        }
    }

    /// The distance from `p` to the nearest point of the segment (m):
    /// [`Self::project`]'s `distance_m` without the rest, for a line
    /// without its heading's `atan2` (the mission runs measure every tick
    /// against the whole planned path).
    pub fn distance_m(&self, p: Vec2) -> f64 {
        match *self {
            Segment::Line { a, b } => super::fence::point_segment_distance(p, a, b),
            Segment::Arc { .. } => self.project(p).distance_m,
        }
    }

    /// The distance from `p` to the nearest of `segments` (m; infinite
    /// without any). The lines first, then only the arcs that may be
    /// nearer than they: an arc is no nearer than `p` is to its circle.
    pub fn nearest_distance_m<'a>(
        segments: impl Iterator<Item = &'a Segment> + Clone,
        p: Vec2,
    ) -> f64 {
        let mut best = f64::INFINITY;
        for s in segments.clone() {
            if let Segment::Line { .. } = s {
                best = best.min(s.distance_m(p));
            }
        }
        for s in segments {
            if let Segment::Arc { center, radius, .. } = *s {
                if (norm(sub(p, center)) - radius).abs() < best {
                    best = best.min(s.distance_m(p));
                }
            }
        }
        best
    }

    pub fn project(&self, p: Vec2) -> Projection {
        match *self {
            Segment::Line { a, b } => {
                let d = sub(b, a);
                let len = norm(d);
                let t = if len > 1e-12 {
                    scale(d, 1.0 / len)
                } else {
                    (1.0, 0.0)
                };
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
            Segment::Arc {
                center,
                radius,
                start,
                sweep,
            } => {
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
                    left_m: if dir > 0.0 {
                        radius - dist_c
                    } else {
                        dist_c - radius
                    },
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
pub fn fillet(
    prev: Vec2,
    corner: Vec2,
    next: Vec2,
    preferred_m: f64,
    max_miss_m: f64,
) -> Option<Fillet> {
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
        arc: Segment::Arc {
            center,
            radius: r,
            start: rs.1.atan2(rs.0),
            sweep: turn,
        },
        entry,
        exit,
        radius: r,
        corner_miss_m: r * miss_per_radius,
    })
}

/// Angle in [0, 2π), with values a hair below 2π taken as 0 (so that a
/// sweep that should vanish does not become a full circle).
fn wrap_2pi(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > 2.0 * PI - 1e-9 {
        0.0
    } else {
        w
    }
}

/// Left normal of heading `h` (rad, CCW from East).
fn left_of(h: f64) -> Vec2 {
    (-h.sin(), h.cos())
}

/// At most three path pieces, in driving order (no allocation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pieces {
    pub segs: [Segment; 3],
    pub n: usize,
}

impl Pieces {
    fn new() -> Self {
        let nil = Segment::Line {
            a: (0.0, 0.0),
            b: (0.0, 0.0),
        };
        Pieces {
            segs: [nil; 3],
            n: 0,
        }
    }

    /// Add a piece unless it has no length.
    fn push(&mut self, s: Segment) {
        if s.length() > 1e-9 && self.n < 3 {
            self.segs[self.n] = s;
            self.n += 1;
        }
    }

    pub fn as_slice(&self) -> &[Segment] {
        &self.segs[..self.n]
    }

    pub fn length(&self) -> f64 {
        self.as_slice().iter().map(Segment::length).sum()
    }
}

/// The arc of `radius` around `center` from `from` (a point on it),
/// sweeping `sweep` (positive CCW).
fn arc_from(center: Vec2, radius: f64, from: Vec2, sweep: f64) -> Segment {
    let r = sub(from, center);
    Segment::Arc {
        center,
        radius,
        start: r.1.atan2(r.0),
        sweep,
    }
}

/// The shortest path of bounded curvature (radius at least `radius`) from
/// pose (`p0`, heading `h0`) to (`p1`, `h1`), driving forwards only: one
/// of Dubins' six words LSL, RSR, LSR, RSL, LRL, RLR (arcs of `radius` and
/// a straight line, or three arcs). Why: it is the tightest way a rover
/// that cannot turn on the spot can be put on a given line at a given
/// point, which is what a corner sharper than an inside fillet allows
/// needs. `None` only for a non-positive radius.
pub fn dubins(p0: Vec2, h0: f64, p1: Vec2, h1: f64, radius: f64) -> Option<Pieces> {
    if !(radius > 0.0 && radius.is_finite()) {
        return None;
    }
    let r = radius;
    let mut best: Option<Pieces> = None;
    let mut consider = |p: Pieces| {
        if best
            .as_ref()
            .is_none_or(|b| p.length() < b.length() - 1e-12)
        {
            best = Some(p);
        }
    };
    // side: +1 left (CCW), −1 right. A circle's centre is r to that side.
    let centre = |p: Vec2, h: f64, side: f64| add(p, scale(left_of(h), side * r));
    // Point of a circle (centre c, side) where the heading is `h`.
    let at_heading = |c: Vec2, h: f64, side: f64| sub(c, scale(left_of(h), side * r));
    // Sweep turning `side` from heading `a` to heading `b`.
    let sweep = |a: f64, b: f64, side: f64| side * wrap_2pi(side * (b - a));
    for s0 in [1.0, -1.0] {
        let c0 = centre(p0, h0, s0);
        for s1 in [1.0, -1.0] {
            let c1 = centre(p1, h1, s1);
            let dc = sub(c1, c0);
            let d = norm(dc);
            let alpha = dc.1.atan2(dc.0);
            // Circle – straight – circle.
            let phi = if s0 == s1 {
                Some(alpha)
            } else if d >= 2.0 * r {
                // cross(u, dc) = −2 r s0 (derived from the tangent condition).
                Some(alpha + s0 * (2.0 * r / d).asin())
            } else {
                None
            };
            if let Some(phi) = phi {
                let q0 = at_heading(c0, phi, s0);
                let q1 = at_heading(c1, phi, s1);
                let mut p = Pieces::new();
                p.push(arc_from(c0, r, p0, sweep(h0, phi, s0)));
                p.push(Segment::Line { a: q0, b: q1 });
                p.push(arc_from(c1, r, q1, sweep(phi, h1, s1)));
                consider(p);
            }
            // Circle – circle – circle (both end circles on the same side).
            if s0 == s1 && d < 4.0 * r && d > 1e-12 {
                let beta = (d / (4.0 * r)).acos();
                for k in [1.0, -1.0] {
                    let a = alpha + k * beta;
                    let cm = add(c0, (2.0 * r * a.cos(), 2.0 * r * a.sin()));
                    let t1 = scale(add(c0, cm), 0.5);
                    let t2 = scale(add(cm, c1), 0.5);
                    // Heading on circle c0 at t1: left_of(h)·side·r = c0 − t1.
                    let heading = |c: Vec2, t: Vec2, side: f64| {
                        let n = scale(sub(c, t), side / r);
                        // left_of(h) = (−sin h, cos h)
                        (-n.0).atan2(n.1)
                    };
                    let g1 = heading(c0, t1, s0);
                    let g2 = heading(c1, t2, s1);
                    let mut p = Pieces::new();
                    p.push(arc_from(c0, r, p0, sweep(h0, g1, s0)));
                    p.push(arc_from(cm, r, t1, sweep(g1, g2, -s0)));
                    p.push(arc_from(c1, r, t2, sweep(g2, h1, s1)));
                    consider(p);
                }
            }
        }
    }
    best
}

/// How a corner is driven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// The pieces after the incoming line, in driving order.
    pub pieces: Pieces,
    /// Where the incoming line ends.
    pub entry: Vec2,
    /// Where the path is back on the outgoing line.
    pub exit: Vec2,
    /// True for an inside fillet; false for a turn at the rover's radius
    /// (which the rover slows for).
    pub fillet: bool,
}

/// The corner at `corner` between `prev → corner` and `corner → next`, for
/// a rover that must pass within `max_miss_m` of the corner and turns no
/// tighter than `radius_m`: the inside fillet of `preferred_m` (shrunk for
/// the miss, but never below `radius_m`) when it passes close enough;
/// otherwise the shortest turn of `radius_m` from the incoming line onto
/// the outgoing one that passes within half `max_miss_m` of the corner
/// (the rover drives it near its steering limit, so with more margin), leaving
/// and joining the lines at most `max_reach_m` from the corner (for the
/// sharpest corners, through the corner and back). A corner sharper than about 95° (at the
/// default radius and acceptance radius) is of the second kind: a fillet
/// that passes within the acceptance radius would be tighter than the
/// rover can steer, and the rover would swing wide. `None` for a
/// straight-through corner, a reversal or degenerate legs.
pub fn corner(
    prev: Vec2,
    corner: Vec2,
    next: Vec2,
    preferred_m: f64,
    radius_m: f64,
    max_miss_m: f64,
    max_reach_m: f64,
) -> Option<Corner> {
    let d1 = sub(corner, prev);
    let d2 = sub(next, corner);
    let (l1, l2) = (norm(d1), norm(d2));
    if l1 < 1e-6 || l2 < 1e-6 || !(radius_m > 0.0) {
        return None;
    }
    let h1 = d1.1.atan2(d1.0);
    let h2 = d2.1.atan2(d2.0);
    let turn = wrap(h2 - h1);
    if turn.abs() < 1e-3 {
        return None;
    }
    if turn.abs() < PI - 1e-3 {
        if let Some(f) = fillet(prev, corner, next, preferred_m.max(radius_m), max_miss_m) {
            if f.radius >= radius_m - 1e-9 {
                let mut pieces = Pieces::new();
                pieces.push(f.arc);
                return Some(Corner {
                    pieces,
                    entry: f.entry,
                    exit: f.exit,
                    fillet: true,
                });
            }
        }
    }
    // Otherwise the shortest turn at `radius_m` from the incoming line onto
    // the outgoing one that passes close enough to the corner: try leaving
    // and joining points along both lines.
    let u1 = scale(d1, 1.0 / l1);
    let u2 = scale(d2, 1.0 / l2);
    let (reach_in, reach_out) = (
        max_reach_m.clamp(0.0, 0.5 * l1),
        max_reach_m.clamp(0.0, 0.5 * l2),
    );
    let steps = 12;
    let mut best: Option<(f64, Pieces, Vec2, Vec2)> = None;
    for i in 0..=steps {
        let a = reach_in * i as f64 / steps as f64;
        let entry = sub(corner, scale(u1, a));
        for k in 0..=steps {
            let b = reach_out * k as f64 / steps as f64;
            let exit = add(corner, scale(u2, b));
            let Some(p) = dubins(entry, h1, exit, h2, radius_m) else {
                continue;
            };
            // What the turn adds to driving the two lines.
            let cost = p.length() - a - b;
            if best.as_ref().is_some_and(|(c, ..)| cost >= *c - 1e-9) {
                continue;
            }
            let miss = p
                .as_slice()
                .iter()
                .map(|s| s.project(corner).distance_m)
                .fold(f64::INFINITY, f64::min);
            // Leaving at the corner, the path passes through it.
            if i == 0 || miss <= 0.5 * max_miss_m {
                best = Some((cost, p, entry, exit));
            }
        }
    }
    best.map(|(_, pieces, entry, exit)| Corner {
        pieces,
        entry,
        exit,
        fillet: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_projection() {
        let s = Segment::Line {
            a: (0.0, 0.0),
            b: (10.0, 0.0),
        };
        let p = s.project((3.0, 2.0));
        assert_eq!(p.along_m, 3.0);
        assert_eq!(p.left_m, 2.0, "y>0 is left of an eastbound leg");
        assert_eq!(p.heading_rad, 0.0);
    }

    /// The cheap distance agrees with the projection's, beside, before and
    /// past a line (and on a point-long one), and on an arc.
    #[test]
    fn distance_matches_the_projection() {
        let segs = [
            Segment::Line {
                a: (0.0, 0.0),
                b: (10.0, 0.0),
            },
            Segment::Line {
                a: (1.0, 1.0),
                b: (1.0, 1.0),
            },
            Segment::Line {
                a: (-2.0, 3.0),
                b: (4.0, -5.0),
            },
            Segment::Arc {
                center: (0.0, 0.0),
                radius: 2.0,
                start: 0.0,
                sweep: 1.5,
            },
        ];
        let points = [
            (3.0, 2.0),
            (-4.0, 1.0),
            (13.0, -2.0),
            (1.0, 1.0),
            (0.5, 0.2),
        ];
        for s in segs {
            for p in points {
                let (a, b) = (s.distance_m(p), s.project(p).distance_m);
                assert!((a - b).abs() < 1e-12, "{s:?} {p:?}: {a} vs {b}");
            }
        }
        for p in points {
            let all = segs
                .iter()
                .map(|s| s.distance_m(p))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(Segment::nearest_distance_m(segs.iter(), p), all, "{p:?}");
        }
        assert!(Segment::nearest_distance_m([].iter(), (0.0, 0.0)).is_infinite());
        let line = segs[0];
        assert_eq!(line.distance_m((3.0, 2.0)), 2.0);
        assert_eq!(line.distance_m((13.0, 4.0)), 5.0);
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
        assert!(
            (end.0 - 10.0).abs() < 1e-9 && (end.1 - 2.0).abs() < 1e-9,
            "{end:?}"
        );
        // The miss limit shrinks the radius.
        let f = fillet((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), 2.0, 0.5).unwrap();
        assert!((f.corner_miss_m - 0.5).abs() < 1e-9);
    }

    /// Heading of a piece at its start and end (rad).
    fn headings(s: &Segment) -> (f64, f64) {
        let h = |at: f64| s.project(s.point_at(at)).heading_rad;
        (h(0.0), h(s.length()))
    }

    /// Pieces join end to start with the same heading.
    fn assert_continuous(p: &[Segment], from: Vec2, h0: f64, to: Vec2, h1: f64) {
        let mut at = from;
        let mut h = h0;
        for s in p {
            let start = s.point_at(0.0);
            assert!(norm(sub(start, at)) < 1e-9, "{start:?} vs {at:?} in {p:?}");
            let (a, b) = headings(s);
            assert!(wrap(a - h).abs() < 1e-9, "heading {a} vs {h} in {p:?}");
            at = s.end();
            h = b;
        }
        assert!(norm(sub(at, to)) < 1e-9, "ends at {at:?}, not {to:?}");
        assert!(wrap(h - h1).abs() < 1e-9, "ends heading {h}, not {h1}");
    }

    #[test]
    fn dubins_words() {
        // Straight ahead: one line of 10 m.
        let p = dubins((0.0, 0.0), 0.0, (10.0, 0.0), 0.0, 1.0).unwrap();
        assert_eq!(p.n, 1);
        assert!((p.length() - 10.0).abs() < 1e-9);
        // A U-turn onto the parallel line 2r to the left: half a circle.
        let p = dubins((0.0, 0.0), 0.0, (0.0, 3.0), PI, 1.5).unwrap();
        assert_eq!(p.n, 1);
        assert!((p.length() - PI * 1.5).abs() < 1e-9);
        assert_continuous(p.as_slice(), (0.0, 0.0), 0.0, (0.0, 3.0), PI);
        // Back through the same point the other way: right 60°, left 300°,
        // right 60° (the centres form an equilateral triangle), 7π/3 · r.
        let p = dubins((0.0, 0.0), 0.0, (0.0, 0.0), PI, 2.0).unwrap();
        assert_eq!(p.n, 3);
        assert!((p.length() - 7.0 * PI / 3.0 * 2.0).abs() < 1e-9, "{p:?}");
        assert_continuous(p.as_slice(), (0.0, 0.0), 0.0, (0.0, 0.0), PI);
        // (Its mirror image, left 60°, right 300°, left 60°, is as long.)
        let k: Vec<f64> = p.as_slice().iter().map(Segment::curvature).collect();
        assert!(k == [-0.5, 0.5, -0.5] || k == [0.5, -0.5, 0.5], "{k:?}");
        let sweeps: Vec<f64> = p.as_slice().iter().map(|s| s.length() / 2.0).collect();
        for (s, want) in sweeps.iter().zip([PI / 3.0, 5.0 * PI / 3.0, PI / 3.0]) {
            assert!((s - want).abs() < 1e-9, "{sweeps:?}");
        }
        // A sideways step 1 m left over 10 m: an S (left, line, right),
        // longer than 10 m but by little.
        let p = dubins((0.0, 0.0), 0.0, (10.0, 1.0), 0.0, 2.0).unwrap();
        assert_eq!(p.n, 3);
        assert!(p.segs[0].curvature() > 0.0 && p.segs[2].curvature() < 0.0);
        assert!(p.length() > 10.0 && p.length() < 10.1, "{}", p.length());
        assert_continuous(p.as_slice(), (0.0, 0.0), 0.0, (10.0, 1.0), 0.0);
        assert!(dubins((0.0, 0.0), 0.0, (1.0, 0.0), 0.0, 0.0).is_none());
    }

    /// Issue 15 item 2: a corner sharper than an inside fillet within the
    /// acceptance radius allows is driven through, then turned at the
    /// rover's radius back onto the outgoing line.
    #[test]
    fn sharp_corners_are_driven_through_and_rejoin_the_next_leg() {
        let r = 2.0;
        // 90°: the 2 m fillet passes 0.83 m from the corner, inside 0.9 m.
        let c = corner((-20.0, 0.0), (0.0, 0.0), (0.0, 20.0), r, r, 0.9, 3.0).unwrap();
        assert!(c.fillet);
        assert!((c.entry.0 + 2.0).abs() < 1e-9 && (c.exit.1 - 2.0).abs() < 1e-9);
        // 95°: the fillet would pass 2·(1/cos 47.5° − 1) = 0.96 m away.
        for turn_deg in [95.0f64, 120.0, 135.0, 150.0, 170.0, 180.0] {
            let h2 = turn_deg.to_radians();
            let next = (20.0 * h2.cos(), 20.0 * h2.sin());
            let c = corner((-20.0, 0.0), (0.0, 0.0), next, r, r, 0.9, 3.0).unwrap();
            assert!(!c.fillet, "{turn_deg}");
            // It leaves the incoming line at most 3 m before the corner.
            assert!(c.entry.1 == 0.0 && (-3.0 - 1e-9..=0.0).contains(&c.entry.0));
            let miss = c
                .pieces
                .as_slice()
                .iter()
                .map(|s| s.project((0.0, 0.0)).distance_m)
                .fold(f64::INFINITY, f64::min);
            assert!(miss <= 0.45, "{turn_deg}: {miss}");
            // The exit is on the outgoing line, at most 3 m along it.
            let along = c.exit.0 * h2.cos() + c.exit.1 * h2.sin();
            let off = c.exit.1 * h2.cos() - c.exit.0 * h2.sin();
            assert!(off.abs() < 1e-9 && (-1e-9..=3.0 + 1e-9).contains(&along));
            assert_continuous(c.pieces.as_slice(), c.entry, 0.0, c.exit, h2);
            for p in c.pieces.as_slice() {
                assert!(p.curvature().abs() <= 1.0 / r + 1e-12);
            }
            // Shorter (counting the outgoing line it covers) than the
            // loop back through the corner itself, and than 7π/3 · r.
            let lap = dubins((0.0, 0.0), 0.0, (0.0, 0.0), h2, r).unwrap().length();
            assert!(
                c.pieces.length() - along + c.entry.0 <= lap + 1e-9,
                "{turn_deg}"
            );
            assert!(lap <= 7.0 * PI / 3.0 * r + 1e-9, "{turn_deg}: {lap}");
            eprintln!(
                "{turn_deg}: {:.3} m, entry {:.3} exit {along:.3} m miss {miss:.3}",
                c.pieces.length(),
                c.entry.0
            );
        }
        // Left and right are mirror images.
        let h2 = -150f64.to_radians();
        let c = corner(
            (-20.0, 0.0),
            (0.0, 0.0),
            (20.0 * h2.cos(), 20.0 * h2.sin()),
            r,
            r,
            0.9,
            3.0,
        )
        .unwrap();
        let m = corner(
            (-20.0, 0.0),
            (0.0, 0.0),
            (20.0 * h2.cos(), -20.0 * h2.sin()),
            r,
            r,
            0.9,
            3.0,
        )
        .unwrap();
        assert!((c.pieces.length() - m.pieces.length()).abs() < 1e-9);
        assert!((c.exit.1 + m.exit.1).abs() < 1e-9);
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
        assert!(
            f.arc
                .project(((mid.0 + c.0) / 2.0, (mid.1 + c.1) / 2.0))
                .left_m
                > 0.0
        );
    }
}
