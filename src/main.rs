//! The `trikepilot` binary: command-line parsing and the process edge.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use trikepilot::app::plot::{plot_svg, PlotKind};
use trikepilot::app::scenario;
use trikepilot::params::{self, ParamStore};

#[derive(Parser)]
#[command(
    name = "trikepilot",
    version,
    about = "Autopilot for a front-steered, front-driven tricycle rover"
)]
struct Cli {
    /// Log level (error, warn, info, debug, trace); RUST_LOG overrides.
    #[arg(long, global = true, default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Closed-loop scenarios against the simulator, without MAVLink.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Parameter files.
    #[command(subcommand)]
    Params(ParamsCommand),
    /// Mission files.
    #[command(subcommand)]
    Mission(MissionCommand),
    /// Design velocity-loop PID gains by the paper's frequency-domain method.
    Design(DesignArgs),
    /// Software in the loop: the autopilot against the simulator, serving MAVLink.
    Sitl(SitlArgs),
    /// The autopilot on the rover, driving the motor board.
    Run(RunArgs),
}

#[derive(Args)]
struct DesignArgs {
    /// Plant model: `paper` (the identified G(s) with DC gain --dc-gain).
    #[arg(long, default_value = "paper")]
    plant: String,
    /// DC gain of the paper plant ((m/s)/V); the paper gives none.
    #[arg(long, default_value_t = 0.3)]
    dc_gain: f64,
    /// Desired 10–90 % rise time (s).
    #[arg(long, default_value_t = 0.5)]
    rise_time: f64,
    /// Gain-crossover frequency (rad/s); searched if absent.
    #[arg(long)]
    crossover: Option<f64>,
    /// Controller phase θ at the crossover (deg); the paper's "phase lag of 5°" is −5.
    #[arg(long, default_value_t = trikepilot::control::design::DEFAULT_PHASE_DEG, allow_hyphen_values = true)]
    phase: f64,
    /// Controller sample time (s).
    #[arg(long, default_value_t = 0.05)]
    sample_time: f64,
    /// Integral gain; searched if absent.
    #[arg(long)]
    ki: Option<f64>,
    /// The paper's literal choice: θ = −5°, crossover 1.8/rise-time.
    #[arg(long)]
    paper_literal: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SitlArgs {
    /// Instance number: adds 10·N to the ports; the system id defaults to N+1.
    #[arg(long, default_value_t = 0)]
    instance: u16,
    /// Simulated seconds per wall second, or MAX to run as fast as possible.
    #[arg(long, default_value = "1")]
    speedup: String,
    /// Start position and heading: LAT,LON,ALT,HEADING.
    #[arg(long, allow_hyphen_values = true)]
    home: Option<trikepilot::app::sitl::Home>,
    /// Where parameters, the mission and other state persist (default: ./trikepilot-state/N).
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// Parameter file applied when the state is fresh.
    #[arg(long)]
    defaults: Option<PathBuf>,
    /// Extra MAVLink links (tcpin:H:P, tcp:H:P, udpin:H:P, udpout:H:P, serial:DEV:BAUD).
    #[arg(long = "link")]
    links: Vec<trikepilot::io::links::LinkSpec>,
    /// Start from the default parameters, discarding the persisted ones (and the stored mission).
    #[arg(long)]
    wipe: bool,
    /// Load this mission file (QGC WPL 110) at start, replacing the stored one.
    #[arg(long)]
    mission: Option<PathBuf>,
}

#[derive(Args)]
struct RunArgs {
    /// Motor board serial port, PORT[:BAUD].
    #[arg(long)]
    board: String,
    /// MAVLink links.
    #[arg(long = "link")]
    links: Vec<trikepilot::io::links::LinkSpec>,
    #[arg(long)]
    state_dir: Option<PathBuf>,
}

#[derive(Subcommand)]
enum SimCommand {
    /// A velocity step through the full velocity loop.
    Step(StepArgs),
    /// A curvature step through the curvature and steering loops.
    Curvature(CurvatureArgs),
    /// Drive a mission file headless in lockstep and report tracking figures.
    Mission(MissionArgs),
}

#[derive(Args)]
struct MissionArgs {
    /// Mission file (QGC WPL 110).
    file: PathBuf,
    /// Parameter file applied over the defaults.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Give up after this much simulated time (s).
    #[arg(long, default_value_t = 7200.0)]
    max_time: f64,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct Common {
    /// Parameter file applied over the defaults.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Write the time series as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Draw the time series (SVG).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Length of the run after the step (s).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
}

#[derive(Args)]
struct StepArgs {
    #[arg(long, default_value_t = 1.0)]
    from: f64,
    #[arg(long, default_value_t = 2.0)]
    to: f64,
    /// Reference acceleration limit (m/s²); off by default so the figures are the loop's own.
    #[arg(long)]
    accel_limit: Option<f64>,
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct CurvatureArgs {
    #[arg(long, default_value_t = 2.0)]
    speed: f64,
    #[arg(long, default_value_t = 0.2)]
    curvature: f64,
    #[command(flatten)]
    common: Common,
}

#[derive(Subcommand)]
enum MissionCommand {
    /// Validate a QGC WPL 110 mission file, with line-numbered errors.
    Check { file: PathBuf },
    /// Convert a QGroundControl .plan (JSON) mission into a QGC WPL 110 file,
    /// written exactly as MAVProxy's `wp save` writes it.
    Import {
        /// The .plan file.
        file: PathBuf,
        /// Where to write the mission (default: standard output).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum ParamsCommand {
    /// Validate a `NAME VALUE` parameter file.
    Check { file: PathBuf },
    /// Print every parameter at its default, documented (as params/defaults.parm).
    Defaults,
    /// Print the parameter reference as Markdown (as docs/parameters.md).
    Doc,
    /// Write every parameter as a `NAME VALUE` .parm file (MAVProxy's
    /// `param load` reads it): the defaults, or those of a state directory
    /// or a parameter file applied over the defaults.
    Export {
        /// A state directory (its params.parm) or a parameter file.
        #[arg(long)]
        from: Option<PathBuf>,
        /// Where to write (default: standard output).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Print parameter metadata for ground stations: ArduPilot's
    /// apm.pdef.json layout (as params/metadata.json) or, with
    /// `--format xml`, its apm.pdef.xml layout (as params/metadata.xml),
    /// which MAVProxy reads with `param set_xml_filepath`.
    Metadata {
        #[arg(long, value_enum, default_value_t = MetadataFormat::Json)]
        format: MetadataFormat,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum MetadataFormat {
    Json,
    Xml,
}

fn write_or_print(output: Option<&PathBuf>, text: &str) -> Result<()> {
    match output {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display())),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}

/// The parameters of a state directory or a parameter file, over the defaults.
fn export_params(from: Option<&PathBuf>) -> Result<ParamStore> {
    let Some(from) = from else {
        return Ok(ParamStore::new());
    };
    let path = if from.is_dir() {
        from.join(trikepilot::app::service::PARAMS_FILE)
    } else {
        from.clone()
    };
    match ParamStore::load(&path)? {
        Some((store, warnings)) => {
            for w in &warnings {
                eprintln!("{}: skipped: {w}", path.display());
            }
            Ok(store)
        }
        None if from.is_dir() => {
            eprintln!(
                "{}: no saved parameters; exporting the defaults",
                from.display()
            );
            Ok(ParamStore::new())
        }
        None => bail!("{}: no such file", path.display()),
    }
}

fn load_params(path: Option<&PathBuf>) -> Result<ParamStore> {
    let mut store = ParamStore::new();
    if let Some(p) = path {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let errors = store.apply_text(&text);
        if !errors.is_empty() {
            for e in &errors {
                eprintln!("{}: {e}", p.display());
            }
            bail!("{} has {} invalid line(s)", p.display(), errors.len());
        }
    }
    Ok(store)
}

fn read_mission(path: &PathBuf) -> Result<Vec<trikepilot::mission::MissionItem>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    match trikepilot::mission::wpl::parse(&text) {
        Ok(items) => Ok(items),
        Err(errors) => {
            for e in &errors {
                eprintln!("{}: {e}", path.display());
            }
            bail!("{}: {} error(s)", path.display(), errors.len())
        }
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} s"))
        .unwrap_or_else(|| "not reached".into())
}

fn write_outputs(
    common: &Common,
    samples: &[scenario::Sample],
    kind: PlotKind,
    title: &str,
) -> Result<()> {
    if let Some(csv) = &common.csv {
        std::fs::write(csv, scenario::to_csv(samples))
            .with_context(|| format!("writing {}", csv.display()))?;
    }
    if let Some(plot) = &common.plot {
        plot_svg(plot, samples, kind, title)
            .map_err(|e| anyhow::anyhow!("plotting {}: {e}", plot.display()))?;
    }
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    match cli.command {
        Command::Sim(SimCommand::Step(a)) => {
            let p = load_params(a.common.params.as_ref())?;
            let r = scenario::velocity_step(&p, a.from, a.to, a.common.duration, a.accel_limit)?;
            write_outputs(
                &a.common,
                &r.samples,
                PlotKind::Speed,
                &format!("Velocity step {} → {} m/s", a.from, a.to),
            )?;
            if a.common.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "velocity step {} → {} m/s (loop period {} s)",
                    a.from,
                    a.to,
                    p.get(params::P::LOOP_PERIOD)
                );
                println!("  rise time (10–90 %)  {}", opt(r.rise_time_s));
                println!("  overshoot            {:.2} %", r.overshoot_pct);
                println!("  settling time (2 %)  {}", opt(r.settling_time_s));
                println!("  steady-state error   {:.4} m/s", r.steady_state_error);
            }
        }
        Command::Sim(SimCommand::Curvature(a)) => {
            let p = load_params(a.common.params.as_ref())?;
            let r = scenario::curvature_step(&p, a.speed, a.curvature, a.common.duration)?;
            write_outputs(
                &a.common,
                &r.samples,
                PlotKind::Curvature,
                &format!("Curvature step to {} 1/m at {} m/s", a.curvature, a.speed),
            )?;
            if a.common.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!("curvature step to {} 1/m at {} m/s", a.curvature, a.speed);
                println!("  reference after limits  {:.4} 1/m", r.curvature_ref_1pm);
                println!("  tracking error (mean)   {:.5} 1/m", r.tracking_error_1pm);
                println!("  tracking error (RMS)    {:.5} 1/m", r.rms_error_1pm);
                println!("  settling time (5 %)     {}", opt(r.settling_time_s));
            }
        }
        Command::Design(a) => {
            use trikepilot::control::design::{design, DesignOptions};
            use trikepilot::control::lti::TransferFunction;
            if a.plant != "paper" {
                bail!("--plant {:?}: only `paper` is available (model files come with identification)", a.plant);
            }
            let mut opts = if a.paper_literal {
                DesignOptions::paper_literal()
            } else {
                DesignOptions::default()
            };
            opts.plant = TransferFunction::paper_velocity_plant(a.dc_gain);
            opts.rise_time_s = a.rise_time;
            opts.sample_s = a.sample_time;
            if !a.paper_literal {
                opts.phase_deg = a.phase;
                opts.crossover_rad_s = a.crossover;
            }
            opts.ki = a.ki;
            let report = design(&opts)?;
            if a.json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print!("{}", report.to_text());
            }
        }
        Command::Sitl(a) => {
            let speedup = match a.speedup.to_ascii_uppercase().as_str() {
                "MAX" => None,
                s => match s.parse::<f64>() {
                    Ok(x) if x.is_finite() && x > 0.0 => Some(x),
                    _ => bail!(
                        "--speedup {:?}: expected a positive number or MAX",
                        a.speedup
                    ),
                },
            };
            let opts = trikepilot::app::sitl::SitlOptions {
                instance: a.instance,
                speedup,
                home: a.home.unwrap_or_default(),
                state_dir: a.state_dir.unwrap_or_else(|| {
                    PathBuf::from("trikepilot-state").join(a.instance.to_string())
                }),
                defaults: a.defaults,
                links: a.links,
                wipe: a.wipe,
                mission: a.mission,
            };
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            rt.block_on(trikepilot::app::sitl::run(opts))?;
        }
        Command::Run(a) => {
            let _ = (&a.links, &a.state_dir);
            bail!(
                "run --board {}: the motor-board driver is not built yet; use `trikepilot sitl`",
                a.board
            );
        }
        Command::Sim(SimCommand::Mission(a)) => {
            let p = load_params(a.params.as_ref())?;
            let items = read_mission(&a.file)?;
            let r = scenario::run_mission(&p, items, a.max_time)?;
            if a.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "mission {}: {}",
                    a.file.display(),
                    if r.completed {
                        "completed"
                    } else {
                        "NOT completed"
                    }
                );
                println!(
                    "  simulated time       {:.1} s ({:.0}× real time)",
                    r.sim_time_s, r.speedup
                );
                println!(
                    "  cross-track (straight parts) RMS {:.3} m, max {:.3} m",
                    r.rms_xtrack_m, r.max_xtrack_m
                );
                println!(
                    "  worst waypoint miss  {:.3} m over {} waypoints",
                    r.max_wp_miss_m, r.waypoints
                );
            }
        }
        Command::Mission(MissionCommand::Check { file }) => {
            let items = read_mission(&file)?;
            println!(
                "{}: {} item(s) after home, all valid",
                file.display(),
                items.len().saturating_sub(1)
            );
        }
        Command::Mission(MissionCommand::Import { file, output }) => {
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?;
            let imported = trikepilot::mission::plan::parse(&text)
                .with_context(|| format!("importing {}", file.display()))?;
            for w in &imported.warnings {
                eprintln!("{}: warning: {w}", file.display());
            }
            let wpl = trikepilot::mission::wpl::render_mavproxy(&imported.items, 0);
            write_or_print(output.as_ref(), &wpl)?;
            if let Some(o) = &output {
                eprintln!(
                    "{}: {} item(s) after home written to {}",
                    file.display(),
                    imported.items.len() - 1,
                    o.display()
                );
            }
        }
        Command::Params(ParamsCommand::Export { from, output }) => {
            let store = export_params(from.as_ref())?;
            write_or_print(
                output.as_ref(),
                &params::file::render_export(store.values()),
            )?;
        }
        Command::Params(ParamsCommand::Metadata { format }) => match format {
            MetadataFormat::Json => print!("{}", params::metadata::render_json()),
            MetadataFormat::Xml => print!("{}", params::metadata::render_xml()),
        },
        Command::Params(ParamsCommand::Defaults) => print!("{}", params::file::render_documented()),
        Command::Params(ParamsCommand::Doc) => print!("{}", params::file::render_markdown()),
        Command::Params(ParamsCommand::Check { file }) => {
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?;
            let (entries, errors) = params::file::parse(&text, false);
            for e in &errors {
                println!("{}: {e}", file.display());
            }
            if !errors.is_empty() {
                bail!("{}: {} error(s)", file.display(), errors.len());
            }
            println!(
                "{}: {} parameter(s), all valid",
                file.display(),
                entries.len()
            );
        }
    }
    Ok(())
}
