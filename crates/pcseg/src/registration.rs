//! Segment-based global registration of an external (source) map into the LiDAR
//! (target) map (§4.3.4), with refinement through an ICP port ([`Align`]).

use crate::error::{PcError, Result, check_cloud};
use crate::features::{
    Correspondence, GcParams, Hypothesis, IssParams, geometric_consistency, iss_keypoints,
    match_descriptors, shot,
};
use crate::filters::voxel_grid;
use crate::kdtree::KdTree;
use crate::normals::{Neighbourhood, NormalParams, Orientation, estimate_normals_with_tree};
use crate::segment::{SegmentParams, Segmentation, segment};
use nalgebra::{Isometry3, Point3};

/// Result of an [`Align`] refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignResult {
    /// Refined pose of the source in the target frame (replaces the initial guess).
    pub transform: Isometry3<f64>,
    /// Whether the aligner reports convergence.
    pub converged: bool,
}

/// The ICP port: whoever owns ICP (icp-slam) supplies an adapter.
pub trait Align {
    /// Refines `initial` (maps `source` into the frame of `target`).
    fn align(
        &self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> AlignResult;
}

/// Parameters of [`register`]; defaults from Table 4.3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegistrationParams {
    /// Voxel resolution r_voxel applied to the source (m): 0.03.
    pub voxel: f64,
    /// Segmentation of both maps.
    pub segment: SegmentParams,
    /// ISS keypoints (salient radius 0.06 m).
    pub iss: IssParams,
    /// SHOT support radius r_SHOT (m): 0.10.
    pub shot_radius: f64,
    /// Neighbours for normal estimation.
    pub normal_k: usize,
    /// Max squared SHOT distance for a match.
    pub max_descriptor_distance2: f32,
    /// Geometric consistency grouping (b = 10).
    pub gc: GcParams,
    /// Max distance between matched centroids d_match (m): 1.0.
    pub d_match: f64,
    /// Minimum matched centroids for a hypothesis.
    pub min_centroid_matches: usize,
    /// How many centroid-verified hypotheses, in ranking order, may be refined
    /// through the ICP port until one passes the gate (1 = only the best, as in
    /// §4.3.4; the gate is the same for every attempt).
    pub max_refinements: usize,
    /// ICP RMSE gate d*_ICP (m): 0.03.
    pub d_icp: f64,
    /// Voxel size used to thin the matched source segments handed to the ICP port (m).
    pub icp_voxel: f64,
    /// Correspondence distance used for the RMSE on matched segments (m).
    pub rmse_max_distance: f64,
    /// Minimum fraction of matched-segment source points with a target point within
    /// `rmse_max_distance` after refinement.
    pub min_overlap: f64,
}

impl Default for RegistrationParams {
    /// Table 4.3 values except measured deviations (see the crate README):
    /// r_SHOT = 0.30 m instead of 0.10 m, normals from 25 instead of 10
    /// neighbours, ISS non-maximum radius 0.06 m, geometric-consistency size 5 cm,
    /// and no descriptor-distance cut-off.
    /// On 20 synthetic boulder scenes (LiDAR vs drone map) these give 20/20
    /// registrations against 12/20 with [`RegistrationParams::table_4_3`]: with
    /// 3 cm voxels and 1 cm range noise a 10 cm support holds too few points for a
    /// SHOT histogram that survives the change of viewpoint and sampling.
    fn default() -> Self {
        Self {
            shot_radius: 0.30,
            normal_k: 25,
            max_descriptor_distance2: f32::INFINITY,
            iss: IssParams {
                non_max_radius: 0.06,
                ..IssParams::default()
            },
            gc: GcParams {
                consensus_size: 0.05,
                ..GcParams::default()
            },
            ..Self::table_4_3()
        }
    }
}

impl RegistrationParams {
    /// The parameters exactly as listed in Table 4.3 of the dissertation
    /// (r_voxel 3 cm, d_plane 10 cm, r_ISS 6 cm, r_SHOT 10 cm, b = 10,
    /// d_match 1 m, d*_ICP 3 cm); the rest are this crate's choices.
    pub fn table_4_3() -> Self {
        Self {
            voxel: 0.03,
            segment: SegmentParams::default(),
            iss: IssParams::default(),
            shot_radius: 0.10,
            normal_k: 10,
            max_descriptor_distance2: 0.25,
            gc: GcParams::default(),
            d_match: 1.0,
            min_centroid_matches: 3,
            max_refinements: 3,
            d_icp: 0.03,
            icp_voxel: 0.06,
            rmse_max_distance: 0.10,
            min_overlap: 0.3,
        }
    }

    /// Checks that every length is positive and finite and the counts make sense.
    pub fn validate(&self) -> Result<()> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        self.segment.validate()?;
        if !pos(self.voxel)
            || !pos(self.shot_radius)
            || !pos(self.iss.salient_radius)
            || !pos(self.iss.non_max_radius)
            || !pos(self.gc.consensus_size)
            || !pos(self.d_match)
            || !pos(self.d_icp)
            || !pos(self.icp_voxel)
            || !pos(self.rmse_max_distance)
            || self.normal_k < 3
            || self.max_descriptor_distance2.is_nan()
            || self.max_descriptor_distance2 <= 0.0
            || self.min_centroid_matches == 0
            || self.gc.max_transforms == 0
            || !(0.0..=1.0).contains(&self.min_overlap)
        {
            return Err(PcError::InvalidParam(format!(
                "registration parameters invalid: {self:?}"
            )));
        }
        Ok(())
    }
}

/// Why a registration was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RegistrationStatus {
    /// Accepted: RMSE below d*_ICP.
    Success,
    /// Too few segments or keypoints in one of the maps.
    NotEnoughFeatures,
    /// No transform hypothesis matched enough centroids.
    NoConsistentHypothesis,
    /// The refined alignment failed the RMSE/overlap gate.
    RmseGateFailed,
}

/// Timings of the stages (ms).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RegistrationTimings {
    /// Voxel filter + segmentation of both maps.
    pub segmentation: f64,
    /// Normals and ISS keypoints.
    pub keypoints: f64,
    /// SHOT descriptors.
    pub description: f64,
    /// Descriptor matching.
    pub matching: f64,
    /// Grouping + centroid verification.
    pub verification: f64,
    /// ICP refinement and RMSE.
    pub refinement: f64,
}

/// Output of [`register`].
#[derive(Debug, Clone)]
pub struct Registration {
    /// Outcome; the transform is only meaningful on `Success`.
    pub status: RegistrationStatus,
    /// T_MS: maps source points into the target (map) frame.
    pub transform: Isometry3<f64>,
    /// The coarse transform from geometric verification.
    pub coarse: Isometry3<f64>,
    /// RMSE on matched segments after refinement (m).
    pub rmse: f64,
    /// Fraction of matched-segment source points with a correspondence.
    pub overlap: f64,
    /// Matched (source segment, target segment) ids.
    pub matched_segments: Vec<(usize, usize)>,
    /// Segmentation of the (voxelised) source map.
    pub source_segments: Segmentation,
    /// The voxelised source points the segmentation refers to.
    pub source_points: Vec<Point3<f64>>,
    /// Segmentation of the target map.
    pub target_segments: Segmentation,
    /// Keypoint counts (source, target) and correspondences.
    pub counts: (usize, usize, usize),
    /// Keypoint positions of the voxelised source (source frame), for diagnostics.
    pub source_keypoints: Vec<Point3<f64>>,
    /// Keypoint positions of the target, for diagnostics.
    pub target_keypoints: Vec<Point3<f64>>,
    /// Descriptor correspondences (indices into the keypoint lists).
    pub correspondences: Vec<Correspondence>,
    /// The b best transform hypotheses of geometric consistency grouping.
    pub hypotheses: Vec<Hypothesis>,
    /// Whether the ICP port reported convergence.
    pub icp_converged: bool,
    /// How many ranked hypotheses were refined through the ICP port.
    pub refinements: usize,
    /// Stage timings.
    pub timings: RegistrationTimings,
}

struct Side {
    pts: Vec<Point3<f64>>,
    kp: Vec<usize>,
    desc: Vec<Option<Vec<f32>>>,
}

fn features(all: &[Point3<f64>], seg: &Segmentation, p: &RegistrationParams) -> Result<Side> {
    let mut pts = Vec::new();
    let mut seg_of = Vec::new();
    for (s, sg) in seg.segments.iter().enumerate() {
        for &i in &sg.indices {
            pts.push(all[i]);
            seg_of.push(s);
        }
    }
    if pts.len() < 10 {
        return Ok(Side {
            pts,
            kp: vec![],
            desc: vec![],
        });
    }
    let tree = KdTree::new(&pts);
    let kp = iss_keypoints(&pts, &tree, &p.iss)?;
    let n = estimate_normals_with_tree(
        &pts,
        &tree,
        &NormalParams {
            neighbourhood: Neighbourhood::Knn(p.normal_k),
            orientation: Orientation::None,
        },
    );
    // orient each normal away from its segment centroid (segments are object-like)
    let mut normals = n.normals;
    for (i, v) in normals.iter_mut().enumerate() {
        let c = seg.segments[seg_of[i]].centroid;
        if v.dot(&(pts[i] - c)) < 0.0 {
            *v = -*v;
        }
    }
    let desc = shot(&pts, &normals, &tree, &kp, p.shot_radius);
    Ok(Side { pts, kp, desc })
}

/// Registers `source` (external map) into `target` (LiDAR map). Never returns a
/// transform as successful unless it passed centroid verification and the RMSE gate.
pub fn register(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    p: &RegistrationParams,
    icp: &dyn Align,
) -> Result<Registration> {
    check_cloud(source, "registration source")?;
    check_cloud(target, "registration target")?;
    p.validate()?;
    let t0 = std::time::Instant::now();
    let ms = |t: std::time::Instant| t.elapsed().as_secs_f64() * 1e3;
    // the two maps are independent until matching: segment and describe them in
    // parallel (each stage is also parallel inside where it pays)
    let (s, tseg) = rayon::join(
        || -> Result<_> {
            let (src, _) = voxel_grid(source, p.voxel, 1)?;
            let sseg = segment(&src, &p.segment)?;
            Ok((src, sseg))
        },
        || segment(target, &p.segment),
    );
    let (src, sseg) = s?;
    let tseg = tseg?;
    let mut tm = RegistrationTimings {
        segmentation: ms(t0),
        ..Default::default()
    };
    let t1 = std::time::Instant::now();
    let (ss, ts) = rayon::join(|| features(&src, &sseg, p), || features(target, &tseg, p));
    let (ss, ts) = (ss?, ts?);
    tm.keypoints = ms(t1);
    let mut out = Registration {
        status: RegistrationStatus::NotEnoughFeatures,
        transform: Isometry3::identity(),
        coarse: Isometry3::identity(),
        rmse: f64::INFINITY,
        overlap: 0.0,
        matched_segments: vec![],
        counts: (ss.kp.len(), ts.kp.len(), 0),
        source_keypoints: ss.kp.iter().map(|&i| ss.pts[i]).collect(),
        target_keypoints: ts.kp.iter().map(|&i| ts.pts[i]).collect(),
        correspondences: vec![],
        hypotheses: vec![],
        icp_converged: false,
        refinements: 0,
        source_points: vec![],
        source_segments: sseg.clone(),
        target_segments: tseg.clone(),
        timings: tm,
    };
    if sseg.segments.len() < p.min_centroid_matches
        || tseg.segments.len() < p.min_centroid_matches
        || ss.kp.len() < p.gc.min_group
        || ts.kp.len() < p.gc.min_group
    {
        out.source_points = src;
        return Ok(out);
    }
    let t2 = std::time::Instant::now();
    let corr = match_descriptors(&ss.desc, &ts.desc, p.max_descriptor_distance2)?;
    out.counts.2 = corr.len();
    out.timings.matching = ms(t2);
    let t3 = std::time::Instant::now();
    let hyps = geometric_consistency(&out.source_keypoints, &out.target_keypoints, &corr, &p.gc);
    let tc: Vec<Point3<f64>> = tseg.segments.iter().map(|s| s.centroid).collect();
    let ctree = KdTree::new(&tc);
    // centroid verification of every hypothesis: (matches, worst distance, index, pairs)
    type Ranked = (usize, f64, usize, Vec<(usize, usize)>);
    let mut ranked: Vec<Ranked> = hyps
        .iter()
        .enumerate()
        .map(|(hi, h)| {
            let mut m = Vec::new();
            let mut worst: f64 = 0.0;
            for (si, s) in sseg.segments.iter().enumerate() {
                if let Some((ti, d2)) = ctree.nearest(&(h.transform * s.centroid))
                    && d2.sqrt() <= p.d_match
                {
                    m.push((si, ti));
                    worst = worst.max(d2.sqrt());
                }
            }
            (m.len(), worst, hi, m)
        })
        .filter(|r| r.0 >= p.min_centroid_matches)
        .collect();
    // most inlier centroid matches first, ties by the smallest worst distance
    ranked.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
    out.timings.verification = ms(t3);
    out.correspondences = corr;
    if ranked.is_empty() {
        out.hypotheses = hyps;
        out.status = RegistrationStatus::NoConsistentHypothesis;
        out.source_points = src;
        return Ok(out);
    }
    let t4 = std::time::Instant::now();
    out.status = RegistrationStatus::RmseGateFailed;
    for (attempt, (_, _, hi, matched)) in ranked.into_iter().enumerate() {
        if attempt >= p.max_refinements.max(1) {
            break;
        }
        let coarse = hyps[hi].transform;
        let sm: Vec<Point3<f64>> = matched
            .iter()
            .flat_map(|&(s, _)| sseg.segments[s].indices.iter().map(|&i| src[i]))
            .collect();
        let mut tsel: Vec<usize> = matched.iter().map(|m| m.1).collect();
        tsel.sort_unstable();
        tsel.dedup();
        let tmp: Vec<Point3<f64>> = tsel
            .iter()
            .flat_map(|&t| tseg.segments[t].indices.iter().map(|&i| target[i]))
            .collect();
        // the port gets a thinned source (ICP cost grows with it); the gate uses all points
        // (one original member point per voxel, not the centroid, so no smoothing bias)
        let (_, reps) = voxel_grid(&sm, p.icp_voxel, 1)?;
        let sm_icp: Vec<Point3<f64>> = reps.iter().map(|&i| sm[i]).collect();
        let ar = icp.align(&sm_icp, &tmp, &coarse);
        let (rmse, overlap) = rmse_overlap(&sm, &tmp, &ar.transform, p.rmse_max_distance);
        let pass = rmse <= p.d_icp && overlap >= p.min_overlap && ar.converged;
        // keep the first hypothesis that passes, else report the top-ranked one
        if attempt == 0 || pass {
            out.coarse = coarse;
            out.transform = ar.transform;
            out.rmse = rmse;
            out.icp_converged = ar.converged;
            out.overlap = overlap;
            out.matched_segments = matched;
            out.refinements = attempt + 1;
        }
        if pass {
            out.status = RegistrationStatus::Success;
            break;
        }
        out.refinements = attempt + 1;
    }
    out.timings.refinement = ms(t4);
    out.hypotheses = hyps;
    out.source_points = src;
    Ok(out)
}

/// RMSE of nearest-neighbour distances (≤ `max_d`) from transformed `source` to
/// `target`, and the fraction of source points that have such a neighbour.
pub fn rmse_overlap(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    t: &Isometry3<f64>,
    max_d: f64,
) -> (f64, f64) {
    if source.is_empty() || target.is_empty() {
        return (f64::INFINITY, 0.0);
    }
    use rayon::prelude::*;
    let tree = KdTree::new(target);
    // queries in parallel, the sum in input order (bit-for-bit deterministic)
    let d2s: Vec<Option<f64>> = source
        .par_iter()
        .map(|p| {
            tree.nearest(&(t * p))
                .and_then(|(_, d2)| (d2 <= max_d * max_d).then_some(d2))
        })
        .collect();
    let (s, n) = d2s
        .iter()
        .flatten()
        .fold((0.0, 0usize), |(s, n), d2| (s + d2, n + 1));
    if n == 0 {
        return (f64::INFINITY, 0.0);
    }
    ((s / n as f64).sqrt(), n as f64 / source.len() as f64)
}

/// Merges matched segments after a successful registration (§4.3.4 step 6): each
/// target segment's points plus the transformed points of its matched source
/// segments, downsampled with a voxel grid of `voxel`.
pub fn merge_matched_segments(
    reg: &Registration,
    target: &[Point3<f64>],
    voxel: f64,
) -> Result<Vec<(usize, Vec<Point3<f64>>)>> {
    if reg.status != RegistrationStatus::Success {
        return Err(PcError::InvalidParam(
            "cannot merge segments of an unsuccessful registration".into(),
        ));
    }
    let mut tsel: Vec<usize> = reg.matched_segments.iter().map(|m| m.1).collect();
    tsel.sort_unstable();
    tsel.dedup();
    let mut out = Vec::new();
    for t in tsel {
        let mut pts: Vec<Point3<f64>> = reg.target_segments.segments[t]
            .indices
            .iter()
            .map(|&i| target[i])
            .collect();
        for &(s, tt) in &reg.matched_segments {
            if tt == t {
                pts.extend(
                    reg.source_segments.segments[s]
                        .indices
                        .iter()
                        .map(|&i| reg.transform * reg.source_points[i]),
                );
            }
        }
        let (v, _) = voxel_grid(&pts, voxel, 1)?;
        out.push((t, v));
    }
    Ok(out)
}
