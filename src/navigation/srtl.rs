//! The path SmartRTL drives back along, as ArduPilot's SmartRTL keeps it:
//! a point each time the rover has moved `accuracy_m` from the last one,
//! in a buffer of at most `max_points`. When the buffer fills, the path is
//! simplified (Ramer–Douglas–Peucker with `accuracy_m`: points the path
//! passes within that distance of are dropped) and its loops are pruned
//! (two legs that come within `accuracy_m` of each other are joined where
//! they meet, and what was driven in between is dropped), so the way back
//! is short. If it is still full, the path is unusable and SmartRTL is not
//! available until the next arming. Local metres (x East, y North).

use super::fence::segment_segment_distance;
use super::path::Vec2;

/// The recorded path.
#[derive(Debug, Clone, PartialEq)]
pub struct SmartRtlPath {
    points: Vec<Vec2>,
    /// Working space of the clean-up, kept with the path so that cleaning
    /// up allocates nothing (it runs on the control loop's thread).
    scratch: Scratch,
    max_points: usize,
    accuracy_m: f64,
    /// The buffer overflowed: the path cannot be trusted to lead home.
    unusable: bool,
}

fn dist(a: Vec2, b: Vec2) -> f64 {
    // Not `hypot`: metres do not overflow, and this runs every tick.
    let (dx, dy) = (a.0 - b.0, a.1 - b.1);
    (dx * dx + dy * dy).sqrt()
}

/// The closest points of segments `a`–`b` and `c`–`d` (the first on
/// `a`–`b`).
fn closest_points(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> (Vec2, Vec2) {
    let proj = |p: Vec2, s: Vec2, e: Vec2| -> Vec2 {
        let (dx, dy) = (e.0 - s.0, e.1 - s.1);
        let l2 = dx * dx + dy * dy;
        if l2 < 1e-12 {
            return s;
        }
        let t = (((p.0 - s.0) * dx + (p.1 - s.1) * dy) / l2).clamp(0.0, 1.0);
        (s.0 + t * dx, s.1 + t * dy)
    };
    // Crossing: the crossing point on both.
    let r = (b.0 - a.0, b.1 - a.1);
    let s = (d.0 - c.0, d.1 - c.1);
    let den = r.0 * s.1 - r.1 * s.0;
    if den.abs() > 1e-12 {
        let t = ((c.0 - a.0) * s.1 - (c.1 - a.1) * s.0) / den;
        let u = ((c.0 - a.0) * r.1 - (c.1 - a.1) * r.0) / den;
        if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
            let p = (a.0 + t * r.0, a.1 + t * r.1);
            return (p, p);
        }
    }
    let candidates = [
        (a, proj(a, c, d)),
        (b, proj(b, c, d)),
        (proj(c, a, b), c),
        (proj(d, a, b), d),
    ];
    candidates
        .into_iter()
        .min_by(|x, y| dist(x.0, x.1).total_cmp(&dist(y.0, y.1)))
        .unwrap_or((a, c))
}

/// The clean-up's working space.
#[derive(Debug, Clone, Default, PartialEq)]
struct Scratch {
    out: Vec<Vec2>,
    keep: Vec<bool>,
    stack: Vec<(usize, usize)>,
}

impl Scratch {
    fn with_capacity(n: usize) -> Self {
        Scratch {
            out: Vec::with_capacity(n),
            keep: Vec::with_capacity(n),
            stack: Vec::with_capacity(n),
        }
    }
}

/// Ramer–Douglas–Peucker: the points of `pts` needed to stay within
/// `eps_m` of it (the first and last always kept).
pub fn simplify(pts: &[Vec2], eps_m: f64) -> Vec<Vec2> {
    let mut scratch = Scratch::default();
    simplify_into(pts, eps_m, &mut scratch);
    scratch.out
}

/// [`simplify`] into `scratch.out`, with the scratch's buffers.
fn simplify_into(pts: &[Vec2], eps_m: f64, scratch: &mut Scratch) {
    let Scratch { out, keep, stack } = scratch;
    out.clear();
    if pts.len() < 3 {
        out.extend_from_slice(pts);
        return;
    }
    keep.clear();
    keep.resize(pts.len(), false);
    keep[0] = true;
    keep[pts.len() - 1] = true;
    // An explicit stack: a long path must not recurse deeply.
    stack.clear();
    stack.push((0usize, pts.len() - 1));
    while let Some((first, last)) = stack.pop() {
        if last <= first + 1 {
            continue;
        }
        let (mut worst, mut worst_d) = (first, -1.0);
        for (i, p) in pts.iter().enumerate().take(last).skip(first + 1) {
            let d = super::fence::point_segment_distance(*p, pts[first], pts[last]);
            if d > worst_d {
                worst = i;
                worst_d = d;
            }
        }
        if worst_d > eps_m {
            keep[worst] = true;
            stack.push((first, worst));
            stack.push((worst, last));
        }
    }
    out.extend(
        pts.iter()
            .zip(keep.iter())
            .filter_map(|(p, k)| k.then_some(*p)),
    );
}

/// Cut the loops out of `pts`: wherever leg `i` comes within `eps_m` of a
/// later leg `j`, the path goes from leg `i` straight onto leg `j` at the
/// point where they meet, dropping the points in between. The earliest leg
/// and the latest leg it meets are joined first, so a loop inside a loop
/// goes with it.
pub fn prune_loops(pts: &[Vec2], eps_m: f64) -> Vec<Vec2> {
    let mut p = pts.to_vec();
    prune_loops_in_place(&mut p, eps_m);
    p
}

/// [`prune_loops`] on `p` itself (a join only shortens it).
fn prune_loops_in_place(p: &mut Vec<Vec2>, eps_m: f64) {
    let mut i = 0;
    while i + 3 < p.len() {
        let mut joined = false;
        // Leg i is p[i]–p[i+1]; legs i+1 share a point with it.
        let mut j = p.len() - 2;
        while j >= i + 2 {
            if segment_segment_distance(p[i], p[i + 1], p[j], p[j + 1]) < eps_m {
                let (on_i, on_j) = closest_points(p[i], p[i + 1], p[j], p[j + 1]);
                let meet = ((on_i.0 + on_j.0) / 2.0, (on_i.1 + on_j.1) / 2.0);
                // p[i] → meet → p[j+1]: both halves were driven.
                p.splice(i + 1..=j, [meet]);
                joined = true;
                break;
            }
            j -= 1;
        }
        if !joined {
            i += 1;
        }
    }
}

impl SmartRtlPath {
    /// An empty path keeping at most `max_points` (0: SmartRTL off).
    pub fn new(max_points: usize, accuracy_m: f64) -> Self {
        SmartRtlPath {
            points: Vec::with_capacity(max_points.min(1000)),
            scratch: Scratch::with_capacity(max_points.min(1000)),
            max_points,
            accuracy_m: accuracy_m.max(0.01),
            unusable: max_points == 0,
        }
    }

    /// Start again from `pos` (on arming).
    pub fn reset(&mut self, pos: Vec2) {
        self.points.clear();
        self.unusable = self.max_points == 0;
        if !self.unusable {
            self.points.push(pos);
        }
    }

    pub fn points(&self) -> &[Vec2] {
        &self.points
    }

    pub fn usable(&self) -> bool {
        !self.unusable && !self.points.is_empty()
    }

    /// The rover is at `pos`. Returns true when the path has just become
    /// unusable (the buffer is full even after simplifying and pruning).
    pub fn record(&mut self, pos: Vec2) -> bool {
        if self.unusable || !(pos.0.is_finite() && pos.1.is_finite()) {
            return false;
        }
        match self.points.last() {
            Some(last) if dist(*last, pos) < self.accuracy_m => return false,
            _ => {}
        }
        if self.points.len() >= self.max_points {
            self.clean_up();
            if self.points.len() >= self.max_points {
                self.unusable = true;
                return true;
            }
        }
        self.points.push(pos);
        false
    }

    /// Simplify and prune loops now.
    pub fn clean_up(&mut self) {
        prune_loops_in_place(&mut self.points, self.accuracy_m);
        simplify_into(&self.points, self.accuracy_m, &mut self.scratch);
        std::mem::swap(&mut self.points, &mut self.scratch.out);
    }

    /// The way back from `pos`: the cleaned-up path driven backwards, its
    /// last point where the path began (`None`: unusable).
    pub fn way_back(&mut self, pos: Vec2) -> Option<Vec<Vec2>> {
        if !self.usable() {
            return None;
        }
        self.record(pos);
        if self.unusable {
            return None;
        }
        let mut all = self.points.clone();
        if all.last().is_some_and(|l| dist(*l, pos) > 1e-6) {
            all.push(pos);
        }
        let mut back = simplify(&prune_loops(&all, self.accuracy_m), self.accuracy_m);
        back.reverse();
        Some(back)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn length(p: &[Vec2]) -> f64 {
        p.windows(2).map(|w| dist(w[0], w[1])).sum()
    }

    #[test]
    fn a_straight_drive_is_two_points() {
        let pts: Vec<Vec2> = (0..=50)
            .map(|i| (i as f64, 0.01 * (i % 2) as f64))
            .collect();
        assert_eq!(simplify(&pts, 0.5), vec![(0.0, 0.0), (50.0, 0.0)]);
        // An L keeps its corner.
        let mut l: Vec<Vec2> = (0..=10).map(|i| (i as f64, 0.0)).collect();
        l.extend((1..=10).map(|i| (10.0, i as f64)));
        assert_eq!(
            simplify(&l, 0.5),
            vec![(0.0, 0.0), (10.0, 0.0), (10.0, 10.0)]
        );
    }

    #[test]
    fn a_loop_is_cut_out_of_the_way_back() {
        // East 20 m, a 10 m square loop north of the line, back to the
        // line, on east 20 m more: the loop goes.
        let mut pts = vec![(0.0, 0.0), (10.0, 0.0), (20.0, 0.0)];
        pts.extend([
            (20.0, 10.0),
            (10.0, 10.0),
            (10.0, -1.0),
            (30.0, -1.0),
            (40.0, -1.0),
        ]);
        let pruned = prune_loops(&pts, 2.0);
        let before = length(&pts);
        let after = length(&pruned);
        assert!(after < before - 35.0, "{before} → {after}: {pruned:?}");
        // It still starts and ends where the drive did, and every point is
        // on the way driven.
        assert_eq!(pruned.first(), Some(&(0.0, 0.0)));
        assert_eq!(pruned.last(), Some(&(40.0, -1.0)));
        assert!((after - 40.0).abs() < 1.0, "{after}");
    }

    #[test]
    fn recording_is_bounded_and_a_full_buffer_makes_it_unusable() {
        let mut p = SmartRtlPath::new(20, 1.0);
        p.reset((0.0, 0.0));
        // Back and forth along one line 30 times: prunes to a short path.
        for k in 0..30 {
            for i in 0..=10 {
                let x = if k % 2 == 0 {
                    i as f64
                } else {
                    10.0 - i as f64
                };
                assert!(!p.record((x * 2.0, 0.0)));
            }
        }
        assert!(p.usable() && p.points().len() <= 20, "{:?}", p.points());
        let back = p.way_back((0.0, 0.5)).unwrap();
        assert!(length(&back) < 5.0, "{back:?}");
        // A spiral outwards never meets itself: it fills the buffer.
        let mut s = SmartRtlPath::new(20, 0.5);
        s.reset((0.0, 0.0));
        let mut full = false;
        for i in 1..400 {
            let a = i as f64 * 0.3;
            full |= s.record((a * a.cos(), a * a.sin()));
        }
        assert!(full && !s.usable());
        assert_eq!(s.way_back((0.0, 0.0)), None);
        // Points closer than the accuracy are not kept; NaN is ignored.
        let mut q = SmartRtlPath::new(10, 2.0);
        q.reset((0.0, 0.0));
        q.record((1.0, 0.0));
        q.record((f64::NAN, 0.0));
        assert_eq!(q.points(), &[(0.0, 0.0)]);
        assert!(!SmartRtlPath::new(0, 2.0).usable(), "SRTL_POINTS 0: off");
    }

    /// The clean-up runs on the control loop's thread when the buffer
    /// fills: it works in the path's own buffers, so the path neither
    /// allocates then nor grows its buffer again afterwards (it replaced
    /// the buffer with one of the cleaned-up size, and the next points
    /// reallocated it as it doubled: 142 allocations in the steady hour
    /// of `benches/alloc_per_step.rs`).
    #[test]
    fn cleaning_up_keeps_the_buffers() {
        let mut p = SmartRtlPath::new(40, 1.0);
        p.reset((0.0, 0.0));
        let cap = p.points.capacity();
        let mut cleaned = 0;
        // Laps of a 10 m square: each lap prunes to a few points.
        for lap in 0..10 {
            for k in 0..40 {
                let t = f64::from(k) * 1.0;
                let (x, y) = match k / 10 {
                    0 => (t, 0.0),
                    1 => (10.0, t - 10.0),
                    2 => (30.0 - t, 10.0),
                    _ => (0.0, 40.0 - t),
                };
                let before = p.points().len();
                assert!(!p.record((x, y + 0.01 * f64::from(lap))));
                if p.points().len() < before {
                    cleaned += 1;
                }
                assert_eq!(p.points.capacity(), cap, "lap {lap}, point {k}");
            }
        }
        assert!(cleaned >= 5, "{cleaned}");
        assert!(p.usable());
    }
}
