//! The city table: loading it from CSV and placing each city on the floor.

use super::grid::{Cell, OccupancyGrid};
use super::projection::Projection;
use super::MapError;

/// A city placed on the floor.
#[derive(Debug, Clone, PartialEq)]
pub struct City {
    pub name: String,
    /// Degrees north.
    pub lat: f64,
    /// Degrees east.
    pub lon: f64,
    pub population: u64,
    /// The area the population counts (e.g. "Leeds (local authority)"); may be empty.
    pub population_area: String,
    /// Where the figure comes from (e.g. "ONS Census 2021 usual residents"); may be empty.
    pub population_source: String,
    /// The year of the figure, if given.
    pub population_year: Option<u32>,
    /// Floor position (m): the projected position, or the centre of the nearest free cell when
    /// the projected position fell on a blocked (sea) cell.
    pub pos: [f64; 2],
    /// The cell holding `pos` (always free).
    pub cell: Cell,
    /// The projected floor position when the city was moved off a sea cell, else None.
    pub moved_from: Option<[f64; 2]>,
}

impl City {
    /// How far the city was moved off the sea (floor metres; 0 if it was not).
    pub fn moved_by(&self) -> f64 {
        self.moved_from
            .map(|q| (q[0] - self.pos[0]).hypot(q[1] - self.pos[1]))
            .unwrap_or(0.0)
    }
}

/// A row of the city table before it is placed.
#[derive(Debug, Clone, PartialEq)]
pub struct CityRecord {
    pub name: String,
    pub lat: f64,
    pub lon: f64,
    pub population: u64,
    pub population_area: String,
    pub population_source: String,
    pub population_year: Option<u32>,
    /// 1-based line in the source file, for errors.
    pub line: u64,
}

const REQUIRED: [&str; 4] = ["name", "latitude", "longitude", "population"];

/// Parses a city table: a CSV file with a header naming at least `name`, `latitude` (degrees
/// north), `longitude` (degrees east) and `population` (a whole number), and optionally
/// `population_area`, `population_source` and `population_year`; other columns are ignored.
/// Errors name `file`, the line and the field, and what was expected.
pub fn parse_cities(text: &str, file: &str) -> Result<Vec<CityRecord>, MapError> {
    let csv_err = |line: Option<u64>, field: Option<&str>, message: String| MapError::Csv {
        file: file.to_string(),
        line,
        field: field.map(str::to_string),
        message,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = rdr
        .headers()
        .map_err(|e| csv_err(Some(1), None, e.to_string()))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    for name in REQUIRED {
        if col(name).is_none() {
            return Err(csv_err(
                Some(1),
                Some(name),
                format!(
                    "the header has no `{name}` column (it needs {})",
                    REQUIRED.join(", ")
                ),
            ));
        }
    }
    let [i_name, i_lat, i_lon, i_pop] = REQUIRED.map(|n| col(n).unwrap_or(0));
    let (i_area, i_src, i_year) = (
        col("population_area"),
        col("population_source"),
        col("population_year"),
    );

    let mut out: Vec<CityRecord> = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map(|p| p.line());
            let msg = match e.kind() {
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                } => format!("expected {expected_len} fields like the header, found {len}"),
                _ => e.to_string(),
            };
            csv_err(line, None, msg)
        })?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        let get = |i: usize| rec.get(i).unwrap_or("");
        let name = get(i_name).to_string();
        if name.is_empty() {
            return Err(csv_err(
                Some(line),
                Some("name"),
                "expected a city name, found nothing".into(),
            ));
        }
        let number = |i: usize, field: &str, lo: f64, hi: f64| -> Result<f64, MapError> {
            let s = get(i);
            match s.parse::<f64>() {
                Ok(v) if v.is_finite() && (lo..=hi).contains(&v) => Ok(v),
                Ok(_) => Err(csv_err(
                    Some(line),
                    Some(field),
                    format!("expected a number in [{lo}, {hi}], found `{s}`"),
                )),
                Err(_) => Err(csv_err(
                    Some(line),
                    Some(field),
                    format!("expected a number in [{lo}, {hi}], found `{s}`"),
                )),
            }
        };
        let lat = number(i_lat, "latitude", -90.0, 90.0)?;
        let lon = number(i_lon, "longitude", -180.0, 180.0)?;
        let pop_s = get(i_pop);
        let population: u64 = pop_s.parse().map_err(|_| {
            csv_err(
                Some(line),
                Some("population"),
                format!("expected a whole number of people, found `{pop_s}`"),
            )
        })?;
        let population_year = match i_year.map(get) {
            None | Some("") => None,
            Some(s) => Some(s.parse::<u32>().map_err(|_| {
                csv_err(
                    Some(line),
                    Some("population_year"),
                    format!("expected a year, found `{s}`"),
                )
            })?),
        };
        if let Some(prev) = out.iter().find(|c| c.name.eq_ignore_ascii_case(&name)) {
            return Err(csv_err(
                Some(line),
                Some("name"),
                format!("`{name}` is listed twice (first on line {})", prev.line),
            ));
        }
        out.push(CityRecord {
            name,
            lat,
            lon,
            population,
            population_area: i_area.map(get).unwrap_or("").to_string(),
            population_source: i_src.map(get).unwrap_or("").to_string(),
            population_year,
            line,
        });
    }
    Ok(out)
}

/// Projects each city onto the floor; a city on a blocked cell moves to the centre of the
/// nearest free cell (see [`OccupancyGrid::nearest_free`]) and records where it was. A city
/// projected off the floor is an error.
pub fn place_cities(
    records: Vec<CityRecord>,
    file: &str,
    projection: &Projection,
    grid: &OccupancyGrid,
) -> Result<Vec<City>, MapError> {
    records
        .into_iter()
        .map(|r| {
            let p = projection.to_floor(r.lat, r.lon);
            let (pos, cell, moved_from) = match grid.cell_at(p) {
                None => {
                    return Err(MapError::CityOffFloor {
                        file: file.to_string(),
                        line: r.line,
                        name: r.name,
                        pos: p,
                        extent: grid.extent(),
                    })
                }
                Some(cell) if grid.is_free(cell) => (p, cell, None),
                Some(_) => {
                    let cell = grid
                        .nearest_free(p, 0.0)
                        .ok_or_else(|| MapError::NoFreeCell {
                            what: format!("city `{}`", r.name),
                        })?;
                    (grid.cell_center(cell), cell, Some(p))
                }
            };
            Ok(City {
                name: r.name,
                lat: r.lat,
                lon: r.lon,
                population: r.population,
                population_area: r.population_area,
                population_source: r.population_source,
                population_year: r.population_year,
                pos,
                cell,
                moved_from,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "name,latitude,longitude,population,population_year\n";

    fn err(body: &str) -> String {
        parse_cities(&format!("{HEAD}{body}"), "c.csv")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn parses_a_table_and_ignores_extra_columns() {
        let t = "name,latitude,longitude,population,extra\nA,51.5,-0.1,100,x\n\"B, C\",52,-1,7,y\n";
        let c = parse_cities(t, "c.csv").unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c[1].name, "B, C");
        assert_eq!((c[1].population, c[1].line), (7, 3));
        assert_eq!(c[0].population_year, None);
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let s = err("A,51.5,-0.1,100,2021\nB,abc,-1,5,2021\n");
        assert!(
            s.contains("c.csv:3") && s.contains("`latitude`") && s.contains("`abc`"),
            "{s}"
        );
        let s = err("A,95,-0.1,100,2021\n");
        assert!(s.contains("c.csv:2") && s.contains("[-90, 90]"), "{s}");
        let s = err("A,51,-0.1,lots,2021\n");
        assert!(
            s.contains("`population`") && s.contains("whole number"),
            "{s}"
        );
        let s = err("A,51,-0.1,5,soon\n");
        assert!(s.contains("`population_year`"), "{s}");
        let s = err("A,51,-0.1\n");
        assert!(
            s.contains("c.csv:2") && s.contains("expected 5 fields"),
            "{s}"
        );
        let s = err("A,51,-0.1,5,2021\na,52,-1,5,2021\n");
        assert!(
            s.contains("c.csv:3") && s.contains("twice") && s.contains("line 2"),
            "{s}"
        );
        let s = parse_cities("name,lat,lon,population\n", "c.csv")
            .unwrap_err()
            .to_string();
        assert!(s.contains("c.csv:1") && s.contains("`latitude`"), "{s}");
    }

    #[test]
    fn a_city_on_the_sea_moves_to_the_nearest_free_cell() {
        // Land only in the eastern column of a 3 × 1 floor.
        let g = OccupancyGrid::from_fn(3, 1, 1.0, |c, _| c == 2);
        let proj = Projection::new(0.0, 0.0, 1.0, [0.0, 0.0]);
        let rec = |name: &str, x: f64| CityRecord {
            name: name.into(),
            lat: proj.to_geo([x, 0.5])[0],
            lon: proj.to_geo([x, 0.5])[1],
            population: 1,
            population_area: String::new(),
            population_source: String::new(),
            population_year: None,
            line: 2,
        };
        let c = place_cities(vec![rec("wet", 0.4), rec("dry", 2.2)], "t", &proj, &g).unwrap();
        assert_eq!(c[0].cell, (2, 0));
        assert_eq!(c[0].pos, [2.5, 0.5]);
        let from = c[0].moved_from.unwrap();
        assert!((from[0] - 0.4).abs() < 1e-9);
        assert!((c[0].moved_by() - 2.1).abs() < 1e-9);
        assert_eq!(c[1].moved_from, None);
        let e = place_cities(vec![rec("far", 7.0)], "t", &proj, &g).unwrap_err();
        assert!(e.to_string().contains("far"), "{e}");
    }
}
