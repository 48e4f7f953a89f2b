//! Point filters: voxel grid, crops, statistical outlier removal, finiteness.
//!
//! Every filter returns the indices of kept points (so attributes and labels can
//! follow); [`PointCloud::select`](crate::PointCloud::select) turns them into a cloud.

use crate::error::{PcError, Result, check_cloud};
use crate::hash::IntMap;
use crate::kdtree::KdTree;
use nalgebra::{Isometry3, Point3, Vector3};

/// Integer voxel key of a point for a grid of cell size `res`.
type VoxelAcc = IntMap<(i64, i64, i64), (Vector3<f64>, usize, usize)>;

/// Integer voxel key helper.
pub(crate) fn voxel_key(p: &Point3<f64>, res: f64) -> (i64, i64, i64) {
    (
        (p.x / res).floor() as i64,
        (p.y / res).floor() as i64,
        (p.z / res).floor() as i64,
    )
}

/// Voxel-grid downsampling: one output point (the centroid of its members) per
/// occupied voxel of edge `resolution` holding at least `min_points` points.
/// Returns the centroids and, for each, the index of the member closest to it.
pub fn voxel_grid(
    points: &[Point3<f64>],
    resolution: f64,
    min_points: usize,
) -> Result<(Vec<Point3<f64>>, Vec<usize>)> {
    check_cloud(points, "voxel_grid input")?;
    if !(resolution > 0.0 && resolution.is_finite()) {
        return Err(PcError::InvalidParam(format!(
            "voxel resolution must be > 0, got {resolution}"
        )));
    }
    let mut map: VoxelAcc = IntMap::with_capacity_and_hasher(points.len() / 2, Default::default());
    let mut order = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let k = voxel_key(p, resolution);
        let e = map.entry(k).or_insert_with(|| {
            order.push(k);
            (Vector3::zeros(), 0, i)
        });
        e.0 += p.coords;
        e.1 += 1;
    }
    let mut cents = Vec::with_capacity(order.len());
    let mut reps = Vec::with_capacity(order.len());
    for k in order {
        let (s, n, first) = map[&k];
        if n >= min_points.max(1) {
            cents.push(Point3::from(s / n as f64));
            reps.push(first);
        }
    }
    Ok((cents, reps))
}

/// Voxel-grid downsampling keeping one representative input index per voxel
/// (the first point in it), so normals/colours/labels can be carried along.
pub fn voxel_grid_indices(points: &[Point3<f64>], resolution: f64) -> Result<Vec<usize>> {
    Ok(voxel_grid(points, resolution, 1)?.1)
}

/// Indices of points inside the oriented box `half_extents` around `t_world_box`.
pub fn crop_box(
    points: &[Point3<f64>],
    t_world_box: &Isometry3<f64>,
    half_extents: Vector3<f64>,
) -> Vec<usize> {
    let inv = t_world_box.inverse();
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let q = inv * **p;
            q.x.abs() <= half_extents.x
                && q.y.abs() <= half_extents.y
                && q.z.abs() <= half_extents.z
        })
        .map(|(i, _)| i)
        .collect()
}

/// Indices of points within `radius` of `center`.
pub fn crop_sphere(points: &[Point3<f64>], center: &Point3<f64>, radius: f64) -> Vec<usize> {
    let r2 = radius * radius;
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| (*p - center).norm_squared() <= r2)
        .map(|(i, _)| i)
        .collect()
}

/// Indices of points inside the cylinder with axis along local z of `t_world_cyl`,
/// radius `radius` and height `2 * half_height` centred at its origin.
pub fn crop_cylinder(
    points: &[Point3<f64>],
    t_world_cyl: &Isometry3<f64>,
    radius: f64,
    half_height: f64,
) -> Vec<usize> {
    let inv = t_world_cyl.inverse();
    let r2 = radius * radius;
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| {
            let q = inv * **p;
            q.z.abs() <= half_height && q.x * q.x + q.y * q.y <= r2
        })
        .map(|(i, _)| i)
        .collect()
}

/// Indices of finite points.
pub fn finite_indices(points: &[Point3<f64>]) -> Vec<usize> {
    points
        .iter()
        .enumerate()
        .filter(|(_, p)| p.coords.iter().all(|c| c.is_finite()))
        .map(|(i, _)| i)
        .collect()
}

/// Parameters of [`statistical_outlier_removal`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SorParams {
    /// Number of neighbours for the mean distance (PCL default 50 in tutorials; 20 here).
    pub k: usize,
    /// Keep points whose mean neighbour distance is below mean + `std_mul`·σ.
    pub std_mul: f64,
}

impl Default for SorParams {
    fn default() -> Self {
        Self {
            k: 20,
            std_mul: 1.0,
        }
    }
}

/// Statistical outlier removal (as PCL's `StatisticalOutlierRemoval`): indices of inliers.
pub fn statistical_outlier_removal(points: &[Point3<f64>], p: &SorParams) -> Result<Vec<usize>> {
    check_cloud(points, "SOR input")?;
    if p.k == 0 || !p.std_mul.is_finite() {
        return Err(PcError::InvalidParam(format!(
            "SOR needs k > 0 and finite std_mul, got {p:?}"
        )));
    }
    if points.len() <= p.k {
        return Ok((0..points.len()).collect());
    }
    let tree = KdTree::new(points);
    let mut nn = Vec::new();
    let md: Vec<f64> = points
        .iter()
        .map(|q| {
            tree.knn(q, p.k + 1, &mut nn);
            nn.iter().skip(1).map(|e| e.1.sqrt()).sum::<f64>() / p.k as f64
        })
        .collect();
    let n = md.len() as f64;
    let mean = md.iter().sum::<f64>() / n;
    let sd = (md.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let thr = mean + p.std_mul * sd;
    Ok((0..points.len()).filter(|&i| md[i] <= thr).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_grid_one_point_per_cell() {
        let pts: Vec<Point3<f64>> = (0..1000)
            .map(|i| {
                Point3::new(
                    (i % 10) as f64 * 0.01,
                    (i / 10 % 10) as f64 * 0.01,
                    (i / 100) as f64 * 0.01,
                )
            })
            .collect();
        let (c, r) = voxel_grid(&pts, 0.05, 1).unwrap();
        assert_eq!(c.len(), 8);
        assert_eq!(r.len(), 8);
        assert!(voxel_grid(&pts, 0.0, 1).is_err());
        assert!(voxel_grid(&[], 0.1, 1).is_err());
    }

    #[test]
    fn crops() {
        let pts = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(2.0, 0.0, 0.0),
            Point3::new(0.5, 0.5, 3.0),
        ];
        assert_eq!(crop_sphere(&pts, &Point3::origin(), 1.0), vec![0]);
        assert_eq!(
            crop_box(&pts, &Isometry3::identity(), Vector3::new(1.0, 1.0, 4.0)),
            vec![0, 2]
        );
        assert_eq!(
            crop_cylinder(&pts, &Isometry3::identity(), 1.0, 1.0),
            vec![0]
        );
    }

    #[test]
    fn sor_removes_far_outlier() {
        let mut pts: Vec<Point3<f64>> = (0..400)
            .map(|i| Point3::new((i % 20) as f64 * 0.01, (i / 20) as f64 * 0.01, 0.0))
            .collect();
        pts.push(Point3::new(5.0, 5.0, 5.0));
        let keep = statistical_outlier_removal(&pts, &SorParams::default()).unwrap();
        assert!(!keep.contains(&400));
        assert!(keep.len() > 350);
    }
}
