//! Status texts of the MAVLink layer's own (mission upload refused or
//! timed out, parameter set refused, signing enabled, rebooting, …). The
//! vehicle queues typed [`Announcement`]s; these texts are queued here,
//! each placed after the announcements queued before it, and both go out
//! in one stream, in the order they were queued.

use crate::vehicle::{Announcement, Autopilot, Severity};
use std::collections::VecDeque;

/// Texts held until the next tick (the oldest dropped beyond this).
const MAX_TEXTS: usize = 64;

#[derive(Debug)]
struct EdgeText {
    /// The vehicle's announcement count when it was queued: it goes out
    /// after every announcement numbered below.
    after: u64,
    severity: Severity,
    text: String,
}

/// The MAVLink layer's own texts, waiting for the tick.
#[derive(Debug, Default)]
pub struct EdgeTexts {
    queue: VecDeque<EdgeText>,
}

impl EdgeTexts {
    /// Queue a text, after what the vehicle has announced so far.
    pub fn say(&mut self, ap: &Autopilot, severity: Severity, text: impl Into<String>) {
        if self.queue.len() >= MAX_TEXTS {
            self.queue.pop_front();
        }
        self.queue.push_back(EdgeText {
            after: ap.announced(),
            severity,
            text: text.into(),
        });
    }

    /// The vehicle's announcements and these texts, as STATUSTEXT carries
    /// them, in the order they were queued.
    pub fn drain(&mut self, ap: &mut Autopilot) -> Vec<(Severity, String)> {
        let total = ap.announced();
        let announced: Vec<Announcement> = ap.drain_announcements().collect();
        let first = total.saturating_sub(announced.len() as u64);
        let mut out = Vec::with_capacity(announced.len() + self.queue.len());
        for (a, number) in announced.into_iter().zip(first..) {
            while self.queue.front().is_some_and(|t| t.after <= number) {
                if let Some(t) = self.queue.pop_front() {
                    out.push((t.severity, t.text));
                }
            }
            out.push((a.severity(), a.to_string()));
        }
        out.extend(self.queue.drain(..).map(|t| (t.severity, t.text)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::navigation::geo::GeoPoint;
    use crate::params::ParamStore;

    fn ap() -> Autopilot {
        Autopilot::new(ParamStore::new(), GeoPoint::new(22.319, 87.3091, 40.0), 0.0)
    }

    #[test]
    fn texts_and_announcements_keep_the_order_they_were_queued_in() {
        let mut ap = ap();
        let mut tx = EdgeTexts::default();
        tx.say(&ap, Severity::Notice, "first");
        ap.announce(Announcement::HomeSet);
        tx.say(&ap, Severity::Warning, "third");
        tx.say(&ap, Severity::Warning, "fourth");
        ap.announce(Announcement::Armed);
        ap.announce(Announcement::MissionComplete);
        tx.say(&ap, Severity::Info, "last");
        let texts: Vec<String> = tx.drain(&mut ap).into_iter().map(|(_, t)| t).collect();
        assert_eq!(
            texts,
            [
                "first",
                "Home position set",
                "third",
                "fourth",
                "Arming motors",
                "Mission complete",
                "last"
            ]
        );
        assert!(tx.drain(&mut ap).is_empty());
    }

    #[test]
    fn texts_queued_before_dropped_announcements_come_first() {
        let mut ap = ap();
        let mut tx = EdgeTexts::default();
        tx.say(&ap, Severity::Notice, "early");
        for _ in 0..crate::vehicle::autopilot::MAX_ANNOUNCEMENTS + 3 {
            ap.announce(Announcement::HomeSet);
        }
        tx.say(&ap, Severity::Notice, "late");
        let out = tx.drain(&mut ap);
        assert_eq!(out.len(), crate::vehicle::autopilot::MAX_ANNOUNCEMENTS + 2);
        assert_eq!(out[0], (Severity::Notice, "early".to_string()));
        assert_eq!(out[1], (Severity::Info, "Home position set".to_string()));
        assert_eq!(out.last(), Some(&(Severity::Notice, "late".to_string())));
    }
}
