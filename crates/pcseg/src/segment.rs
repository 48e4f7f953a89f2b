//! Map segmentation (§4.3.3): RANSAC ground removal with margin d_plane, Euclidean
//! clustering of the rest, RANSAC planarity check discarding nearly planar clusters,
//! segments with centroids.

use crate::cluster::{ClusterParams, euclidean_clustering};
use crate::error::{PcError, Result, check_cloud};
use crate::ransac::{Plane, RansacParams, ransac_plane};
use crate::types::{bounding_box, centroid};
use nalgebra::{Point3, Vector3};

/// Parameters of [`segment`]. Defaults follow Table 4.3 where it gives values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentParams {
    /// Ground plane margin d_plane (m), Table 4.3: 0.10.
    pub ground_distance: f64,
    /// Max tilt of the ground plane normal from +z (rad).
    pub ground_max_tilt: f64,
    /// RANSAC hypotheses for the ground.
    pub ground_iterations: usize,
    /// Euclidean cluster tolerance (m).
    pub cluster_tolerance: f64,
    /// Minimum points per segment.
    pub min_points: usize,
    /// Maximum points per segment.
    pub max_points: usize,
    /// Inlier margin of the planarity check (m).
    pub planarity_distance: f64,
    /// A cluster whose best plane holds more than this fraction of its points is
    /// "nearly planar" and discarded.
    pub planarity_max_ratio: f64,
    /// Seed for all RANSAC sampling.
    pub seed: u64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self {
            ground_distance: 0.10,
            ground_max_tilt: 30f64.to_radians(),
            ground_iterations: 200,
            cluster_tolerance: 0.10,
            min_points: 50,
            max_points: usize::MAX,
            planarity_distance: 0.03,
            planarity_max_ratio: 0.85,
            seed: 0,
        }
    }
}

impl SegmentParams {
    /// Validates ranges.
    pub fn validate(&self) -> Result<()> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        if !pos(self.ground_distance)
            || !pos(self.cluster_tolerance)
            || !pos(self.planarity_distance)
            || !(0.0..=1.0).contains(&self.planarity_max_ratio)
            || !(0.0..=std::f64::consts::FRAC_PI_2).contains(&self.ground_max_tilt)
            || self.ground_iterations == 0
            || self.min_points > self.max_points
        {
            return Err(PcError::InvalidParam(format!(
                "segmentation parameters invalid: {self:?}"
            )));
        }
        Ok(())
    }
}

/// One object-like segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Sequential id within this segmentation.
    pub id: usize,
    /// Indices into the input cloud.
    pub indices: Vec<usize>,
    /// Mean of the segment's points (r_c,i).
    pub centroid: Point3<f64>,
    /// Axis-aligned bounding box (min, max).
    pub bbox: (Point3<f64>, Point3<f64>),
}

/// Output of [`segment`]; `segments`, `ground`, `planar` and `rejected` partition the input.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// Accepted non-planar segments, largest first.
    pub segments: Vec<Segment>,
    /// Fitted ground plane, if one was found.
    pub ground_plane: Option<Plane>,
    /// Indices removed as ground.
    pub ground: Vec<usize>,
    /// Clusters discarded by the planarity check.
    pub planar: Vec<Vec<usize>>,
    /// Points in clusters outside the size bounds.
    pub rejected: Vec<usize>,
}

/// Segments a map into object-like clusters (§4.3.3).
pub fn segment(points: &[Point3<f64>], p: &SegmentParams) -> Result<Segmentation> {
    check_cloud(points, "segmentation input")?;
    p.validate()?;
    let gp = RansacParams {
        distance: p.ground_distance,
        iterations: p.ground_iterations,
        score_samples: 4000,
        axis: Some((Vector3::z(), p.ground_max_tilt)),
        seed: p.seed,
    };
    let fit = ransac_plane(points, &gp)?;
    let (ground_plane, ground) = match fit {
        Some(f) => (Some(f.plane), f.inliers),
        None => (None, Vec::new()),
    };
    let mut is_ground = vec![false; points.len()];
    for &i in &ground {
        is_ground[i] = true;
    }
    let rest: Vec<usize> = (0..points.len()).filter(|&i| !is_ground[i]).collect();
    let rest_pts: Vec<Point3<f64>> = rest.iter().map(|&i| points[i]).collect();
    let cl = euclidean_clustering(
        &rest_pts,
        &ClusterParams {
            tolerance: p.cluster_tolerance,
            min_points: p.min_points,
            max_points: p.max_points,
        },
    )?;
    let mut segments = Vec::new();
    let mut planar = Vec::new();
    for (ci, c) in cl.clusters.into_iter().enumerate() {
        let idx: Vec<usize> = c.iter().map(|&k| rest[k]).collect();
        let cp: Vec<Point3<f64>> = idx.iter().map(|&i| points[i]).collect();
        let pl = ransac_plane(
            &cp,
            &RansacParams {
                distance: p.planarity_distance,
                iterations: 100,
                score_samples: 1000,
                axis: None,
                seed: p.seed.wrapping_add(1 + ci as u64),
            },
        )?;
        let ratio = pl.map_or(1.0, |f| f.inliers.len() as f64 / cp.len() as f64);
        if ratio > p.planarity_max_ratio {
            planar.push(idx);
            continue;
        }
        segments.push(Segment {
            id: segments.len(),
            centroid: centroid(&cp),
            bbox: bounding_box(&cp),
            indices: idx,
        });
    }
    let rejected = cl.rejected.iter().map(|&k| rest[k]).collect();
    Ok(Segmentation {
        segments,
        ground_plane,
        ground,
        planar,
        rejected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_only_gives_no_segment() {
        let pts: Vec<Point3<f64>> = (0..2500)
            .map(|i| Point3::new((i % 50) as f64 * 0.05, (i / 50) as f64 * 0.05, 0.0))
            .collect();
        let s = segment(&pts, &SegmentParams::default()).unwrap();
        assert!(s.segments.is_empty());
        assert_eq!(s.ground.len(), 2500);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(matches!(
            segment(&[], &SegmentParams::default()),
            Err(PcError::Empty(_))
        ));
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0)];
        assert!(matches!(
            segment(&nan, &SegmentParams::default()),
            Err(PcError::NonFinite(_))
        ));
        let one = vec![Point3::new(1.0, 2.0, 3.0); 100];
        let s = segment(&one, &SegmentParams::default()).unwrap();
        assert!(
            s.segments.is_empty(),
            "a repeated point is planar/degenerate, not an object"
        );
    }
}
