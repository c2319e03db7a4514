//! The control core: one full `Autopilot::step` (odometry, the three loops,
//! navigation, failsafe checks) in AUTO on the endurance mission, and the
//! simulator step that SITL and `sim mission` add to it.
//!
//!     cargo bench --bench core

mod common;

use common::{record, replay_start, Lockstep};
use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::hint::black_box;
use std::time::{Duration, Instant};
use trikepilot::sim::Actuation;

/// Ten simulated minutes of sensor samples, replayed again and again.
const TRACE_TICKS: usize = 12_000;

fn autopilot_step(c: &mut Criterion) {
    let samples = record(TRACE_TICKS);
    let mut g = c.benchmark_group("core");
    g.throughput(Throughput::Elements(1));
    // Only the autopilot's own step is timed: a fresh autopilot replays the
    // recorded closed-loop samples (identical path, it is deterministic).
    g.bench_function("autopilot_step_auto", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut left = iters;
            while left > 0 {
                let (mut ap, period) = replay_start(&samples);
                let mut t = period;
                let n = (left as usize).min(samples.len() - 1);
                let start = Instant::now();
                for s in &samples[1..=n] {
                    t += period;
                    black_box(ap.step(t, Some(s)));
                    let _ = ap.drain_nav_events();
                    let _ = ap.drain_texts().count();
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

criterion_group! {
    name = benches;
    config = Criterion::default().measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    targets = autopilot_step
}
criterion_main!(benches);
