use trikepilot::ident::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let amp: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let clock: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.3);
    let dur: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let noise: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(0.02);
    let exc: Excitation = args
        .get(5)
        .map(|s| s.parse().unwrap())
        .unwrap_or(Excitation::Prbs);
    let src = if args.get(6).map(|s| s == "odo").unwrap_or(false) {
        SpeedSource::Odometry
    } else {
        SpeedSource::Truth
    };
    for seed in 1..=10 {
        let log = run_experiment(&ExperimentOptions {
            excitation: exc,
            amplitude_v: amp,
            prbs_clock_s: clock,
            duration_s: dur,
            noise_mps: noise,
            seed,
            speed_source: src,
            offset_v: std::env::var("OFF")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(0.0),
            ..Default::default()
        })
        .unwrap();
        let t0 = std::time::Instant::now();
        let r = identify(&log, &IdentOptions::default(), &mut |_, _| {}).unwrap();
        println!(
            "seed {seed}: K {:.4} dc {:.4} z {:?} p {:?} tau {:.4} fit {:?} ({:?})",
            r.gain_k,
            r.dc_gain,
            r.zeros,
            r.poles,
            r.delay_s,
            r.fit_pct,
            t0.elapsed()
        );
    }
}
