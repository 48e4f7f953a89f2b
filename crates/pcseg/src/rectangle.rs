//! Detection of planar rectangular objects of known size and a candidate manager
//! that fuses repeated detections (§2.3.4, generic over the rectangle sizes).
//!
//! [`detect_rectangles`] follows the five steps of §2.3.4 (crop, PCA normals,
//! conditional Euclidean clustering with normal alignment, RANSAC plane per cluster
//! with an orientation constraint, size match and a uniform-coverage check).
//! [`CandidateManager`] keeps candidates with an improper probability: new ones
//! start at `p_init`, each supporting measurement adds `p_update`, and after every
//! iteration the candidates are sorted, normalised so the highest is ≤ 1 and
//! pruned; the best one is accepted when `p_0 > p_threshold` and
//! `p_0 − p_1 > p_diff`, with `0 < p_init + p_update < p_threshold <
//! p_init + 2 p_update < 1` (eq. 2.1), so at least three detections are needed.
//! An ambiguous measurement (a side that could be one of several) carries several
//! hypotheses of the reference pose; a later conclusive one resolves it.
//!
//! ```
//! use nalgebra::{Isometry3, Vector3};
//! use pcseg::rectangle::{CandidateManager, CandidateParams, Measurement};
//! let mut m = CandidateManager::new(CandidateParams::default()).unwrap();
//! let pose = Isometry3::translation(5.0, 1.0, 0.5);
//! for _ in 0..3 {
//!     m.update(&[Measurement::conclusive(pose)]);
//! }
//! assert!(m.accepted().is_some());
//! ```

use crate::cluster::{ClusterParams, conditional_euclidean_clustering, normals_aligned};
use crate::error::{PcError, Result, check_cloud};
use crate::filters::crop_box;
use crate::kdtree::KdTree;
use crate::normals::{
    Neighbourhood, NormalParams, Orientation, estimate_normals_with_tree, perpendicular_pair,
};
use crate::ransac::{RansacParams, ransac_plane};
use nalgebra::{
    Isometry3, Matrix2, Matrix3, Point3, Rotation3, SymmetricEigen, Translation3, UnitQuaternion,
    Vector3,
};

// ---------------------------------------------------------------- detection

/// A known rectangle size (one planar side of the object).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectangleSize {
    /// Longer side (m).
    pub length: f64,
    /// Shorter side (m).
    pub width: f64,
}

/// Parameters of [`detect_rectangles`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectangleParams {
    /// Half side of the crop box around `centre` (m); §2.3.4: 10 m box → 5.
    pub crop_half_size: f64,
    /// Neighbours for the PCA normals.
    pub normal_k: usize,
    /// Cluster tolerance (m).
    pub cluster_tolerance: f64,
    /// Max angle between neighbouring normals in one cluster (rad).
    pub normal_max_angle: f64,
    /// Minimum points per cluster.
    pub min_points: usize,
    /// RANSAC plane inlier distance (m).
    pub plane_distance: f64,
    /// If set, the plane normal must be within `normal_tolerance` of being
    /// perpendicular to this axis (e.g. +z for vertical planes).
    pub perpendicular_to: Option<Vector3<f64>>,
    /// Angular tolerance of the orientation constraint (rad).
    pub normal_tolerance: f64,
    /// Relative size tolerance of length and width.
    pub size_tolerance: f64,
    /// Cell edge of the coverage grid (m).
    pub coverage_cell: f64,
    /// Minimum fraction of occupied coverage cells (uniform distribution check).
    pub min_coverage: f64,
    /// RANSAC seed.
    pub seed: u64,
}

impl Default for RectangleParams {
    fn default() -> Self {
        Self {
            crop_half_size: 5.0,
            normal_k: 12,
            cluster_tolerance: 0.08,
            normal_max_angle: 15f64.to_radians(),
            min_points: 30,
            plane_distance: 0.02,
            perpendicular_to: Some(Vector3::z()),
            normal_tolerance: 10f64.to_radians(),
            size_tolerance: 0.2,
            coverage_cell: 0.05,
            min_coverage: 0.7,
            seed: 0,
        }
    }
}

/// One detected rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectangleDetection {
    /// Pose of the rectangle: origin at its centre, x along the length, y along
    /// the width, z the plane normal (pointing towards the sensor at `centre`).
    pub pose: Isometry3<f64>,
    /// Measured length and width (m).
    pub size: RectangleSize,
    /// Index into the `sizes` slice of the matched known size.
    pub size_index: usize,
    /// Occupied fraction of the coverage grid.
    pub coverage: f64,
}

/// Finds planar rectangles of the given `sizes` in `points` around `centre`
/// (also the sensor position the normals are oriented to).
pub fn detect_rectangles(
    points: &[Point3<f64>],
    centre: &Point3<f64>,
    sizes: &[RectangleSize],
    p: &RectangleParams,
) -> Result<Vec<RectangleDetection>> {
    check_cloud(points, "rectangle detection input")?;
    let pos = |v: f64| v > 0.0 && v.is_finite();
    if !pos(p.crop_half_size)
        || !pos(p.cluster_tolerance)
        || !pos(p.plane_distance)
        || !pos(p.coverage_cell)
        || p.normal_k < 3
        || !(0.0..=1.0).contains(&p.min_coverage)
        || sizes
            .iter()
            .any(|s| !pos(s.length) || !pos(s.width) || s.width > s.length)
    {
        return Err(PcError::InvalidParam(format!(
            "rectangle parameters invalid: {p:?}, sizes {sizes:?}"
        )));
    }
    let idx = crop_box(
        points,
        &Isometry3::translation(centre.x, centre.y, centre.z),
        Vector3::repeat(p.crop_half_size),
    );
    let pts: Vec<Point3<f64>> = idx.iter().map(|&i| points[i]).collect();
    if pts.len() < p.min_points.max(3) {
        return Ok(vec![]);
    }
    let tree = KdTree::new(&pts);
    let n = estimate_normals_with_tree(
        &pts,
        &tree,
        &NormalParams {
            neighbourhood: Neighbourhood::Knn(p.normal_k),
            orientation: Orientation::Viewpoint(*centre),
        },
    );
    let cl = conditional_euclidean_clustering(
        &pts,
        &ClusterParams {
            tolerance: p.cluster_tolerance,
            min_points: p.min_points,
            max_points: usize::MAX,
        },
        normals_aligned(&n.normals, p.normal_max_angle),
    )?;
    let mut out = Vec::new();
    for (ci, c) in cl.clusters.iter().enumerate() {
        let cp: Vec<Point3<f64>> = c.iter().map(|&i| pts[i]).collect();
        let Some(fit) = ransac_plane(
            &cp,
            &RansacParams {
                distance: p.plane_distance,
                iterations: 100,
                score_samples: 1000,
                axis: None,
                seed: p.seed.wrapping_add(ci as u64),
            },
        )?
        else {
            continue;
        };
        let mut nz = fit.plane.normal;
        if let Some(ax) = p.perpendicular_to {
            let a = ax
                .try_normalize(1e-12)
                .ok_or_else(|| PcError::InvalidParam("perpendicular_to axis is zero".into()))?;
            if nz.dot(&a).abs() > p.normal_tolerance.sin() {
                continue;
            }
        }
        let inl: Vec<Point3<f64>> = fit.inliers.iter().map(|&i| cp[i]).collect();
        if inl.len() < p.min_points {
            continue;
        }
        let c0 = crate::types::centroid(&inl);
        if nz.dot(&(centre - c0)) < 0.0 {
            nz = -nz;
        }
        // in-plane principal axes
        let (u0, v0) = perpendicular_pair(&nz);
        let mut cov = Matrix2::zeros();
        for q in &inl {
            let d = q - c0;
            let e = nalgebra::Vector2::new(d.dot(&u0), d.dot(&v0));
            cov += e * e.transpose();
        }
        let eig = SymmetricEigen::new(cov);
        let k = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
            0
        } else {
            1
        };
        let (a, b) = (eig.eigenvectors[(0, k)], eig.eigenvectors[(1, k)]);
        let ux = (u0 * a + v0 * b).normalize();
        let uy = nz.cross(&ux);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for q in &inl {
            let d = q - c0;
            for (m, ax) in [ux, uy].iter().enumerate() {
                lo[m] = lo[m].min(d.dot(ax));
                hi[m] = hi[m].max(d.dot(ax));
            }
        }
        let (len, wid) = (hi[0] - lo[0], hi[1] - lo[1]);
        let Some(si) = sizes.iter().position(|s| {
            (len - s.length).abs() <= p.size_tolerance * s.length
                && (wid - s.width).abs() <= p.size_tolerance * s.width
        }) else {
            continue;
        };
        // uniform distribution: occupied fraction of a grid over the rectangle
        let (nx, ny) = (
            ((len / p.coverage_cell).ceil() as usize).max(1),
            ((wid / p.coverage_cell).ceil() as usize).max(1),
        );
        let mut occ = vec![false; nx * ny];
        for q in &inl {
            let d = q - c0;
            let ix = (((d.dot(&ux) - lo[0]) / p.coverage_cell) as usize).min(nx - 1);
            let iy = (((d.dot(&uy) - lo[1]) / p.coverage_cell) as usize).min(ny - 1);
            occ[ix * ny + iy] = true;
        }
        let coverage = occ.iter().filter(|o| **o).count() as f64 / occ.len() as f64;
        if coverage < p.min_coverage {
            continue;
        }
        let centre_pt = c0 + ux * (0.5 * (lo[0] + hi[0])) + uy * (0.5 * (lo[1] + hi[1]));
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[ux, uy, nz]));
        out.push(RectangleDetection {
            pose: Isometry3::from_parts(
                Translation3::from(centre_pt.coords),
                UnitQuaternion::from_rotation_matrix(&rot),
            ),
            size: RectangleSize {
                length: len,
                width: wid,
            },
            size_index: si,
            coverage,
        });
    }
    Ok(out)
}

// ---------------------------------------------------------------- candidates

/// Parameters of the [`CandidateManager`]; validated against eq. 2.1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CandidateParams {
    /// Probability of a new candidate.
    pub p_init: f64,
    /// Increase per supporting measurement.
    pub p_update: f64,
    /// Acceptance threshold on the best probability.
    pub p_threshold: f64,
    /// Required margin of the best over the second best.
    pub p_diff: f64,
    /// Candidates below this probability are removed after each iteration.
    pub p_remove: f64,
    /// Max distance between a measurement and a candidate (reference-pose origins, m).
    pub match_distance: f64,
    /// Max rotation between a measurement and a candidate (rad).
    pub match_angle: f64,
    /// First-order filter gain in (0, 1]: new = old + gain · (measured − old),
    /// rotation by spherical linear interpolation.
    pub filter_gain: f64,
}

impl Default for CandidateParams {
    /// p_init 0.3, p_update 0.2, p_threshold 0.6, p_diff 0.2 (0.5 < 0.6 < 0.7 < 1).
    fn default() -> Self {
        Self {
            p_init: 0.3,
            p_update: 0.2,
            p_threshold: 0.6,
            p_diff: 0.2,
            p_remove: 0.05,
            match_distance: 0.5,
            match_angle: 30f64.to_radians(),
            filter_gain: 0.3,
        }
    }
}

impl CandidateParams {
    /// Checks eq. 2.1 and the ranges of the other parameters.
    pub fn validate(&self) -> Result<()> {
        let (i, u, t) = (self.p_init, self.p_update, self.p_threshold);
        let eq21 = 0.0 < i + u && i + u < t && t < i + 2.0 * u && i + 2.0 * u < 1.0;
        if !eq21 || i <= 0.0 || u <= 0.0 {
            return Err(PcError::InvalidParam(format!(
                "candidate probabilities violate 0 < p_init + p_update < p_threshold < p_init + 2 p_update < 1 (eq. 2.1): {self:?}"
            )));
        }
        let ok = (0.0..1.0).contains(&self.p_diff)
            && (0.0..i).contains(&self.p_remove)
            && self.match_distance > 0.0
            && self.match_distance.is_finite()
            && self.match_angle > 0.0
            && self.filter_gain > 0.0
            && self.filter_gain <= 1.0;
        if !ok {
            return Err(PcError::InvalidParam(format!(
                "candidate parameters out of range: {self:?}"
            )));
        }
        Ok(())
    }
}

/// A measurement: the possible reference poses (e.g. of the object's front side)
/// implied by one detection. One hypothesis = conclusive; several = ambiguous
/// (e.g. a lateral side that could be the left or the right one).
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// Reference-pose hypotheses in the map frame; at least one.
    pub hypotheses: Vec<Isometry3<f64>>,
}

impl Measurement {
    /// A conclusive measurement.
    pub fn conclusive(pose: Isometry3<f64>) -> Self {
        Self {
            hypotheses: vec![pose],
        }
    }

    /// Builds a measurement from a detected side pose `t_map_side` and the
    /// transforms `t_side_ref` from that side to the reference pose that it may
    /// correspond to (one = conclusive, several = ambiguous).
    pub fn from_side(t_map_side: &Isometry3<f64>, t_side_ref: &[Isometry3<f64>]) -> Self {
        Self {
            hypotheses: t_side_ref.iter().map(|t| t_map_side * t).collect(),
        }
    }
}

/// A tracked candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Filtered reference pose in the map frame.
    pub pose: Isometry3<f64>,
    /// Improper probability in [0, 1].
    pub probability: f64,
    /// Alternatives relative to `pose` while ambiguous (empty once resolved).
    pub alternatives: Vec<Isometry3<f64>>,
    /// Number of measurements fused.
    pub measurements: usize,
}

impl Candidate {
    /// Whether the candidate still has unresolved alternatives.
    pub fn is_ambiguous(&self) -> bool {
        !self.alternatives.is_empty()
    }

    fn options(&self) -> Vec<Isometry3<f64>> {
        let mut o = vec![self.pose];
        o.extend(self.alternatives.iter().map(|r| self.pose * r));
        o
    }
}

/// Fuses measurements into candidates (§2.3.4).
#[derive(Debug, Clone)]
pub struct CandidateManager {
    params: CandidateParams,
    candidates: Vec<Candidate>,
}

fn pose_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

impl CandidateManager {
    /// A manager with no candidates; errors if `params` violate eq. 2.1.
    pub fn new(params: CandidateParams) -> Result<Self> {
        params.validate()?;
        Ok(Self {
            params,
            candidates: Vec::new(),
        })
    }

    /// Candidates, most probable first.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// The accepted candidate: `p_0 > p_threshold` and `p_0 − p_1 > p_diff`.
    pub fn accepted(&self) -> Option<&Candidate> {
        let c0 = self.candidates.first()?;
        let p1 = self.candidates.get(1).map_or(0.0, |c| c.probability);
        (c0.probability > self.params.p_threshold && c0.probability - p1 > self.params.p_diff)
            .then_some(c0)
    }

    /// One iteration: fuses every measurement (empty hypothesis lists are ignored),
    /// then sorts, normalises and prunes.
    pub fn update(&mut self, measurements: &[Measurement]) {
        let p = self.params;
        for m in measurements.iter().filter(|m| !m.hypotheses.is_empty()) {
            // closest (candidate, candidate option, measurement hypothesis)
            let mut best: Option<(usize, usize, usize, f64)> = None;
            for (ci, c) in self.candidates.iter().enumerate() {
                for (oi, o) in c.options().iter().enumerate() {
                    for (hi, h) in m.hypotheses.iter().enumerate() {
                        let (dt, da) = pose_distance(o, h);
                        if dt <= p.match_distance
                            && da <= p.match_angle
                            && best.is_none_or(|b| dt < b.3)
                        {
                            best = Some((ci, oi, hi, dt));
                        }
                    }
                }
            }
            match best {
                None => {
                    let pose = m.hypotheses[0];
                    let inv = pose.inverse();
                    self.candidates.push(Candidate {
                        pose,
                        probability: p.p_init,
                        alternatives: m.hypotheses[1..].iter().map(|h| inv * h).collect(),
                        measurements: 1,
                    });
                }
                Some((ci, oi, hi, _)) => {
                    let c = &mut self.candidates[ci];
                    let meas = if m.hypotheses.len() == 1 {
                        // conclusive: resolve, flipping to the matching option if the
                        // initial arbitrary choice was wrong
                        c.pose = c.options()[oi];
                        c.alternatives.clear();
                        m.hypotheses[hi]
                    } else {
                        // ambiguous: the hypothesis that supports the current choice
                        *m.hypotheses
                            .iter()
                            .min_by(|a, b| {
                                pose_distance(&c.pose, a)
                                    .0
                                    .total_cmp(&pose_distance(&c.pose, b).0)
                            })
                            .unwrap_or(&m.hypotheses[hi])
                    };
                    filter(c, &meas, p.filter_gain);
                    c.probability += p.p_update;
                    c.measurements += 1;
                }
            }
        }
        self.candidates
            .sort_by(|a, b| b.probability.total_cmp(&a.probability));
        if let Some(top) = self.candidates.first().map(|c| c.probability)
            && top > 1.0
        {
            for c in &mut self.candidates {
                c.probability /= top;
            }
        }
        self.candidates.retain(|c| c.probability >= p.p_remove);
    }
}

/// First-order filter of the pose towards `meas` (translation linear, rotation slerp);
/// the alternatives are relative and follow.
fn filter(c: &mut Candidate, meas: &Isometry3<f64>, gain: f64) {
    let t =
        c.pose.translation.vector + (meas.translation.vector - c.pose.translation.vector) * gain;
    let r = c.pose.rotation.slerp(&meas.rotation, gain);
    c.pose = Isometry3::from_parts(Translation3::from(t), r);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn pose(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(x, y, 0.5), Vector3::new(0.0, 0.0, yaw))
    }

    #[test]
    fn eq_2_1_is_enforced() {
        assert!(CandidateParams::default().validate().is_ok());
        let bad = |f: fn(&mut CandidateParams)| {
            let mut p = CandidateParams::default();
            f(&mut p);
            CandidateManager::new(p).is_err()
        };
        assert!(bad(|p| p.p_threshold = 0.45)); // below p_init + p_update
        assert!(bad(|p| p.p_threshold = 0.75)); // above p_init + 2 p_update
        assert!(bad(|p| p.p_update = 0.4)); // p_init + 2 p_update >= 1
        assert!(bad(|p| p.filter_gain = 0.0));
    }

    #[test]
    fn three_detections_are_needed_and_probabilities_follow_the_rules() {
        let p = CandidateParams::default();
        let mut m = CandidateManager::new(p).unwrap();
        let z = pose(5.0, 1.0, 0.3);
        m.update(&[Measurement::conclusive(z)]);
        assert!((m.candidates()[0].probability - p.p_init).abs() < 1e-12);
        assert!(m.accepted().is_none());
        m.update(&[Measurement::conclusive(pose(5.02, 1.0, 0.31))]);
        assert!((m.candidates()[0].probability - (p.p_init + p.p_update)).abs() < 1e-12);
        assert!(m.accepted().is_none(), "two detections must not suffice");
        m.update(&[Measurement::conclusive(pose(4.99, 1.01, 0.29))]);
        let a = m.accepted().expect("three detections accept");
        assert_eq!(a.measurements, 3);
        assert!((a.probability - (p.p_init + 2.0 * p.p_update)).abs() < 1e-12);
        // first-order filter: pose between the measurements
        assert!((a.pose.translation.vector.x - 5.0).abs() < 0.02);
    }

    #[test]
    fn normalisation_caps_at_one_and_prunes_weak_candidates() {
        let p = CandidateParams {
            p_remove: 0.2,
            ..Default::default()
        };
        let mut m = CandidateManager::new(p).unwrap();
        let a = pose(0.0, 0.0, 0.0);
        m.update(&[
            Measurement::conclusive(a),
            Measurement::conclusive(pose(3.0, 0.0, 0.0)),
        ]);
        assert_eq!(m.candidates().len(), 2);
        for _ in 0..10 {
            m.update(&[Measurement::conclusive(a)]);
        }
        let c = m.candidates();
        assert!(
            (c[0].probability - 1.0).abs() < 1e-12,
            "{}",
            c[0].probability
        );
        // the other candidate decayed by the normalisations and was removed
        assert_eq!(c.len(), 1);
        assert!(m.accepted().is_some());
    }

    #[test]
    fn close_competitor_blocks_acceptance() {
        let mut m = CandidateManager::new(CandidateParams::default()).unwrap();
        for _ in 0..3 {
            m.update(&[
                Measurement::conclusive(pose(0.0, 0.0, 0.0)),
                Measurement::conclusive(pose(2.0, 0.0, 0.0)),
            ]);
        }
        assert_eq!(m.candidates().len(), 2);
        assert!(m.accepted().is_none(), "p_0 - p_1 <= p_diff");
        m.update(&[Measurement::conclusive(pose(0.0, 0.0, 0.0))]);
        m.update(&[Measurement::conclusive(pose(0.0, 0.0, 0.0))]);
        assert!(m.accepted().is_some());
    }

    #[test]
    fn ambiguity_is_resolved_by_a_conclusive_measurement() {
        // a lateral side seen: the front is either +90° or −90° from it, placed
        // 0.3 m to either side; the true front is the second option
        let side = pose(4.0, 0.0, 0.0);
        let left = Isometry3::new(
            Vector3::new(0.3, 0.0, 0.0),
            Vector3::new(0.0, 0.0, PI / 2.0),
        );
        let right = Isometry3::new(
            Vector3::new(-0.3, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -PI / 2.0),
        );
        let truth = side * right;
        let mut m = CandidateManager::new(CandidateParams::default()).unwrap();
        m.update(&[Measurement::from_side(&side, &[left, right])]);
        assert!(m.candidates()[0].is_ambiguous());
        // arbitrary initial choice = the first hypothesis, which is wrong here
        assert!(pose_distance(&m.candidates()[0].pose, &truth).0 > 0.5);
        m.update(&[Measurement::from_side(&side, &[left, right])]);
        assert!(m.candidates()[0].is_ambiguous());
        assert_eq!(m.candidates().len(), 1);
        m.update(&[Measurement::conclusive(truth)]);
        let c = &m.candidates()[0];
        assert!(!c.is_ambiguous());
        let (dt, da) = pose_distance(&c.pose, &truth);
        assert!(
            dt < 1e-9 && da < 1e-9,
            "flipped to the right option: {dt} {da}"
        );
        assert_eq!(c.measurements, 3);
        assert!(m.accepted().is_some());
    }

    fn rect_cloud(c: Point3<f64>, yaw: f64, l: f64, w: f64, step: f64) -> Vec<Point3<f64>> {
        // a vertical rectangle: length along the horizontal direction, width up
        let ux = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let mut v = Vec::new();
        let (nl, nw) = ((l / step) as usize, (w / step) as usize);
        for i in 0..=nl {
            for j in 0..=nw {
                v.push(
                    c + ux * (i as f64 * step - l / 2.0)
                        + Vector3::z() * (j as f64 * step - w / 2.0),
                );
            }
        }
        v
    }

    #[test]
    fn detects_vertical_rectangle_of_known_size_only() {
        let mut pts = rect_cloud(Point3::new(3.0, 1.0, 0.6), 0.4, 1.0, 0.5, 0.02);
        // a wrong-size rectangle and a horizontal one (rejected)
        pts.extend(rect_cloud(Point3::new(-3.0, 0.0, 0.6), 0.0, 0.4, 0.3, 0.02));
        for i in 0..50 {
            for j in 0..25 {
                pts.push(Point3::new(
                    1.0 + i as f64 * 0.02,
                    -2.0 + j as f64 * 0.02,
                    0.0,
                ));
            }
        }
        let sizes = [RectangleSize {
            length: 1.0,
            width: 0.5,
        }];
        let d = detect_rectangles(&pts, &Point3::origin(), &sizes, &RectangleParams::default())
            .unwrap();
        assert_eq!(d.len(), 1, "{d:?}");
        let r = &d[0];
        assert!((r.pose.translation.vector - Vector3::new(3.0, 1.0, 0.6)).norm() < 0.03);
        assert!((r.size.length - 1.0).abs() < 0.05 && (r.size.width - 0.5).abs() < 0.05);
        // normal horizontal, pointing towards the sensor at the origin
        let nz = r.pose.rotation * Vector3::z();
        assert!(
            nz.z.abs() < 0.05 && nz.dot(&(Point3::origin() - Point3::new(3.0, 1.0, 0.6))) > 0.0
        );
        assert!(r.coverage > 0.9);
        // a rectangle with a big hole fails the uniformity check
        let holed: Vec<Point3<f64>> = rect_cloud(Point3::new(3.0, 1.0, 0.6), 0.4, 1.0, 0.5, 0.02)
            .into_iter()
            .filter(|p| {
                let d = p - Point3::new(3.0, 1.0, 0.6);
                d.dot(&Vector3::new(0.4f64.cos(), 0.4f64.sin(), 0.0)).abs() > 0.3
                    || d.z.abs() > 0.17
            })
            .collect();
        let d = detect_rectangles(
            &holed,
            &Point3::origin(),
            &sizes,
            &RectangleParams::default(),
        )
        .unwrap();
        assert!(d.is_empty(), "{d:?}");
    }

    #[test]
    fn bad_input_is_an_error() {
        let sizes = [RectangleSize {
            length: 1.0,
            width: 0.5,
        }];
        assert!(
            detect_rectangles(&[], &Point3::origin(), &sizes, &RectangleParams::default()).is_err()
        );
        let bad = [RectangleSize {
            length: 0.5,
            width: 1.0,
        }];
        let pts = vec![Point3::new(0.0, 0.0, 0.0); 10];
        assert!(
            detect_rectangles(&pts, &Point3::origin(), &bad, &RectangleParams::default()).is_err()
        );
    }
}
