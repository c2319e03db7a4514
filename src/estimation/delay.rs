//! The receiver's latency, measured online.
//!
//! A fix describes where the antenna was one latency before it arrived;
//! the driver stamps it with its arrival less the latency it assumes
//! (`GPS_DELAY_MS`, else the protocol's typical one), and real receivers
//! differ from that by tens of milliseconds. This bank of candidate delays
//! (40–300 ms, every 20 ms) compares, for each candidate, the displacement
//! GNSS reports over about a second with the displacement the odometry
//! rolled over the same second *shifted by that candidate*. At the true
//! delay the two agree but for noise; at a wrong one they differ by the
//! delay error times the change of velocity over the window, in every turn
//! and every change of speed. The candidate with the smallest accumulated
//! normalised misfit (plus a prior that pulls it towards the assumed delay
//! while the evidence is weak) is the estimate, refined between candidates
//! by a parabola.
//!
//! Why displacements and not the filter's own innovations: the filter
//! follows precise fixes closely whatever delay it fuses them at, so its
//! innovations are small at every candidate; and why not a bank of whole
//! filters: a filter per candidate costs a prediction per candidate every
//! tick, where this costs a few interpolations per fix. Differences over a
//! second also cancel the receiver's slowly wandering bias, which a
//! position comparison would take for a delay on straight legs.
//!
//! Fixed-size, no allocation; plain arithmetic on what the filter gives it.

/// Candidate delays (s): 40 ms to 300 ms every 20 ms.
pub const CANDIDATES: usize = 14;
const FIRST_S: f64 = 0.04;
const STEP_S: f64 = 0.02;

/// Fixes kept to find the one about a window earlier.
const FIX_RING: usize = 48;
/// The displacement window (s) and how far from it the earlier fix may be.
const WINDOW_S: f64 = 1.0;
const WINDOW_MIN_S: f64 = 0.6;
const WINDOW_MAX_S: f64 = 1.6;
/// Memory of the accumulated misfits (s of fixes): the latency of a
/// receiver does not change, so long.
const MEMORY_S: f64 = 3600.0;
/// The prior on the delay: 1σ around the assumed one (s).
const PRIOR_SD_S: f64 = 0.05;
// Windows overlap: one ends at every fix and spans about a second, so at
// 10 Hz ten of them share each stretch of odometry (and its slip). Each
// window's misfit is counted by the share of it that is new (the time since
// the previous fix over its length), so a second of driving is counted
// once, whatever the receiver's rate, and the information on the delay is
// not overstated (it was, tenfold, with a fixed half weight; the estimate
// then had to wait for 300 windows before it was used).
/// Odometry displacement error over a window, relative (slip the filter's
/// scale has not caught up with).
const ODO_REL_SD: f64 = 0.03;
/// A window whose best misfit is this many σ² off holds a glitch or a
/// reset, not information about the delay.
const OUTLIER: f64 = 50.0;
/// An estimate this precise (1σ, s) is fused at half weight against the
/// assumed delay; a more precise one at nearly full.
const TRUST_SD_S: f64 = 0.03;
/// Windows (one per fix while moving) before the estimate is used.
const MIN_WINDOWS: f64 = 10.0;
/// Windows over less than this tell nothing (m).
const MIN_MOVE_M: f64 = 0.2;

/// The `i`-th candidate delay (s).
pub fn candidate_s(i: usize) -> f64 {
    FIRST_S + STEP_S * i as f64
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct FixRec {
    stamp_s: f64,
    n: f64,
    e: f64,
    var: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DelayBank {
    /// The delay the driver's stamps assume (s).
    assumed_s: f64,
    cost: [f64; CANDIDATES],
    fixes: [FixRec; FIX_RING],
    head: usize,
    len: usize,
    last_stamp_s: Option<f64>,
    /// Windows counted (with the forgetting).
    windows: f64,
    measured_s: f64,
    sd_s: f64,
    fused_s: f64,
}

impl DelayBank {
    pub fn new(assumed_s: f64) -> Self {
        let assumed_s = if assumed_s.is_finite() {
            assumed_s.clamp(0.0, 1.0)
        } else {
            0.12
        };
        DelayBank {
            assumed_s,
            cost: [0.0; CANDIDATES],
            fixes: [FixRec::default(); FIX_RING],
            head: 0,
            len: 0,
            last_stamp_s: None,
            windows: 0.0,
            measured_s: assumed_s,
            sd_s: f64::INFINITY,
            fused_s: assumed_s,
        }
    }

    /// The delay the stamps assume (s).
    pub fn assumed_s(&self) -> f64 {
        self.assumed_s
    }

    /// Change the assumed delay (the driver found another protocol, or
    /// `GPS_DELAY_MS` changed): the evidence is kept, the prior moves.
    pub fn set_assumed_s(&mut self, assumed_s: f64) {
        if assumed_s.is_finite() && (assumed_s - self.assumed_s).abs() > 1e-9 {
            // Stamps already in the ring were made with the old assumption.
            self.len = 0;
            self.last_stamp_s = None;
            self.assumed_s = assumed_s.clamp(0.0, 1.0);
            self.refresh();
        }
    }

    /// The delay from the measurement epoch to the fix's arrival (s) the
    /// fixes are fused at: the estimate, weighed against the assumed delay
    /// by its precision (a noisy receiver that cannot tell keeps the
    /// assumed one; an RTK one moves to its estimate within a minute).
    pub fn fused_s(&self) -> f64 {
        self.fused_s
    }

    /// The best candidate (refined) alone and its 1σ from the curvature of
    /// the misfits (s; infinite before any evidence).
    pub fn measured_s(&self) -> (f64, f64) {
        (self.measured_s, self.sd_s)
    }

    /// How much later than its stamp a fix's epoch really is (s, negative:
    /// earlier): the stamp less this is the epoch to fuse it at.
    pub fn stamp_correction_s(&self) -> f64 {
        self.fused_s - self.assumed_s
    }

    /// Windows of evidence accumulated (after forgetting).
    pub fn windows(&self) -> f64 {
        self.windows
    }

    /// Forget the fixes held (after an outage or a reset), keep the evidence.
    pub fn break_chain(&mut self) {
        self.len = 0;
        self.last_stamp_s = None;
    }

    /// A fix the filter accepted: stamp (s), position N/E (m), its variance
    /// per axis (m²). `odo_at(t)` gives the odometry's dead-reckoned N/E at
    /// filter time `t`, if the filter still holds that time.
    pub fn on_fix(
        &mut self,
        stamp_s: f64,
        n: f64,
        e: f64,
        var: f64,
        odo_at: impl Fn(f64) -> Option<(f64, f64)>,
    ) {
        if !(stamp_s.is_finite() && n.is_finite() && e.is_finite() && var > 0.0) {
            return;
        }
        if self.last_stamp_s.is_some_and(|t| stamp_s <= t) {
            return;
        }
        let (forget, gap_s) = match self.last_stamp_s {
            Some(t) => ((-(stamp_s - t) / MEMORY_S).exp(), stamp_s - t),
            None => (1.0, 0.0),
        };
        self.last_stamp_s = Some(stamp_s);
        let now = FixRec { stamp_s, n, e, var };
        if let Some(r) = self.reference(stamp_s) {
            self.window(&now, &r, forget, gap_s, &odo_at);
        }
        let idx = (self.head + self.len) % FIX_RING;
        self.fixes[idx] = now;
        if self.len < FIX_RING {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % FIX_RING;
        }
    }

    /// The held fix closest to one window before `stamp_s`.
    fn reference(&self, stamp_s: f64) -> Option<FixRec> {
        let mut best: Option<(f64, FixRec)> = None;
        for i in 0..self.len {
            let f = self.fixes[(self.head + i) % FIX_RING];
            let age = stamp_s - f.stamp_s;
            if (WINDOW_MIN_S..=WINDOW_MAX_S).contains(&age) {
                let d = (age - WINDOW_S).abs();
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, f));
                }
            }
        }
        best.map(|(_, f)| f)
    }

    fn window(
        &mut self,
        now: &FixRec,
        r: &FixRec,
        forget: f64,
        gap_s: f64,
        odo_at: &impl Fn(f64) -> Option<(f64, f64)>,
    ) {
        let dz = (now.n - r.n, now.e - r.e);
        let mut misfit = [0.0; CANDIDATES];
        for (i, m) in misfit.iter_mut().enumerate() {
            let shift = candidate_s(i) - self.assumed_s;
            let (Some(a), Some(b)) = (odo_at(now.stamp_s - shift), odo_at(r.stamp_s - shift))
            else {
                return;
            };
            let d_o = (a.0 - b.0, a.1 - b.1);
            let len = d_o.0.hypot(d_o.1);
            if len < MIN_MOVE_M {
                return;
            }
            let var = now.var + r.var + (ODO_REL_SD * len).powi(2) + 1e-8;
            // Both components: along the displacement a delay shows at
            // every change of speed, across it in every turn (where the
            // sideways slip of turns mimics a few milliseconds of it, see
            // docs/estimation.md).
            let (en, ee) = (dz.0 - d_o.0, dz.1 - d_o.1);
            *m = (en * en + ee * ee) / var;
        }
        if misfit.iter().cloned().fold(f64::INFINITY, f64::min) > OUTLIER {
            return;
        }
        // The share of the window that no earlier window held (see above).
        let span_s = now.stamp_s - r.stamp_s;
        let new_share = if span_s > 0.0 {
            (gap_s / span_s).clamp(0.0, 1.0)
        } else {
            0.0
        };
        for (c, m) in self.cost.iter_mut().zip(misfit) {
            // Half the χ² term: a negative log likelihood.
            *c = forget * *c + 0.5 * new_share * m;
        }
        self.windows = forget * self.windows + 1.0;
        self.refresh();
    }

    /// The evidence plus the prior, per candidate.
    fn total(&self, i: usize) -> f64 {
        let z = (candidate_s(i) - self.assumed_s) / PRIOR_SD_S;
        self.cost[i] + 0.5 * z * z
    }

    fn refresh(&mut self) {
        let mut best = 0;
        for i in 1..CANDIDATES {
            if self.total(i) < self.total(best) {
                best = i;
            }
        }
        let mut d = candidate_s(best);
        // The misfits are (half) χ² terms, so the cost is a negative log
        // likelihood: its curvature is the information on the delay.
        let (lo, hi) = (best.max(1) - 1, (best + 1).min(CANDIDATES - 1));
        let mid = (lo + hi) / 2;
        let (a, b, c) = (self.cost[lo], self.cost[mid], self.cost[hi]);
        let info = (a - 2.0 * b + c) / (STEP_S * STEP_S);
        self.sd_s = if info > 0.0 {
            1.0 / info.sqrt()
        } else {
            f64::INFINITY
        };
        if best > 0 && best + 1 < CANDIDATES {
            let (a, b, c) = (self.total(best - 1), self.total(best), self.total(best + 1));
            let den = a - 2.0 * b + c;
            if den > 1e-12 {
                d += (0.5 * (a - c) / den).clamp(-0.5, 0.5) * STEP_S;
            }
        }
        self.measured_s = d;
        // With the overlap counted, the curvature is honest, and the
        // estimate is weighed in by its precision after a few windows
        // (`MIN_WINDOWS`: a single window cannot tell a delay from a
        // stumble).
        let w = if self.windows >= MIN_WINDOWS {
            1.0 / (1.0 + (self.sd_s / TRUST_SD_S).powi(2))
        } else {
            0.0
        };
        self.fused_s = self.assumed_s + w * (d - self.assumed_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rover on a circle of radius 10 m at 2 m/s; fixes every 0.1 s,
    /// `lag` late, stamped with an assumed 0.12 s.
    fn circle(lag: f64, secs: f64) -> DelayBank {
        circle_every(lag, secs, 0.1)
    }

    /// As [`circle`], a fix every `period_s`.
    fn circle_every(lag: f64, secs: f64, period_s: f64) -> DelayBank {
        let mut b = DelayBank::new(0.12);
        let pos = |t: f64| {
            let a = 0.2 * t;
            (10.0 * a.sin(), 10.0 * (1.0 - a.cos()))
        };
        let mut k = 0;
        while (k as f64) * period_s < secs {
            let epoch = k as f64 * period_s;
            let stamp = epoch + lag - 0.12;
            let p = pos(epoch);
            b.on_fix(stamp, p.0, p.1, 0.02f64.powi(2), |t| Some(pos(t)));
            k += 1;
        }
        b
    }

    #[test]
    fn finds_the_delay_of_a_turning_rover() {
        for lag in [0.05, 0.08, 0.12, 0.16, 0.25] {
            let b = circle(lag, 600.0);
            assert!((b.fused_s() - lag).abs() < 0.01, "{lag}: {}", b.fused_s());
        }
    }

    /// Overlapping windows are counted once: the same drive tells as much
    /// about the delay at 10 Hz as at 5 Hz (a fixed weight per window
    /// would claim √2 more precision at 10 Hz), and so the measurement is
    /// used after seconds, not after hundreds of windows.
    #[test]
    fn the_rate_of_fixes_does_not_inflate_the_evidence() {
        let (fast, slow) = (circle_every(0.2, 60.0, 0.1), circle_every(0.2, 60.0, 0.2));
        let ratio = fast.measured_s().1 / slow.measured_s().1;
        assert!(
            (0.85..1.18).contains(&ratio),
            "1σ at 10 Hz / 5 Hz = {ratio:.3}"
        );
        // After 20 s of a gentle turn (0.2 rad/s) the measurement, 1σ about
        // 35 ms, is weighed in by its precision: a third of the way from
        // the assumed 120 ms to the true 200 ms, none of it before.
        let b = circle(0.2, 20.0);
        let moved = (b.fused_s() - 0.12) / 0.08;
        assert!((0.2..0.7).contains(&moved), "after 20 s: {}", b.fused_s());
        assert!((circle(0.2, 600.0).fused_s() - 0.2).abs() < 0.01);
    }

    #[test]
    fn without_evidence_it_keeps_the_assumed_delay() {
        let mut b = DelayBank::new(0.12);
        // Straight at constant speed: no delay shows.
        for k in 0..600 {
            let t = k as f64 * 0.1;
            b.on_fix(t + 0.1, 2.0 * t, 0.0, 4e-4, |s| {
                Some((2.0 * (s - 0.1), 0.0))
            });
        }
        assert!((b.fused_s() - 0.12).abs() < 1e-9, "{}", b.fused_s());
    }
}
