//! Why the vehicle will not arm or do what it was asked, as types. The
//! vehicle decides on these; the text the operator reads is their
//! `Display`, produced where it leaves for a ground station. The texts are
//! part of the interface (ground stations and tests match on them), so a
//! change to one here is a change visible over MAVLink.

use super::autopilot::Severity;
use super::modes::Mode;

/// A reason arming would be refused now (`Autopilot::prearm_failures`).
/// Its text follows "PreArm: ".
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrearmFailure {
    /// The board link reports a problem (its own words, or "unhealthy").
    #[error("motor board {}", match .problem { Some(p) => p.to_string(), None => "unhealthy".into() })]
    BoardUnhealthy {
        problem: Option<crate::board::link::LinkProblem>,
    },
    #[error("motor board not connected or unhealthy")]
    BoardNotConnected,
    #[error("motor board counts {board_cpr} per revolution but ENC_CPR is {param_cpr}")]
    EncoderCprMismatch { board_cpr: u16, param_cpr: f64 },
    #[error("STR_MAX_DEG beyond the mechanical stop STR_STOP_DEG")]
    SteeringBeyondStop,
    #[error("velocity loop has neither feed-forward nor feedback")]
    VelocityLoopOpen,
    #[error("curvature loop has neither feed-forward nor feedback")]
    CurvatureLoopOpen,
    /// With the Smith predictor on, VEL_SPEED_MAX must be reachable inside
    /// the motor's linear range.
    #[error("VEL_SPEED_MAX needs {needed_v:.1} V, above VEL_LIN_MAX_V {top_v:.1} V (VEL_SMITH 1)")]
    TopSpeedOutsideLinearRange { needed_v: f64, top_v: f64 },
    #[error("steering loop has no gain")]
    SteeringNoGain,
    #[error("home not set")]
    NoHome,
    /// The state store cannot save (the runtime's words).
    #[error("{0}")]
    StateNotSaved(String),
    #[error("encoder fault")]
    EncoderFault,
    #[error("battery critical")]
    BatteryCritical,
    /// Outside an inclusion zone (or the circle around home), or inside an
    /// exclusion zone.
    #[error("vehicle outside fence ({})", .boundary.where_text(*.room_m))]
    OutsideFence {
        boundary: super::failsafe::FenceBoundary,
        room_m: f64,
    },
    /// Closer to a boundary than `FENCE_MARGIN`: it would breach at once.
    #[error("vehicle within {room_m:.1} m of the {}, FENCE_MARGIN {margin_m:.1} m", .boundary.zone_name())]
    NearFence {
        boundary: super::failsafe::FenceBoundary,
        room_m: f64,
        margin_m: f64,
    },
    #[error("AUTO with no mission")]
    AutoWithoutMission,
    #[error("{0}")]
    Estimate(EstimateProblem),
    #[error("GPS_TYPE {0} is not supported (0, 1, 2, 5 or 14)")]
    GpsTypeUnsupported(i64),
}

/// Why the position estimate cannot be navigated on (GNSS fusion on).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EstimateProblem {
    #[error("no GNSS (EK3_ENABLE 1 needs a receiver)")]
    NoGnss,
    #[error("GNSS has no 3D fix")]
    No3dFix,
    #[error("position estimate not aligned to GNSS yet")]
    NotAligned,
    #[error("position estimate not usable (error {pos_sd_m:.1} m)")]
    NotUsable { pos_sd_m: f64 },
}

/// Why a mode cannot be entered.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ModeBlock {
    #[error("{0}")]
    Estimate(EstimateProblem),
    #[error("no mission")]
    NoMission,
    #[error("home not set")]
    NoHome,
    /// The mission passes too close to a pole to be driven in the local plane.
    #[error("{0}")]
    NearPole(crate::mission::PolarLeg),
    /// A leg of the mission comes too close to a fence boundary.
    #[error("{0}")]
    Fence(LegConflict),
    #[error("no usable path back (recorded from arming; SRTL_POINTS full or 0)")]
    NoSmartRtlPath,
}

/// A leg (to mission item `seq`, or to a GUIDED target) that crosses a
/// fence boundary or comes closer to it than `FENCE_MARGIN`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegConflict {
    /// Mission item the leg leads to (`None`: a GUIDED target).
    pub seq: Option<usize>,
    /// Least room along the leg (m; 0: it meets the boundary).
    pub room_m: f64,
    pub margin_m: f64,
    pub boundary: super::failsafe::FenceBoundary,
}

impl std::fmt::Display for LegConflict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} {}{}",
            self.leg_name(),
            self.crossing_text(),
            self.boundary.zone_name()
        )
    }
}

impl LegConflict {
    fn leg_name(&self) -> String {
        match self.seq {
            Some(seq) => format!("the leg to item {seq}"),
            None => "the way there".into(),
        }
    }

    fn crossing_text(&self) -> String {
        if self.room_m <= 0.0 {
            "crosses the ".into()
        } else {
            format!(
                "comes within {:.1} m (FENCE_MARGIN {:.1} m) of the ",
                self.room_m, self.margin_m
            )
        }
    }
}

/// Why an open-loop experiment cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExperimentBlock {
    #[error("not armed")]
    NotArmed,
    #[error("motor board not healthy")]
    BoardUnhealthy,
    /// The specification does not fit.
    #[error("{0}")]
    Spec(super::experiment::SpecProblem),
}

/// Why the vehicle refused an operation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RefusalReason {
    #[error("PreArm: {0}")]
    PreArm(PrearmFailure),
    #[error("Mode change to {} refused: {why}", .mode.name())]
    ModeChange { mode: Mode, why: ModeBlock },
    #[error("Experiment refused: {0}")]
    Experiment(ExperimentBlock),
    #[error("Set current refused: no mission item {seq}")]
    NoMissionItem { seq: usize },
    #[error("Mission start refused: no mission")]
    MissionStartWithoutMission,
    #[error("Guided target refused: invalid position")]
    GuidedInvalidPosition,
    #[error("Guided target refused: not in GUIDED")]
    NotGuided,
    #[error("Guided target refused: {0}")]
    GuidedFence(LegConflict),
    #[error("Mission refused: {0}")]
    MissionFence(LegConflict),
    /// An uploaded fence or rally list has an item that cannot be used.
    #[error("{} item {} refused: {}", if *.rally { "Rally" } else { "Fence" }, .error.item, .error.problem)]
    FenceItem {
        rally: bool,
        error: crate::mission::fence::FenceError,
    },
    #[error("Guided velocity refused: not a number")]
    GuidedVelocityNotANumber,
    #[error("Reposition refused: not in GUIDED")]
    RepositionNotGuided,
    #[error("Reposition refused: invalid position")]
    RepositionInvalidPosition,
    #[error("Change speed refused: {speed_mps} is not a valid speed")]
    InvalidSpeed { speed_mps: f64 },
    #[error("Set home refused: invalid position")]
    InvalidHome,
    /// A parameter a command sets refused the value.
    #[error("{name} refused: {why}")]
    ParamRefused {
        name: &'static str,
        why: crate::params::file::ValueError,
    },
    /// A parameter set (PARAM_SET) refused the value; the value is kept.
    #[error("{0}")]
    ParamValue(ParamValueRefused),
}

/// A value the parameter store would not take, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamValueRefused {
    pub index: usize,
    pub value: f64,
    pub why: crate::params::file::ValueError,
}

impl std::fmt::Display for ParamValueRefused {
    /// The value as it travelled (PARAM_SET carries a float32), so the
    /// operator reads back what was typed.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use crate::params::file::ValueError;
        let name = crate::params::TABLE.get(self.index).map_or("?", |d| d.name);
        let value = self.value as f32;
        match self.why {
            ValueError::OutOfRange { min, max } => {
                write!(f, "Param {name} = {value} refused: outside [{min}, {max}]")
            }
            why => write!(f, "Param {name} = {value} refused: {why}"),
        }
    }
}

impl RefusalReason {
    /// How loudly the operator is told: a failed pre-arm check is critical.
    pub fn severity(&self) -> Severity {
        match self {
            RefusalReason::PreArm(_) => Severity::Critical,
            _ => Severity::Warning,
        }
    }
}

/// A refusal: its typed reason; the operator's text is its `Display`.
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal(RefusalReason);

impl Refusal {
    pub fn reason(&self) -> &RefusalReason {
        &self.0
    }

    pub fn severity(&self) -> Severity {
        self.0.severity()
    }
}

impl From<RefusalReason> for Refusal {
    fn from(reason: RefusalReason) -> Self {
        Refusal(reason)
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.0.fmt(f)
    }
}

impl std::error::Error for Refusal {}

#[cfg(test)]
mod tests {
    use super::*;

    /// The texts ground stations and the end-to-end tests match on.
    #[test]
    fn texts_are_the_ones_ground_stations_see() {
        let cases: Vec<(String, &str)> = vec![
            (
                RefusalReason::PreArm(PrearmFailure::BoardUnhealthy {
                    problem: Some(crate::board::link::LinkProblem::Lost(
                        crate::board::link::LostReason::TelemetryStale,
                    )),
                })
                .to_string(),
                "PreArm: motor board lost: telemetry stale",
            ),
            (
                PrearmFailure::BoardUnhealthy { problem: None }.to_string(),
                "motor board unhealthy",
            ),
            (
                PrearmFailure::BoardNotConnected.to_string(),
                "motor board not connected or unhealthy",
            ),
            (
                PrearmFailure::EncoderCprMismatch {
                    board_cpr: 1024,
                    param_cpr: 4096.0,
                }
                .to_string(),
                "motor board counts 1024 per revolution but ENC_CPR is 4096",
            ),
            (
                PrearmFailure::TopSpeedOutsideLinearRange {
                    needed_v: 21.0,
                    top_v: 18.0,
                }
                .to_string(),
                "VEL_SPEED_MAX needs 21.0 V, above VEL_LIN_MAX_V 18.0 V (VEL_SMITH 1)",
            ),
            (
                PrearmFailure::OutsideFence {
                    boundary: super::super::failsafe::FenceBoundary::HomeCircle {
                        distance_m: 50.04,
                        radius_m: 10.0,
                    },
                    room_m: -40.04,
                }
                .to_string(),
                "vehicle outside fence (50.0 m from home, FENCE_RADIUS 10.0 m)",
            ),
            (
                PrearmFailure::OutsideFence {
                    boundary: super::super::failsafe::FenceBoundary::Zone {
                        item: 4,
                        inclusion: false,
                        polygon: true,
                    },
                    room_m: -3.0,
                }
                .to_string(),
                "vehicle outside fence (3.0 m inside the exclusion polygon (fence item 4))",
            ),
            (
                RefusalReason::MissionFence(LegConflict {
                    seq: Some(3),
                    room_m: 0.0,
                    margin_m: 2.0,
                    boundary: super::super::failsafe::FenceBoundary::Zone {
                        item: 4,
                        inclusion: false,
                        polygon: true,
                    },
                })
                .to_string(),
                "Mission refused: the leg to item 3 crosses the exclusion polygon (fence item 4)",
            ),
            (
                RefusalReason::GuidedFence(LegConflict {
                    seq: None,
                    room_m: 1.25,
                    margin_m: 2.0,
                    boundary: super::super::failsafe::FenceBoundary::Zone {
                        item: 0,
                        inclusion: true,
                        polygon: true,
                    },
                })
                .to_string(),
                "Guided target refused: the way there comes within 1.2 m (FENCE_MARGIN 2.0 m) \
                 of the inclusion polygon (fence item 0)",
            ),
            (
                PrearmFailure::Estimate(EstimateProblem::NotUsable { pos_sd_m: 3.26 }).to_string(),
                "position estimate not usable (error 3.3 m)",
            ),
            // A PARAM_SET's value reads as the float32 that travelled, not
            // as its f64 widening (25.1f32 is 25.100000381469727).
            (
                RefusalReason::ParamValue(ParamValueRefused {
                    index: crate::params::P::VEL_KP as usize,
                    value: f64::from(25.1f32),
                    why: crate::params::file::ValueError::OutOfRange {
                        min: 0.0,
                        max: 20.0,
                    },
                })
                .to_string(),
                "Param VEL_KP = 25.1 refused: outside [0, 20]",
            ),
            (
                RefusalReason::ParamValue(ParamValueRefused {
                    index: crate::params::P::GPS_TYPE as usize,
                    value: 1.5,
                    why: crate::params::file::ValueError::NotInteger,
                })
                .to_string(),
                "Param GPS_TYPE = 1.5 refused: value must be an integer",
            ),
            (
                PrearmFailure::GpsTypeUnsupported(9).to_string(),
                "GPS_TYPE 9 is not supported (0, 1, 2, 5 or 14)",
            ),
            (
                RefusalReason::ModeChange {
                    mode: Mode::Auto,
                    why: ModeBlock::NoMission,
                }
                .to_string(),
                "Mode change to AUTO refused: no mission",
            ),
            (
                RefusalReason::ModeChange {
                    mode: Mode::Rtl,
                    why: ModeBlock::Estimate(EstimateProblem::NoGnss),
                }
                .to_string(),
                "Mode change to RTL refused: no GNSS (EK3_ENABLE 1 needs a receiver)",
            ),
            (
                RefusalReason::Experiment(ExperimentBlock::NotArmed).to_string(),
                "Experiment refused: not armed",
            ),
            (
                RefusalReason::NoMissionItem { seq: 7 }.to_string(),
                "Set current refused: no mission item 7",
            ),
            (
                RefusalReason::InvalidSpeed {
                    speed_mps: f64::NAN,
                }
                .to_string(),
                "Change speed refused: NaN is not a valid speed",
            ),
        ];
        for (got, want) in cases {
            assert_eq!(got, want);
        }
    }

    #[test]
    fn a_refusal_carries_its_reason_and_its_text() {
        let r = Refusal::from(RefusalReason::PreArm(PrearmFailure::NoHome));
        assert_eq!(r.to_string(), "PreArm: home not set");
        assert_eq!(r.to_string(), r.reason().to_string());
        assert_eq!(r.severity(), Severity::Critical);
        assert!(matches!(
            r.reason(),
            RefusalReason::PreArm(PrearmFailure::NoHome)
        ));
        let r = Refusal::from(RefusalReason::NotGuided);
        assert_eq!(r.severity(), Severity::Warning);
    }
}
