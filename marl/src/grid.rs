//! The grid world's map: obstacles, the distance transform the reward reads, and the spawn
//! candidates. Cells are (x, y) with x the column and y the row, row 0 at the top, as the text
//! maps are printed (../shared/docs/marl.md).

use crate::MarlError;

/// A grid cell (x: column, y: row from the top).
pub type Cell = [i32; 2];

/// The paper's 40×40 training map (the authors' blocky UK outline).
pub const PAPER_40X40: &str = include_str!("../../assets/paper_grid_40x40.txt");
/// Spawn candidates of the paper's map, in the reference implementation's order.
pub const PAPER_CANDIDATES: [Cell; 5] = [[16, 37], [31, 30], [24, 19], [20, 19], [19, 3]];
/// Largest grid side accepted (the observation normalises by it; bigger maps are not a grid
/// world any more but a planning problem).
pub const MAX_SIDE: usize = 256;

#[derive(Debug, Clone, PartialEq)]
pub struct GridMap {
    width: usize,
    height: usize,
    blocked: Vec<bool>,
    /// Euclidean distance from each free cell to the nearest obstacle cell (cells); infinite
    /// when the map has no obstacle.
    edt: Vec<f32>,
    candidates: Vec<Cell>,
    /// The normaliser G of the observation: the larger side.
    side: f32,
}

impl GridMap {
    /// A map from rows of blocked flags (`blocked[y][x]`) and its spawn candidates.
    pub fn new(blocked: Vec<Vec<bool>>, candidates: Vec<Cell>) -> Result<Self, MarlError> {
        let height = blocked.len();
        let width = blocked.first().map_or(0, Vec::len);
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(MarlError::Map(format!(
                "a grid must be 1..={MAX_SIDE} cells a side, got {width}×{height}"
            )));
        }
        if let Some(y) = blocked.iter().position(|row| row.len() != width) {
            return Err(MarlError::Map(format!(
                "row {y} has {} cells, row 0 has {width}",
                blocked[y].len()
            )));
        }
        let mut map = Self {
            width,
            height,
            blocked: blocked.into_iter().flatten().collect(),
            edt: Vec::new(),
            candidates: Vec::new(),
            side: width.max(height) as f32,
        };
        map.edt = map.distance_transform();
        map.set_candidates(candidates)?;
        Ok(map)
    }

    /// A square text map as marl.md defines it: `#` is an obstacle; only the first `side`
    /// characters of each of the first `side` lines count, where `side` is the number of lines
    /// (so the paper's 41-character lines give 40×40).
    pub fn from_text(text: &str, candidates: Vec<Cell>) -> Result<Self, MarlError> {
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        let side = lines.len();
        let rows = lines
            .iter()
            .enumerate()
            .map(|(y, line)| {
                let row: Vec<bool> = line.chars().take(side).map(|ch| ch == '#').collect();
                if row.len() < side {
                    Err(MarlError::Map(format!(
                        "line {}: {} characters, a {side}-line map needs at least {side}",
                        y + 1,
                        row.len()
                    )))
                } else {
                    Ok(row)
                }
            })
            .collect::<Result<Vec<_>, _>>()?;
        Self::new(rows, candidates)
    }

    /// The paper's 40×40 map with its five candidates.
    pub fn paper() -> Self {
        Self::from_text(PAPER_40X40, PAPER_CANDIDATES.to_vec())
            .expect("the shipped paper map is valid")
    }

    /// The same obstacles with other spawn candidates.
    pub fn with_candidates(&self, candidates: Vec<Cell>) -> Result<Self, MarlError> {
        let mut map = self.clone();
        map.set_candidates(candidates)?;
        Ok(map)
    }

    fn set_candidates(&mut self, candidates: Vec<Cell>) -> Result<(), MarlError> {
        for (k, &c) in candidates.iter().enumerate() {
            if !self.is_free(c) {
                return Err(MarlError::Map(format!(
                    "candidate {k} at {c:?} is not a free cell of the {}×{} map",
                    self.width, self.height
                )));
            }
            if candidates[..k].contains(&c) {
                return Err(MarlError::Map(format!(
                    "candidate {k} at {c:?} is repeated"
                )));
            }
        }
        self.candidates = candidates;
        Ok(())
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    /// The observation's normaliser G (the larger side).
    pub fn side(&self) -> f32 {
        self.side
    }
    pub fn candidates(&self) -> &[Cell] {
        &self.candidates
    }
    pub fn contains(&self, [x, y]: Cell) -> bool {
        x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height
    }
    fn index(&self, [x, y]: Cell) -> usize {
        y as usize * self.width + x as usize
    }
    /// Whether `c` is an obstacle; cells off the grid are not (the observation's rule).
    pub fn is_obstacle(&self, c: Cell) -> bool {
        self.contains(c) && self.blocked[self.index(c)]
    }
    pub fn is_free(&self, c: Cell) -> bool {
        self.contains(c) && !self.blocked[self.index(c)]
    }
    /// Distance from free cell `c` to the nearest obstacle cell (0 on an obstacle).
    pub fn obstacle_distance(&self, c: Cell) -> f32 {
        if self.contains(c) {
            self.edt[self.index(c)]
        } else {
            0.0
        }
    }
    /// Clips a cell onto the grid.
    pub fn clip(&self, [x, y]: Cell) -> Cell {
        [
            x.clamp(0, self.width as i32 - 1),
            y.clamp(0, self.height as i32 - 1),
        ]
    }

    /// Exact Euclidean distance transform by brute force: maps are small (≤ 256² cells) and it
    /// runs once per map, so exactness beats a clever pass.
    fn distance_transform(&self) -> Vec<f32> {
        let obstacles: Vec<Cell> = (0..self.height as i32)
            .flat_map(|y| (0..self.width as i32).map(move |x| [x, y]))
            .filter(|&c| self.blocked[self.index(c)])
            .collect();
        (0..self.height as i32)
            .flat_map(|y| (0..self.width as i32).map(move |x| [x, y]))
            .map(|c| {
                obstacles
                    .iter()
                    .map(|o| (((o[0] - c[0]).pow(2) + (o[1] - c[1]).pow(2)) as f32).sqrt())
                    .fold(f32::INFINITY, f32::min)
            })
            .collect()
    }

    /// The map as text, `#` for obstacles (for figures and error messages).
    pub fn to_text(&self) -> String {
        (0..self.height as i32)
            .map(|y| {
                (0..self.width as i32)
                    .map(|x| if self.is_obstacle([x, y]) { '#' } else { '.' })
                    .collect::<String>()
                    + "\n"
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_map_is_40_by_40_with_free_candidates() {
        let m = GridMap::paper();
        assert_eq!((m.width(), m.height()), (40, 40));
        assert!(m.candidates().iter().all(|&c| m.is_free(c)));
        // The first line starts with nine obstacles, then free cells.
        assert!(m.is_obstacle([8, 0]) && !m.is_obstacle([9, 0]));
    }

    #[test]
    fn distance_transform_against_a_hand_count() {
        let rows = ["#....", ".....", "....."];
        let blocked = rows
            .iter()
            .map(|r| r.chars().map(|c| c == '#').collect())
            .collect();
        let m = GridMap::new(blocked, vec![]).unwrap();
        assert_eq!(m.obstacle_distance([0, 0]), 0.0);
        assert_eq!(m.obstacle_distance([1, 0]), 1.0);
        assert!((m.obstacle_distance([1, 1]) - 2f32.sqrt()).abs() < 1e-6);
        assert!((m.obstacle_distance([4, 2]) - 20f32.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn bad_maps_are_errors_not_panics() {
        assert!(GridMap::from_text("", vec![]).is_err());
        assert!(GridMap::from_text("##\n#", vec![]).is_err());
        let e = GridMap::from_text("..\n..", vec![[5, 5]]).unwrap_err();
        assert!(e.to_string().contains("candidate 0"), "{e}");
    }
}
