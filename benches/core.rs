//! The control core: one full `Autopilot::step` (odometry, the three loops,
//! navigation, failsafe checks) in AUTO on the endurance mission, and the
//! simulator step that SITL and `sim mission` add to it, and the GNSS +
//! odometry estimator's tick.
//!
//!     cargo bench --bench core

mod common;

use common::{record, replay_start, replay_tick, Lockstep};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::hint::black_box;
use std::time::{Duration, Instant};
use trikepilot::sim::Actuation;

/// Ten simulated minutes of inputs (after the wait for a usable estimate),
/// replayed again and again.
const TRACE_TICKS: usize = 12_200;

fn autopilot_step(c: &mut Criterion) {
    let trace = record(TRACE_TICKS);
    let mut g = c.benchmark_group("core");
    g.throughput(Throughput::Elements(1));
    // Only the autopilot's own work is timed (fusing the tick's fixes and
    // its step): a fresh autopilot replays the recorded closed-loop inputs
    // (identical path, it is deterministic).
    g.bench_function("autopilot_step_auto", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let (mut ap, mut t, period, first) = replay_start(&trace);
                let n = (left as usize).min(trace.ticks.len() - first);
                let start = Instant::now();
                for tick in &trace.ticks[first..first + n] {
                    t += period;
                    black_box(replay_tick(&mut ap, t, tick));
                    let _ = ap.drain_nav_events();
                    let _ = ap.drain_announcements().count();
                }
                total += start.elapsed();
                left -= n as u64;
            }
            total
        })
    });
    g.finish();

    let mut g = c.benchmark_group("core_x1000");
    g.throughput(Throughput::Elements(1000));
    g.bench_function("lockstep_1000_ticks", |b| {
        b.iter_batched_ref(
            || Lockstep::new(5.0),
            |ls| {
                for _ in 0..1000 {
                    black_box(ls.tick());
                }
            },
            BatchSize::PerIteration,
        )
    });
    g.bench_function("simulator_1000_periods", |b| {
        b.iter_batched_ref(
            || Lockstep::new(5.0),
            |ls| {
                let act = Actuation {
                    duty: 0.3,
                    steer_cmd: 0.1,
                };
                for _ in 0..1000 {
                    black_box(ls.sim.step(&act, ls.period));
                }
            },
            BatchSize::PerIteration,
        )
    });
    g.finish();
}

/// The GNSS + odometry filter: one tick's prediction, and with it every
/// other tick a 10 Hz fix 0.15 s late (fused at its epoch, three ticks
/// replayed), as in the sim-rtk world.
fn estimator_step(c: &mut Criterion) {
    use trikepilot::estimation::{Ekf, EkfConfig};
    use trikepilot::interfaces::{FixType, GnssFix};
    use trikepilot::navigation::geo::GeoPoint;
    let origin = GeoPoint::new(45.0, 7.0, 0.0);
    let mut f = Ekf::new(EkfConfig::default(), origin, 0.7);
    let (mut t, mut l, mut r) = (0.0f64, 0.0f64, 0.0f64);
    let mut k = 0u64;
    let mut g = c.benchmark_group("estimation");
    g.throughput(Throughput::Elements(1));
    g.bench_function("ekf_tick_with_delayed_fix", |b| {
        b.iter(|| {
            k += 1;
            t += 0.05;
            // A 20 m circle at 2 m/s.
            l += 0.1 * (1.0 - 0.35 / 20.0);
            r += 0.1 * (1.0 + 0.35 / 20.0);
            f.predict(t, l, r);
            if k % 2 == 0 {
                let epoch = t - 0.15;
                let a = epoch * 2.0 / 20.0;
                let fix = GnssFix {
                    time_s: epoch,
                    fix_type: FixType::RtkFixed,
                    position: origin.offset(20.0 * a.sin(), -20.0 * (1.0 - a.cos())),
                    h_acc_m: Some(0.02),
                    ..GnssFix::default()
                };
                let _ = black_box(f.fuse_gnss(&fix));
            }
            black_box(f.output())
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    targets = autopilot_step, estimator_step
}
criterion_main!(benches);
