<?xml version="1.0" encoding="utf-8"?>
<!-- trikepilot parameters, generated from the parameter table by `trikepilot params metadata` (XML format); a test checks it matches the code -->
<paramfile>
<vehicles>
<parameters name="Rover">
<param humanName="MAVLink system id of this vehicle" name="Rover:SYSID_THISMAV" documentation="MAVLink system id of this vehicle" user="Standard">
<field name="Range">1 255</field>
</param>
<param humanName="System id of the ground station whose heartbeat counts for the GCS failsafe and, with SYSID_ENFORCE, the only one obeyed" name="Rover:SYSID_MYGCS" documentation="System id of the ground station whose heartbeat counts for the GCS failsafe and, with SYSID_ENFORCE, the only one obeyed" user="Standard">
<field name="Range">1 255</field>
</param>
<param humanName="1: accept commands only from SYSID_MYGCS" name="Rover:SYSID_ENFORCE" documentation="1: accept commands only from SYSID_MYGCS" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Parameter store format version" name="Rover:FORMAT_VERSION" documentation="Parameter store format version" user="Advanced">
<field name="Range">1 1</field>
<field name="ReadOnly">True</field>
</param>
<param humanName="Control loop period T" name="Rover:LOOP_PERIOD" documentation="Control loop period T (the paper&apos;s 0.05 s)" user="Advanced">
<field name="Range">0.005 0.2</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Velocity loop proportional gain" name="Rover:VEL_KP" documentation="Velocity loop proportional gain" user="Standard">
<field name="Range">0 200</field>
<field name="Units">V/(m/s)</field>
</param>
<param humanName="Velocity loop integral gain" name="Rover:VEL_KI" documentation="Velocity loop integral gain" user="Standard">
<field name="Range">0 500</field>
<field name="Units">V/m</field>
</param>
<param humanName="Velocity loop derivative gain" name="Rover:VEL_KD" documentation="Velocity loop derivative gain" user="Standard">
<field name="Range">0 50</field>
<field name="Units">V·s²/m</field>
</param>
<param humanName="Velocity loop derivative filter time constant" name="Rover:VEL_FILT" documentation="Velocity loop derivative filter time constant (0: pure backward difference)" user="Standard">
<field name="Range">0 1</field>
<field name="Units">s</field>
</param>
<param humanName="Feed-forward from the inverse static motor map: 0 off, 1 dead-zone voltage only" name="Rover:VEL_FF_ENABLE" documentation="Feed-forward from the inverse static motor map: 0 off, 1 dead-zone voltage only (keeps the designed response), 2 full inverse map" user="Standard">
<field name="Range">0 2</field>
</param>
<param humanName="Motor voltage at the operating point" name="Rover:VEL_OP_V" documentation="Motor voltage at the operating point (paper: 11 V = 21 % of 48 V)" user="Standard">
<field name="Range">0 48</field>
<field name="Units">V</field>
</param>
<param humanName="Speed at the operating point" name="Rover:VEL_OP_SPEED" documentation="Speed at the operating point" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Static gain of the motor map around the operating point" name="Rover:VEL_GAIN" documentation="Static gain of the motor map around the operating point" user="Standard">
<field name="Range">0.01 10</field>
<field name="Units">(m/s)/V</field>
</param>
<param humanName="Largest voltage correction the velocity PID may add or remove" name="Rover:VEL_PID_MAX" documentation="Largest voltage correction the velocity PID may add or remove" user="Standard">
<field name="Range">0 48</field>
<field name="Units">V</field>
</param>
<param humanName="Lowest BLDC duty on a motor board that reports CAN_REVERSE: braking and reverse down to this" name="Rover:VEL_DUTY_MIN" documentation="Lowest BLDC duty on a motor board that reports CAN_REVERSE: braking and reverse down to this (0: never); a board that does not report it is driven in [0, VEL_DUTY_MAX] and coasts to a stop" user="Standard">
<field name="Range">-1 0</field>
</param>
<param humanName="Highest BLDC duty" name="Rover:VEL_DUTY_MAX" documentation="Highest BLDC duty" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Speed reference acceleration limit" name="Rover:VEL_ACCEL_MAX" documentation="Speed reference acceleration limit (0: none)" user="Standard">
<field name="Range">0 20</field>
<field name="Units">m/s/s</field>
</param>
<param humanName="Speed reference deceleration limit" name="Rover:VEL_DECEL_MAX" documentation="Speed reference deceleration limit (0: none)" user="Standard">
<field name="Range">0 20</field>
<field name="Units">m/s/s</field>
</param>
<param humanName="Braking feed-forward along the VEL_DECEL_MAX ramp when the board can reverse" name="Rover:VEL_BRAKE_FF" documentation="Braking feed-forward along the VEL_DECEL_MAX ramp when the board can reverse (VEL_DUTY_MIN &lt; 0), from the VEL_SM_* plant model" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Highest speed any mode may ask for" name="Rover:VEL_SPEED_MAX" documentation="Highest speed any mode may ask for (the motor&apos;s linear range)" user="Standard">
<field name="Range">0.1 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Speed the saturating motor approaches" name="Rover:VEL_SAT_SPEED" documentation="Speed the saturating motor approaches (`trikepilot linearity`): voltage beyond what the linear map needs for it gives no more speed (0: no saturation model)" user="Standard">
<field name="Range">0 20</field>
<field name="Units">m/s</field>
</param>
<param humanName="Velocity loop back-calculation anti-windup: the integrator gives back the voltage asked beyond VEL_SAT_SPEED&apos;s with this time constant" name="Rover:VEL_AW_TT" documentation="Velocity loop back-calculation anti-windup: the integrator gives back the voltage asked beyond VEL_SAT_SPEED&apos;s with this time constant (0: off)" user="Standard">
<field name="Range">0 100</field>
<field name="Units">s</field>
</param>
<param humanName="On a board that can reverse, a voltage the velocity loop asks below the motor&apos;s dead zone is driven reversed past it, so the map stays linear through zero speed" name="Rover:VEL_DZ_INV" documentation="On a board that can reverse, a voltage the velocity loop asks below the motor&apos;s dead zone is driven reversed past it, so the map stays linear through zero speed (0: off)" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Bus voltage assumed when the board does not report one" name="Rover:BATT_NOMINAL_V" documentation="Bus voltage assumed when the board does not report one" user="Standard">
<field name="Range">1 100</field>
<field name="Units">V</field>
</param>
<param humanName="Velocity loop delay compensation: 1 runs a Smith predictor" name="Rover:VEL_SMITH" documentation="Velocity loop delay compensation: 1 runs a Smith predictor (PI with VEL_KP, VEL_KI around the VEL_SM_* model; VEL_KD unused)" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Smith loop: set-point weight b of the PI&apos;s proportional term, u = Kp" name="Rover:VEL_SM_B" documentation="Smith loop: set-point weight b of the PI&apos;s proportional term, u = Kp (b r − y) + I (1: the plain PI; `design --structure smith-pi` chooses it)" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Smith predictor model: DC gain" name="Rover:VEL_SM_GAIN" documentation="Smith predictor model: DC gain" user="Standard">
<field name="Range">0.01 10</field>
<field name="Units">(m/s)/V</field>
</param>
<param humanName="Smith predictor model: zero z of" name="Rover:VEL_SM_ZERO" documentation="Smith predictor model: zero z of (s+z)" user="Standard">
<field name="Range">0.01 100</field>
<field name="Units">1/s</field>
</param>
<param humanName="Smith predictor model: pole p1 of" name="Rover:VEL_SM_POLE1" documentation="Smith predictor model: pole p1 of (s+p1)" user="Standard">
<field name="Range">0.01 100</field>
<field name="Units">1/s</field>
</param>
<param humanName="Smith predictor model: pole p2 of" name="Rover:VEL_SM_POLE2" documentation="Smith predictor model: pole p2 of (s+p2)" user="Standard">
<field name="Range">0.01 100</field>
<field name="Units">1/s</field>
</param>
<param humanName="Smith predictor model: dead time" name="Rover:VEL_SM_DELAY" documentation="Smith predictor model: dead time" user="Standard">
<field name="Range">0 2</field>
<field name="Units">s</field>
</param>
<param humanName="Top of the motor&apos;s linear range" name="Rover:VEL_LIN_MAX_V" documentation="Top of the motor&apos;s linear range (`trikepilot linearity`; paper: 11 V + 10 V): the Smith predictor&apos;s model is driven by the voltage clipped to the static map&apos;s linear range, from the dead-zone voltage to this one" user="Standard">
<field name="Range">0 100</field>
<field name="Units">V</field>
</param>
<param humanName="Velocity gain schedule: 1 takes the PID gains from the VEL_SCHn_* points, interpolated by the measured speed" name="Rover:VEL_SCH_ENABLE" documentation="Velocity gain schedule: 1 takes the PID gains from the VEL_SCHn_* points, interpolated by the measured speed (held beyond the first and last; `trikepilot tune --schedule`)" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Gain schedule point 1: operating speed" name="Rover:VEL_SCH1_SPD" documentation="Gain schedule point 1: operating speed (0: point unused)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Gain schedule point 1: proportional gain" name="Rover:VEL_SCH1_KP" documentation="Gain schedule point 1: proportional gain" user="Standard">
<field name="Range">0 200</field>
<field name="Units">V/(m/s)</field>
</param>
<param humanName="Gain schedule point 1: integral gain" name="Rover:VEL_SCH1_KI" documentation="Gain schedule point 1: integral gain" user="Standard">
<field name="Range">0 500</field>
<field name="Units">V/m</field>
</param>
<param humanName="Gain schedule point 1: derivative gain" name="Rover:VEL_SCH1_KD" documentation="Gain schedule point 1: derivative gain" user="Standard">
<field name="Range">0 50</field>
<field name="Units">V·s²/m</field>
</param>
<param humanName="Gain schedule point 2: operating speed" name="Rover:VEL_SCH2_SPD" documentation="Gain schedule point 2: operating speed (0: point unused)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Gain schedule point 2: proportional gain" name="Rover:VEL_SCH2_KP" documentation="Gain schedule point 2: proportional gain" user="Standard">
<field name="Range">0 200</field>
<field name="Units">V/(m/s)</field>
</param>
<param humanName="Gain schedule point 2: integral gain" name="Rover:VEL_SCH2_KI" documentation="Gain schedule point 2: integral gain" user="Standard">
<field name="Range">0 500</field>
<field name="Units">V/m</field>
</param>
<param humanName="Gain schedule point 2: derivative gain" name="Rover:VEL_SCH2_KD" documentation="Gain schedule point 2: derivative gain" user="Standard">
<field name="Range">0 50</field>
<field name="Units">V·s²/m</field>
</param>
<param humanName="Gain schedule point 3: operating speed" name="Rover:VEL_SCH3_SPD" documentation="Gain schedule point 3: operating speed (0: point unused)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Gain schedule point 3: proportional gain" name="Rover:VEL_SCH3_KP" documentation="Gain schedule point 3: proportional gain" user="Standard">
<field name="Range">0 200</field>
<field name="Units">V/(m/s)</field>
</param>
<param humanName="Gain schedule point 3: integral gain" name="Rover:VEL_SCH3_KI" documentation="Gain schedule point 3: integral gain" user="Standard">
<field name="Range">0 500</field>
<field name="Units">V/m</field>
</param>
<param humanName="Gain schedule point 3: derivative gain" name="Rover:VEL_SCH3_KD" documentation="Gain schedule point 3: derivative gain" user="Standard">
<field name="Range">0 50</field>
<field name="Units">V·s²/m</field>
</param>
<param humanName="Gain schedule point 4: operating speed" name="Rover:VEL_SCH4_SPD" documentation="Gain schedule point 4: operating speed (0: point unused)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Gain schedule point 4: proportional gain" name="Rover:VEL_SCH4_KP" documentation="Gain schedule point 4: proportional gain" user="Standard">
<field name="Range">0 200</field>
<field name="Units">V/(m/s)</field>
</param>
<param humanName="Gain schedule point 4: integral gain" name="Rover:VEL_SCH4_KI" documentation="Gain schedule point 4: integral gain" user="Standard">
<field name="Range">0 500</field>
<field name="Units">V/m</field>
</param>
<param humanName="Gain schedule point 4: derivative gain" name="Rover:VEL_SCH4_KD" documentation="Gain schedule point 4: derivative gain" user="Standard">
<field name="Range">0 50</field>
<field name="Units">V·s²/m</field>
</param>
<param humanName="Steering loop proportional gain" name="Rover:STR_KP" documentation="Steering loop proportional gain (actuator command per rad of error)" user="Standard">
<field name="Range">0 100</field>
<field name="Units">1/rad</field>
</param>
<param humanName="Steering loop integral gain" name="Rover:STR_KI" documentation="Steering loop integral gain" user="Standard">
<field name="Range">0 100</field>
<field name="Units">1/(rad·s)</field>
</param>
<param humanName="Steering loop derivative gain" name="Rover:STR_KD" documentation="Steering loop derivative gain" user="Standard">
<field name="Range">0 10</field>
<field name="Units">s/rad</field>
</param>
<param humanName="Steering loop derivative filter time constant" name="Rover:STR_FILT" documentation="Steering loop derivative filter time constant" user="Standard">
<field name="Range">0 1</field>
<field name="Units">s</field>
</param>
<param humanName="Largest steering angle the loops may ask for" name="Rover:STR_MAX_DEG" documentation="Largest steering angle the loops may ask for (must not exceed the mechanical stop)" user="Standard">
<field name="Range">1 60</field>
<field name="Units">deg</field>
</param>
<param humanName="Mechanical steering stop" name="Rover:STR_STOP_DEG" documentation="Mechanical steering stop" user="Standard">
<field name="Range">1 80</field>
<field name="Units">deg</field>
</param>
<param humanName="Curvature loop proportional gain" name="Rover:CRV_KP" documentation="Curvature loop proportional gain (steering rad per 1/m of error)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">rad·m</field>
</param>
<param humanName="Curvature loop integral gain" name="Rover:CRV_KI" documentation="Curvature loop integral gain" user="Standard">
<field name="Range">0 50</field>
<field name="Units">rad·m/s</field>
</param>
<param humanName="Curvature loop derivative gain" name="Rover:CRV_KD" documentation="Curvature loop derivative gain" user="Standard">
<field name="Range">0 10</field>
<field name="Units">rad·m·s</field>
</param>
<param humanName="Curvature loop derivative filter time constant" name="Rover:CRV_FILT" documentation="Curvature loop derivative filter time constant" user="Standard">
<field name="Range">0 1</field>
<field name="Units">s</field>
</param>
<param humanName="Geometric feed-forward atan(L·κ) from the curvature reference" name="Rover:CRV_FF_ENABLE" documentation="Geometric feed-forward atan(L·κ) from the curvature reference" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Below this speed the measured curvature is not trusted: feed-forward only" name="Rover:CRV_MIN_SPEED" documentation="Below this speed the measured curvature is not trusted: feed-forward only" user="Standard">
<field name="Range">0.01 5</field>
<field name="Units">m/s</field>
</param>
<param humanName="Curvature reference prefilter time constant" name="Rover:CRV_REF_TC" documentation="Curvature reference prefilter time constant (the feed-forward follows the filtered reference, so the steering loop is not stepped)" user="Standard">
<field name="Range">0 2</field>
<field name="Units">s</field>
</param>
<param humanName="Expected lag of the measured curvature behind the feed-forward: the PID corrects only the difference from this model" name="Rover:CRV_MODEL_TC" documentation="Expected lag of the measured curvature behind the feed-forward: the PID corrects only the difference from this model" user="Standard">
<field name="Range">0 2</field>
<field name="Units">s</field>
</param>
<param humanName="Lateral acceleration limit" name="Rover:TURN_MAX_G" documentation="Lateral acceleration limit (curvature is limited to a/v²)" user="Standard">
<field name="Range">0.05 2</field>
<field name="Units">g</field>
</param>
<param humanName="Wheelbase L: front wheel to rear axle" name="Rover:VEH_WHEELBASE" documentation="Wheelbase L: front wheel to rear axle" user="Standard">
<field name="Range">0.1 5</field>
<field name="Units">m</field>
</param>
<param humanName="Rear track d: distance between the rear wheels" name="Rover:VEH_TRACK" documentation="Rear track d: distance between the rear wheels" user="Standard">
<field name="Range">0.1 3</field>
<field name="Units">m</field>
</param>
<param humanName="Rear wheel radius r" name="Rover:WHL_RADIUS" documentation="Rear wheel radius r" user="Standard">
<field name="Range">0.01 1</field>
<field name="Units">m</field>
</param>
<param humanName="Driven front wheel radius: turns the board&apos;s Hall wheel speed" name="Rover:WHL_DRV_RADIUS" documentation="Driven front wheel radius: turns the board&apos;s Hall wheel speed (HAS_DRIVE_SPEED) into a rim speed, compared with the free rear wheels for slip" user="Standard">
<field name="Range">0.01 1</field>
<field name="Units">m</field>
</param>
<param humanName="Encoder counts per rear-wheel revolution" name="Rover:ENC_CPR" documentation="Encoder counts per rear-wheel revolution" user="Standard">
<field name="Range">1 1000000</field>
<field name="Units">counts/rev</field>
</param>
<param humanName="Default speed in AUTO, GUIDED and RTL" name="Rover:CRUISE_SPEED" documentation="Default speed in AUTO, GUIDED and RTL" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Waypoint speed" name="Rover:WP_SPEED" documentation="Waypoint speed (0: use CRUISE_SPEED)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Return speed" name="Rover:RTL_SPEED" documentation="Return speed (0: use WP_SPEED or CRUISE_SPEED)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Waypoint acceptance radius" name="Rover:WP_RADIUS" documentation="Waypoint acceptance radius" user="Standard">
<field name="Range">0.1 100</field>
<field name="Units">m</field>
</param>
<param humanName="SmartRTL: points of the driven path kept for the way back" name="Rover:SRTL_POINTS" documentation="SmartRTL: points of the driven path kept for the way back (0: SmartRTL off); a path that does not fit after simplification makes SmartRTL unavailable until the next arming" user="Advanced">
<field name="Range">0 2000</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="SmartRTL: a point is recorded each time the rover has moved this far; simplification and loop pruning keep the way back within this distance of the driven path" name="Rover:SRTL_ACCURACY" documentation="SmartRTL: a point is recorded each time the rover has moved this far; simplification and loop pruning keep the way back within this distance of the driven path" user="Advanced">
<field name="Range">0.1 10</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="LOITER: the rover stands still within this distance of its point and drives back when pushed further out" name="Rover:LOIT_RADIUS" documentation="LOITER: the rover stands still within this distance of its point and drives back when pushed further out" user="Standard">
<field name="Range">0 20</field>
<field name="Units">m</field>
</param>
<param humanName="Minimum look-ahead distance of the path follower" name="Rover:NAV_LOOKAHEAD" documentation="Minimum look-ahead distance of the path follower" user="Standard">
<field name="Range">0.2 20</field>
<field name="Units">m</field>
</param>
<param humanName="Look-ahead time: look-ahead grows by speed × this" name="Rover:NAV_LOOK_TIME" documentation="Look-ahead time: look-ahead grows by speed × this" user="Standard">
<field name="Range">0 5</field>
<field name="Units">s</field>
</param>
<param humanName="Stopping slope: speed falls 1 m/s per this many metres before a stop" name="Rover:NAV_STOP_TIME" documentation="Stopping slope: speed falls 1 m/s per this many metres before a stop (a rover without brakes coasts with the motor&apos;s slow time constant)" user="Standard">
<field name="Range">0.1 20</field>
<field name="Units">s</field>
</param>
<param humanName="Curvature feed-forward preview time" name="Rover:NAV_PREVIEW" documentation="Curvature feed-forward preview time (steering lag compensation)" user="Standard">
<field name="Range">0 2</field>
<field name="Units">s</field>
</param>
<param humanName="Speed through a corner too sharp for an inside fillet within the acceptance radius: the rover slows to this, drives through the corner and turns near the steering limit onto the next leg" name="Rover:NAV_TURN_SPEED" documentation="Speed through a corner too sharp for an inside fillet within the acceptance radius: the rover slows to this, drives through the corner and turns near the steering limit onto the next leg" user="Standard">
<field name="Range">0.1 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Path follower: 0 fillets + curvature feed-forward + approach-angle law" name="Rover:NAV_ALGO" documentation="Path follower: 0 fillets + curvature feed-forward + approach-angle law (docs/navigation.md), 1 pure pursuit (baseline, for comparison)" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Mission corridor: AUTO stops" name="Rover:NAV_CORR_DIST" documentation="Mission corridor: AUTO stops (NAV_CORR_ACT) when the rover stays farther than this from its leg&apos;s path for NAV_CORR_TIME; 10 m is the turning diameter plus 2.5 sigma of the worst 3D-fix receiver of the field envelope (0: off)" user="Standard">
<field name="Range">0 1000</field>
<field name="Units">m</field>
</param>
<param humanName="Mission corridor: how long the rover may stay outside NAV_CORR_DIST" name="Rover:NAV_CORR_TIME" documentation="Mission corridor: how long the rover may stay outside NAV_CORR_DIST" user="Standard">
<field name="Range">0.5 600</field>
<field name="Units">s</field>
</param>
<param humanName="Mission corridor: AUTO stops when the distance to the waypoint it drives to has not shrunk by 0.5 m for this long" name="Rover:NAV_CORR_STALL" documentation="Mission corridor: AUTO stops when the distance to the waypoint it drives to has not shrunk by 0.5 m for this long (0: off)" user="Standard">
<field name="Range">0 3600</field>
<field name="Units">s</field>
</param>
<param humanName="Mission corridor action: 0 report only, 1 HOLD, 2 RTL" name="Rover:NAV_CORR_ACT" documentation="Mission corridor action: 0 report only, 1 HOLD, 2 RTL" user="Standard">
<field name="Range">0 2</field>
</param>
<param humanName="GCS failsafe: 0 off, 1 on, 2 on but continue in AUTO" name="Rover:FS_GCS_ENABLE" documentation="GCS failsafe: 0 off, 1 on, 2 on but continue in AUTO" user="Standard">
<field name="Range">0 2</field>
</param>
<param humanName="GCS heartbeat loss timeout" name="Rover:FS_GCS_TIMEOUT" documentation="GCS heartbeat loss timeout" user="Standard">
<field name="Range">1 120</field>
<field name="Units">s</field>
</param>
<param humanName="Failsafe action, ArduPilot Rover&apos;s numbers: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL" name="Rover:FS_ACTION" documentation="Failsafe action, ArduPilot Rover&apos;s numbers: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL (RTL, then HOLD, if its path is unusable), 4 SmartRTL or HOLD, 5 disarm" user="Standard">
<field name="Range">0 5</field>
</param>
<param humanName="Operator input" name="Rover:FS_THR_TIMEOUT" documentation="Operator input (MANUAL_CONTROL / RC override) loss timeout in MANUAL and STEERING" user="Standard">
<field name="Range">0.2 30</field>
<field name="Units">s</field>
</param>
<param humanName="Stall check: 1 switches to HOLD when throttle is commanded but the rover does not move" name="Rover:FS_CRASH_CHECK" documentation="Stall check: 1 switches to HOLD when throttle is commanded but the rover does not move" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="How long throttle without motion counts as a stall" name="Rover:FS_CRASH_TIME" documentation="How long throttle without motion counts as a stall" user="Standard">
<field name="Range">0.5 30</field>
<field name="Units">s</field>
</param>
<param humanName="Encoder checks: a wheel not counting, impossible speeds, left/right disagreement the steering does not explain" name="Rover:FS_ENC_ENABLE" documentation="Encoder checks: a wheel not counting, impossible speeds, left/right disagreement the steering does not explain" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Fastest believable wheel speed; faster counts as an encoder fault" name="Rover:ENC_MAX_SPEED" documentation="Fastest believable wheel speed; faster counts as an encoder fault" user="Standard">
<field name="Range">1 100</field>
<field name="Units">m/s</field>
</param>
<param humanName="Low battery threshold on the bus voltage" name="Rover:BATT_LOW_VOLT" documentation="Low battery threshold on the bus voltage (0: off)" user="Standard">
<field name="Range">0 100</field>
<field name="Units">V</field>
</param>
<param humanName="Critical battery threshold on the bus voltage" name="Rover:BATT_CRT_VOLT" documentation="Critical battery threshold on the bus voltage (0: off)" user="Standard">
<field name="Range">0 100</field>
<field name="Units">V</field>
</param>
<param humanName="Low battery action: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL" name="Rover:BATT_FS_LOW_ACT" documentation="Low battery action: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL (else RTL, else HOLD), 4 SmartRTL or HOLD, 5 disarm" user="Standard">
<field name="Range">0 5</field>
</param>
<param humanName="Critical battery action: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL" name="Rover:BATT_FS_CRT_ACT" documentation="Critical battery action: 0 none, 1 RTL, 2 HOLD, 3 SmartRTL (else RTL, else HOLD), 4 SmartRTL or HOLD, 5 disarm" user="Standard">
<field name="Range">0 5</field>
</param>
<param humanName="Geofence: 1 enforces the circle around home and the uploaded zones that FENCE_TYPE selects" name="Rover:FENCE_ENABLE" documentation="Geofence: 1 enforces the circle around home and the uploaded zones that FENCE_TYPE selects (MAV_CMD_DO_FENCE_ENABLE sets it too)" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Geofence types, ArduPilot&apos;s bits: 2 circle of FENCE_RADIUS around home; 4 the inclusion and exclusion zones uploaded as the FENCE list" name="Rover:FENCE_TYPE" documentation="Geofence types, ArduPilot&apos;s bits: 2 circle of FENCE_RADIUS around home; 4 the inclusion and exclusion zones uploaded as the FENCE list (polygons and circles); 1 altitude (ignored on a rover)" user="Standard">
<field name="Range">0 7</field>
</param>
<param humanName="Geofence circle radius around home" name="Rover:FENCE_RADIUS" documentation="Geofence circle radius around home" user="Standard">
<field name="Range">1 100000</field>
<field name="Units">m</field>
</param>
<param humanName="Geofence breach action, ArduPilot Rover&apos;s numbers: 0 report only, 1 RTL" name="Rover:FENCE_ACTION" documentation="Geofence breach action, ArduPilot Rover&apos;s numbers: 0 report only, 1 RTL (HOLD if RTL is impossible), 2 HOLD, 3 SmartRTL (RTL, then HOLD, if its path is unusable), 4 SmartRTL or HOLD" user="Standard">
<field name="Range">0 4</field>
</param>
<param humanName="Geofence margin: a breach is declared when the rover, braking now from its speed, would stop closer than this to a boundary; mission legs and GUIDED targets must keep this far from every boundary" name="Rover:FENCE_MARGIN" documentation="Geofence margin: a breach is declared when the rover, braking now from its speed, would stop closer than this to a boundary; mission legs and GUIDED targets must keep this far from every boundary" user="Standard">
<field name="Range">0 100</field>
<field name="Units">m</field>
</param>
<param humanName="Routes around the fence&apos;s exclusion zones" name="Rover:OA_TYPE" documentation="Routes around the fence&apos;s exclusion zones (and inside its inclusion zones): 0 off, a mission leg or GUIDED target that crosses a zone is refused; 2 shortest route over the zones grown by FENCE_MARGIN, as ArduPilot&apos;s Dijkstra (1, BendyRuler, is not available and acts as 0)" user="Standard">
<field name="Range">0 2</field>
</param>
<param humanName="RTL drives to the nearest rally point unless it is further than this" name="Rover:RALLY_LIMIT_KM" documentation="RTL drives to the nearest rally point unless it is further than this (then home; 0: no limit)" user="Standard">
<field name="Range">0 100</field>
<field name="Units">km</field>
</param>
<param humanName="1: home counts as a rally point, RTL goes there when it is nearer than every rally point" name="Rover:RALLY_INCL_HOME" documentation="1: home counts as a rally point, RTL goes there when it is nearer than every rally point" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="How long the voltage must stay below a threshold to trigger" name="Rover:BATT_LOW_TIMER" documentation="How long the voltage must stay below a threshold to trigger" user="Standard">
<field name="Range">0 120</field>
<field name="Units">s</field>
</param>
<param humanName="Open-loop experiment: a measured speed above this aborts it to HOLD" name="Rover:EXP_SPEED_MAX" documentation="Open-loop experiment: a measured speed above this aborts it to HOLD" user="Standard">
<field name="Range">0.1 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="Open-loop experiment: time at the operating-point voltage before the excitation starts" name="Rover:EXP_SETTLE" documentation="Open-loop experiment: time at the operating-point voltage before the excitation starts" user="Standard">
<field name="Range">0 60</field>
<field name="Units">s</field>
</param>
<param humanName="1: record every control tick to &lt;state dir&gt;/logs" name="Rover:LOG_LOOP" documentation="1: record every control tick to &lt;state dir&gt;/logs (loop-NNNNNN.tplog; `trikepilot log export`)" user="Advanced">
<field name="Range">0 1</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Size at which the loop log starts a new file" name="Rover:LOG_MAX_MB" documentation="Size at which the loop log starts a new file (the 8 newest are kept)" user="Advanced">
<field name="Range">0.1 1000</field>
<field name="Units">MB</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Position estimator: 0 wheel odometry only" name="Rover:EK3_ENABLE" documentation="Position estimator: 0 wheel odometry only (dead reckoning from home, indoors or without GNSS), 1 fuse GNSS with the wheel odometry (docs/estimation.md)" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="GNSS horizontal position noise, 1σ, used when the receiver reports no accuracy" name="Rover:EK3_POSNE_M_NSE" documentation="GNSS horizontal position noise, 1σ, used when the receiver reports no accuracy" user="Standard">
<field name="Range">0.01 100</field>
<field name="Units">m</field>
</param>
<param humanName="GNSS velocity noise, 1σ, used when the receiver reports no speed accuracy" name="Rover:EK3_VELNE_M_NSE" documentation="GNSS velocity noise, 1σ, used when the receiver reports no speed accuracy" user="Standard">
<field name="Range">0.01 10</field>
<field name="Units">m/s</field>
</param>
<param humanName="GNSS position innovation gate in hundredths of a standard deviation" name="Rover:EK3_POS_I_GATE" documentation="GNSS position innovation gate in hundredths of a standard deviation (500: a fix more than 5σ from the prediction is rejected)" user="Standard">
<field name="Range">100 1000</field>
<field name="Units">%</field>
</param>
<param humanName="GNSS velocity innovation gate in hundredths of a standard deviation" name="Rover:EK3_VEL_I_GATE" documentation="GNSS velocity innovation gate in hundredths of a standard deviation" user="Standard">
<field name="Range">100 1000</field>
<field name="Units">%</field>
</param>
<param humanName="Odometry distance noise: the 1σ error of the distance rolled grows by this per √metre" name="Rover:EK_ODO_NSE" documentation="Odometry distance noise: the 1σ error of the distance rolled grows by this per √metre (slip the scale state does not explain)" user="Standard">
<field name="Range">0 1</field>
<field name="Units">m/√m</field>
</param>
<param humanName="Odometry heading noise: the 1σ heading error grows by this per √metre rolled" name="Rover:EK_YAW_NSE" documentation="Odometry heading noise: the 1σ heading error grows by this per √metre rolled" user="Standard">
<field name="Range">0 1</field>
<field name="Units">rad/√m</field>
</param>
<param humanName="Sideways position noise: the 1σ grows by this per √metre rolled" name="Rover:EK_LAT_NSE" documentation="Sideways position noise: the 1σ grows by this per √metre rolled (lateral slip the wheels do not see)" user="Standard">
<field name="Range">0 1</field>
<field name="Units">m/√m</field>
</param>
<param humanName="Random walk of the odometry scale" name="Rover:EK_SCALE_NSE" documentation="Random walk of the odometry scale (grip changing along the ground: patches of lower grip), per √metre rolled" user="Standard">
<field name="Range">0 0.1</field>
<field name="Units">1/√m</field>
</param>
<param humanName="Random walk of the odometry heading drift" name="Rover:EK_CRV_NSE" documentation="Random walk of the odometry heading drift (curvature bias, e.g. a wheel-radius mismatch), per √metre rolled" user="Standard">
<field name="Range">0 0.1</field>
<field name="Units">rad/m/√m</field>
</param>
<param humanName="Time constant over which a GNSS correction reaches the pose navigation uses, so that fixes never make it jump" name="Rover:EK_OUT_TC" documentation="Time constant over which a GNSS correction reaches the pose navigation uses, so that fixes never make it jump (0: at once; ArduPilot&apos;s EK3_TAU_OUTPUT is 0.25 s too)" user="Standard">
<field name="Range">0 10</field>
<field name="Units">s</field>
</param>
<param humanName="Time over which the error of a fix without fixed RTK ambiguities" name="Rover:EK_FIX_DECORR" documentation="Time over which the error of a fix without fixed RTK ambiguities (3D, DGPS, RTK float) decorrelates: fixes closer together are fused as one independent fix per this time, so that a receiver&apos;s wandering error is not averaged away as if white (0: every fix independent; RTK fixed always is)" user="Standard">
<field name="Range">0 600</field>
<field name="Units">s</field>
</param>
<param humanName="GNSS positions rejected by the gate for this long: the estimate is reset onto them" name="Rover:EK_RESET_TIME" documentation="GNSS positions rejected by the gate for this long: the estimate is reset onto them (a real divergence rather than a glitch)" user="Standard">
<field name="Range">1 120</field>
<field name="Units">s</field>
</param>
<param humanName="The estimate is usable while its horizontal position error, 1σ, is below this" name="Rover:EK_POS_MAX" documentation="The estimate is usable while its horizontal position error, 1σ, is below this" user="Standard">
<field name="Range">0.05 100</field>
<field name="Units">m</field>
</param>
<param humanName="The estimate is usable while a GNSS position was fused within this time" name="Rover:EK_GPS_TIMEOUT" documentation="The estimate is usable while a GNSS position was fused within this time (dead reckoning bridges outages up to it)" user="Standard">
<field name="Range">1 3600</field>
<field name="Units">s</field>
</param>
<param humanName="1: measure the GNSS receiver&apos;s latency online" name="Rover:EK_DELAY_EST" documentation="1: measure the GNSS receiver&apos;s latency online (40 to 300 ms, starting from GPS_DELAY_MS or the protocol&apos;s typical delay) and fuse fixes at the epoch it gives; 0: trust GPS_DELAY_MS" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Largest factor by which the GNSS innovations may raise the odometry noises" name="Rover:EK_NSE_ADAPT" documentation="Largest factor by which the GNSS innovations may raise the odometry noises (EK_ODO_NSE, EK_YAW_NSE, EK_LAT_NSE, EK_SCALE_NSE, EK_CRV_NSE) when the ground is worse than they say (1: never adapt)" user="Standard">
<field name="Range">1 1000</field>
</param>
<param humanName="1: turn the heading with the motor board&apos;s yaw gyro when it has one" name="Rover:EK_GYRO_USE" documentation="1: turn the heading with the motor board&apos;s yaw gyro when it has one (HAS_YAW_GYRO), its bias estimated; 0: ignore the gyro, the rear wheels give the heading" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Gyro angle random walk: the 1σ heading error the gyro&apos;s white noise adds grows by this per √second" name="Rover:EK_GYR_NSE" documentation="Gyro angle random walk: the 1σ heading error the gyro&apos;s white noise adds grows by this per √second" user="Standard">
<field name="Range">0 0.1</field>
<field name="Units">rad/√s</field>
</param>
<param humanName="Gyro bias random walk" name="Rover:EK_GYR_BNSE" documentation="Gyro bias random walk (the bias drifting with temperature), per √second" user="Standard">
<field name="Range">0 0.01</field>
<field name="Units">rad/s/√s</field>
</param>
<param humanName="Gyro scale-factor error, 1σ before it is learned" name="Rover:EK_GYR_SCL" documentation="Gyro scale-factor error, 1σ before it is learned (fraction: the gyro reads 1 + this times the true rate); the filter estimates it from the fixes in turns" user="Standard">
<field name="Range">0.0001 0.2</field>
</param>
<param humanName="1: correct the odometry scale with the motor board&apos;s Hall speed when it has one" name="Rover:EK_HALL_USE" documentation="1: correct the odometry scale with the motor board&apos;s Hall speed when it has one (HAS_DRIVE_SPEED): the driven wheel&apos;s spin over the rear wheels tells the slip, in the share learned from the receiver&apos;s velocity; 0: it only raises the distance noise where the slip changes" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Random walk of the odometry scale while the Hall speed corrects it" name="Rover:EK_HALL_SCL_NSE" documentation="Random walk of the odometry scale while the Hall speed corrects it (EK_HALL_USE): the grip&apos;s changes are measured tick by tick, so the scale may follow them as fast as the ground changes (EK_SCALE_NSE otherwise)" user="Standard">
<field name="Range">0 0.1</field>
<field name="Units">1/√m</field>
</param>
<param humanName="GNSS receiver" name="Rover:GPS_TYPE" documentation="GNSS receiver (ArduPilot&apos;s numbers): 0 none, 1 auto-detect UBX or NMEA and the baud, 2 u-blox UBX, 5 NMEA 0183, 14 MAVLink GPS_INPUT from a companion computer" user="Standard">
<field name="Range">0 14</field>
</param>
<param humanName="1: configure a u-blox receiver at start" name="Rover:GPS_AUTO_CONFIG" documentation="1: configure a u-blox receiver at start (CFG-VALSET: rate and NAV-PVT output); 0: use it as it is configured" user="Standard">
<field name="Range">0 1</field>
</param>
<param humanName="Navigation rate asked of a u-blox receiver" name="Rover:GPS_RATE_MS" documentation="Navigation rate asked of a u-blox receiver (200: 5 Hz; RTK receivers do 100: 10 Hz)" user="Standard">
<field name="Range">50 1000</field>
<field name="Units">ms</field>
</param>
<param humanName="Time from the receiver&apos;s measurement to its message arriving, compensated by the estimator" name="Rover:GPS_DELAY_MS" documentation="Time from the receiver&apos;s measurement to its message arriving, compensated by the estimator (0: the protocol&apos;s typical delay, 120 ms UBX, 200 ms NMEA)" user="Standard">
<field name="Range">0 1000</field>
<field name="Units">ms</field>
</param>
<param humanName="Estimate-lost failsafe" name="Rover:FS_EKF_ACTION" documentation="Estimate-lost failsafe (EK3_ENABLE 1, in AUTO, GUIDED and RTL): 0 off, 1 HOLD, 2 report only, 3 HOLD until the estimate is usable again, then the interrupted mode goes on (unless the operator changed mode meanwhile)" user="Standard">
<field name="Range">0 3</field>
</param>
<param humanName="Arming checks: 1 all enabled" name="Rover:ARMING_CHECK" documentation="Arming checks: 1 all enabled (ArduPilot&apos;s meaning; they cannot be disabled)" user="Advanced">
<field name="Range">1 1</field>
<field name="ReadOnly">True</field>
</param>
</parameters>
</vehicles>
<libraries>
<parameters name="SIM_">
<param humanName="Plant DC gain" name="SIM_DC_GAIN" documentation="Plant DC gain (paper gives none: 0.3 → K ≈ 0.2357)" user="Advanced">
<field name="Range">0.01 10</field>
<field name="Units">(m/s)/V</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Plant zero z of" name="SIM_ZERO" documentation="Plant zero z of (s+z)" user="Advanced">
<field name="Range">0.01 100</field>
<field name="Units">1/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Plant pole p1 of" name="SIM_POLE1" documentation="Plant pole p1 of (s+p1)" user="Advanced">
<field name="Range">0.01 100</field>
<field name="Units">1/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Plant pole p2 of" name="SIM_POLE2" documentation="Plant pole p2 of (s+p2)" user="Advanced">
<field name="Range">0.01 100</field>
<field name="Units">1/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Plant dead time" name="SIM_DELAY" documentation="Plant dead time" user="Advanced">
<field name="Range">0 2</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Operating-point voltage of the static motor map" name="SIM_OP_V" documentation="Operating-point voltage of the static motor map" user="Advanced">
<field name="Range">0 48</field>
<field name="Units">V</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Operating-point speed of the static motor map" name="SIM_OP_SPEED" documentation="Operating-point speed of the static motor map" user="Advanced">
<field name="Range">0 10</field>
<field name="Units">m/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Width of the linear range above the operating point" name="SIM_LIN_V" documentation="Width of the linear range above the operating point" user="Advanced">
<field name="Range">0 48</field>
<field name="Units">V</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Speed the saturating motor approaches" name="SIM_SPEED_MAX" documentation="Speed the saturating motor approaches" user="Advanced">
<field name="Range">0.1 20</field>
<field name="Units">m/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Bus voltage" name="SIM_BATT_V" documentation="Bus voltage (live: lower it to test the battery failsafe); at most 65 V, what the board protocol carries (u16 in mV)" user="Advanced">
<field name="Range">1 65</field>
<field name="Units">V</field>
</param>
<param humanName="Injected faults" name="SIM_FAULT" documentation="Injected faults (bits, live): 1 left encoder stuck, 2 right encoder stuck, 4 encoder glitch, 8 rover blocked" user="Advanced">
<field name="Range">0 15</field>
</param>
<param humanName="Steering motor top rate at full command" name="SIM_STR_RATE" documentation="Steering motor top rate at full command" user="Advanced">
<field name="Range">1 1000</field>
<field name="Units">deg/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Steering motor time constant" name="SIM_STR_TAU" documentation="Steering motor time constant" user="Advanced">
<field name="Range">0 1</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Mechanical steering stop" name="SIM_STR_STOP" documentation="Mechanical steering stop" user="Advanced">
<field name="Range">1 80</field>
<field name="Units">deg</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated wheelbase" name="SIM_WHEELBASE" documentation="Simulated wheelbase" user="Advanced">
<field name="Range">0.1 5</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated rear track" name="SIM_TRACK" documentation="Simulated rear track" user="Advanced">
<field name="Range">0.1 3</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated rear wheel radius" name="SIM_WHL_RADIUS" documentation="Simulated rear wheel radius" user="Advanced">
<field name="Range">0.01 1</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated encoder counts per revolution" name="SIM_ENC_CPR" documentation="Simulated encoder counts per revolution" user="Advanced">
<field name="Range">1 1000000</field>
<field name="Units">counts/rev</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Standard deviation of speed disturbance noise" name="SIM_SPEED_NOISE" documentation="Standard deviation of speed disturbance noise" user="Advanced">
<field name="Range">0 1</field>
<field name="Units">m/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Fraction of rear-wheel slip" name="SIM_SLIP" documentation="Fraction of rear-wheel slip (encoders under-read by up to this)" user="Advanced">
<field name="Range">0 0.5</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Random seed of the simulator" name="SIM_SEED" documentation="Random seed of the simulator" user="Advanced">
<field name="Range">0 2147483647</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulator integration step, at most: the step used is the longest that divides LOOP_PERIOD evenly, and at most 5 ms under a simulated motor board" name="SIM_STEP" documentation="Simulator integration step, at most: the step used is the longest that divides LOOP_PERIOD evenly, and at most 5 ms under a simulated motor board (SITL, sim-board) so that the board keeps its timers" user="Advanced">
<field name="Range">0.0005 0.05</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated motor board reports CAN_REVERSE" name="SIM_BRD_REVERSE" documentation="Simulated motor board reports CAN_REVERSE (negative duty drives backwards); 0: it does not, and takes negative duty as 0" user="Advanced">
<field name="Range">0 1</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated motor board: fraction of frames lost on the serial line, each direction" name="SIM_BRD_DROP" documentation="Simulated motor board: fraction of frames lost on the serial line, each direction" user="Advanced">
<field name="Range">0 1</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated motor board: probability that a byte on the serial line is corrupted, each direction" name="SIM_BRD_CORRUPT" documentation="Simulated motor board: probability that a byte on the serial line is corrupted, each direction" user="Advanced">
<field name="Range">0 0.1</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Extra rear-wheel slip in patches of lower grip: each SIM_PATCH_LEN stretch of ground has, with probability 0.3, up to this much more slip" name="SIM_SLIP_PATCH" documentation="Extra rear-wheel slip in patches of lower grip: each SIM_PATCH_LEN stretch of ground has, with probability 0.3, up to this much more slip (seeded)" user="Advanced">
<field name="Range">0 0.5</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Length of a stretch of ground with one grip" name="SIM_PATCH_LEN" documentation="Length of a stretch of ground with one grip (SIM_SLIP_PATCH)" user="Advanced">
<field name="Range">0.5 1000</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Lateral slip in turns: the rover drifts outwards at this many m/s per m/s² of lateral acceleration" name="SIM_SLIP_LAT" documentation="Lateral slip in turns: the rover drifts outwards at this many m/s per m/s² of lateral acceleration" user="Advanced">
<field name="Range">0 0.2</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Left/right rear-wheel radius mismatch" name="SIM_WHL_R_ERR" documentation="Left/right rear-wheel radius mismatch (fraction): the left wheel is larger by half of it, the right smaller, than WHL_RADIUS assumes" user="Advanced">
<field name="Range">-0.05 0.05</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Terrain undulation: amplitude of the road-slope disturbance on the velocity plant, as an equivalent motor voltage" name="SIM_UNDUL_V" documentation="Terrain undulation: amplitude of the road-slope disturbance on the velocity plant, as an equivalent motor voltage" user="Advanced">
<field name="Range">0 20</field>
<field name="Units">V</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Terrain undulation wavelength along the path" name="SIM_UNDUL_LEN" documentation="Terrain undulation wavelength along the path" user="Advanced">
<field name="Range">0.5 1000</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="The simulated motor board carries a yaw-rate gyro" name="SIM_GYRO" documentation="The simulated motor board carries a yaw-rate gyro (HAS_YAW_GYRO); 0 takes it away" user="Advanced">
<field name="Range">0 1</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated gyro: turn-on bias at 20 °C" name="SIM_GYR_BIAS" documentation="Simulated gyro: turn-on bias at 20 °C" user="Advanced">
<field name="Range">-0.1 0.1</field>
<field name="Units">rad/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated gyro: white rate noise density" name="SIM_GYR_NOISE" documentation="Simulated gyro: white rate noise density (angle random walk)" user="Advanced">
<field name="Range">0 0.1</field>
<field name="Units">rad/s/√Hz</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated gyro: scale-factor error" name="SIM_GYR_SCALE" documentation="Simulated gyro: scale-factor error (fraction)" user="Advanced">
<field name="Range">-0.1 0.1</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated gyro: bias change per °C; the board warms from 20 °C by 20 °C with a 15 min time constant" name="SIM_GYR_TDRIFT" documentation="Simulated gyro: bias change per °C; the board warms from 20 °C by 20 °C with a 15 min time constant" user="Advanced">
<field name="Range">-0.01 0.01</field>
<field name="Units">rad/s/°C</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="The simulated motor board measures the drive motor&apos;s speed from its Hall sensors" name="SIM_HALL" documentation="The simulated motor board measures the drive motor&apos;s speed from its Hall sensors (HAS_DRIVE_SPEED); 0 takes it away" user="Advanced">
<field name="Range">0 1</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated Hall speed: white noise, 1σ as a fraction of the speed" name="SIM_HALL_NSE" documentation="Simulated Hall speed: white noise, 1σ as a fraction of the speed (the few Hall edges per sample)" user="Advanced">
<field name="Range">0 0.5</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated ground: the driven front wheel spins on it by this many times the slip the rear wheels under-read it by" name="SIM_SPIN_RATIO" documentation="Simulated ground: the driven front wheel spins on it by this many times the slip the rear wheels under-read it by (1: as much)" user="Advanced">
<field name="Range">0 5</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated driven front wheel: its radius is larger than WHL_DRV_RADIUS by this fraction" name="SIM_DRV_R_ERR" documentation="Simulated driven front wheel: its radius is larger than WHL_DRV_RADIUS by this fraction (its Hall speed reads that much slow)" user="Advanced">
<field name="Range">-0.05 0.05</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS receiver fix type: 0 none, 3 3D fix, 5 RTK float, 6 RTK fixed" name="SIM_GPS_TYPE" documentation="Simulated GNSS receiver fix type: 0 none, 3 3D fix, 5 RTK float, 6 RTK fixed (MAVLink GPS_FIX_TYPE)" user="Advanced">
<field name="Range">0 6</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS update rate" name="SIM_GPS_HZ" documentation="Simulated GNSS update rate" user="Advanced">
<field name="Range">1 20</field>
<field name="Units">Hz</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS latency: a fix arrives this long after its measurement epoch" name="SIM_GPS_LAG" documentation="Simulated GNSS latency: a fix arrives this long after its measurement epoch" user="Advanced">
<field name="Range">0 1</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS horizontal white noise, 1σ per axis" name="SIM_GPS_NOISE" documentation="Simulated GNSS horizontal white noise, 1σ per axis" user="Advanced">
<field name="Range">0 20</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS slowly wandering bias, 1σ per axis" name="SIM_GPS_BIAS" documentation="Simulated GNSS slowly wandering bias, 1σ per axis (first-order Gauss-Markov)" user="Advanced">
<field name="Range">0 20</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Correlation time of the simulated GNSS bias wander" name="SIM_GPS_BIAS_TC" documentation="Correlation time of the simulated GNSS bias wander" user="Advanced">
<field name="Range">1 3600</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS velocity noise, 1σ per axis" name="SIM_GPS_VNOISE" documentation="Simulated GNSS velocity noise, 1σ per axis" user="Advanced">
<field name="Range">0 5</field>
<field name="Units">m/s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS outage start time" name="SIM_GPS_OUT_T" documentation="Simulated GNSS outage start time (0: no outage)" user="Advanced">
<field name="Range">0 1000000</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS outage duration" name="SIM_GPS_OUT_LEN" documentation="Simulated GNSS outage duration" user="Advanced">
<field name="Range">0 1000000</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS glitch start time" name="SIM_GPS_GLT_T" documentation="Simulated GNSS glitch start time (0: no glitch)" user="Advanced">
<field name="Range">0 1000000</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS glitch duration" name="SIM_GPS_GLT_LEN" documentation="Simulated GNSS glitch duration" user="Advanced">
<field name="Range">0 1000</field>
<field name="Units">s</field>
<field name="RebootRequired">True</field>
</param>
<param humanName="Simulated GNSS glitch: the reported position jumps this far North for SIM_GPS_GLT_LEN" name="SIM_GPS_GLT_M" documentation="Simulated GNSS glitch: the reported position jumps this far North for SIM_GPS_GLT_LEN" user="Advanced">
<field name="Range">0 1000</field>
<field name="Units">m</field>
<field name="RebootRequired">True</field>
</param>
</parameters>
</libraries>
</paramfile>
