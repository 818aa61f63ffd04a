//! The floor map of the UK: projection, occupancy grid, cities, field layers φ and coverage Ψ.
//!
//! Floor frame: x east, y north, metres, origin at the floor's south-west corner. The UK map is
//! 3 m (x) × 4 m (y), 30 × 40 cells of 10 cm, with the UK's north–south extent along y.
//!
//! - [`Projection`]: spherical transverse Mercator about −2° E, 49° N (the British National
//!   Grid's true origin), scaled so that the land's north–south extent fills the 4 m less a
//!   [`MapConfig::margin`] of 0.1 m at each end, and centred east–west.
//! - [`OccupancyGrid`]: a cell is free when at least half its area is land, estimated by 4 × 4
//!   supersampling against the projected polygons ([`MapConfig::samples_per_axis`],
//!   [`MapConfig::min_land_fraction`]); sea is blocked.
//! - [`City`]: from a CSV table; one that lands on a sea cell moves to the nearest free cell and
//!   records `moved_from`.
//! - [`FieldLayer`]: φ per cell with bilinear interpolation; the population layer is a sum of
//!   Gaussians (σ = 0.15 m by default) scaled by population, normalised to [0, 1].
//! - [`Coverage`]: Ψ, visit counts per cell.

mod cities;
mod coast;
mod field;
mod grid;
mod projection;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;
use std::path::Path;

pub use cities::{parse_cities, place_cities, City, CityRecord};
pub use coast::FloorPolygon;
pub use field::{Coverage, FieldLayer, DEFAULT_POPULATION_SIGMA};
pub use grid::{Cell, OccupancyGrid};
pub use projection::{great_circle_m, Projection, EARTH_RADIUS_M};

/// The UK outline committed under assets/ (Natural Earth 50m, see assets/README.md).
pub const UK_GEOJSON: &str = include_str!("../../../../assets/uk.geojson");
/// The UK city table committed under assets/.
pub const UK_CITIES_CSV: &str = include_str!("../../../../assets/cities.csv");
/// The name of the population layer in [`FloorMap::layers`].
pub const POPULATION_LAYER: &str = "population";

/// Largest GeoJSON or city table read (bytes).
pub const MAX_MAP_FILE_BYTES: u64 = 64 << 20;

/// Everything that can go wrong building a map or loading a layer.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: not usable GeoJSON land: {message}")]
    GeoJson { file: String, message: String },
    #[error("{file}{}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default(), field.as_ref().map(|f| format!(": field `{f}`")).unwrap_or_default())]
    Csv {
        file: String,
        line: Option<u64>,
        field: Option<String>,
        message: String,
    },
    #[error("{file}:{line}: city `{name}` projects to ({:.3}, {:.3}) m, off the {:.1} m × {:.1} m floor", pos[0], pos[1], extent[0], extent[1])]
    CityOffFloor {
        file: String,
        line: u64,
        name: String,
        pos: [f64; 2],
        extent: [f64; 2],
    },
    #[error("no free (land) cell on the map for {what}")]
    NoFreeCell { what: String },
    #[error("{file}:{line}{}: {message}", column.map(|c| format!(": column {c}")).unwrap_or_default())]
    LayerCsv {
        file: String,
        line: usize,
        column: Option<usize>,
        message: String,
    },
    #[error("layer `{layer}`: {message}")]
    Layer { layer: String, message: String },
    #[error("the map does not fit the floor: {0}")]
    Fit(String),
}

/// How a map is laid onto the floor. [`MapConfig::default`] is the UK map's.
#[derive(Debug, Clone, PartialEq)]
pub struct MapConfig {
    /// Cells along x (east).
    pub cols: usize,
    /// Cells along y (north).
    pub rows: usize,
    /// Cell side, floor metres.
    pub cell: f64,
    /// Sea left between the land's northern and southern extremes and the floor's edges (m); the
    /// land is centred east–west.
    pub margin: f64,
    /// Central meridian of the transverse Mercator, degrees east.
    pub lon0: f64,
    /// Latitude of origin, degrees north.
    pub lat0: f64,
    /// Supersampling: `k × k` points per cell for the land fraction.
    pub samples_per_axis: usize,
    /// A cell is free when its land fraction is at least this.
    pub min_land_fraction: f64,
    /// Width (floor metres) of the population kernel.
    pub population_sigma: f64,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            cols: 30,
            rows: 40,
            cell: 0.1,
            margin: 0.1,
            lon0: -2.0,
            lat0: 49.0,
            samples_per_axis: 4,
            min_land_fraction: 0.5,
            population_sigma: DEFAULT_POPULATION_SIGMA,
        }
    }
}

/// The floor map: how the globe maps to the floor, which cells are land, the cities, the coast
/// for drawing and the field layers.
#[derive(Debug, Clone)]
pub struct FloorMap {
    pub projection: Projection,
    pub grid: OccupancyGrid,
    pub cities: Vec<City>,
    /// The land polygons in floor metres.
    pub coastline: Vec<FloorPolygon>,
    /// Field layers by name; always holds [`POPULATION_LAYER`].
    pub layers: BTreeMap<String, FieldLayer>,
    land: coast::Land,
}

impl FloorMap {
    /// The UK map from the committed assets (embedded in the binary, so it works from any
    /// directory), with [`MapConfig::default`].
    pub fn uk() -> Result<FloorMap, MapError> {
        // Built once per process (rasterising the coast is the costly part), cloned after.
        static UK: std::sync::OnceLock<FloorMap> = std::sync::OnceLock::new();
        if let Some(m) = UK.get() {
            return Ok(m.clone());
        }
        let m = Self::from_sources(
            UK_GEOJSON,
            "assets/uk.geojson",
            UK_CITIES_CSV,
            "assets/cities.csv",
            &MapConfig::default(),
        )?;
        Ok(UK.get_or_init(|| m).clone())
    }

    /// A map from a GeoJSON land file and a city table on disk.
    pub fn from_paths(
        geojson: impl AsRef<Path>,
        cities_csv: impl AsRef<Path>,
        config: &MapConfig,
    ) -> Result<FloorMap, MapError> {
        let read = |p: &Path| {
            userfile::read_text(p, MAX_MAP_FILE_BYTES).map_err(|source| MapError::Io {
                path: p.display().to_string(),
                source,
            })
        };
        let (g, c) = (geojson.as_ref(), cities_csv.as_ref());
        Self::from_sources(
            &read(g)?,
            &g.display().to_string(),
            &read(c)?,
            &c.display().to_string(),
            config,
        )
    }

    /// A map from GeoJSON and city-table texts; the names are used in errors.
    pub fn from_sources(
        geojson: &str,
        geojson_name: &str,
        cities_csv: &str,
        cities_name: &str,
        config: &MapConfig,
    ) -> Result<FloorMap, MapError> {
        let land_geo = coast::parse_land(geojson, geojson_name)?;
        let records = parse_cities(cities_csv, cities_name)?;
        let floor = [
            config.cols as f64 * config.cell,
            config.rows as f64 * config.cell,
        ];
        let projection = Projection::fit(
            config.lon0,
            config.lat0,
            coast::vertices(&land_geo),
            floor,
            config.margin,
        )
        .ok_or_else(|| {
            MapError::Fit(format!(
                "{geojson_name} on a {:.1} m × {:.1} m floor with a {} m margin",
                floor[0], floor[1], config.margin
            ))
        })?;
        let floor_land = coast::project(&land_geo, &projection);
        let land = coast::Land::new(&floor_land);
        let grid = land.grid(
            config.cols,
            config.rows,
            config.cell,
            config.samples_per_axis,
            config.min_land_fraction,
        );
        if grid.free_cells().next().is_none() {
            return Err(MapError::NoFreeCell {
                what: format!("anything: no cell of {geojson_name} is land by the coverage rule"),
            });
        }
        let cities = place_cities(records, cities_name, &projection, &grid)?;
        let phi = FieldLayer::population(&cities, &grid, config.population_sigma);
        let mut layers = BTreeMap::new();
        layers.insert(POPULATION_LAYER.to_string(), phi);
        Ok(FloorMap {
            projection,
            grid,
            cities,
            coastline: coast::floor_polygons(&floor_land),
            layers,
            land,
        })
    }

    /// The city named `name`, ignoring ASCII case and surrounding spaces.
    pub fn city(&self, name: &str) -> Option<&City> {
        let name = name.trim();
        self.cities
            .iter()
            .find(|c| c.name.eq_ignore_ascii_case(name))
    }

    /// The cities that were moved off a sea cell.
    pub fn moved_cities(&self) -> impl Iterator<Item = &City> {
        self.cities.iter().filter(|c| c.moved_from.is_some())
    }

    /// One line per moved city for the run to print, e.g. "Aberdeen was on a sea cell: moved
    /// 0.077 m (24 km) from (1.709, 2.599) to (1.650, 2.550), cell (16, 25)".
    pub fn moved_city_notes(&self) -> Vec<String> {
        let km = self.projection.km_per_floor_metre();
        self.moved_cities()
            .map(|c| {
                let from = c.moved_from.unwrap_or(c.pos);
                format!(
                    "{} was on a sea cell: moved {:.3} m ({:.0} km) from ({:.3}, {:.3}) to ({:.3}, {:.3}), cell ({}, {})",
                    c.name,
                    c.moved_by(),
                    c.moved_by() * km,
                    from[0],
                    from[1],
                    c.pos[0],
                    c.pos[1],
                    c.cell.0,
                    c.cell.1
                )
            })
            .collect()
    }

    /// The population layer φ.
    pub fn population(&self) -> &FieldLayer {
        &self.layers[POPULATION_LAYER]
    }

    /// A layer by name.
    pub fn layer(&self, name: &str) -> Option<&FieldLayer> {
        self.layers.get(name)
    }

    /// Adds (or replaces) a layer; it must have the grid's shape.
    pub fn add_layer(&mut self, layer: FieldLayer) -> Result<(), MapError> {
        if !layer.fits(&self.grid) {
            return Err(MapError::Layer {
                layer: layer.name().to_string(),
                message: format!(
                    "has {} × {} cells of {} m, the map {} × {} of {} m",
                    layer.cols(),
                    layer.rows(),
                    layer.cell_size(),
                    self.grid.cols(),
                    self.grid.rows(),
                    self.grid.cell_size()
                ),
            });
        }
        self.layers.insert(layer.name().to_string(), layer);
        Ok(())
    }

    /// Loads a layer from a CSV grid file (see [`FieldLayer::from_csv_str`]) and adds it.
    pub fn load_layer_csv(
        &mut self,
        name: &str,
        path: impl AsRef<Path>,
    ) -> Result<&FieldLayer, MapError> {
        let layer = FieldLayer::from_csv(name, path, &self.grid)?;
        self.add_layer(layer)?;
        Ok(&self.layers[name])
    }

    /// Whether floor point `p` lies on land by the polygons themselves (finer than the grid).
    pub fn is_land(&self, p: [f64; 2]) -> bool {
        self.land.contains(p)
    }

    /// An empty coverage map Ψ for this map's grid.
    pub fn coverage(&self) -> Coverage {
        Coverage::new(&self.grid)
    }
}
