//! Point-cloud basics: voxel grid, random and density-capped down-sampling, crops,
//! k-d tree and PCA normals.

use std::collections::{HashMap, HashSet};
use std::num::NonZero;

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

/// Leaf bucket size of the k-d tree.
const BUCKET: usize = 32;
use nalgebra::{Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;

use crate::error::{IcpError, Result, check_cloud, check_positive};

fn voxel_key(p: &Point3<f64>, inv: f64) -> (i64, i64, i64) {
    (
        (p.x * inv).floor() as i64,
        (p.y * inv).floor() as i64,
        (p.z * inv).floor() as i64,
    )
}

/// Voxel-grid filter: one point (the centroid) per occupied voxel of edge `voxel` (m);
/// voxels with fewer than `n_min` points are dropped. Non-finite points are skipped.
/// Output order follows the first point that fell into each voxel (deterministic).
///
/// The dissertation's map filter uses `voxel = 0.03`, `n_min = 1` (§4.3.2).
pub fn voxel_downsample(
    points: &[Point3<f64>],
    voxel: f64,
    n_min: usize,
) -> Result<Vec<Point3<f64>>> {
    check_positive("voxel", voxel)?;
    let inv = 1.0 / voxel;
    let mut index: HashMap<(i64, i64, i64), usize, FastHash> =
        HashMap::with_capacity_and_hasher(points.len() / 2, FastHash);
    let mut acc: Vec<(Vector3<f64>, usize)> = Vec::new();
    for p in points
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()))
    {
        let k = voxel_key(p, inv);
        let slot = *index.entry(k).or_insert_with(|| {
            acc.push((Vector3::zeros(), 0));
            acc.len() - 1
        });
        acc[slot].0 += p.coords;
        acc[slot].1 += 1;
    }
    Ok(acc
        .into_iter()
        .filter(|(_, n)| *n >= n_min.max(1))
        .map(|(s, n)| Point3::from(s / n as f64))
        .collect())
}

/// Voxel-grid subsampling that keeps a real measurement: the first finite point that
/// falls into each voxel of edge `voxel` (m), in input order. Unlike the centroid of
/// [`voxel_downsample`], the kept point lies on the sensed surface even where it is
/// curved or at an edge, which removes a viewpoint-dependent bias from ICP.
pub fn voxel_subsample(points: &[Point3<f64>], voxel: f64) -> Result<Vec<Point3<f64>>> {
    Ok(voxel_subsample_indices(points, voxel)?
        .into_iter()
        .map(|i| points[i])
        .collect())
}

/// The indices of the points [`voxel_subsample`] keeps, in the same (input) order.
pub fn voxel_subsample_indices(points: &[Point3<f64>], voxel: f64) -> Result<Vec<usize>> {
    check_positive("voxel", voxel)?;
    let inv = 1.0 / voxel;
    let mut seen: HashSet<(i64, i64, i64), FastHash> =
        HashSet::with_capacity_and_hasher(points.len() / 2, FastHash);
    // consecutive scan points mostly share a voxel: the last key is already in `seen`
    let mut last = None;
    Ok(points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.coords.iter().all(|c| c.is_finite()))
        .filter(|(_, p)| {
            let key = voxel_key(p, inv);
            if last == Some(key) {
                return false;
            }
            last = Some(key);
            seen.insert(key)
        })
        .map(|(i, _)| i)
        .collect())
}

/// A small multiplicative hasher for integer voxel keys (std's SipHash is several times
/// slower and DoS resistance is not needed here).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct FastHash;

impl std::hash::BuildHasher for FastHash {
    type Hasher = FastHasher;
    fn build_hasher(&self) -> FastHasher {
        FastHasher(0)
    }
}

/// Hasher state of [`FastHash`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct FastHasher(u64);

impl std::hash::Hasher for FastHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.write_u64(u64::from(*b));
        }
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

/// Keep every finite point independently with probability `keep` (§2.3.1 uses 0.1), seeded.
pub fn random_downsample(points: &[Point3<f64>], keep: f64, seed: u64) -> Result<Vec<Point3<f64>>> {
    if !(keep.is_finite() && keep > 0.0 && keep <= 1.0) {
        return Err(IcpError::InvalidConfig {
            field: "keep",
            value: keep,
            reason: "must be in (0, 1]",
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    Ok(points
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()))
        .filter(|_| rng.random::<f64>() < keep)
        .copied()
        .collect())
}

/// Cap the point density at `max_per_m3` points per cubic metre: points are binned into
/// 1 m³ cells and at most `floor(max_per_m3)` (at least 1) random points (seeded) are kept
/// per cell. §2.3.1: 30 points/m³ for the scan, 5 points/m³ for the map.
pub fn density_cap(points: &[Point3<f64>], max_per_m3: f64, seed: u64) -> Result<Vec<Point3<f64>>> {
    check_positive("max_per_m3", max_per_m3)?;
    let cap = (max_per_m3.floor() as usize).max(1);
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].coords.iter().all(|c| c.is_finite()))
        .collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let mut count: HashMap<(i64, i64, i64), usize> = HashMap::new();
    let mut keep = vec![false; points.len()];
    for i in order {
        let c = count.entry(voxel_key(&points[i], 1.0)).or_insert(0);
        if *c < cap {
            *c += 1;
            keep[i] = true;
        }
    }
    Ok(points
        .iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect())
}

/// Keep the points whose horizontal (x, y) distance to `center` is at most `radius`
/// (a vertical cylinder of unbounded height, §4.3.2 `r_map`).
pub fn crop_cylinder(
    points: &[Point3<f64>],
    center: &Point3<f64>,
    radius: f64,
) -> Vec<Point3<f64>> {
    let r2 = radius * radius;
    points
        .iter()
        .filter(|p| (p.x - center.x).powi(2) + (p.y - center.y).powi(2) <= r2)
        .copied()
        .collect()
}

/// Remove the points within `radius` of `center` (the grasped-object sphere, §4.3.5).
pub fn remove_sphere(
    points: &[Point3<f64>],
    center: &Point3<f64>,
    radius: f64,
) -> Vec<Point3<f64>> {
    let r2 = radius * radius;
    points
        .iter()
        .filter(|p| (*p - center).norm_squared() > r2)
        .copied()
        .collect()
}

/// A static k-d tree over a point cloud (kiddo `ImmutableKdTree`), indices into the cloud.
pub struct PointTree {
    tree: ImmutableKdTree<f64, u32, 3, BUCKET>,
    len: usize,
}

impl std::fmt::Debug for PointTree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointTree").field("len", &self.len).finish()
    }
}

impl PointTree {
    /// Build the tree. Errors on an empty cloud or non-finite points.
    pub fn new(points: &[Point3<f64>]) -> Result<Self> {
        check_cloud("k-d tree points", points)?;
        let raw: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        Ok(Self {
            tree: ImmutableKdTree::new_from_slice(&raw),
            len: points.len(),
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false (construction rejects empty clouds).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Nearest point: `(index, squared distance)`.
    pub fn nearest(&self, q: &Point3<f64>) -> (usize, f64) {
        let n = self.tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]);
        (n.item as usize, n.distance)
    }

    /// Like [`PointTree::knn`] but reusing `out` (cleared first).
    pub fn knn_into(&self, q: &Point3<f64>, k: usize, out: &mut Vec<(usize, f64)>) {
        out.clear();
        let k = NonZero::new(k.clamp(1, self.len)).unwrap_or(NonZero::<usize>::MIN);
        out.extend(
            self.tree
                .nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], k)
                .into_iter()
                .map(|n| (n.item as usize, n.distance)),
        );
    }

    /// The `k` nearest points, closest first: `(index, squared distance)`.
    pub fn knn(&self, q: &Point3<f64>, k: usize) -> Vec<(usize, f64)> {
        let k = NonZero::new(k.clamp(1, self.len)).unwrap_or(NonZero::<usize>::MIN);
        self.tree
            .nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], k)
            .into_iter()
            .map(|n| (n.item as usize, n.distance))
            .collect()
    }
}

/// Where a query point sits in an [`NnGrid`]: its cell, the distances to that cell's
/// lower / upper faces per axis, the cell edge and how many shells of cells around it
/// can hold points at all.
struct ShellFrame {
    own: [i64; 3],
    lo: [f64; 3],
    hi: [f64; 3],
    h: f64,
    extent: i64,
}

impl ShellFrame {
    /// Gap from the query to the slab of cells `d` steps away along axis `a`.
    #[inline]
    fn gap(&self, a: usize, d: i64) -> f64 {
        match d.cmp(&0) {
            std::cmp::Ordering::Less => self.lo[a] + (-d - 1) as f64 * self.h,
            std::cmp::Ordering::Equal => 0.0,
            std::cmp::Ordering::Greater => self.hi[a] + (d - 1) as f64 * self.h,
        }
    }

    /// Visits the cells of shells `1..=shells` (Chebyshev distance from the query's
    /// cell) whose box is not farther than `bound(state)`, in a fixed order; stops when
    /// a whole shell is beyond the bound and then returns `true`.
    #[inline]
    fn walk<S>(
        &self,
        shells: i64,
        state: &mut S,
        bound: impl Fn(&S) -> f64,
        mut visit: impl FnMut((i64, i64, i64), &mut S),
    ) -> bool {
        let own = self.own;
        for s in 1..=shells {
            let near = (s - 1) as f64 * self.h;
            if near * near > bound(state) {
                return true;
            }
            for dx in -s..=s {
                let gx = self.gap(0, dx).powi(2);
                if gx > bound(state) {
                    continue;
                }
                for dy in -s..=s {
                    let gxy = gx + self.gap(1, dy).powi(2);
                    if gxy > bound(state) {
                        continue;
                    }
                    let on_shell = dx.abs() == s || dy.abs() == s;
                    let mut dz = -s;
                    while dz <= s {
                        if gxy + self.gap(2, dz).powi(2) <= bound(state) {
                            visit((own[0] + dx, own[1] + dy, own[2] + dz), state);
                        }
                        // inside the shell's x/y square only its two z caps are new
                        dz += if on_shell || dz == s { 1 } else { 2 * s };
                    }
                }
            }
        }
        false
    }
}

/// Exact fixed-radius nearest-neighbour search on a hashed voxel grid.
///
/// Points are bucketed into cubic cells of edge `cell`; a query with radius `r ≤ cell / 2`
/// looks only at the cells overlapping the box `q ± r` (at most 2 × 2 × 2), which
/// contain the whole ball. So [`NnGrid::nearest_within`] is exact (the same
/// answer as a k-d tree, up to ties) for any radius up to [`NnGrid::reach`], at a few
/// hash probes and a few dozen distance evaluations per query — several times cheaper
/// than a k-d tree descent once ICP's correspondence threshold has shrunk.
#[derive(Debug, Clone)]
pub struct NnGrid {
    inv: f64,
    reach: f64,
    /// Cell key → range into `order` / `coords`.
    cells: HashMap<(i64, i64, i64), (u32, u32), FastHash>,
    /// Original point index, in cell order.
    order: Vec<u32>,
    /// Point coordinates, in cell order (contiguous per cell).
    coords: Vec<[f64; 3]>,
    /// Smallest and largest occupied cell key per axis.
    key_lo: [i64; 3],
    key_hi: [i64; 3],
}

impl NnGrid {
    /// Bucket `points` into cells of edge `cell` (m). Errors on a non-positive cell, an
    /// empty cloud, non-finite points or more than `u32::MAX` points.
    pub fn new(points: &[Point3<f64>], cell: f64) -> Result<Self> {
        check_positive("grid cell", cell)?;
        check_cloud("grid points", points)?;
        if points.len() > u32::MAX as usize {
            return Err(IcpError::InvalidConfig {
                field: "grid points",
                value: points.len() as f64,
                reason: "at most u32::MAX points",
            });
        }
        let inv = 1.0 / cell;
        let mut keyed: Vec<((i64, i64, i64), u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (voxel_key(p, inv), i as u32))
            .collect();
        keyed.sort_unstable();
        let mut cells = HashMap::with_capacity_and_hasher(keyed.len() / 2, FastHash);
        let mut start = 0usize;
        for i in 1..=keyed.len() {
            if i == keyed.len() || keyed[i].0 != keyed[start].0 {
                cells.insert(keyed[start].0, (start as u32, i as u32));
                start = i;
            }
        }
        let (mut key_lo, mut key_hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for ((x, y, z), _) in &keyed {
            for (a, v) in [*x, *y, *z].into_iter().enumerate() {
                key_lo[a] = key_lo[a].min(v);
                key_hi[a] = key_hi[a].max(v);
            }
        }
        let order: Vec<u32> = keyed.iter().map(|(_, i)| *i).collect();
        let coords = order
            .iter()
            .map(|&i| {
                let p = points[i as usize];
                [p.x, p.y, p.z]
            })
            .collect();
        Ok(Self {
            inv,
            reach: 0.5 * cell,
            cells,
            order,
            coords,
            key_lo,
            key_hi,
        })
    }

    /// Scan one cell for a point closer than `best_d2` (updated in place).
    #[inline]
    fn scan_cell(
        &self,
        key: (i64, i64, i64),
        q: &Point3<f64>,
        best_d2: &mut f64,
        best: &mut Option<usize>,
    ) {
        if let Some(&(a, b)) = self.cells.get(&key) {
            for k in a as usize..b as usize {
                let c = self.coords[k];
                let d2 = (c[0] - q.x).powi(2) + (c[1] - q.y).powi(2) + (c[2] - q.z).powi(2);
                if d2 <= *best_d2 {
                    *best_d2 = d2;
                    *best = Some(k);
                }
            }
        }
    }

    /// The query cell's geometry for the shell searches of [`NnGrid::knn_into`] and
    /// [`NnGrid::nearest_any`].
    fn shell_frame(&self, q: &Point3<f64>) -> ShellFrame {
        let h = 1.0 / self.inv;
        let own = [
            (q.x * self.inv).floor() as i64,
            (q.y * self.inv).floor() as i64,
            (q.z * self.inv).floor() as i64,
        ];
        let qc = [q.x, q.y, q.z];
        ShellFrame {
            own,
            lo: std::array::from_fn(|a| qc[a] - own[a] as f64 * h),
            hi: std::array::from_fn(|a| (own[a] + 1) as f64 * h - qc[a]),
            h,
            extent: (0..3)
                .map(|a| (own[a] - self.key_lo[a]).max(self.key_hi[a] - own[a]))
                .max()
                .unwrap_or(0)
                .max(0),
        }
    }

    /// The `k` nearest points of `q`, closest first, as `(index, squared distance)` in
    /// `out` (cleared first), searching at most `max_shells` shells of cells around the
    /// query's cell (same shell search as [`NnGrid::nearest_any`], pruned by the k-th
    /// distance so far). Returns `true` when the answer is exact (the same set as
    /// [`PointTree::knn_into`] up to ties): `k` points found and none can lie beyond the
    /// searched shells. On `false` (a sparse neighbourhood) `out` holds what was found
    /// and the caller should ask a k-d tree.
    pub fn knn_into(
        &self,
        q: &Point3<f64>,
        k: usize,
        max_shells: usize,
        out: &mut Vec<(usize, f64)>,
    ) -> bool {
        out.clear();
        let k = k.min(self.order.len());
        if k == 0 {
            return true;
        }
        let frame = self.shell_frame(q);
        let own = frame.own;
        // candidates in cell order, kept sorted by distance, at most k
        let scan = |key: (i64, i64, i64), out: &mut Vec<(usize, f64)>| {
            if let Some(&(a, b)) = self.cells.get(&key) {
                for c in a as usize..b as usize {
                    let p = self.coords[c];
                    let d2 = (p[0] - q.x).powi(2) + (p[1] - q.y).powi(2) + (p[2] - q.z).powi(2);
                    if out.len() == k {
                        if d2 >= out[k - 1].1 {
                            continue;
                        }
                        out.pop();
                    }
                    let at = out.partition_point(|e| e.1 <= d2);
                    out.insert(at, (c, d2));
                }
            }
        };
        let worst = |out: &Vec<(usize, f64)>| {
            if out.len() == k {
                out[k - 1].1
            } else {
                f64::INFINITY
            }
        };
        scan((own[0], own[1], own[2]), out);
        let shells = frame
            .extent
            .min(i64::try_from(max_shells).unwrap_or(i64::MAX));
        // every point beyond the last searched shell is at least this far
        let stopped = frame.walk(shells, out, worst, scan);
        let beyond = if stopped || shells == frame.extent {
            f64::INFINITY
        } else {
            shells as f64 * frame.h
        };
        for e in out.iter_mut() {
            e.0 = self.order[e.0] as usize;
        }
        out.len() == k && out[k - 1].1 <= beyond * beyond
    }

    /// Nearest point within any `radius` of `q` (`(index, squared distance)`), or
    /// `None`: exact (the same answer as a k-d tree, up to ties) also beyond
    /// [`NnGrid::reach`]. Cells are visited in shells of growing Chebyshev distance from
    /// the query's cell; a cell is skipped when its box is farther than the best point so
    /// far, and the search stops once the next shell's nearest possible point, `(s − 1)`
    /// cells away, is farther than the best. For radii within the reach it equals
    /// [`NnGrid::nearest_within`].
    pub fn nearest_any(&self, q: &Point3<f64>, radius: f64) -> Option<(usize, f64)> {
        if radius <= self.reach {
            return self.nearest_within(q, radius);
        }
        if radius.is_nan() {
            return None;
        }
        let frame = self.shell_frame(q);
        let own = frame.own;
        let shells = if radius.is_finite() {
            ((radius * self.inv).ceil() as i64).min(frame.extent)
        } else {
            frame.extent
        };
        let mut state = (radius * radius, None);
        self.scan_cell((own[0], own[1], own[2]), q, &mut state.0, &mut state.1);
        frame.walk(
            shells,
            &mut state,
            |st| st.0,
            |key, st| self.scan_cell(key, q, &mut st.0, &mut st.1),
        );
        let (best_d2, best) = state;
        best.map(|k| (self.order[k] as usize, best_d2))
    }

    /// Largest radius for which [`NnGrid::nearest_within`] is exact: half the cell edge.
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// Nearest point within `radius` of `q` (`(index, squared distance)`), or `None`.
    /// A `radius` above [`NnGrid::reach`] is treated as `reach`.
    pub fn nearest_within(&self, q: &Point3<f64>, radius: f64) -> Option<(usize, f64)> {
        let r = radius.min(self.reach);
        let mut best_d2 = r * r;
        let mut best = None;
        let h = 1.0 / self.inv;
        // own cell, the gaps from q to its lower / upper faces, and the cells overlapping
        // [q − r, q + r] per axis (own ± 1 at most, as 2r ≤ cell)
        let axis = |c: f64| {
            let own = (c * self.inv).floor() as i64;
            let lo_gap = c - own as f64 * h;
            let hi_gap = (own + 1) as f64 * h - c;
            let from = if lo_gap < r { own - 1 } else { own };
            let to = if hi_gap <= r { own + 1 } else { own };
            (own, lo_gap, hi_gap, from, to)
        };
        let ax = [axis(q.x), axis(q.y), axis(q.z)];
        let gap2 = |i: usize, c: i64| {
            let (own, lo, hi, _, _) = ax[i];
            match c.cmp(&own) {
                std::cmp::Ordering::Less => lo * lo,
                std::cmp::Ordering::Equal => 0.0,
                std::cmp::Ordering::Greater => hi * hi,
            }
        };
        let scan = |key: (i64, i64, i64), best_d2: &mut f64, best: &mut Option<usize>| {
            if let Some(&(a, b)) = self.cells.get(&key) {
                for k in a as usize..b as usize {
                    let c = self.coords[k];
                    let d2 = (c[0] - q.x).powi(2) + (c[1] - q.y).powi(2) + (c[2] - q.z).powi(2);
                    if d2 <= *best_d2 {
                        *best_d2 = d2;
                        *best = Some(k);
                    }
                }
            }
        };
        // own cell first: its nearest point usually prunes all the others
        scan((ax[0].0, ax[1].0, ax[2].0), &mut best_d2, &mut best);
        for x in ax[0].3..=ax[0].4 {
            for y in ax[1].3..=ax[1].4 {
                for z in ax[2].3..=ax[2].4 {
                    if (x, y, z) == (ax[0].0, ax[1].0, ax[2].0)
                        || gap2(0, x) + gap2(1, y) + gap2(2, z) > best_d2
                    {
                        continue;
                    }
                    scan((x, y, z), &mut best_d2, &mut best);
                }
            }
        }
        best.map(|k| (self.order[k] as usize, best_d2))
    }
}

/// Mean and (unnormalised) scatter matrix Σ (p − mean)(p − mean)ᵀ of a neighbourhood;
/// `None` for fewer than 3 points.
fn mean_covariance(
    neigh: impl Iterator<Item = Point3<f64>> + Clone,
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    let (mut sum, mut n) = (Vector3::zeros(), 0usize);
    for p in neigh.clone() {
        sum += p.coords;
        n += 1;
    }
    if n < 3 {
        return None;
    }
    let mean = sum / n as f64;
    let mut cov = Matrix3::zeros();
    for p in neigh {
        let d = p.coords - mean;
        cov += d * d.transpose();
    }
    Some((mean, cov))
}

/// Unit normal of a neighbourhood by PCA (eigenvector of the smallest covariance
/// eigenvalue) and its "surface variation" `λ0 / (λ0+λ1+λ2)`. `None` if fewer than 3 points.
pub fn pca_normal(neigh: impl Iterator<Item = Point3<f64>> + Clone) -> Option<(Vector3<f64>, f64)> {
    let (_, cov) = mean_covariance(neigh)?;
    let eig = cov.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let total: f64 = eig.eigenvalues.iter().map(|e| e.max(0.0)).sum();
    let normal = eig.eigenvectors.column(imin).into_owned();
    let var = if total > 0.0 {
        eig.eigenvalues[imin].max(0.0) / total
    } else {
        0.0
    };
    normal
        .iter()
        .all(|c| c.is_finite())
        .then_some((normal.normalize(), var))
}

/// Local planes from the `k` nearest neighbours of every point: `(unit normal, offset)`
/// with the plane `n·x = offset` through the neighbourhood mean (so the plane is less
/// noisy than the point itself). Degenerate or line-like neighbourhoods (see
/// [`local_plane`]) give a zero normal and the offset `0`.
pub fn estimate_planes(
    points: &[Point3<f64>],
    tree: &PointTree,
    k: usize,
) -> Vec<(Vector3<f64>, f64)> {
    let mut nn = Vec::with_capacity(k);
    points
        .iter()
        .map(|p| {
            tree.knn_into(p, k, &mut nn);
            local_plane(nn.iter().map(|(i, _)| &points[*i])).unwrap_or((Vector3::zeros(), 0.0))
        })
        .collect()
}

/// Minimum ratio of the middle to the largest covariance eigenvalue for a neighbourhood
/// to define a plane. Below it the points lie along a line (one LiDAR ring, an edge) and
/// the normal is undetermined about that line, so no plane is returned.
pub const MIN_PLANE_SPREAD: f64 = 0.05;

/// Plane `(unit normal, offset)` through the mean of a neighbourhood, `None` for fewer
/// than 3 points or a line-like neighbourhood (see [`MIN_PLANE_SPREAD`]).
pub fn local_plane<'a>(
    neigh: impl Iterator<Item = &'a Point3<f64>> + Clone,
) -> Option<(Vector3<f64>, f64)> {
    let (mean, cov) = mean_covariance(neigh.cloned())?;
    let eig = cov.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|a, b| eig.eigenvalues[*a].total_cmp(&eig.eigenvalues[*b]));
    let (l1, l2) = (eig.eigenvalues[idx[1]], eig.eigenvalues[idx[2]]);
    if !(l2 > 0.0 && l1 >= MIN_PLANE_SPREAD * l2) {
        return None;
    }
    let normal = eig.eigenvectors.column(idx[0]).into_owned();
    let normal = normal.try_normalize(1e-12)?;
    Some((normal, normal.dot(&mean)))
}

/// PCA normals from the `k` nearest neighbours of every point, oriented towards
/// `viewpoint` when given. Points whose neighbourhood is degenerate get a zero normal.
pub fn estimate_normals(
    points: &[Point3<f64>],
    tree: &PointTree,
    k: usize,
    viewpoint: Option<Point3<f64>>,
) -> Vec<Vector3<f64>> {
    points
        .iter()
        .map(|p| {
            let nn = tree.knn(p, k);
            let it = nn.iter().map(|(i, _)| points[*i]);
            match pca_normal(it) {
                Some((mut nrm, _)) => {
                    if let Some(v) = viewpoint
                        && nrm.dot(&(v - p)) < 0.0
                    {
                        nrm = -nrm;
                    }
                    nrm
                }
                None => Vector3::zeros(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, step: f64) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                v.push(Point3::new(i as f64 * step, j as f64 * step, 0.0));
            }
        }
        v
    }

    #[test]
    fn voxel_centroids_and_nmin() {
        let pts = vec![
            Point3::new(0.01, 0.01, 0.01),
            Point3::new(0.02, 0.02, 0.02),
            Point3::new(0.5, 0.5, 0.5),
            Point3::new(f64::NAN, 0.0, 0.0),
        ];
        let v = voxel_downsample(&pts, 0.03, 1).unwrap();
        assert_eq!(v.len(), 2);
        assert!((v[0] - Point3::new(0.015, 0.015, 0.015)).norm() < 1e-12);
        assert_eq!(voxel_downsample(&pts, 0.03, 2).unwrap().len(), 1);
        assert!(voxel_downsample(&pts, 0.0, 1).is_err());
    }

    #[test]
    fn random_and_density() {
        let pts = grid(100, 0.01); // 1 m x 1 m plane, 10 000 points, in 1 cell
        let r = random_downsample(&pts, 0.1, 7).unwrap();
        assert!((800..1200).contains(&r.len()), "{}", r.len());
        assert_eq!(r, random_downsample(&pts, 0.1, 7).unwrap());
        let d = density_cap(&pts, 30.0, 1).unwrap();
        assert_eq!(d.len(), 30);
        let big = grid(100, 0.05); // 5 m x 5 m -> 25 cells
        assert_eq!(density_cap(&big, 5.0, 1).unwrap().len(), 125);
        assert!(random_downsample(&pts, 1.5, 0).is_err());
    }

    #[test]
    fn crops() {
        let pts = grid(30, 1.0);
        let c = crop_cylinder(&pts, &Point3::new(0.0, 0.0, 5.0), 10.0);
        assert!(c.iter().all(|p| p.x * p.x + p.y * p.y <= 100.0));
        assert_eq!(
            c.len(),
            pts.iter().filter(|p| p.coords.norm() <= 10.0).count()
        );
        let s = remove_sphere(&pts, &Point3::new(5.0, 5.0, 0.0), 1.0);
        assert_eq!(s.len(), pts.len() - 5);
    }

    #[test]
    fn tree_and_normals() {
        let pts = grid(20, 0.1);
        let t = PointTree::new(&pts).unwrap();
        let (i, d) = t.nearest(&Point3::new(0.31, 0.52, 0.01));
        assert!((pts[i] - Point3::new(0.3, 0.5, 0.0)).norm() < 1e-12);
        assert!((d - 0.0006).abs() < 1e-9, "{d}");
        assert_eq!(t.knn(&pts[0], 4).len(), 4);
        let n = estimate_normals(&pts, &t, 8, Some(Point3::new(0.0, 0.0, 10.0)));
        assert!(n.iter().all(|n| (n.z - 1.0).abs() < 1e-9));
        assert!(PointTree::new(&[]).is_err());
    }
}
