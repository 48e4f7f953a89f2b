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
    /// Scene points farther than this from the hypothesised model surface (m, beyond
    /// the model's bounding radius) are not handed to the ICP port.
    pub icp_crop_margin: f64,
    /// Voxel edge (m) used to thin the visible model points handed to the ICP port
    /// (one original point per voxel).
    pub icp_voxel: f64,
    /// ICP rounds; each round aligns only the model points visible from the
    /// viewpoint under the current pose (1 = one round from the coarse pose).
    pub icp_rounds: usize,
    /// Visibility check: image cell edge (m) at the model's distance from the viewpoint.
    pub visibility_cell: f64,
    /// Visibility check: depth tolerance (m) within which the scene explains a model cell.
    pub visibility_tolerance: f64,
    /// Accept only if at least this fraction of the model's unoccluded visible cells
    /// are explained by a scene point at the model's depth (see [`Visibility`]).
    pub min_support: f64,
    /// Accept only if at most this fraction of the model's unoccluded visible cells
    /// show the scene *behind* the model (free-space violation: seen through it).
    pub max_violation: f64,
    /// A visible model point fits if a scene point lies within this distance (m).
    pub fit_distance: f64,
    /// Accept only if at least this fraction of the model points on the visible
    /// front surface (see [`visibility_check`]) fit the scene.
    pub min_fit_ratio: f64,
    /// Accept only if at least this fraction of the model's visible cells are not
    /// occluded by scene points in front of it.
    pub min_unoccluded: f64,
    /// Number of synthetic views the model is described from (0 = describe the
    /// whole model at once). A scene shows only the side of an object facing the
    /// camera; on small objects a descriptor of the whole model mixes in the back
    /// side and matches nothing. With views, each view direction (spread evenly
    /// over the sphere) keeps only the model points visible from it and gets its
    /// own keypoints and descriptors, as the scene would.
    pub model_views: usize,
    /// Distance (m) of the synthetic viewpoints from the model's centroid.
    pub view_distance: f64,
    /// After the `icp_rounds`, one more ICP round on all visible model points
    /// (not thinned to `icp_voxel`) for the final accuracy.
    pub fine_icp: bool,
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
            icp_crop_margin: 0.01,
            icp_voxel: 0.005,
            icp_rounds: 2,
            visibility_cell: 0.004,
            visibility_tolerance: 0.0025,
            min_support: MIN_SUPPORT,
            max_violation: MAX_VIOLATION,
            min_unoccluded: 0.7,
            fit_distance: 0.002,
            min_fit_ratio: MIN_FIT,
            model_views: 12,
            view_distance: 0.6,
            fine_icp: true,
        }
    }
}

/// Default of [`DetectionParams::min_support`], chosen on training scenes
/// (seeds separate from the evaluation seeds; see the crate README).
const MIN_SUPPORT: f64 = 0.95;
/// Default of [`DetectionParams::min_fit_ratio`], chosen like [`MIN_SUPPORT`].
const MIN_FIT: f64 = 0.92;
/// Default of [`DetectionParams::max_violation`], chosen like [`MIN_SUPPORT`].
const MAX_VIOLATION: f64 = 0.03;

impl DetectionParams {
    /// Checks ratios in \[0, 1\], positive finite lengths and non-zero counts.
    pub fn validate(&self) -> Result<()> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        if !pos(self.descriptor_radius)
            || !pos(self.inlier_distance)
            || !pos(self.visibility_cell)
            || !pos(self.icp_voxel)
            || !pos(self.fit_distance)
            || !unit(self.min_fit_ratio)
            || !pos(self.visibility_tolerance)
            || !(self.icp_crop_margin >= 0.0 && self.icp_crop_margin.is_finite())
            || self.uniform_keypoints.is_some_and(|v| !pos(v))
            || !pos(self.iss.salient_radius)
            || !pos(self.view_distance)
            || !pos(self.iss.non_max_radius)
            || !pos(self.gc.consensus_size)
            || self.normal_k < 3
            || self.icp_rounds == 0
            || self.max_descriptor_distance2.is_nan()
            || !unit(self.min_inlier_ratio)
            || !unit(self.min_support)
            || !unit(self.max_violation)
            || !unit(self.min_unoccluded)
        {
            return Err(PcError::InvalidParam(format!(
                "detection parameters invalid: {self:?}"
            )));
        }
        Ok(())
    }
}

/// Precomputed model features (build once per known object).
#[derive(Debug, Clone)]
pub struct ModelFeatures {
    /// Model points in the object frame.
    pub points: Vec<Point3<f64>>,
    keypoints: Vec<Point3<f64>>,
    desc: Vec<Option<Vec<f32>>>,
    centroid: Point3<f64>,
    radius: f64,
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
    /// Computes keypoints and descriptors of a model cloud: of the whole model
    /// (normals outward) when `model_views` is 0, else of each synthetic view
    /// (see [`DetectionParams::model_views`]).
    pub fn new(points: &[Point3<f64>], p: &DetectionParams) -> Result<Self> {
        check_cloud(points, "detection model")?;
        p.validate()?;
        let centroid = crate::types::centroid(points);
        let (keypoints, desc) = if p.model_views == 0 {
            describe(points, p, Orientation::Outward)?
        } else {
            let (mut kp, mut desc) = (Vec::new(), Vec::new());
            for i in 0..p.model_views {
                let vp = centroid + sphere_direction(i, p.model_views) * p.view_distance;
                let (_, front) = visibility_check(
                    points,
                    &Isometry3::identity(),
                    &[],
                    &vp,
                    p.visibility_cell,
                    p.visibility_tolerance,
                );
                let view: Vec<Point3<f64>> = front.iter().map(|&j| points[j]).collect();
                if view.len() < p.normal_k.max(3) {
                    continue;
                }
                let (k, d) = describe(&view, p, Orientation::Viewpoint(vp))?;
                kp.extend(k);
                desc.extend(d);
            }
            (kp, desc)
        };
        let radius = points
            .iter()
            .map(|q| (q - centroid).norm())
            .fold(0.0, f64::max);
        Ok(Self {
            points: points.to_vec(),
            keypoints,
            desc,
            centroid,
            radius,
        })
    }
}

/// Direction `i` of `n` spread evenly over the unit sphere (Fibonacci lattice).
fn sphere_direction(i: usize, n: usize) -> nalgebra::Vector3<f64> {
    let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let a = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
    nalgebra::Vector3::new(r * a.cos(), r * a.sin(), z)
}

/// A scene prepared for detection (keypoints, descriptors, search tree), computed
/// once and reused for every model searched in it ([`detect_in_scene`],
/// [`detect_all`]).
#[derive(Debug, Clone)]
pub struct SceneDescription {
    points: Vec<Point3<f64>>,
    viewpoint: Point3<f64>,
    keypoints: Vec<Point3<f64>>,
    desc: crate::features::Descriptors,
    tree: KdTree,
    params: DetectionParams,
    /// Time (ms) the description took.
    pub describe_ms: f64,
}

impl SceneDescription {
    /// Describes `scene` seen from `viewpoint` (normals oriented towards it) with
    /// the keypoint, normal and descriptor settings of `p`.
    pub fn new(
        scene: &[Point3<f64>],
        viewpoint: &Point3<f64>,
        p: &DetectionParams,
    ) -> Result<Self> {
        check_cloud(scene, "detection scene")?;
        check_cloud(std::slice::from_ref(viewpoint), "detection viewpoint")?;
        p.validate()?;
        let t0 = std::time::Instant::now();
        let (keypoints, desc) = describe(scene, p, Orientation::Viewpoint(*viewpoint))?;
        Ok(Self {
            points: scene.to_vec(),
            viewpoint: *viewpoint,
            keypoints,
            desc,
            tree: KdTree::new(scene),
            params: *p,
            describe_ms: t0.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// The scene points.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    /// The scene keypoints.
    pub fn keypoints(&self) -> &[Point3<f64>] {
        &self.keypoints
    }
}

/// A detection.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// T_CO: maps model points into the scene (camera) frame.
    pub transform: Isometry3<f64>,
    /// Fraction of model points with a scene point within `inlier_distance`.
    pub inlier_ratio: f64,
    /// RMSE of the inlier distances (m).
    pub rmse: f64,
    /// Size of the correspondence group that seeded it.
    pub votes: usize,
    /// The visibility check of the refined pose against the scene.
    pub visibility: Visibility,
    /// Fraction of the visible model points with a scene point within
    /// `DetectionParams::fit_distance`.
    pub fit_ratio: f64,
    /// Whether every acceptance criterion of [`DetectionParams`] holds.
    pub accepted: bool,
}

/// The aligned model seen from the viewpoint, cell by cell, against the scene.
///
/// The model's points and the scene's points are projected through the viewpoint
/// onto an image plane at the model's distance, with cells of
/// `DetectionParams::visibility_cell`; each cell keeps the nearest range. Only
/// interior model cells (all four neighbours occupied by the model, so silhouette
/// cells with mixed depths do not count) whose range differs from each
/// neighbour's by at most one cell edge (surface seen at less than 45°, no
/// self-occlusion step) are classified by comparing the scene's
/// range `ds` with the model's front range `dm`:
/// support `|ds − dm| ≤ tol`, violation `ds > dm + tol` (the scene is seen
/// *through* the model: impossible if the object were there), occluded
/// `ds < dm − tol` (something in front), missing (no scene point in the cell).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Visibility {
    /// Interior model cells.
    pub cells: usize,
    /// Supported / (supported + violated + missing).
    pub support: f64,
    /// Violated / (supported + violated + missing).
    pub violation: f64,
    /// (supported + violated + missing) / cells: the unoccluded part of the model.
    pub unoccluded: f64,
}

/// Image-plane projection through a viewpoint towards a reference point.
struct Camera {
    o: Point3<f64>,
    a: nalgebra::Vector3<f64>,
    u: nalgebra::Vector3<f64>,
    v: nalgebra::Vector3<f64>,
    /// focal length in cells: cell coordinate = lateral / depth * f
    f: f64,
}

impl Camera {
    fn towards(o: &Point3<f64>, target: &Point3<f64>, cell: f64) -> Option<Self> {
        let d = target - o;
        let dist = d.norm();
        let a = d.try_normalize(1e-12)?;
        let h = if a.x.abs() < 0.9 {
            nalgebra::Vector3::x()
        } else {
            nalgebra::Vector3::y()
        };
        let u = a.cross(&h).normalize();
        let v = a.cross(&u);
        Some(Self {
            o: *o,
            a,
            u,
            v,
            f: dist / cell,
        })
    }

    /// (cell x, cell y, range) of a point in front of the camera.
    fn project(&self, q: &Point3<f64>) -> Option<(i64, i64, f64)> {
        let r = q - self.o;
        let z = r.dot(&self.a);
        if z <= 1e-9 {
            return None;
        }
        let x = (r.dot(&self.u) / z * self.f).floor();
        let y = (r.dot(&self.v) / z * self.f).floor();
        if !(x.abs() < 1e6 && y.abs() < 1e6) {
            return None;
        }
        Some((x as i64, y as i64, r.norm()))
    }
}

/// A dense nearest-range image over a window of cells.
struct DepthImage {
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    d: Vec<f64>,
}

impl DepthImage {
    fn idx(&self, x: i64, y: i64) -> Option<usize> {
        let (i, j) = (x - self.x0, y - self.y0);
        (i >= 0 && j >= 0 && (i as usize) < self.w && (j as usize) < self.h)
            .then(|| j as usize * self.w + i as usize)
    }
    fn put(&mut self, x: i64, y: i64, r: f64) {
        if let Some(k) = self.idx(x, y)
            && r < self.d[k]
        {
            self.d[k] = r;
        }
    }
    fn get(&self, x: i64, y: i64) -> f64 {
        self.idx(x, y).map_or(f64::INFINITY, |k| self.d[k])
    }
}

/// Visibility check of `model` posed by `t` in `scene` seen from `viewpoint`
/// (see [`Visibility`]); also returns the indices of the model points on the
/// visible front surface (within `tol` of the model's nearest range in their cell).
pub fn visibility_check(
    model: &[Point3<f64>],
    t: &Isometry3<f64>,
    scene: &[Point3<f64>],
    viewpoint: &Point3<f64>,
    cell: f64,
    tol: f64,
) -> (Visibility, Vec<usize>) {
    visibility_impl(model, t, scene, viewpoint, cell, tol, false)
}

/// The model points on the visible front surface (as in [`visibility_check`])
/// whose cell the scene supports: a scene point within `tol` of the model's
/// range. Near the true pose these are the model points with a scene
/// counterpart (not occluded, not cut away with a support plane, not missing),
/// which the final ICP round aligns.
pub fn supported_front(
    model: &[Point3<f64>],
    t: &Isometry3<f64>,
    scene: &[Point3<f64>],
    viewpoint: &Point3<f64>,
    cell: f64,
    tol: f64,
) -> Vec<usize> {
    visibility_impl(model, t, scene, viewpoint, cell, tol, true).1
}

fn visibility_impl(
    model: &[Point3<f64>],
    t: &Isometry3<f64>,
    scene: &[Point3<f64>],
    viewpoint: &Point3<f64>,
    cell: f64,
    tol: f64,
    supported_only: bool,
) -> (Visibility, Vec<usize>) {
    let none = (Visibility::default(), Vec::new());
    if model.is_empty() || cell.is_nan() || cell <= 0.0 || tol.is_nan() || tol <= 0.0 {
        return none;
    }
    let posed: Vec<Point3<f64>> = model.iter().map(|q| t * q).collect();
    let Some(cam) = Camera::towards(viewpoint, &crate::types::centroid(&posed), cell) else {
        return none;
    };
    let proj: Vec<Option<(i64, i64, f64)>> = posed.iter().map(|q| cam.project(q)).collect();
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for &(x, y, _) in proj.iter().flatten() {
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
    }
    if x0 > x1 {
        return none;
    }
    let (w, h) = ((x1 - x0 + 1) as usize, (y1 - y0 + 1) as usize);
    if w.saturating_mul(h) > 4_000_000 {
        return none;
    }
    let blank = DepthImage {
        x0,
        y0,
        w,
        h,
        d: vec![f64::INFINITY; w * h],
    };
    let mut mimg = DepthImage {
        d: blank.d.clone(),
        ..blank
    };
    for &(x, y, r) in proj.iter().flatten() {
        mimg.put(x, y, r);
    }
    let mut simg = DepthImage {
        d: blank.d.clone(),
        ..blank
    };
    for q in scene {
        if let Some((x, y, r)) = cam.project(q) {
            simg.put(x, y, r);
        }
    }
    // cell edge (m) at range r
    let cell_at = |r: f64| r / cam.f;
    let (mut cells, mut sup, mut vio, mut mis) = (0usize, 0usize, 0usize, 0usize);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let dm = mimg.get(x, y);
            // interior cells only, and not where the surface is seen at a grazing
            // angle (depth steps of more than one cell edge to a neighbour), where
            // the nearest sample in a cell depends on the sampling, not the pose
            if !dm.is_finite()
                || [(1, 0), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .any(|(dx, dy)| (mimg.get(x + dx, y + dy) - dm).abs() > cell_at(dm))
            {
                continue;
            }
            cells += 1;
            let ds = simg.get(x, y);
            if !ds.is_finite() {
                mis += 1;
            } else if ds > dm + tol {
                vio += 1;
            } else if ds >= dm - tol {
                sup += 1;
            }
        }
    }
    let seen = sup + vio + mis;
    let vis = if seen == 0 {
        Visibility {
            cells,
            ..Default::default()
        }
    } else {
        Visibility {
            cells,
            support: sup as f64 / seen as f64,
            violation: vio as f64 / seen as f64,
            unoccluded: seen as f64 / cells.max(1) as f64,
        }
    };
    let front = proj
        .iter()
        .enumerate()
        .filter_map(|(i, pr)| {
            let (x, y, r) = (*pr)?;
            let dm = mimg.get(x, y);
            // on the front surface (and, if asked, where the scene supports it)
            (r <= dm + tol && (!supported_only || (simg.get(x, y) - dm).abs() <= tol)).then_some(i)
        })
        .collect();
    (vis, front)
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
    /// Stage timings (ms): scene description, matching, grouping, refinement and
    /// verification.
    pub timings: [f64; 4],
}

/// Detects `model` in `scene` (seen from `viewpoint`, which orients the scene
/// normals and defines visibility). Each of the b coarse hypotheses is refined
/// through the ICP port (scene cropped around it, visible model points only) and
/// verified: model inlier ratio ≥ `min_inlier_ratio` (§6.2.3), fit ratio of the
/// visible model points, and the [`Visibility`] check (support, free-space
/// violation, occlusion). Returns the accepted pose with the best fit ratio, or
/// `None` (also when the model is absent). To search several models in one
/// scene, describe it once with [`SceneDescription`] and use [`detect_all`].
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
    let sd = SceneDescription::new(scene, viewpoint, p)?;
    detect_in_scene(model, &sd, icp)
}

/// Detects each of `models` in one scene, described once; element `i` of the
/// result is the accepted detection of `models[i]` (as [`detect`] would return it).
pub fn detect_all(
    models: &[ModelFeatures],
    scene: &[Point3<f64>],
    viewpoint: &Point3<f64>,
    p: &DetectionParams,
    icp: &dyn Align,
) -> Result<Vec<Option<Detection>>> {
    let sd = SceneDescription::new(scene, viewpoint, p)?;
    models
        .iter()
        .map(|m| Ok(detect_in_scene(m, &sd, icp)?.best))
        .collect()
}

/// Detects `model` in a prepared scene with the parameters the scene was
/// described with; the report's first timing is the scene's `describe_ms`.
pub fn detect_in_scene(
    model: &ModelFeatures,
    sd: &SceneDescription,
    icp: &dyn Align,
) -> Result<DetectionReport> {
    let p = &sd.params;
    let scene = &sd.points[..];
    let viewpoint = &sd.viewpoint;
    let ms = |t: std::time::Instant| t.elapsed().as_secs_f64() * 1e3;
    let mut timings = [0.0; 4];
    timings[0] = sd.describe_ms;
    let t0 = std::time::Instant::now();
    let corr: Vec<Correspondence> =
        match_descriptors(&model.desc, &sd.desc, p.max_descriptor_distance2)?;
    timings[1] = ms(t0);
    let t0 = std::time::Instant::now();
    let hyps = geometric_consistency(&model.keypoints, &sd.keypoints, &corr, &p.gc);
    timings[2] = ms(t0);
    let t0 = std::time::Instant::now();
    let tree = &sd.tree;
    let mut best: Option<Detection> = None;
    let mut refined = Vec::new();
    let mut near = Vec::new();
    for h in &hyps {
        // the ICP port sees only the scene around the hypothesis and only the model
        // points visible from the viewpoint under the current pose
        let mut t = h.transform;
        tree.radius(
            &(t * model.centroid),
            model.radius + p.icp_crop_margin,
            &mut near,
        );
        let local: Vec<Point3<f64>> = near.iter().map(|&i| scene[i]).collect();
        if local.len() >= 3 {
            let rounds = p.icp_rounds + usize::from(p.fine_icp);
            for round in 0..rounds {
                let fine = round >= p.icp_rounds;
                let (_, front) = visibility_impl(
                    &model.points,
                    &t,
                    scene,
                    viewpoint,
                    p.visibility_cell,
                    p.visibility_tolerance,
                    fine,
                );
                let src: Vec<Point3<f64>> = front.iter().map(|&i| model.points[i]).collect();
                if src.len() < 3 {
                    break;
                }
                let src = if !fine {
                    let (_, reps) = crate::filters::voxel_grid(&src, p.icp_voxel, 1)?;
                    reps.iter().map(|&i| src[i]).collect()
                } else {
                    src
                };
                t = icp.align(&src, &local, &t).transform;
            }
        }
        let (mut s, mut n) = (0.0, 0usize);
        for q in &model.points {
            if let Some((_, d2)) = tree.nearest(&(t * q))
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
        let (vis, front) = visibility_check(
            &model.points,
            &t,
            scene,
            viewpoint,
            p.visibility_cell,
            p.visibility_tolerance,
        );
        let fit = front
            .iter()
            .filter(|&&i| {
                tree.nearest(&(t * model.points[i]))
                    .is_some_and(|(_, d2)| d2 <= p.fit_distance * p.fit_distance)
            })
            .count();
        let fit_ratio = fit as f64 / front.len().max(1) as f64;
        let accepted = ratio >= p.min_inlier_ratio
            && fit_ratio >= p.min_fit_ratio
            && vis.support >= p.min_support
            && vis.violation <= p.max_violation
            && vis.unoccluded >= p.min_unoccluded;
        let d = Detection {
            transform: t,
            inlier_ratio: ratio,
            rmse,
            votes: h.group.len(),
            visibility: vis,
            fit_ratio,
            accepted,
        };
        // among accepted poses the one whose visible surface fits the scene best
        let score = |d: &Detection| d.fit_ratio;
        if accepted && best.as_ref().is_none_or(|b| score(&d) > score(b)) {
            best = Some(d.clone());
        }
        refined.push(d);
    }
    timings[3] = ms(t0);
    Ok(DetectionReport {
        best,
        model_keypoints: model.keypoints.clone(),
        scene_keypoints: sd.keypoints.clone(),
        correspondences: corr,
        hypotheses: hyps,
        refined,
        timings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    /// A 10 cm square patch facing the viewpoint at the origin, 0.5 m away (z up
    /// towards the viewer), sampled every 1 mm.
    fn patch(z: f64) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                v.push(Point3::new(
                    -0.05 + i as f64 * 0.001,
                    -0.05 + j as f64 * 0.001,
                    z,
                ));
            }
        }
        v
    }

    #[test]
    fn visibility_separates_support_violation_and_occlusion() {
        let vp = Point3::new(0.0, 0.0, 0.5);
        let model = patch(0.0);
        let id = Isometry3::identity();
        // scene = the model itself: fully supported, nothing violated
        let (v, front) = visibility_check(&model, &id, &model, &vp, 0.004, 0.0025);
        assert!(v.cells > 100, "{v:?}");
        assert!(
            v.support > 0.99 && v.violation < 0.01 && v.unoccluded > 0.99,
            "{v:?}"
        );
        assert_eq!(front.len(), model.len());
        // scene 2 cm behind the posed model: seen through it, a violation everywhere
        let behind = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.02), Default::default());
        let (v, _) = visibility_check(&model, &behind, &model, &vp, 0.004, 0.0025);
        assert!(v.violation > 0.99 && v.support < 0.01, "{v:?}");
        // scene 2 cm in front of the posed model: occluded, neither support nor violation
        let front_of =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, -0.02), Default::default());
        let (v, _) = visibility_check(&model, &front_of, &model, &vp, 0.004, 0.0025);
        assert!(v.unoccluded < 0.01, "{v:?}");
        // no scene at all: every cell missing, no support
        let (v, _) = visibility_check(&model, &id, &[], &vp, 0.004, 0.0025);
        assert!(v.support == 0.0 && v.unoccluded > 0.99, "{v:?}");
    }

    #[test]
    fn front_points_exclude_the_hidden_back_side() {
        let vp = Point3::new(0.0, 0.0, 0.5);
        let mut model = patch(0.0);
        model.extend(patch(-0.03)); // a parallel back face 3 cm behind
        let (_, front) =
            visibility_check(&model, &Isometry3::identity(), &model, &vp, 0.004, 0.0025);
        assert!(front.iter().all(|&i| i < 10_000));
        assert!(front.len() > 9_000);
    }

    #[test]
    fn invalid_parameters_and_inputs_are_errors() {
        let mut p = DetectionParams::default();
        assert!(p.validate().is_ok());
        p.min_fit_ratio = 1.5;
        assert!(p.validate().is_err());
        let p = DetectionParams {
            visibility_cell: f64::NAN,
            ..Default::default()
        };
        assert!(p.validate().is_err());
        let d = DetectionParams::default();
        assert!(ModelFeatures::new(&[], &d).is_err());
        let m = ModelFeatures::new(&patch(0.0), &d).unwrap();
        let icp = NoIcp;
        let bad = vec![Point3::new(f64::NAN, 0.0, 0.0)];
        assert!(detect(&m, &bad, &Point3::origin(), &d, &icp).is_err());
        assert!(detect(&m, &[], &Point3::origin(), &d, &icp).is_err());
    }

    #[test]
    fn absent_model_is_not_detected() {
        // model: a bumpy cap; scene: a flat patch of the same size — nothing to find
        let d = DetectionParams::default();
        let cap: Vec<Point3<f64>> = patch(0.0)
            .into_iter()
            .map(|p| {
                let r2 = p.x * p.x + p.y * p.y;
                Point3::new(
                    p.x,
                    p.y,
                    0.02 * (-r2 / 0.001).exp() + 0.004 * (p.x * 90.0).sin(),
                )
            })
            .collect();
        let m = ModelFeatures::new(&cap, &d).unwrap();
        let scene = patch(0.0);
        let r = detect(&m, &scene, &Point3::new(0.0, 0.0, 0.5), &d, &NoIcp).unwrap();
        assert!(r.is_none());
    }

    /// The bumpy cap of `absent_model_is_not_detected`.
    fn cap() -> Vec<Point3<f64>> {
        patch(0.0)
            .into_iter()
            .map(|p| {
                let r2 = p.x * p.x + p.y * p.y;
                Point3::new(
                    p.x,
                    p.y,
                    0.02 * (-r2 / 0.001).exp() + 0.004 * (p.x * 90.0).sin(),
                )
            })
            .collect()
    }

    #[test]
    fn model_views_see_only_their_side() {
        // a two-sided model: every view sees one face, so the view keypoints are
        // fewer than the keypoints of both faces times the number of views
        let mut model = patch(0.0);
        model.extend(patch(-0.03));
        let d = DetectionParams::default();
        let whole = ModelFeatures::new(
            &model,
            &DetectionParams {
                model_views: 0,
                ..d
            },
        )
        .unwrap();
        let views = ModelFeatures::new(&model, &d).unwrap();
        assert!(!views.keypoints.is_empty());
        assert!(views.keypoints.len() < whole.keypoints.len() * d.model_views * 3 / 4);
        assert_eq!(views.keypoints.len(), views.desc.len());
        // directions are unit vectors spread over both hemispheres
        let dirs: Vec<_> = (0..12).map(|i| sphere_direction(i, 12)).collect();
        assert!(dirs.iter().all(|v| (v.norm() - 1.0).abs() < 1e-12));
        assert_eq!(dirs.iter().filter(|v| v.z > 0.0).count(), 6);
    }

    #[test]
    fn prepared_scene_finds_the_model_and_matches_detect() {
        let d = DetectionParams::default();
        let vp = Point3::new(0.0, 0.0, 0.5);
        let model = cap();
        let m = ModelFeatures::new(&model, &d).unwrap();
        // a second model that is not in the scene: a flat patch
        let flat = ModelFeatures::new(&patch(0.0), &d).unwrap();
        let sd = SceneDescription::new(&model, &vp, &d).unwrap();
        assert_eq!(sd.points().len(), model.len());
        assert!(!sd.keypoints().is_empty());
        let r = detect_in_scene(&m, &sd, &NoIcp).unwrap();
        assert_eq!(r.scene_keypoints, sd.keypoints());
        let best = r.best.clone().expect("the model itself is in the scene");
        assert!(best.transform.translation.vector.norm() < 0.002, "{best:?}");
        assert!(best.transform.rotation.angle() < 0.03, "{best:?}");
        // detect_all describes the scene once and gives what detect gives per model
        let all = detect_all(&[m.clone(), flat.clone()], &model, &vp, &d, &NoIcp).unwrap();
        assert_eq!(all.len(), 2);
        assert_eq!(all[0], detect(&m, &model, &vp, &d, &NoIcp).unwrap());
        assert_eq!(all[1], detect(&flat, &model, &vp, &d, &NoIcp).unwrap());
        assert_eq!(all[0], r.best);
        // bad scenes are errors
        assert!(SceneDescription::new(&[], &vp, &d).is_err());
        let nan = Point3::new(f64::NAN, 0.0, 0.0);
        assert!(SceneDescription::new(&model, &nan, &d).is_err());
    }

    #[test]
    fn supported_front_drops_points_without_scene_counterpart() {
        let vp = Point3::new(0.0, 0.0, 0.5);
        let model = patch(0.0);
        let id = Isometry3::identity();
        let all = supported_front(&model, &id, &model, &vp, 0.004, 0.0025);
        assert_eq!(all.len(), model.len());
        // the scene shows only the half with x < 0
        let half: Vec<Point3<f64>> = model.iter().filter(|p| p.x < 0.0).copied().collect();
        let s = supported_front(&model, &id, &half, &vp, 0.004, 0.0025);
        assert!(
            s.iter().all(|&i| model[i].x < 0.005),
            "support only where the scene is"
        );
        assert!(s.len() > model.len() * 4 / 10 && s.len() < model.len() * 6 / 10);
        // the plain front is unaffected by the missing half
        let (_, front) = visibility_check(&model, &id, &half, &vp, 0.004, 0.0025);
        assert_eq!(front.len(), model.len());
    }

    /// An aligner that returns the initial guess (the hypotheses are then verified as given).
    struct NoIcp;
    impl Align for NoIcp {
        fn align(
            &self,
            _: &[Point3<f64>],
            _: &[Point3<f64>],
            initial: &Isometry3<f64>,
        ) -> crate::registration::AlignResult {
            crate::registration::AlignResult {
                transform: *initial,
                converged: true,
            }
        }
    }
}
