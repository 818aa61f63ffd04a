//! From latitude/longitude to the floor and back.
//!
//! The projection is a **spherical transverse Mercator** (Snyder, *Map Projections — A Working
//! Manual*, §8) on a sphere of the mean Earth radius [`EARTH_RADIUS_M`], about a central meridian
//! `lon0` and a latitude of origin `lat0` — for the UK −2° and 49° N, the true origin of the
//! British National Grid (which uses the same projection on the Airy ellipsoid). Its grid
//! coordinates (easting, northing, ground metres) are then scaled down uniformly and shifted so
//! that the floor frame is x east, y north, metres, origin at the floor's south-west corner.
//!
//! Distortion: transverse Mercator is conformal and its point scale factor is
//! `k = 1 / sqrt(1 − B²)` with `B = cos φ · sin(λ − λ0)`; over the UK (λ from −8.2° to +1.8°)
//! `k` stays below 1.002, so floor distances times the scale match great-circle distances on the
//! same sphere to better than 0.2 %. The sphere itself differs from the WGS 84 ellipsoid's
//! geodesics by up to about 0.5 % for distances at these latitudes.

/// Mean Earth radius (IUGG), metres.
pub const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// A spherical transverse Mercator scaled onto the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Central meridian, degrees east.
    pub lon0: f64,
    /// Latitude of origin, degrees north.
    pub lat0: f64,
    /// Ground metres per floor metre (e.g. 318 000: 1 m of floor is 318 km of ground).
    pub scale: f64,
    /// Grid coordinates (easting, northing; ground metres) of the floor's origin.
    pub origin: [f64; 2],
}

impl Projection {
    /// A projection with an explicit scale and floor origin.
    pub fn new(lon0: f64, lat0: f64, scale: f64, origin: [f64; 2]) -> Self {
        assert!(
            scale.is_finite() && scale > 0.0,
            "projection scale must be positive"
        );
        Self {
            lon0,
            lat0,
            scale,
            origin,
        }
    }

    /// The projection about (`lon0`, `lat0`) that fits the points `(lat, lon)` onto a floor of
    /// `floor = [width, height]` metres: their north–south extent fills the height less `margin`
    /// at the top and at the bottom (unless the east–west extent would then not fit in the width
    /// less two margins, in which case the width decides), and they are centred east–west (and
    /// north–south when the width decides).
    pub fn fit(
        lon0: f64,
        lat0: f64,
        points: impl IntoIterator<Item = (f64, f64)>,
        floor: [f64; 2],
        margin: f64,
    ) -> Option<Self> {
        let unit = Self::new(lon0, lat0, 1.0, [0.0, 0.0]);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (lat, lon) in points {
            let g = unit.grid(lat, lon);
            for i in 0..2 {
                lo[i] = lo[i].min(g[i]);
                hi[i] = hi[i].max(g[i]);
            }
        }
        let span = [hi[0] - lo[0], hi[1] - lo[1]];
        let room = [floor[0] - 2.0 * margin, floor[1] - 2.0 * margin];
        if !(span[0].is_finite() && span[1].is_finite()) || room[0] <= 0.0 || room[1] <= 0.0 {
            return None;
        }
        let scale = (span[1] / room[1]).max(span[0] / room[0]);
        if !(scale.is_finite() && scale > 0.0) {
            return None;
        }
        // Centre both ways; with the height deciding, the north–south centring puts exactly
        // `margin` above and below.
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let origin = [
            centre[0] - scale * floor[0] / 2.0,
            centre[1] - scale * floor[1] / 2.0,
        ];
        Some(Self::new(lon0, lat0, scale, origin))
    }

    /// Kilometres of ground per metre of floor.
    pub fn km_per_floor_metre(&self) -> f64 {
        self.scale / 1000.0
    }

    /// Transverse Mercator grid coordinates (easting, northing; ground metres from the true
    /// origin) of (`lat`, `lon`) in degrees.
    pub fn grid(&self, lat: f64, lon: f64) -> [f64; 2] {
        let (phi, dl) = (lat.to_radians(), (lon - self.lon0).to_radians());
        let b = phi.cos() * dl.sin();
        let e = EARTH_RADIUS_M * b.atanh();
        let n = EARTH_RADIUS_M * (phi.tan().atan2(dl.cos()) - self.lat0.to_radians());
        [e, n]
    }

    /// The inverse of [`Projection::grid`]: `[lat, lon]` in degrees.
    pub fn grid_to_geo(&self, g: [f64; 2]) -> [f64; 2] {
        let d = g[1] / EARTH_RADIUS_M + self.lat0.to_radians();
        let x = g[0] / EARTH_RADIUS_M;
        let lat = (d.sin() / x.cosh()).asin();
        let lon = self.lon0.to_radians() + x.sinh().atan2(d.cos());
        [lat.to_degrees(), lon.to_degrees()]
    }

    /// Floor position `[x, y]` (metres, x east, y north, from the floor's south-west corner) of
    /// (`lat`, `lon`) in degrees.
    pub fn to_floor(&self, lat: f64, lon: f64) -> [f64; 2] {
        let g = self.grid(lat, lon);
        [
            (g[0] - self.origin[0]) / self.scale,
            (g[1] - self.origin[1]) / self.scale,
        ]
    }

    /// `[lat, lon]` in degrees of floor position `p`; the inverse of [`Projection::to_floor`].
    pub fn to_geo(&self, p: [f64; 2]) -> [f64; 2] {
        self.grid_to_geo([
            p[0] * self.scale + self.origin[0],
            p[1] * self.scale + self.origin[1],
        ])
    }

    /// The projection's point scale factor at (`lat`, `lon`): ground-on-map length over true
    /// length (1 on the central meridian).
    pub fn scale_factor(&self, lat: f64, lon: f64) -> f64 {
        let b = lat.to_radians().cos() * (lon - self.lon0).to_radians().sin();
        1.0 / (1.0 - b * b).sqrt()
    }
}

/// Great-circle distance in metres between two `(lat, lon)` points in degrees, on the sphere of
/// radius [`EARTH_RADIUS_M`] (haversine formula).
pub fn great_circle_m(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (p1, p2) = (a.0.to_radians(), b.0.to_radians());
    let (dp, dl) = (p2 - p1, (b.1 - a.1).to_radians());
    let h = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn uk_like() -> Projection {
        Projection::fit(
            -2.0,
            49.0,
            [(49.9, -8.2), (60.9, -0.7), (52.5, 1.8)],
            [3.0, 4.0],
            0.1,
        )
        .unwrap()
    }

    #[test]
    fn round_trip_is_exact_to_micro_degrees() {
        let p = uk_like();
        for &(lat, lon) in &[(51.5074, -0.1278), (57.1, -7.3), (60.6, -1.2), (50.1, 1.7)] {
            let f = p.to_floor(lat, lon);
            let g = p.to_geo(f);
            assert!(
                (g[0] - lat).abs() < 1e-9 && (g[1] - lon).abs() < 1e-9,
                "{lat},{lon} → {f:?} → {g:?}"
            );
        }
    }

    #[test]
    fn central_meridian_points_north_and_origin_is_true_origin() {
        let p = Projection::new(-2.0, 49.0, 1.0, [0.0, 0.0]);
        let g = p.grid(49.0, -2.0);
        assert!(g[0].abs() < 1e-6 && g[1].abs() < 1e-6);
        // One degree of latitude along the central meridian is R·π/180.
        let g = p.grid(50.0, -2.0);
        assert!(g[0].abs() < 1e-6);
        assert!((g[1] - EARTH_RADIUS_M.to_radians().abs()).abs() < 1e-6);
        // East of the meridian is positive easting.
        assert!(p.grid(52.0, 0.0)[0] > 0.0 && p.grid(52.0, -4.0)[0] < 0.0);
    }

    #[test]
    fn fit_fills_the_height_less_margins_and_centres_east_west() {
        let pts = [(49.9, -8.2), (60.9, -0.7), (52.5, 1.8)];
        let p = uk_like();
        let f: Vec<[f64; 2]> = pts.iter().map(|&(a, b)| p.to_floor(a, b)).collect();
        let ys: Vec<f64> = f.iter().map(|q| q[1]).collect();
        let xs: Vec<f64> = f.iter().map(|q| q[0]).collect();
        let (ymin, ymax) = (
            ys.iter().cloned().fold(9.0, f64::min),
            ys.iter().cloned().fold(-9.0, f64::max),
        );
        let (xmin, xmax) = (
            xs.iter().cloned().fold(9.0, f64::min),
            xs.iter().cloned().fold(-9.0, f64::max),
        );
        assert!(
            (ymin - 0.1).abs() < 1e-9 && (ymax - 3.9).abs() < 1e-9,
            "{ymin} {ymax}"
        );
        assert!((xmin - (3.0 - xmax)).abs() < 1e-9, "centred: {xmin} {xmax}");
        assert!(xmin > 0.1);
    }

    #[test]
    fn floor_distance_times_scale_matches_great_circle() {
        let p = uk_like();
        let (london, edinburgh) = ((51.5074, -0.1278), (55.9533, -3.1883));
        let gc = great_circle_m(london, edinburgh);
        // The published figure is about 534 km (WGS 84 geodesic ≈ 535 km).
        assert!((gc - 534_000.0).abs() < 5_000.0, "{gc}");
        let (a, b) = (
            p.to_floor(london.0, london.1),
            p.to_floor(edinburgh.0, edinburgh.1),
        );
        let floor = (a[0] - b[0]).hypot(a[1] - b[1]) * p.scale;
        // Transverse Mercator distortion over this line is below 0.1 %.
        assert!((floor / gc - 1.0).abs() < 2e-3, "floor {floor} vs {gc}");
        assert!(p.scale_factor(54.5, -8.15) < 1.002);
    }
}
