//! Maze layouts (from `tasks.md`), their geometry, and the MJCF of their walls.
//!
//! A layout is ASCII art, top row first: `#` wall, `.` free, `S` start, `G` evaluation goal,
//! `B` movable block. Internally rows are stored bottom row first so that row index `i` grows
//! with `y`: cell `(i, j)` has its centre at `((j - j_start) * scale, (i - i_start) * scale)`.

use std::collections::VecDeque;
use std::fmt::Write;

use crate::TaskError;

/// AntMaze U: scale 4, eval goal (0, 8).
pub const U_MAZE: &str = "#####\n#G..#\n###.#\n#S..#\n#####";
/// AntMaze S: scale 4, eval goal (16, 16).
pub const S_MAZE: &str = "#######\n#....G#\n#.#####\n#.....#\n#####.#\n#S....#\n#######";
/// AntMaze W: scale 4, eval goal (0, 8).
pub const W_MAZE: &str = "#######\n#...#.#\n#.#.#.#\n#G#.#.#\n###.#.#\n#S....#\n#######";
/// AntFourRooms: scale 2, eval goal (14, 14).
pub const FOUR_ROOMS: &str = "###########\n#....#...G#\n#.........#\n#....#....#\n#....#....#\n\
##.#####.##\n#....#....#\n#.........#\n#.S..#....#\n#....#....#\n###########";
/// AntPush: scale 4, eval goal (0, 8) above the movable block `B`.
pub const PUSH_MAZE: &str = "#####\n##G##\n#.B.#\n#.S##\n#####";

/// What one grid cell holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    /// A fixed wall box of `scale x scale` footprint and height `scale / 2`.
    Wall,
    /// Free floor.
    Free,
    /// The start cell (free; the robot starts at its centre, the origin).
    Start,
    /// The evaluation-goal cell (free).
    Goal,
    /// The movable block's initial cell (free once the block has moved).
    Block,
}

/// A grid cell index: `(row, column)`, row 0 at the bottom (smallest `y`).
pub type CellIndex = (usize, usize);

/// A point of [`Maze::free_cell_grid`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridPoint {
    /// Where the robot is placed, in world coordinates.
    pub xy: [f64; 2],
    /// The cell the point lies in.
    pub cell: CellIndex,
    /// The cell's distance from the start, in cells along the maze.
    pub distance: usize,
}

/// A parsed maze layout with its cell size.
#[derive(Debug, Clone, PartialEq)]
pub struct Maze {
    cells: Vec<Vec<Cell>>,
    scale: f64,
    start: CellIndex,
}

impl Maze {
    /// Parses a layout (top row first) with cells of edge `scale`. Exactly one `S` is required
    /// and all rows must have the same length.
    pub fn parse(layout: &str, scale: f64) -> Result<Self, TaskError> {
        let mut cells = Vec::new();
        for line in layout.lines().rev() {
            let row = line
                .chars()
                .map(|c| match c {
                    '#' => Ok(Cell::Wall),
                    '.' => Ok(Cell::Free),
                    'S' => Ok(Cell::Start),
                    'G' => Ok(Cell::Goal),
                    'B' => Ok(Cell::Block),
                    other => Err(TaskError::Layout(format!(
                        "unknown cell character {other:?}"
                    ))),
                })
                .collect::<Result<Vec<_>, _>>()?;
            cells.push(row);
        }
        let ncols = cells.first().map_or(0, Vec::len);
        if ncols == 0 || cells.iter().any(|r| r.len() != ncols) {
            return Err(TaskError::Layout(
                "rows must be non-empty and of equal length".into(),
            ));
        }
        let starts: Vec<CellIndex> = Self::find_in(&cells, Cell::Start).collect();
        let [start] = starts[..] else {
            return Err(TaskError::Layout(format!(
                "need exactly one `S`, found {}",
                starts.len()
            )));
        };
        Ok(Self {
            cells,
            scale,
            start,
        })
    }

    fn find_in(cells: &[Vec<Cell>], what: Cell) -> impl Iterator<Item = CellIndex> + '_ {
        cells.iter().enumerate().flat_map(move |(i, row)| {
            row.iter()
                .enumerate()
                .filter(move |&(_, c)| *c == what)
                .map(move |(j, _)| (i, j))
        })
    }

    /// Cell edge length.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.cells.len()
    }

    /// Number of columns.
    pub fn ncols(&self) -> usize {
        self.cells[0].len()
    }

    /// The cell at `(row, column)` (row 0 at the bottom).
    pub fn cell(&self, (i, j): CellIndex) -> Cell {
        self.cells[i][j]
    }

    /// The start cell.
    pub fn start(&self) -> CellIndex {
        self.start
    }

    /// All cells of one kind, bottom row first.
    pub fn cells_of(&self, what: Cell) -> impl Iterator<Item = CellIndex> + '_ {
        Self::find_in(&self.cells, what)
    }

    /// The world `(x, y)` of a cell's centre.
    pub fn center(&self, (i, j): CellIndex) -> [f64; 2] {
        [
            (j as f64 - self.start.1 as f64) * self.scale,
            (i as f64 - self.start.0 as f64) * self.scale,
        ]
    }

    /// The cell containing world point `(x, y)`, or `None` outside the grid.
    pub fn cell_at(&self, [x, y]: [f64; 2]) -> Option<CellIndex> {
        let j = (x / self.scale + self.start.1 as f64 + 0.5).floor();
        let i = (y / self.scale + self.start.0 as f64 + 0.5).floor();
        let inside =
            i >= 0.0 && j >= 0.0 && (i as usize) < self.nrows() && (j as usize) < self.ncols();
        inside.then_some((i as usize, j as usize))
    }

    /// Whether `(x, y)` lies in a wall cell or outside the grid.
    pub fn is_wall_at(&self, point: [f64; 2]) -> bool {
        self.cell_at(point)
            .is_none_or(|c| self.cell(c) == Cell::Wall)
    }

    /// The box training goals are drawn from: `[lo, hi]` with
    /// `lo = ((0.5 - j_start) * scale, (0.5 - i_start) * scale)` and
    /// `hi = ((ncols - 1.5 - j_start) * scale, (nrows - 1.5 - i_start) * scale)`.
    pub fn inner_box(&self) -> ([f64; 2], [f64; 2]) {
        let (i0, j0) = (self.start.0 as f64, self.start.1 as f64);
        let (nr, nc) = (self.nrows() as f64, self.ncols() as f64);
        (
            [(0.5 - j0) * self.scale, (0.5 - i0) * self.scale],
            [(nc - 1.5 - j0) * self.scale, (nr - 1.5 - i0) * self.scale],
        )
    }

    /// Whether a 4-connected path of non-wall cells leads from `from` to `to`, treating the
    /// cells in `blocked` as walls too (e.g. the cell a movable block occupies).
    pub fn path_exists(&self, from: CellIndex, to: CellIndex, blocked: &[CellIndex]) -> bool {
        self.distances_from(from, blocked)[to.0][to.1].is_some()
    }

    /// Per cell (`[row][column]`), the number of steps of the shortest 4-connected path of
    /// non-wall cells from `from`, with the cells in `blocked` as walls too; `None` where no
    /// path leads (walls, blocked cells, and everything when `from` itself is closed).
    pub fn distances_from(
        &self,
        from: CellIndex,
        blocked: &[CellIndex],
    ) -> Vec<Vec<Option<usize>>> {
        let open = |c: CellIndex| self.cell(c) != Cell::Wall && !blocked.contains(&c);
        let mut distance = vec![vec![None; self.ncols()]; self.nrows()];
        if !open(from) {
            return distance;
        }
        let mut queue = VecDeque::from([from]);
        distance[from.0][from.1] = Some(0);
        while let Some((i, j)) = queue.pop_front() {
            let next = distance[i][j].map(|d| d + 1);
            let neighbours = [
                (i.wrapping_sub(1), j),
                (i + 1, j),
                (i, j.wrapping_sub(1)),
                (i, j + 1),
            ];
            for (ni, nj) in neighbours {
                if ni < self.nrows()
                    && nj < self.ncols()
                    && distance[ni][nj].is_none()
                    && open((ni, nj))
                {
                    distance[ni][nj] = next;
                    queue.push_back((ni, nj));
                }
            }
        }
        distance
    }

    /// The evaluation goal's cell (`G`), if the layout has one.
    pub fn goal_cell(&self) -> Option<CellIndex> {
        self.cells_of(Cell::Goal).next()
    }

    /// Points at which to place the robot to look at the whole maze: an `n x n` grid inside
    /// every free cell a path from the start reaches (`n = per_cell`), a tenth of a cell clear
    /// of the walls, cells bottom row first, each point with its cell and the cell's distance
    /// from the start along the maze (the grid of `csr plot subgoals` and of the learner's
    /// `diagnostics/grid_phi_to_xy_r2`).
    pub fn free_cell_grid(&self, per_cell: usize) -> Vec<GridPoint> {
        let spread = 0.8 * self.scale;
        let offsets: Vec<f64> = (0..per_cell)
            .map(|k| ((k as f64 + 0.5) / per_cell as f64 - 0.5) * spread)
            .collect();
        let mut points = Vec::new();
        for (i, row) in self.distances_from(self.start, &[]).iter().enumerate() {
            for (j, distance) in row.iter().enumerate() {
                let Some(distance) = *distance else { continue };
                let [cx, cy] = self.center((i, j));
                for dy in &offsets {
                    for dx in &offsets {
                        points.push(GridPoint {
                            xy: [cx + dx, cy + dy],
                            cell: (i, j),
                            distance,
                        });
                    }
                }
            }
        }
        points
    }

    /// Appends the floor and one box geom per wall cell to an MJCF `<worldbody>`.
    pub(crate) fn write_world_geoms(&self, out: &mut String) {
        let (lo, hi) = self.inner_box();
        let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
        let half = self.scale * (self.nrows().max(self.ncols()) as f64);
        let _ = writeln!(
            out,
            r#"    <geom name="floor" type="plane" pos="{cx} {cy} 0" size="{half} {half} 0.1" contype="1" conaffinity="1" condim="3" rgba="0.8 0.9 0.8 1"/>"#
        );
        let (h, z) = (self.scale / 2.0, self.scale / 4.0);
        for (i, j) in self.cells_of(Cell::Wall) {
            let [x, y] = self.center((i, j));
            let _ = writeln!(
                out,
                r#"    <geom name="wall_{i}_{j}" type="box" pos="{x} {y} {z}" size="{h} {h} {z}" contype="1" conaffinity="1" condim="3" margin="0" rgba="0.7 0.5 0.3 1"/>"#
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn u_maze_geometry_matches_the_spec() {
        let m = Maze::parse(U_MAZE, 4.0).unwrap();
        assert_eq!((m.nrows(), m.ncols()), (5, 5));
        assert_eq!(m.center(m.start()), [0.0, 0.0]);
        let goal = m.cells_of(Cell::Goal).next().unwrap();
        assert_eq!(m.center(goal), [0.0, 8.0]);
        assert_eq!(m.inner_box(), ([-2.0, -2.0], [10.0, 10.0]));
        assert!(m.is_wall_at([4.0, 4.0]), "the U's middle bar");
        assert!(!m.is_wall_at([8.0, 4.0]));
        assert!(m.is_wall_at([0.0, -4.0]));
        assert!(
            m.is_wall_at([100.0, 0.0]),
            "outside the grid counts as wall"
        );
        assert_eq!(m.cell_at([1.9, 2.1]), Some((2, 1)));
    }

    #[test]
    fn paths_follow_the_corridors() {
        let m = Maze::parse(U_MAZE, 4.0).unwrap();
        let goal = m.cells_of(Cell::Goal).next().unwrap();
        assert!(m.path_exists(m.start(), goal, &[]));
        assert!(
            !m.path_exists(m.start(), goal, &[(2, 3)]),
            "the U's only corridor blocked"
        );
        let distances = m.distances_from(m.start(), &[]);
        assert_eq!(
            distances[goal.0][goal.1],
            Some(6),
            "along the U, not across its bar"
        );
        assert_eq!(distances[1][3], Some(2));
        assert_eq!(distances[2][2], None, "a wall");
        let closed = m.distances_from(m.start(), &[(1, 2)]);
        assert_eq!(closed[goal.0][goal.1], None);
        assert_eq!(closed[1][1], Some(0));
    }

    #[test]
    fn the_free_cell_grid_covers_every_free_cell_clear_of_the_walls() {
        let m = Maze::parse(U_MAZE, 4.0).unwrap();
        assert_eq!(m.goal_cell(), Some((3, 1)));
        let grid = m.free_cell_grid(2);
        // Seven free cells of the U, four points each.
        assert_eq!(grid.len(), 28);
        // The start cell first (bottom row), its points 0.8 * 4 / 4 = 0.8 off its centre.
        let start: Vec<[f64; 2]> = grid[..4].iter().map(|p| p.xy).collect();
        assert_eq!(start, [[-0.8, -0.8], [0.8, -0.8], [-0.8, 0.8], [0.8, 0.8]]);
        assert!(
            grid[..4]
                .iter()
                .all(|p| p.distance == 0 && p.cell == (1, 1))
        );
        // Along the U: 0, 1, 2 on the bottom row, 3 up the right arm, 4, 5, 6 back along the top.
        let goal = grid.iter().find(|p| p.cell == (3, 1)).unwrap();
        assert_eq!(goal.distance, 6);
        assert_eq!(grid.iter().map(|p| p.distance).max(), Some(6));
        assert!(grid.iter().all(|p| !m.is_wall_at(p.xy)));
        assert!(grid.iter().all(|p| m.cell_at(p.xy) == Some(p.cell)));
    }

    #[test]
    fn malformed_layouts_are_rejected() {
        assert!(Maze::parse("###\n#.#\n###", 1.0).is_err(), "no start");
        assert!(Maze::parse("###\n#S\n###", 1.0).is_err(), "ragged");
        assert!(Maze::parse("###\n#Sx\n###", 1.0).is_err(), "unknown char");
    }
}
