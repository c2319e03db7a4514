//! The simulator's shipped worlds, compiled from the same `params/sim-*.parm`
//! files users load, so a test that asks for "the perfect world" gets exactly
//! what `--params params/sim-ideal.parm` gives.
//!
//! The parameter defaults are the RTK world (a typical outdoor rover); the
//! paper's loops are measured in the ideal world, where the only thing
//! between command and speed is the identified plant.

use super::{file::ParmLineError, ParamStore};

/// One of the shipped simulator worlds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum World {
    /// No slip, equal wheels, flat ground, no GNSS; wheel odometry alone.
    Ideal,
    /// Slip, wheel mismatch, undulation and an RTK-fixed receiver (the defaults).
    Rtk,
    /// The same ground with a plain 3D-fix receiver (σ 1.5 m).
    Gnss,
}

impl World {
    /// The world's parameter file as shipped.
    pub fn parm_text(self) -> &'static str {
        match self {
            World::Ideal => include_str!("../../params/sim-ideal.parm"),
            World::Rtk => include_str!("../../params/sim-rtk.parm"),
            World::Gnss => include_str!("../../params/sim-gnss.parm"),
        }
    }

    /// Apply the world on top of `store`; the shipped files have no errors
    /// (tests/shipped_files.rs), so any returned here are a packaging defect.
    pub fn apply(self, store: &mut ParamStore) -> Vec<ParmLineError> {
        store.apply_text(self.parm_text())
    }

    /// The defaults with this world applied.
    pub fn params(self) -> ParamStore {
        let mut store = ParamStore::new();
        let _ = self.apply(&mut store);
        store
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::P;

    /// What makes a world: the ground's errors, the receiver, the estimator.
    const WORLD_PARAMS: &[P] = &[
        P::SIM_SLIP,
        P::SIM_SLIP_PATCH,
        P::SIM_SLIP_LAT,
        P::SIM_WHL_R_ERR,
        P::SIM_UNDUL_V,
        P::SIM_GPS_TYPE,
        P::EK3_ENABLE,
    ];

    #[test]
    fn the_defaults_are_the_rtk_world() {
        let defaults = ParamStore::new();
        let rtk = World::Rtk.params();
        let more = [P::SIM_GPS_NOISE, P::SIM_GPS_BIAS, P::SIM_GPS_LAG];
        for &p in WORLD_PARAMS.iter().chain(&more) {
            assert_eq!(defaults.get(p), rtk.get(p), "{p:?}");
        }
        assert!(World::Rtk.apply(&mut ParamStore::new()).is_empty());
    }

    #[test]
    fn the_ideal_world_has_no_errors() {
        let ideal = World::Ideal.params();
        for &p in WORLD_PARAMS {
            assert_eq!(ideal.get(p), 0.0, "{p:?}");
        }
    }
}
