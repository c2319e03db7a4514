//! Heap allocations per control step, counted by a global allocator, over
//! one simulated hour of the endurance mission in AUTO (after a minute of
//! warm-up). Steps where something happens (a waypoint reached: a status
//! text and a navigation event are queued, the next leg is planned) are
//! counted apart from the steady ones, whose target is zero.
//!
//!     cargo bench --bench alloc_per_step

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Relaxed);
        BYTES.fetch_add(l.size() as u64, Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Relaxed);
        BYTES.fetch_add(l.size() as u64, Relaxed);
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Relaxed);
        BYTES.fetch_add(new as u64, Relaxed);
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() {
    // `cargo test --benches` runs bench binaries with --bench absent: stay quick.
    let quick = !std::env::args().any(|a| a == "--bench");
    let hour_ticks = if quick { 2_000 } else { 72_000 };
    let mut ls = common::Lockstep::new(60.0);
    let (mut steps, mut steady, mut eventful) = (0u64, 0u64, 0u64);
    let (mut steady_allocs, mut eventful_allocs, mut sim_allocs) = (0u64, 0u64, 0u64);
    let mut worst_steady = 0u64;
    for _ in 0..hour_ticks {
        let a0 = ALLOCS.load(Relaxed);
        // The world: the plant, the simulated receiver and the GNSS driver.
        let sample = ls.world();
        let a1 = ALLOCS.load(Relaxed);
        // The autopilot: fusing the new fixes, and its step.
        ls.autopilot(&sample);
        let a2 = ALLOCS.load(Relaxed);
        // Anything the step queued for the operator marks it as eventful.
        let events = ls.ap.drain_nav_events();
        let texts = ls.ap.drain_announcements().count();
        let n = a2 - a1;
        sim_allocs += a1 - a0;
        steps += 1;
        if events.is_empty() && texts == 0 {
            steady += 1;
            steady_allocs += n;
            worst_steady = worst_steady.max(n);
        } else {
            eventful += 1;
            eventful_allocs += n;
        }
    }
    println!(
        "alloc_per_step: {steps} steps of Autopilot::step in AUTO ({:.0} s simulated)",
        steps as f64 * ls.period
    );
    println!(
        "  steady steps:   {steady:>6}  allocations {steady_allocs} ({:.4} per step, worst {worst_steady})",
        steady_allocs as f64 / steady.max(1) as f64
    );
    println!(
        "  eventful steps: {eventful:>6}  allocations {eventful_allocs} ({:.1} per step)",
        eventful_allocs as f64 / eventful.max(1) as f64
    );
    println!(
        "  overall:        {:.4} allocations per step; world (simulator, receiver, driver) {:.4} per period",
        (steady_allocs + eventful_allocs) as f64 / steps as f64,
        sim_allocs as f64 / steps as f64
    );
    println!("  mission complete: {}", ls.ap.mission_complete());
    estimator(hour_ticks);
}

/// The GNSS + odometry filter alone over the same number of ticks, a
/// 0.15 s late fix every other tick: its steady state allocates nothing.
fn estimator(ticks: usize) {
    use trikepilot::estimation::{Ekf, EkfConfig};
    use trikepilot::interfaces::{FixType, GnssFix};
    use trikepilot::navigation::geo::GeoPoint;
    let origin = GeoPoint::new(45.0, 7.0, 0.0);
    let mut f = Ekf::new(EkfConfig::default(), origin, 0.7);
    let mut allocs = 0u64;
    let mut d = 0.0;
    for k in 0..ticks {
        let t = k as f64 * 0.05;
        d += 0.1;
        let a0 = ALLOCS.load(Relaxed);
        f.predict(t, d, d);
        if k % 2 == 0 && t > 0.15 {
            let fix = GnssFix {
                time_s: t - 0.15,
                fix_type: FixType::RtkFixed,
                position: origin.offset(d - 0.3, 0.0),
                h_acc_m: Some(0.02),
                ..GnssFix::default()
            };
            let _ = f.fuse_gnss(&fix);
        }
        allocs += ALLOCS.load(Relaxed) - a0;
    }
    println!(
        "  estimator:      {ticks:>6} ticks with fixes, allocations {allocs} ({:.4} per tick); {} fused",
        allocs as f64 / ticks.max(1) as f64,
        f.status().fused
    );
}
