//! Telemetry stream scheduling: one interval per message id, in simulated
//! (vehicle) time, changeable by SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM.

/// Message ids of the streamed telemetry, with their default intervals (s).
pub const DEFAULT_STREAMS: &[(u32, f64)] = &[
    (1, 1.0),    // SYS_STATUS
    (2, 1.0),    // SYSTEM_TIME
    (24, 1.0),   // GPS_RAW_INT
    (127, 1.0),  // GPS_RTK: the correction age (only while the receiver has one)
    (30, 0.25),  // ATTITUDE
    (32, 0.25),  // LOCAL_POSITION_NED
    (33, 0.25),  // GLOBAL_POSITION_INT
    (36, 0.5),   // SERVO_OUTPUT_RAW
    (42, 1.0),   // MISSION_CURRENT
    (62, 0.5),   // NAV_CONTROLLER_OUTPUT
    (74, 0.25),  // VFR_HUD
    (147, 1.0),  // BATTERY_STATUS
    (162, 1.0),  // FENCE_STATUS (only sent while the fence is enforced)
    (193, 1.0),  // EKF_STATUS_REPORT: the position estimate's health
    (164, 0.25), // SIMSTATE: the simulator's truth (SITL only)
    (108, 0.25), // SIM_STATE: the same, in the common dialect (SITL only)
    (194, -1.0), // PID_TUNING: off until asked for
    (242, 5.0),  // HOME_POSITION
    (245, -1.0), // EXTENDED_SYS_STATE: off until asked for (MAVSDK asks)
    (9000, 0.5), // WHEEL_DISTANCE
];

#[derive(Debug, Clone)]
struct Stream {
    msgid: u32,
    default_s: f64,
    /// Current interval (s); ≤ 0 means disabled.
    interval_s: f64,
    next_s: f64,
}

#[derive(Debug, Clone)]
pub struct Streams {
    streams: Vec<Stream>,
}

impl Default for Streams {
    fn default() -> Self {
        Self::new()
    }
}

/// Slowest and fastest rates accepted (s).
const MIN_INTERVAL_S: f64 = 0.001;
const MAX_INTERVAL_S: f64 = 3600.0;

impl Streams {
    pub fn new() -> Self {
        Streams {
            streams: DEFAULT_STREAMS
                .iter()
                .map(|(id, s)| Stream {
                    msgid: *id,
                    default_s: *s,
                    interval_s: *s,
                    next_s: 0.0,
                })
                .collect(),
        }
    }

    pub fn is_streamable(&self, msgid: u32) -> bool {
        self.streams.iter().any(|s| s.msgid == msgid)
    }

    /// SET_MESSAGE_INTERVAL semantics: `interval_us` −1 disables, 0 restores
    /// the default, > 0 sets it. Returns false for a message we cannot stream.
    pub fn set_interval_us(&mut self, msgid: u32, interval_us: f64, now_s: f64) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.msgid == msgid) else {
            return false;
        };
        if !interval_us.is_finite() {
            return false;
        }
        s.interval_s = if interval_us < 0.0 {
            -1.0
        } else if interval_us == 0.0 {
            s.default_s
        } else {
            (interval_us * 1e-6).clamp(MIN_INTERVAL_S, MAX_INTERVAL_S)
        };
        s.next_s = now_s;
        true
    }

    /// MESSAGE_INTERVAL semantics: −1 disabled, 0 not available, else µs.
    pub fn interval_us(&self, msgid: u32) -> i32 {
        match self.streams.iter().find(|s| s.msgid == msgid) {
            None => 0,
            Some(s) if s.interval_s <= 0.0 => -1,
            Some(s) => (s.interval_s * 1e6).round() as i32,
        }
    }

    /// Set a rate (Hz) for a group of messages; 0 Hz stops them.
    pub fn set_rate_hz(&mut self, msgids: &[u32], rate_hz: f64, now_s: f64) {
        for id in msgids {
            let us = if rate_hz > 0.0 { 1e6 / rate_hz } else { -1.0 };
            self.set_interval_us(*id, us, now_s);
        }
    }

    /// Message ids due at `now_s` (appended to `due`); schedules the next send.
    pub fn due(&mut self, now_s: f64, due: &mut Vec<u32>) {
        for s in &mut self.streams {
            if s.interval_s > 0.0 && now_s + 1e-9 >= s.next_s {
                due.push(s.msgid);
                // Keep the phase, but never fall behind by more than one interval.
                s.next_s = (s.next_s + s.interval_s).max(now_s + 0.5 * s.interval_s);
            }
        }
    }
}

/// ArduPilot's REQUEST_DATA_STREAM groups, mapped to our messages.
pub fn data_stream_group(stream_id: u8) -> &'static [u32] {
    match stream_id {
        0 => &[
            1, 2, 24, 127, 30, 32, 33, 36, 42, 62, 74, 147, 162, 193, 9000,
        ], // ALL
        1 => &[24],                      // RAW_SENSORS
        2 => &[1, 42, 62, 127],          // EXTENDED_STATUS
        3 => &[36],                      // RC_CHANNELS
        6 => &[32, 33],                  // POSITION
        10 => &[30],                     // EXTRA1
        11 => &[74],                     // EXTRA2
        12 => &[2, 147, 162, 193, 9000], // EXTRA3
        _ => &[],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals() {
        let mut s = Streams::new();
        let mut due = Vec::new();
        let mut count = 0;
        assert!(s.set_interval_us(30, 100_000.0, 0.0));
        let mut t = 0.0;
        while t < 10.0 - 1e-9 {
            due.clear();
            s.due(t, &mut due);
            count += due.iter().filter(|id| **id == 30).count();
            t += 0.01;
        }
        assert_eq!(count, 100);
        assert_eq!(s.interval_us(30), 100_000);
        s.set_interval_us(30, -1.0, 0.0);
        assert_eq!(s.interval_us(30), -1);
        s.set_interval_us(30, 0.0, 0.0);
        assert_eq!(s.interval_us(30), 250_000);
        assert!(!s.set_interval_us(12345, 1.0, 0.0));
        assert_eq!(s.interval_us(12345), 0);
    }
}
