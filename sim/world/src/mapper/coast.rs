//! Land polygons: reading them from GeoJSON, projecting them onto the floor, and deciding which
//! cells are land.

use geo::{BoundingRect, Contains, Coord, LineString, MultiPolygon, Point, Polygon, Rect};

use super::grid::OccupancyGrid;
use super::projection::Projection;
use super::MapError;

/// A land polygon in floor metres (for drawing and for colliders): its outer ring and its holes,
/// each ring closed (last point equal to the first).
#[derive(Debug, Clone, PartialEq)]
pub struct FloorPolygon {
    pub exterior: Vec<[f64; 2]>,
    pub holes: Vec<Vec<[f64; 2]>>,
}

/// Reads every Polygon and MultiPolygon in a GeoJSON text (a FeatureCollection, a Feature or a
/// bare geometry; other geometry types are skipped) as `(lon, lat)` polygons in degrees.
pub fn parse_land(text: &str, file: &str) -> Result<MultiPolygon<f64>, MapError> {
    let err = |message: String| MapError::GeoJson {
        file: file.to_string(),
        message,
    };
    let gj: geojson::GeoJson = text.parse().map_err(|e| err(format!("{e}")))?;
    let geometries: Vec<geojson::Geometry> = match gj {
        geojson::GeoJson::FeatureCollection(fc) => {
            fc.features.into_iter().filter_map(|f| f.geometry).collect()
        }
        geojson::GeoJson::Feature(f) => f.geometry.into_iter().collect(),
        geojson::GeoJson::Geometry(g) => vec![g],
    };
    let mut polys: Vec<Polygon<f64>> = Vec::new();
    for g in geometries {
        collect_polygons(g, &mut polys, &err)?;
    }
    for p in &polys {
        for c in p
            .exterior()
            .coords()
            .chain(p.interiors().iter().flat_map(|r| r.coords()))
        {
            if !(c.x.is_finite() && c.y.is_finite() && c.x.abs() <= 180.0 && c.y.abs() <= 90.0) {
                return Err(err(format!(
                    "coordinate ({}, {}) is not a longitude, latitude pair in degrees",
                    c.x, c.y
                )));
            }
        }
    }
    if polys.is_empty() {
        return Err(err("it holds no Polygon or MultiPolygon".into()));
    }
    Ok(MultiPolygon(polys))
}

fn collect_polygons(
    g: geojson::Geometry,
    out: &mut Vec<Polygon<f64>>,
    err: &dyn Fn(String) -> MapError,
) -> Result<(), MapError> {
    let g: geo::Geometry<f64> = g
        .try_into()
        .map_err(|e: geojson::Error| err(format!("{e}")))?;
    match g {
        geo::Geometry::Polygon(p) => out.push(p),
        geo::Geometry::MultiPolygon(mp) => out.extend(mp.0),
        geo::Geometry::GeometryCollection(gc) => {
            for g in gc.0 {
                match g {
                    geo::Geometry::Polygon(p) => out.push(p),
                    geo::Geometry::MultiPolygon(mp) => out.extend(mp.0),
                    _ => {}
                }
            }
        }
        _ => {}
    }
    Ok(())
}

/// Every vertex of the polygons as `(lat, lon)`.
pub fn vertices(land: &MultiPolygon<f64>) -> impl Iterator<Item = (f64, f64)> + '_ {
    land.0.iter().flat_map(|p| {
        p.exterior()
            .coords()
            .chain(p.interiors().iter().flat_map(|r| r.coords()))
            .map(|c| (c.y, c.x))
    })
}

/// The polygons projected onto the floor (vertex by vertex; the 50m source has vertices a few km
/// apart, far below the 30 km cells, so straight edges on the floor are faithful).
pub fn project(land: &MultiPolygon<f64>, proj: &Projection) -> MultiPolygon<f64> {
    let ring = |r: &LineString<f64>| -> LineString<f64> {
        r.coords()
            .map(|c| {
                let [x, y] = proj.to_floor(c.y, c.x);
                Coord { x, y }
            })
            .collect()
    };
    MultiPolygon(
        land.0
            .iter()
            .map(|p| Polygon::new(ring(p.exterior()), p.interiors().iter().map(ring).collect()))
            .collect(),
    )
}

/// The floor polygons as plain rings, for drawing.
pub fn floor_polygons(floor_land: &MultiPolygon<f64>) -> Vec<FloorPolygon> {
    let ring = |r: &LineString<f64>| r.coords().map(|c| [c.x, c.y]).collect::<Vec<_>>();
    floor_land
        .0
        .iter()
        .map(|p| FloorPolygon {
            exterior: ring(p.exterior()),
            holes: p.interiors().iter().map(ring).collect(),
        })
        .collect()
}

/// Land polygons in floor metres with their bounding boxes, for fast point tests.
#[derive(Debug, Clone)]
pub struct Land {
    polys: Vec<(Rect<f64>, Polygon<f64>)>,
}

impl Land {
    pub fn new(floor_land: &MultiPolygon<f64>) -> Self {
        Self {
            polys: floor_land
                .0
                .iter()
                .filter_map(|p| p.bounding_rect().map(|r| (r, p.clone())))
                .collect(),
        }
    }

    /// Whether floor point `p` is inside a land polygon (and not in one of its holes).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let pt = Point::new(p[0], p[1]);
        self.polys.iter().any(|(r, poly)| {
            p[0] >= r.min().x
                && p[0] <= r.max().x
                && p[1] >= r.min().y
                && p[1] <= r.max().y
                && poly.contains(&pt)
        })
    }

    /// The fraction of cell (c, r)'s area that is land, estimated by `k × k` supersampling: the
    /// share of the points at the centres of a regular `k × k` subdivision of the cell that lie
    /// on land.
    pub fn cell_fraction(&self, grid_cell: f64, (c, r): (usize, usize), k: usize) -> f64 {
        let k = k.max(1);
        let mut inside = 0usize;
        for i in 0..k {
            for j in 0..k {
                let x = (c as f64 + (i as f64 + 0.5) / k as f64) * grid_cell;
                let y = (r as f64 + (j as f64 + 0.5) / k as f64) * grid_cell;
                inside += self.contains([x, y]) as usize;
            }
        }
        inside as f64 / (k * k) as f64
    }

    /// The occupancy grid of `cols × rows` cells of side `cell`: a cell is free when at least
    /// `min_fraction` of it is land by [`Land::cell_fraction`] with `k × k` samples. The cells
    /// are sampled in parallel (every command builds the map before anything else can start).
    pub fn grid(
        &self,
        cols: usize,
        rows: usize,
        cell: f64,
        k: usize,
        min_fraction: f64,
    ) -> OccupancyGrid {
        use rayon::prelude::*;
        let free: Vec<bool> = (0..cols * rows)
            .into_par_iter()
            .map(|i| self.cell_fraction(cell, (i % cols, i / cols), k) >= min_fraction)
            .collect();
        OccupancyGrid::from_fn(cols, rows, cell, |c, r| free[r * cols + c])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SQUARE: &str = r#"{"type":"Feature","properties":{},"geometry":{"type":"Polygon",
        "coordinates":[[[0,0],[0.25,0],[0.25,0.25],[0,0.25],[0,0]],
                       [[0.1,0.1],[0.15,0.1],[0.15,0.15],[0.1,0.15],[0.1,0.1]]]}}"#;

    #[test]
    fn reads_features_and_holes() {
        let mp = parse_land(SQUARE, "sq.geojson").unwrap();
        assert_eq!(mp.0.len(), 1);
        assert_eq!(mp.0[0].interiors().len(), 1);
        let land = Land::new(&mp);
        assert!(land.contains([0.05, 0.05]));
        assert!(!land.contains([0.12, 0.12]), "inside the hole");
        assert!(!land.contains([0.3, 0.05]));
        // Half a 0.1-cell straddling the east edge x = 0.25.
        assert!((land.cell_fraction(0.1, (2, 0), 4) - 0.5).abs() < 1e-12);
        let g = land.grid(4, 3, 0.1, 4, 0.5);
        assert!(g.is_free((0, 0)) && g.is_free((2, 0)) && !g.is_free((3, 0)));
    }

    #[test]
    fn rejects_bad_geojson() {
        let e = parse_land("{", "x.geojson").unwrap_err().to_string();
        assert!(e.contains("x.geojson"), "{e}");
        let e = parse_land(r#"{"type":"Point","coordinates":[1,2]}"#, "p.geojson")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no Polygon"), "{e}");
        let e = parse_land(
            r#"{"type":"Polygon","coordinates":[[[0,0],[500,0],[0,1],[0,0]]]}"#,
            "d.geojson",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("degrees"), "{e}");
    }
}
