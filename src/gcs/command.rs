#![allow(deprecated)]

//! COMMAND_LONG / COMMAND_INT into typed vehicle commands: one small
//! function per MAVLink command, named after it, found through one table
//! ([`translator`]). A translation checks the arguments' shape and
//! MAVLink's conventions (param1 0 or 1, −1 for "no change", 0/0 for "no
//! position"); what the vehicle makes of the command is the vehicle's
//! decision ([`crate::vehicle::Autopilot::apply`]). Commands that are
//! protocol only (message intervals, reboot) are answered by the server.
//!
//! Nothing here touches the vehicle, so each translation is tested alone.

use super::mav::{MavCmd, MavFrame, MavResult, COMMAND_INT_DATA, COMMAND_LONG_DATA};
use crate::navigation::geo::GeoPoint;
use crate::vehicle::autopilot::FORCE_ARM_MAGIC;
use crate::vehicle::command::{ExperimentRequest, HomeAt, VehicleCommand};
use crate::vehicle::experiment::ExperimentKind;
use crate::vehicle::{Mode, Refusal, RefusalReason, Severity};

/// Arguments of COMMAND_LONG and COMMAND_INT in one shape.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CmdArgs {
    pub p: [f32; 4],
    /// Latitude or x (degrees for global frames).
    pub x: f64,
    /// Longitude or y.
    pub y: f64,
    pub z: f32,
}

impl CmdArgs {
    pub fn from_long(c: &COMMAND_LONG_DATA) -> Self {
        CmdArgs {
            p: [c.param1, c.param2, c.param3, c.param4],
            x: f64::from(c.param5),
            y: f64::from(c.param6),
            z: c.param7,
        }
    }

    /// x/y in 1e7 degrees for global frames, as sent for local ones.
    pub fn from_int(c: &COMMAND_INT_DATA) -> Self {
        let global = !matches!(
            c.frame,
            MavFrame::MAV_FRAME_LOCAL_NED
                | MavFrame::MAV_FRAME_LOCAL_ENU
                | MavFrame::MAV_FRAME_BODY_NED
                | MavFrame::MAV_FRAME_LOCAL_OFFSET_NED
                | MavFrame::MAV_FRAME_BODY_OFFSET_NED
        );
        let (x, y) = if global {
            (f64::from(c.x) * 1e-7, f64::from(c.y) * 1e-7)
        } else {
            (f64::from(c.x), f64::from(c.y))
        };
        CmdArgs {
            p: [c.param1, c.param2, c.param3, c.param4],
            x,
            y,
            z: c.z,
        }
    }
}

/// A command the MAVLink layer itself turns down, before the vehicle sees it.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejected {
    #[error("Arm/disarm refused: param1 {0} is neither 0 nor 1")]
    ArmParam(f32),
    #[error("Mode change refused: invalid mode number")]
    InvalidModeNumber,
    #[error("Mode change refused: unknown mode {0}")]
    UnknownMode(u32),
    #[error("Standard mode {0} is not supported")]
    UnsupportedStandardMode(f32),
    #[error("Set home refused: no position given")]
    NoHomePosition,
    #[error("Experiment refused: kind {0} is not 1 step, 2 ramp, 3 sine or 4 PRBS")]
    UnknownExperiment(f32),
    /// An argument out of its type's range or not a number (no text).
    #[error("invalid argument")]
    InvalidArgument,
    #[error(
        "Message interval refused: invalid parameter (message {id}, interval {interval_us} us)"
    )]
    InvalidInterval { id: f32, interval_us: f32 },
    #[error("Message {0} cannot be streamed")]
    NotStreamable(f32),
    /// A message asked for that cannot be produced now (no text).
    #[error("message not available")]
    Unavailable,
    /// The vehicle refused, and has said why (no second text).
    #[error("refused by the vehicle")]
    RefusedByVehicle,
    /// No home position to send (no text).
    #[error("no home position")]
    NoHome,
    #[error("Only an autopilot reboot (param1 = 1) is supported")]
    OnlyAutopilotReboot,
    #[error("Reboot refused: vehicle is armed")]
    RebootArmed,
    #[error("Command {0:?} is not supported")]
    Unsupported(MavCmd),
}

impl Rejected {
    /// The COMMAND_ACK result.
    pub fn result(&self) -> MavResult {
        use MavResult::*;
        match self {
            Rejected::UnsupportedStandardMode(_)
            | Rejected::Unavailable
            | Rejected::OnlyAutopilotReboot
            | Rejected::Unsupported(_) => MAV_RESULT_UNSUPPORTED,
            Rejected::NoHome => MAV_RESULT_FAILED,
            _ => MAV_RESULT_DENIED,
        }
    }

    /// How the operator is told (`None`: the ACK says enough).
    pub fn severity(&self) -> Option<Severity> {
        match self {
            Rejected::InvalidArgument
            | Rejected::RefusedByVehicle
            | Rejected::Unavailable
            | Rejected::NoHome => None,
            _ => Some(Severity::Warning),
        }
    }
}

/// The COMMAND_ACK result of a command the vehicle refused: a failed
/// check (arming, a parameter) is FAILED, anything else DENIED.
pub fn refusal_result(r: &Refusal) -> MavResult {
    match r.reason() {
        RefusalReason::PreArm(_) | RefusalReason::ParamRefused { .. } => {
            MavResult::MAV_RESULT_FAILED
        }
        _ => MavResult::MAV_RESULT_DENIED,
    }
}

/// A translation: `Ok(None)` is a command accepted with nothing to do
/// (MAVLink's "no change").
pub type Translator = fn(&CmdArgs) -> Result<Option<VehicleCommand>, Rejected>;

/// The table of commands that become vehicle commands.
pub fn translator(cmd: MavCmd) -> Option<Translator> {
    use MavCmd::*;
    Some(match cmd {
        MAV_CMD_COMPONENT_ARM_DISARM => component_arm_disarm,
        MAV_CMD_DO_SET_MODE => do_set_mode,
        MAV_CMD_DO_SET_STANDARD_MODE => do_set_standard_mode,
        MAV_CMD_NAV_RETURN_TO_LAUNCH => nav_return_to_launch,
        MAV_CMD_MISSION_START => mission_start,
        MAV_CMD_DO_REPOSITION => do_reposition,
        MAV_CMD_DO_FENCE_ENABLE => do_fence_enable,
        MAV_CMD_DO_CHANGE_SPEED => do_change_speed,
        MAV_CMD_DO_SET_HOME => do_set_home,
        MAV_CMD_USER_1 => user_1_experiment,
        MAV_CMD_RUN_PREARM_CHECKS => run_prearm_checks,
        _ => return None,
    })
}

/// param1 1 arms, 0 disarms; param2 21196 forces.
fn component_arm_disarm(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    let force = (a.p[1] - FORCE_ARM_MAGIC).abs() < 0.5;
    if a.p[0] == 1.0 {
        Ok(Some(VehicleCommand::Arm { force }))
    } else if a.p[0] == 0.0 {
        Ok(Some(VehicleCommand::Disarm { force }))
    } else {
        Err(Rejected::ArmParam(a.p[0]))
    }
}

/// param2: ArduPilot Rover's custom mode number.
fn do_set_mode(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    let custom = a.p[1];
    if !custom.is_finite() || custom < 0.0 {
        return Err(Rejected::InvalidModeNumber);
    }
    let n = custom as u32;
    Mode::from_custom_mode(n)
        .map(|m| Some(VehicleCommand::SetMode(m)))
        .ok_or(Rejected::UnknownMode(n))
}

/// param1: MAV_STANDARD_MODE; the three a rover has.
fn do_set_standard_mode(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    let m = match a.p[0] as u32 {
        1 => Mode::Hold,
        5 => Mode::Rtl,
        6 => Mode::Auto,
        _ => return Err(Rejected::UnsupportedStandardMode(a.p[0])),
    };
    Ok(Some(VehicleCommand::SetMode(m)))
}

fn nav_return_to_launch(_: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    Ok(Some(VehicleCommand::SetMode(Mode::Rtl)))
}

/// param1: the first item (0, or anything not a positive number: from the start).
fn mission_start(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    let first_seq = if a.p[0].is_finite() && a.p[0] > 0.0 {
        a.p[0] as usize
    } else {
        0
    };
    Ok(Some(VehicleCommand::MissionStart { first_seq }))
}

/// param1 speed (> 0 to change it), param2 bit 0 "change mode", x/y/z
/// the position (0/0: none given).
fn do_reposition(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    let change_mode = a.p[1].is_finite() && (a.p[1] as u32) & 1 != 0;
    let target = if a.x == 0.0 && a.y == 0.0 {
        None
    } else {
        Some(GeoPoint::new(a.x, a.y, f64::from(a.z)))
    };
    let speed_mps = (a.p[0].is_finite() && a.p[0] > 0.0).then_some(f64::from(a.p[0]));
    Ok(Some(VehicleCommand::Reposition {
        target,
        change_mode,
        speed_mps,
    }))
}

/// param1: 0 disable, 1 enable, 2 "disable the floor only" (nothing to a
/// rover: accepted, no change).
fn do_fence_enable(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    if !a.p[0].is_finite() {
        return Err(Rejected::InvalidArgument);
    }
    match a.p[0] as i32 {
        0 => Ok(Some(VehicleCommand::SetFence { enabled: false })),
        1 => Ok(Some(VehicleCommand::SetFence { enabled: true })),
        2 => Ok(None),
        _ => Err(Rejected::InvalidArgument),
    }
}

/// param2: the speed (m/s), −1 for no change. The vehicle judges the value.
fn do_change_speed(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    let speed_mps = f64::from(a.p[1]);
    if speed_mps == -1.0 {
        return Ok(None);
    }
    Ok(Some(VehicleCommand::ChangeSpeed { speed_mps }))
}

/// param1 1: here; else x/y/z (0/0: refused, no position given).
fn do_set_home(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    if a.p[0] == 1.0 {
        return Ok(Some(VehicleCommand::SetHome(HomeAt::Current)));
    }
    if a.x == 0.0 && a.y == 0.0 {
        return Err(Rejected::NoHomePosition);
    }
    let home = GeoPoint::new(a.x, a.y, f64::from(a.z));
    Ok(Some(VehicleCommand::SetHome(HomeAt::Point(home))))
}

/// Open-loop experiment: param1 kind (1 step, 2 ramp, 3 sine, 4 PRBS),
/// param2 amplitude V, param3 frequency Hz, param4 duration s, param5
/// operating point V (≤ 0: VEL_OP_V), param6 offset V (sine, PRBS).
fn user_1_experiment(a: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    let kind = ExperimentKind::from_number(f64::from(a.p[0]))
        .ok_or(Rejected::UnknownExperiment(a.p[0]))?;
    Ok(Some(VehicleCommand::StartExperiment(ExperimentRequest {
        kind,
        amplitude_v: f64::from(a.p[1]),
        frequency_hz: f64::from(a.p[2]),
        duration_s: f64::from(a.p[3]),
        operating_v: (a.x > 0.0).then_some(a.x),
        offset_v: if a.y.is_finite() { a.y } else { 0.0 },
    })))
}

fn run_prearm_checks(_: &CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
    Ok(Some(VehicleCommand::RunPrearmChecks))
}

#[cfg(test)]
mod tests {
    use super::*;
    use MavCmd::*;

    fn args(p: [f32; 4], x: f64, y: f64, z: f32) -> CmdArgs {
        CmdArgs { p, x, y, z }
    }

    fn p(p: [f32; 4]) -> CmdArgs {
        args(p, 0.0, 0.0, 0.0)
    }

    fn translate(cmd: MavCmd, a: CmdArgs) -> Result<Option<VehicleCommand>, Rejected> {
        let f = translator(cmd).unwrap_or_else(|| panic!("{cmd:?} is in the table"));
        f(&a)
    }

    fn vc(cmd: MavCmd, a: CmdArgs) -> VehicleCommand {
        match translate(cmd, a) {
            Ok(Some(c)) => c,
            other => panic!("{cmd:?} {a:?}: {other:?}"),
        }
    }

    #[test]
    fn arm_and_disarm() {
        use VehicleCommand::*;
        let f = FORCE_ARM_MAGIC;
        assert_eq!(
            vc(MAV_CMD_COMPONENT_ARM_DISARM, p([1.0, 0.0, 0.0, 0.0])),
            Arm { force: false }
        );
        assert_eq!(
            vc(MAV_CMD_COMPONENT_ARM_DISARM, p([1.0, f, 0.0, 0.0])),
            Arm { force: true }
        );
        assert_eq!(
            vc(MAV_CMD_COMPONENT_ARM_DISARM, p([0.0, f, 0.0, 0.0])),
            Disarm { force: true }
        );
        for bad in [f32::NAN, 0.5, 2.0, f32::INFINITY] {
            let r = translate(MAV_CMD_COMPONENT_ARM_DISARM, p([bad, 0.0, 0.0, 0.0])).unwrap_err();
            assert!(matches!(r, Rejected::ArmParam(_)), "{bad}: {r:?}");
            assert_eq!(r.result(), MavResult::MAV_RESULT_DENIED);
        }
        assert_eq!(
            Rejected::ArmParam(2.0).to_string(),
            "Arm/disarm refused: param1 2 is neither 0 nor 1"
        );
    }

    #[test]
    fn modes_by_number_and_by_standard_mode() {
        use VehicleCommand::SetMode;
        assert_eq!(
            vc(MAV_CMD_DO_SET_MODE, p([1.0, 15.0, 0.0, 0.0])),
            SetMode(Mode::Guided)
        );
        assert_eq!(
            vc(MAV_CMD_DO_SET_MODE, p([1.0, 4.0, 0.0, 0.0])),
            SetMode(Mode::Hold)
        );
        for (bad, want) in [
            (f32::NAN, Rejected::InvalidModeNumber),
            (-1.0, Rejected::InvalidModeNumber),
            (99.0, Rejected::UnknownMode(99)),
        ] {
            let r = translate(MAV_CMD_DO_SET_MODE, p([1.0, bad, 0.0, 0.0])).unwrap_err();
            assert_eq!(r, want);
            assert_eq!(r.result(), MavResult::MAV_RESULT_DENIED);
        }
        assert_eq!(
            Rejected::UnknownMode(99).to_string(),
            "Mode change refused: unknown mode 99"
        );
        assert_eq!(
            vc(MAV_CMD_DO_SET_STANDARD_MODE, p([5.0, 0.0, 0.0, 0.0])),
            SetMode(Mode::Rtl)
        );
        assert_eq!(
            vc(MAV_CMD_DO_SET_STANDARD_MODE, p([6.0, 0.0, 0.0, 0.0])),
            SetMode(Mode::Auto)
        );
        let r = translate(MAV_CMD_DO_SET_STANDARD_MODE, p([2.0, 0.0, 0.0, 0.0])).unwrap_err();
        assert_eq!(r.result(), MavResult::MAV_RESULT_UNSUPPORTED);
        assert_eq!(r.to_string(), "Standard mode 2 is not supported");
        assert_eq!(
            vc(MAV_CMD_NAV_RETURN_TO_LAUNCH, CmdArgs::default()),
            SetMode(Mode::Rtl)
        );
    }

    #[test]
    fn mission_start_from_the_start_unless_told() {
        let start = |p0| vc(MAV_CMD_MISSION_START, p([p0, 0.0, 0.0, 0.0]));
        assert_eq!(start(3.0), VehicleCommand::MissionStart { first_seq: 3 });
        for p0 in [0.0, -2.0, f32::NAN] {
            assert_eq!(start(p0), VehicleCommand::MissionStart { first_seq: 0 });
        }
    }

    #[test]
    fn reposition_reads_position_speed_and_the_mode_flag() {
        let c = vc(
            MAV_CMD_DO_REPOSITION,
            args([2.0, 1.0, 0.0, 0.0], 22.3, 87.3, 40.0),
        );
        assert_eq!(
            c,
            VehicleCommand::Reposition {
                target: Some(GeoPoint::new(22.3, 87.3, 40.0)),
                change_mode: true,
                speed_mps: Some(2.0),
            }
        );
        let c = vc(
            MAV_CMD_DO_REPOSITION,
            args([f32::NAN, f32::NAN, 0.0, 0.0], 0.0, 0.0, 0.0),
        );
        assert_eq!(
            c,
            VehicleCommand::Reposition {
                target: None,
                change_mode: false,
                speed_mps: None,
            }
        );
    }

    #[test]
    fn fence_enable_takes_0_1_and_2_only() {
        let fence = |p0| translate(MAV_CMD_DO_FENCE_ENABLE, p([p0, 0.0, 0.0, 0.0]));
        assert_eq!(
            fence(1.0),
            Ok(Some(VehicleCommand::SetFence { enabled: true }))
        );
        assert_eq!(
            fence(0.0),
            Ok(Some(VehicleCommand::SetFence { enabled: false }))
        );
        assert_eq!(fence(2.0), Ok(None));
        // A NaN is no "0, disable".
        for bad in [f32::NAN, 3.0, -1.0] {
            let r = fence(bad).unwrap_err();
            assert_eq!(r.result(), MavResult::MAV_RESULT_DENIED, "{bad}");
            assert_eq!(r.severity(), None);
        }
    }

    #[test]
    fn change_speed_minus_one_is_no_change() {
        let speed = |p1| translate(MAV_CMD_DO_CHANGE_SPEED, p([1.0, p1, -1.0, 0.0]));
        assert_eq!(speed(-1.0), Ok(None));
        assert_eq!(
            speed(1.5),
            Ok(Some(VehicleCommand::ChangeSpeed { speed_mps: 1.5 }))
        );
        // Absurd speeds are the vehicle's to refuse (with its reason).
        let Ok(Some(VehicleCommand::ChangeSpeed { speed_mps })) = speed(f32::NAN) else {
            panic!("a change of speed");
        };
        assert!(speed_mps.is_nan());
    }

    #[test]
    fn set_home_here_or_at_a_given_position() {
        assert_eq!(
            vc(MAV_CMD_DO_SET_HOME, p([1.0, 0.0, 0.0, 0.0])),
            VehicleCommand::SetHome(HomeAt::Current)
        );
        assert_eq!(
            vc(MAV_CMD_DO_SET_HOME, args([0.0; 4], 22.3, 87.3, 40.0)),
            VehicleCommand::SetHome(HomeAt::Point(GeoPoint::new(22.3, 87.3, 40.0)))
        );
        let r = translate(MAV_CMD_DO_SET_HOME, CmdArgs::default()).unwrap_err();
        assert_eq!(r, Rejected::NoHomePosition);
        assert_eq!(r.result(), MavResult::MAV_RESULT_DENIED);
        assert_eq!(r.to_string(), "Set home refused: no position given");
    }

    #[test]
    fn experiment_kind_and_defaults() {
        let c = vc(
            MAV_CMD_USER_1,
            args([3.0, 2.0, 0.5, 10.0], 0.0, f64::NAN, 0.0),
        );
        let VehicleCommand::StartExperiment(r) = c else {
            panic!("{c:?}");
        };
        assert_eq!(r.kind, ExperimentKind::Sine);
        assert_eq!(
            (r.amplitude_v, r.frequency_hz, r.duration_s),
            (2.0, 0.5, 10.0)
        );
        assert_eq!(r.operating_v, None);
        assert_eq!(r.offset_v, 0.0);
        let c = vc(MAV_CMD_USER_1, args([1.0, 2.0, 0.0, 10.0], 12.0, 1.0, 0.0));
        let VehicleCommand::StartExperiment(r) = c else {
            panic!("{c:?}");
        };
        assert_eq!((r.operating_v, r.offset_v), (Some(12.0), 1.0));
        for bad in [f32::NAN, 0.0, 9.0] {
            let e = translate(MAV_CMD_USER_1, p([bad, 1.0, 0.0, 1.0])).unwrap_err();
            assert!(matches!(e, Rejected::UnknownExperiment(_)), "{bad}");
            assert_eq!(e.result(), MavResult::MAV_RESULT_DENIED);
        }
    }

    #[test]
    fn protocol_commands_are_not_vehicle_commands() {
        assert_eq!(
            vc(MAV_CMD_RUN_PREARM_CHECKS, CmdArgs::default()),
            VehicleCommand::RunPrearmChecks
        );
        for c in [
            MAV_CMD_REQUEST_MESSAGE,
            MAV_CMD_SET_MESSAGE_INTERVAL,
            MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
            MAV_CMD_DO_DIGICAM_CONTROL,
        ] {
            assert!(translator(c).is_none(), "{c:?}");
        }
        assert_eq!(
            Rejected::Unsupported(MAV_CMD_DO_DIGICAM_CONTROL).to_string(),
            "Command MAV_CMD_DO_DIGICAM_CONTROL is not supported"
        );
    }

    #[test]
    fn refusals_map_to_failed_or_denied() {
        use crate::vehicle::PrearmFailure;
        let prearm = Refusal::from(RefusalReason::PreArm(PrearmFailure::NoHome));
        assert_eq!(refusal_result(&prearm), MavResult::MAV_RESULT_FAILED);
        let mode = Refusal::from(RefusalReason::NotGuided);
        assert_eq!(refusal_result(&mode), MavResult::MAV_RESULT_DENIED);
    }

    #[test]
    fn command_int_global_coordinates_are_degrees() {
        let c = COMMAND_INT_DATA {
            x: 223_190_000,
            y: 873_091_000,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        };
        let a = CmdArgs::from_int(&c);
        assert!((a.x - 22.319).abs() < 1e-9 && (a.y - 87.3091).abs() < 1e-9);
        let c = COMMAND_INT_DATA {
            x: 5,
            y: -3,
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        };
        let a = CmdArgs::from_int(&c);
        assert_eq!((a.x, a.y), (5.0, -3.0));
    }
}
