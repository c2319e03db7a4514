//! What a ground station may ask the vehicle to do, as types. The MAVLink
//! layer translates COMMAND_LONG / COMMAND_INT into a [`VehicleCommand`];
//! the vehicle decides ([`Autopilot::apply`]) and answers with what it did
//! ([`Applied`]) or why not ([`Refusal`]). The vehicle tells the operator
//! about its refusals itself (a STATUSTEXT from the refusal's text), so a
//! command refused over any path reads the same.

use super::announce::Announcement;
use super::autopilot::Autopilot;
use super::experiment::{ExperimentKind, ExperimentSpec};
use super::modes::Mode;
use super::refusal::{ParamValueRefused, PrearmFailure, Refusal, RefusalReason};
use crate::mission::MissionItem;
use crate::navigation::geo::GeoPoint;
use crate::params::P;

/// An operation asked of the vehicle, its arguments already checked for
/// shape (finite, in range of their type) by whoever translated it.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleCommand {
    /// `force`: skip the pre-arm checks.
    Arm {
        force: bool,
    },
    Disarm {
        force: bool,
    },
    SetMode(Mode),
    /// AUTO from mission item `first_seq` (0: from the start).
    MissionStart {
        first_seq: usize,
    },
    /// Drive to `target` in GUIDED (`None`: no position was given);
    /// `change_mode` allows switching to GUIDED first.
    Reposition {
        target: Option<GeoPoint>,
        change_mode: bool,
        speed_mps: Option<f64>,
    },
    /// The speed the autonomous modes drive at.
    ChangeSpeed {
        speed_mps: f64,
    },
    SetHome(HomeAt),
    /// Enforce the geofence or not (kept in `FENCE_ENABLE`).
    SetFence {
        enabled: bool,
    },
    StartExperiment(ExperimentRequest),
    /// Report the pre-arm checks now.
    RunPrearmChecks,
    /// GUIDED: drive to this point (SET_POSITION_TARGET_*, a guided
    /// MISSION_ITEM).
    GuidedGoto(GeoPoint),
    /// GUIDED: drive at this ground velocity until it lapses.
    GuidedVelocity {
        north_mps: f64,
        east_mps: f64,
    },
    /// Continue the mission from item `seq` (MISSION_SET_CURRENT).
    SetMissionCurrent {
        seq: usize,
    },
    /// The operator's sticks (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE),
    /// normalised to [−1, 1].
    OperatorInput {
        throttle: f64,
        steering: f64,
    },
    /// Set parameter `index` (PARAM_SET); the stages reading it are
    /// refreshed at once.
    SetParam {
        index: usize,
        value: f64,
    },
    /// A completed mission upload (or a clear: empty) replaces the
    /// mission; item 0 is home.
    ReplaceMission(Vec<MissionItem>),
    /// A completed fence upload (or a clear: empty) replaces the fence.
    ReplaceFence(Vec<MissionItem>),
    /// A completed rally upload (or a clear: empty) replaces the rally points.
    ReplaceRally(Vec<MissionItem>),
    /// The operator's ground station is alive at vehicle time `now_s`
    /// (feeds the GCS failsafe).
    GroundStationHeartbeat {
        now_s: f64,
    },
}

/// Where home goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HomeAt {
    /// Where the vehicle is now.
    Current,
    Point(GeoPoint),
}

/// An open-loop experiment as asked; the vehicle fills in what was left
/// to its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExperimentRequest {
    pub kind: ExperimentKind,
    pub amplitude_v: f64,
    pub frequency_hz: f64,
    pub duration_s: f64,
    /// `None`: `VEL_OP_V`.
    pub operating_v: Option<f64>,
    pub offset_v: f64,
}

/// What an accepted command changed that ground stations should hear of.
#[derive(Debug, Clone, PartialEq)]
pub enum Applied {
    Done,
    /// Home moved (HOME_POSITION goes out).
    HomeSet,
    /// A parameter changed (its PARAM_VALUE goes out to every link).
    ParamChanged {
        index: usize,
        value: f64,
    },
    /// The pre-arm checks that fail now (empty: all pass).
    PrearmChecked(Vec<PrearmFailure>),
}

impl Autopilot {
    /// Carry out `cmd`, or refuse it (the operator is told why).
    pub fn apply(&mut self, cmd: VehicleCommand) -> Result<Applied, Refusal> {
        use VehicleCommand as C;
        match cmd {
            C::Arm { force } => self.arm(force).map(|()| Applied::Done),
            C::GuidedGoto(target) => self.guided_goto(target).map(|()| Applied::Done),
            C::GuidedVelocity {
                north_mps,
                east_mps,
            } => self
                .guided_velocity(north_mps, east_mps)
                .map(|()| Applied::Done),
            C::SetMissionCurrent { seq } => self.set_mission_current(seq).map(|()| Applied::Done),
            C::OperatorInput { throttle, steering } => {
                self.operator_input(throttle, steering);
                Ok(Applied::Done)
            }
            C::SetParam { index, value } => match self.set_param(index, value) {
                Ok(value) => Ok(Applied::ParamChanged { index, value }),
                Err(why) => Err(self.tell(
                    RefusalReason::ParamValue(ParamValueRefused { index, value, why }).into(),
                )),
            },
            C::ReplaceMission(items) => self.set_mission(items).map(|()| Applied::Done),
            C::ReplaceFence(items) => self.set_fence(items).map(|()| Applied::Done),
            C::ReplaceRally(items) => self.set_rally(items).map(|()| Applied::Done),
            C::GroundStationHeartbeat { now_s } => {
                self.gcs_heartbeat(now_s);
                Ok(Applied::Done)
            }
            C::Disarm { force } => self.disarm(force).map(|()| Applied::Done),
            C::SetMode(mode) => self.set_mode(mode).map(|()| Applied::Done),
            C::MissionStart { first_seq } => self.mission_start(first_seq).map(|()| Applied::Done),
            C::Reposition {
                target,
                change_mode,
                speed_mps,
            } => self.reposition(target, change_mode, speed_mps),
            C::ChangeSpeed { speed_mps } => match self.change_speed(speed_mps) {
                Ok(()) => Ok(Applied::Done),
                Err(r) => Err(self.tell(r)),
            },
            C::SetHome(at) => {
                let home = match at {
                    HomeAt::Current => self.position(),
                    HomeAt::Point(p) => p,
                };
                match self.set_home(home) {
                    Ok(()) => Ok(Applied::HomeSet),
                    Err(r) => Err(self.tell(r)),
                }
            }
            C::SetFence { enabled } => {
                let index = P::FENCE_ENABLE as usize;
                let value = self
                    .set_param(index, if enabled { 1.0 } else { 0.0 })
                    .map_err(|why| RefusalReason::ParamRefused {
                        name: crate::params::TABLE[index].name,
                        why,
                    })?;
                self.announce(Announcement::FenceSet {
                    enabled: value != 0.0,
                });
                Ok(Applied::ParamChanged { index, value })
            }
            C::StartExperiment(req) => {
                let spec = ExperimentSpec {
                    kind: req.kind,
                    amplitude_v: req.amplitude_v,
                    frequency_hz: req.frequency_hz,
                    duration_s: req.duration_s,
                    operating_v: req
                        .operating_v
                        .unwrap_or_else(|| self.params().get(P::VEL_OP_V)),
                    offset_v: req.offset_v,
                    settle_s: self.params().get(P::EXP_SETTLE),
                };
                self.start_experiment(spec).map(|()| Applied::Done)
            }
            C::RunPrearmChecks => {
                let failures = self.prearm_failures();
                if failures.is_empty() {
                    self.announce(Announcement::PrearmPassed);
                }
                for f in &failures {
                    self.announce(Announcement::PrearmFailed(f.clone()));
                }
                Ok(Applied::PrearmChecked(failures))
            }
        }
    }

    /// DO_REPOSITION, as ArduPilot Rover takes it: in GUIDED, or with the
    /// change-mode flag.
    fn reposition(
        &mut self,
        target: Option<GeoPoint>,
        change_mode: bool,
        speed_mps: Option<f64>,
    ) -> Result<Applied, Refusal> {
        if self.mode() != Mode::Guided && !change_mode {
            return Err(self.tell(RefusalReason::RepositionNotGuided.into()));
        }
        let Some(target) = target.filter(GeoPoint::is_valid) else {
            return Err(self.tell(RefusalReason::RepositionInvalidPosition.into()));
        };
        if self.mode() != Mode::Guided {
            self.set_mode(Mode::Guided)?;
        }
        if let Some(v) = speed_mps {
            let _ = self.change_speed(v);
        }
        self.guided_goto(target).map(|()| Applied::Done)
    }

    /// Tell the operator about a refusal the operation keeps quiet about
    /// (`change_speed` and `set_home` also serve the navigator, whose own
    /// calls must not speak).
    fn tell(&mut self, r: Refusal) -> Refusal {
        self.announce(Announcement::Refused(r.clone()));
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interfaces::SensorSample;
    use crate::params::ParamStore;

    const HOME: GeoPoint = GeoPoint {
        lat_deg: 22.319,
        lon_deg: 87.3091,
        alt_m: 40.0,
    };

    /// Board connected, odometry only (no GNSS to wait for).
    fn ready() -> Autopilot {
        let mut ap = Autopilot::new(crate::params::World::Ideal.params(), HOME, 0.0);
        let s = SensorSample {
            time_s: 0.0,
            left_counts: 0,
            right_counts: 0,
            steer_angle_rad: 0.0,
            bus_voltage_v: 48.0,
            ..Default::default()
        };
        ap.step(0.0, Some(&s));
        ap
    }

    fn said(ap: &mut Autopilot) -> Vec<String> {
        ap.drain_announcements().map(|a| a.to_string()).collect()
    }

    #[test]
    fn a_refused_command_is_explained_once_by_the_vehicle() {
        let mut ap = ready();
        let _ = said(&mut ap);
        // Refused inside the operation (it tells), and refused by apply
        // for an operation that keeps quiet: each said exactly once.
        let r = ap.apply(VehicleCommand::SetMode(Mode::Auto)).unwrap_err();
        assert_eq!(r.to_string(), "Mode change to AUTO refused: no mission");
        let r2 = ap
            .apply(VehicleCommand::ChangeSpeed {
                speed_mps: f64::NAN,
            })
            .unwrap_err();
        assert!(matches!(r2.reason(), RefusalReason::InvalidSpeed { .. }));
        let bad_home = GeoPoint::new(f64::NAN, 0.0, 0.0);
        let r3 = ap
            .apply(VehicleCommand::SetHome(HomeAt::Point(bad_home)))
            .unwrap_err();
        assert_eq!(
            said(&mut ap),
            vec![
                r.to_string(),
                r2.to_string(),
                "Set home refused: invalid position".to_string()
            ]
        );
        assert_eq!(r3.reason(), &RefusalReason::InvalidHome);
        assert_eq!(ap.home(), Some(HOME));
    }

    #[test]
    fn reposition_needs_guided_or_the_flag_and_a_position() {
        let mut ap = ready();
        let there = GeoPoint::new(22.3191, 87.3091, 40.0);
        let r = ap
            .apply(VehicleCommand::Reposition {
                target: Some(there),
                change_mode: false,
                speed_mps: None,
            })
            .unwrap_err();
        assert_eq!(r.reason(), &RefusalReason::RepositionNotGuided);
        let r = ap
            .apply(VehicleCommand::Reposition {
                target: None,
                change_mode: true,
                speed_mps: None,
            })
            .unwrap_err();
        assert_eq!(r.reason(), &RefusalReason::RepositionInvalidPosition);
        assert_eq!(ap.mode(), Mode::Manual);
        ap.apply(VehicleCommand::Reposition {
            target: Some(there),
            change_mode: true,
            speed_mps: Some(1.5),
        })
        .unwrap();
        assert_eq!(ap.mode(), Mode::Guided);
        assert_eq!(ap.speed_override_mps(), Some(1.5));
    }

    #[test]
    fn fence_and_home_report_what_changed() {
        let mut ap = ready();
        assert_eq!(
            ap.apply(VehicleCommand::SetFence { enabled: true }),
            Ok(Applied::ParamChanged {
                index: P::FENCE_ENABLE as usize,
                value: 1.0
            })
        );
        assert_eq!(ap.params().get(P::FENCE_ENABLE), 1.0);
        assert!(said(&mut ap).contains(&"Fence enabled".to_string()));
        assert_eq!(
            ap.apply(VehicleCommand::SetHome(HomeAt::Current)),
            Ok(Applied::HomeSet)
        );
    }

    #[test]
    fn arming_is_refused_with_the_first_prearm_failure() {
        let mut ap = Autopilot::new(ParamStore::new(), HOME, 0.0);
        ap.step(0.0, None);
        let Applied::PrearmChecked(failures) = ap.apply(VehicleCommand::RunPrearmChecks).unwrap()
        else {
            panic!("a pre-arm report");
        };
        assert_eq!(failures.first(), Some(&PrearmFailure::BoardNotConnected));
        // The report is announced, one text per failure.
        let report = said(&mut ap);
        assert_eq!(report.len(), failures.len());
        assert_eq!(report[0], "PreArm: motor board not connected or unhealthy");
        let r = ap.apply(VehicleCommand::Arm { force: false }).unwrap_err();
        assert_eq!(
            r.reason(),
            &RefusalReason::PreArm(PrearmFailure::BoardNotConnected)
        );
        assert_eq!(
            said(&mut ap),
            vec!["PreArm: motor board not connected or unhealthy"]
        );
        assert!(!ap.armed());
        assert_eq!(
            ap.apply(VehicleCommand::Arm { force: true }),
            Ok(Applied::Done)
        );
        assert!(ap.armed());
    }

    #[test]
    fn an_experiment_left_to_the_parameters_takes_them() {
        let mut ap = ready();
        let req = ExperimentRequest {
            kind: ExperimentKind::Step,
            amplitude_v: 2.0,
            frequency_hz: 0.0,
            duration_s: 5.0,
            operating_v: None,
            offset_v: 0.0,
        };
        let r = ap.apply(VehicleCommand::StartExperiment(req)).unwrap_err();
        assert_eq!(r.to_string(), "Experiment refused: not armed");
        ap.apply(VehicleCommand::Arm { force: false }).unwrap();
        ap.apply(VehicleCommand::StartExperiment(req)).unwrap();
        let op = ap.params().get(P::VEL_OP_V);
        assert!(said(&mut ap)
            .iter()
            .any(|t| t.contains(&format!("around {op:.2} V"))));
    }

    /// The guided targets, the mission's current item and the operator's
    /// sticks arrive as commands too, with the same refusals as before.
    #[test]
    fn guided_mission_current_and_sticks_are_commands() {
        let mut ap = ready();
        let _ = said(&mut ap);
        let bad = GeoPoint {
            lat_deg: f64::NAN,
            ..HOME
        };
        assert!(ap.apply(VehicleCommand::GuidedGoto(bad)).is_err());
        assert!(ap
            .apply(VehicleCommand::GuidedVelocity {
                north_mps: f64::NAN,
                east_mps: 0.0,
            })
            .is_err());
        let r = ap
            .apply(VehicleCommand::SetMissionCurrent { seq: 5 })
            .unwrap_err();
        assert_eq!(r.reason(), &RefusalReason::NoMissionItem { seq: 5 });
        assert!(!ap.operator_input_fresh());
        ap.apply(VehicleCommand::OperatorInput {
            throttle: 0.5,
            steering: f64::NAN,
        })
        .unwrap();
        assert!(ap.operator_input_fresh(), "sticks seen now");
    }
}
