//! Latitude/longitude ↔ local North-East metres around an origin, using the
//! WGS-84 radii of curvature at the origin's latitude. Over the few hundred
//! metres a rover mission spans the error is far below a centimetre.

/// A geographic point (degrees, metres above mean sea level).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GeoPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

const A: f64 = 6_378_137.0;
const E2: f64 = 6.694_379_990_14e-3;

impl GeoPoint {
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        GeoPoint {
            lat_deg,
            lon_deg,
            alt_m,
        }
    }

    /// Valid latitude and longitude, finite altitude.
    pub fn is_valid(&self) -> bool {
        self.lat_deg.is_finite()
            && self.lon_deg.is_finite()
            && self.alt_m.is_finite()
            && self.lat_deg.abs() <= 90.0
            && self.lon_deg.abs() <= 180.0
    }

    /// Offset of `other` from `self` in metres (north, east).
    pub fn ne_to(&self, other: &GeoPoint) -> (f64, f64) {
        LocalFrame::new(*self).ne_to(other)
    }

    /// The point `north_m`, `east_m` from `self`.
    pub fn offset(&self, north_m: f64, east_m: f64) -> GeoPoint {
        LocalFrame::new(*self).offset(north_m, east_m)
    }
}

/// The local North-East frame at an origin, with the radii of curvature
/// and the cosine of the latitude taken once: the vehicle converts between
/// its local frame and latitude/longitude several times a tick, and the
/// trigonometry was most of each conversion's cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: GeoPoint,
    /// Meridian radius of curvature at the origin (m).
    meridian_m: f64,
    /// Prime-vertical radius of curvature at the origin (m).
    prime_vertical_m: f64,
    cos_lat: f64,
}

impl LocalFrame {
    pub fn new(origin: GeoPoint) -> Self {
        let lat_rad = origin.lat_deg.to_radians();
        let (s, cos_lat) = lat_rad.sin_cos();
        let w = (1.0 - E2 * s * s).sqrt();
        LocalFrame {
            origin,
            meridian_m: A * (1.0 - E2) / (w * w * w),
            prime_vertical_m: A / w,
            cos_lat,
        }
    }

    pub fn origin(&self) -> GeoPoint {
        self.origin
    }

    /// Offset of `other` from the origin in metres (north, east).
    pub fn ne_to(&self, other: &GeoPoint) -> (f64, f64) {
        let o = &self.origin;
        let dlat = (other.lat_deg - o.lat_deg).to_radians();
        let mut dlon = other.lon_deg - o.lon_deg;
        if dlon > 180.0 {
            dlon -= 360.0;
        } else if dlon < -180.0 {
            dlon += 360.0;
        }
        (
            dlat * self.meridian_m,
            dlon.to_radians() * self.prime_vertical_m * self.cos_lat,
        )
    }

    /// The point `north_m`, `east_m` from the origin.
    pub fn offset(&self, north_m: f64, east_m: f64) -> GeoPoint {
        let o = &self.origin;
        let lat = o.lat_deg + (north_m / self.meridian_m).to_degrees();
        let cos = self.cos_lat.max(1e-9);
        let mut lon = o.lon_deg + (east_m / (self.prime_vertical_m * cos)).to_degrees();
        if lon > 180.0 {
            lon -= 360.0;
        } else if lon < -180.0 {
            lon += 360.0;
        }
        GeoPoint {
            lat_deg: lat,
            lon_deg: lon,
            alt_m: o.alt_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_degree_of_latitude() {
        // At the equator a degree of latitude is 110 574 m (WGS-84).
        let o = GeoPoint::new(0.0, 0.0, 0.0);
        let (n, e) = o.ne_to(&GeoPoint::new(0.001, 0.0, 0.0));
        assert!((n - 110.574).abs() < 0.01, "{n}");
        assert!(e.abs() < 1e-9);
    }

    #[test]
    fn round_trip() {
        let o = GeoPoint::new(22.3149, 87.3105, 30.0);
        let p = o.offset(123.4, -56.7);
        let (n, e) = o.ne_to(&p);
        assert!((n - 123.4).abs() < 1e-6 && (e + 56.7).abs() < 1e-6);
        assert!(!GeoPoint::new(91.0, 0.0, 0.0).is_valid());
    }
}
