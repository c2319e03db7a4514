//! What the vehicle tells the operator, as typed events. The core queues
//! [`Announcement`]s; the MAVLink layer turns each into a STATUSTEXT at the
//! edge, with [`Announcement::severity`] and its `Display` text.

use super::autopilot::Severity;
use super::experiment::ExperimentSpec;
use super::failsafe::{Kind as FailsafeKind, Reason as FailsafeReason};
use super::modes::Mode;
use super::refusal::{PrearmFailure, Refusal, RefusalReason};
use std::fmt;

/// A state file the vehicle keeps across restarts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StateFile {
    Params,
    Mission,
    Signing,
    Fence,
    Rally,
}

impl StateFile {
    /// The file's name in the state directory.
    pub fn file_name(self) -> &'static str {
        match self {
            StateFile::Params => "params.parm",
            StateFile::Mission => "mission.waypoints",
            StateFile::Signing => "signing.key",
            StateFile::Fence => "fence.waypoints",
            StateFile::Rally => "rally.waypoints",
        }
    }
}

/// Something the vehicle announces to the operator.
#[derive(Debug, Clone, PartialEq)]
pub enum Announcement {
    /// The motor board (re)connected; its identity as the board reported
    /// it (`None`: unknown).
    BoardConnected(Option<crate::board::link::BoardInfo>),
    /// The GNSS receiver has a fix again (MAVLink fix type).
    GnssFix {
        fix_type: u8,
    },
    /// The GNSS receiver link is unhealthy; the driver's reason, if any.
    GnssProblem(Option<crate::gnss::GnssProblem>),
    Armed,
    Disarmed,
    ModeChanged(Mode),
    /// An operation was refused.
    Refused(Refusal),
    /// The operator asked for the pre-arm checks and every one passed.
    PrearmPassed,
    /// The operator asked for the pre-arm checks and this one failed.
    PrearmFailed(PrearmFailure),
    ExperimentStarted(ExperimentSpec),
    /// Stopped by a mode change, a disarm or an unhealthy board.
    ExperimentStopped,
    /// The measured speed went above `EXP_SPEED_MAX`.
    ExperimentAborted {
        speed_mps: f64,
        limit_mps: f64,
    },
    ExperimentComplete,
    SpeedSet {
        speed_mps: f64,
    },
    HomeSet,
    FenceSet {
        enabled: bool,
    },
    /// SmartRTL's path filled its buffer even simplified: SmartRTL is
    /// unavailable until the next arming.
    SmartRtlDeactivated {
        points: usize,
    },
    /// RTL drives to rally point `rally_point` (index in the rally list;
    /// `None`: home), `distance_m` away.
    ReturnTarget {
        rally_point: Option<usize>,
        distance_m: f64,
    },
    Failsafe {
        kind: FailsafeKind,
        reason: FailsafeReason,
    },
    FailsafeCleared(FailsafeKind),
    /// The mode a failsafe had stopped goes on (FS_EKF_ACTION 3).
    Resumed(Mode),
    WaypointReached(usize),
    /// Counted as reached on crossing the line through it, this far away.
    WaypointPassed {
        seq: usize,
        miss_m: f64,
    },
    MissionComplete,
    /// AUTO left the mission corridor on the leg to `seq`, at `at`; what it
    /// does about it.
    LeftCorridor {
        seq: usize,
        breach: crate::navigation::corridor::CorridorBreach,
        at: crate::navigation::geo::GeoPoint,
        action: super::config::CorridorAction,
    },
    /// Loading the stored state found a problem (the loader's words).
    StateLoadProblem(String),
    /// The stored fence (or rally list) no longer checks: the vehicle
    /// starts without it.
    StoredListRefused {
        rally: bool,
        error: crate::mission::fence::FenceError,
    },
    /// A state file that could not be saved is saved again.
    StateSaved(StateFile),
    /// A state file could not be saved (the writer's error).
    StateNotSaved {
        file: StateFile,
        why: String,
    },
    /// GNSS positions refused for `EK_RESET_TIME` were taken: the
    /// estimate was reset onto them, moving this far (a receiver's
    /// reference moved, or the estimate had drifted).
    EstimateReset {
        moved_m: f64,
    },
    /// The receiver's latency as the estimator measured it, and what the
    /// driver assumed (`GPS_DELAY_MS` or the protocol's).
    GnssDelayMeasured {
        delay_ms: f64,
        assumed_ms: f64,
    },
}

impl Announcement {
    pub fn severity(&self) -> Severity {
        use Announcement as A;
        match self {
            A::Refused(r) => r.severity(),
            // As loud as the refused arming it predicts.
            A::PrearmFailed(f) => RefusalReason::PreArm(f.clone()).severity(),
            A::GnssProblem(_)
            | A::ExperimentAborted { .. }
            | A::Failsafe { .. }
            | A::LeftCorridor { .. }
            | A::StateLoadProblem(_)
            | A::StoredListRefused { .. }
            | A::StateNotSaved { .. } => Severity::Critical,
            A::ExperimentStopped
            | A::WaypointPassed { .. }
            | A::EstimateReset { .. }
            | A::SmartRtlDeactivated { .. } => Severity::Warning,
            A::GnssDelayMeasured { .. } => Severity::Info,
            A::StateSaved(_) => Severity::Notice,
            A::BoardConnected(_)
            | A::GnssFix { .. }
            | A::Armed
            | A::Disarmed
            | A::ModeChanged(_)
            | A::PrearmPassed
            | A::ExperimentStarted(_)
            | A::ExperimentComplete
            | A::SpeedSet { .. }
            | A::HomeSet
            | A::FenceSet { .. }
            | A::ReturnTarget { .. }
            | A::FailsafeCleared(_)
            | A::Resumed(_)
            | A::WaypointReached(_)
            | A::MissionComplete => Severity::Info,
        }
    }
}

impl fmt::Display for Announcement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use Announcement as A;
        match self {
            A::BoardConnected(Some(info)) => write!(f, "Motor board connected: {info}"),
            A::BoardConnected(None) => f.write_str("Motor board connected: unknown board"),
            A::GnssFix { fix_type } => write!(f, "GNSS: fix (type {fix_type})"),
            A::GnssProblem(Some(why)) => write!(f, "{why}"),
            A::GnssProblem(None) => f.write_str("GNSS: unhealthy"),
            A::Armed => f.write_str("Arming motors"),
            A::Disarmed => f.write_str("Disarming motors"),
            A::ModeChanged(mode) => write!(f, "Mode {}", mode.name()),
            A::Refused(r) => r.fmt(f),
            A::PrearmPassed => f.write_str("PreArm: all checks passed"),
            A::PrearmFailed(failure) => write!(f, "PreArm: {failure}"),
            A::ExperimentStarted(spec) => write!(
                f,
                "Experiment: {} {:.2} V around {:.2} V, {:.1} s settle + {:.1} s",
                spec.kind.name(),
                spec.amplitude_v,
                spec.operating_v,
                spec.settle_s,
                spec.duration_s
            ),
            A::ExperimentStopped => f.write_str("Experiment stopped"),
            A::ExperimentAborted {
                speed_mps,
                limit_mps,
            } => write!(
                f,
                "Experiment aborted: speed {speed_mps:.2} m/s above EXP_SPEED_MAX {limit_mps:.2}"
            ),
            A::ExperimentComplete => f.write_str("Experiment complete"),
            A::SpeedSet { speed_mps } => write!(f, "Speed set to {speed_mps:.2} m/s"),
            A::HomeSet => f.write_str("Home position set"),
            A::FenceSet { enabled: true } => f.write_str("Fence enabled"),
            A::FenceSet { enabled: false } => f.write_str("Fence disabled"),
            A::SmartRtlDeactivated { points } => write!(
                f,
                "SmartRTL deactivated: path full ({points} points, SRTL_POINTS)"
            ),
            A::ReturnTarget {
                rally_point: Some(i),
                distance_m,
            } => write!(f, "RTL to rally point {i}, {distance_m:.0} m away"),
            A::ReturnTarget {
                rally_point: None,
                distance_m,
            } => write!(f, "RTL to home, {distance_m:.0} m away"),
            A::Failsafe { kind, reason } => write!(f, "Failsafe: {}: {reason}", kind.name()),
            A::FailsafeCleared(kind) => write!(f, "Failsafe cleared: {}", kind.name()),
            A::Resumed(mode) => write!(f, "Resuming {}", mode.name()),
            A::WaypointReached(n) => write!(f, "Reached waypoint #{n}"),
            A::WaypointPassed { seq, miss_m } => {
                write!(f, "Passed waypoint #{seq} {miss_m:.2} m away")
            }
            A::MissionComplete => f.write_str("Mission complete"),
            A::LeftCorridor {
                seq,
                breach,
                at,
                action,
            } => {
                use super::config::CorridorAction as C;
                let what = match action {
                    C::Report => "driving on",
                    C::Hold => "HOLD",
                    C::Rtl => "RTL",
                };
                write!(
                    f,
                    "Mission corridor: {breach} to #{seq} at {:.6},{:.6}: {what}",
                    at.lat_deg, at.lon_deg
                )
            }
            A::StateLoadProblem(why) => f.write_str(why),
            A::StoredListRefused { rally, error } => write!(
                f,
                "Stored {} refused: {error}; starting without {}",
                if *rally { "rally points" } else { "fence" },
                if *rally { "them" } else { "it" }
            ),
            A::StateSaved(file) => write!(f, "{} saved again", file.file_name()),
            A::StateNotSaved { file, why } => write!(f, "Cannot save {}: {why}", file.file_name()),
            A::EstimateReset { moved_m } => {
                write!(f, "EKF: position reset onto GNSS, moved {moved_m:.2} m")
            }
            A::GnssDelayMeasured {
                delay_ms,
                assumed_ms,
            } => write!(
                f,
                "EKF: GNSS delay measured {delay_ms:.0} ms (assumed {assumed_ms:.0} ms)"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::experiment::ExperimentKind;
    use Announcement as A;
    use Severity::*;

    /// One of each variant, with the severity and text ground stations
    /// (and the end-to-end tests) see.
    fn every_variant() -> Vec<(Announcement, Severity, &'static str)> {
        let spec = ExperimentSpec {
            kind: ExperimentKind::Step,
            amplitude_v: 2.0,
            frequency_hz: 0.0,
            duration_s: 3.0,
            operating_v: 6.0,
            offset_v: 0.0,
            settle_s: 1.5,
        };
        vec![
            (
                A::BoardConnected(Some(crate::board::link::BoardInfo {
                    board_id: 0x5154_0001,
                    firmware: crate::board::protocol::FirmwareVersion {
                        major: 1,
                        minor: 0,
                        patch: 0,
                    },
                    encoder_cpr: 1024,
                    capabilities: crate::board::protocol::Capabilities::empty(),
                    cmd_timeout_ms: 250,
                    telemetry_rate_hz: 50,
                    steer_limit_rad: 0.5,
                })),
                Info,
                "Motor board connected: id 0x51540001, fw 1.0.0",
            ),
            (
                A::BoardConnected(None),
                Info,
                "Motor board connected: unknown board",
            ),
            (A::GnssFix { fix_type: 3 }, Info, "GNSS: fix (type 3)"),
            (
                A::GnssProblem(Some(crate::gnss::GnssProblem::NoReceiver)),
                Critical,
                "GNSS: no receiver found",
            ),
            (A::GnssProblem(None), Critical, "GNSS: unhealthy"),
            (A::Armed, Info, "Arming motors"),
            (A::Disarmed, Info, "Disarming motors"),
            (A::ModeChanged(Mode::Guided), Info, "Mode GUIDED"),
            (A::Resumed(Mode::Auto), Info, "Resuming AUTO"),
            (
                A::Refused(RefusalReason::InvalidHome.into()),
                Warning,
                "Set home refused: invalid position",
            ),
            (
                A::Refused(RefusalReason::PreArm(PrearmFailure::NoHome).into()),
                Critical,
                "PreArm: home not set",
            ),
            (A::PrearmPassed, Info, "PreArm: all checks passed"),
            (
                A::PrearmFailed(PrearmFailure::BoardNotConnected),
                Critical,
                "PreArm: motor board not connected or unhealthy",
            ),
            (
                A::ExperimentStarted(spec),
                Info,
                "Experiment: step 2.00 V around 6.00 V, 1.5 s settle + 3.0 s",
            ),
            (A::ExperimentStopped, Warning, "Experiment stopped"),
            (
                A::ExperimentAborted {
                    speed_mps: 1.234,
                    limit_mps: 1.0,
                },
                Critical,
                "Experiment aborted: speed 1.23 m/s above EXP_SPEED_MAX 1.00",
            ),
            (A::ExperimentComplete, Info, "Experiment complete"),
            (
                A::SpeedSet { speed_mps: 1.5 },
                Info,
                "Speed set to 1.50 m/s",
            ),
            (A::HomeSet, Info, "Home position set"),
            (A::FenceSet { enabled: true }, Info, "Fence enabled"),
            (A::FenceSet { enabled: false }, Info, "Fence disabled"),
            (
                A::ReturnTarget {
                    rally_point: Some(1),
                    distance_m: 34.6,
                },
                Info,
                "RTL to rally point 1, 35 m away",
            ),
            (
                A::SmartRtlDeactivated { points: 300 },
                Warning,
                "SmartRTL deactivated: path full (300 points, SRTL_POINTS)",
            ),
            (
                A::StoredListRefused {
                    rally: false,
                    error: crate::mission::fence::FenceError {
                        item: 3,
                        problem: crate::mission::fence::FenceProblem::SecondReturnPoint,
                    },
                },
                Critical,
                "Stored fence refused: item 3: a second return point; starting without it",
            ),
            (
                A::ReturnTarget {
                    rally_point: None,
                    distance_m: 12.0,
                },
                Info,
                "RTL to home, 12 m away",
            ),
            (
                A::Failsafe {
                    kind: FailsafeKind::Gcs,
                    reason: FailsafeReason::GcsSilent { timeout_s: 5.0 },
                },
                Critical,
                "Failsafe: GCS link lost: no heartbeat for 5 s",
            ),
            (
                A::FailsafeCleared(FailsafeKind::BatteryLow),
                Info,
                "Failsafe cleared: Battery low",
            ),
            (A::WaypointReached(2), Info, "Reached waypoint #2"),
            (
                A::WaypointPassed {
                    seq: 3,
                    miss_m: 1.456,
                },
                Warning,
                "Passed waypoint #3 1.46 m away",
            ),
            (A::MissionComplete, Info, "Mission complete"),
            (
                A::LeftCorridor {
                    seq: 9,
                    breach: crate::navigation::corridor::CorridorBreach::OffPath {
                        dev_m: 12.34,
                        for_s: 10.0,
                    },
                    at: crate::navigation::geo::GeoPoint::new(22.3191234, 87.3094567, 0.0),
                    action: super::super::config::CorridorAction::Hold,
                },
                Critical,
                "Mission corridor: 12.3 m off the leg for 10.0 s to #9 at 22.319123,87.309457: HOLD",
            ),
            (
                A::StateLoadProblem("params.parm unreadable; defaults in use".into()),
                Critical,
                "params.parm unreadable; defaults in use",
            ),
            (
                A::StateSaved(StateFile::Mission),
                Notice,
                "mission.waypoints saved again",
            ),
            (
                A::StateNotSaved {
                    file: StateFile::Signing,
                    why: "disk full".into(),
                },
                Critical,
                "Cannot save signing.key: disk full",
            ),
            (
                A::EstimateReset { moved_m: 12.345 },
                Warning,
                "EKF: position reset onto GNSS, moved 12.35 m",
            ),
            (
                A::GnssDelayMeasured {
                    delay_ms: 251.4,
                    assumed_ms: 120.0,
                },
                Info,
                "EKF: GNSS delay measured 251 ms (assumed 120 ms)",
            ),
        ]
    }

    /// The variant's place in the list; a new variant does not compile
    /// until it is listed here and given a case above.
    fn index(a: &Announcement) -> usize {
        match a {
            A::BoardConnected(_) => 0,
            A::GnssFix { .. } => 1,
            A::GnssProblem(_) => 2,
            A::Armed => 3,
            A::Disarmed => 4,
            A::ModeChanged(_) => 5,
            A::Refused(_) => 6,
            A::PrearmPassed => 7,
            A::PrearmFailed(_) => 8,
            A::ExperimentStarted(_) => 9,
            A::ExperimentStopped => 10,
            A::ExperimentAborted { .. } => 11,
            A::ExperimentComplete => 12,
            A::SpeedSet { .. } => 13,
            A::HomeSet => 14,
            A::FenceSet { .. } => 15,
            A::Failsafe { .. } => 16,
            A::FailsafeCleared(_) => 17,
            A::WaypointReached(_) => 18,
            A::WaypointPassed { .. } => 19,
            A::MissionComplete => 20,
            A::StateLoadProblem(_) => 21,
            A::StateSaved(_) => 22,
            A::StateNotSaved { .. } => 23,
            A::LeftCorridor { .. } => 24,
            A::ReturnTarget { .. } => 25,
            A::StoredListRefused { .. } => 26,
            A::SmartRtlDeactivated { .. } => 27,
            A::EstimateReset { .. } => 28,
            A::GnssDelayMeasured { .. } => 29,
            A::Resumed(_) => 30,
        }
    }

    #[test]
    fn every_announcement_reads_as_the_operator_sees_it() {
        let cases = every_variant();
        let mut seen = [false; 31];
        for (a, severity, text) in &cases {
            seen[index(a)] = true;
            assert_eq!(a.to_string(), *text, "{a:?}");
            assert_eq!(a.severity(), *severity, "{a:?}");
        }
        assert!(seen.iter().all(|s| *s), "a variant has no case: {seen:?}");
    }

    #[test]
    fn state_files_are_named_as_on_disk() {
        assert_eq!(StateFile::Params.file_name(), "params.parm");
        assert_eq!(StateFile::Mission.file_name(), "mission.waypoints");
        assert_eq!(StateFile::Signing.file_name(), "signing.key");
        assert_eq!(StateFile::Fence.file_name(), "fence.waypoints");
        assert_eq!(StateFile::Rally.file_name(), "rally.waypoints");
    }
}
