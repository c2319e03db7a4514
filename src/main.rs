//! The `trikepilot` binary: command-line parsing and the process edge.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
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
    /// Log level (error, warn, info, debug, trace; default info, or the rover file's); RUST_LOG overrides.
    #[arg(long, global = true)]
    log: Option<String>,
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
    /// Identify a continuous-time model with delay from an experiment log (SRIVC).
    Identify(trikepilot::ident::cli::IdentifyArgs),
    /// Fourier linearity check of sine-response logs.
    Linearity(trikepilot::ident::cli::LinearityArgs),
    /// Identify a model from a log, design the velocity loop, print the parameter lines.
    Tune(trikepilot::ident::cli::TuneArgs),
    /// Loop-rate logs.
    #[command(subcommand)]
    Log(LogCommand),
    /// MAVLink 2 message signing: make, show or remove the vehicle's key, offline.
    #[command(subcommand)]
    Signing(SigningCommand),
    /// Software in the loop: the autopilot against the simulator, serving MAVLink.
    Sitl(SitlArgs),
    /// The autopilot on the rover, driving the motor board.
    Run(RunArgs),
    /// The rover's configuration file (`run --config FILE`).
    #[command(subcommand)]
    Config(ConfigCommand),
    /// The simulated motor board on a pseudo-terminal, for `run --board`.
    SimBoard(SimBoardArgs),
    /// A simulated GNSS receiver (UBX or NMEA) on a pseudo-terminal, for `run --gnss`.
    SimGnss(SimGnssArgs),
    /// Try a tuning or a rover on many randomized worlds (a spec), on every core or in shards.
    Sweep(SweepArgs),
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SweepArgs {
    #[command(subcommand)]
    command: Option<SweepCommand>,
    /// The sweep spec (TOML; docs/robustness.md).
    #[arg(required = true)]
    spec: Option<PathBuf>,
    /// Worlds per class, instead of the spec's.
    #[arg(long)]
    worlds: Option<u64>,
    /// Seed, instead of the spec's.
    #[arg(long)]
    seed: Option<u64>,
    /// Parameter file applied over the spec's (the tuning under test).
    #[arg(long)]
    params: Option<PathBuf>,
    /// The rows, one JSON object per run (default runs.jsonl, runs-K-of-N.jsonl for a shard).
    #[arg(long)]
    out: Option<PathBuf>,
    /// The rows as CSV too.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write index.html, summary.json and the plots in this folder.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Threads (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Run one slice: K/N (0 <= K < N), or auto (Slurm array, Kubernetes Indexed Job).
    #[arg(long)]
    shard: Option<String>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// No progress on stderr.
    #[arg(long)]
    quiet: bool,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Run one row of a sweep again and print the figures as `sim mission` does.
    Replay {
        /// The rows (JSON Lines) the run is in.
        rows: PathBuf,
        /// The run's `run_id`.
        run_id: String,
        /// Print one JSON object, as `sim mission --json`.
        #[arg(long)]
        json: bool,
        /// Draw the true path, the estimate and the GNSS fixes (SVG).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// The mission file, instead of the one named in the row.
        #[arg(long)]
        mission: Option<PathBuf>,
    },
    /// Merge the rows of shards into the whole sweep's rows and summary.
    Merge {
        /// The shards' rows.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// The spec: its thresholds are checked, and no run may be missing.
        #[arg(long)]
        spec: Option<PathBuf>,
        /// Worlds per class the shards were run with (with --spec).
        #[arg(long)]
        worlds: Option<u64>,
        /// The merged rows (default runs.jsonl).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        csv: Option<PathBuf>,
        #[arg(long)]
        report: Option<PathBuf>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Check a spec: every problem with its line and column.
    Check { spec: PathBuf },
}

/// The simulated GNSS receiver and its faults.
#[derive(Args)]
struct GnssReceiverArgs {
    /// Protocol the receiver speaks: ubx or nmea.
    #[arg(long = "protocol", id = "gnss_protocol", default_value = "ubx", value_parser = trikepilot::app::gnss_sim::parse_protocol)]
    protocol: trikepilot::gnss::Protocol,
    /// The receiver's baud; a port set to another one reads garbage.
    #[arg(long = "baud", id = "gnss_baud", default_value_t = 115_200)]
    baud: u32,
    /// Epochs per second.
    #[arg(long, default_value_t = 5.0)]
    rate: f64,
    /// Never a fix.
    #[arg(long)]
    no_fix: bool,
    /// No fix from this many seconds after start …
    #[arg(long)]
    outage_at: Option<f64>,
    /// … for this long (default: for good).
    #[arg(long)]
    outage_for: Option<f64>,
    /// The position jumps --glitch-m North from this many seconds after start …
    #[arg(long)]
    glitch_at: Option<f64>,
    /// … for this long (default: 5 s).
    #[arg(long, default_value_t = 5.0)]
    glitch_for: f64,
    /// Size of the glitch (m).
    #[arg(long, default_value_t = 50.0, allow_hyphen_values = true)]
    glitch_m: f64,
    /// Random garbage bytes per second between messages.
    #[arg(long, default_value_t = 0.0)]
    garbage: f64,
}

impl GnssReceiverArgs {
    fn config(&self, seed: u64) -> trikepilot::sim::gnss_receiver::SimReceiverConfig {
        trikepilot::sim::gnss_receiver::SimReceiverConfig {
            protocol: self.protocol,
            rate_hz: self.rate,
            baud: self.baud,
            faults: trikepilot::app::gnss_sim::faults(
                self.no_fix,
                self.outage_at,
                self.outage_for,
                self.glitch_at,
                Some(self.glitch_for),
                self.glitch_m,
                self.garbage,
            ),
            seed,
        }
    }
}

#[derive(Args)]
struct SimGnssArgs {
    /// Serve on a pseudo-terminal (the only transport) and print its path.
    #[arg(long)]
    pty: bool,
    /// Where the receiver is: LAT,LON,ALT,HEADING (heading unused).
    #[arg(long, allow_hyphen_values = true)]
    home: Option<trikepilot::app::sitl::Home>,
    /// Drive a straight line from home at this speed (m/s) …
    #[arg(long, default_value_t = 0.0)]
    speed: f64,
    /// … on this course (deg from North).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    course: f64,
    /// Also reachable under this path (re-pointed on every re-plug).
    #[arg(long)]
    symlink: Option<PathBuf>,
    #[command(flatten)]
    receiver: GnssReceiverArgs,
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
    /// Identified model file (from `identify --model-out`) instead of --plant.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Controller structure: `pid` (the paper's) or `smith-pi` (PI with a Smith predictor).
    #[arg(long, default_value = "pid")]
    structure: String,
}

#[derive(Args)]
struct SitlArgs {
    /// Instance number, 0 to 253: adds 10·N to the ports; the system id defaults to N+1 (255 is left to the ground station).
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
    /// Extra MAVLink links (tcpin:H:P, tcp:H:P, udpin:H:P, udpout:H:P, serial:DEV:BAUD); append `,trusted` to exempt a link from message signing.
    #[arg(long = "link")]
    links: Vec<trikepilot::io::links::LinkArg>,
    /// Start from the default parameters, discarding the persisted ones (and the stored mission).
    #[arg(long)]
    wipe: bool,
    /// Load this mission file (QGC WPL 110) at start, replacing the stored one.
    #[arg(long)]
    mission: Option<PathBuf>,
    /// Record all MAVLink traffic to this telemetry log (.tlog, read by MAVExplorer and mavlogdump.py).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Log the loop's pacing (tick lateness and period error: p50, p99, max) every N wall seconds.
    #[arg(long, hide = true, value_name = "SECS")]
    pacing_log: Option<f64>,
}

#[derive(Args)]
struct RunArgs {
    /// The rover's configuration file (config/rover.toml is an example); options given here override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Motor board serial port, PORT[:BAUD] (default 115200 baud); required without --config. Letters and digits after the last ':' are the baud and must be a number (PORT:abc is an error); ':' followed by other characters, as in /dev/serial/by-path names, stays part of the path.
    #[arg(long)]
    board: Option<trikepilot::io::board_port::PortSpec>,
    /// GNSS receiver serial port, DEVICE[:BAUD] (without a baud, UBX or NMEA and the baud are detected); a /dev/serial/by-id/… link survives re-enumeration. The baud after the last ':' is read as for --board (DEVICE:abc is an error).
    #[arg(long)]
    gnss: Option<trikepilot::io::gnss_port::GnssPortSpec>,
    /// MAVLink links.
    #[arg(long = "link")]
    links: Vec<trikepilot::io::links::LinkArg>,
    /// Where parameters and other state persist (default: ./trikepilot-state/run).
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// Odometry origin and initial heading: LAT,LON,ALT,HEADING.
    #[arg(long, allow_hyphen_values = true)]
    home: Option<trikepilot::app::sitl::Home>,
    /// Record all MAVLink traffic to this telemetry log (.tlog).
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Log the loop's pacing (tick lateness after the telemetry that clocks it, period error: p50, p99, max) every N wall seconds.
    #[arg(long, hide = true, value_name = "SECS")]
    pacing_log: Option<f64>,
}

#[derive(Args)]
struct SimBoardArgs {
    /// Serve on a pseudo-terminal (the only transport) and print its path.
    #[arg(long)]
    pty: bool,
    /// Instance number: offsets the board id and the random seed.
    #[arg(long, default_value_t = 0)]
    instance: u16,
    /// Parameter file for the simulator (SIM_* parameters).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Fraction of frames lost, each direction.
    #[arg(long)]
    drop: Option<f64>,
    /// Probability that a byte is corrupted, each direction.
    #[arg(long)]
    corrupt: Option<f64>,
    /// Stop sending telemetry this many seconds after start.
    #[arg(long)]
    stall_after: Option<f64>,
    /// ... for this long (default: for good).
    #[arg(long)]
    stall_for: Option<f64>,
    /// Pull the cable this many seconds after start.
    #[arg(long)]
    disconnect_after: Option<f64>,
    /// ... for this long (default: for good).
    #[arg(long)]
    disconnect_for: Option<f64>,
    /// Also reachable under this path (a symbolic link to the terminal).
    #[arg(long)]
    symlink: Option<PathBuf>,
    /// Also a simulated GNSS receiver on the rover, on a second terminal (`GNSS_PTY …`).
    #[arg(long)]
    gnss_pty: bool,
    /// Where the simulated rover starts on Earth: LAT,LON,ALT,HEADING (as `run --home`).
    #[arg(long, allow_hyphen_values = true)]
    home: Option<trikepilot::app::sitl::Home>,
    /// The GNSS terminal also reachable under this path.
    #[arg(long)]
    gnss_symlink: Option<PathBuf>,
    /// Protocol of the GNSS receiver: ubx or nmea.
    #[arg(long, default_value = "ubx", value_parser = trikepilot::app::gnss_sim::parse_protocol)]
    gnss_protocol: trikepilot::gnss::Protocol,
    /// The GNSS receiver's baud.
    #[arg(long, default_value_t = 115_200)]
    gnss_baud: u32,
}

#[derive(Subcommand)]
enum SimCommand {
    /// A velocity step through the full velocity loop.
    Step(StepArgs),
    /// A curvature step through the curvature and steering loops.
    Curvature(CurvatureArgs),
    /// Drive a mission file headless in lockstep and report tracking figures.
    Mission(MissionArgs),
    /// Open-loop excitation of the simulated motor, logged for identification.
    Experiment(trikepilot::ident::cli::ExperimentArgs),
}

#[derive(Args)]
struct MissionArgs {
    /// Mission file (QGC WPL 110), or a QGroundControl plan (.plan), whose
    /// geofence is loaded too.
    file: PathBuf,
    /// A fence list (QGC WPL 110 layout, as `mission import --fence`
    /// writes it), loaded and enforced as an upload would be; the true
    /// path is measured against its zones.
    #[arg(long)]
    fence: Option<PathBuf>,
    /// Parameter file applied over the defaults.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Give up after this much simulated time (s).
    #[arg(long, default_value_t = 7200.0)]
    max_time: f64,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Draw the true path, the estimate and the GNSS fixes seen from above (SVG).
    #[arg(long)]
    plot: Option<PathBuf>,
}

#[derive(Args)]
struct Common {
    /// Parameter file applied over the rig's ideal world (no slip, flat ground; params/sim-ideal.parm).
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
    /// Model file whose parameters replace the simulator's plant.
    #[arg(long)]
    model: Option<PathBuf>,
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
enum ConfigCommand {
    /// Check a rover configuration file: every problem with its line and column.
    Check { file: PathBuf },
}

#[derive(Subcommand)]
enum LogCommand {
    /// Convert a loop log (.tplog) to CSV (stdout, or --out).
    Export {
        file: PathBuf,
        /// CSV output (the only format so far).
        #[arg(long)]
        csv: bool,
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum MissionCommand {
    /// Validate a QGC WPL 110 mission file, with line-numbered errors; with
    /// `--fence`, also the fence and every leg against its zones.
    Check {
        file: PathBuf,
        /// A fence list (QGC WPL 110 layout, as `mission import --fence`
        /// and MAVProxy's `fence save` write it).
        #[arg(long)]
        fence: Option<PathBuf>,
        /// How far every leg must keep from a boundary (m; FENCE_MARGIN).
        #[arg(long, default_value_t = 2.0)]
        margin: f64,
        /// Check as with OA_TYPE 0: a leg across a zone is refused rather
        /// than routed round it.
        #[arg(long)]
        no_route: bool,
    },
    /// Convert a QGroundControl .plan (JSON) into a QGC WPL 110 mission,
    /// written exactly as MAVProxy's `wp save` writes it, and its geofence
    /// and rally points into fence and rally lists (`--fence`, `--rally`).
    Import {
        /// The .plan file.
        file: PathBuf,
        /// Where to write the mission (default: standard output).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Where to write the plan's geofence (polygons, circles, return point).
        #[arg(long)]
        fence: Option<PathBuf>,
        /// Where to write the plan's rally points.
        #[arg(long)]
        rally: Option<PathBuf>,
    },
    /// Write a QGroundControl .plan from a mission file and, optionally, a
    /// fence and a rally list.
    Export {
        /// The mission (QGC WPL 110).
        file: PathBuf,
        #[arg(long)]
        fence: Option<PathBuf>,
        #[arg(long)]
        rally: Option<PathBuf>,
        /// Where to write the plan (default: standard output).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum SigningCommand {
    /// Make a key and install it in the state dir (random, or from a passphrase as MAVProxy's `signing setup` derives it).
    Generate {
        #[arg(long)]
        state_dir: PathBuf,
        /// Derive the key as SHA-256 of this passphrase (the same key MAVProxy makes from it).
        #[arg(long)]
        passphrase: Option<String>,
        /// Replace an installed key.
        #[arg(long)]
        force: bool,
    },
    /// Print the installed key (hex) and timestamp.
    Show {
        #[arg(long)]
        state_dir: PathBuf,
    },
    /// Remove the key: signing off.
    Remove {
        #[arg(long)]
        state_dir: PathBuf,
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
    match trikepilot::io::param_files::load(&path)? {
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

fn signing_command(cmd: SigningCommand) -> Result<()> {
    use trikepilot::app::service::{load_signing, SIGNING_FILE};
    use trikepilot::gcs::signing::{key_from_passphrase, timestamp_from_unix_us, SigningKey};
    match cmd {
        SigningCommand::Generate {
            state_dir,
            passphrase,
            force,
        } => {
            if load_signing(&state_dir)?.is_some() && !force {
                bail!(
                    "{} already holds a signing key; use --force to replace it",
                    state_dir.display()
                );
            }
            let key = match passphrase {
                Some(p) if p.is_empty() => bail!("the passphrase is empty"),
                Some(p) => key_from_passphrase(&p),
                None => {
                    use rand::RngCore;
                    let mut k = [0u8; 32];
                    rand::rngs::OsRng.fill_bytes(&mut k);
                    k
                }
            };
            let now_us = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_micros() as u64)
                .unwrap_or(0);
            let k = SigningKey {
                key,
                timestamp: timestamp_from_unix_us(now_us),
                seen: 0,
            };
            std::fs::create_dir_all(&state_dir)
                .with_context(|| format!("creating {}", state_dir.display()))?;
            let path = state_dir.join(SIGNING_FILE);
            trikepilot::io::param_files::atomic_write(&path, k.render().as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
            restrict_permissions(&path);
            println!("signing key installed in {}", path.display());
            println!(
                "KEY {}",
                k.key.iter().map(|b| format!("{b:02x}")).collect::<String>()
            );
        }
        SigningCommand::Show { state_dir } => match load_signing(&state_dir)? {
            Some(k) => {
                println!(
                    "KEY {}",
                    k.key.iter().map(|b| format!("{b:02x}")).collect::<String>()
                );
                println!("TIMESTAMP {}", k.timestamp);
            }
            None => println!("no signing key in {}: signing is off", state_dir.display()),
        },
        SigningCommand::Remove { state_dir } => {
            let path = state_dir.join(SIGNING_FILE);
            match std::fs::remove_file(&path) {
                Ok(()) => println!("removed {}: signing is off", path.display()),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    println!("no signing key in {}", state_dir.display())
                }
                Err(e) => return Err(e).with_context(|| format!("removing {}", path.display())),
            }
        }
    }
    Ok(())
}

/// The key file is a secret: owner read/write only.
fn restrict_permissions(path: &std::path::Path) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600));
    }
    let _ = path;
}

/// The defaults (the RTK world, as on SITL) with a parameter file over them.
fn load_params(path: Option<&PathBuf>) -> Result<ParamStore> {
    load_params_over(ParamStore::new(), path)
}

/// The test rig of the loop and identification tools (`sim step`, `sim
/// curvature`, `sim experiment`): the ideal world, so their figures are the
/// loops' own; `--params params/sim-rtk.parm` puts the rig on real ground.
fn load_rig_params(path: Option<&PathBuf>) -> Result<ParamStore> {
    load_params_over(params::World::Ideal.params(), path)
}

fn load_params_over(mut store: ParamStore, path: Option<&PathBuf>) -> Result<ParamStore> {
    if let Some(p) = path {
        let text = read_param_file(p)?;
        let errors = store.apply_text(&text);
        if !errors.is_empty() {
            for e in &errors {
                eprintln!("{}: {e}", p.display());
            }
            bail!("{} has {}", p.display(), count_errors(&errors));
        }
    }
    Ok(store)
}

/// A parameter file given on the command line, bounded in size like the
/// state files (a link to `/dev/zero` must not fill the memory).
fn read_param_file(path: &Path) -> Result<String> {
    trikepilot::io::state_file::read_state_file(
        path,
        trikepilot::io::state_file::MAX_STATE_FILE_BYTES,
    )
    .with_context(|| format!("reading {}", path.display()))
}

/// "3 invalid line(s)", or "more than 20 invalid lines" when reading stopped.
fn count_errors(errors: &[params::file::ParmLineError]) -> String {
    match errors.last() {
        Some(params::file::ParmLineError::TooManyErrors { .. }) => format!(
            "more than {} invalid lines (reading stopped)",
            params::file::MAX_ERRORS
        ),
        _ => format!("{} invalid line(s)", errors.len()),
    }
}

fn apply_model(p: &mut ParamStore, model: Option<&PathBuf>) -> Result<()> {
    if let Some(m) = model {
        trikepilot::ident::ModelFile::read(m)?.apply_to_sim(p)?;
    }
    Ok(())
}

/// A command's input file as text: only a regular file of bounded size (a
/// FIFO or `/dev/zero` is refused at once instead of hanging).
fn read_input(path: &std::path::Path) -> Result<String> {
    trikepilot::io::state_file::read_state_file(
        path,
        trikepilot::io::state_file::MAX_INPUT_FILE_BYTES,
    )
    .with_context(|| format!("reading {}", path.display()))
}

fn read_mission(path: &Path) -> Result<Vec<trikepilot::mission::MissionItem>> {
    let text = read_input(path)?;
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

/// A QGroundControl plan: mission, geofence and rally points, its warnings
/// printed.
fn read_plan(path: &Path) -> Result<trikepilot::mission::plan::Imported> {
    let text = read_input(path)?;
    let imported = trikepilot::mission::plan::parse(&text)
        .with_context(|| format!("importing {}", path.display()))?;
    for w in &imported.warnings {
        eprintln!("{}: warning: {w}", path.display());
    }
    Ok(imported)
}

/// A fence or rally list (QGC WPL 110 layout, no home item).
fn read_list(path: &Path) -> Result<Vec<trikepilot::mission::MissionItem>> {
    let text = read_input(path)?;
    match trikepilot::mission::wpl::parse_list(&text) {
        Ok(items) => Ok(items),
        Err(errors) => {
            for e in &errors {
                eprintln!("{}: {e}", path.display());
            }
            bail!("{}: {} error(s)", path.display(), errors.len())
        }
    }
}

/// `mission check --fence`: the fence's shapes, then every leg of the
/// mission against its zones, as the vehicle checks an upload.
fn check_against_fence(
    items: &[trikepilot::mission::MissionItem],
    path: &Path,
    margin_m: f64,
    routes: bool,
) -> Result<()> {
    use trikepilot::vehicle::geofence::{mission_conflict, Enforced};
    let list = read_list(path)?;
    let home = items
        .first()
        .map(|h| trikepilot::navigation::geo::GeoPoint::new(h.lat_deg(), h.lon_deg(), 0.0))
        .context("the mission has no home item")?;
    let frame = trikepilot::navigation::geo::LocalFrame::new(home);
    let fence = trikepilot::mission::fence::Fence::from_items(list, &frame)
        .map_err(|e| anyhow::anyhow!("{}: fence {e}", path.display()))?;
    let zones = Enforced::zones_only(&fence);
    if let Some(c) = mission_conflict(items, &zones, &frame, Some(home), margin_m, routes) {
        let how = if routes {
            "and no route round it exists"
        } else {
            "(OA_TYPE 0)"
        };
        bail!("{c} {how}; the vehicle refuses this mission with this fence");
    }
    // Which legs the vehicle will route round the zones, and how much longer.
    let local = |it: &trikepilot::mission::MissionItem| {
        let (n, e) = frame.ne_to(&trikepilot::navigation::geo::GeoPoint::new(
            it.lat_deg(),
            it.lon_deg(),
            0.0,
        ));
        (e, n)
    };
    let mut routed = 0;
    let positions: Vec<(usize, (f64, f64))> = items
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(_, it)| it.kind().is_some_and(|c| c.is_nav() && c.has_position()))
        .map(|(seq, it)| (seq, local(it)))
        .collect();
    for w in positions.windows(2) {
        let ((_, a), (seq, b)) = (w[0], w[1]);
        if zones.leg_conflict(a, b, margin_m).is_some() {
            if let Some(r) = trikepilot::vehicle::route::plan(&zones, a, b, margin_m) {
                let straight = (b.0 - a.0).hypot(b.1 - a.1);
                let around = trikepilot::vehicle::route::length_m(a, &r);
                println!(
                    "leg to item {seq}: routed round the zones through {} corner(s), {around:.1} m instead of {straight:.1} m",
                    r.len() - 1
                );
                routed += 1;
            }
        }
    }
    println!(
        "{}: {} zone(s), every leg keeps {margin_m:.1} m from them{}",
        path.display(),
        fence.zones.len(),
        if routed > 0 {
            " (routed where it must)"
        } else {
            ""
        }
    );
    Ok(())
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

/// The one-shot commands behave like other Unix tools when their reader
/// goes away (`trikepilot params doc | head`): they end quietly on SIGPIPE.
/// Rust ignores SIGPIPE, so the write would fail and `println!` panic. The
/// long-running commands keep ignoring it: a closed pipe there is an error
/// to handle, never a reason to stop driving.
fn end_quietly_when_the_reader_goes(command: &Command) {
    if matches!(
        command,
        Command::Run(_) | Command::Sitl(_) | Command::SimBoard(_) | Command::SimGnss(_)
    ) {
        return;
    }
    // SAFETY: restores the default disposition of one signal at start-up,
    // before any other thread exists; no handler is installed.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// Print a sweep's outcome; an error when a threshold failed (exit status
/// 1), unless `gate` is false (a shard: thresholds hold for the whole
/// sweep, so they are checked when the shards are merged).
fn print_sweep_outcome(o: &trikepilot::sweep::Outcome, json: bool, gate: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string(o)?);
    } else {
        print!("{}", o.to_text());
    }
    let failed = o.summary.failed_thresholds();
    if failed > 0 && gate {
        bail!("{failed} threshold(s) of {} failed", o.name);
    }
    Ok(())
}

fn sweep_command(a: SweepArgs) -> Result<()> {
    use trikepilot::sweep::{self, Outputs, Shard, SweepOptions};
    match a.command {
        Some(SweepCommand::Check { spec }) => {
            let s = sweep::spec::load(&spec)?;
            let runs = sweep::run::plan(&s, &SweepOptions::default()).len();
            println!(
                "{}: ok: {} class(es), {} mission(s), {runs} runs",
                spec.display(),
                s.classes.len(),
                s.missions.len()
            );
        }
        Some(SweepCommand::Replay {
            rows,
            run_id,
            json,
            plot,
            mission,
        }) => {
            let r = sweep::replay::replay(&rows, &run_id, mission.as_deref())?;
            if let Some(path) = &plot {
                let title = format!("{run_id}: truth, estimate and GNSS fixes");
                trikepilot::app::plot::plot_track_svg(path, &r.report.track, &title)
                    .map_err(|e| anyhow::anyhow!("plotting {}: {e}", path.display()))?;
            }
            if json {
                println!("{}", serde_json::to_string(&r.report)?);
            } else {
                print!(
                    "{}",
                    sweep::replay::mission_text(&r.mission_file.display().to_string(), &r.report)
                );
            }
            if r.differences.is_empty() {
                eprintln!("replay of {run_id}: every figure as in the row");
            } else {
                for d in &r.differences {
                    eprintln!("replay of {run_id}: differs from the row: {d}");
                }
                bail!("replay of {run_id} differs from its row (another version or mission file?)");
            }
        }
        Some(SweepCommand::Merge {
            files,
            spec,
            worlds,
            out,
            csv,
            report,
            json,
        }) => {
            let s = spec.as_deref().map(sweep::spec::load).transpose()?;
            let opts = SweepOptions {
                worlds,
                ..Default::default()
            };
            let outputs = Outputs {
                rows: Some(out.unwrap_or_else(|| PathBuf::from("runs.jsonl"))),
                csv,
                report,
            };
            let (o, warnings) = sweep::merge(&files, s.as_ref(), &opts, &outputs)?;
            for w in &warnings {
                eprintln!("sweep merge: {w}");
            }
            print_sweep_outcome(&o, json, true)?;
        }
        None => {
            let Some(path) = a.spec else {
                bail!("sweep: give a spec file");
            };
            let spec = sweep::spec::load(&path)?;
            let shard = match &a.shard {
                Some(s) => Shard::parse_with(s, |k| std::env::var(k).ok())?,
                None => Shard::default(),
            };
            let out = a.out.unwrap_or_else(|| {
                if shard.is_whole() {
                    PathBuf::from("runs.jsonl")
                } else {
                    PathBuf::from(format!("runs-{}-of-{}.jsonl", shard.index, shard.count))
                }
            });
            let opts = SweepOptions {
                worlds: a.worlds,
                seed: a.seed,
                params_file: a.params,
                threads: a.threads,
                shard,
                progress: !a.quiet,
            };
            let outputs = Outputs {
                rows: Some(out),
                csv: a.csv,
                report: a.report,
            };
            let o = sweep::sweep(&spec, &opts, &outputs)?;
            print_sweep_outcome(&o, a.json, shard.is_whole())?;
        }
    }
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    end_quietly_when_the_reader_goes(&cli.command);
    // The rover file is read before logging starts: it may set the level.
    let rover_file = match &cli.command {
        Command::Run(RunArgs {
            config: Some(path), ..
        }) => Some(trikepilot::app::rover_config::load(path)?),
        _ => None,
    };
    let level = cli
        .log
        .clone()
        .or_else(|| rover_file.as_ref().and_then(|c| c.log_level.clone()))
        .unwrap_or_else(|| "info".to_string());
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&level));
    // Colour codes only for a terminal: a service's journal or a log file
    // gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .init();
    match cli.command {
        Command::Sim(SimCommand::Step(a)) => {
            let mut p = load_rig_params(a.common.params.as_ref())?;
            apply_model(&mut p, a.common.model.as_ref())?;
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
                println!(
                    "  true speed (simulator): rise {}, overshoot {:.2} %, settling {}",
                    opt(r.true_rise_time_s),
                    r.true_overshoot_pct,
                    opt(r.true_settling_time_s)
                );
            }
        }
        Command::Sim(SimCommand::Curvature(a)) => {
            let mut p = load_rig_params(a.common.params.as_ref())?;
            apply_model(&mut p, a.common.model.as_ref())?;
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
                println!("  overshoot               {:.1} %", r.overshoot_pct);
                println!("  rise time (10–90 %)     {}", opt(r.rise_time_s));
                println!("  settling time (2 %)     {}", opt(r.settling_time_s));
                println!("  settling time (5 %)     {}", opt(r.settling_time_5pct_s));
            }
        }
        Command::Design(a) => {
            use trikepilot::control::design::{design, DesignOptions};
            use trikepilot::control::lti::TransferFunction;
            let plant = match &a.model {
                Some(m) => trikepilot::ident::model::plant_from_model_file(m)?,
                None if a.plant == "paper" => TransferFunction::paper_velocity_plant(a.dc_gain),
                None => bail!(
                    "--plant {:?}: only `paper` is available (or give --model FILE)",
                    a.plant
                ),
            };
            if a.structure != "pid" {
                let out = trikepilot::ident::cli::design_structure(
                    &a.structure,
                    &plant,
                    a.sample_time,
                    a.json,
                )?;
                print!("{out}");
                return Ok(());
            }
            let mut opts = if a.paper_literal {
                DesignOptions::paper_literal()
            } else {
                DesignOptions::default()
            };
            opts.plant = plant;
            opts.rise_time_s = a.rise_time;
            opts.sample_s = a.sample_time;
            if !a.paper_literal {
                opts.phase_deg = a.phase;
                opts.crossover_rad_s = a.crossover;
            }
            opts.ki = a.ki;
            let mut report = design(&opts)?;
            // Large signal: these gains in the simulator's perfect world
            // (its own motor, not the design's model), with the shipped limits.
            use trikepilot::params::P;
            let mut sim = ParamStore::new();
            for e in sim.apply_text(include_str!("../params/sim-ideal.parm")) {
                report
                    .warnings
                    .push(format!("params/sim-ideal.parm: {e:?}"));
            }
            let gains = [
                (P::VEL_KP, report.kp),
                (P::VEL_KI, report.ki),
                (P::VEL_KD, report.kd),
            ];
            match gains
                .iter()
                .try_for_each(|(p, v)| sim.set(*p, *v).map(|_| ()))
            {
                Ok(()) => report.large_signal = scenario::large_signal_steps(&sim)?,
                Err(e) => report
                    .warnings
                    .push(format!("large-signal steps not run: {e}")),
            }
            if a.json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                print!("{}", report.to_text());
            }
        }
        Command::Signing(cmd) => signing_command(cmd)?,
        Command::Sitl(a) => {
            let speedup = trikepilot::app::speedup::parse_speedup(&a.speedup)?;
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
                tlog: a.tlog,
                pacing_log_s: a.pacing_log,
            };
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            rt.block_on(trikepilot::app::sitl::run(opts))?;
        }
        Command::Config(ConfigCommand::Check { file }) => {
            let c = trikepilot::app::rover_config::load(&file)?;
            println!("{}: ok: {}", file.display(), c.summary());
        }
        Command::Run(a) => {
            // The command line over the rover file.
            let file = rover_file;
            let board = match (a.board, file.as_ref().map(|c| c.board.clone())) {
                (Some(b), _) | (None, Some(b)) => b,
                (None, None) => bail!("run: give --board PORT[:BAUD] or --config FILE"),
            };
            let links = if a.links.is_empty() {
                file.as_ref().map(|c| c.links.clone()).unwrap_or_default()
            } else {
                a.links
            };
            let opts = trikepilot::app::run::RunOptions {
                board,
                gnss: a
                    .gnss
                    .or_else(|| file.as_ref().and_then(|c| c.gnss.clone())),
                links,
                state_dir: a
                    .state_dir
                    .or_else(|| file.as_ref().and_then(|c| c.state_dir.clone()))
                    .unwrap_or_else(|| PathBuf::from("trikepilot-state").join("run")),
                home: a
                    .home
                    .or_else(|| file.as_ref().and_then(|c| c.home))
                    .unwrap_or_default(),
                tlog: a
                    .tlog
                    .or_else(|| file.as_ref().and_then(|c| c.tlog.clone())),
                pacing_log_s: a.pacing_log,
            };
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()?;
            rt.block_on(trikepilot::app::run::run(opts))?;
        }
        Command::SimBoard(a) => {
            use trikepilot::app::board_sim::{self, BoardSimOptions, Window};
            if !a.pty {
                bail!("sim-board: only --pty is supported");
            }
            let p = load_params(a.params.as_ref())?;
            let opts = BoardSimOptions {
                instance: a.instance,
                drop: a.drop,
                corrupt: a.corrupt,
                stall: Window {
                    after_s: a.stall_after,
                    for_s: a.stall_for,
                },
                disconnect: Window {
                    after_s: a.disconnect_after,
                    for_s: a.disconnect_for,
                },
                symlink: a.symlink,
                gnss: a.gnss_pty.then(|| board_sim::BoardGnss {
                    receiver: trikepilot::sim::gnss_receiver::SimReceiverConfig {
                        protocol: a.gnss_protocol,
                        baud: a.gnss_baud,
                        seed: 0x6e55 ^ u64::from(a.instance),
                        ..Default::default()
                    },
                    home: a.home.unwrap_or_default().point,
                    symlink: a.gnss_symlink,
                }),
                start_heading_rad: a.home.unwrap_or_default().heading_deg.to_radians(),
            };
            board_sim::run(&opts, &p, &mut std::io::stdout())?;
        }
        Command::SimGnss(a) => {
            use trikepilot::app::gnss_sim::{self, GnssSimOptions};
            if !a.pty {
                bail!("sim-gnss: only --pty is supported");
            }
            let opts = GnssSimOptions {
                receiver: a.receiver.config(1),
                home: a.home.unwrap_or_default().point,
                speed_mps: a.speed,
                course_deg: a.course,
                symlink: a.symlink,
            };
            gnss_sim::run(&opts, &mut std::io::stdout())?;
        }
        Command::Sim(SimCommand::Mission(a)) => {
            let p = load_params(a.params.as_ref())?;
            let (items, mut fence) = if a.file.extension().is_some_and(|e| e == "plan") {
                let imported = read_plan(&a.file)?;
                (imported.items, imported.fence)
            } else {
                (read_mission(&a.file)?, Vec::new())
            };
            if let Some(f) = &a.fence {
                fence = read_list(f)?;
            }
            let r = scenario::run_mission_fenced(&p, items, fence, a.max_time)?;
            if let Some(path) = &a.plot {
                let title = format!("{}: truth, estimate and GNSS fixes", a.file.display());
                trikepilot::app::plot::plot_track_svg(path, &r.track, &title)
                    .map_err(|e| anyhow::anyhow!("plotting {}: {e}", path.display()))?;
            }
            if a.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print!(
                    "{}",
                    trikepilot::sweep::replay::mission_text(&a.file.display().to_string(), &r)
                );
            }
        }
        Command::Sweep(a) => sweep_command(a)?,
        Command::Sim(SimCommand::Experiment(a)) => {
            trikepilot::ident::cli::experiment(&a, load_rig_params(a.params.as_ref())?)?
        }
        Command::Identify(a) => trikepilot::ident::cli::identify(&a)?,
        Command::Linearity(a) => trikepilot::ident::cli::linearity(&a)?,
        Command::Tune(a) => trikepilot::ident::cli::tune(&a)?,
        Command::Log(LogCommand::Export { file, csv: _, out }) => {
            let text = trikepilot::io::looplog::export_csv(&file)?;
            match out {
                Some(o) => {
                    std::fs::write(&o, text).with_context(|| format!("writing {}", o.display()))?
                }
                None => {
                    use std::io::Write;
                    if let Err(e) = std::io::stdout().lock().write_all(text.as_bytes()) {
                        if e.kind() != std::io::ErrorKind::BrokenPipe {
                            return Err(e.into());
                        }
                    }
                }
            }
        }
        Command::Mission(MissionCommand::Check {
            file,
            fence,
            margin,
            no_route,
        }) => {
            let items = read_mission(&file)?;
            if let Some(leg) = trikepilot::mission::leg_near_pole(&items) {
                bail!("{}: {leg}; AUTO refuses this mission", file.display());
            }
            if let Some(f) = &fence {
                check_against_fence(&items, f, margin, !no_route)?;
            }
            println!(
                "{}: {} item(s) after home, all valid",
                file.display(),
                items.len().saturating_sub(1)
            );
            for w in trikepilot::mission::mission_warnings(&items) {
                println!("warning: {w}");
            }
        }
        Command::Mission(MissionCommand::Export {
            file,
            fence,
            rally,
            output,
        }) => {
            let items = read_mission(&file)?;
            let fence = fence
                .as_deref()
                .map(read_list)
                .transpose()?
                .unwrap_or_default();
            let rally = rally
                .as_deref()
                .map(read_list)
                .transpose()?
                .unwrap_or_default();
            let plan = trikepilot::mission::plan::render(&items, &fence, &rally);
            write_or_print(output.as_ref(), &plan)?;
        }
        Command::Mission(MissionCommand::Import {
            file,
            output,
            fence,
            rally,
        }) => {
            let imported = read_plan(&file)?;
            for (list, path, what, flag) in [
                (&imported.fence, &fence, "geofence item(s)", "--fence"),
                (&imported.rally, &rally, "rally point(s)", "--rally"),
            ] {
                match path {
                    Some(p) => {
                        let text = trikepilot::mission::wpl::render_list(list);
                        std::fs::write(p, text)
                            .with_context(|| format!("writing {}", p.display()))?;
                        eprintln!(
                            "{}: {} {what} written to {}",
                            file.display(),
                            list.len(),
                            p.display()
                        );
                    }
                    None if !list.is_empty() => eprintln!(
                        "{}: warning: {} {what} not written (give {flag} FILE)",
                        file.display(),
                        list.len()
                    ),
                    None => {}
                }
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
            let text = read_param_file(&file)?;
            let (entries, errors) = params::file::parse(&text, false);
            for e in &errors {
                println!("{}: {e}", file.display());
            }
            if !errors.is_empty() {
                bail!("{}: {}", file.display(), count_errors(&errors));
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
