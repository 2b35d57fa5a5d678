//! The BEV grid around `base_link`: range, resolution and the cell layout every map uses.
//!
//! Row-major, row 0 at `y_min`, column 0 at `x_min`, cell centres at `min + (i + 0.5) · res`.
//! This is exactly the `nav_msgs/OccupancyGrid` layout with `info.origin = (x_min, y_min)`, and
//! PNGs of the grid are written in the same layout, unflipped.

use thiserror::Error;

/// A grid specification that cannot describe a usable BEV grid.
#[derive(Debug, Error, PartialEq)]
pub enum GridError {
    /// A range is empty, reversed or not finite.
    #[error("grid range {axis} = [{min}, {max}) is empty or not finite")]
    BadRange {
        /// `x` or `y`.
        axis: &'static str,
        /// Lower bound in metres.
        min: f64,
        /// Upper bound in metres.
        max: f64,
    },
    /// The resolution is not a positive finite number.
    #[error("grid resolution {0} m is not a positive finite number")]
    BadResolution(f64),
    /// The grid would have more cells than anything downstream can hold.
    #[error("grid of {cols}×{rows} cells is too large (at most 4096 per side)")]
    TooLarge {
        /// Number of columns.
        cols: usize,
        /// Number of rows.
        rows: usize,
    },
}

/// The BEV grid: x forward across columns, y left across rows, in metres in `base_link`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BevGrid {
    /// Smallest x covered (metres), the left edge of column 0.
    pub x_min: f64,
    /// Smallest y covered (metres), the top edge of row 0.
    pub y_min: f64,
    /// Cell edge length in metres.
    pub resolution: f64,
    /// Number of columns (along x).
    pub cols: usize,
    /// Number of rows (along y).
    pub rows: usize,
}

/// Distance in metres from the ego origin to the farthest corner of the `x` × `y` ranges.
pub fn far_corner_m(x: [f64; 2], y: [f64; 2]) -> f64 {
    let far = |r: [f64; 2]| r[0].abs().max(r[1].abs());
    far(x).hypot(far(y))
}

impl Default for BevGrid {
    /// The paper's and HDMapNet's grid: x ∈ [−30, 30), y ∈ [−15, 15), 0.15 m → 400 × 200.
    fn default() -> Self {
        Self {
            x_min: -30.0,
            y_min: -15.0,
            resolution: 0.15,
            cols: 400,
            rows: 200,
        }
    }
}

impl BevGrid {
    /// A grid covering `x_range` × `y_range` (metres, half-open) with square cells of `resolution`.
    ///
    /// The cell count is the range divided by the resolution, rounded to the nearest integer, so
    /// that 60 m / 0.15 m gives 400 cells despite floating point.
    pub fn new(x_range: [f64; 2], y_range: [f64; 2], resolution: f64) -> Result<Self, GridError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GridError::BadResolution(resolution));
        }
        let count = |axis, [min, max]: [f64; 2]| {
            if !(min.is_finite() && max.is_finite() && max > min) {
                return Err(GridError::BadRange { axis, min, max });
            }
            let n = ((max - min) / resolution).round();
            if n < 1.0 {
                return Err(GridError::BadRange { axis, min, max });
            }
            Ok(n as usize)
        };
        let cols = count("x", x_range)?;
        let rows = count("y", y_range)?;
        if cols > 4096 || rows > 4096 {
            return Err(GridError::TooLarge { cols, rows });
        }
        Ok(Self {
            x_min: x_range[0],
            y_min: y_range[0],
            resolution,
            cols,
            rows,
        })
    }

    /// Number of cells, `rows · cols`.
    pub fn len(&self) -> usize {
        self.rows * self.cols
    }

    /// Whether the grid has no cells (never true for a grid made by [`BevGrid::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Largest x covered (exclusive).
    pub fn x_max(&self) -> f64 {
        self.x_min + self.cols as f64 * self.resolution
    }

    /// Largest y covered (exclusive).
    pub fn y_max(&self) -> f64 {
        self.y_min + self.rows as f64 * self.resolution
    }

    /// Distance in metres from the ego origin to the grid's farthest corner.
    pub fn far_corner_m(&self) -> f64 {
        far_corner_m([self.x_min, self.x_max()], [self.y_min, self.y_max()])
    }

    /// Centre of cell (`row`, `col`) as (x, y) in metres.
    pub fn cell_center(&self, row: usize, col: usize) -> (f64, f64) {
        (
            self.x_min + (col as f64 + 0.5) * self.resolution,
            self.y_min + (row as f64 + 0.5) * self.resolution,
        )
    }

    /// The cell (`row`, `col`) containing the point (x, y), or `None` outside the grid.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.x_min) / self.resolution).floor();
        let r = ((y - self.y_min) / self.resolution).floor();
        if c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows {
            Some((r as usize, c as usize))
        } else {
            None
        }
    }

    /// The same area at `factor` times coarser cells (`factor` divides both dimensions, rounding up).
    ///
    /// Used for feature IPM at 1/4 or 1/8 of the grid resolution; the area covered is kept and
    /// the cell centres follow the same `min + (i + 0.5) · res` convention.
    pub fn downsampled(&self, factor: usize) -> Self {
        let f = factor.max(1);
        Self {
            x_min: self.x_min,
            y_min: self.y_min,
            resolution: self.resolution * f as f64,
            cols: self.cols.div_ceil(f),
            rows: self.rows.div_ceil(f),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_grid_is_the_papers() {
        let g = BevGrid::new([-30.0, 30.0], [-15.0, 15.0], 0.15).unwrap();
        assert_eq!(g, BevGrid::default());
        assert_eq!((g.cols, g.rows, g.len()), (400, 200, 80_000));
        let (x, y) = g.cell_center(0, 0);
        assert!((x + 29.925).abs() < 1e-12 && (y + 14.925).abs() < 1e-12);
        let (x, y) = g.cell_center(199, 399);
        assert!((x - 29.925).abs() < 1e-9 && (y - 14.925).abs() < 1e-9);
        assert!((g.x_max() - 30.0).abs() < 1e-9 && (g.y_max() - 15.0).abs() < 1e-9);
    }

    #[test]
    fn cell_of_inverts_cell_center_and_rejects_outside() {
        let g = BevGrid::default();
        for &(r, c) in &[(0, 0), (17, 3), (199, 399), (100, 200)] {
            let (x, y) = g.cell_center(r, c);
            assert_eq!(g.cell_of(x, y), Some((r, c)));
        }
        assert_eq!(g.cell_of(30.0, 0.0), None);
        assert_eq!(g.cell_of(0.0, -15.0001), None);
        assert_eq!(g.cell_of(-30.0, -15.0), Some((0, 0)));
    }

    #[test]
    fn the_far_corner_is_the_farthest_of_the_four_from_the_ego() {
        assert!((BevGrid::default().far_corner_m() - 30f64.hypot(15.0)).abs() < 1e-9);
        // A grid ahead of the car: the far corner is ahead, on the wider side.
        let g = BevGrid::new([0.0, 40.0], [-10.0, 5.0], 0.5).unwrap();
        assert!((g.far_corner_m() - 40f64.hypot(10.0)).abs() < 1e-9);
        let corners = [(0.0, -10.0), (0.0, 5.0), (40.0, -10.0), (40.0, 5.0)];
        let farthest = corners
            .iter()
            .map(|(x, y)| f64::hypot(*x, *y))
            .fold(0.0, f64::max);
        assert!((g.far_corner_m() - farthest).abs() < 1e-9);
    }

    #[test]
    fn bad_specs_are_rejected_with_reason() {
        assert_eq!(
            BevGrid::new([-30.0, 30.0], [-15.0, 15.0], 0.0),
            Err(GridError::BadResolution(0.0))
        );
        assert!(matches!(
            BevGrid::new([30.0, -30.0], [-15.0, 15.0], 0.15),
            Err(GridError::BadRange { axis: "x", .. })
        ));
        assert!(matches!(
            BevGrid::new([-30.0, 30.0], [f64::NAN, 15.0], 0.15),
            Err(GridError::BadRange { axis: "y", .. })
        ));
        assert!(matches!(
            BevGrid::new([-3000.0, 3000.0], [-15.0, 15.0], 0.15),
            Err(GridError::TooLarge { .. })
        ));
    }

    #[test]
    fn downsampled_keeps_area() {
        let g = BevGrid::default().downsampled(8);
        assert_eq!((g.cols, g.rows), (50, 25));
        assert!((g.resolution - 1.2).abs() < 1e-12);
        assert_eq!((g.x_min, g.y_min), (-30.0, -15.0));
    }
}
