//! MAVLink `GPS_INPUT` (#232) from a companion computer as a [`GnssFix`].

use mavlink::dialects::ardupilotmega::{GpsFixType, GpsInputIgnoreFlags, GPS_INPUT_DATA};
use thiserror::Error;

use crate::interfaces::{FixType, GnssFix};
use crate::navigation::geo::GeoPoint;

#[derive(Debug, Error, PartialEq)]
pub enum GpsInputError {
    #[error("GPS_INPUT: latitude {0} / longitude {1} (degE7) out of range")]
    Position(i32, i32),
    #[error("GPS_INPUT: {0} is not a finite number")]
    NotFinite(&'static str),
}

/// The fix of a `GPS_INPUT` received at `now_s`. Fields the sender marks
/// as ignored become `None`; a position outside ±90°/±180° or a
/// non-finite number that is not ignored refuses the message.
pub fn from_gps_input(now_s: f64, m: &GPS_INPUT_DATA) -> Result<GnssFix, GpsInputError> {
    let ignore = |f: GpsInputIgnoreFlags| m.ignore_flags.contains(f);
    let fix_type = match m.fix_type {
        GpsFixType::GPS_FIX_TYPE_NO_GPS => FixType::NoGps,
        GpsFixType::GPS_FIX_TYPE_NO_FIX => FixType::NoFix,
        GpsFixType::GPS_FIX_TYPE_2D_FIX => FixType::Fix2d,
        GpsFixType::GPS_FIX_TYPE_3D_FIX => FixType::Fix3d,
        // Static and PPP are at least as good as differential.
        GpsFixType::GPS_FIX_TYPE_DGPS
        | GpsFixType::GPS_FIX_TYPE_STATIC
        | GpsFixType::GPS_FIX_TYPE_PPP => FixType::Dgps,
        GpsFixType::GPS_FIX_TYPE_RTK_FLOAT => FixType::RtkFloat,
        GpsFixType::GPS_FIX_TYPE_RTK_FIXED => FixType::RtkFixed,
    };
    let has_pos = fix_type.has_position() || fix_type == FixType::Fix2d;
    let lat = f64::from(m.lat) * 1e-7;
    let lon = f64::from(m.lon) * 1e-7;
    if has_pos && !(lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err(GpsInputError::Position(m.lat, m.lon));
    }
    let finite =
        |name: &'static str, v: f32, ignored: bool| -> Result<Option<f64>, GpsInputError> {
            if ignored {
                Ok(None)
            } else if v.is_finite() {
                Ok(Some(f64::from(v)))
            } else {
                Err(GpsInputError::NotFinite(name))
            }
        };
    let alt = finite(
        "alt",
        m.alt,
        ignore(GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_ALT),
    )?;
    let vel_ignored = ignore(GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VEL_HORIZ);
    let vn = finite("vn", m.vn, vel_ignored)?;
    let ve = finite("ve", m.ve, vel_ignored)?;
    let positive = |v: Option<f64>| v.filter(|x| *x > 0.0);
    Ok(GnssFix {
        time_s: now_s,
        fix_type,
        position: if has_pos {
            GeoPoint::new(lat, lon, alt.unwrap_or(0.0))
        } else {
            GeoPoint::default()
        },
        vel_ne_mps: vn.zip(ve).filter(|_| fix_type.has_position()),
        h_acc_m: positive(finite(
            "horiz_accuracy",
            m.horiz_accuracy,
            ignore(GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY),
        )?),
        v_acc_m: positive(finite(
            "vert_accuracy",
            m.vert_accuracy,
            ignore(GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VERTICAL_ACCURACY),
        )?),
        speed_acc_mps: positive(finite(
            "speed_accuracy",
            m.speed_accuracy,
            ignore(GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_SPEED_ACCURACY),
        )?),
        hdop: positive(finite(
            "hdop",
            m.hdop,
            ignore(GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_HDOP),
        )?),
        satellites: m.satellites_visible,
        correction_age_s: None,
        // yaw: centidegrees, 0 = not available, 36000 = North.
        heading_rad: (m.yaw != 0 && m.yaw <= 36000)
            .then(|| (f64::from(m.yaw) / 100.0).to_radians() % std::f64::consts::TAU),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg() -> GPS_INPUT_DATA {
        GPS_INPUT_DATA {
            lat: 473_977_421,
            lon: 85_455_943,
            alt: 488.0,
            hdop: 0.8,
            vn: 1.0,
            ve: -2.0,
            horiz_accuracy: 0.02,
            vert_accuracy: 0.03,
            speed_accuracy: 0.1,
            fix_type: GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
            satellites_visible: 19,
            yaw: 9000,
            // The generated default is not the empty set.
            ignore_flags: GpsInputIgnoreFlags::empty(),
            ..Default::default()
        }
    }

    #[test]
    fn converts_all_fields() {
        let f = from_gps_input(12.5, &msg()).unwrap();
        assert_eq!(f.time_s, 12.5);
        assert_eq!(f.fix_type, FixType::RtkFixed);
        assert!((f.position.lat_deg - 47.397_742_1).abs() < 1e-9);
        assert!((f.position.lon_deg - 8.545_594_3).abs() < 1e-9);
        assert_eq!(f.position.alt_m, 488.0);
        assert_eq!(f.vel_ne_mps, Some((1.0, -2.0)));
        assert!((f.h_acc_m.unwrap() - 0.02).abs() < 1e-6);
        assert!((f.hdop.unwrap() - 0.8).abs() < 1e-6);
        assert_eq!(f.satellites, 19);
        assert!((f.heading_rad.unwrap() - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn ignore_flags_make_fields_missing() {
        let mut m = msg();
        m.ignore_flags = GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_VEL_HORIZ
            | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_HORIZONTAL_ACCURACY
            | GpsInputIgnoreFlags::GPS_INPUT_IGNORE_FLAG_HDOP;
        m.vn = f32::NAN;
        m.yaw = 0;
        let f = from_gps_input(0.0, &m).unwrap();
        assert_eq!(f.vel_ne_mps, None);
        assert_eq!(f.h_acc_m, None);
        assert_eq!(f.hdop, None);
        assert_eq!(f.heading_rad, None);
        assert!(f.v_acc_m.is_some());
    }

    #[test]
    fn bad_input_is_refused() {
        let mut m = msg();
        m.lat = 910_000_000;
        assert!(matches!(
            from_gps_input(0.0, &m),
            Err(GpsInputError::Position(..))
        ));
        let mut m = msg();
        m.vn = f32::INFINITY;
        assert_eq!(from_gps_input(0.0, &m), Err(GpsInputError::NotFinite("vn")));
        // Without a fix the position is not looked at.
        let mut m = msg();
        m.fix_type = GpsFixType::GPS_FIX_TYPE_NO_FIX;
        m.lat = i32::MAX;
        let f = from_gps_input(0.0, &m).unwrap();
        assert_eq!(f.fix_type, FixType::NoFix);
        assert_eq!(f.vel_ne_mps, None);
    }
}
