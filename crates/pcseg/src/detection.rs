//! Model-based detection of known objects in a scene cloud (§6.2): keypoints,
//! descriptors, matching, geometric-consistency clustering into the b best
//! transforms, refinement through the ICP port, acceptance by model inlier ratio.

use crate::error::{PcError, Result, check_cloud};
use crate::features::{
    Correspondence, GcParams, IssParams, geometric_consistency, iss_keypoints, match_descriptors,
    shot,
};
use crate::kdtree::KdTree;
use crate::normals::{
    Neighbourhood, NormalParams, Orientation, estimate_normals_with_tree, perpendicular_pair,
};
use crate::registration::Align;
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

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
    /// [`visibility_check`] of `model` posed by `t` against this scene, from its
    /// viewpoint, with its visibility cell and tolerance.
    fn visibility(&self, model: &ModelFeatures, t: &Isometry3<f64>) -> (Visibility, Vec<usize>) {
        visibility_check(
            &model.points,
            t,
            &self.points,
            &self.viewpoint,
            self.params.visibility_cell,
            self.params.visibility_tolerance,
        )
    }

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

    /// A scene seen from `viewpoint` without keypoints or descriptors: enough to
    /// refine, verify and score poses found in another view ([`refine_in_scene`],
    /// [`verify_in_scene`], [`turn_score`], [`resolve_in_views`]), not to detect in
    /// (it yields no correspondences).
    pub fn for_verification(
        scene: &[Point3<f64>],
        viewpoint: &Point3<f64>,
        p: &DetectionParams,
    ) -> Result<Self> {
        check_cloud(scene, "verification scene")?;
        check_cloud(std::slice::from_ref(viewpoint), "verification viewpoint")?;
        p.validate()?;
        Ok(Self {
            points: scene.to_vec(),
            viewpoint: *viewpoint,
            keypoints: Vec::new(),
            desc: Vec::new(),
            tree: KdTree::new(scene),
            params: *p,
            describe_ms: 0.0,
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
        let (u, v) = perpendicular_pair(&a);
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
    let mut best: Option<Detection> = None;
    let mut refined = Vec::new();
    for h in &hyps {
        let d = refine_in_scene(model, sd, icp, &h.transform, h.group.len())?;
        // among accepted poses the one whose visible surface fits the scene best
        let score = |d: &Detection| d.fit_ratio;
        if d.accepted && best.as_ref().is_none_or(|b| score(&d) > score(b)) {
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

/// Refines the pose `initial` of `model` in the prepared scene through the ICP port
/// (the scene cropped around it, only the model points visible from the viewpoint
/// under the current pose; `icp_rounds` thinned rounds, then one fine round if
/// `fine_icp`) and verifies the result as [`detect_in_scene`] does (inlier ratio,
/// fit ratio, [`Visibility`]). `votes` is recorded as the seeding group's size.
pub fn refine_in_scene(
    model: &ModelFeatures,
    sd: &SceneDescription,
    icp: &dyn Align,
    initial: &Isometry3<f64>,
    votes: usize,
) -> Result<Detection> {
    let p = &sd.params;
    let scene = &sd.points[..];
    let viewpoint = &sd.viewpoint;
    let tree = &sd.tree;
    let mut near = Vec::new();
    let mut t = *initial;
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
            match icp_round(icp, src, &local, &t, fine, p.icp_voxel)? {
                Some(next) => t = next,
                None => break,
            }
        }
    }
    Ok(verify_in_scene(model, sd, &t, votes))
}

/// Verifies the pose `t` of `model` in the prepared scene without refining it:
/// inlier ratio, RMSE, fit ratio of the visible front points and the
/// [`Visibility`] check, and whether every acceptance gate holds.
pub fn verify_in_scene(
    model: &ModelFeatures,
    sd: &SceneDescription,
    t: &Isometry3<f64>,
    votes: usize,
) -> Detection {
    let p = &sd.params;
    let tree = &sd.tree;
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
    let (vis, front) = sd.visibility(model, t);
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
    Detection {
        transform: *t,
        inlier_ratio: ratio,
        rmse,
        votes,
        visibility: vis,
        fit_ratio,
        accepted,
    }
}

/// The principal axes (unit vectors, object frame) of a model's points about
/// their centroid, largest spread first.
pub fn principal_axes(model: &ModelFeatures) -> [Vector3<f64>; 3] {
    let mut c = Matrix3::zeros();
    for q in &model.points {
        let d = q - model.centroid;
        c += d * d.transpose();
    }
    let e = c.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| e.eigenvalues[b].total_cmp(&e.eigenvalues[a]));
    order.map(|k| e.eigenvectors.column(k).into_owned())
}

/// `t` turned over by π about the model's principal axis `axis` (object frame)
/// through the model's centroid: the pose a near-symmetric object is confused with.
pub fn turned_over(
    model: &ModelFeatures,
    t: &Isometry3<f64>,
    axis: &Vector3<f64>,
) -> Isometry3<f64> {
    let c = model.centroid.coords;
    let r = UnitQuaternion::from_axis_angle(
        &nalgebra::Unit::new_normalize(*axis),
        std::f64::consts::PI,
    );
    // x -> c + R (x - c) in the object frame, then t
    let flip = Isometry3::from_parts(Translation3::from(c - r * c), r);
    t * flip
}

/// Parameters of [`detect_all_joint`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointParams {
    /// Scene points closer than this (m) are linked into one region (Euclidean
    /// clustering); each region is claimed by at most one model.
    pub region_tolerance: f64,
    /// Regions with fewer points are not claimable.
    pub min_region_points: usize,
    /// Also try each accepted pose turned over by π about each of the model's
    /// principal axes (refined by ICP), and keep per hypothesis the pose with the
    /// lower [`turn_score`].
    pub turn_alternatives: bool,
    /// Two accepted hypotheses of one model whose poses lie within this distance
    /// (m, and [`JointParams::duplicate_angle`]) are one candidate.
    pub duplicate_distance: f64,
    /// Angle (rad) of [`JointParams::duplicate_distance`].
    pub duplicate_angle: f64,
    /// The plane every object rests on, if known (see [`turn_score`]).
    pub support: Option<SupportPlane>,
}

impl Default for JointParams {
    fn default() -> Self {
        Self {
            region_tolerance: 0.01,
            min_region_points: 30,
            turn_alternatives: true,
            duplicate_distance: 0.003,
            duplicate_angle: 0.05,
            support: None,
        }
    }
}

/// One verified pose of one model that the joint assignment may choose.
#[derive(Debug, Clone, PartialEq)]
pub struct JointCandidate {
    /// Index of the model in the list given to [`detect_all_joint`].
    pub model: usize,
    /// The refined, accepted pose and its scores.
    pub detection: Detection,
    /// The scene region the pose claims: the region holding most of the scene
    /// points that fit its visible front points.
    pub region: usize,
    /// What the assignment maximises the sum of: the number of scene points of
    /// the region explained by the pose (within `fit_distance` of a visible model
    /// point) divided by the region's size, plus the fit ratio.
    pub score: f64,
    /// The principal axis (0 = largest spread) this pose was turned about from the
    /// hypothesis ICP first converged to, if a turned alternative was kept.
    pub turned: Option<usize>,
    /// [`turn_score`] of the kept pose.
    pub turn_score: f64,
    /// The poses the turn check compared (see [`TurnCheck::considered`]).
    pub considered: Vec<(Isometry3<f64>, f64, bool)>,
}

/// Result of [`detect_all_joint`].
#[derive(Debug, Clone, PartialEq)]
pub struct JointDetections {
    /// Per model: the chosen candidate's index into `candidates`, if any.
    pub chosen: Vec<Option<usize>>,
    /// Every candidate (accepted, claiming a region), all models.
    pub candidates: Vec<JointCandidate>,
    /// The claimable scene regions: indices into the scene points, per region.
    pub regions: Vec<Vec<usize>>,
    /// Sum of the chosen candidates' scores.
    pub total_score: f64,
    /// What an independent per-model choice ([`detect`]'s best) would have taken,
    /// per model, as an index into `candidates` (for comparison).
    pub independent: Vec<Option<usize>>,
}

impl JointDetections {
    /// The chosen detection of model `i`, if any.
    pub fn detection(&self, i: usize) -> Option<&Detection> {
        self.chosen
            .get(i)
            .copied()
            .flatten()
            .map(|k| &self.candidates[k].detection)
    }
}

/// Terms of the disagreement between a pose `t` of `model` and the scene (see
/// [`turn_score`]): `[front RMS, region RMS, front far fraction, region far
/// fraction]`, the RMS with every distance capped at `cap` (m), the far fractions
/// counting distances above `far` (m). Front: the visible front model points to the
/// nearest scene point; region: the scene points `region` to the nearest posed
/// model point.
pub fn turn_terms(
    model: &ModelFeatures,
    sd: &SceneDescription,
    t: &Isometry3<f64>,
    region: &[usize],
    cap: f64,
    far: f64,
) -> [f64; 4] {
    let (_, front) = sd.visibility(model, t);
    let stats = |d2: &mut dyn Iterator<Item = f64>| {
        let (mut s, mut n, mut f) = (0.0, 0usize, 0usize);
        for v in d2 {
            s += v.min(cap * cap);
            n += 1;
            f += usize::from(v > far * far);
        }
        if n == 0 {
            (cap, 1.0)
        } else {
            ((s / n as f64).sqrt(), f as f64 / n as f64)
        }
    };
    let (fr, ff) = stats(&mut front.iter().map(|&i| {
        sd.tree
            .nearest(&(t * model.points[i]))
            .map_or(f64::INFINITY, |(_, d2)| d2)
    }));
    if region.is_empty() {
        // no scene region to explain: the region terms are at their caps, as `stats`
        // gives for no distances, without building the posed model's tree
        return [fr, cap, ff, 1.0];
    }
    let posed: Vec<Point3<f64>> = model.points.iter().map(|q| t * q).collect();
    let mtree = KdTree::new(&posed);
    let (rr, rf) = stats(
        &mut region
            .iter()
            .filter_map(|&i| sd.points.get(i))
            .map(|q| mtree.nearest(q).map_or(f64::INFINITY, |(_, d2)| d2)),
    );
    [fr, rr, ff, rf]
}

/// How badly a pose disagrees with the scene, to tell a pose from its turned-over
/// alternatives (lower is better, m): the RMS over the visible front model points of
/// the distance to the nearest scene point, plus the RMS over the scene points
/// `region` (indices into the scene; the stone's own points) of the distance to the
/// nearest point of the posed model, every distance capped at `inlier_distance`,
/// plus the free-space violation fraction times `inlier_distance`. The second term
/// sees what the first cannot: scene surface the posed model does not have (its
/// silhouette or relief differs where the object is not symmetric). With a `support`
/// plane the object rests on, plus `|`[`support_gap`]`|` capped at `inlier_distance`
/// (the hidden underside of a turned-over pose sinks into or floats above it).
pub fn turn_score(
    model: &ModelFeatures,
    sd: &SceneDescription,
    d: &Detection,
    region: &[usize],
    support: Option<&SupportPlane>,
) -> f64 {
    let p = &sd.params;
    let [front, region_rms, _, _] = turn_terms(
        model,
        sd,
        &d.transform,
        region,
        p.inlier_distance,
        p.inlier_distance,
    );
    let mut score = front + d.visibility.violation * p.inlier_distance;
    if !region.is_empty() {
        score += region_rms;
    }
    if let Some(pl) = support {
        score += support_gap(model, &d.transform, pl)
            .abs()
            .min(p.inlier_distance);
    }
    score
}

/// A plane the objects rest on (e.g. the table, fitted by RANSAC): unit `normal`
/// pointing away from the support into the free side and `offset` with
/// `normal · x + offset = 0` on the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupportPlane {
    /// Unit normal, towards the objects.
    pub normal: Vector3<f64>,
    /// Plane offset.
    pub offset: f64,
}

/// Signed distance (m) of the lowest point of `model` posed by `t` above the support
/// plane: ≈ 0 for an object resting on it, negative if the pose sinks into it,
/// positive if it floats.
pub fn support_gap(model: &ModelFeatures, t: &Isometry3<f64>, pl: &SupportPlane) -> f64 {
    model
        .points
        .iter()
        .map(|q| pl.normal.dot(&(t * q).coords) + pl.offset)
        .fold(f64::INFINITY, f64::min)
}

/// Compares the accepted detection `d` with its turned-over alternatives (π about
/// each of `axes`, see [`turned_over`] and [`principal_axes`], each refined by
/// [`refine_in_scene`]) and returns the accepted one with the lowest [`turn_score`]:
/// the detection, the index of the axis it was turned about (`None`: `d` itself) and
/// its score. `region`: the scene points of the object's region (see [`turn_score`]).
pub fn resolve_turn(
    model: &ModelFeatures,
    sd: &SceneDescription,
    icp: &dyn Align,
    d: &Detection,
    axes: &[Vector3<f64>],
    region: &[usize],
    support: Option<&SupportPlane>,
) -> Result<TurnCheck> {
    let s0 = turn_score(model, sd, d, region, support);
    let mut considered = vec![(d.transform, s0, d.accepted)];
    let mut kept = (d.clone(), None, s0);
    for (a, axis) in axes.iter().enumerate() {
        let t = turned_over(model, &d.transform, axis);
        let e = refine_in_scene(model, sd, icp, &t, d.votes)?;
        let ts = turn_score(model, sd, &e, region, support);
        considered.push((e.transform, ts, e.accepted));
        if e.accepted && ts < kept.2 {
            kept = (e, Some(a), ts);
        }
    }
    Ok(TurnCheck {
        detection: kept.0,
        turned: kept.1,
        score: kept.2,
        considered,
    })
}

/// Result of [`resolve_turn`].
#[derive(Debug, Clone, PartialEq)]
pub struct TurnCheck {
    /// The kept detection.
    pub detection: Detection,
    /// The principal axis the kept pose was turned about (`None`: the given one).
    pub turned: Option<usize>,
    /// Its [`turn_score`] (m).
    pub score: f64,
    /// Every pose compared: the given one first, then one per axis after ICP, each
    /// with its [`turn_score`] and whether it passed the acceptance gates.
    pub considered: Vec<(Isometry3<f64>, f64, bool)>,
}

/// One view of a scene for [`resolve_in_views`]: its description and the scene
/// points of the object's region in it (indices into the view's points).
#[derive(Debug, Clone, Copy)]
pub struct ViewRegion<'a> {
    /// The view (its viewpoint, points and parameters).
    pub sd: &'a SceneDescription,
    /// The object's own scene points in this view (see [`turn_score`]).
    pub region: &'a [usize],
}

/// Scene regions of one view (Euclidean clustering of its points), to find the
/// region a pose claims in a view the pose was not found in.
#[derive(Debug, Clone)]
pub struct SceneRegions {
    /// Indices into the scene points, per region.
    pub regions: Vec<Vec<usize>>,
    labels: Vec<usize>,
}

impl SceneRegions {
    /// Clusters the points of `sd`: points closer than `tolerance` (m) are linked;
    /// clusters with fewer than `min_points` are not regions.
    pub fn new(sd: &SceneDescription, tolerance: f64, min_points: usize) -> Result<Self> {
        if !(tolerance > 0.0 && tolerance.is_finite()) {
            return Err(PcError::InvalidParam(format!(
                "region tolerance must be positive and finite, got {tolerance}"
            )));
        }
        let c = crate::cluster::euclidean_clustering(
            &sd.points,
            &crate::cluster::ClusterParams {
                tolerance,
                min_points: min_points.max(1),
                max_points: usize::MAX,
            },
        )?;
        let mut labels = vec![usize::MAX; sd.points.len()];
        for (r, cl) in c.clusters.iter().enumerate() {
            for &i in cl {
                labels[i] = r;
            }
        }
        Ok(Self {
            regions: c.clusters,
            labels,
        })
    }

    /// The region holding most of the scene points that `model` posed by `t`
    /// explains (within `fit_distance` of a visible front point), if any.
    pub fn claimed(
        &self,
        model: &ModelFeatures,
        sd: &SceneDescription,
        t: &Isometry3<f64>,
    ) -> Option<usize> {
        claimed_region(model, sd, t, &self.labels, self.regions.len()).map(|(r, _)| r)
    }
}

/// Refines the pose `initial` of `model` against several views of one scene at
/// once: every ICP round aligns the union of the model points visible in any view
/// (under the current pose) to the union of the views' scene points near the pose
/// (cropped as in [`refine_in_scene`], with the parameters of the first view).
/// Returns the refined pose.
pub fn refine_in_views(
    model: &ModelFeatures,
    views: &[ViewRegion],
    icp: &dyn Align,
    initial: &Isometry3<f64>,
) -> Result<Isometry3<f64>> {
    let Some(first) = views.first() else {
        return Err(PcError::InvalidParam(
            "refine_in_views needs at least one view".into(),
        ));
    };
    let p = &first.sd.params;
    let mut t = *initial;
    let mut local = Vec::new();
    let mut near = Vec::new();
    for v in views {
        near.clear();
        v.sd.tree.radius(
            &(t * model.centroid),
            model.radius + p.icp_crop_margin,
            &mut near,
        );
        local.extend(near.iter().map(|&i| v.sd.points[i]));
    }
    if local.len() < 3 {
        return Ok(t);
    }
    let rounds = p.icp_rounds + usize::from(p.fine_icp);
    for round in 0..rounds {
        let fine = round >= p.icp_rounds;
        let mut seen = vec![false; model.points.len()];
        for v in views {
            let (_, front) = visibility_impl(
                &model.points,
                &t,
                &v.sd.points,
                &v.sd.viewpoint,
                v.sd.params.visibility_cell,
                v.sd.params.visibility_tolerance,
                fine,
            );
            for i in front {
                if let Some(s) = seen.get_mut(i) {
                    *s = true;
                }
            }
        }
        let src: Vec<Point3<f64>> = model
            .points
            .iter()
            .zip(&seen)
            .filter(|e| *e.1)
            .map(|e| *e.0)
            .collect();
        match icp_round(icp, src, &local, &t, fine, p.icp_voxel)? {
            Some(next) => t = next,
            None => break,
        }
    }
    Ok(t)
}

/// One ICP round of the pose refinements: the model points `src` seen under `t`,
/// thinned to one per `voxel` unless `fine`, aligned to the cropped scene `local`
/// through the port. `None` when fewer than 3 points are seen (the refinement stops).
fn icp_round(
    icp: &dyn Align,
    src: Vec<Point3<f64>>,
    local: &[Point3<f64>],
    t: &Isometry3<f64>,
    fine: bool,
    voxel: f64,
) -> Result<Option<Isometry3<f64>>> {
    if src.len() < 3 {
        return Ok(None);
    }
    let src = if fine {
        src
    } else {
        let (_, reps) = crate::filters::voxel_grid(&src, voxel, 1)?;
        reps.iter().map(|&i| src[i]).collect()
    };
    Ok(Some(icp.align(&src, local, t).transform))
}

/// `t` turned upside down: by π about the axis through the posed model's centroid
/// that is parallel to the support plane `pl` and makes the angle `angle` (rad) with
/// the plane's first in-plane direction (the normal crossed with x, or with y if the
/// normal is near x). Over `angle` in [0, π) these are every upside-down pose of a flat
/// object lying on the plane with the same centroid.
pub fn flipped_about_support(
    model: &ModelFeatures,
    t: &Isometry3<f64>,
    pl: &SupportPlane,
    angle: f64,
) -> Isometry3<f64> {
    let n = pl.normal.normalize();
    let (u, v) = perpendicular_pair(&n);
    let axis = u * angle.cos() + v * angle.sin();
    let c = (t * model.centroid).coords;
    let r =
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), std::f64::consts::PI);
    Isometry3::from_parts(Translation3::from(c - r * c), r) * t
}

/// The start poses [`resolve_in_views`] adds to the given ones.
#[derive(Debug, Clone, Copy, Default)]
pub struct MoreStarts<'a> {
    /// Every start also turned by π about each of these principal axes (object frame).
    pub axes: &'a [Vector3<f64>],
    /// The first start turned upside down about this many axes parallel to the support.
    pub flips: usize,
    /// The first start turned about the support normal by every multiple of 2π/`yaws`.
    pub yaws: usize,
    /// Also compare the given starts as they are, without refining them against all
    /// views (after the refined poses in [`ViewsCheck::considered`]): a pose already
    /// refined in its own view is kept if joint refinement only makes it worse.
    pub unrefined_starts: bool,
}

/// Result of [`resolve_in_views`].
#[derive(Debug, Clone, PartialEq)]
pub struct ViewsCheck {
    /// The kept pose, verified in the first view (its gates decide `accepted`).
    pub detection: Detection,
    /// Index into `considered` of the kept pose.
    pub kept: usize,
    /// Sum over the views of [`turn_score`] of the kept pose (m).
    pub score: f64,
    /// Every pose compared, after [`refine_in_views`]: the pose, its per-view
    /// [`turn_score`]s and whether it passed the first view's acceptance gates.
    pub considered: Vec<(Isometry3<f64>, Vec<f64>, bool)>,
}

/// Chooses the pose of `model` that agrees best with every view of the scene: each
/// start pose of `starts` and each of its π turns about `axes` (see [`turned_over`]),
/// and, with a `support` plane, the first start turned upside down about `flips` axes
/// parallel to the plane through its centroid, evenly spaced over 180° (see
/// [`flipped_about_support`]; near-duplicate starts, within 2 mm and 0.05 rad, are
/// tried once), and the first start turned about the plane's normal through its
/// centroid by every multiple of 2π/`yaws` (none for `yaws` ≤ 1), is refined against all
/// views together ([`refine_in_views`]; with [`MoreStarts::unrefined_starts`] the given
/// starts are also compared unrefined) and scored
/// by the sum over the views of
/// [`turn_score`] (each view with its own region); the lowest-scoring pose accepted by
/// the first view's gates is kept (if none is accepted, the lowest-scoring one, not
/// accepted). A pose turned over onto a near-symmetric object can fit the part one
/// view sees; a second view from another side sees the part where it does not fit.
/// `support`: the plane the object rests on, if known. Uses only the scene views and
/// the model.
pub fn resolve_in_views(
    model: &ModelFeatures,
    views: &[ViewRegion],
    icp: &dyn Align,
    starts: &[Isometry3<f64>],
    more: &MoreStarts,
    support: Option<&SupportPlane>,
) -> Result<ViewsCheck> {
    let MoreStarts {
        axes, flips, yaws, ..
    } = *more;
    let Some(first) = views.first() else {
        return Err(PcError::InvalidParam(
            "resolve_in_views needs at least one view".into(),
        ));
    };
    let mut tried: Vec<Isometry3<f64>> = Vec::new();
    let flipped: Vec<Isometry3<f64>> = match (starts.first(), support) {
        (Some(s), Some(pl)) => (0..flips)
            .map(|k| {
                let a = std::f64::consts::PI * k as f64 / flips as f64;
                flipped_about_support(model, s, pl, a)
            })
            .collect(),
        _ => Vec::new(),
    };
    let yawed: Vec<Isometry3<f64>> = match (starts.first(), support) {
        (Some(s), Some(pl)) => (1..yaws.max(1))
            .map(|k| {
                let a = 2.0 * std::f64::consts::PI * k as f64 / yaws as f64;
                let c = (s * model.centroid).coords;
                let r =
                    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(pl.normal), a);
                Isometry3::from_parts(Translation3::from(c - r * c), r) * s
            })
            .collect(),
        _ => Vec::new(),
    };
    let expanded = starts
        .iter()
        .flat_map(|s| std::iter::once(*s).chain(axes.iter().map(|a| turned_over(model, s, a))))
        .chain(flipped)
        .chain(yawed);
    {
        for t in expanded {
            let dup = tried.iter().any(|u| {
                (u.translation.vector - t.translation.vector).norm() <= 0.002
                    && u.rotation.angle_to(&t.rotation) <= 0.05
            });
            if !dup {
                tried.push(t);
            }
        }
    }
    if tried.is_empty() {
        return Err(PcError::InvalidParam(
            "resolve_in_views needs at least one start pose".into(),
        ));
    }
    let mut considered = Vec::with_capacity(tried.len());
    let mut best: Option<(usize, bool, f64, Detection)> = None;
    // with `unrefined_starts`, the given starts also as they are (after the refined
    // poses, so the refined ones keep their indices)
    let as_given: &[Isometry3<f64>] = if more.unrefined_starts { starts } else { &[] };
    let n_tried = tried.len();
    for (k0, t0) in tried.iter().chain(as_given).enumerate() {
        let t = if k0 < n_tried {
            refine_in_views(model, views, icp, t0)?
        } else {
            *t0
        };
        let mut per_view = Vec::with_capacity(views.len());
        let mut primary = None;
        for v in views {
            let d = verify_in_scene(model, v.sd, &t, 0);
            per_view.push(turn_score(model, v.sd, &d, v.region, support));
            if primary.is_none() {
                primary = Some(d);
            }
        }
        let d = primary.unwrap_or_else(|| verify_in_scene(model, first.sd, &t, 0));
        let total: f64 = per_view.iter().sum();
        let k = considered.len();
        considered.push((t, per_view, d.accepted));
        let better = match &best {
            None => true,
            Some((_, acc, s, _)) => (d.accepted, -total) > (*acc, -*s),
        };
        if better {
            best = Some((k, d.accepted, total, d));
        }
    }
    let Some((kept, _, score, detection)) = best else {
        return Err(PcError::InvalidParam("no pose compared".into()));
    };
    Ok(ViewsCheck {
        detection,
        kept,
        score,
        considered,
    })
}

/// Scene points explained by the pose `t`: indices of scene points within
/// `fit_distance` of a visible front point of the posed model.
fn explained(model: &ModelFeatures, sd: &SceneDescription, t: &Isometry3<f64>) -> Vec<usize> {
    let p = &sd.params;
    let (_, front) = sd.visibility(model, t);
    let posed: Vec<Point3<f64>> = front.iter().map(|&i| t * model.points[i]).collect();
    if posed.is_empty() {
        return Vec::new();
    }
    let mtree = KdTree::new(&posed);
    // only scene points near the model can be explained
    let c = crate::types::centroid(&posed);
    let r = posed.iter().map(|q| (q - c).norm()).fold(0.0, f64::max) + p.fit_distance;
    let mut near = Vec::new();
    sd.tree.radius(&c, r, &mut near);
    near.into_iter()
        .filter(|&i| {
            mtree
                .nearest(&sd.points[i])
                .is_some_and(|(_, d2)| d2 <= p.fit_distance * p.fit_distance)
        })
        .collect()
}

/// The region (label of `labels`, `< n_regions`) holding most of the scene points
/// the pose `t` explains, and how many of them; `None` if it explains none.
fn claimed_region(
    model: &ModelFeatures,
    sd: &SceneDescription,
    t: &Isometry3<f64>,
    labels: &[usize],
    n_regions: usize,
) -> Option<(usize, usize)> {
    let mut count = vec![0usize; n_regions];
    for i in explained(model, sd, t) {
        if let Some(c) = labels.get(i).and_then(|&l| count.get_mut(l)) {
            *c += 1;
        }
    }
    count
        .into_iter()
        .enumerate()
        .max_by_key(|&(_, n)| n)
        .filter(|&(_, n)| n > 0)
}

/// Chooses at most one candidate per model and at most one per region so that the
/// sum of the chosen scores is the largest (exact: depth-first search over the
/// models with a bound from each remaining model's best score). `candidates` are
/// (model, region, score) with `model < n_models`; non-positive scores are never
/// chosen. Returns the chosen candidate index per model and the total.
pub fn assign_one_to_one(
    candidates: &[(usize, usize, f64)],
    n_models: usize,
) -> (Vec<Option<usize>>, f64) {
    let mut per_model: Vec<Vec<usize>> = vec![Vec::new(); n_models];
    for (k, &(m, _, s)) in candidates.iter().enumerate() {
        if m < n_models && s > 0.0 && s.is_finite() {
            per_model[m].push(k);
        }
    }
    for v in &mut per_model {
        v.sort_by(|&a, &b| candidates[b].2.total_cmp(&candidates[a].2));
    }
    // bound[m] = the sum of the best scores of models m.. (each alone)
    let mut bound = vec![0.0; n_models + 1];
    for m in (0..n_models).rev() {
        bound[m] = bound[m + 1] + per_model[m].first().map_or(0.0, |&k| candidates[k].2);
    }
    struct Search<'a> {
        c: &'a [(usize, usize, f64)],
        per_model: &'a [Vec<usize>],
        bound: &'a [f64],
        used: Vec<usize>,
        pick: Vec<Option<usize>>,
        best: (Vec<Option<usize>>, f64),
    }
    impl Search<'_> {
        fn go(&mut self, m: usize, total: f64) {
            if m == self.per_model.len() {
                if total > self.best.1 {
                    self.best = (self.pick.clone(), total);
                }
                return;
            }
            if total + self.bound[m] <= self.best.1 {
                return;
            }
            let pm = self.per_model;
            for &k in &pm[m] {
                let region = self.c[k].1;
                if self.used.contains(&region) {
                    continue;
                }
                self.used.push(region);
                self.pick[m] = Some(k);
                self.go(m + 1, total + self.c[k].2);
                self.pick[m] = None;
                self.used.pop();
            }
            self.go(m + 1, total);
        }
    }
    let mut s = Search {
        c: candidates,
        per_model: &per_model,
        bound: &bound,
        used: Vec::new(),
        pick: vec![None; n_models],
        best: (vec![None; n_models], 0.0),
    };
    s.go(0, 0.0);
    s.best
}

/// How well the pose `t` of `model` agrees with one view of the scene (higher is
/// better): in the units of [`JointCandidate::score`], the fraction of the scene
/// region the pose claims in that view (`regions`, the view's clustering) that the
/// pose explains plus the pose's fit ratio in that view, minus its [`turn_score`] in
/// that view (with that region and `support`) divided by the view's
/// `inlier_distance`. No region claimed: the explained fraction is 0 and the turn
/// score's region term is at its cap. A pose found in another view is scored as it
/// is (not refined in this one).
pub fn view_score(
    model: &ModelFeatures,
    sd: &SceneDescription,
    regions: &SceneRegions,
    t: &Isometry3<f64>,
    support: Option<&SupportPlane>,
) -> f64 {
    let d = verify_in_scene(model, sd, t, 0);
    let claimed = claimed_region(model, sd, t, &regions.labels, regions.regions.len())
        .and_then(|(r, n)| regions.regions.get(r).map(|reg| (n, reg)));
    let (explained, region) = match claimed {
        Some((n, reg)) => (n as f64 / reg.len().max(1) as f64, &reg[..]),
        None => (0.0, &[][..]),
    };
    let mut ts = turn_score(model, sd, &d, region, support);
    if region.is_empty() {
        // turn_score leaves the region term out without a region; count it at its cap
        ts += sd.params.inlier_distance;
    }
    explained + d.fit_ratio - ts / sd.params.inlier_distance.max(f64::EPSILON)
}

/// Result of [`assign_in_views`].
#[derive(Debug, Clone, PartialEq)]
pub struct ViewsAssignment {
    /// Per model: the chosen candidate's index into [`JointDetections::candidates`].
    pub chosen: Vec<Option<usize>>,
    /// Sum of the chosen candidates' scores over all views.
    pub total_score: f64,
    /// Per candidate: its [`view_score`] summed over the extra views.
    pub extra_scores: Vec<f64>,
}

/// The joint assignment of [`detect_all_joint`] chosen again with every candidate
/// scored in more views of the same scene: its first-view
/// [`JointCandidate::score`] plus its [`view_score`] in each of `extra` (a view and
/// its regions), solved by [`assign_one_to_one`] over the first view's regions (each
/// first-view region to at most one model, each model at most once); `support`: the
/// plane the objects rest on, if known (see [`view_score`]). A model put on
/// another model's object, or on an object whose own model was not found, can fit the
/// side one view sees and not the side another view sees. Uses only the views and the
/// models.
pub fn assign_in_views(
    models: &[ModelFeatures],
    joint: &JointDetections,
    extra: &[(&SceneDescription, &SceneRegions)],
    support: Option<&SupportPlane>,
) -> Result<ViewsAssignment> {
    assign_in_views_above(models, joint, extra, support, None)
}

/// [`assign_in_views`] with a floor on the extra views: a candidate whose
/// [`view_score`] summed over `extra` is below `min_extra` (when given) takes no part
/// in the assignment, so a model whose credible candidates are all below it is not
/// detected, and the region it claimed is open to the other models' candidates.
/// `min_extra` must be finite. The returned `extra_scores` still list every candidate.
pub fn assign_in_views_above(
    models: &[ModelFeatures],
    joint: &JointDetections,
    extra: &[(&SceneDescription, &SceneRegions)],
    support: Option<&SupportPlane>,
    min_extra: Option<f64>,
) -> Result<ViewsAssignment> {
    if let Some(f) = min_extra
        && !f.is_finite()
    {
        return Err(PcError::InvalidParam(format!(
            "min_extra must be finite, got {f}"
        )));
    }
    let mut extra_scores = Vec::with_capacity(joint.candidates.len());
    let mut triples = Vec::with_capacity(joint.candidates.len());
    let mut kept = Vec::with_capacity(joint.candidates.len());
    for (k, c) in joint.candidates.iter().enumerate() {
        let Some(model) = models.get(c.model) else {
            return Err(PcError::InvalidParam(format!(
                "candidate of model {} but {} models",
                c.model,
                models.len()
            )));
        };
        let e: f64 = extra
            .iter()
            .map(|(sd, r)| view_score(model, sd, r, &c.detection.transform, support))
            .sum();
        extra_scores.push(e);
        if min_extra.is_none_or(|f| extra.is_empty() || e >= f) {
            triples.push((c.model, c.region, c.score + e));
            kept.push(k);
        }
    }
    // the assignment's indices are into `triples`; back to `joint.candidates`
    let (chosen, total_score) = assign_one_to_one(&triples, models.len());
    let chosen = chosen
        .into_iter()
        .map(|t| t.and_then(|t| kept.get(t).copied()))
        .collect();
    Ok(ViewsAssignment {
        chosen,
        total_score,
        extra_scores,
    })
}

/// Detects every model of `models` in one prepared scene and assigns them one to
/// one: every accepted refined hypothesis of every model (optionally with its
/// turned-over alternatives, see [`JointParams::turn_alternatives`]) becomes a
/// candidate claiming one scene region, and [`assign_one_to_one`] chooses the joint
/// assignment (each region claimed by at most one model, each model at most once)
/// with the largest total score ([`JointCandidate::score`]). Uses only the scene
/// and the models.
pub fn detect_all_joint(
    models: &[ModelFeatures],
    sd: &SceneDescription,
    icp: &dyn Align,
    jp: &JointParams,
) -> Result<JointDetections> {
    let valid = jp.region_tolerance > 0.0
        && jp.region_tolerance.is_finite()
        && jp.duplicate_distance >= 0.0
        && jp.duplicate_distance.is_finite()
        && jp.duplicate_angle >= 0.0
        && jp.duplicate_angle.is_finite();
    if !valid {
        return Err(PcError::InvalidParam(format!(
            "joint detection parameters invalid: {jp:?}"
        )));
    }
    let clusters = crate::cluster::euclidean_clustering(
        &sd.points,
        &crate::cluster::ClusterParams {
            tolerance: jp.region_tolerance,
            min_points: jp.min_region_points.max(1),
            max_points: usize::MAX,
        },
    )?;
    let mut label = vec![usize::MAX; sd.points.len()];
    for (r, c) in clusters.clusters.iter().enumerate() {
        for &i in c {
            label[i] = r;
        }
    }
    let mut candidates: Vec<JointCandidate> = Vec::new();
    let mut independent = vec![None; models.len()];
    for (m, model) in models.iter().enumerate() {
        let report = detect_in_scene(model, sd, icp)?;
        let axes = principal_axes(model);
        let first = candidates.len();
        for d in report.refined.iter().filter(|d| d.accepted) {
            let Some(r0) = claimed_region(model, sd, &d.transform, &label, clusters.clusters.len())
            else {
                continue;
            };
            let own = &clusters.clusters[r0.0];
            let tc = if jp.turn_alternatives {
                resolve_turn(model, sd, icp, d, &axes, own, jp.support.as_ref())?
            } else {
                let s = turn_score(model, sd, d, own, jp.support.as_ref());
                TurnCheck {
                    detection: d.clone(),
                    turned: None,
                    score: s,
                    considered: vec![(d.transform, s, d.accepted)],
                }
            };
            let det = tc.detection.clone();
            let dup = candidates[first..].iter().any(|c| {
                (c.detection.transform.translation.vector - det.transform.translation.vector).norm()
                    <= jp.duplicate_distance
                    && c.detection
                        .transform
                        .rotation
                        .angle_to(&det.transform.rotation)
                        <= jp.duplicate_angle
            });
            if dup {
                continue;
            }
            let Some((region, n)) =
                claimed_region(model, sd, &det.transform, &label, clusters.clusters.len())
            else {
                continue;
            };
            let score = n as f64 / clusters.clusters[region].len() as f64 + det.fit_ratio;
            candidates.push(JointCandidate {
                model: m,
                detection: det,
                region,
                score,
                turned: tc.turned,
                turn_score: tc.score,
                considered: tc.considered,
            });
        }
        // what `detect` alone would take: the best fit ratio among this model's
        // candidates
        independent[m] = (first..candidates.len()).max_by(|&a, &b| {
            candidates[a]
                .detection
                .fit_ratio
                .total_cmp(&candidates[b].detection.fit_ratio)
        });
    }
    let triples: Vec<(usize, usize, f64)> = candidates
        .iter()
        .map(|c| (c.model, c.region, c.score))
        .collect();
    let (chosen, total_score) = assign_one_to_one(&triples, models.len());
    Ok(JointDetections {
        chosen,
        candidates,
        regions: clusters.clusters,
        total_score,
        independent,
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

    /// Every assignment of at most one candidate per model and per region, by brute
    /// force: the best total.
    fn brute_force(c: &[(usize, usize, f64)], n_models: usize) -> f64 {
        fn go(c: &[(usize, usize, f64)], m: usize, n: usize, used: &mut Vec<usize>) -> f64 {
            if m == n {
                return 0.0;
            }
            let mut best = go(c, m + 1, n, used);
            for &(cm, r, s) in c {
                if cm == m && s > 0.0 && !used.contains(&r) {
                    used.push(r);
                    best = best.max(s + go(c, m + 1, n, used));
                    used.pop();
                }
            }
            best
        }
        go(c, 0, n_models, &mut Vec::new())
    }

    #[test]
    fn joint_assignment_beats_the_greedy_per_model_choice() {
        // model 0 fits region 0 (a neighbour's stone) a little better than its own
        // region 1; model 1 fits only region 0, its own. Each model alone takes
        // region 0; the joint assignment gives region 0 to model 1 and region 1 to
        // model 0.
        let c: [(usize, usize, f64); 5] = [
            (0, 0, 1.8),
            (0, 1, 1.5),
            (1, 0, 1.7),
            (2, 2, 1.0),
            (2, 0, 1.2),
        ];
        let greedy: Vec<usize> = (0..3)
            .map(|m| {
                let best = c
                    .iter()
                    .filter(|x| x.0 == m)
                    .max_by(|a, b| a.2.total_cmp(&b.2))
                    .map(|x| x.1);
                best.unwrap_or(usize::MAX)
            })
            .collect();
        assert_eq!(greedy, vec![0, 0, 0], "every model alone claims region 0");
        let (pick, total) = assign_one_to_one(&c, 3);
        assert_eq!(pick, vec![Some(1), Some(2), Some(3)]);
        assert!((total - 4.2).abs() < 1e-12);
        // a model with no candidate stays unassigned; bad scores are never chosen
        let (pick, total) = assign_one_to_one(&[(1, 0, 1.0), (0, 1, f64::NAN), (0, 2, -1.0)], 3);
        assert_eq!(pick, vec![None, Some(0), None]);
        assert_eq!(total, 1.0);
    }

    #[test]
    fn joint_assignment_is_exact_on_random_cases() {
        // deterministic pseudo-random instances against brute force
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..200 {
            let n_models = 1 + (next() % 6) as usize;
            let n_regions = 1 + (next() % 7) as usize;
            let c: Vec<(usize, usize, f64)> = (0..(next() % 14))
                .map(|_| {
                    (
                        (next() % n_models as u64) as usize,
                        (next() % n_regions as u64) as usize,
                        (next() % 1000) as f64 / 500.0,
                    )
                })
                .collect();
            let (pick, total) = assign_one_to_one(&c, n_models);
            assert!((total - brute_force(&c, n_models)).abs() < 1e-9, "{c:?}");
            // the pick is feasible and sums to the total
            let mut regions: Vec<usize> = pick.iter().flatten().map(|&k| c[k].1).collect();
            let sum: f64 = pick.iter().flatten().map(|&k| c[k].2).sum();
            assert!((sum - total).abs() < 1e-9);
            for (m, k) in pick.iter().enumerate() {
                assert!(k.is_none_or(|k| c[k].0 == m));
            }
            regions.sort_unstable();
            let n = regions.len();
            regions.dedup();
            assert_eq!(regions.len(), n, "a region claimed twice: {c:?} {pick:?}");
        }
    }

    /// A near-symmetric slab (8 x 5 x 2 cm, every face sampled at 1 mm) with a low
    /// bump on one end of its top face: turned over about its long axis it shows its
    /// flat bottom where the bump should be.
    fn bumped_slab() -> Vec<Point3<f64>> {
        let bump = |x: f64, y: f64| {
            let r2 = (x - 0.025).powi(2) + y * y;
            0.004 * (-r2 / 0.0001).exp()
        };
        slab(bump, |_, _| 0.0)
    }

    /// The 8 x 5 x 2 cm slab sampled at 1 mm on every face, its top face raised by
    /// `top(x, y)` and its +x end face pushed out by `end(y, z)`.
    fn slab(top: impl Fn(f64, f64) -> f64, end: impl Fn(f64, f64) -> f64) -> Vec<Point3<f64>> {
        let (a, b, h) = (0.04, 0.025, 0.01);
        let mut v = Vec::new();
        let n = |l: f64| (2.0 * l / 0.001) as usize;
        for i in 0..=n(a) {
            for j in 0..=n(b) {
                let (x, y) = (-a + i as f64 * 0.001, -b + j as f64 * 0.001);
                v.push(Point3::new(x, y, h + top(x, y)));
                v.push(Point3::new(x, y, -h));
            }
        }
        for i in 0..=n(a) {
            for k in 1..n(h) {
                let (x, z) = (-a + i as f64 * 0.001, -h + k as f64 * 0.001);
                v.push(Point3::new(x, -b, z));
                v.push(Point3::new(x, b, z));
            }
        }
        for j in 1..n(b) {
            for k in 1..n(h) {
                let (y, z) = (-b + j as f64 * 0.001, -h + k as f64 * 0.001);
                v.push(Point3::new(-a, y, z));
                v.push(Point3::new(a + end(y, z), y, z));
            }
        }
        v
    }

    #[test]
    fn a_turned_over_fit_is_replaced_by_the_right_side_up_pose() {
        let d = DetectionParams {
            min_fit_ratio: 0.5,
            ..Default::default()
        };
        let model = bumped_slab();
        let m = ModelFeatures::new(&model, &d).unwrap();
        let vp = Point3::new(0.05, -0.1, 0.5);
        let truth = Isometry3::from_parts(
            Translation3::new(0.01, 0.02, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
        );
        // the scene: what the viewpoint sees of the slab at the truth
        let posed: Vec<Point3<f64>> = model.iter().map(|q| truth * q).collect();
        let (_, front) = visibility_check(&model, &truth, &posed, &vp, 0.004, 0.0025);
        let scene: Vec<Point3<f64>> = front.iter().map(|&i| posed[i]).collect();
        let sd = SceneDescription::new(&scene, &vp, &d).unwrap();
        let axes = principal_axes(&m);
        assert!(axes[0].x.abs() > 0.99, "the long axis first: {axes:?}");
        // the slab turned over about its long axis: its flat bottom up, the bump hidden
        let wrong = turned_over(&m, &truth, &axes[0]);
        let dw = verify_in_scene(&m, &sd, &wrong, 0);
        let dt = verify_in_scene(&m, &sd, &truth, 0);
        assert!(dt.accepted, "{dt:?}");
        let all: Vec<usize> = (0..scene.len()).collect();
        for region in [&[][..], &all[..]] {
            let (st, sw) = (
                turn_score(&m, &sd, &dt, region, None),
                turn_score(&m, &sd, &dw, region, None),
            );
            assert!(st < 0.2 * sw, "{st} {sw}");
        }
        // the check finds the right side up from the turned-over pose
        let tc = resolve_turn(&m, &sd, &NoIcp, &dw, &axes, &all, None).unwrap();
        assert_eq!(tc.turned, Some(0));
        assert!(tc.detection.accepted);
        assert_eq!(tc.considered.len(), 4);
        assert_eq!(tc.considered[0].0, wrong);
        let e = tc.detection.transform.inverse() * truth;
        assert!(e.translation.vector.norm() < 1e-9 && e.rotation.angle() < 1e-9);
        assert!(tc.score < 2e-4, "{}", tc.score);
        // and keeps a pose that is already right
        let tc = resolve_turn(&m, &sd, &NoIcp, &dt, &axes, &all, None).unwrap();
        assert_eq!((tc.turned, tc.detection.transform), (None, truth));
        // the slab rests on z = -0.01: the true pose touches it, the pose lifted by
        // 3 mm floats and scores worse by the gap
        let table = SupportPlane {
            normal: Vector3::z(),
            offset: 0.01,
        };
        assert!(support_gap(&m, &truth, &table).abs() < 1e-9);
        let up = Isometry3::translation(0.0, 0.0, 0.003) * truth;
        assert!((support_gap(&m, &up, &table) - 0.003).abs() < 1e-9);
        let with = turn_score(&m, &sd, &dt, &all, Some(&table));
        assert!((with - turn_score(&m, &sd, &dt, &all, None)).abs() < 1e-9);
    }

    /// A slab (8 x 5 x 2 cm, 1 mm samples) with a bump on its +x end face near the
    /// top: turned over about its long axis (x) the bump goes near the bottom, and every
    /// other face maps onto a face of the same shape.
    fn end_bumped_slab() -> Vec<Point3<f64>> {
        let bump = |y: f64, z: f64| 0.004 * (-(y * y + (z - 0.005).powi(2)) / 0.00002).exp();
        slab(|_, _| 0.0, bump)
    }

    #[test]
    fn a_second_view_resolves_a_turn_the_first_cannot_see() {
        let d = DetectionParams {
            min_fit_ratio: 0.5,
            ..Default::default()
        };
        let model = end_bumped_slab();
        let m = ModelFeatures::new(&model, &d).unwrap();
        let truth = Isometry3::from_parts(
            Translation3::new(0.01, -0.02, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1),
        );
        let posed: Vec<Point3<f64>> = model.iter().map(|q| truth * q).collect();
        // view 1 from the -x side (the bumped end faces away), view 2 from the +x side
        let view = |vp: Point3<f64>| {
            let (_, front) = visibility_check(&model, &truth, &posed, &vp, 0.004, 0.0025);
            let scene: Vec<Point3<f64>> = front.iter().map(|&i| posed[i]).collect();
            SceneDescription::for_verification(&scene, &vp, &d).unwrap()
        };
        let (v1, v2) = (
            view(Point3::new(-0.45, 0.0, 0.35)),
            view(Point3::new(0.45, 0.0, 0.35)),
        );
        assert!(v1.keypoints().is_empty());
        let axes = principal_axes(&m);
        assert!(axes[0].x.abs() > 0.99, "the long axis first: {axes:?}");
        let wrong = turned_over(&m, &truth, &axes[0]);
        let (all1, all2): (Vec<usize>, Vec<usize>) = (
            (0..v1.points().len()).collect(),
            (0..v2.points().len()).collect(),
        );
        let score = |sd: &SceneDescription, reg: &[usize], t: &Isometry3<f64>| {
            turn_score(&m, sd, &verify_in_scene(&m, sd, t, 0), reg, None)
        };
        // the first view cannot tell the two apart; the second can
        let (s1t, s1w) = (score(&v1, &all1, &truth), score(&v1, &all1, &wrong));
        assert!((s1t - s1w).abs() < 3e-4, "{s1t} {s1w}");
        let (s2t, s2w) = (score(&v2, &all2, &truth), score(&v2, &all2, &wrong));
        assert!(s2w > s2t + 1e-3, "{s2t} {s2w}");
        let views = [
            ViewRegion {
                sd: &v1,
                region: &all1,
            },
            ViewRegion {
                sd: &v2,
                region: &all2,
            },
        ];
        // from the turned-over start, both views together find the truth
        let vc = resolve_in_views(
            &m,
            &views,
            &NoIcp,
            &[wrong],
            &MoreStarts {
                axes: &axes,
                flips: 0,
                yaws: 0,
                unrefined_starts: false,
            },
            None,
        )
        .unwrap();
        assert!(vc.detection.accepted);
        let e = vc.detection.transform.inverse() * truth;
        assert!(e.translation.vector.norm() < 1e-9 && e.rotation.angle() < 1e-9);
        assert_eq!(vc.considered.len(), 4);
        assert_eq!(vc.considered[0].0, wrong);
        assert_eq!(vc.considered[vc.kept].1.len(), 2);
        assert!(vc.considered[0].1.iter().sum::<f64>() > vc.score + 1e-3);
        // the same turn as an upside-down flip about the horizontal long axis (at
        // yaw 0.1 rad, i.e. π/2 + 0.1 from the plane's first direction, y)
        let table = SupportPlane {
            normal: Vector3::z(),
            offset: 0.01,
        };
        let back = flipped_about_support(&m, &wrong, &table, std::f64::consts::FRAC_PI_2 + 0.1);
        // (up to the tilt of the model's principal axis by its bump, 0.3 mrad here)
        let e = back.inverse() * truth;
        assert!(
            e.translation.vector.norm() < 1e-6 && e.rotation.angle() < 1e-3,
            "{e:?}"
        );
        let other = flipped_about_support(&m, &truth, &table, 0.7);
        assert!((other * m.centroid - truth * m.centroid).norm() < 1e-12);
        assert!(((other * Vector3::z()).dot(&(truth * Vector3::z())) + 1.0).abs() < 1e-9);
        // twelve flips of the turned-over start are compared, and none is kept over
        // the truth's own start
        let vc = resolve_in_views(
            &m,
            &views,
            &NoIcp,
            &[truth],
            &MoreStarts {
                axes: &axes,
                flips: 12,
                yaws: 4,
                unrefined_starts: true,
            },
            Some(&table),
        )
        .unwrap();
        // the yaw by π is the π turn about the vertical principal axis: tried once
        assert_eq!(vc.considered.len(), 1 + 3 + 12 + 3 - 1 + 1);
        assert_eq!(vc.kept, 0);
        // a right start is kept
        let vc = resolve_in_views(
            &m,
            &views,
            &NoIcp,
            &[truth],
            &MoreStarts {
                axes: &axes,
                flips: 0,
                yaws: 0,
                unrefined_starts: false,
            },
            None,
        )
        .unwrap();
        assert_eq!((vc.kept, vc.detection.transform), (0, truth));
        // bad input
        assert!(
            resolve_in_views(
                &m,
                &[],
                &NoIcp,
                &[truth],
                &MoreStarts {
                    axes: &axes,
                    flips: 0,
                    yaws: 0,
                    unrefined_starts: false,
                },
                None
            )
            .is_err()
        );
        assert!(
            resolve_in_views(
                &m,
                &views,
                &NoIcp,
                &[],
                &MoreStarts {
                    axes: &axes,
                    flips: 0,
                    yaws: 0,
                    unrefined_starts: false,
                },
                None
            )
            .is_err()
        );
        // an aligner that spoils every pose by 3 mm: only the start kept as given
        // (`unrefined_starts`) stays at the truth
        struct Spoil;
        impl Align for Spoil {
            fn align(
                &self,
                _: &[Point3<f64>],
                _: &[Point3<f64>],
                initial: &Isometry3<f64>,
            ) -> crate::registration::AlignResult {
                crate::registration::AlignResult {
                    transform: Isometry3::translation(0.003, 0.0, 0.0) * initial,
                    converged: true,
                }
            }
        }
        for keep in [true, false] {
            let more = MoreStarts {
                axes: &axes,
                flips: 0,
                yaws: 0,
                unrefined_starts: keep,
            };
            let vc = resolve_in_views(&m, &views, &Spoil, &[truth], &more, None).unwrap();
            assert_eq!(vc.considered.len(), 4 + usize::from(keep));
            let at_truth = vc.detection.transform == truth;
            assert_eq!(at_truth, keep, "{keep} {:?}", vc.detection.transform);
        }
        let r = SceneRegions::new(&v1, 0.01, 10).unwrap();
        assert_eq!(r.regions.len(), 1);
        assert_eq!(r.claimed(&m, &v1, &truth), Some(0));
        assert!(SceneRegions::new(&v1, 0.0, 10).is_err());
    }

    #[test]
    fn a_second_view_undoes_a_swap_the_first_view_prefers() {
        let d = DetectionParams {
            min_fit_ratio: 0.5,
            ..Default::default()
        };
        // model 0: the slab with a bump on its +x end; model 1: the plain slab. Seen
        // from the -x side they look alike; the +x side shows the bump.
        let (a, b) = (end_bumped_slab(), slab(|_, _| 0.0, |_, _| 0.0));
        let models = [
            ModelFeatures::new(&a, &d).unwrap(),
            ModelFeatures::new(&b, &d).unwrap(),
        ];
        let at = |x: f64| Isometry3::translation(x, 0.0, 0.0);
        let (p0, p1) = (at(-0.06), at(0.06));
        let view = |vp: Point3<f64>| {
            let mut scene = Vec::new();
            for (pts, t) in [(&a, &p0), (&b, &p1)] {
                let posed: Vec<Point3<f64>> = pts.iter().map(|q| t * q).collect();
                let (_, front) = visibility_check(pts, t, &posed, &vp, 0.004, 0.0025);
                scene.extend(front.iter().map(|&i| posed[i]));
            }
            SceneDescription::for_verification(&scene, &vp, &d).unwrap()
        };
        let (v1, v2) = (
            view(Point3::new(-0.45, 0.0, 0.35)),
            view(Point3::new(0.45, 0.0, 0.35)),
        );
        let (r1, r2) = (
            SceneRegions::new(&v1, 0.01, 30).unwrap(),
            SceneRegions::new(&v2, 0.01, 30).unwrap(),
        );
        assert_eq!((r1.regions.len(), r2.regions.len()), (2, 2));
        // the four candidates of the two models at the two stones, scored in view 1
        // as detect_all_joint scores them; the swapped pair gets 0.01 more, so that
        // the first view alone chooses the swap
        let cand = |m: usize, t: &Isometry3<f64>, bonus: f64| {
            let det = verify_in_scene(&models[m], &v1, t, 0);
            let (region, n) = claimed_region(&models[m], &v1, t, &r1.labels, 2).unwrap();
            JointCandidate {
                model: m,
                score: n as f64 / r1.regions[region].len() as f64 + det.fit_ratio + bonus,
                detection: det,
                region,
                turned: None,
                turn_score: 0.0,
                considered: Vec::new(),
            }
        };
        let candidates = vec![
            cand(0, &p0, 0.0),
            cand(0, &p1, 0.01),
            cand(1, &p0, 0.01),
            cand(1, &p1, 0.0),
        ];
        assert_ne!(candidates[0].region, candidates[1].region);
        let right = candidates[0].score + candidates[3].score;
        let swap = candidates[1].score + candidates[2].score;
        // view 1 alone can hardly tell them apart (the bonus aside)
        assert!((swap - 0.02 - right).abs() < 0.02, "{swap} {right}");
        let triples: Vec<_> = candidates
            .iter()
            .map(|c| (c.model, c.region, c.score))
            .collect();
        let (first, _) = assign_one_to_one(&triples, 2);
        assert_eq!(first, vec![Some(1), Some(2)], "view 1 chooses the swap");
        let joint = JointDetections {
            chosen: first.clone(),
            candidates,
            regions: r1.regions.clone(),
            total_score: swap,
            independent: first,
        };
        let va = assign_in_views(&models, &joint, &[(&v2, &r2)], None).unwrap();
        assert_eq!(va.chosen, vec![Some(0), Some(3)], "{:?}", va.extra_scores);
        assert!(
            va.extra_scores[0] > va.extra_scores[1] + 0.1,
            "{:?}",
            va.extra_scores
        );
        assert!(
            va.extra_scores[3] > va.extra_scores[2] + 0.1,
            "{:?}",
            va.extra_scores
        );
        // the plain model alone, its own stone against the bumped stone (whose model
        // was not found): view 1 prefers the bumped stone, view 2 does not
        let mut plain_only = joint.clone();
        plain_only.candidates.retain(|c| c.model == 1);
        let only: Vec<_> = plain_only
            .candidates
            .iter()
            .map(|c| (c.model, c.region, c.score))
            .collect();
        assert_eq!(assign_one_to_one(&only, 2).0, vec![None, Some(0)]);
        let va = assign_in_views(&models, &plain_only, &[(&v2, &r2)], None).unwrap();
        assert_eq!(va.chosen, vec![None, Some(1)], "{:?}", va.extra_scores);
        // a floor on the second view's score: the plain model on the bumped stone alone
        // is kept below its score and dropped above it; the right pair stays
        let mut wrong_only = plain_only.clone();
        wrong_only.candidates.truncate(1);
        assert_eq!(wrong_only.candidates[0].region, joint.candidates[0].region);
        let va = assign_in_views(&models, &wrong_only, &[(&v2, &r2)], None).unwrap();
        assert_eq!(va.chosen, vec![None, Some(0)]);
        let wrong = va.extra_scores[0];
        let below = assign_in_views_above(
            &models,
            &wrong_only,
            &[(&v2, &r2)],
            None,
            Some(wrong - 0.05),
        )
        .unwrap();
        assert_eq!(below.chosen, vec![None, Some(0)]);
        let above = assign_in_views_above(
            &models,
            &wrong_only,
            &[(&v2, &r2)],
            None,
            Some(wrong + 0.05),
        )
        .unwrap();
        assert_eq!(above.chosen, vec![None, None]);
        assert_eq!(above.extra_scores.len(), 1);
        let full = assign_in_views(&models, &joint, &[(&v2, &r2)], None).unwrap();
        let floor = full.extra_scores[0].min(full.extra_scores[3]) - 0.05;
        assert!(floor > wrong, "{:?} {wrong}", full.extra_scores);
        let va = assign_in_views_above(&models, &joint, &[(&v2, &r2)], None, Some(floor)).unwrap();
        assert_eq!(va.chosen, vec![Some(0), Some(3)]);
        assert!(
            assign_in_views_above(&models, &joint, &[(&v2, &r2)], None, Some(f64::NAN)).is_err()
        );
        // no extra view: the first view's choice
        let va = assign_in_views(&models, &joint, &[], None).unwrap();
        assert_eq!(va.chosen, vec![Some(1), Some(2)]);
        // a candidate of a model that is not given is an error
        assert!(assign_in_views(&models[..1], &joint, &[(&v2, &r2)], None).is_err());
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
