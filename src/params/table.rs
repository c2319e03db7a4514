//! The one parameter table. Names reuse ArduPilot Rover's where the meaning
//! is the same, so ground-station users recognise them; values are in the
//! units listed (SI unless a unit such as `deg` or `g` says otherwise —
//! those are converted once, where the configuration is built).

/// Storage class of a parameter, as seen on MAVLink.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A real number (MAVLink REAL32).
    Float,
    /// An integer (MAVLink INT32), e.g. an option or an enable flag.
    Int,
}

/// One parameter's definition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    pub name: &'static str,
    pub kind: ParamKind,
    pub default: f64,
    pub min: f64,
    pub max: f64,
    pub units: &'static str,
    pub description: &'static str,
    /// Cannot be set over MAVLink or from a file.
    pub read_only: bool,
    /// Takes effect only after a restart.
    pub reboot_required: bool,
}

macro_rules! param_table {
    ($( $name:ident : $kind:ident = $default:expr, [$min:expr, $max:expr], $units:expr, $flags:expr, $desc:expr; )*) => {
        /// Index of every parameter in [`TABLE`]; `P::NAME as usize` is its MAVLink index.
        #[allow(non_camel_case_types, clippy::upper_case_acronyms)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u16)]
        pub enum P { $($name,)* }

        /// Every parameter, in index order.
        pub static TABLE: &[ParamDef] = &[
            $(ParamDef {
                name: stringify!($name),
                kind: ParamKind::$kind,
                default: $default as f64,
                min: $min as f64,
                max: $max as f64,
                units: $units,
                description: $desc,
                read_only: ($flags & RO) != 0,
                reboot_required: ($flags & REBOOT) != 0,
            },)*
        ];
    };
}

const RO: u8 = 1;
const REBOOT: u8 = 2;
const NONE: u8 = 0;

param_table! {
    // --- identity -------------------------------------------------------
    SYSID_THISMAV: Int = 1, [1, 255], "", NONE, "MAVLink system id of this vehicle";
    SYSID_MYGCS: Int = 255, [1, 255], "", NONE, "System id of the ground station whose heartbeat counts for the GCS failsafe and, with SYSID_ENFORCE, the only one obeyed";
    SYSID_ENFORCE: Int = 0, [0, 1], "", NONE, "1: accept commands only from SYSID_MYGCS";
    FORMAT_VERSION: Int = 1, [1, 1], "", RO, "Parameter store format version";
    // --- loop timing ----------------------------------------------------
    LOOP_PERIOD: Float = 0.05, [0.005, 0.2], "s", REBOOT, "Control loop period T (the paper's 0.05 s)";
    // --- velocity loop (paper's PID) -----------------------------------
    VEL_KP: Float = 13.0, [0, 200], "V/(m/s)", NONE, "Velocity loop proportional gain";
    VEL_KI: Float = 5.72, [0, 500], "V/m", NONE, "Velocity loop integral gain";
    VEL_KD: Float = 0.35, [0, 50], "V·s²/m", NONE, "Velocity loop derivative gain";
    VEL_FILT: Float = 0.0, [0, 1], "s", NONE, "Velocity loop derivative filter time constant (0: pure backward difference)";
    VEL_FF_ENABLE: Int = 1, [0, 2], "", NONE, "Feed-forward from the inverse static motor map: 0 off, 1 dead-zone voltage only (keeps the designed response), 2 full inverse map";
    VEL_OP_V: Float = 11.0, [0, 48], "V", NONE, "Motor voltage at the operating point (paper: 11 V = 21 % of 48 V)";
    VEL_OP_SPEED: Float = 1.0, [0, 10], "m/s", NONE, "Speed at the operating point";
    VEL_GAIN: Float = 0.3, [0.01, 10], "(m/s)/V", NONE, "Static gain of the motor map around the operating point";
    VEL_PID_MAX: Float = 30.0, [0, 48], "V", NONE, "Largest voltage correction the velocity PID may add or remove";
    VEL_DUTY_MIN: Float = -1.0, [-1, 0], "", NONE, "Lowest BLDC duty on a motor board that reports CAN_REVERSE: braking and reverse down to this (0: never); a board that does not report it is driven in [0, VEL_DUTY_MAX] and coasts to a stop";
    VEL_DUTY_MAX: Float = 1.0, [0, 1], "", NONE, "Highest BLDC duty";
    VEL_ACCEL_MAX: Float = 2.0, [0, 20], "m/s/s", NONE, "Speed reference acceleration limit (0: none)";
    VEL_DECEL_MAX: Float = 3.0, [0, 20], "m/s/s", NONE, "Speed reference deceleration limit (0: none)";
    VEL_BRAKE_FF: Int = 1, [0, 1], "", NONE, "Braking feed-forward along the VEL_DECEL_MAX ramp when the board can reverse (VEL_DUTY_MIN < 0), from the VEL_SM_* plant model";
    VEL_SPEED_MAX: Float = 4.0, [0.1, 10], "m/s", NONE, "Highest speed any mode may ask for (the motor's linear range)";
    VEL_SAT_SPEED: Float = 5.0, [0, 20], "m/s", NONE, "Speed the saturating motor approaches (`trikepilot linearity`): voltage beyond what the linear map needs for it gives no more speed (0: no saturation model)";
    VEL_AW_TT: Float = 6.0, [0, 100], "s", NONE, "Velocity loop back-calculation anti-windup: the integrator gives back the voltage asked beyond VEL_SAT_SPEED's with this time constant (0: off)";
    VEL_DZ_INV: Int = 1, [0, 1], "", NONE, "On a board that can reverse, a voltage the velocity loop asks below the motor's dead zone is driven reversed past it, so the map stays linear through zero speed (0: off)";
    BATT_NOMINAL_V: Float = 48.0, [1, 100], "V", NONE, "Bus voltage assumed when the board does not report one";
    VEL_SMITH: Int = 0, [0, 1], "", NONE, "Velocity loop delay compensation: 1 runs a Smith predictor (PI with VEL_KP, VEL_KI around the VEL_SM_* model; VEL_KD unused)";
    VEL_SM_B: Float = 1.0, [0, 1], "", NONE, "Smith loop: set-point weight b of the PI's proportional term, u = Kp (b r − y) + I (1: the plain PI; `design --structure smith-pi` chooses it)";
    VEL_SM_GAIN: Float = 0.3, [0.01, 10], "(m/s)/V", NONE, "Smith predictor model: DC gain";
    VEL_SM_ZERO: Float = 2.8, [0.01, 100], "1/s", NONE, "Smith predictor model: zero z of (s+z)";
    VEL_SM_POLE1: Float = 0.44, [0.01, 100], "1/s", NONE, "Smith predictor model: pole p1 of (s+p1)";
    VEL_SM_POLE2: Float = 5.0, [0.01, 100], "1/s", NONE, "Smith predictor model: pole p2 of (s+p2)";
    VEL_SM_DELAY: Float = 0.3, [0, 2], "s", NONE, "Smith predictor model: dead time";
    VEL_LIN_MAX_V: Float = 21.0, [0, 100], "V", NONE, "Top of the motor's linear range (`trikepilot linearity`; paper: 11 V + 10 V): the Smith predictor's model is driven by the voltage clipped to the static map's linear range, from the dead-zone voltage to this one";
    VEL_SCH_ENABLE: Int = 0, [0, 1], "", NONE, "Velocity gain schedule: 1 takes the PID gains from the VEL_SCHn_* points, interpolated by the measured speed (held beyond the first and last; `trikepilot tune --schedule`)";
    VEL_SCH1_SPD: Float = 0.0, [0, 10], "m/s", NONE, "Gain schedule point 1: operating speed (0: point unused)";
    VEL_SCH1_KP: Float = 0.0, [0, 200], "V/(m/s)", NONE, "Gain schedule point 1: proportional gain";
    VEL_SCH1_KI: Float = 0.0, [0, 500], "V/m", NONE, "Gain schedule point 1: integral gain";
    VEL_SCH1_KD: Float = 0.0, [0, 50], "V·s²/m", NONE, "Gain schedule point 1: derivative gain";
    VEL_SCH2_SPD: Float = 0.0, [0, 10], "m/s", NONE, "Gain schedule point 2: operating speed (0: point unused)";
    VEL_SCH2_KP: Float = 0.0, [0, 200], "V/(m/s)", NONE, "Gain schedule point 2: proportional gain";
    VEL_SCH2_KI: Float = 0.0, [0, 500], "V/m", NONE, "Gain schedule point 2: integral gain";
    VEL_SCH2_KD: Float = 0.0, [0, 50], "V·s²/m", NONE, "Gain schedule point 2: derivative gain";
    VEL_SCH3_SPD: Float = 0.0, [0, 10], "m/s", NONE, "Gain schedule point 3: operating speed (0: point unused)";
    VEL_SCH3_KP: Float = 0.0, [0, 200], "V/(m/s)", NONE, "Gain schedule point 3: proportional gain";
    VEL_SCH3_KI: Float = 0.0, [0, 500], "V/m", NONE, "Gain schedule point 3: integral gain";
    VEL_SCH3_KD: Float = 0.0, [0, 50], "V·s²/m", NONE, "Gain schedule point 3: derivative gain";
    VEL_SCH4_SPD: Float = 0.0, [0, 10], "m/s", NONE, "Gain schedule point 4: operating speed (0: point unused)";
    VEL_SCH4_KP: Float = 0.0, [0, 200], "V/(m/s)", NONE, "Gain schedule point 4: proportional gain";
    VEL_SCH4_KI: Float = 0.0, [0, 500], "V/m", NONE, "Gain schedule point 4: integral gain";
    VEL_SCH4_KD: Float = 0.0, [0, 50], "V·s²/m", NONE, "Gain schedule point 4: derivative gain";
    // --- steering-angle loop --------------------------------------------
    STR_KP: Float = 4.0, [0, 100], "1/rad", NONE, "Steering loop proportional gain (actuator command per rad of error)";
    STR_KI: Float = 0.5, [0, 100], "1/(rad·s)", NONE, "Steering loop integral gain";
    STR_KD: Float = 0.0, [0, 10], "s/rad", NONE, "Steering loop derivative gain";
    STR_FILT: Float = 0.0, [0, 1], "s", NONE, "Steering loop derivative filter time constant";
    STR_MAX_DEG: Float = 30.0, [1, 60], "deg", NONE, "Largest steering angle the loops may ask for (must not exceed the mechanical stop)";
    STR_STOP_DEG: Float = 35.0, [1, 80], "deg", NONE, "Mechanical steering stop";
    // --- curvature (trajectory) loop -----------------------------------
    CRV_KP: Float = 0.3, [0, 10], "rad·m", NONE, "Curvature loop proportional gain (steering rad per 1/m of error)";
    CRV_KI: Float = 0.6, [0, 50], "rad·m/s", NONE, "Curvature loop integral gain";
    CRV_KD: Float = 0.0, [0, 10], "rad·m·s", NONE, "Curvature loop derivative gain";
    CRV_FILT: Float = 0.0, [0, 1], "s", NONE, "Curvature loop derivative filter time constant";
    CRV_FF_ENABLE: Int = 1, [0, 1], "", NONE, "Geometric feed-forward atan(L·κ) from the curvature reference";
    CRV_MIN_SPEED: Float = 0.3, [0.01, 5], "m/s", NONE, "Below this speed the measured curvature is not trusted: feed-forward only";
    CRV_REF_TC: Float = 0.1, [0, 2], "s", NONE, "Curvature reference prefilter time constant (the feed-forward follows the filtered reference, so the steering loop is not stepped)";
    CRV_MODEL_TC: Float = 0.12, [0, 2], "s", NONE, "Expected lag of the measured curvature behind the feed-forward: the PID corrects only the difference from this model";
    TURN_MAX_G: Float = 0.3, [0.05, 2], "g", NONE, "Lateral acceleration limit (curvature is limited to a/v²)";
    // --- vehicle geometry and sensors -----------------------------------
    VEH_WHEELBASE: Float = 1.0, [0.1, 5], "m", NONE, "Wheelbase L: front wheel to rear axle";
    VEH_TRACK: Float = 0.7, [0.1, 3], "m", NONE, "Rear track d: distance between the rear wheels";
    WHL_RADIUS: Float = 0.15, [0.01, 1], "m", NONE, "Rear wheel radius r";
    WHL_DRV_RADIUS: Float = 0.15, [0.01, 1], "m", NONE, "Driven front wheel radius: turns the board's Hall wheel speed (HAS_DRIVE_SPEED) into a rim speed, compared with the free rear wheels for slip";
    ENC_CPR: Float = 2048, [1, 1000000], "counts/rev", NONE, "Encoder counts per rear-wheel revolution";
    // --- navigation -----------------------------------------------------
    CRUISE_SPEED: Float = 2.0, [0, 10], "m/s", NONE, "Default speed in AUTO, GUIDED and RTL";
    WP_SPEED: Float = 0.0, [0, 10], "m/s", NONE, "Waypoint speed (0: use CRUISE_SPEED)";
    RTL_SPEED: Float = 0.0, [0, 10], "m/s", NONE, "Return speed (0: use WP_SPEED or CRUISE_SPEED)";
    WP_RADIUS: Float = 1.0, [0.1, 100], "m", NONE, "Waypoint acceptance radius";
    SRTL_POINTS: Int = 300, [0, 2000], "", REBOOT, "SmartRTL: points of the driven path kept for the way back (0: SmartRTL off); a path that does not fit after simplification makes SmartRTL unavailable until the next arming";
    SRTL_ACCURACY: Float = 2.0, [0.1, 10], "m", REBOOT, "SmartRTL: a point is recorded each time the rover has moved this far; simplification and loop pruning keep the way back within this distance of the driven path";
    LOIT_RADIUS: Float = 2.0, [0, 20], "m", NONE, "LOITER: the rover stands still within this distance of its point and drives back when pushed further out";
    NAV_LOOKAHEAD: Float = 1.5, [0.2, 20], "m", NONE, "Minimum look-ahead distance of the path follower";
    NAV_LOOK_TIME: Float = 0.6, [0, 5], "s", NONE, "Look-ahead time: look-ahead grows by speed × this";
    NAV_STOP_TIME: Float = 2.5, [0.1, 20], "s", NONE, "Stopping slope: speed falls 1 m/s per this many metres before a stop (a rover without brakes coasts with the motor's slow time constant)";
    NAV_PREVIEW: Float = 0.3, [0, 2], "s", NONE, "Curvature feed-forward preview time (steering lag compensation)";
    NAV_TURN_SPEED: Float = 1.0, [0.1, 10], "m/s", NONE, "Speed through a corner too sharp for an inside fillet within the acceptance radius: the rover slows to this, drives through the corner and turns near the steering limit onto the next leg";
    NAV_ALGO: Int = 0, [0, 1], "", NONE, "Path follower: 0 fillets + curvature feed-forward + approach-angle law (docs/navigation.md), 1 pure pursuit (baseline, for comparison)";
    NAV_CORR_DIST: Float = 10.0, [0, 1000], "m", NONE, "Mission corridor: AUTO stops (NAV_CORR_ACT) when the rover stays farther than this from its leg's path for NAV_CORR_TIME; 10 m is the turning diameter plus 2.5 sigma of the worst 3D-fix receiver of the field envelope (0: off)";
    NAV_CORR_TIME: Float = 10.0, [0.5, 600], "s", NONE, "Mission corridor: how long the rover may stay outside NAV_CORR_DIST";
    NAV_CORR_STALL: Float = 60.0, [0, 3600], "s", NONE, "Mission corridor: AUTO stops when the distance to the waypoint it drives to has not shrunk by 0.5 m for this long (0: off)";
    NAV_CORR_ACT: Int = 1, [0, 2], "", NONE, "Mission corridor action: 0 report only, 1 HOLD, 2 RTL";
    // --- failsafes ------------------------------------------------------
    FS_GCS_ENABLE: Int = 0, [0, 2], "", NONE, "GCS failsafe: 0 off, 1 on, 2 on but continue in AUTO";
    FS_GCS_TIMEOUT: Float = 5.0, [1, 120], "s", NONE, "GCS heartbeat loss timeout";
    FS_ACTION: Int = 2, [0, 5], "", NONE, "Failsafe action, ArduPilot Rover's numbers: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL (RTL, then HOLD, if its path is unusable), 4 SmartRTL or HOLD, 5 disarm";
    FS_THR_TIMEOUT: Float = 1.5, [0.2, 30], "s", NONE, "Operator input (MANUAL_CONTROL / RC override) loss timeout in MANUAL and STEERING";
    FS_CRASH_CHECK: Int = 1, [0, 1], "", NONE, "Stall check: 1 switches to HOLD when throttle is commanded but the rover does not move";
    FS_CRASH_TIME: Float = 3.0, [0.5, 30], "s", NONE, "How long throttle without motion counts as a stall";
    FS_ENC_ENABLE: Int = 1, [0, 1], "", NONE, "Encoder checks: a wheel not counting, impossible speeds, left/right disagreement the steering does not explain";
    ENC_MAX_SPEED: Float = 10.0, [1, 100], "m/s", NONE, "Fastest believable wheel speed; faster counts as an encoder fault";
    BATT_LOW_VOLT: Float = 0.0, [0, 100], "V", NONE, "Low battery threshold on the bus voltage (0: off)";
    BATT_CRT_VOLT: Float = 0.0, [0, 100], "V", NONE, "Critical battery threshold on the bus voltage (0: off)";
    BATT_FS_LOW_ACT: Int = 1, [0, 5], "", NONE, "Low battery action: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL (else RTL, else HOLD), 4 SmartRTL or HOLD, 5 disarm";
    BATT_FS_CRT_ACT: Int = 2, [0, 5], "", NONE, "Critical battery action: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL (else RTL, else HOLD), 4 SmartRTL or HOLD, 5 disarm";
    FENCE_ENABLE: Int = 0, [0, 1], "", NONE, "Geofence: 1 enforces the circle around home and the uploaded zones that FENCE_TYPE selects (MAV_CMD_DO_FENCE_ENABLE sets it too)";
    FENCE_TYPE: Int = 6, [0, 7], "", NONE, "Geofence types, ArduPilot's bits: 2 circle of FENCE_RADIUS around home; 4 the inclusion and exclusion zones uploaded as the FENCE list (polygons and circles); 1 altitude (ignored on a rover)";
    FENCE_RADIUS: Float = 300.0, [1, 100000], "m", NONE, "Geofence circle radius around home";
    FENCE_ACTION: Int = 1, [0, 4], "", NONE, "Geofence breach action, ArduPilot Rover's numbers: 0 report only, 1 RTL (HOLD if RTL is impossible), 2 HOLD, 3 SmartRTL (RTL, then HOLD, if its path is unusable), 4 SmartRTL or HOLD";
    FENCE_MARGIN: Float = 2.0, [0, 100], "m", NONE, "Geofence margin: a breach is declared when the rover, braking now from its speed, would stop closer than this to a boundary; mission legs and GUIDED targets must keep this far from every boundary";
    OA_TYPE: Int = 2, [0, 2], "", NONE, "Routes around the fence's exclusion zones (and inside its inclusion zones): 0 off, a mission leg or GUIDED target that crosses a zone is refused; 2 shortest route over the zones grown by FENCE_MARGIN, as ArduPilot's Dijkstra (1, BendyRuler, is not available and acts as 0)";
    RALLY_LIMIT_KM: Float = 0.3, [0, 100], "km", NONE, "RTL drives to the nearest rally point unless it is further than this (then home; 0: no limit)";
    RALLY_INCL_HOME: Int = 1, [0, 1], "", NONE, "1: home counts as a rally point, RTL goes there when it is nearer than every rally point";
    BATT_LOW_TIMER: Float = 10.0, [0, 120], "s", NONE, "How long the voltage must stay below a threshold to trigger";
    // --- open-loop experiments (MAV_CMD_USER_1) ------------------------
    EXP_SPEED_MAX: Float = 3.0, [0.1, 10], "m/s", NONE, "Open-loop experiment: a measured speed above this aborts it to HOLD";
    EXP_SETTLE: Float = 10.0, [0, 60], "s", NONE, "Open-loop experiment: time at the operating-point voltage before the excitation starts";
    // --- logging ----------------------------------------------------------
    LOG_LOOP: Int = 1, [0, 1], "", REBOOT, "1: record every control tick to <state dir>/logs (loop-NNNNNN.tplog; `trikepilot log export`)";
    LOG_MAX_MB: Float = 16.0, [0.1, 1000], "MB", REBOOT, "Size at which the loop log starts a new file (the 8 newest are kept)";
    // --- estimation (GNSS + wheel odometry) ------------------------------
    EK3_ENABLE: Int = 1, [0, 1], "", NONE, "Position estimator: 0 wheel odometry only (dead reckoning from home, indoors or without GNSS), 1 fuse GNSS with the wheel odometry (docs/estimation.md)";
    EK3_POSNE_M_NSE: Float = 0.5, [0.01, 100], "m", NONE, "GNSS horizontal position noise, 1σ, used when the receiver reports no accuracy";
    EK3_VELNE_M_NSE: Float = 0.3, [0.01, 10], "m/s", NONE, "GNSS velocity noise, 1σ, used when the receiver reports no speed accuracy";
    EK3_POS_I_GATE: Int = 500, [100, 1000], "%", NONE, "GNSS position innovation gate in hundredths of a standard deviation (500: a fix more than 5σ from the prediction is rejected)";
    EK3_VEL_I_GATE: Int = 500, [100, 1000], "%", NONE, "GNSS velocity innovation gate in hundredths of a standard deviation";
    EK_ODO_NSE: Float = 0.02, [0, 1], "m/√m", NONE, "Odometry distance noise: the 1σ error of the distance rolled grows by this per √metre (slip the scale state does not explain)";
    EK_YAW_NSE: Float = 0.001, [0, 1], "rad/√m", NONE, "Odometry heading noise: the 1σ heading error grows by this per √metre rolled";
    EK_LAT_NSE: Float = 0.005, [0, 1], "m/√m", NONE, "Sideways position noise: the 1σ grows by this per √metre rolled (lateral slip the wheels do not see)";
    EK_SCALE_NSE: Float = 0.003, [0, 0.1], "1/√m", NONE, "Random walk of the odometry scale (grip changing along the ground: patches of lower grip), per √metre rolled";
    EK_CRV_NSE: Float = 0.0001, [0, 0.1], "rad/m/√m", NONE, "Random walk of the odometry heading drift (curvature bias, e.g. a wheel-radius mismatch), per √metre rolled";
    EK_OUT_TC: Float = 0.25, [0, 10], "s", NONE, "Time constant over which a GNSS correction reaches the pose navigation uses, so that fixes never make it jump (0: at once; ArduPilot's EK3_TAU_OUTPUT is 0.25 s too)";
    EK_FIX_DECORR: Float = 2.5, [0, 600], "s", NONE, "Time over which the error of a fix without fixed RTK ambiguities (3D, DGPS, RTK float) decorrelates: fixes closer together are fused as one independent fix per this time, so that a receiver's wandering error is not averaged away as if white (0: every fix independent; RTK fixed always is)";
    EK_RESET_TIME: Float = 5.0, [1, 120], "s", NONE, "GNSS positions rejected by the gate for this long: the estimate is reset onto them (a real divergence rather than a glitch)";
    EK_POS_MAX: Float = 2.0, [0.05, 100], "m", NONE, "The estimate is usable while its horizontal position error, 1σ, is below this";
    EK_GPS_TIMEOUT: Float = 90.0, [1, 3600], "s", NONE, "The estimate is usable while a GNSS position was fused within this time (dead reckoning bridges outages up to it)";
    EK_DELAY_EST: Int = 1, [0, 1], "", NONE, "1: measure the GNSS receiver's latency online (40 to 300 ms, starting from GPS_DELAY_MS or the protocol's typical delay) and fuse fixes at the epoch it gives; 0: trust GPS_DELAY_MS";
    EK_NSE_ADAPT: Float = 30.0, [1, 1000], "", NONE, "Largest factor by which the GNSS innovations may raise the odometry noises (EK_ODO_NSE, EK_YAW_NSE, EK_LAT_NSE, EK_SCALE_NSE, EK_CRV_NSE) when the ground is worse than they say (1: never adapt)";
    EK_GYRO_USE: Int = 1, [0, 1], "", NONE, "1: turn the heading with the motor board's yaw gyro when it has one (HAS_YAW_GYRO), its bias estimated; 0: ignore the gyro, the rear wheels give the heading";
    EK_GYR_NSE: Float = 0.001, [0, 0.1], "rad/√s", NONE, "Gyro angle random walk: the 1σ heading error the gyro's white noise adds grows by this per √second";
    EK_GYR_BNSE: Float = 0.00002, [0, 0.01], "rad/s/√s", NONE, "Gyro bias random walk (the bias drifting with temperature), per √second";
    EK_GYR_SCL: Float = 0.01, [0.0001, 0.2], "", NONE, "Gyro scale-factor error, 1σ before it is learned (fraction: the gyro reads 1 + this times the true rate); the filter estimates it from the fixes in turns";
    EK_HALL_USE: Int = 1, [0, 1], "", NONE, "1: correct the odometry scale with the motor board's Hall speed when it has one (HAS_DRIVE_SPEED): the driven wheel's spin over the rear wheels tells the slip, in the share learned from the receiver's velocity; 0: it only raises the distance noise where the slip changes";
    EK_HALL_SCL_NSE: Float = 0.01, [0, 0.1], "1/√m", NONE, "Random walk of the odometry scale while the Hall speed corrects it (EK_HALL_USE): the grip's changes are measured tick by tick, so the scale may follow them as fast as the ground changes (EK_SCALE_NSE otherwise)";
    // --- GNSS receiver ----------------------------------------------------
    GPS_TYPE: Int = 1, [0, 14], "", NONE, "GNSS receiver (ArduPilot's numbers): 0 none, 1 auto-detect UBX or NMEA and the baud, 2 u-blox UBX, 5 NMEA 0183, 14 MAVLink GPS_INPUT from a companion computer";
    GPS_AUTO_CONFIG: Int = 1, [0, 1], "", NONE, "1: configure a u-blox receiver at start (CFG-VALSET: rate and NAV-PVT output); 0: use it as it is configured";
    GPS_RATE_MS: Int = 200, [50, 1000], "ms", NONE, "Navigation rate asked of a u-blox receiver (200: 5 Hz; RTK receivers do 100: 10 Hz)";
    GPS_DELAY_MS: Int = 0, [0, 1000], "ms", NONE, "Time from the receiver's measurement to its message arriving, compensated by the estimator (0: the protocol's typical delay, 120 ms UBX, 200 ms NMEA)";
    FS_EKF_ACTION: Int = 1, [0, 3], "", NONE, "Estimate-lost failsafe (EK3_ENABLE 1, in AUTO, GUIDED and RTL): 0 off, 1 HOLD, 2 report only, 3 HOLD until the estimate is usable again, then the interrupted mode goes on (unless the operator changed mode meanwhile)";
    // --- arming ---------------------------------------------------------
    ARMING_CHECK: Int = 1, [1, 1], "", RO, "Arming checks: 1 all enabled (ArduPilot's meaning; they cannot be disabled)";
    // --- simulator (SITL plant) -----------------------------------------
    SIM_DC_GAIN: Float = 0.3, [0.01, 10], "(m/s)/V", REBOOT, "Plant DC gain (paper gives none: 0.3 → K ≈ 0.2357)";
    SIM_ZERO: Float = 2.8, [0.01, 100], "1/s", REBOOT, "Plant zero z of (s+z)";
    SIM_POLE1: Float = 0.44, [0.01, 100], "1/s", REBOOT, "Plant pole p1 of (s+p1)";
    SIM_POLE2: Float = 5.0, [0.01, 100], "1/s", REBOOT, "Plant pole p2 of (s+p2)";
    SIM_DELAY: Float = 0.3, [0, 2], "s", REBOOT, "Plant dead time";
    SIM_OP_V: Float = 11.0, [0, 48], "V", REBOOT, "Operating-point voltage of the static motor map";
    SIM_OP_SPEED: Float = 1.0, [0, 10], "m/s", REBOOT, "Operating-point speed of the static motor map";
    SIM_LIN_V: Float = 10.0, [0, 48], "V", REBOOT, "Width of the linear range above the operating point";
    SIM_SPEED_MAX: Float = 5.0, [0.1, 20], "m/s", REBOOT, "Speed the saturating motor approaches";
    SIM_BATT_V: Float = 48.0, [1, 65], "V", NONE, "Bus voltage (live: lower it to test the battery failsafe); at most 65 V, what the board protocol carries (u16 in mV)";
    SIM_FAULT: Int = 0, [0, 15], "", NONE, "Injected faults (bits, live): 1 left encoder stuck, 2 right encoder stuck, 4 encoder glitch, 8 rover blocked";
    SIM_STR_RATE: Float = 120.0, [1, 1000], "deg/s", REBOOT, "Steering motor top rate at full command";
    SIM_STR_TAU: Float = 0.05, [0, 1], "s", REBOOT, "Steering motor time constant";
    SIM_STR_STOP: Float = 35.0, [1, 80], "deg", REBOOT, "Mechanical steering stop";
    SIM_WHEELBASE: Float = 1.0, [0.1, 5], "m", REBOOT, "Simulated wheelbase";
    SIM_TRACK: Float = 0.7, [0.1, 3], "m", REBOOT, "Simulated rear track";
    SIM_WHL_RADIUS: Float = 0.15, [0.01, 1], "m", REBOOT, "Simulated rear wheel radius";
    SIM_ENC_CPR: Float = 2048, [1, 1000000], "counts/rev", REBOOT, "Simulated encoder counts per revolution";
    SIM_SPEED_NOISE: Float = 0.0, [0, 1], "m/s", REBOOT, "Standard deviation of speed disturbance noise";
    SIM_SLIP: Float = 0.02, [0, 0.5], "", REBOOT, "Fraction of rear-wheel slip (encoders under-read by up to this)";
    SIM_SEED: Int = 1, [0, 2147483647], "", REBOOT, "Random seed of the simulator";
    SIM_STEP: Float = 0.025, [0.0005, 0.05], "s", REBOOT, "Simulator integration step, at most: the step used is the longest that divides LOOP_PERIOD evenly, and at most 5 ms under a simulated motor board (SITL, sim-board) so that the board keeps its timers";
    SIM_BRD_REVERSE: Int = 1, [0, 1], "", REBOOT, "Simulated motor board reports CAN_REVERSE (negative duty drives backwards); 0: it does not, and takes negative duty as 0";
    SIM_BRD_DROP: Float = 0.0, [0, 1], "", REBOOT, "Simulated motor board: fraction of frames lost on the serial line, each direction";
    SIM_BRD_CORRUPT: Float = 0.0, [0, 0.1], "", REBOOT, "Simulated motor board: probability that a byte on the serial line is corrupted, each direction";
    SIM_SLIP_PATCH: Float = 0.02, [0, 0.5], "", REBOOT, "Extra rear-wheel slip in patches of lower grip: each SIM_PATCH_LEN stretch of ground has, with probability 0.3, up to this much more slip (seeded)";
    SIM_PATCH_LEN: Float = 5.0, [0.5, 1000], "m", REBOOT, "Length of a stretch of ground with one grip (SIM_SLIP_PATCH)";
    SIM_SLIP_LAT: Float = 0.005, [0, 0.2], "s", REBOOT, "Lateral slip in turns: the rover drifts outwards at this many m/s per m/s² of lateral acceleration";
    SIM_WHL_R_ERR: Float = 0.005, [-0.05, 0.05], "", REBOOT, "Left/right rear-wheel radius mismatch (fraction): the left wheel is larger by half of it, the right smaller, than WHL_RADIUS assumes";
    SIM_UNDUL_V: Float = 1.0, [0, 20], "V", REBOOT, "Terrain undulation: amplitude of the road-slope disturbance on the velocity plant, as an equivalent motor voltage";
    SIM_UNDUL_LEN: Float = 8.0, [0.5, 1000], "m", REBOOT, "Terrain undulation wavelength along the path";
    SIM_GYRO: Int = 1, [0, 1], "", REBOOT, "The simulated motor board carries a yaw-rate gyro (HAS_YAW_GYRO); 0 takes it away";
    SIM_GYR_BIAS: Float = 0.005, [-0.1, 0.1], "rad/s", REBOOT, "Simulated gyro: turn-on bias at 20 °C";
    SIM_GYR_NOISE: Float = 0.0005, [0, 0.1], "rad/s/√Hz", REBOOT, "Simulated gyro: white rate noise density (angle random walk)";
    SIM_GYR_SCALE: Float = 0.005, [-0.1, 0.1], "", REBOOT, "Simulated gyro: scale-factor error (fraction)";
    SIM_GYR_TDRIFT: Float = 0.0002, [-0.01, 0.01], "rad/s/°C", REBOOT, "Simulated gyro: bias change per °C; the board warms from 20 °C by 20 °C with a 15 min time constant";
    SIM_HALL: Int = 1, [0, 1], "", REBOOT, "The simulated motor board measures the drive motor's speed from its Hall sensors (HAS_DRIVE_SPEED); 0 takes it away";
    SIM_HALL_NSE: Float = 0.02, [0, 0.5], "", REBOOT, "Simulated Hall speed: white noise, 1σ as a fraction of the speed (the few Hall edges per sample)";
    SIM_SPIN_RATIO: Float = 1.0, [0, 5], "", REBOOT, "Simulated ground: the driven front wheel spins on it by this many times the slip the rear wheels under-read it by (1: as much)";
    SIM_DRV_R_ERR: Float = 0.0, [-0.05, 0.05], "", REBOOT, "Simulated driven front wheel: its radius is larger than WHL_DRV_RADIUS by this fraction (its Hall speed reads that much slow)";
    SIM_GPS_TYPE: Int = 6, [0, 6], "", REBOOT, "Simulated GNSS receiver fix type: 0 none, 3 3D fix, 5 RTK float, 6 RTK fixed (MAVLink GPS_FIX_TYPE)";
    SIM_GPS_HZ: Float = 10.0, [1, 20], "Hz", REBOOT, "Simulated GNSS update rate";
    SIM_GPS_LAG: Float = 0.12, [0, 1], "s", REBOOT, "Simulated GNSS latency: a fix arrives this long after its measurement epoch";
    SIM_GPS_NOISE: Float = 0.02, [0, 20], "m", REBOOT, "Simulated GNSS horizontal white noise, 1σ per axis";
    SIM_GPS_BIAS: Float = 0.01, [0, 20], "m", REBOOT, "Simulated GNSS slowly wandering bias, 1σ per axis (first-order Gauss-Markov)";
    SIM_GPS_BIAS_TC: Float = 60.0, [1, 3600], "s", REBOOT, "Correlation time of the simulated GNSS bias wander";
    SIM_GPS_VNOISE: Float = 0.05, [0, 5], "m/s", REBOOT, "Simulated GNSS velocity noise, 1σ per axis";
    SIM_GPS_OUT_T: Float = 0.0, [0, 1000000], "s", REBOOT, "Simulated GNSS outage start time (0: no outage)";
    SIM_GPS_OUT_LEN: Float = 0.0, [0, 1000000], "s", REBOOT, "Simulated GNSS outage duration";
    SIM_GPS_GLT_T: Float = 0.0, [0, 1000000], "s", REBOOT, "Simulated GNSS glitch start time (0: no glitch)";
    SIM_GPS_GLT_LEN: Float = 0.0, [0, 1000], "s", REBOOT, "Simulated GNSS glitch duration";
    SIM_GPS_GLT_M: Float = 0.0, [0, 1000], "m", REBOOT, "Simulated GNSS glitch: the reported position jumps this far North for SIM_GPS_GLT_LEN";
}

impl P {
    /// The definition of this parameter.
    pub fn def(self) -> &'static ParamDef {
        &TABLE[self as usize]
    }
}

/// Look a parameter up by name (exact, case-sensitive, as MAVLink does).
pub fn find(name: &str) -> Option<usize> {
    TABLE.iter().position(|d| d.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_consistent() {
        let mut names = std::collections::HashSet::new();
        for d in TABLE {
            assert!(d.name.len() <= 16, "{} longer than 16", d.name);
            assert!(names.insert(d.name), "duplicate {}", d.name);
            assert!(
                d.min <= d.default && d.default <= d.max,
                "{} default out of range",
                d.name
            );
            if d.kind == ParamKind::Int {
                assert_eq!(d.default.fract(), 0.0, "{}", d.name);
            }
            assert!(!d.description.is_empty());
        }
        assert_eq!(P::SYSID_THISMAV.def().name, "SYSID_THISMAV");
        assert_eq!(find("VEL_KP"), Some(P::VEL_KP as usize));
        assert_eq!(find("NOPE"), None);
    }
}
