//! Grid maps used by the wall planner: the elevation map of terrain and as-built ground,
//! triangle rasterisation into it, and small ray/triangle helpers.

use nalgebra::{Point3, Vector3};

use crate::error::{PlannerError, Result};

/// A regular grid of heights z(x, y) over the horizontal plane (world frame).
///
/// Node `(ix, iy)` sits at `(x0 + ix·cell, y0 + iy·cell)`; heights are stored row-major
/// (`ix + nx·iy`). Lookups outside the grid clamp to the border. `NaN` marks a node
/// without data (only inside a map under construction; validated maps have none).
#[derive(Debug, Clone, PartialEq)]
pub struct ElevationMap {
    /// x of node column 0 (m).
    pub x0: f64,
    /// y of node row 0 (m).
    pub y0: f64,
    /// Node spacing (m, > 0).
    pub cell: f64,
    /// Number of node columns (≥ 2).
    pub nx: usize,
    /// Number of node rows (≥ 2).
    pub ny: usize,
    /// Heights (m), `nx·ny` finite values.
    pub heights: Vec<f64>,
}

impl ElevationMap {
    /// Builds and validates a map.
    ///
    /// # Errors
    /// [`PlannerError::InvalidInput`] for a non-positive cell, fewer than 2×2 nodes, a
    /// wrong number of heights or a non-finite value (the message names the node).
    pub fn new(
        x0: f64,
        y0: f64,
        cell: f64,
        nx: usize,
        ny: usize,
        heights: Vec<f64>,
    ) -> Result<Self> {
        let bad = |reason: String| {
            Err(PlannerError::InvalidInput {
                what: "elevation map".into(),
                reason,
            })
        };
        if !(x0.is_finite() && y0.is_finite()) {
            return bad(format!("origin ({x0}, {y0}) is not finite"));
        }
        if !(cell.is_finite() && cell > 0.0) {
            return bad(format!("cell size {cell} must be > 0"));
        }
        if nx < 2 || ny < 2 {
            return bad(format!("{nx} x {ny} nodes; need at least 2 x 2"));
        }
        if heights.len() != nx * ny {
            return bad(format!("{} heights for {nx} x {ny} nodes", heights.len()));
        }
        if let Some(i) = heights.iter().position(|h| !h.is_finite()) {
            return bad(format!(
                "height at node ({}, {}) is {}",
                i % nx,
                i / nx,
                heights[i]
            ));
        }
        Ok(Self {
            x0,
            y0,
            cell,
            nx,
            ny,
            heights,
        })
    }

    /// A flat map at height `z` covering `[x_min, x_max] × [y_min, y_max]`.
    ///
    /// # Errors
    /// As [`ElevationMap::new`] (e.g. an empty rectangle).
    pub fn flat(x_min: f64, y_min: f64, x_max: f64, y_max: f64, cell: f64, z: f64) -> Result<Self> {
        if !(cell.is_finite() && cell > 0.0 && x_max > x_min && y_max > y_min) {
            return Err(PlannerError::InvalidInput {
                what: "flat elevation map".into(),
                reason: format!(
                    "rectangle [{x_min}, {x_max}] x [{y_min}, {y_max}] with cell {cell} is empty"
                ),
            });
        }
        let nx = ((x_max - x_min) / cell).ceil() as usize + 1;
        let ny = ((y_max - y_min) / cell).ceil() as usize + 1;
        Self::new(x_min, y_min, cell, nx, ny, vec![z; nx * ny])
    }

    /// A map from measured points (e.g. a LiDAR map of the site): the highest point per
    /// node cell; cells without points are filled from the nearest measured cells
    /// (repeated 4-neighbour averaging).
    ///
    /// # Errors
    /// No finite point inside the rectangle, or a bad rectangle / cell.
    pub fn from_points(
        points: &[Point3<f64>],
        x_min: f64,
        y_min: f64,
        x_max: f64,
        y_max: f64,
        cell: f64,
    ) -> Result<Self> {
        let f = Self::flat(x_min, y_min, x_max, y_max, cell, 0.0)?;
        let mut m = Self {
            heights: vec![f64::NAN; f.nx * f.ny],
            ..f
        };
        let mut any = false;
        for p in points {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                continue;
            }
            let ix = ((p.x - m.x0) / cell).round();
            let iy = ((p.y - m.y0) / cell).round();
            if ix < 0.0 || iy < 0.0 || ix >= m.nx as f64 || iy >= m.ny as f64 {
                continue;
            }
            let i = ix as usize + m.nx * iy as usize;
            if m.heights[i].is_nan() || p.z > m.heights[i] {
                m.heights[i] = p.z;
                any = true;
            }
        }
        if !any {
            return Err(PlannerError::InvalidInput {
                what: "elevation map from points".into(),
                reason: "no finite point inside the map rectangle".into(),
            });
        }
        m.fill_holes();
        Self::new(m.x0, m.y0, m.cell, m.nx, m.ny, m.heights)
    }

    /// Replaces `NaN` nodes by the mean of their finite 4-neighbours, repeatedly.
    fn fill_holes(&mut self) {
        loop {
            let mut next = self.heights.clone();
            let mut left = 0;
            for iy in 0..self.ny {
                for ix in 0..self.nx {
                    let i = ix + self.nx * iy;
                    if !self.heights[i].is_nan() {
                        continue;
                    }
                    let mut s = 0.0;
                    let mut n = 0;
                    let nb = [
                        (ix.wrapping_sub(1), iy),
                        (ix + 1, iy),
                        (ix, iy.wrapping_sub(1)),
                        (ix, iy + 1),
                    ];
                    for (jx, jy) in nb {
                        if jx < self.nx && jy < self.ny {
                            let h = self.heights[jx + self.nx * jy];
                            if h.is_finite() {
                                s += h;
                                n += 1;
                            }
                        }
                    }
                    if n > 0 {
                        next[i] = s / n as f64;
                    } else {
                        left += 1;
                    }
                }
            }
            self.heights = next;
            if left == 0 || left == self.heights.len() {
                return;
            }
        }
    }

    /// Upper x bound of the grid.
    pub fn x_max(&self) -> f64 {
        self.x0 + self.cell * (self.nx - 1) as f64
    }

    /// Upper y bound of the grid.
    pub fn y_max(&self) -> f64 {
        self.y0 + self.cell * (self.ny - 1) as f64
    }

    /// Height of node `(ix, iy)` (clamped to the grid).
    pub fn node(&self, ix: usize, iy: usize) -> f64 {
        let ix = ix.min(self.nx - 1);
        let iy = iy.min(self.ny - 1);
        self.heights[ix + self.nx * iy]
    }

    /// Least height of the points `p + v` (`v` in `offsets`) above the map: how far a body
    /// with these vertex offsets at `p` can drop before it touches (negative: it is in the
    /// ground already; `+inf` for no offsets).
    pub(crate) fn min_clearance(&self, p: &Point3<f64>, offsets: &[Vector3<f64>]) -> f64 {
        offsets
            .iter()
            .map(|v| {
                let q = p + v;
                q.z - self.height_at(q.x, q.y)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Bilinear height at `(x, y)`, clamped to the grid.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let fx = ((x - self.x0) / self.cell).clamp(0.0, (self.nx - 1) as f64);
        let fy = ((y - self.y0) / self.cell).clamp(0.0, (self.ny - 1) as f64);
        // fx, fy >= 0 after the clamp: truncation is floor (and avoids a libm call)
        let ix = (fx as usize).min(self.nx - 2);
        let iy = (fy as usize).min(self.ny - 2);
        let tx = fx - ix as f64;
        let ty = fy - iy as f64;
        let h00 = self.node(ix, iy);
        let h10 = self.node(ix + 1, iy);
        let h01 = self.node(ix, iy + 1);
        let h11 = self.node(ix + 1, iy + 1);
        (h00 * (1.0 - tx) + h10 * tx) * (1.0 - ty) + (h01 * (1.0 - tx) + h11 * tx) * ty
    }

    /// Upward unit normal at `(x, y)` from central differences.
    pub fn normal_at(&self, x: f64, y: f64) -> Vector3<f64> {
        let h = self.cell;
        let dx = (self.height_at(x + h, y) - self.height_at(x - h, y)) / (2.0 * h);
        let dy = (self.height_at(x, y + h) - self.height_at(x, y - h)) / (2.0 * h);
        Vector3::new(-dx, -dy, 1.0).normalize()
    }

    /// Node nearest to `(x, y)`, or `None` outside the grid.
    pub(crate) fn nearest_node(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fx = ((x - self.x0) / self.cell).round();
        let fy = ((y - self.y0) / self.cell).round();
        if fx < 0.0 || fy < 0.0 || fx >= self.nx as f64 || fy >= self.ny as f64 {
            None
        } else {
            Some((fx as usize, fy as usize))
        }
    }
}

/// Rasterises every triangle of `triangles` (indices into `corners`) into the grid of
/// [`raster_triangle`] and keeps the largest height per node in `out` (`nx * ny`, row-major
/// in x). Triangles with a non-finite corner height are skipped.
#[allow(clippy::too_many_arguments)]
pub(crate) fn raster_max(
    corners: &[Point3<f64>],
    triangles: &[[u32; 3]],
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    out: &mut [f64],
) {
    for tri in triangles {
        let c = [
            corners[tri[0] as usize],
            corners[tri[1] as usize],
            corners[tri[2] as usize],
        ];
        if c.iter().any(|p| !p.z.is_finite()) {
            continue;
        }
        raster_triangle(c, x0, y0, cell, nx, ny, |ix, iy, z| {
            let i = ix + nx * iy;
            if z > out[i] {
                out[i] = z;
            }
        });
    }
}

/// Rasterises a triangle into a grid with node spacing `cell` and origin `(x0, y0)`:
/// calls `f(ix, iy, z)` for every node inside the triangle's xy projection with the
/// triangle's height there. Vertical triangles are skipped.
pub(crate) fn raster_triangle(
    tri: [Point3<f64>; 3],
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    mut f: impl FnMut(usize, usize, f64),
) {
    let [a, b, c] = tri;
    let det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
    if det.abs() < 1e-14 {
        return;
    }
    let min_x = a.x.min(b.x).min(c.x);
    let max_x = a.x.max(b.x).max(c.x);
    let min_y = a.y.min(b.y).min(c.y);
    let max_y = a.y.max(b.y).max(c.y);
    let ix0 = ((min_x - x0) / cell).ceil().max(0.0) as usize;
    let iy0 = ((min_y - y0) / cell).ceil().max(0.0) as usize;
    let ix1f = ((max_x - x0) / cell).floor();
    let iy1f = ((max_y - y0) / cell).floor();
    if ix1f < 0.0 || iy1f < 0.0 {
        return;
    }
    let ix1 = (ix1f as usize).min(nx.saturating_sub(1));
    let iy1 = (iy1f as usize).min(ny.saturating_sub(1));
    for iy in iy0..=iy1 {
        let y = y0 + iy as f64 * cell;
        for ix in ix0..=ix1 {
            let x = x0 + ix as f64 * cell;
            let l1 = ((b.y - c.y) * (x - c.x) + (c.x - b.x) * (y - c.y)) / det;
            let l2 = ((c.y - a.y) * (x - c.x) + (a.x - c.x) * (y - c.y)) / det;
            let l3 = 1.0 - l1 - l2;
            let eps = -1e-9;
            if l1 >= eps && l2 >= eps && l3 >= eps {
                f(ix, iy, l1 * a.z + l2 * b.z + l3 * c.z);
            }
        }
    }
}

/// Ray/triangle intersection (Möller–Trumbore, both sides): distance along `dir`.
pub(crate) fn ray_triangle(
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    tri: [Point3<f64>; 3],
) -> Option<f64> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = dir.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - tri[0];
    let u = s.dot(&p) * inv;
    if !(-1e-9..=1.0 + 1e-9).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = dir.dot(&q) * inv;
    if v < -1e-9 || u + v > 1.0 + 1e-9 {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t >= 0.0).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_and_flat() {
        let m = ElevationMap::flat(0.0, 0.0, 1.0, 1.0, 0.1, 0.3).unwrap();
        assert_eq!(m.nx, 11);
        assert!((m.height_at(0.55, 0.2) - 0.3).abs() < 1e-12);
        // plane z = x + 2y on a 5 x 5 grid
        let h: Vec<f64> = (0..25)
            .map(|i| (i % 5) as f64 + 2.0 * (i / 5) as f64)
            .collect();
        let m = ElevationMap::new(0.0, 0.0, 1.0, 5, 5, h).unwrap();
        assert!((m.height_at(0.25, 0.5) - 1.25).abs() < 1e-12);
        assert!((m.normal_at(2.5, 1.5) - Vector3::new(-1.0, -2.0, 1.0).normalize()).norm() < 1e-9);
    }

    #[test]
    fn bad_maps_are_errors() {
        assert!(ElevationMap::new(0.0, 0.0, 0.0, 2, 2, vec![0.0; 4]).is_err());
        assert!(ElevationMap::new(0.0, 0.0, 1.0, 1, 2, vec![0.0; 2]).is_err());
        assert!(ElevationMap::new(0.0, 0.0, 1.0, 2, 2, vec![0.0; 3]).is_err());
        let e = ElevationMap::new(0.0, 0.0, 1.0, 2, 2, vec![0.0, f64::NAN, 0.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("(1, 0)"), "{e}");
        assert!(ElevationMap::from_points(&[], 0.0, 0.0, 1.0, 1.0, 0.1).is_err());
    }

    #[test]
    fn from_points_fills_holes() {
        let pts = [Point3::new(0.0, 0.0, 1.0), Point3::new(1.0, 1.0, 3.0)];
        let m = ElevationMap::from_points(&pts, 0.0, 0.0, 1.0, 1.0, 0.5).unwrap();
        assert!(m.heights.iter().all(|h| (1.0..=3.0).contains(h)));
        assert_eq!(m.node(0, 0), 1.0);
        assert_eq!(m.node(2, 2), 3.0);
    }

    #[test]
    fn raster_covers_triangle_area() {
        let tri = [
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(1.0, 0.0, 1.0),
            Point3::new(0.0, 1.0, 1.0),
        ];
        let mut n = 0;
        raster_triangle(tri, -0.5, -0.5, 0.01, 300, 300, |_, _, z| {
            assert!((z - 1.0).abs() < 1e-12);
            n += 1;
        });
        let area = n as f64 * 1e-4;
        assert!((area - 0.5).abs() < 0.02, "{area}");
        let t = ray_triangle(&Point3::new(0.2, 0.2, 5.0), &-Vector3::z(), tri).unwrap();
        assert!((t - 4.0).abs() < 1e-12);
        assert!(ray_triangle(&Point3::new(0.8, 0.8, 5.0), &-Vector3::z(), tri).is_none());
    }
}
