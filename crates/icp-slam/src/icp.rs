//! Iterative Closest Point: point-to-point and point-to-plane, adaptive correspondence
//! threshold, robust kernel, degeneracy detection, multiple initial guesses.
//!
//! One pipeline ([`register`]): for each iteration, transform the source by the current
//! estimate, find nearest target points (k-d tree), drop pairs farther than the adaptive
//! threshold `τ`, weight the rest with a robust kernel of scale `τ/3`, and take one
//! Gauss–Newton step on SE(3). The step is computed in coordinates centred on the source
//! centroid with rotations scaled by the cloud radius, so the 6×6 normal matrix is
//! dimensionless; directions whose eigenvalue (per correspondence) falls below
//! [`IcpConfig::degeneracy_threshold`] are not updated and are reported through
//! [`IcpStatus::Degenerate`] (a single plane leaves 3 such directions).

use nalgebra::{
    Isometry3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::cloud::{NnGrid, PointTree, local_plane};
use crate::error::{IcpError, Result, check_cloud, check_pose, check_positive};
use crate::se3::skew;

/// Residual model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpMethod {
    /// Minimise squared point distances.
    PointToPoint,
    /// Minimise squared distances to the target's tangent planes (needs target normals).
    PointToPlane,
}

/// Robust kernel applied to residuals, with scale `τ/3` (`τ` = current threshold).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobustKernel {
    /// Plain least squares.
    None,
    /// Huber.
    Huber,
    /// Cauchy.
    Cauchy,
    /// Geman–McClure.
    GemanMcClure,
}

impl RobustKernel {
    fn weight(self, r: f64, s: f64) -> f64 {
        let a = r.abs();
        match self {
            RobustKernel::None => 1.0,
            RobustKernel::Huber => {
                if a <= s {
                    1.0
                } else {
                    s / a
                }
            }
            RobustKernel::Cauchy => 1.0 / (1.0 + (a / s).powi(2)),
            RobustKernel::GemanMcClure => {
                let s2 = s * s;
                s2 * s2 / (s2 + a * a).powi(2)
            }
        }
    }
}

/// ICP parameters (one flat struct; `Default` is what the tests and the mapper use).
#[derive(Debug, Clone, PartialEq)]
pub struct IcpConfig {
    /// Residual model (default point-to-plane).
    pub method: IcpMethod,
    /// Robust kernel (default Huber).
    pub kernel: RobustKernel,
    /// Iteration cap (default 50).
    pub max_iterations: usize,
    /// Correspondence threshold at the first iteration, m (default 1.0).
    pub max_correspondence_distance: f64,
    /// Floor of the adaptive threshold, m; also the inlier distance of the reported
    /// RMSE / inlier ratio (default 0.1).
    pub min_correspondence_distance: f64,
    /// Converged when the step is below this translation, m (default 1e-4).
    pub translation_tolerance: f64,
    /// ... and below this rotation, rad (default 1e-4).
    pub rotation_tolerance: f64,
    /// Minimum source points and correspondences (default 10).
    pub min_points: usize,
    /// A direction whose normal-matrix eigenvalue per correspondence (dimensionless,
    /// in `[0, 1]`) is below this is unconstrained (default 0.01).
    pub degeneracy_threshold: f64,
    /// Point-to-plane pairs whose offset along the target's tangent plane exceeds this
    /// are dropped, m (default `f64::INFINITY`: none; not in the dissertation). Far
    /// along the plane, the target's local plane no longer describes a curved surface.
    pub max_tangential_offset: f64,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            method: IcpMethod::PointToPlane,
            kernel: RobustKernel::Huber,
            max_iterations: 50,
            max_correspondence_distance: 1.0,
            min_correspondence_distance: 0.1,
            translation_tolerance: 1e-4,
            rotation_tolerance: 1e-4,
            min_points: 10,
            degeneracy_threshold: 0.01,
            max_tangential_offset: f64::INFINITY,
        }
    }
}

impl IcpConfig {
    /// Check every field is in range.
    pub fn validate(&self) -> Result<()> {
        check_positive(
            "max_correspondence_distance",
            self.max_correspondence_distance,
        )?;
        check_positive(
            "min_correspondence_distance",
            self.min_correspondence_distance,
        )?;
        check_positive("translation_tolerance", self.translation_tolerance)?;
        check_positive("rotation_tolerance", self.rotation_tolerance)?;
        if self.max_tangential_offset.is_nan() || self.max_tangential_offset <= 0.0 {
            return Err(IcpError::InvalidConfig {
                field: "max_tangential_offset",
                value: self.max_tangential_offset,
                reason: "must be > 0 (infinity disables it)",
            });
        }
        if !(self.degeneracy_threshold.is_finite() && self.degeneracy_threshold >= 0.0) {
            return Err(IcpError::InvalidConfig {
                field: "degeneracy_threshold",
                value: self.degeneracy_threshold,
                reason: "must be finite and >= 0",
            });
        }
        if self.max_iterations == 0 || self.min_points < 3 {
            return Err(IcpError::InvalidConfig {
                field: "max_iterations/min_points",
                value: self.max_iterations.min(self.min_points) as f64,
                reason: "max_iterations >= 1 and min_points >= 3",
            });
        }
        Ok(())
    }
}

/// How an ICP run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum IcpStatus {
    /// The step fell below the tolerances; the geometry constrains all 6 DoF.
    Converged,
    /// The iteration cap was reached before the step became small.
    MaxIterations,
    /// Some directions are unconstrained by the geometry (e.g. sliding along a plane);
    /// the estimate was not moved along them, so it is only valid in the others.
    Degenerate {
        /// Number of unconstrained directions (1..=6).
        unconstrained: usize,
        /// Smallest normalised eigenvalue (per correspondence).
        min_eigenvalue: f64,
        /// Its eigenvector `[translation; rotation·radius]` in the target frame.
        weakest_direction: Vector6<f64>,
    },
    /// Fewer correspondences within the threshold than `min_points`.
    TooFewCorrespondences {
        /// Correspondences found.
        found: usize,
    },
}

/// Outcome of [`register`].
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// `t_target_source`: maps source points into the target frame.
    pub transform: Isometry3<f64>,
    /// RMS nearest-neighbour distance of the inliers (distance ≤ `min_correspondence_distance`), m.
    pub rmse: f64,
    /// RMS point-to-plane residual of the inliers that have a target normal, m (the
    /// quantity point-to-plane ICP minimises; insensitive to the target's point spacing).
    pub plane_rmse: f64,
    /// Inliers / source points.
    pub inlier_ratio: f64,
    /// Gauss–Newton iterations taken.
    pub iterations: usize,
    /// How it ended.
    pub status: IcpStatus,
    /// Information matrix of `transform` for right perturbations `T·exp(ξ)`,
    /// `ξ = [translation; rotation]` (point-to-plane Hessian / residual variance);
    /// what a pose-graph edge wants.
    pub information: Matrix6<f64>,
}

impl IcpResult {
    /// True for [`IcpStatus::Converged`].
    pub fn converged(&self) -> bool {
        self.status == IcpStatus::Converged
    }
}

/// A registration target: points, PCA normals and a k-d tree, built once.
#[derive(Debug)]
pub struct Target {
    points: Vec<Point3<f64>>,
    normals: Vec<Vector3<f64>>,
    /// Plane offsets `n·x = d` per point (point-to-plane residual `n·p − d`).
    offsets: Vec<f64>,
    tree: PointTree,
    /// Fixed-radius grid for the correspondence search once the threshold is small.
    grid: Option<NnGrid>,
}

/// Default grid cell of a target, in multiples of its median nearest-neighbour spacing
/// (not in the dissertation; 4 keeps ≈ 16 points per cell on a surface).
const GRID_CELL_SPACINGS: f64 = 4.0;

impl Target {
    /// Build from points, estimating normals from the `k` nearest neighbours (k ≥ 3);
    /// line-like neighbourhoods (one LiDAR ring) get no normal and are ignored by
    /// point-to-plane ICP (see [`crate::cloud::local_plane`]).
    pub fn new(points: Vec<Point3<f64>>, k: usize) -> Result<Self> {
        Self::build(points, k, None)
    }

    /// Like [`Target::new`] but with the correspondence grid cell given (m) instead of
    /// derived from the point spacing, so the grid is built once (the same target as
    /// `new` followed by [`Target::set_grid_cell`]). Errors on a non-positive cell.
    pub fn with_grid_cell(points: Vec<Point3<f64>>, k: usize, cell: f64) -> Result<Self> {
        check_positive("grid cell", cell)?;
        Self::build(points, k, Some(cell))
    }

    fn build(points: Vec<Point3<f64>>, k: usize, cell: Option<f64>) -> Result<Self> {
        check_cloud("target", &points)?;
        if points.len() < 3 {
            return Err(IcpError::TooFewPoints {
                what: "target",
                got: points.len(),
                need: 3,
            });
        }
        let tree = PointTree::new(&points)?;
        let grid = cell.map(|c| NnGrid::new(&points, c)).transpose()?;
        let k = k.max(3);
        let mut nn = Vec::with_capacity(k + 1);
        // the spacing only serves the default grid cell
        let mut spacing = Vec::with_capacity(if cell.is_none() { points.len() } else { 0 });
        let normals: Vec<Vector3<f64>> = points
            .iter()
            .map(|p| {
                // k-d tree, not `NnGrid::knn_into`: on swing_sequence's submaps the grid
                // k-NN (k = 30, 0.2 m cells, 2 shells, tree fallback) made the submap
                // build ≈ 13× slower (session 6, 15 scans)
                tree.knn_into(p, k, &mut nn);
                if cell.is_none()
                    && let Some(&(_, d2)) = nn.get(1)
                {
                    spacing.push(d2.sqrt());
                }
                local_plane(nn.iter().map(|(i, _)| &points[*i]))
                    .map_or(Vector3::zeros(), |(n, _)| n)
            })
            .collect();
        // the plane passes through the point itself: a neighbourhood mean would be pulled
        // off the surface where the neighbourhood straddles an edge or a corner
        let offsets = points
            .iter()
            .zip(&normals)
            .map(|(p, n)| n.dot(&p.coords))
            .collect();
        let has_grid = grid.is_some();
        let mut target = Self {
            points,
            normals,
            offsets,
            tree,
            grid,
        };
        if !has_grid {
            target.set_default_grid(spacing)?;
        }
        Ok(target)
    }

    /// Grid cell = [`GRID_CELL_SPACINGS`] × median spacing (no grid if the spacing is 0).
    fn set_default_grid(&mut self, mut spacing: Vec<f64>) -> Result<()> {
        if spacing.is_empty() {
            return Ok(());
        }
        let mid = spacing.len() / 2;
        let (_, median, _) = spacing.select_nth_unstable_by(mid, f64::total_cmp);
        let cell = GRID_CELL_SPACINGS * *median;
        if cell > 0.0 {
            self.set_grid_cell(cell)?;
        }
        Ok(())
    }

    /// Rebuild the fixed-radius correspondence grid with cells of edge `cell` (m): ICP
    /// iterations whose threshold is at most `cell / 2` use it instead of the k-d tree
    /// (same correspondences, fewer operations). [`Target::new`] picks 4 × the median
    /// point spacing; a mapper whose threshold floor is `τ_min` wants `cell ≥ 2 τ_min`.
    pub fn set_grid_cell(&mut self, cell: f64) -> Result<()> {
        self.grid = Some(NnGrid::new(&self.points, cell)?);
        Ok(())
    }

    /// Nearest target point within `radius` of `p`: `(index, squared distance)`.
    pub fn nearest_within(&self, p: &Point3<f64>, radius: f64) -> Option<(usize, f64)> {
        match &self.grid {
            // exact for any radius (shell search), cheaper than a k-d tree descent
            Some(g) => g.nearest_any(p, radius),
            None => {
                let (j, d2) = self.tree.nearest(p);
                (d2 <= radius * radius).then_some((j, d2))
            }
        }
    }

    /// Build from points with given normals (zero normals are allowed and ignored).
    pub fn with_normals(points: Vec<Point3<f64>>, normals: Vec<Vector3<f64>>) -> Result<Self> {
        let mut target = Self::from_parts(points, normals)?;
        let mut spacing = Vec::with_capacity(target.points.len());
        let mut nn = Vec::with_capacity(2);
        for p in &target.points {
            target.tree.knn_into(p, 2, &mut nn);
            if let Some(&(_, d2)) = nn.get(1) {
                spacing.push(d2.sqrt());
            }
        }
        target.set_default_grid(spacing)?;
        Ok(target)
    }

    /// Like [`Target::with_normals`] but with the correspondence grid cell given (m), so
    /// no neighbour search at all is made: a k-d tree and one grid are built over the
    /// points. This is how the mapper re-assembles a submap whose keyframes moved.
    /// Errors on a non-positive cell, a length mismatch or non-finite input.
    pub fn with_normals_and_grid_cell(
        points: Vec<Point3<f64>>,
        normals: Vec<Vector3<f64>>,
        cell: f64,
    ) -> Result<Self> {
        check_positive("grid cell", cell)?;
        let mut target = Self::from_parts(points, normals)?;
        target.set_grid_cell(cell)?;
        Ok(target)
    }

    /// Validated points + normals, offsets and k-d tree; no grid yet.
    fn from_parts(points: Vec<Point3<f64>>, normals: Vec<Vector3<f64>>) -> Result<Self> {
        check_cloud("target", &points)?;
        if points.len() != normals.len() {
            return Err(IcpError::LengthMismatch {
                what: "target points/normals",
                a: points.len(),
                b: normals.len(),
            });
        }
        if let Some(index) = normals
            .iter()
            .position(|n| !n.iter().all(|c| c.is_finite()))
        {
            return Err(IcpError::NonFinitePoint {
                what: "target normals",
                index,
            });
        }
        let tree = PointTree::new(&points)?;
        let offsets = points
            .iter()
            .zip(&normals)
            .map(|(p, n)| n.dot(&p.coords))
            .collect();
        Ok(Self {
            points,
            normals,
            offsets,
            tree,
            grid: None,
        })
    }

    /// Target points.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    /// Target normals (unit or zero).
    pub fn normals(&self) -> &[Vector3<f64>] {
        &self.normals
    }

    /// Its k-d tree.
    pub fn tree(&self) -> &PointTree {
        &self.tree
    }
}

/// One linearisation: normal equations in centred / scaled coordinates.
struct Linearization {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    /// Point-to-plane normal matrix (dimensionless), for degeneracy.
    h_plane: Matrix6<f64>,
    count: usize,
    sum_d2: f64,
}

fn linearize(
    src: &[Point3<f64>],
    target: &Target,
    t: &Isometry3<f64>,
    centroid: &Point3<f64>,
    radius: f64,
    tau: f64,
    cfg: &IcpConfig,
) -> Linearization {
    let s = tau / 3.0;
    let mut lin = Linearization {
        h: Matrix6::zeros(),
        g: Vector6::zeros(),
        h_plane: Matrix6::zeros(),
        count: 0,
        sum_d2: 0.0,
    };
    for ps in src {
        let p = t * ps;
        let Some((j, d2)) = target.nearest_within(&p, tau) else {
            continue;
        };
        let q = target.points[j];
        let n = target.normals[j];
        if cfg.method == IcpMethod::PointToPlane && cfg.max_tangential_offset.is_finite() {
            let d = p - q;
            if (d - n * n.dot(&d)).norm_squared() > cfg.max_tangential_offset.powi(2) {
                continue;
            }
        }
        let pc = (p - centroid) / radius;
        lin.count += 1;
        lin.sum_d2 += d2;
        let has_normal = n.norm_squared() > 0.5;
        // the outer product serves both the degeneracy matrix and the point-to-plane
        // normal matrix (most Huber weights are exactly 1)
        let jp = if has_normal {
            let mut row = Vector6::zeros();
            row.fixed_rows_mut::<3>(0).copy_from(&n);
            row.fixed_rows_mut::<3>(3).copy_from(&pc.cross(&n));
            let outer = row * row.transpose();
            lin.h_plane += outer;
            Some((row, outer))
        } else {
            None
        };
        match cfg.method {
            IcpMethod::PointToPlane => {
                if let Some((row, outer)) = jp {
                    let r = n.dot(&p.coords) - target.offsets[j];
                    let w = cfg.kernel.weight(r, s);
                    if w == 1.0 {
                        lin.h += outer;
                    } else {
                        lin.h += outer * w;
                    }
                    lin.g += w * r * row;
                }
            }
            IcpMethod::PointToPoint => {
                let r = p - q;
                let w = cfg.kernel.weight(r.norm(), s);
                // J = [I, -[pc]x]
                let mut jm = nalgebra::Matrix3x6::zeros();
                jm.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&nalgebra::Matrix3::identity());
                jm.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(&pc)));
                lin.h += w * jm.transpose() * jm;
                lin.g += w * jm.transpose() * r;
            }
        }
    }
    lin
}

/// Degeneracy analysis of the dimensionless normal matrix: (unconstrained count,
/// min eigenvalue, its vector, projector onto the constrained subspace).
fn analyse(
    h_plane: &Matrix6<f64>,
    count: usize,
    thr: f64,
) -> (usize, f64, Vector6<f64>, Matrix6<f64>) {
    let eig = h_plane.symmetric_eigen();
    let n = count.max(1) as f64;
    let mut proj = Matrix6::zeros();
    let mut bad = 0;
    let (mut lmin, mut vmin) = (f64::INFINITY, Vector6::zeros());
    for i in 0..6 {
        let l = eig.eigenvalues[i] / n;
        let v = eig.eigenvectors.column(i).into_owned();
        if l < lmin {
            lmin = l;
            vmin = v;
        }
        if l < thr {
            bad += 1;
        } else {
            proj += v * v.transpose();
        }
    }
    (bad, lmin, vmin, proj)
}

/// Register `source` to `target` starting from `init` (`t_target_source`).
///
/// Errors on empty / non-finite input, too few source points or a non-finite `init`;
/// non-convergence and degeneracy come back as [`IcpResult::status`].
pub fn register(
    source: &[Point3<f64>],
    target: &Target,
    init: &Isometry3<f64>,
    cfg: &IcpConfig,
) -> Result<IcpResult> {
    cfg.validate()?;
    check_cloud("source", source)?;
    check_pose("initial guess", init)?;
    if source.len() < cfg.min_points {
        return Err(IcpError::TooFewPoints {
            what: "source",
            got: source.len(),
            need: cfg.min_points,
        });
    }
    let mean = source.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / source.len() as f64;
    let radius = (source
        .iter()
        .map(|p| (p.coords - mean).norm_squared())
        .sum::<f64>()
        / source.len() as f64)
        .sqrt()
        .max(1e-3);
    // a caller's non-unit quaternion would scale every transformed point (se3::renormalize)
    let mut t = crate::se3::renormalize(init);
    let mut tau = cfg.max_correspondence_distance;
    let mut status = IcpStatus::MaxIterations;
    let mut iterations = 0;
    for _ in 0..cfg.max_iterations {
        iterations += 1;
        let centroid = t * Point3::from(mean);
        let lin = linearize(source, target, &t, &centroid, radius, tau, cfg);
        if lin.count < cfg.min_points {
            status = IcpStatus::TooFewCorrespondences { found: lin.count };
            break;
        }
        let (bad, _, _, proj) = analyse(&lin.h_plane, lin.count, cfg.degeneracy_threshold);
        // Solve on the constrained subspace only (projected normal equations, damped).
        let hp = proj * lin.h * proj
            + (Matrix6::identity() - proj)
            + Matrix6::identity() * 1e-9 * lin.h.trace();
        let delta = match hp.cholesky() {
            Some(c) => proj * c.solve(&(-proj * lin.g)),
            None => Vector6::zeros(),
        };
        let v = Vector3::new(delta[0], delta[1], delta[2]);
        let w = Vector3::new(delta[3], delta[4], delta[5]) / radius;
        let inc = Translation3::from(centroid.coords + v)
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_scaled_axis(w),
            )
            * Translation3::from(-centroid.coords);
        t = crate::se3::renormalize(&(inc * t));
        // adaptive threshold: shrink to 3 × RMS of the current correspondences
        let rms = (lin.sum_d2 / lin.count as f64).sqrt();
        tau = (3.0 * rms).clamp(cfg.min_correspondence_distance, tau);
        if v.norm() < cfg.translation_tolerance && w.norm() < cfg.rotation_tolerance {
            status = if bad > 0 {
                IcpStatus::MaxIterations
            } else {
                IcpStatus::Converged
            };
            break;
        }
    }
    Ok(finish(
        source, target, t, tau, status, iterations, radius, &mean, cfg,
    ))
}

#[allow(clippy::too_many_arguments)]
fn finish(
    source: &[Point3<f64>],
    target: &Target,
    t: Isometry3<f64>,
    tau: f64,
    mut status: IcpStatus,
    iterations: usize,
    radius: f64,
    mean: &Vector3<f64>,
    cfg: &IcpConfig,
) -> IcpResult {
    let inlier = cfg.min_correspondence_distance;
    let rot: Rotation3<f64> = t.rotation.to_rotation_matrix();
    let (mut n_in, mut sum_d2) = (0usize, 0.0);
    let (mut info, mut sum_r2, mut n_pl) = (Matrix6::zeros(), 0.0, 0usize);
    // one correspondence pass serves both the statistics (inliers within
    // `min_correspondence_distance`) and the degeneracy check (pairs within `tau`)
    let centroid = t * Point3::from(*mean);
    let (mut h_plane, mut n_tau) = (Matrix6::zeros(), 0usize);
    let radius_max = inlier.max(tau);
    for ps in source {
        let p = t * ps;
        let Some((j, d2)) = target.nearest_within(&p, radius_max) else {
            continue;
        };
        let n = target.normals[j];
        let has_normal = n.norm_squared() > 0.5;
        if d2 <= tau * tau {
            n_tau += 1;
            if has_normal {
                let pc = (p - centroid) / radius;
                let mut row = Vector6::zeros();
                row.fixed_rows_mut::<3>(0).copy_from(&n);
                row.fixed_rows_mut::<3>(3).copy_from(&pc.cross(&n));
                h_plane += row * row.transpose();
            }
        }
        if d2 <= inlier * inlier {
            n_in += 1;
            sum_d2 += d2;
            if has_normal {
                let m = rot.inverse() * n;
                let mut row = Vector6::zeros();
                row.fixed_rows_mut::<3>(0).copy_from(&m);
                row.fixed_rows_mut::<3>(3).copy_from(&ps.coords.cross(&m));
                info += row * row.transpose();
                sum_r2 += (n.dot(&p.coords) - target.offsets[j]).powi(2);
                n_pl += 1;
            }
        }
    }
    let var = if n_pl > 0 {
        (sum_r2 / n_pl as f64).max(1e-8)
    } else {
        1.0
    };
    if !matches!(status, IcpStatus::TooFewCorrespondences { .. }) {
        let (bad, lmin, vmin, _) = analyse(&h_plane, n_tau, cfg.degeneracy_threshold);
        if n_tau < cfg.min_points {
            status = IcpStatus::TooFewCorrespondences { found: n_tau };
        } else if bad > 0 {
            status = IcpStatus::Degenerate {
                unconstrained: bad,
                min_eigenvalue: lmin,
                weakest_direction: vmin,
            };
        }
    }
    IcpResult {
        transform: t,
        rmse: if n_in > 0 {
            (sum_d2 / n_in as f64).sqrt()
        } else {
            f64::INFINITY
        },
        plane_rmse: if n_pl > 0 {
            (sum_r2 / n_pl as f64).sqrt()
        } else {
            f64::INFINITY
        },
        inlier_ratio: n_in as f64 / source.len() as f64,
        iterations,
        status,
        information: info / var,
    }
}

/// Run [`register`] from every initial guess and keep the best: highest inlier ratio,
/// ties (within 1 %) broken by lower RMSE (§7.2.2: unknown orientation).
pub fn register_best(
    source: &[Point3<f64>],
    target: &Target,
    inits: &[Isometry3<f64>],
    cfg: &IcpConfig,
) -> Result<IcpResult> {
    let mut best: Option<IcpResult> = None;
    if inits.is_empty() {
        return Err(IcpError::TooFewPoints {
            what: "initial guesses",
            got: 0,
            need: 1,
        });
    }
    for init in inits {
        let r = register(source, target, init, cfg)?;
        let better = match &best {
            None => true,
            Some(b) => {
                r.inlier_ratio > b.inlier_ratio + 0.01
                    || (r.inlier_ratio > b.inlier_ratio - 0.01 && r.rmse < b.rmse)
            }
        };
        if better {
            best = Some(r);
        }
    }
    best.ok_or(IcpError::TooFewPoints {
        what: "initial guesses",
        got: 0,
        need: 1,
    })
}
