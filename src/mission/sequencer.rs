//! Runs a mission: which item is current, DO_JUMP repeat counters,
//! conditions and hold times. It knows nothing about the vehicle: the
//! vehicle asks for the current navigation target, reports arrival, and
//! carries out the events the sequencer returns.
//!
//! Semantics: the DO and CONDITION items that follow a navigation item run
//! while that navigation item is in progress (items before the first
//! navigation item run at start). A CONDITION_DELAY / CONDITION_DISTANCE
//! holds back the items after it until it is met; items still held back
//! when the navigation item completes are dropped, as in ArduPilot.
//! DO_JUMP is taken when looking for the next navigation item, as many
//! times as its repeat count says (−1: for ever).

use super::item::{Command, MissionItem};

/// Where the vehicle should be going.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavTarget {
    /// Drive to a point (degrees). `stop` means come to rest there
    /// (hold time, loiter, or the end of the mission).
    Goto {
        seq: usize,
        lat_deg: f64,
        lon_deg: f64,
        radius_m: Option<f64>,
        stop: bool,
    },
    /// Drive home.
    Home { seq: usize },
    /// Stay where you are.
    Hold { seq: usize },
}

impl NavTarget {
    pub fn seq(&self) -> usize {
        match self {
            NavTarget::Goto { seq, .. } | NavTarget::Home { seq } | NavTarget::Hold { seq } => *seq,
        }
    }
}

/// What the vehicle must do or report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SequencerEvent {
    /// The current item changed (MISSION_CURRENT).
    Current(usize),
    /// A navigation item was reached (MISSION_ITEM_REACHED, "Reached waypoint #n").
    Reached(usize),
    ChangeSpeed(f64),
    SetHome {
        use_current: bool,
        lat_deg: f64,
        lon_deg: f64,
        alt_m: f64,
    },
    /// The mission ran out of items ("Mission complete").
    Complete,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    Approach,
    Holding { until_s: Option<f64> },
    Complete,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Condition {
    Until(f64),
    Within(f64),
}

#[derive(Debug, Clone)]
pub struct Sequencer {
    current: usize,
    phase: Phase,
    /// Next DO/CONDITION item to run, and the end of the run (exclusive).
    do_cursor: usize,
    do_end: usize,
    condition: Option<Condition>,
    jumps_left: Vec<i32>,
    nav_start_s: f64,
    /// Resolved position of a waypoint given as 0,0 ("here").
    here: Option<(f64, f64)>,
}

impl Default for Sequencer {
    fn default() -> Self {
        Self::new()
    }
}

impl Sequencer {
    pub fn new() -> Self {
        Sequencer {
            current: 0,
            phase: Phase::Idle,
            do_cursor: 0,
            do_end: 0,
            condition: None,
            jumps_left: Vec::new(),
            nav_start_s: 0.0,
            here: None,
        }
    }

    pub fn current(&self) -> usize {
        self.current
    }

    pub fn is_complete(&self) -> bool {
        self.phase == Phase::Complete
    }

    pub fn is_running(&self) -> bool {
        matches!(self.phase, Phase::Approach | Phase::Holding { .. })
    }

    /// Point at `seq` without running (MISSION_SET_CURRENT while not in AUTO).
    pub fn set_current_idle(&mut self, seq: usize) {
        self.current = seq;
        self.phase = Phase::Idle;
    }

    fn reset_jumps(&mut self, items: &[MissionItem]) {
        self.jumps_left = items
            .iter()
            .map(|it| {
                if it.kind() == Some(Command::DoJump) {
                    it.params[1] as i32
                } else {
                    0
                }
            })
            .collect();
    }

    /// Start (or restart) at `from` (≥ 1), running DO items before the first
    /// navigation item. `here` is the vehicle's position (degrees).
    pub fn start(
        &mut self,
        items: &[MissionItem],
        from: usize,
        now_s: f64,
        here: (f64, f64),
    ) -> Vec<SequencerEvent> {
        let mut ev = Vec::new();
        if items.len() != self.jumps_left.len()
            || self.phase == Phase::Complete
            || self.phase == Phase::Idle
        {
            self.reset_jumps(items);
        }
        let from = from.max(1);
        // DO items before the first navigation item run now.
        let first_nav = (from..items.len()).find(|i| {
            items[*i]
                .kind()
                .is_some_and(|c| c.is_nav() || c == Command::DoJump)
        });
        self.do_cursor = from;
        self.do_end = first_nav.unwrap_or(items.len());
        self.condition = None;
        self.nav_start_s = now_s;
        self.run_do_items(items, now_s, f64::INFINITY, &mut ev);
        self.enter_nav_from(items, from, now_s, here, &mut ev);
        ev
    }

    /// Find the next navigation item at or after `i` (taking DO_JUMPs) and start it.
    fn enter_nav_from(
        &mut self,
        items: &[MissionItem],
        i: usize,
        now_s: f64,
        here: (f64, f64),
        ev: &mut Vec<SequencerEvent>,
    ) {
        match self.find_nav(items, i, true) {
            Some(n) => {
                self.current = n;
                self.phase = Phase::Approach;
                self.nav_start_s = now_s;
                self.here = None;
                let it = &items[n];
                if it.kind().is_some_and(|c| c.has_position()) && it.x == 0 && it.y == 0 {
                    self.here = Some(here);
                }
                if it.kind() == Some(Command::NavDelay) {
                    self.phase = Phase::Holding {
                        until_s: Some(now_s + it.params[0].max(0.0) as f64),
                    };
                }
                ev.push(SequencerEvent::Current(n));
                self.do_cursor = n + 1;
                self.do_end = (n + 1..items.len())
                    .find(|k| {
                        items[*k]
                            .kind()
                            .is_some_and(|c| c.is_nav() || c == Command::DoJump)
                    })
                    .unwrap_or(items.len());
                self.condition = None;
                // Conditions count from the start of the navigation item.
                self.run_do_items(items, now_s, f64::INFINITY, ev);
            }
            None => {
                self.phase = Phase::Complete;
                ev.push(SequencerEvent::Complete);
            }
        }
    }

    /// Index of the next navigation item from `i`. With `take`, DO_JUMP
    /// counters are consumed; without, it only looks.
    fn find_nav(&mut self, items: &[MissionItem], i: usize, take: bool) -> Option<usize> {
        if take {
            walk_to_nav(items, i, &mut self.jumps_left)
        } else {
            self.peek_nav(items, i)
        }
    }

    /// `find_nav` without consuming anything. The counters the walk would
    /// change are kept in a small overlay on the stack, so that looking
    /// ahead (every tick) neither allocates nor copies the mission's
    /// counters; only a walk through more distinct DO_JUMPs than the
    /// overlay holds falls back to a copy.
    fn peek_nav(&self, items: &[MissionItem], i: usize) -> Option<usize> {
        let mut overlay = Overlay {
            base: &self.jumps_left,
            changed: [(0, 0); OVERLAY_LEN],
            len: 0,
            overflow: false,
        };
        let found = walk_to_nav(items, i, &mut overlay);
        if !overlay.overflow {
            return found;
        }
        let mut copy = self.jumps_left.clone();
        walk_to_nav(items, i, &mut copy)
    }

    /// The navigation item that would follow the current one (for planning
    /// a smooth corner), without consuming jump counters.
    pub fn peek_next(&self, items: &[MissionItem]) -> Option<usize> {
        self.peek_nav(items, self.current + 1)
    }

    /// Where to go now.
    pub fn target(&self, items: &[MissionItem]) -> Option<NavTarget> {
        let it = items.get(self.current)?;
        let seq = self.current;
        match self.phase {
            Phase::Idle | Phase::Complete => None,
            Phase::Holding { .. } => Some(NavTarget::Hold { seq }),
            Phase::Approach => {
                let (lat, lon) = self.here.unwrap_or((it.lat_deg(), it.lon_deg()));
                match it.kind()? {
                    Command::Waypoint => {
                        let next_is_waypoint = self
                            .peek_next(items)
                            .is_some_and(|n| items[n].kind() == Some(Command::Waypoint));
                        let radius = if it.params[1] > 0.0 {
                            Some(it.params[1] as f64)
                        } else {
                            None
                        };
                        Some(NavTarget::Goto {
                            seq,
                            lat_deg: lat,
                            lon_deg: lon,
                            radius_m: radius,
                            stop: it.params[0] > 0.0 || !next_is_waypoint,
                        })
                    }
                    Command::LoiterTime | Command::LoiterUnlimited => Some(NavTarget::Goto {
                        seq,
                        lat_deg: lat,
                        lon_deg: lon,
                        radius_m: None,
                        stop: true,
                    }),
                    Command::ReturnToLaunch => Some(NavTarget::Home { seq }),
                    _ => Some(NavTarget::Hold { seq }),
                }
            }
        }
    }

    /// The vehicle arrived at the current target.
    pub fn arrived(
        &mut self,
        items: &[MissionItem],
        now_s: f64,
        here: (f64, f64),
    ) -> Vec<SequencerEvent> {
        let mut ev = Vec::new();
        if self.phase != Phase::Approach {
            return ev;
        }
        let Some(it) = items.get(self.current) else {
            return ev;
        };
        ev.push(SequencerEvent::Reached(self.current));
        let hold = match it.kind() {
            Some(Command::Waypoint) | Some(Command::LoiterTime) => it.params[0].max(0.0) as f64,
            Some(Command::LoiterUnlimited) => f64::INFINITY,
            _ => 0.0,
        };
        if hold > 0.0 {
            self.phase = Phase::Holding {
                until_s: if hold.is_finite() {
                    Some(now_s + hold)
                } else {
                    None
                },
            };
        } else {
            self.finish_drops_and_advance(items, now_s, here, &mut ev);
        }
        ev
    }

    fn finish_drops_and_advance(
        &mut self,
        items: &[MissionItem],
        now_s: f64,
        here: (f64, f64),
        ev: &mut Vec<SequencerEvent>,
    ) {
        let next = self.current + 1;
        self.enter_nav_from(items, next, now_s, here, ev);
    }

    /// Timers and conditions; `dist_to_next_m` is the distance to the
    /// current waypoint (for CONDITION_DISTANCE).
    pub fn update(
        &mut self,
        items: &[MissionItem],
        now_s: f64,
        dist_to_target_m: f64,
        here: (f64, f64),
    ) -> Vec<SequencerEvent> {
        let mut ev = Vec::new();
        if !self.is_running() {
            return ev;
        }
        self.run_do_items(items, now_s, dist_to_target_m, &mut ev);
        if let Phase::Holding { until_s: Some(t) } = self.phase {
            if now_s >= t {
                if items.get(self.current).and_then(|i| i.kind()) == Some(Command::NavDelay) {
                    ev.push(SequencerEvent::Reached(self.current));
                }
                self.finish_drops_and_advance(items, now_s, here, &mut ev);
            }
        }
        ev
    }

    fn run_do_items(
        &mut self,
        items: &[MissionItem],
        now_s: f64,
        dist_m: f64,
        ev: &mut Vec<SequencerEvent>,
    ) {
        while self.do_cursor < self.do_end && self.do_cursor < items.len() {
            if let Some(c) = self.condition {
                let met = match c {
                    Condition::Until(t) => now_s >= t,
                    Condition::Within(d) => dist_m <= d,
                };
                if !met {
                    return;
                }
                self.condition = None;
            }
            let it = items[self.do_cursor];
            self.do_cursor += 1;
            match it.kind() {
                Some(Command::DoChangeSpeed) => {
                    if it.params[1] > 0.0 {
                        ev.push(SequencerEvent::ChangeSpeed(it.params[1] as f64));
                    }
                }
                Some(Command::DoSetHome) => ev.push(SequencerEvent::SetHome {
                    use_current: it.params[0] == 1.0,
                    lat_deg: it.lat_deg(),
                    lon_deg: it.lon_deg(),
                    alt_m: it.z as f64,
                }),
                Some(Command::ConditionDelay) => {
                    self.condition = Some(Condition::Until(now_s + it.params[0].max(0.0) as f64))
                }
                Some(Command::ConditionDistance) => {
                    self.condition = Some(Condition::Within(it.params[0].max(0.0) as f64))
                }
                _ => {}
            }
        }
    }
}

/// DO_JUMP repeat counters as the walk to the next navigation item sees them.
trait JumpCounters {
    fn get(&self, i: usize) -> Option<i32>;
    fn set(&mut self, i: usize, v: i32);
}

impl JumpCounters for Vec<i32> {
    fn get(&self, i: usize) -> Option<i32> {
        self.as_slice().get(i).copied()
    }
    fn set(&mut self, i: usize, v: i32) {
        self[i] = v;
    }
}

/// How many distinct DO_JUMP counters a look-ahead may change before it
/// needs a full copy (a walk passes several only in degenerate missions).
const OVERLAY_LEN: usize = 8;

/// Counters changed by a look-ahead, over the real ones (left untouched).
struct Overlay<'a> {
    base: &'a [i32],
    changed: [(usize, i32); OVERLAY_LEN],
    len: usize,
    overflow: bool,
}

impl JumpCounters for Overlay<'_> {
    fn get(&self, i: usize) -> Option<i32> {
        match self.changed[..self.len].iter().find(|(k, _)| *k == i) {
            Some((_, v)) => Some(*v),
            None => self.base.get(i).copied(),
        }
    }
    fn set(&mut self, i: usize, v: i32) {
        if let Some(slot) = self.changed[..self.len].iter_mut().find(|(k, _)| *k == i) {
            slot.1 = v;
        } else if self.len < OVERLAY_LEN {
            self.changed[self.len] = (i, v);
            self.len += 1;
        } else {
            self.overflow = true;
        }
    }
}

/// Walk from `i` to the next navigation item, following DO_JUMPs whose
/// counters allow it (and counting them down in `jumps`).
fn walk_to_nav(
    items: &[MissionItem],
    mut i: usize,
    jumps: &mut impl JumpCounters,
) -> Option<usize> {
    let mut steps = 0;
    while i < items.len() && steps <= 4 * items.len() + 4 {
        steps += 1;
        match items[i].kind() {
            Some(c) if c.is_nav() => return Some(i),
            Some(Command::DoJump) => {
                let left = jumps.get(i).unwrap_or(0);
                if left != 0 {
                    if left > 0 {
                        jumps.set(i, left - 1);
                    }
                    i = (items[i].params[0].max(1.0) as usize).min(items.len());
                } else {
                    i += 1;
                }
            }
            _ => i += 1,
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::item::FRAME_MISSION;

    fn cmd(command: u16, p1: f32, p2: f32) -> MissionItem {
        MissionItem {
            command,
            frame: FRAME_MISSION,
            params: [p1, p2, 0.0, 0.0],
            x: 0,
            y: 0,
            z: 0.0,
            autocontinue: true,
        }
    }

    fn wp(lat: f64) -> MissionItem {
        MissionItem::waypoint(lat, 10.0)
    }

    #[test]
    fn runs_waypoints_in_order_then_completes() {
        let items = vec![wp(0.0), wp(1.0), cmd(178, 0.0, 1.5), wp(2.0)];
        let mut s = Sequencer::new();
        let ev = s.start(&items, 1, 0.0, (0.0, 0.0));
        // The DO item after waypoint 1 runs as the drive to it starts.
        assert_eq!(
            ev,
            vec![SequencerEvent::Current(1), SequencerEvent::ChangeSpeed(1.5)]
        );
        assert!(matches!(
            s.target(&items),
            Some(NavTarget::Goto {
                seq: 1,
                stop: false,
                ..
            })
        ));
        assert_eq!(
            s.arrived(&items, 1.0, (0.0, 0.0)),
            vec![SequencerEvent::Reached(1), SequencerEvent::Current(3)]
        );
        // The last waypoint is a stop.
        assert!(matches!(
            s.target(&items),
            Some(NavTarget::Goto {
                seq: 3,
                stop: true,
                ..
            })
        ));
        assert_eq!(
            s.arrived(&items, 2.0, (0.0, 0.0)),
            vec![SequencerEvent::Reached(3), SequencerEvent::Complete]
        );
        assert!(s.is_complete());
    }

    #[test]
    fn do_jump_repeats() {
        // 1 wp, 2 wp, 3 jump to 1 twice, 4 wp
        let items = vec![wp(0.0), wp(1.0), wp(2.0), cmd(177, 1.0, 2.0), wp(4.0)];
        let mut s = Sequencer::new();
        s.start(&items, 1, 0.0, (0.0, 0.0));
        let mut order = vec![s.current()];
        for k in 0..10 {
            let ev = s.arrived(&items, k as f64, (0.0, 0.0));
            if ev.contains(&SequencerEvent::Complete) {
                break;
            }
            order.push(s.current());
        }
        assert_eq!(order, vec![1, 2, 1, 2, 1, 2, 4]);
    }

    #[test]
    fn hold_time_and_condition_delay() {
        let mut w = wp(1.0);
        w.params[0] = 5.0;
        let items = vec![wp(0.0), w, cmd(112, 3.0, 0.0), cmd(178, 0.0, 2.5), wp(2.0)];
        let mut s = Sequencer::new();
        assert_eq!(
            s.start(&items, 1, 0.0, (0.0, 0.0)),
            vec![SequencerEvent::Current(1)]
        );
        assert!(
            s.update(&items, 1.0, 50.0, (0.0, 0.0)).is_empty(),
            "condition delay holds the speed change"
        );
        assert_eq!(
            s.update(&items, 3.5, 50.0, (0.0, 0.0)),
            vec![SequencerEvent::ChangeSpeed(2.5)]
        );
        s.arrived(&items, 4.0, (0.0, 0.0));
        assert!(matches!(s.target(&items), Some(NavTarget::Hold { seq: 1 })));
        assert!(s.update(&items, 8.0, 0.0, (0.0, 0.0)).is_empty());
        assert_eq!(
            s.update(&items, 9.1, 0.0, (0.0, 0.0)),
            vec![SequencerEvent::Current(4)]
        );
    }

    #[test]
    fn zero_position_means_here_and_forever_jump_is_bounded() {
        let mut here = wp(0.0);
        here.x = 0;
        here.y = 0;
        let items = vec![wp(0.0), here];
        let mut s = Sequencer::new();
        s.start(&items, 1, 0.0, (12.5, 45.0));
        match s.target(&items) {
            Some(NavTarget::Goto {
                lat_deg, lon_deg, ..
            }) => assert_eq!((lat_deg, lon_deg), (12.5, 45.0)),
            other => panic!("{other:?}"),
        }
        // A DO_JUMP loop with no navigation item cannot spin for ever.
        let items = vec![wp(0.0), cmd(177, 1.0, -1.0)];
        let mut s = Sequencer::new();
        assert!(s
            .start(&items, 1, 0.0, (0.0, 0.0))
            .contains(&SequencerEvent::Complete));
    }

    #[test]
    fn look_ahead_through_many_jumps_matches_a_copy_and_changes_nothing() {
        // Ten DO_JUMPs in a row (more than the look-ahead overlay holds), each
        // to the next item, then a waypoint.
        let mut items = vec![wp(0.0), wp(1.0)];
        for k in 0..10 {
            items.push(cmd(177, (k + 3) as f32, 1.0));
        }
        items.push(wp(2.0));
        let mut s = Sequencer::new();
        s.start(&items, 1, 0.0, (0.0, 0.0));
        let before = s.jumps_left.clone();
        assert_eq!(s.peek_next(&items), Some(12));
        assert_eq!(s.jumps_left, before);
        let mut copy = before.clone();
        assert_eq!(walk_to_nav(&items, 2, &mut copy), Some(12));
        assert!(copy.iter().skip(2).take(10).all(|&c| c == 0));
    }
}
