//! A uniform-grid point index (compressed row storage) for box queries.

use nalgebra::Point3;

/// Points bucketed into cubic cells; the points of one cell are contiguous.
#[derive(Debug, Clone)]
pub struct PointGrid {
    origin: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    starts: Vec<u32>,
    points: Vec<Point3<f64>>,
    ids: Vec<u32>,
}

impl PointGrid {
    /// Builds the grid; `cell` must be > 0 (callers validate).
    pub fn new(points: &[Point3<f64>], cell: f64) -> Self {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if points.is_empty() {
            lo = Point3::origin();
            hi = Point3::origin();
        }
        let mut dims = [1usize; 3];
        for k in 0..3 {
            dims[k] = (((hi[k] - lo[k]) / cell).floor() as usize + 1).clamp(1, 1 << 10);
        }
        let cell_eff = (0..3)
            .map(|k| (hi[k] - lo[k]) / dims[k] as f64)
            .fold(cell, f64::max)
            * (1.0 + 1e-12)
            + 1e-12;
        let n_cells = dims[0] * dims[1] * dims[2];
        let mut g = Self {
            origin: lo,
            cell: cell_eff,
            dims,
            starts: vec![0; n_cells + 1],
            points: Vec::with_capacity(points.len()),
            ids: Vec::with_capacity(points.len()),
        };
        let keys: Vec<usize> = points.iter().map(|p| g.key(p)).collect();
        for &k in &keys {
            g.starts[k + 1] += 1;
        }
        for i in 0..n_cells {
            g.starts[i + 1] += g.starts[i];
        }
        let mut fill = g.starts.clone();
        g.points = vec![Point3::origin(); points.len()];
        g.ids = vec![0; points.len()];
        for (i, &k) in keys.iter().enumerate() {
            let slot = fill[k] as usize;
            g.points[slot] = points[i];
            g.ids[slot] = i as u32;
            fill[k] += 1;
        }
        g
    }

    fn coord(&self, p: f64, k: usize) -> usize {
        (((p - self.origin[k]) / self.cell).floor().max(0.0) as usize).min(self.dims[k] - 1)
    }

    /// The inclusive cell index ranges along x, y and z of the cells that
    /// overlap the box `[lo, hi]`, or `None` if the grid is empty or the box
    /// misses it.
    fn cell_ranges(&self, lo: &Point3<f64>, hi: &Point3<f64>) -> Option<[(usize, usize); 3]> {
        if self.points.is_empty() {
            return None;
        }
        for k in 0..3 {
            if hi[k] < self.origin[k] || lo[k] > self.origin[k] + self.cell * self.dims[k] as f64 {
                return None;
            }
        }
        Some([0, 1, 2].map(|k| (self.coord(lo[k], k), self.coord(hi[k], k))))
    }

    /// Calls `f(cell_center, half_diag, points, ids)` for every non-empty cell `(i, j, k)`
    /// with `i` in `is`, in increasing `i`; false as soon as `f` returns false.
    fn visit_row_cells(
        &self,
        is: std::ops::RangeInclusive<usize>,
        j: usize,
        k: usize,
        half_diag: f64,
        f: &mut impl FnMut(&Point3<f64>, f64, &[Point3<f64>], &[u32]) -> bool,
    ) -> bool {
        let row = (k * self.dims[1] + j) * self.dims[0];
        for i in is {
            let a = self.starts[row + i] as usize;
            let b = self.starts[row + i + 1] as usize;
            if a == b {
                continue;
            }
            let c = self.cell_center(i, j, k);
            if !f(&c, half_diag, &self.points[a..b], &self.ids[a..b]) {
                return false;
            }
        }
        true
    }

    /// Centre of cell `(i, j, k)`.
    fn cell_center(&self, i: usize, j: usize, k: usize) -> Point3<f64> {
        Point3::new(
            self.origin.x + (i as f64 + 0.5) * self.cell,
            self.origin.y + (j as f64 + 0.5) * self.cell,
            self.origin.z + (k as f64 + 0.5) * self.cell,
        )
    }

    fn key(&self, p: &Point3<f64>) -> usize {
        let i = self.coord(p.x, 0);
        let j = self.coord(p.y, 1);
        let k = self.coord(p.z, 2);
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the grid is empty.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Calls `f(original_index, point)` for every point in cells overlapping
    /// the box `[lo, hi]` (a superset of the points inside it).
    pub fn for_each_in_box(
        &self,
        lo: &Point3<f64>,
        hi: &Point3<f64>,
        mut f: impl FnMut(u32, &Point3<f64>),
    ) {
        let Some([(i0, i1), (j0, j1), (k0, k1)]) = self.cell_ranges(lo, hi) else {
            return;
        };
        for k in k0..=k1 {
            for j in j0..=j1 {
                let row = (k * self.dims[1] + j) * self.dims[0];
                let a = self.starts[row + i0] as usize;
                let b = self.starts[row + i1 + 1] as usize;
                for s in a..b {
                    f(self.ids[s], &self.points[s]);
                }
            }
        }
    }

    /// Calls `f(cell_center, cell_half_diagonal, points, ids)` for every
    /// non-empty cell overlapping the box `[lo, hi]`, until `f` returns false.
    pub fn for_each_cell_in_box(
        &self,
        lo: &Point3<f64>,
        hi: &Point3<f64>,
        mut f: impl FnMut(&Point3<f64>, f64, &[Point3<f64>], &[u32]) -> bool,
    ) {
        let Some([(i0, i1), (j0, j1), (k0, k1)]) = self.cell_ranges(lo, hi) else {
            return;
        };
        let half_diag = 0.5 * self.cell * 3f64.sqrt();
        for k in k0..=k1 {
            for j in j0..=j1 {
                if !self.visit_row_cells(i0..=i1, j, k, half_diag, &mut f) {
                    return;
                }
            }
        }
    }

    /// Like [`Self::for_each_cell_in_box`], restricted to the cells whose
    /// centre `c` may satisfy `z0 - h <= axis · (c - p) <= z1 + h` (`h` the
    /// cell's half diagonal): per row of cells along `x` only the range of
    /// `i` where that can hold (widened by one cell on each side) is
    /// visited. The cells visited are a superset of those meeting the slab
    /// and come in the same order as in [`Self::for_each_cell_in_box`];
    /// `f` must still apply its own test.
    #[allow(clippy::too_many_arguments)]
    pub fn for_each_cell_in_box_slab(
        &self,
        lo: &Point3<f64>,
        hi: &Point3<f64>,
        axis: &nalgebra::Vector3<f64>,
        p: &Point3<f64>,
        z0: f64,
        z1: f64,
        mut f: impl FnMut(&Point3<f64>, f64, &[Point3<f64>], &[u32]) -> bool,
    ) {
        let Some([(i0, i1), (j0, j1), (k0, k1)]) = self.cell_ranges(lo, hi) else {
            return;
        };
        let half_diag = 0.5 * self.cell * 3f64.sqrt();
        let (zl, zh) = (z0 - half_diag, z1 + half_diag);
        // `axis · (c - p)` grows by `step` per cell along `x`.
        let step = axis.x * self.cell;
        for k in k0..=k1 {
            for j in j0..=j1 {
                // Value at i = i0.
                let c0 = self.cell_center(i0, j, k);
                let a = axis.dot(&(c0 - p));
                let (ia, ib) = if step.abs() > 1e-12 {
                    let (u, v) = ((zl - a) / step, (zh - a) / step);
                    let (u, v) = if u <= v { (u, v) } else { (v, u) };
                    if !(u.is_finite() && v.is_finite()) {
                        (i0, i1)
                    } else {
                        let span = (i1 - i0) as f64;
                        if v < -1.0 || u > span + 1.0 {
                            continue;
                        }
                        let ua = (u.floor() - 1.0).max(0.0) as usize;
                        let vb = (v.ceil() + 1.0).min(span) as usize;
                        (i0 + ua, i0 + vb)
                    }
                } else if a < zl - 1e-9 || a > zh + 1e-9 {
                    continue;
                } else {
                    (i0, i1)
                };
                if !self.visit_row_cells(ia..=ib, j, k, half_diag, &mut f) {
                    return;
                }
            }
        }
    }

    /// Whether any point lies within `r` of `p`.
    pub fn any_within(&self, p: &Point3<f64>, r: f64) -> bool {
        let d = nalgebra::Vector3::repeat(r);
        let mut found = false;
        let r2 = r * r;
        self.for_each_in_box(&(p - d), &(p + d), |_, q| {
            if !found && (q - p).norm_squared() <= r2 {
                found = true;
            }
        });
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_query_is_a_superset_and_complete() {
        let pts: Vec<_> = (0..1000)
            .map(|i| {
                let f = i as f64;
                Point3::new(
                    (f * 0.37).sin() * 2.0,
                    (f * 0.11).cos() * 2.0,
                    (f * 0.05).sin(),
                )
            })
            .collect();
        let g = PointGrid::new(&pts, 0.3);
        let lo = Point3::new(-0.5, -0.2, -0.3);
        let hi = Point3::new(0.7, 1.1, 0.4);
        let mut got = Vec::new();
        g.for_each_in_box(&lo, &hi, |i, p| {
            if (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]) {
                got.push(i)
            }
        });
        got.sort();
        let want: Vec<u32> = (0..1000u32)
            .filter(|&i| {
                let p = pts[i as usize];
                (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k])
            })
            .collect();
        assert_eq!(got, want);
        assert!(g.any_within(&pts[5], 1e-9));
    }

    #[test]
    fn slab_cell_query_keeps_every_slab_cell_in_order() {
        let pts: Vec<_> = (0..3000)
            .map(|i| {
                let f = i as f64;
                Point3::new(
                    (f * 0.37).sin() * 2.0,
                    (f * 0.11).cos() * 2.0,
                    (f * 0.05).sin() * 1.5,
                )
            })
            .collect();
        let g = PointGrid::new(&pts, 0.2);
        let lo = Point3::new(-1.5, -1.2, -1.0);
        let hi = Point3::new(1.7, 1.6, 1.2);
        let p = Point3::new(0.1, -0.2, 0.05);
        let mut visited_fewer = false;
        for axis in [
            nalgebra::Vector3::new(0.3, -0.5, 0.8).normalize(),
            nalgebra::Vector3::new(1.0, 0.0, 0.0),
            nalgebra::Vector3::new(0.0, 0.0, -1.0),
            nalgebra::Vector3::new(-0.7, 0.7, 0.1).normalize(),
        ] {
            let (z0, z1) = (-0.25, 0.3);
            // Reference: every cell of the box query whose centre passes the
            // slab test, in order.
            let mut want = Vec::new();
            g.for_each_cell_in_box(&lo, &hi, |c, hd, pts, _| {
                let cz = axis.dot(&(c - p));
                if cz >= z0 - hd && cz <= z1 + hd {
                    want.push((*c, pts.len()));
                }
                true
            });
            let (mut got, mut seen) = (Vec::new(), 0usize);
            g.for_each_cell_in_box_slab(&lo, &hi, &axis, &p, z0, z1, |c, hd, pts, _| {
                seen += 1;
                let cz = axis.dot(&(c - p));
                if cz >= z0 - hd && cz <= z1 + hd {
                    got.push((*c, pts.len()));
                }
                true
            });
            assert!(!want.is_empty());
            assert_eq!(got, want, "axis {axis}");
            let mut all = 0usize;
            g.for_each_cell_in_box(&lo, &hi, |_, _, _, _| {
                all += 1;
                true
            });
            visited_fewer |= seen < all;
        }
        // The restriction skips cells for the tilted axes.
        assert!(visited_fewer);
    }
}
