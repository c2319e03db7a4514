//! Plane geometry for fences (the zones themselves are in `mission::fence`), in local metres (x East, y North, as the
//! path follower uses): polygons and circles, point-in-zone with the
//! boundary counted as inside, distance to the boundary, a segment's
//! clearance from a boundary, polygon inflation, self-intersection.
//!
//! Every function is total: degenerate input (zero-length edges, points on
//! the boundary) gives a defined answer, never a panic.

use crate::navigation::path::Vec2;
use thiserror::Error;

/// Lengths below this count as zero (m): far below what a GNSS fence
/// vertex resolves (1e-7° is about 1 cm).
pub const EPS_M: f64 = 1e-6;

/// Why a set of vertices is not a usable polygon.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ShapeError {
    #[error("a polygon needs at least 3 vertices, it has {0}")]
    TooFewVertices(usize),
    #[error("vertex {0} is not a finite position")]
    NotFinite(usize),
    #[error("vertices {0} and {1} are the same point")]
    RepeatedVertex(usize, usize),
    #[error("edges {0} and {1} cross (the polygon is self-intersecting)")]
    SelfIntersecting(usize, usize),
    #[error("the polygon has no area")]
    NoArea,
    #[error("a circle's radius must be positive and finite, it is {0} m")]
    BadRadius(f64),
}

fn sub(a: Vec2, b: Vec2) -> Vec2 {
    (a.0 - b.0, a.1 - b.1)
}

fn dot(a: Vec2, b: Vec2) -> f64 {
    a.0 * b.0 + a.1 * b.1
}

fn cross(a: Vec2, b: Vec2) -> f64 {
    a.0 * b.1 - a.1 * b.0
}

fn len(a: Vec2) -> f64 {
    // Not `hypot`: metres do not overflow, and this runs every tick.
    (a.0 * a.0 + a.1 * a.1).sqrt()
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let d = sub(b, a);
    let l2 = dot(d, d);
    if l2 < EPS_M * EPS_M {
        return len(sub(p, a));
    }
    let t = (dot(sub(p, a), d) / l2).clamp(0.0, 1.0);
    len(sub(p, (a.0 + t * d.0, a.1 + t * d.1)))
}

/// Whether segments `a`–`b` and `c`–`d` share a point (touching counts).
pub fn segments_intersect(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let d1 = cross(sub(b, a), sub(c, a));
    let d2 = cross(sub(b, a), sub(d, a));
    let d3 = cross(sub(d, c), sub(a, c));
    let d4 = cross(sub(d, c), sub(b, c));
    let tol = EPS_M * (len(sub(b, a)) + len(sub(d, c)) + 1.0);
    if ((d1 > tol && d2 < -tol) || (d1 < -tol && d2 > tol))
        && ((d3 > tol && d4 < -tol) || (d3 < -tol && d4 > tol))
    {
        return true;
    }
    // Touching or collinear: some endpoint lies on the other segment.
    point_segment_distance(c, a, b) <= EPS_M
        || point_segment_distance(d, a, b) <= EPS_M
        || point_segment_distance(a, c, d) <= EPS_M
        || point_segment_distance(b, c, d) <= EPS_M
}

/// Shortest distance between segments `a`–`b` and `c`–`d` (0 if they meet).
pub fn segment_segment_distance(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> f64 {
    if segments_intersect(a, b, c, d) {
        return 0.0;
    }
    point_segment_distance(a, c, d)
        .min(point_segment_distance(b, c, d))
        .min(point_segment_distance(c, a, b))
        .min(point_segment_distance(d, a, b))
}

/// A simple polygon (not self-intersecting), vertices counter-clockwise.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    vertices: Vec<Vec2>,
}

impl Polygon {
    /// A polygon from its vertices in either order (stored counter-clockwise);
    /// refused with fewer than 3 vertices, a repeated vertex, no area or
    /// crossing edges.
    pub fn new(mut vertices: Vec<Vec2>) -> Result<Polygon, ShapeError> {
        let n = vertices.len();
        if n < 3 {
            return Err(ShapeError::TooFewVertices(n));
        }
        if let Some(i) = vertices
            .iter()
            .position(|v| !(v.0.is_finite() && v.1.is_finite()))
        {
            return Err(ShapeError::NotFinite(i));
        }
        for i in 0..n {
            let j = (i + 1) % n;
            if len(sub(vertices[i], vertices[j])) < EPS_M {
                return Err(ShapeError::RepeatedVertex(i.min(j), i.max(j)));
            }
        }
        if let Some((i, j)) = self_intersection(&vertices) {
            return Err(ShapeError::SelfIntersecting(i, j));
        }
        let area = signed_area(&vertices);
        if area.abs() < EPS_M {
            return Err(ShapeError::NoArea);
        }
        if area < 0.0 {
            vertices.reverse();
        }
        Ok(Polygon { vertices })
    }

    /// The vertices, counter-clockwise.
    pub fn vertices(&self) -> &[Vec2] {
        &self.vertices
    }

    /// Area (m²).
    pub fn area_m2(&self) -> f64 {
        signed_area(&self.vertices).abs()
    }

    fn edges(&self) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
        let n = self.vertices.len();
        (0..n).map(move |i| (self.vertices[i], self.vertices[(i + 1) % n]))
    }

    /// Distance from `p` to the nearest edge.
    pub fn distance_to_boundary_m(&self, p: Vec2) -> f64 {
        self.edges()
            .map(|(a, b)| point_segment_distance(p, a, b))
            .fold(f64::INFINITY, f64::min)
    }

    /// `p` is inside or on the boundary.
    pub fn contains(&self, p: Vec2) -> bool {
        if self.distance_to_boundary_m(p) <= EPS_M {
            return true;
        }
        // Crossing number of a ray to +x; half-open edges count each vertex once.
        let mut inside = false;
        for (a, b) in self.edges() {
            if (a.1 > p.1) != (b.1 > p.1) {
                let x = a.0 + (p.1 - a.1) * (b.0 - a.0) / (b.1 - a.1);
                if x > p.0 {
                    inside = !inside;
                }
            }
        }
        inside
    }

    /// Distance to the boundary, positive inside, negative outside (m).
    pub fn signed_distance_m(&self, p: Vec2) -> f64 {
        let d = self.distance_to_boundary_m(p);
        if self.contains(p) {
            d
        } else {
            -d
        }
    }

    /// Whether the segment `a`–`b` meets the boundary.
    pub fn segment_meets_boundary(&self, a: Vec2, b: Vec2) -> bool {
        self.edges().any(|(c, d)| segments_intersect(a, b, c, d))
    }

    /// Shortest distance between the segment `a`–`b` and the boundary.
    pub fn segment_boundary_distance_m(&self, a: Vec2, b: Vec2) -> f64 {
        self.edges()
            .map(|(c, d)| segment_segment_distance(a, b, c, d))
            .fold(f64::INFINITY, f64::min)
    }

    /// The polygon grown outward by `margin_m` (shrunk for a negative
    /// margin): every edge moved along its normal, corners mitred, and a
    /// corner sharper than 60° bevelled so that it reaches no further than
    /// twice the margin. Used to keep routes clear of a zone by the margin.
    /// Shrinking a polygon by more than its narrowest part gives an error.
    pub fn inflate(&self, margin_m: f64) -> Result<Polygon, ShapeError> {
        if !margin_m.is_finite() {
            return Err(ShapeError::NoArea);
        }
        if margin_m.abs() < EPS_M {
            return Ok(self.clone());
        }
        let v = &self.vertices;
        let n = v.len();
        let mut out = Vec::with_capacity(2 * n);
        for i in 0..n {
            let prev = v[(i + n - 1) % n];
            let cur = v[i];
            let next = v[(i + 1) % n];
            // Outward normals of a counter-clockwise polygon point right.
            let n1 = unit_right(sub(cur, prev));
            let n2 = unit_right(sub(next, cur));
            let bis = (n1.0 + n2.0, n1.1 + n2.1);
            let cos_half = (dot(n1, n2).clamp(-1.0, 1.0) * 0.5 + 0.5).sqrt();
            let turn = cross(sub(cur, prev), sub(next, cur));
            // A corner pointing away from the side the offset moves to
            // gets a long miter: bevel it when the miter exceeds 2 margins.
            let convex_for_offset = (turn > 0.0) == (margin_m > 0.0);
            if cos_half > 0.5 || !convex_for_offset {
                let bl = len(bis);
                if bl < EPS_M {
                    return Err(ShapeError::NoArea);
                }
                let m = margin_m / cos_half.max(1e-3);
                out.push((cur.0 + bis.0 / bl * m, cur.1 + bis.1 / bl * m));
            } else {
                out.push((cur.0 + n1.0 * margin_m, cur.1 + n1.1 * margin_m));
                out.push((cur.0 + n2.0 * margin_m, cur.1 + n2.1 * margin_m));
            }
        }
        // Every new vertex is the margin away from the old boundary, on
        // the right side; one that is not means a part folded over (a
        // polygon shrunk past its narrowest width, a notch closed up).
        for q in &out {
            let d = self.distance_to_boundary_m(*q);
            if d < margin_m.abs() - 1e-6 || self.contains(*q) != (margin_m < 0.0) {
                return Err(ShapeError::NoArea);
            }
        }
        Polygon::new(out)
    }
}

fn unit_right(d: Vec2) -> Vec2 {
    let l = len(d).max(EPS_M);
    (d.1 / l, -d.0 / l)
}

fn signed_area(v: &[Vec2]) -> f64 {
    let n = v.len();
    (0..n).map(|i| cross(v[i], v[(i + 1) % n])).sum::<f64>() * 0.5
}

/// The first pair of edges (by index) that cross or touch, other than
/// neighbours at their shared vertex; a neighbour folding back over its
/// predecessor counts.
pub fn self_intersection(v: &[Vec2]) -> Option<(usize, usize)> {
    let n = v.len();
    if n < 3 {
        return None;
    }
    let e = |i: usize| (v[i], v[(i + 1) % n]);
    for i in 0..n {
        for j in (i + 1)..n {
            let (a, b) = e(i);
            let (c, d) = e(j);
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                // They share a vertex; they cross only by folding back.
                let (p, shared, q) = if j == i + 1 { (a, b, d) } else { (c, a, b) };
                let u = sub(p, shared);
                let w = sub(q, shared);
                let folded = cross(u, w).abs() <= EPS_M * (len(u) + len(w)) && dot(u, w) > 0.0;
                if folded {
                    return Some((i, j));
                }
            } else if segments_intersect(a, b, c, d) {
                return Some((i, j));
            }
        }
    }
    None
}

/// A circle in local metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub center: Vec2,
    pub radius_m: f64,
}

impl Circle {
    pub fn new(center: Vec2, radius_m: f64) -> Result<Circle, ShapeError> {
        if !(radius_m.is_finite() && radius_m > 0.0) {
            return Err(ShapeError::BadRadius(radius_m));
        }
        if !(center.0.is_finite() && center.1.is_finite()) {
            return Err(ShapeError::NotFinite(0));
        }
        Ok(Circle { center, radius_m })
    }

    /// `p` is inside or on the circle.
    pub fn contains(&self, p: Vec2) -> bool {
        len(sub(p, self.center)) <= self.radius_m + EPS_M
    }

    /// Distance to the circle, positive inside, negative outside (m).
    pub fn signed_distance_m(&self, p: Vec2) -> f64 {
        self.radius_m - len(sub(p, self.center))
    }

    /// Whether the segment `a`–`b` meets the circle line.
    pub fn segment_meets_boundary(&self, a: Vec2, b: Vec2) -> bool {
        let near = point_segment_distance(self.center, a, b);
        let far = len(sub(a, self.center)).max(len(sub(b, self.center)));
        near <= self.radius_m + EPS_M && far >= self.radius_m - EPS_M
    }

    /// Shortest distance between the segment `a`–`b` and the circle line.
    pub fn segment_boundary_distance_m(&self, a: Vec2, b: Vec2) -> f64 {
        if self.segment_meets_boundary(a, b) {
            return 0.0;
        }
        let near = point_segment_distance(self.center, a, b);
        let far = len(sub(a, self.center)).max(len(sub(b, self.center)));
        if near > self.radius_m {
            near - self.radius_m
        } else {
            self.radius_m - far
        }
    }
}

/// A polygon or a circle.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Polygon(Polygon),
    Circle(Circle),
}

impl Shape {
    pub fn contains(&self, p: Vec2) -> bool {
        match self {
            Shape::Polygon(s) => s.contains(p),
            Shape::Circle(s) => s.contains(p),
        }
    }

    /// Distance to the boundary, positive inside, negative outside (m).
    pub fn signed_distance_m(&self, p: Vec2) -> f64 {
        match self {
            Shape::Polygon(s) => s.signed_distance_m(p),
            Shape::Circle(s) => s.signed_distance_m(p),
        }
    }

    /// The segment `a`–`b`'s distance from the boundary, positive if it is
    /// all inside, negative if all outside, 0 if it meets the boundary.
    pub fn segment_signed_clearance_m(&self, a: Vec2, b: Vec2) -> f64 {
        let (meets, d) = match self {
            Shape::Polygon(s) => (
                s.segment_meets_boundary(a, b),
                s.segment_boundary_distance_m(a, b),
            ),
            Shape::Circle(s) => (
                s.segment_meets_boundary(a, b),
                s.segment_boundary_distance_m(a, b),
            ),
        };
        if meets {
            0.0
        } else if self.contains(a) {
            d
        } else {
            -d
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(side: f64) -> Polygon {
        Polygon::new(vec![(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)]).unwrap()
    }

    /// A U open to the north: 30 m wide, 20 m deep, arms 10 m wide.
    fn u_shape() -> Polygon {
        Polygon::new(vec![
            (0.0, 0.0),
            (30.0, 0.0),
            (30.0, 20.0),
            (20.0, 20.0),
            (20.0, 10.0),
            (10.0, 10.0),
            (10.0, 20.0),
            (0.0, 20.0),
        ])
        .unwrap()
    }

    #[test]
    fn point_in_polygon_counts_the_boundary_as_inside() {
        let s = square(10.0);
        assert!(s.contains((5.0, 5.0)));
        assert!(s.contains((0.0, 5.0)), "on an edge");
        assert!(s.contains((10.0, 10.0)), "on a vertex");
        assert!(s.contains((10.0 - 1e-7, 3.0)));
        assert!(!s.contains((10.0 + 1e-3, 3.0)));
        assert!(!s.contains((-1.0, 0.0)), "in line with an edge, outside");
        assert!(!s.contains((11.0, 10.0)), "the ray passes through a vertex");
        let u = u_shape();
        assert!(!u.contains((15.0, 15.0)), "in the notch");
        assert!(u.contains((15.0, 10.0)), "on the notch's floor");
        assert!(u.contains((5.0, 15.0)) && u.contains((25.0, 15.0)));
        assert!(!u.contains((-5.0, 10.0)), "the ray crosses both arms");
    }

    #[test]
    fn distances_to_the_boundary() {
        let s = square(10.0);
        assert!((s.signed_distance_m((5.0, 5.0)) - 5.0).abs() < 1e-12);
        assert!((s.signed_distance_m((2.0, 7.0)) - 2.0).abs() < 1e-12);
        assert!((s.signed_distance_m((13.0, 14.0)) + 5.0).abs() < 1e-12);
        assert_eq!(s.signed_distance_m((10.0, 4.0)), 0.0);
        let c = Circle::new((0.0, 0.0), 10.0).unwrap();
        assert!((c.signed_distance_m((3.0, 4.0)) - 5.0).abs() < 1e-12);
        assert!((c.signed_distance_m((0.0, -12.0)) + 2.0).abs() < 1e-12);
        assert!(c.contains((10.0, 0.0)) && !c.contains((10.01, 0.0)));
    }

    #[test]
    fn shapes_are_checked() {
        assert_eq!(
            Polygon::new(vec![(0.0, 0.0), (1.0, 0.0)]),
            Err(ShapeError::TooFewVertices(2))
        );
        // A bow tie: edges 0 (0,0)-(10,10) and 2 (10,0)-(0,10) cross.
        assert_eq!(
            Polygon::new(vec![(0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0)]),
            Err(ShapeError::SelfIntersecting(0, 2))
        );
        assert_eq!(
            Polygon::new(vec![(0.0, 0.0), (5.0, 0.0), (10.0, 0.0)]),
            Err(ShapeError::SelfIntersecting(0, 2)),
            "all on one line: the closing edge runs back over the others"
        );
        assert_eq!(
            Polygon::new(vec![(0.0, 0.0), (4.0, 0.0), (4.0, 0.0), (0.0, 4.0)]),
            Err(ShapeError::RepeatedVertex(1, 2))
        );
        assert_eq!(
            Polygon::new(vec![(0.0, 0.0), (f64::NAN, 0.0), (0.0, 4.0)]),
            Err(ShapeError::NotFinite(1))
        );
        // A vertex touching a non-adjacent edge is a self-intersection too.
        assert!(matches!(
            Polygon::new(vec![
                (0.0, 0.0),
                (10.0, 0.0),
                (10.0, 10.0),
                (5.0, 0.0),
                (0.0, 10.0)
            ]),
            Err(ShapeError::SelfIntersecting(..))
        ));
        assert!(Circle::new((0.0, 0.0), 0.0).is_err());
        assert!(Circle::new((0.0, 0.0), f64::INFINITY).is_err());
        // Clockwise input is stored counter-clockwise, with the same area.
        let cw = Polygon::new(vec![(0.0, 0.0), (0.0, 10.0), (10.0, 10.0), (10.0, 0.0)]).unwrap();
        assert_eq!(cw.area_m2(), 100.0);
        assert_eq!(cw.vertices()[1], (10.0, 10.0));
        assert_eq!(u_shape().area_m2(), 500.0);
    }

    #[test]
    fn inflation_moves_every_edge_by_the_margin() {
        let big = square(10.0).inflate(1.0).unwrap();
        assert!((big.area_m2() - 144.0).abs() < 1e-9, "{}", big.area_m2());
        assert!(big.contains((-0.99, -0.99)) && !big.contains((-1.01, 5.0)));
        let small = square(10.0).inflate(-2.0).unwrap();
        assert!((small.area_m2() - 36.0).abs() < 1e-9);
        assert!(square(10.0).inflate(-6.0).is_err(), "shrunk past nothing");
        // The U's notch (10 m wide) narrows to 8 m; its concave corners
        // stay mitred, the area grows by the perimeter times the margin
        // plus the four outer corners' squares minus the two inner ones.
        let u = u_shape().inflate(1.0).unwrap();
        assert_eq!(u.vertices().len(), 8);
        assert!((u.area_m2() - (500.0 + 120.0 + 6.0 * 1.0 - 2.0 * 1.0)).abs() < 1e-9);
        assert!(!u.contains((15.0, 15.0)) && u.contains((10.9, 15.0)));
        // A sharp corner (about 11°) is bevelled: nothing reaches further
        // than twice the margin from the original.
        let spike = Polygon::new(vec![(0.0, 0.0), (20.0, 1.0), (0.0, 2.0)]).unwrap();
        let grown = spike.inflate(1.0).unwrap();
        assert_eq!(grown.vertices().len(), 4, "{:?}", grown.vertices());
        for v in grown.vertices() {
            assert!(spike.distance_to_boundary_m(*v) <= 2.0 + 1e-9, "{v:?}");
        }
    }

    #[test]
    fn segments_against_zones() {
        let s = square(10.0);
        let z = Shape::Polygon(s.clone());
        // Crossing, inside, outside, grazing a vertex.
        assert_eq!(z.segment_signed_clearance_m((-5.0, 5.0), (5.0, 5.0)), 0.0);
        assert!((z.segment_signed_clearance_m((2.0, 3.0), (8.0, 3.0)) - 2.0).abs() < 1e-12);
        assert!((z.segment_signed_clearance_m((-4.0, -1.0), (-4.0, 11.0)) + 4.0).abs() < 1e-12);
        assert_eq!(z.segment_signed_clearance_m((-1.0, 11.0), (1.0, 9.0)), 0.0);
        assert!(
            (z.segment_signed_clearance_m((-3.0, 13.0), (3.0, 13.0)) + 3.0).abs() < 1e-12,
            "passing over the corner"
        );
        // A leg across the U's notch crosses it twice with both ends inside.
        let u = Shape::Polygon(u_shape());
        assert_eq!(u.segment_signed_clearance_m((5.0, 15.0), (25.0, 15.0)), 0.0);
        let c = Shape::Circle(Circle::new((0.0, 0.0), 5.0).unwrap());
        assert_eq!(c.segment_signed_clearance_m((-10.0, 3.0), (10.0, 3.0)), 0.0);
        assert!((c.segment_signed_clearance_m((-10.0, 7.0), (10.0, 7.0)) + 2.0).abs() < 1e-12);
        assert!((c.segment_signed_clearance_m((-1.0, 0.0), (2.0, 0.0)) - 3.0).abs() < 1e-12);
        assert!(segments_intersect(
            (0.0, 0.0),
            (2.0, 0.0),
            (1.0, 0.0),
            (3.0, 0.0)
        ));
        assert!(!segments_intersect(
            (0.0, 0.0),
            (2.0, 0.0),
            (0.0, 1.0),
            (2.0, 1.0)
        ));
        assert!(
            (segment_segment_distance((0.0, 0.0), (2.0, 0.0), (3.0, 4.0), (3.0, 9.0))
                - 17f64.sqrt())
            .abs()
                < 1e-12
        );
    }
}
