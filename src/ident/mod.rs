//! The paper's modelling pipeline as tools: open-loop experiments on the
//! simulator, a CSV experiment log, continuous-time identification with
//! delay (simplified refined instrumental variables, SRIVC), the Fourier
//! linearity check, a Smith-predictor design around the identified model
//! and gain scheduling over the motor's operating range.
//!
//! Everything here is pure and deterministic: data in, numbers out. Bad
//! input files end in an [`IdentError`] (with the line number where there is
//! one); nothing panics on outside data.

pub mod checks;
pub mod cli;
pub mod experiment;
pub mod figures;
pub mod linearity;
pub mod log;
pub mod model;
pub mod parallel;
pub mod plot;
pub mod schedule;
pub mod smith;
pub mod srivc;

use thiserror::Error;

pub use experiment::{run_experiment, Excitation, ExperimentOptions, SpeedSource};
pub use log::{ExperimentLog, LogRow};
pub use model::ModelFile;
pub use srivc::{identify, IdentOptions, IdentReport};

/// Errors of the identification tools.
#[derive(Debug, Error)]
pub enum IdentError {
    #[error("line {line}: {msg}")]
    Parse { line: usize, msg: String },
    #[error("log: {0}")]
    Log(String),
    #[error("invalid option: {0}")]
    Invalid(String),
    #[error("identification failed: {0}")]
    Failed(String),
    #[error("plot: {0}")]
    Plot(String),
    #[error("model file: {0}")]
    Model(String),
    #[error("simulator: {0}")]
    Sim(#[from] crate::control::lti::LtiError),
    #[error("design: {0}")]
    Design(#[from] crate::control::design::DesignError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}
