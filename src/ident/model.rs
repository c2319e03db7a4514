//! The identified-model file (JSON): what `identify --out` writes and what
//! `design --model`, `tune` and the Smith-predictor design read.
//!
//! ```json
//! {"format":"trikepilot-model","version":1,
//!  "num":[0.2357,0.66],"den":[1.0,5.44,2.2],"delay_s":0.3,
//!  "dc_gain":0.3,"zeros":[2.8],"poles":[0.44,5.0],
//!  "fit_pct":97.1,"operating_point_v":11.0,"operating_speed_mps":1.0,"sample_s":0.05}
//! ```
//!
//! `num`/`den` (highest power first) and `delay_s` define the model; the
//! factored form (`dc_gain`, `zeros`, `poles` — the positive numbers z, p of
//! the factors (s+z), (s+p), real roots only) is informative and checked
//! against them when present.

use super::IdentError;
use crate::control::lti::TransferFunction;
use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const MODEL_FORMAT: &str = "trikepilot-model";
pub const MODEL_VERSION: u32 = 1;

/// A complex root `re ± j·im` of a model polynomial, given as the factor
/// `(s + re)² + im²` (i.e. `re` is the real part's negative).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ComplexPair {
    pub re: f64,
    pub im: f64,
}

/// The model file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    pub format: String,
    pub version: u32,
    pub num: Vec<f64>,
    pub den: Vec<f64>,
    pub delay_s: f64,
    #[serde(default)]
    pub dc_gain: Option<f64>,
    /// Real zeros z of the factors (s+z).
    #[serde(default)]
    pub zeros: Vec<f64>,
    /// Real poles p of the factors (s+p).
    #[serde(default)]
    pub poles: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub complex_zeros: Vec<ComplexPair>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub complex_poles: Vec<ComplexPair>,
    #[serde(default)]
    pub fit_pct: Option<f64>,
    #[serde(default)]
    pub operating_point_v: Option<f64>,
    #[serde(default)]
    pub operating_speed_mps: Option<f64>,
    #[serde(default)]
    pub sample_s: Option<f64>,
}

/// Roots of a polynomial (highest power first), from the companion matrix.
pub fn poly_roots(p: &[f64]) -> Vec<Complex<f64>> {
    let lead = match p.iter().position(|c| *c != 0.0) {
        Some(i) => i,
        None => return Vec::new(),
    };
    let p = &p[lead..];
    let n = p.len() - 1;
    if n == 0 {
        return Vec::new();
    }
    if n == 1 {
        return vec![Complex::new(-p[1] / p[0], 0.0)];
    }
    if n == 2 {
        let (a, b, c) = (p[0], p[1], p[2]);
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            // Numerically stable form.
            let sgn = if b >= 0.0 { 1.0 } else { -1.0 };
            let q = -0.5 * (b + sgn * disc.sqrt());
            let r1 = q / a;
            let r2 = if q != 0.0 { c / q } else { 0.0 };
            return vec![Complex::new(r1, 0.0), Complex::new(r2, 0.0)];
        }
        let re = -b / (2.0 * a);
        let im = (-disc).sqrt() / (2.0 * a);
        return vec![Complex::new(re, im.abs()), Complex::new(re, -im.abs())];
    }
    let mut m = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        m[(0, j)] = -p[j + 1] / p[0];
    }
    for i in 1..n {
        m[(i, i - 1)] = 1.0;
    }
    match nalgebra::linalg::Schur::try_new(m, f64::EPSILON, 100_000) {
        Some(s) => s.complex_eigenvalues().iter().copied().collect(),
        None => Vec::new(),
    }
}

/// Split roots into real factors (s+z) (z = −root) and complex pairs.
pub fn factor(p: &[f64]) -> (Vec<f64>, Vec<ComplexPair>) {
    let mut real = Vec::new();
    let mut pairs = Vec::new();
    for r in poly_roots(p) {
        if r.im.abs() <= 1e-9 * r.norm().max(1.0) {
            real.push(-r.re);
        } else if r.im > 0.0 {
            pairs.push(ComplexPair {
                re: -r.re,
                im: r.im,
            });
        }
    }
    real.sort_by(f64::total_cmp);
    (real, pairs)
}

impl ModelFile {
    /// From a transfer function (factored fields filled in).
    pub fn from_transfer_function(tf: &TransferFunction) -> Self {
        let (zeros, complex_zeros) = factor(&tf.num);
        let (poles, complex_poles) = factor(&tf.den);
        let dc = tf.dc_gain();
        ModelFile {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            num: tf.num.clone(),
            den: tf.den.clone(),
            delay_s: tf.delay_s,
            dc_gain: dc.is_finite().then_some(dc),
            zeros,
            poles,
            complex_zeros,
            complex_poles,
            fit_pct: None,
            operating_point_v: None,
            operating_speed_mps: None,
            sample_s: None,
        }
    }

    /// The model as a transfer function, after checking it.
    pub fn to_transfer_function(&self) -> Result<TransferFunction, IdentError> {
        if self.format != MODEL_FORMAT {
            return Err(IdentError::Model(format!(
                "format {:?} is not {MODEL_FORMAT:?}",
                self.format
            )));
        }
        if self.version != MODEL_VERSION {
            return Err(IdentError::Model(format!(
                "version {} is not supported (expected {MODEL_VERSION})",
                self.version
            )));
        }
        if self.num.is_empty() || self.den.is_empty() {
            return Err(IdentError::Model("num and den must not be empty".into()));
        }
        if self.num.iter().chain(&self.den).any(|c| !c.is_finite()) {
            return Err(IdentError::Model("coefficients must be finite".into()));
        }
        let lead_den = self.den.iter().position(|c| *c != 0.0);
        let Some(ld) = lead_den else {
            return Err(IdentError::Model("the denominator is zero".into()));
        };
        let ln = self
            .num
            .iter()
            .position(|c| *c != 0.0)
            .unwrap_or(self.num.len());
        let den_order = self.den.len() - 1 - ld;
        let num_order = (self.num.len() - ln).saturating_sub(1);
        if ln < self.num.len() && num_order > den_order {
            return Err(IdentError::Model(format!(
                "improper model: numerator order {num_order} > denominator order {den_order}"
            )));
        }
        if !(self.delay_s.is_finite() && self.delay_s >= 0.0 && self.delay_s <= 10.0) {
            return Err(IdentError::Model(format!(
                "delay_s must be in [0, 10] s, got {}",
                self.delay_s
            )));
        }
        let tf = TransferFunction {
            num: self.num.clone(),
            den: self.den.clone(),
            delay_s: self.delay_s,
        };
        if let Some(g) = self.dc_gain {
            let actual = tf.dc_gain();
            if g.is_finite() && actual.is_finite() && (g - actual).abs() > 1e-3 * g.abs().max(1e-9)
            {
                return Err(IdentError::Model(format!(
                    "dc_gain {g} disagrees with num/den (which give {actual})"
                )));
            }
        }
        Ok(tf)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".into())
    }

    pub fn from_json(text: &str) -> Result<Self, IdentError> {
        serde_json::from_str(text).map_err(|e| IdentError::Parse {
            line: e.line(),
            msg: e.to_string(),
        })
    }

    pub fn read(path: &Path) -> Result<Self, IdentError> {
        // Only a regular file of bounded size: a FIFO or /dev/zero is an
        // error at once, not a hang.
        let text = crate::io::state_file::read_state_file(
            path,
            crate::io::state_file::MAX_INPUT_FILE_BYTES,
        )
        .map_err(|e| IdentError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        Self::from_json(&text)
    }

    pub fn write(&self, path: &Path) -> Result<(), IdentError> {
        std::fs::write(path, self.to_json() + "\n").map_err(|e| IdentError::Io {
            path: path.display().to_string(),
            source: e,
        })
    }
}

impl ModelFile {
    /// The simulator parameters that reproduce this model: the SITL plant is
    /// `K (s+z)/((s+p₁)(s+p₂)) e^(−τs)` behind its static map, so only models
    /// with one real zero and two real poles (all positive) fit it.
    pub fn sim_params(&self) -> Result<Vec<(crate::params::P, f64)>, IdentError> {
        use crate::params::P;
        let tf = self.to_transfer_function()?;
        let (zeros, cz) = factor(&tf.num);
        let (poles, cp) = factor(&tf.den);
        if zeros.len() != 1 || poles.len() != 2 || !cz.is_empty() || !cp.is_empty() {
            return Err(IdentError::Model(format!(
                "the simulator takes one real zero and two real poles; this model has {} zero(s) and {} pole(s){}",
                zeros.len() + 2 * cz.len(),
                poles.len() + 2 * cp.len(),
                if cz.is_empty() && cp.is_empty() { "" } else { " (complex)" }
            )));
        }
        if zeros[0] <= 0.0 || poles.iter().any(|p| *p <= 0.0) {
            return Err(IdentError::Model(
                "the simulator takes only stable poles and a left-half-plane zero".into(),
            ));
        }
        let mut out = vec![
            (P::SIM_DC_GAIN, tf.dc_gain()),
            (P::SIM_ZERO, zeros[0]),
            (P::SIM_POLE1, poles[0]),
            (P::SIM_POLE2, poles[1]),
            (P::SIM_DELAY, tf.delay_s),
        ];
        if let Some(v) = self.operating_point_v {
            out.push((P::SIM_OP_V, v));
        }
        if let Some(v) = self.operating_speed_mps {
            out.push((P::SIM_OP_SPEED, v));
        }
        Ok(out)
    }

    /// Set the simulator parameters of [`Self::sim_params`] in `store`.
    pub fn apply_to_sim(&self, store: &mut crate::params::ParamStore) -> Result<(), IdentError> {
        for (p, v) in self.sim_params()? {
            store
                .set(p, v)
                .map_err(|e| IdentError::Model(format!("{} = {v}: {e}", p.def().name)))?;
        }
        Ok(())
    }
}

/// Read a model file and return its transfer function (for `design --model`).
pub fn plant_from_model_file(path: &Path) -> Result<TransferFunction, IdentError> {
    ModelFile::read(path)?.to_transfer_function()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_paper_plant() {
        let tf = TransferFunction::paper_velocity_plant(0.3);
        let m = ModelFile::from_transfer_function(&tf);
        assert!((m.zeros[0] - 2.8).abs() < 1e-9);
        assert!((m.poles[0] - 0.44).abs() < 1e-9 && (m.poles[1] - 5.0).abs() < 1e-9);
        assert!((m.dc_gain.unwrap() - 0.3).abs() < 1e-12);
        let back = ModelFile::from_json(&m.to_json()).unwrap();
        let t2 = back.to_transfer_function().unwrap();
        for (a, b) in t2
            .num
            .iter()
            .chain(&t2.den)
            .zip(tf.num.iter().chain(&tf.den))
        {
            assert!((a - b).abs() < 1e-12);
        }
        assert_eq!(t2.delay_s, tf.delay_s);
    }

    #[test]
    fn roots_of_higher_orders_and_complex_pairs() {
        // (s+1)(s+2)(s+3)
        let (r, c) = factor(&[1.0, 6.0, 11.0, 6.0]);
        assert!(c.is_empty());
        for (a, b) in r.iter().zip([1.0, 2.0, 3.0]) {
            assert!((a - b).abs() < 1e-9, "{r:?}");
        }
        // s² + 2s + 5 = (s+1)² + 2²
        let (r, c) = factor(&[1.0, 2.0, 5.0]);
        assert!(r.is_empty());
        assert!((c[0].re - 1.0).abs() < 1e-12 && (c[0].im - 2.0).abs() < 1e-12);
    }

    #[test]
    fn model_drives_the_simulator_parameters() {
        use crate::params::{ParamStore, P};
        let m = ModelFile::from_transfer_function(&TransferFunction::from_factors(
            0.2,
            &[3.0],
            &[0.5, 4.0],
            0.25,
        ));
        let mut p = ParamStore::new();
        m.apply_to_sim(&mut p).unwrap();
        assert!((p.get(P::SIM_DC_GAIN) - 0.2 * 3.0 / 2.0).abs() < 1e-6);
        assert!((p.get(P::SIM_ZERO) - 3.0).abs() < 1e-6);
        assert!((p.get(P::SIM_POLE1) - 0.5).abs() < 1e-6);
        assert!((p.get(P::SIM_POLE2) - 4.0).abs() < 1e-6);
        assert!((p.get(P::SIM_DELAY) - 0.25).abs() < 1e-6);
        let first_order = ModelFile::from_transfer_function(&TransferFunction::from_factors(
            1.0,
            &[],
            &[1.0],
            0.1,
        ));
        assert!(first_order.sim_params().is_err());
    }

    #[test]
    fn bad_model_files() {
        let good = ModelFile::from_transfer_function(&TransferFunction::paper_velocity_plant(0.3));
        let mut m = good.clone();
        m.den = vec![0.0, 0.0];
        assert!(m.to_transfer_function().is_err());
        let mut m = good.clone();
        m.num = vec![1.0, 2.0, 3.0, 4.0];
        assert!(m.to_transfer_function().is_err());
        let mut m = good.clone();
        m.delay_s = -1.0;
        assert!(m.to_transfer_function().is_err());
        let mut m = good.clone();
        m.dc_gain = Some(7.0);
        assert!(m.to_transfer_function().is_err());
        let mut m = good;
        m.format = "other".into();
        assert!(m.to_transfer_function().is_err());
        match ModelFile::from_json("{\n\"format\": 3\n}") {
            Err(IdentError::Parse { line, .. }) => assert_eq!(line, 2),
            other => panic!("{other:?}"),
        }
    }
}
