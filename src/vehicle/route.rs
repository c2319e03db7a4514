//! Routes around keep-out zones, as ArduPilot's Dijkstra object avoidance
//! (`OA_TYPE` 2) plans them: the corners of the exclusion zones grown by
//! the margin (circles as 16-gons around them) and of the inclusion zones
//! shrunk by it are the nodes of a visibility graph, two nodes are joined
//! when the straight leg between them keeps the margin from every
//! boundary, and Dijkstra's algorithm finds the shortest way. The corners
//! are placed a little beyond the margin, so that legs along a grown edge
//! pass the margin check. Corners are driven as waypoints, so the turns are
//! the follower's (a fillet within the acceptance radius, or a slow turn).

use super::geofence::Enforced;
use crate::mission::fence::Zone;
use crate::navigation::fence::Shape;
use crate::navigation::path::{Corner, Vec2};

/// Corners sit this much beyond the margin (m).
const CLEARANCE_M: f64 = 0.25;
/// Sides of the polygon around an exclusion circle.
const CIRCLE_SIDES: usize = 16;
/// More nodes than this (zone corners) are not searched: the search checks
/// up to this squared number of legs against every fence edge, in one
/// control tick (120 nodes and 64 edges: about a million segment tests).
pub const MAX_NODES: usize = 120;

/// The corners of `z` grown (exclusion) or shrunk (inclusion) by `grow_m`,
/// each with the unit direction away from its two edges (the outward
/// bisector at a corner the free space wraps round), along which a corner
/// is pushed to make room for the turn driven at it.
fn corners(z: &Zone, grow_m: f64) -> Vec<(Vec2, Vec2)> {
    let points: Vec<Vec2> = match (&z.shape, z.inclusion) {
        (Shape::Polygon(p), false) => p
            .inflate(grow_m)
            .map(|q| q.vertices().to_vec())
            .unwrap_or_default(),
        (Shape::Polygon(p), true) => p
            .inflate(-grow_m)
            .map(|q| q.vertices().to_vec())
            .unwrap_or_default(),
        (Shape::Circle(c), false) => {
            // A 16-gon around the circle grown by the margin.
            let step = std::f64::consts::TAU / CIRCLE_SIDES as f64;
            let r = (c.radius_m + grow_m) / (0.5 * step).cos();
            (0..CIRCLE_SIDES)
                .map(|k| {
                    let a = k as f64 * step;
                    (c.center.0 + r * a.cos(), c.center.1 + r * a.sin())
                })
                .collect()
        }
        // Inside a circle every straight leg between allowed points is
        // allowed: no corners to go round.
        (Shape::Circle(_), true) => Vec::new(),
    };
    let n = points.len();
    let unit = |v: Vec2| {
        let l = v.0.hypot(v.1);
        if l > 1e-12 {
            (v.0 / l, v.1 / l)
        } else {
            (0.0, 0.0)
        }
    };
    (0..n)
        .map(|k| {
            let (p, c, q) = (points[(k + n - 1) % n], points[k], points[(k + 1) % n]);
            let e1 = unit((c.0 - p.0, c.1 - p.1));
            let e2 = unit((q.0 - c.0, q.1 - c.1));
            (c, unit((e1.0 - e2.0, e1.1 - e2.1)))
        })
        .collect()
}

/// The shortest route from `from` to `to` keeping `margin_m` from every
/// boundary of `fence`'s zones: the points to drive through after `from`,
/// ending with `to`. `None` when `to` is too near a boundary or no way
/// exists. A rover already closer than the margin (stopped by a breach)
/// may leave from there as long as it gets no closer.
pub fn plan(fence: &Enforced<'_>, from: Vec2, to: Vec2, margin_m: f64) -> Option<Vec<Vec2>> {
    plan_clear(fence, from, to, margin_m, margin_m)
}

/// As [`plan`], the corners and the legs between them keeping `clear_m`
/// (at least the margin) from the boundaries: room for the breach check,
/// which looks a stopping distance ahead, on legs that aim at a corner.
/// The legs from the start and onto the target need only keep what room
/// those points have (at least the margin, for the target).
pub fn plan_clear(
    fence: &Enforced<'_>,
    from: Vec2,
    to: Vec2,
    margin_m: f64,
    clear_m: f64,
) -> Option<Vec<Vec2>> {
    let clear_m = clear_m.max(margin_m);
    let nodes = corner_nodes(fence, clear_m);
    search(
        fence,
        from,
        to,
        margin_m,
        clear_m,
        &nodes,
        &vec![0.0; nodes.len()],
    )
    .map(|(r, _)| r)
}

/// Rounds of pushing corners out for their turns before giving up.
const TURN_ROUNDS: usize = 6;
/// Spacing of the points checked along a corner's turn (m).
const TURN_SAMPLE_M: f64 = 0.05;

/// As [`plan_clear`], with every corner of the route checked as the rover
/// will drive it (`turn(from, at, next)`: the follower's corner, a fillet
/// inside the corner or a turn at the steering limit round it): a corner
/// whose turn comes closer than `clear_m` to a boundary is pushed out
/// along its bisector by what it lacks and the route searched again, so
/// the turning radius is respected, not only the straight legs. Where the
/// turns cannot be made to fit in `TURN_ROUNDS`, the straight legs'
/// route ([`plan_clear`]'s); `None` when there is no route.
pub fn plan_driven(
    fence: &Enforced<'_>,
    from: Vec2,
    to: Vec2,
    margin_m: f64,
    clear_m: f64,
    turn: &dyn Fn(Vec2, Vec2, Vec2) -> Option<Corner>,
) -> Option<Vec<Vec2>> {
    let clear_m = clear_m.max(margin_m);
    let nodes = corner_nodes(fence, clear_m);
    let mut push = vec![0.0; nodes.len()];
    let mut straight = None;
    for _ in 0..TURN_ROUNDS {
        let Some((route, ids)) = search(fence, from, to, margin_m, clear_m, &nodes, &push) else {
            break;
        };
        let mut fits = true;
        for (k, room_m) in turn_rooms(fence, from, &route, turn)
            .into_iter()
            .enumerate()
        {
            let lack_m = clear_m - room_m;
            if lack_m > 1e-6 {
                fits = false;
                push[ids[k]] += lack_m + CLEARANCE_M;
            }
        }
        if fits {
            return Some(route);
        }
        straight.get_or_insert(route);
    }
    straight
}

/// For each corner of `route` (driven from `from`) but its end, the least
/// room to a boundary along the turn the rover drives there (infinite
/// where it drives straight through).
fn turn_rooms(
    fence: &Enforced<'_>,
    from: Vec2,
    route: &[Vec2],
    turn: &dyn Fn(Vec2, Vec2, Vec2) -> Option<Corner>,
) -> Vec<f64> {
    let mut prev = from;
    route
        .windows(2)
        .map(|w| {
            let room_m = turn(prev, w[0], w[1]).map_or(f64::INFINITY, |c| least_room_m(fence, &c));
            prev = w[0];
            room_m
        })
        .collect()
}

/// The least room to a boundary along a corner's pieces.
fn least_room_m(fence: &Enforced<'_>, c: &Corner) -> f64 {
    let mut least = f64::INFINITY;
    for seg in c.pieces.as_slice() {
        let len = seg.length();
        let n = (len / TURN_SAMPLE_M).ceil().max(1.0) as usize;
        for i in 0..=n {
            let p = seg.point_at(len * i as f64 / n as f64);
            least = least.min(room_at(fence, p));
        }
    }
    least
}

fn room_at(fence: &Enforced<'_>, p: Vec2) -> f64 {
    fence
        .zones
        .iter()
        .map(|z| z.room_m(p))
        .fold(f64::INFINITY, f64::min)
}

/// Every zone corner a route may bend at, placed beyond `clear_m`, with
/// the direction it is pushed in for a turn.
fn corner_nodes(fence: &Enforced<'_>, clear_m: f64) -> Vec<(Vec2, Vec2)> {
    fence
        .zones
        .iter()
        .flat_map(|z| corners(z, clear_m + CLEARANCE_M))
        .collect()
}

/// Dijkstra over `from`, `to` and the corners (each pushed by `push`
/// along its direction) that keep `clear_m`: the route after `from` and,
/// for each of its points before `to`, the corner it is.
fn search(
    fence: &Enforced<'_>,
    from: Vec2,
    to: Vec2,
    margin_m: f64,
    clear_m: f64,
    corners: &[(Vec2, Vec2)],
    push: &[f64],
) -> Option<(Vec<Vec2>, Vec<usize>)> {
    let room = |p: Vec2| room_at(fence, p);
    if room(to) < margin_m || !(from.0.is_finite() && from.1.is_finite()) {
        return None;
    }
    let start_margin = clear_m.min(room(from) - 1e-6);
    if start_margin < 0.0 {
        return None;
    }
    let goal_margin = clear_m.min(room(to) - 1e-6).max(margin_m - 1e-6);
    let clear = |a: Vec2, b: Vec2, m: f64| fence.leg_conflict(a, b, m).is_none();
    if clear(from, to, start_margin.min(goal_margin).min(margin_m)) {
        return Some((vec![to], Vec::new()));
    }
    let mut nodes = vec![from, to];
    let mut ids = vec![usize::MAX, usize::MAX];
    for (k, ((c, dir), d)) in corners.iter().zip(push).enumerate() {
        let c = (c.0 + d * dir.0, c.1 + d * dir.1);
        if room(c) >= clear_m {
            nodes.push(c);
            ids.push(k);
        }
    }
    if nodes.len() > MAX_NODES {
        return None;
    }
    // Dijkstra on the dense visibility graph; edges are checked lazily.
    let n = nodes.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut prev = vec![usize::MAX; n];
    let mut done = vec![false; n];
    dist[0] = 0.0;
    while let Some(u) = (0..n)
        .filter(|i| !done[*i] && dist[*i].is_finite())
        .min_by(|a, b| dist[*a].total_cmp(&dist[*b]))
    {
        if u == 1 {
            break;
        }
        done[u] = true;
        for v in 0..n {
            if done[v] || v == u {
                continue;
            }
            let m = match (u, v) {
                (0, 1) => start_margin.min(goal_margin),
                (0, _) => start_margin,
                (_, 1) => goal_margin,
                _ => clear_m,
            };
            let d = dist[u] + (nodes[u].0 - nodes[v].0).hypot(nodes[u].1 - nodes[v].1);
            if d < dist[v] && clear(nodes[u], nodes[v], m) {
                dist[v] = d;
                prev[v] = u;
            }
        }
    }
    if !dist[1].is_finite() {
        return None;
    }
    let mut route = vec![nodes[1]];
    let mut route_ids = Vec::new();
    let mut at = 1;
    while prev[at] != 0 {
        at = prev[at];
        if at == usize::MAX {
            return None;
        }
        route.push(nodes[at]);
        route_ids.push(ids[at]);
    }
    route.reverse();
    route_ids.reverse();
    Some((route, route_ids))
}

/// The length of a route from `from` (m).
pub fn length_m(from: Vec2, route: &[Vec2]) -> f64 {
    let mut last = from;
    let mut sum = 0.0;
    for p in route {
        sum += (p.0 - last.0).hypot(p.1 - last.1);
        last = *p;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::fence::{Fence, CMD_FENCE_CIRCLE_EXCLUSION, CMD_FENCE_POLYGON_EXCLUSION};
    use crate::mission::MissionItem;
    use crate::navigation::geo::{GeoPoint, LocalFrame};

    const O: GeoPoint = GeoPoint {
        lat_deg: 22.319,
        lon_deg: 87.3091,
        alt_m: 0.0,
    };

    /// Fence items from local (x East, y North) vertices.
    fn zone(cmd: u16, xy: &[(f64, f64)]) -> Vec<MissionItem> {
        xy.iter()
            .map(|(x, y)| {
                let g = O.offset(*y, *x);
                let mut it = MissionItem::waypoint(g.lat_deg, g.lon_deg);
                it.command = cmd;
                it.params[0] = xy.len() as f32;
                it
            })
            .collect()
    }

    fn fence(items: Vec<MissionItem>) -> Fence {
        Fence::from_items(items, &LocalFrame::new(O)).unwrap()
    }

    #[test]
    fn a_straight_way_is_kept_and_a_square_is_passed_by_its_corner() {
        let f = fence(zone(
            CMD_FENCE_POLYGON_EXCLUSION,
            &[(-5.0, 10.0), (5.0, 10.0), (5.0, 20.0), (-5.0, 20.0)],
        ));
        let e = Enforced::zones_only(&f);
        // Beside it: straight.
        assert_eq!(
            plan(&e, (10.0, 0.0), (10.0, 30.0), 2.0),
            Some(vec![(10.0, 30.0)])
        );
        // Through it: round one side, two corners, 2.25 m out.
        let r = plan(&e, (0.0, 0.0), (0.0, 30.0), 2.0).unwrap();
        assert_eq!(r.len(), 3, "{r:?}");
        assert!(r[0].0.abs() > 7.0 && (r[0].1 - 7.75).abs() < 0.3, "{r:?}");
        let len = length_m((0.0, 0.0), &r);
        // Two slanted legs of √(7.25² + 7.75²) and 14.5 m along the side.
        let expect = 2.0 * 7.25f64.hypot(7.75) + 14.5;
        assert!((len - expect).abs() < 0.5, "{len} vs {expect}");
        for w in std::iter::once((0.0, 0.0))
            .chain(r.iter().copied())
            .collect::<Vec<_>>()
            .windows(2)
        {
            assert!(e.leg_conflict(w[0], w[1], 2.0).is_none(), "{w:?}");
        }
        // A target inside the zone, or within the margin: no route.
        assert_eq!(plan(&e, (0.0, 0.0), (0.0, 15.0), 2.0), None);
        assert_eq!(plan(&e, (0.0, 0.0), (0.0, 8.5), 2.0), None);
    }

    #[test]
    fn the_route_around_a_u_shaped_zone_goes_round_its_arms() {
        // A U open to the south; the rover inside its mouth must go out
        // and round an arm to reach the point north of the U's base.
        let u = [
            (-15.0, 0.0),
            (-5.0, 0.0),
            (-5.0, 20.0),
            (5.0, 20.0),
            (5.0, 0.0),
            (15.0, 0.0),
            (15.0, 30.0),
            (-15.0, 30.0),
        ];
        let f = fence(zone(CMD_FENCE_POLYGON_EXCLUSION, &u));
        let e = Enforced::zones_only(&f);
        let r = plan(&e, (0.0, 10.0), (0.0, 40.0), 2.0).unwrap();
        let len = length_m((0.0, 10.0), &r);
        // Out of the mouth (to y = −2.25), round an arm's outer corners at
        // x = ±17.25, up and in: about 10 + … ; at least out, across and up.
        assert!(len > 12.25 + 17.25 + 32.25, "{len}: {r:?}");
        assert!(len < 90.0, "{len}: {r:?}");
        assert!(r.iter().any(|p| p.1 < -2.0), "never left the mouth: {r:?}");
        assert!(
            r.iter().any(|p| p.0.abs() > 17.0),
            "not round an arm: {r:?}"
        );
        let mut last = (0.0, 10.0);
        for p in &r {
            assert!(
                e.leg_conflict(last, *p, 2.0 - 1e-6).is_none(),
                "{last:?} → {p:?} of {r:?}"
            );
            last = *p;
        }
        assert_eq!(r.last(), Some(&(0.0, 40.0)));
    }

    #[test]
    fn circles_and_a_start_inside_the_margin() {
        let mut c = zone(CMD_FENCE_CIRCLE_EXCLUSION, &[(0.0, 15.0)]);
        c[0].params[0] = 5.0;
        let f = fence(c);
        let e = Enforced::zones_only(&f);
        let r = plan(&e, (0.0, 0.0), (0.0, 30.0), 2.0).unwrap();
        let len = length_m((0.0, 0.0), &r);
        // Straight would be 30 m; round a 7 m circle a little more.
        assert!(len > 30.0 && len < 36.0, "{len}: {r:?}");
        // Stopped 1 m from its edge (a breach): it may still leave.
        let r = plan(&e, (0.0, 9.0), (0.0, -10.0), 2.0).unwrap();
        assert_eq!(r, vec![(0.0, -10.0)]);
        assert_eq!(plan(&e, (0.0, 15.0), (0.0, -10.0), 2.0), None, "inside");
    }

    #[test]
    fn corners_are_pushed_out_for_the_turn_the_rover_drives() {
        // A wall 40 m wide just ahead: the route turns almost 90° at each
        // of its corners. At 3 m/s with a 3 m acceptance radius the
        // follower's fillet (radius 3.06 m, the lateral-acceleration
        // limit) cuts 1.27 m inside a 90° corner, more than the 1 m kept
        // gains at a mitred corner ((√2 − 1) × 1.5 m = 0.62 m).
        let f = fence(zone(
            CMD_FENCE_POLYGON_EXCLUSION,
            &[(-20.0, 10.0), (20.0, 10.0), (20.0, 16.0), (-20.0, 16.0)],
        ));
        let e = Enforced::zones_only(&f);
        let follower =
            crate::navigation::follower::Follower::new(crate::navigation::follower::test_config());
        let turn = |a: Vec2, at: Vec2, b: Vec2| follower.corner_at(a, at, b, 3.0, 3.0);
        let (from, to, margin, clear) = ((0.0, 8.0), (0.0, 18.0), 0.5, 1.0);
        let worst = |r: &[Vec2]| {
            turn_rooms(&e, from, r, &turn)
                .into_iter()
                .fold(f64::INFINITY, f64::min)
        };
        // Straight legs only: the turns cut into the room kept.
        let straight = plan_clear(&e, from, to, margin, clear).unwrap();
        assert!(straight.len() >= 3, "{straight:?}");
        let cut = worst(&straight);
        assert!(cut < clear - 0.3, "straight legs' turns keep {cut:.2} m");
        // Corners pushed out: every turn keeps the room.
        let driven = plan_driven(&e, from, to, margin, clear, &turn).unwrap();
        let kept = worst(&driven);
        assert!(
            kept >= clear - 1e-6,
            "driven turns keep {kept:.2} m: {driven:?}"
        );
        // And no more than the turn needs: a little longer, not a detour.
        let (l0, l1) = (length_m(from, &straight), length_m(from, &driven));
        assert!(l1 > l0 && l1 < l0 + 4.0, "{l0:.2} → {l1:.2} m");
        let mut last = from;
        for p in &driven {
            assert!(
                e.leg_conflict(last, *p, margin).is_none(),
                "{last:?} → {p:?}"
            );
            last = *p;
        }
    }
}
