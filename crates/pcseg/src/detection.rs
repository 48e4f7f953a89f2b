//! Model-based detection of known objects in a scene cloud (§6.2): keypoints,
//! descriptors, matching, geometric-consistency clustering into the b best
//! transforms, refinement through the ICP port, acceptance by model inlier ratio.

use crate::error::{PcError, Result, check_cloud};
use crate::features::{
    Correspondence, GcParams, IssParams, geometric_consistency, iss_keypoints, match_descriptors,
    shot,
};
use crate::kdtree::KdTree;
use crate::normals::{Neighbourhood, NormalParams, Orientation, estimate_normals_with_tree};
use crate::registration::Align;
use nalgebra::{Isometry3, Point3};

/// Parameters of [`detect`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectionParams {
    /// Keypoint detector (ISS) parameters; radii in m. Used when
    /// `uniform_keypoints` is `None`.
    pub iss: IssParams,
    /// Uniform keypoints instead of ISS (§6.2.1 names both): one keypoint per
    /// occupied voxel of this edge (m), a representative member point of the voxel.
    pub uniform_keypoints: Option<f64>,
    /// Descriptor (SHOT) support radius (m).
    pub descriptor_radius: f64,
    /// Neighbours for normals.
    pub normal_k: usize,
    /// Max squared descriptor distance for a match.
    pub max_descriptor_distance2: f32,
    /// Correspondence grouping; `max_transforms` is b.
    pub gc: GcParams,
    /// A model point is an inlier if a scene point lies within this distance (m).
    pub inlier_distance: f64,
    /// Accept only if at least this fraction of model points are inliers (§6.2.3: 0.2).
    pub min_inlier_ratio: f64,
}

impl Default for DetectionParams {
    fn default() -> Self {
        Self {
            iss: IssParams {
                salient_radius: 0.012,
                non_max_radius: 0.008,
                ..Default::default()
            },
            uniform_keypoints: Some(0.005),
            descriptor_radius: 0.03,
            normal_k: 10,
            max_descriptor_distance2: 0.25,
            gc: GcParams {
                consensus_size: 0.006,
                min_group: 4,
                max_transforms: 10,
            },
            inlier_distance: 0.004,
            min_inlier_ratio: 0.2,
        }
    }
}

/// Precomputed model features (build once per known object).
#[derive(Debug, Clone)]
pub struct ModelFeatures {
    /// Model points in the object frame.
    pub points: Vec<Point3<f64>>,
    keypoints: Vec<Point3<f64>>,
    desc: Vec<Option<Vec<f32>>>,
}

fn describe(
    points: &[Point3<f64>],
    p: &DetectionParams,
    orient: Orientation,
) -> Result<(Vec<Point3<f64>>, crate::features::Descriptors)> {
    let tree = KdTree::new(points);
    let kp = match p.uniform_keypoints {
        Some(v) => crate::filters::voxel_grid(points, v, 1)?.1,
        None => iss_keypoints(points, &tree, &p.iss)?,
    };
    let n = estimate_normals_with_tree(
        points,
        &tree,
        &NormalParams {
            neighbourhood: Neighbourhood::Knn(p.normal_k),
            orientation: orient,
        },
    );
    let d = shot(points, &n.normals, &tree, &kp, p.descriptor_radius);
    Ok((kp.iter().map(|&i| points[i]).collect(), d))
}

impl ModelFeatures {
    /// Computes keypoints and descriptors of a model cloud (normals outward).
    pub fn new(points: &[Point3<f64>], p: &DetectionParams) -> Result<Self> {
        check_cloud(points, "detection model")?;
        let (keypoints, desc) = describe(points, p, Orientation::Outward)?;
        Ok(Self {
            points: points.to_vec(),
            keypoints,
            desc,
        })
    }
}

/// A detection.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// T_CO: maps model points into the scene (camera) frame.
    pub transform: Isometry3<f64>,
    /// Fraction of model points with a scene point within `inlier_distance`.
    pub inlier_ratio: f64,
    /// RMSE of the inlier distances (m) — the ICP score used for ranking.
    pub rmse: f64,
    /// Size of the correspondence group that seeded it.
    pub votes: usize,
}

/// Everything [`detect_report`] computed, for diagnostics.
#[derive(Debug, Clone)]
pub struct DetectionReport {
    /// The accepted detection, if any (as returned by [`detect`]).
    pub best: Option<Detection>,
    /// Model keypoints (object frame).
    pub model_keypoints: Vec<Point3<f64>>,
    /// Scene keypoints.
    pub scene_keypoints: Vec<Point3<f64>>,
    /// Descriptor correspondences (model keypoint, scene keypoint).
    pub correspondences: Vec<Correspondence>,
    /// The b coarse hypotheses from geometric consistency grouping.
    pub hypotheses: Vec<crate::features::Hypothesis>,
    /// Every refined hypothesis, accepted or not, in the order of `hypotheses`.
    pub refined: Vec<Detection>,
}

/// Detects `model` in `scene` whose normals are oriented towards `viewpoint`.
/// Returns the best refined hypothesis with inlier ratio ≥ the threshold, or `None`.
pub fn detect(
    model: &ModelFeatures,
    scene: &[Point3<f64>],
    viewpoint: &Point3<f64>,
    p: &DetectionParams,
    icp: &dyn Align,
) -> Result<Option<Detection>> {
    Ok(detect_report(model, scene, viewpoint, p, icp)?.best)
}

/// As [`detect`], returning the intermediate results too.
pub fn detect_report(
    model: &ModelFeatures,
    scene: &[Point3<f64>],
    viewpoint: &Point3<f64>,
    p: &DetectionParams,
    icp: &dyn Align,
) -> Result<DetectionReport> {
    check_cloud(scene, "detection scene")?;
    if !(0.0..=1.0).contains(&p.min_inlier_ratio) || p.inlier_distance <= 0.0 {
        return Err(PcError::InvalidParam(format!(
            "detection parameters invalid: {p:?}"
        )));
    }
    let (skp, sdesc) = describe(scene, p, Orientation::Viewpoint(*viewpoint))?;
    let corr: Vec<Correspondence> =
        match_descriptors(&model.desc, &sdesc, p.max_descriptor_distance2)?;
    let hyps = geometric_consistency(&model.keypoints, &skp, &corr, &p.gc);
    let tree = KdTree::new(scene);
    let mut best: Option<Detection> = None;
    let mut refined = Vec::new();
    for h in &hyps {
        let r = icp.align(&model.points, scene, &h.transform);
        let (mut s, mut n) = (0.0, 0usize);
        for q in &model.points {
            if let Some((_, d2)) = tree.nearest(&(r.transform * q))
                && d2 <= p.inlier_distance * p.inlier_distance
            {
                s += d2;
                n += 1;
            }
        }
        let ratio = n as f64 / model.points.len() as f64;
        let rmse = if n > 0 {
            (s / n as f64).sqrt()
        } else {
            f64::INFINITY
        };
        let d = Detection {
            transform: r.transform,
            inlier_ratio: ratio,
            rmse,
            votes: h.group.len(),
        };
        if ratio >= p.min_inlier_ratio && best.as_ref().is_none_or(|b| ratio > b.inlier_ratio) {
            best = Some(d.clone());
        }
        refined.push(d);
    }
    Ok(DetectionReport {
        best,
        model_keypoints: model.keypoints.clone(),
        scene_keypoints: skp,
        correspondences: corr,
        hypotheses: hyps,
        refined,
    })
}
