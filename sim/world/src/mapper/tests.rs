//! Tests of the UK map built from the committed assets.

use std::sync::OnceLock;

use super::*;

fn uk() -> &'static FloorMap {
    static MAP: OnceLock<FloorMap> = OnceLock::new();
    MAP.get_or_init(|| FloorMap::uk().expect("the committed UK map loads"))
}

fn at(name: &str) -> [f64; 2] {
    uk().city(name)
        .unwrap_or_else(|| panic!("{name} in the table"))
        .pos
}

const REQUIRED: [&str; 9] = [
    "London",
    "Liverpool",
    "Manchester",
    "Birmingham",
    "Leeds",
    "Glasgow",
    "Edinburgh",
    "Cardiff",
    "Belfast",
];

#[test]
fn shape_and_scale() {
    let m = uk();
    assert_eq!((m.grid.cols(), m.grid.rows()), (30, 40));
    assert_eq!(m.grid.extent(), [3.0, 4.0]);
    // The UK spans about 1 200 km north to south (Lizard ≈ 50.0° N to Shetland ≈ 60.8° N) over
    // 3.8 m of floor: a bit over 300 km per metre.
    let k = m.projection.km_per_floor_metre();
    assert!((300.0..340.0).contains(&k), "{k} km/m");
    // Free cells times their ground area is about the UK's land area (≈ 243 000 km²).
    let free = m.grid.free_cells().count() as f64;
    let km2 = free * (0.1 * k).powi(2);
    assert!(
        (km2 / 243_000.0 - 1.0).abs() < 0.15,
        "{free} free cells, {km2} km²"
    );
}

#[test]
fn table_has_the_required_cities_on_free_cells() {
    let m = uk();
    assert!(m.cities.len() >= 15);
    for name in REQUIRED {
        assert!(m.city(name).is_some(), "{name}");
    }
    assert_eq!(m.city("  lOnDoN ").map(|c| c.name.as_str()), Some("London"));
    assert!(m.city("Atlantis").is_none());
    for c in &m.cities {
        assert!(m.grid.is_free(c.cell), "{} on {:?}", c.name, c.cell);
        assert_eq!(m.grid.cell_at(c.pos), Some(c.cell), "{}", c.name);
        // A move off the sea is at most a couple of cells on this map.
        assert!(c.moved_by() < 0.25, "{} moved {} m", c.name, c.moved_by());
        if c.moved_from.is_none() {
            let p = m.projection.to_floor(c.lat, c.lon);
            assert!((p[0] - c.pos[0]).abs() < 1e-12 && (p[1] - c.pos[1]).abs() < 1e-12);
        }
    }
}

#[test]
fn moved_cities_are_reported() {
    let m = uk();
    let notes = m.moved_city_notes();
    assert_eq!(notes.len(), m.moved_cities().count());
    for (note, city) in notes.iter().zip(m.moved_cities()) {
        assert!(
            note.starts_with(&city.name) && note.contains("sea cell"),
            "{note}"
        );
    }
}

#[test]
fn geography_is_the_right_way_round() {
    let (london, liverpool, edinburgh) = (at("London"), at("Liverpool"), at("Edinburgh"));
    assert!(london[0] > liverpool[0], "London east of Liverpool");
    assert!(london[1] < edinburgh[1], "London south of Edinburgh");
    assert!(at("Glasgow")[0] < edinburgh[0], "Glasgow west of Edinburgh");
    assert!(
        at("Cardiff")[1] < at("Birmingham")[1],
        "Cardiff south of Birmingham"
    );
    assert!(
        at("Aberdeen")[1] > at("Glasgow")[1],
        "Aberdeen north of Glasgow"
    );
    assert!(at("Belfast")[0] < liverpool[0], "Belfast west of Liverpool");
}

#[test]
fn the_irish_sea_lies_between_belfast_and_liverpool() {
    let m = uk();
    let (a, b) = (at("Belfast"), at("Liverpool"));
    let sea = (0..=100)
        .map(|i| i as f64 / 100.0)
        .map(|t| [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t])
        .filter_map(|p| m.grid.cell_at(p))
        .filter(|&c| !m.grid.is_free(c))
        .collect::<std::collections::BTreeSet<_>>();
    assert!(sea.len() >= 3, "sea cells on the line: {sea:?}");
    // And Ireland is not joined to Great Britain: no 4-connected free path from Belfast to
    // Liverpool.
    assert!(!connected(
        &m.grid,
        m.city("Belfast").unwrap().cell,
        m.city("Liverpool").unwrap().cell
    ));
    // Great Britain is: London, Cardiff and Edinburgh are on one land mass.
    let london = m.city("London").unwrap().cell;
    for name in ["Cardiff", "Edinburgh", "Glasgow", "Aberdeen", "Plymouth"] {
        assert!(
            connected(&m.grid, london, m.city(name).unwrap().cell),
            "{name}"
        );
    }
}

fn connected(g: &OccupancyGrid, a: Cell, b: Cell) -> bool {
    let mut seen = vec![false; g.cols() * g.rows()];
    let mut stack = vec![a];
    while let Some(c) = stack.pop() {
        if c == b {
            return true;
        }
        if std::mem::replace(&mut seen[g.index(c)], true) {
            continue;
        }
        for (dc, dr) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
            let (nc, nr) = (c.0 as i64 + dc, c.1 as i64 + dr);
            if g.is_free_i(nc, nr) {
                stack.push((nc as usize, nr as usize));
            }
        }
    }
    false
}

#[test]
fn london_edinburgh_on_the_floor_is_534_km() {
    let m = uk();
    let (l, e) = (m.city("London").unwrap(), m.city("Edinburgh").unwrap());
    let gc = great_circle_m((l.lat, l.lon), (e.lat, e.lon));
    assert!((gc / 1000.0 - 534.0).abs() < 4.0, "{gc}");
    let p = (
        m.projection.to_floor(l.lat, l.lon),
        m.projection.to_floor(e.lat, e.lon),
    );
    let floor_km = (p.0[0] - p.1[0]).hypot(p.0[1] - p.1[1]) * m.projection.km_per_floor_metre();
    assert!(
        (floor_km * 1000.0 / gc - 1.0).abs() < 2e-3,
        "{floor_km} km vs {gc} m"
    );
    // Round trip through the floor.
    let g = m.projection.to_geo(p.0);
    assert!((g[0] - l.lat).abs() < 1e-9 && (g[1] - l.lon).abs() < 1e-9);
}

#[test]
fn land_polygons_and_grid_agree_on_city_centres() {
    let m = uk();
    // Inland cities sit on land by the polygons too.
    for name in [
        "Birmingham",
        "Leeds",
        "Manchester",
        "Nottingham",
        "Leicester",
        "Coventry",
    ] {
        assert!(m.is_land(at(name)), "{name}");
    }
    // The middle of the North Sea and the Atlantic west of Ireland are not.
    assert!(!m.is_land(m.projection.to_floor(56.0, 3.0)));
    assert!(!m.is_land(m.projection.to_floor(54.0, -10.0)));
    assert!(!m.coastline.is_empty());
    for poly in &m.coastline {
        assert_eq!(poly.exterior.first(), poly.exterior.last());
        for q in &poly.exterior {
            assert!(
                (0.0..=3.0).contains(&q[0]) && (0.0..=4.0).contains(&q[1]),
                "{q:?}"
            );
        }
    }
}

#[test]
fn phi_is_normalised_with_its_peak_at_london() {
    let m = uk();
    let phi = m.population();
    assert!(phi.fits(&m.grid));
    assert!(phi.values().iter().all(|v| (0.0..=1.0).contains(v)));
    let (cell, max) = phi.argmax();
    assert!((max - 1.0).abs() < 1e-12);
    let london = m.city("London").unwrap().cell;
    let d = (cell.0 as i64 - london.0 as i64)
        .abs()
        .max((cell.1 as i64 - london.1 as i64).abs());
    assert!(d <= 1, "peak at {cell:?}, London at {london:?}");
    // Sea cells are 0.
    for c in m.grid.blocked_cells() {
        assert_eq!(phi.value(c), 0.0);
    }
    // φ is high at London, small in the empty Highlands, and has a steep rim round London.
    assert!(phi.at(at("London")) > 0.8);
    assert!(phi.at(m.projection.to_floor(57.5, -5.0)) < 0.01);
    let g = phi.gradient_magnitudes();
    let (steep, _) = g.argmax();
    let ds = (steep.0 as i64 - london.0 as i64)
        .abs()
        .max((steep.1 as i64 - london.1 as i64).abs());
    assert!(ds <= 3, "steepest at {steep:?}");
}

#[test]
fn layers_load_from_csv_with_the_grids_shape() {
    let mut m = uk().clone();
    let dir = std::env::temp_dir().join(format!("mapper-layer-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("noise.csv");
    let rows: Vec<String> = (0..40)
        .rev()
        .map(|r| {
            (0..30)
                .map(|c| format!("{}", c + 100 * r))
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect();
    std::fs::write(&path, rows.join("\n")).unwrap();
    let l = m.load_layer_csv("noise", &path).unwrap();
    assert_eq!(l.value((0, 0)), 0.0);
    assert_eq!(l.value((29, 39)), 3929.0);
    assert!(m.layer("noise").is_some());

    // A layer of the wrong shape is refused, with the file and what was expected.
    std::fs::write(&path, "1,2,3\n").unwrap();
    let e = m.load_layer_csv("bad", &path).unwrap_err().to_string();
    assert!(
        e.contains("noise.csv:1") && e.contains("expected 30 values"),
        "{e}"
    );
    let small = FieldLayer::new("small", 3, 4, 0.1, vec![0.0; 12]).unwrap();
    assert!(m.add_layer(small).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn from_paths_names_missing_files() {
    let e = FloorMap::from_paths("/nope/uk.geojson", "/nope/c.csv", &MapConfig::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("/nope/uk.geojson"), "{e}");
    // A city off the floor is refused by file, line and name.
    let e = FloorMap::from_sources(
        UK_GEOJSON,
        "uk",
        "name,latitude,longitude,population\nLondon,51.5,-0.13,1\nNew York,40.7,-74.0,8000000\n",
        "far.csv",
        &MapConfig::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("far.csv:3") && e.contains("New York"), "{e}");
}
