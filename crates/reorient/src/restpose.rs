//! Quasi-static rest poses of a rigid object on flat ground.
//!
//! A convex body on a horizontal plane rests on a face of its convex hull. The pose is
//! (quasi-statically) stable when the vertical through the centre of mass meets the face
//! inside its polygon; how far it can be tipped before it rolls over an edge is the
//! *tipping angle* `atan(d / h)`, with `d` the distance from the projected centre of mass
//! to the nearest polygon edge and `h` the height of the centre of mass above the face.
//! The rotation about the vertical (yaw) is free.
//!
//! The intermediate pose search ([`crate::find_intermediate_pose_ranked`]) orders these
//! poses by the desired grasp's approach tilt and releases the object already resting on
//! the face; the physics simulation then confirms (or refutes) that it stays there.

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::shape::ConvexPolyhedron;

use crate::convert::{g2p, g2v, p2g};
use crate::error::ReorientError;
use crate::model::ObjectModel;

/// One face of the object's convex hull, as a resting pose on flat ground.
#[derive(Debug, Clone, PartialEq)]
pub struct RestPose {
    /// Outward unit normal of the face in the object frame (points straight down, −z, in
    /// the world when the object rests on this face).
    pub normal: Unit<Vector3<f64>>,
    /// A rotation (object → world) that puts the face down; any further rotation about
    /// world z gives the same rest pose.
    pub rotation: UnitQuaternion<f64>,
    /// Height of the centre of mass above the face plane (m).
    pub com_height: f64,
    /// Signed distance of the projected centre of mass to the nearest edge of the face
    /// polygon (m): positive inside (stable), negative outside (the object rolls off).
    pub margin: f64,
    /// `atan2(margin, com_height)` (rad): the tilt that tips the object over its nearest
    /// edge; negative for unstable faces.
    pub tipping_angle: f64,
    /// The face polygon (object frame), in order around the normal.
    pub polygon: Vec<Point3<f64>>,
}

impl RestPose {
    /// True if the centre of mass projects strictly inside the face.
    pub fn is_stable(&self) -> bool {
        self.margin > 0.0
    }

    /// Angle (rad) between `direction` (object frame, e.g. a grasp's approach) and the world
    /// vertical pointing down, when the object rests on this face (independent of yaw).
    pub fn tilt_from_down(&self, direction: &Vector3<f64>) -> f64 {
        let n = direction.norm();
        if n < 1e-12 {
            return std::f64::consts::PI;
        }
        (direction.dot(&self.normal) / n).clamp(-1.0, 1.0).acos()
    }
}

/// Every face of the convex hull of `points` (coplanar triangles merged) as a rest pose for
/// a body with centre of mass `com`, stable or not, in parry's face order.
///
/// # Errors
/// [`ReorientError::BadMesh`] if a point is not finite or the points span no volume;
/// [`ReorientError::NonFinite`] for a non-finite `com`.
///
/// # Examples
/// ```
/// use nalgebra::{Point3, Vector3};
/// use reorient::restpose::hull_rest_poses;
/// let (v, _) = reorient::synthetic::cuboid(Vector3::new(0.5, 0.3, 0.2));
/// let poses = hull_rest_poses(&v, &Point3::origin())?;
/// assert_eq!(poses.len(), 6);
/// assert!(poses.iter().all(|p| p.is_stable()));
/// # Ok::<(), reorient::ReorientError>(())
/// ```
pub fn hull_rest_poses(
    points: &[Point3<f64>],
    com: &Point3<f64>,
) -> Result<Vec<RestPose>, ReorientError> {
    if !com.coords.iter().all(|c| c.is_finite()) {
        return Err(ReorientError::NonFinite("centre of mass"));
    }
    if points
        .iter()
        .any(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(ReorientError::BadMesh(
            "rest poses: a hull point is not finite".into(),
        ));
    }
    if !spans_volume(points) {
        return Err(ReorientError::BadMesh(
            "rest poses: the points span no volume".into(),
        ));
    }
    let g: Vec<_> = points.iter().map(p2g).collect();
    let hull = ConvexPolyhedron::from_convex_hull(&g).ok_or_else(|| {
        ReorientError::BadMesh("rest poses: the points have no 3-D convex hull".into())
    })?;
    Ok(poses_of(&hull, com))
}

/// True if the points are not all (nearly) coplanar.
fn spans_volume(points: &[Point3<f64>]) -> bool {
    let Some(p0) = points.first() else {
        return false;
    };
    let far = |f: &dyn Fn(&Point3<f64>) -> f64| {
        points
            .iter()
            .map(|p| (f(p), p))
            .max_by(|a, b| a.0.total_cmp(&b.0))
    };
    let Some((d1, p1)) = far(&|p| (p - p0).norm()) else {
        return false;
    };
    if d1 < 1e-9 {
        return false;
    }
    let e = (p1 - p0) / d1;
    let Some((d2, p2)) = far(&|p| (p - p0 - e * (p - p0).dot(&e)).norm()) else {
        return false;
    };
    if d2 < 1e-9 * d1.max(1.0) {
        return false;
    }
    let n = e.cross(&(p2 - p0)).normalize();
    far(&|p| (p - p0).dot(&n).abs()).is_some_and(|(d3, _)| d3 > 1e-9 * d1.max(1.0))
}

/// The stable rest poses of `model` on flat ground (faces of the mesh's convex hull whose
/// polygon contains the projected centre of mass), largest tipping angle first.
///
/// # Errors
/// As [`hull_rest_poses`] (cannot happen for a validated model).
///
/// # Examples
/// ```
/// use nalgebra::Vector3;
/// use reorient::*;
/// let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.3, 0.2));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull)?;
/// let poses = restpose::rest_poses(&m)?;
/// // lying on a large ±z face is the most stable: tipping angle atan(0.3 / 0.2)
/// assert!((poses[0].tipping_angle - (0.3f64 / 0.2).atan()).abs() < 1e-9);
/// # Ok::<(), ReorientError>(())
/// ```
pub fn rest_poses(model: &ObjectModel) -> Result<Vec<RestPose>, ReorientError> {
    let mut all = match model.query_hull() {
        Some(h) => poses_of(h, &model.com()),
        None => hull_rest_poses(model.hull_points(), &model.com())?,
    };
    all.retain(RestPose::is_stable);
    all.sort_by(|a, b| b.tipping_angle.total_cmp(&a.tipping_angle));
    Ok(all)
}

fn poses_of(hull: &ConvexPolyhedron, com: &Point3<f64>) -> Vec<RestPose> {
    let pts = hull.points();
    let adj = hull.vertices_adj_to_face();
    let mut out = Vec::with_capacity(hull.faces().len());
    for f in hull.faces() {
        let n = g2v(f.normal);
        let Some(normal) = Unit::try_new(n, 1e-12) else {
            continue;
        };
        let first = f.first_vertex_or_edge as usize;
        let count = f.num_vertices_or_edges as usize;
        let poly: Vec<Point3<f64>> = adj[first..first + count]
            .iter()
            .map(|&i| g2p(pts[i as usize]))
            .collect();
        if poly.len() < 3 {
            continue;
        }
        if let Some(p) = face_pose(normal, poly, com) {
            out.push(p);
        }
    }
    out
}

/// Rest pose on the face with outward `normal` and polygon `poly` (any order).
fn face_pose(
    normal: Unit<Vector3<f64>>,
    mut poly: Vec<Point3<f64>>,
    com: &Point3<f64>,
) -> Option<RestPose> {
    let n = normal.into_inner();
    // in-plane basis
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = n.cross(&helper).normalize();
    let v = n.cross(&u);
    let centre = poly.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / poly.len() as f64;
    // order the (convex) polygon by angle around its centroid, counter-clockwise in (u, v)
    poly.sort_by(|a, b| {
        let (da, db) = (a.coords - centre, b.coords - centre);
        da.dot(&v)
            .atan2(da.dot(&u))
            .total_cmp(&db.dot(&v).atan2(db.dot(&u)))
    });
    let to2 = |p: &Vector3<f64>| (p.dot(&u), p.dot(&v));
    let (cx, cy) = to2(&com.coords);
    let plane = poly.iter().map(|p| p.coords.dot(&n)).sum::<f64>() / poly.len() as f64;
    let com_height = plane - com.coords.dot(&n);
    let mut margin = f64::INFINITY;
    for i in 0..poly.len() {
        let (ax, ay) = to2(&poly[i].coords);
        let (bx, by) = to2(&poly[(i + 1) % poly.len()].coords);
        let (ex, ey) = (bx - ax, by - ay);
        let len = ex.hypot(ey);
        if len < 1e-12 {
            continue;
        }
        // counter-clockwise polygon: the inside is to the left of each edge
        let d = (ex * (cy - ay) - ey * (cx - ax)) / len;
        margin = margin.min(d);
    }
    if !margin.is_finite() {
        return None;
    }
    let rotation = UnitQuaternion::rotation_between(&n, &-Vector3::z()).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    Some(RestPose {
        normal,
        rotation,
        com_height,
        margin,
        tipping_angle: margin.atan2(com_height),
        polygon: poly,
    })
}

/// The cross-section of a flipping bed ([`crate::FlipBed`]) as a straight groove for rest
/// poses: flat bottom `depth` below the site ground, flanks rising at `flank_angle`; the
/// groove is treated as infinitely long and its flank planes as unbounded (the rims and the
/// trench ends are left to the physics simulation that confirms each pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Groove {
    /// Groove frame in the world: origin on the centre line at site-ground height, y along
    /// the axis, z up (as [`crate::FlipBed::t_world_bed`]).
    pub t_world_groove: Isometry3<f64>,
    /// Depth of the bottom below the origin (m).
    pub depth: f64,
    /// Width of the flat bottom (m).
    pub bottom_width: f64,
    /// Slope of the flanks from the horizontal (rad).
    pub flank_angle: f64,
}

impl Groove {
    /// The groove of a flipping bed.
    pub fn of_bed(bed: &crate::FlipBed, t_world_base: &Isometry3<f64>, ground_height: f64) -> Self {
        Self {
            t_world_groove: bed.t_world_bed(t_world_base, ground_height),
            depth: bed.depth,
            bottom_width: bed.bottom_width,
            flank_angle: bed.flank_angle,
        }
    }

    /// Lowest position of a body whose hull points relative to its centre of mass are `w`
    /// (groove frame): the centre of mass (x across, z up) resting on the bottom and/or both
    /// flanks.
    fn lowest(&self, w: &[Vector3<f64>]) -> (f64, f64) {
        let (s, c) = self.flank_angle.sin_cos();
        let b = 0.5 * self.bottom_width;
        let e = -b * s - self.depth * c;
        let (mut min_z, mut min_r, mut min_l) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        for p in w {
            min_z = min_z.min(p.z);
            min_r = min_r.min(-s * p.x + c * p.z);
            min_l = min_l.min(s * p.x + c * p.z);
        }
        let (r_b, r_r, r_l) = (-self.depth - min_z, e - min_r, e - min_l);
        let z_apex = (r_r + r_l) / (2.0 * c);
        let x = (r_l - r_r) / (2.0 * s);
        (x, z_apex.max(r_b))
    }
}

/// A quasi-static rest pose in a [`Groove`]: a local minimum of the centre of mass height
/// over orientations, each orientation placed at its lowest position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrooveRest {
    /// The resting pose in the world (touching, no gap).
    pub t_world_object: Isometry3<f64>,
    /// Height of the centre of mass above the groove bottom (m).
    pub com_height: f64,
    /// Smallest rise of the centre of mass (m) when the object is turned by 3° about any of
    /// 13 axes: a stability margin (larger = a deeper well).
    pub well_depth: f64,
}

/// Rest poses of `model` in `groove`, found by quasi-static descent of the centre of mass
/// height (pattern search over small rotations about 13 axes, the object kept at its lowest
/// position in the groove) from each start orientation (object → world); duplicates (< 3°
/// apart) are merged and poses that are not strict local minima dropped. Lowest first.
///
/// # Examples
/// ```
/// use nalgebra::{Isometry3, UnitQuaternion, Vector3};
/// use reorient::*;
/// use reorient::restpose::{Groove, groove_rest_poses};
/// let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.2, 0.15));
/// let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull)?;
/// let g = Groove { t_world_groove: Isometry3::identity(), depth: 0.4, bottom_width: 0.2,
///                  flank_angle: 30f64.to_radians() };
/// let starts = [UnitQuaternion::from_euler_angles(0.3, 0.2, 0.4)];
/// let rests = groove_rest_poses(&m, &g, &starts);
/// assert_eq!(rests.len(), 1);
/// // the long axis ends up along the groove (world y)
/// let long = rests[0].t_world_object.rotation * Vector3::x();
/// assert!(long.y.abs() > 0.99, "{long:?}");
/// # Ok::<(), ReorientError>(())
/// ```
pub fn groove_rest_poses(
    model: &ObjectModel,
    groove: &Groove,
    starts: &[UnitQuaternion<f64>],
) -> Vec<GrooveRest> {
    let c = model.com();
    let rel: Vec<Vector3<f64>> = model.hull_points().iter().map(|p| p - c).collect();
    let q_wg = groove.t_world_groove.rotation;
    let mut dirs: Vec<Unit<Vector3<f64>>> = Vec::with_capacity(13);
    for i in -1i32..=1 {
        for j in -1i32..=1 {
            for k in -1i32..=1 {
                let v = Vector3::new(i as f64, j as f64, k as f64);
                // one of each ± pair
                let first = [k, j, i].into_iter().find(|&x| x != 0);
                if first == Some(1) {
                    dirs.push(Unit::new_normalize(v));
                }
            }
        }
    }
    let mut buf = vec![Vector3::zeros(); rel.len()];
    let mut height = |r: &UnitQuaternion<f64>| {
        for (b, p) in buf.iter_mut().zip(&rel) {
            *b = r * p;
        }
        groove.lowest(&buf)
    };
    let mut found: Vec<(UnitQuaternion<f64>, f64, f64, f64)> = Vec::new();
    for s in starts {
        let mut r = q_wg.inverse() * s;
        let mut e = height(&r).1;
        let mut step = 0.1;
        let mut iters = 0;
        while step > 0.002 && iters < 400 {
            iters += 1;
            let mut best: Option<(UnitQuaternion<f64>, f64)> = None;
            for d in &dirs {
                for sign in [-1.0, 1.0] {
                    let q = UnitQuaternion::from_axis_angle(d, sign * step) * r;
                    let h = height(&q).1;
                    if h < e - 1e-9 && best.is_none_or(|b| h < b.1) {
                        best = Some((q, h));
                    }
                }
            }
            match best {
                Some((q, h)) => {
                    r = q;
                    e = h;
                }
                None => step *= 0.5,
            }
        }
        let tilt = 3f64.to_radians();
        let mut well = f64::INFINITY;
        for d in &dirs {
            for sign in [-1.0, 1.0] {
                let q = UnitQuaternion::from_axis_angle(d, sign * tilt) * r;
                well = well.min(height(&q).1 - e);
            }
        }
        if well <= 1e-6 {
            continue;
        }
        if found.iter().any(|f| f.0.angle_to(&r) < 3f64.to_radians()) {
            continue;
        }
        let x = height(&r).0;
        found.push((r, x, e, well));
    }
    found.sort_by(|a, b| a.2.total_cmp(&b.2));
    found
        .into_iter()
        .map(|(r, x, z, well)| {
            let com_g = Vector3::new(x, 0.0, z);
            let t_g_o = Isometry3::from_parts(Translation3::from(com_g - r * c.coords), r);
            GrooveRest {
                t_world_object: groove.t_world_groove * t_g_o,
                com_height: z + groove.depth,
                well_depth: well,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::CollisionApprox;
    use crate::synthetic;
    use nalgebra::Isometry3;

    #[test]
    fn box_has_six_stable_faces_with_analytic_tipping_angles() {
        let h = Vector3::new(0.5, 0.3, 0.2);
        let (v, t) = synthetic::cuboid(h);
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let poses = rest_poses(&m).unwrap();
        assert_eq!(poses.len(), 6);
        for p in &poses {
            // the face normal is a signed axis; height = half-extent along it, margin = the
            // smaller half-extent of the face
            let axis = (0..3).max_by(|&i, &j| p.normal[i].abs().total_cmp(&p.normal[j].abs()));
            let i = axis.unwrap();
            assert!((p.normal[i].abs() - 1.0).abs() < 1e-9);
            let others: Vec<f64> = (0..3).filter(|&j| j != i).map(|j| h[j]).collect();
            assert!((p.com_height - h[i]).abs() < 1e-9, "{p:?}");
            assert!((p.margin - others[0].min(others[1])).abs() < 1e-9, "{p:?}");
            assert_eq!(p.polygon.len(), 4);
            // the rotation puts the face down
            assert!((p.rotation * p.normal.into_inner() + Vector3::z()).norm() < 1e-9);
        }
        // sorted by tipping angle: the ±z faces (atan(0.3/0.2)) first, the ±x faces last
        assert!(poses[0].normal.z.abs() > 0.99 && poses[1].normal.z.abs() > 0.99);
        assert!(poses[4].normal.x.abs() > 0.99 && poses[5].normal.x.abs() > 0.99);
        assert!((poses[5].tipping_angle - (0.2f64 / 0.5).atan()).abs() < 1e-9);
    }

    /// An obtuse triangular prism: its two ends and two of its three side faces are stable,
    /// the side under the obtuse overhang is not.
    #[test]
    fn obtuse_prism_has_one_unstable_side() {
        let tri = [(0.0, 0.0), (1.0, 0.0), (3.0, 1.0)];
        let (cx, cy) = ((0.0 + 1.0 + 3.0) / 3.0, 1.0 / 3.0);
        let mut v = Vec::new();
        for z in [-0.25, 0.25] {
            for (x, y) in tri {
                v.push(Point3::new(x - cx, y - cy, z));
            }
        }
        let t = vec![
            [0, 2, 1],
            [3, 4, 5],
            [0, 1, 4],
            [0, 4, 3],
            [1, 2, 5],
            [1, 5, 4],
            [2, 0, 3],
            [2, 3, 5],
        ];
        let m = ObjectModel::new(v.clone(), t, 2000.0, CollisionApprox::ConvexHull).unwrap();
        assert!(m.com().coords.norm() < 1e-9, "{:?}", m.com());
        let all = hull_rest_poses(&v, &m.com()).unwrap();
        assert_eq!(all.len(), 5);
        let stable = rest_poses(&m).unwrap();
        assert_eq!(stable.len(), 4);
        // the side y = 0 (outward normal -y): the centroid x = 4/3 lies beyond its edge at
        // x = 1, by 1/3
        let bottom = all.iter().find(|p| p.normal.y < -0.99).unwrap();
        assert!(!bottom.is_stable());
        assert!((bottom.margin + 1.0 / 3.0).abs() < 1e-9, "{bottom:?}");
        assert!((bottom.com_height - 1.0 / 3.0).abs() < 1e-9);
        // an end face: the margin is the centroid's distance to the nearest triangle side
        // (the long side (0,0)-(3,1)), the height half the length
        let end = all.iter().find(|p| p.normal.z > 0.99).unwrap();
        let d_long = (1.0 * cx - 3.0 * cy).abs() / 10f64.sqrt();
        let d = d_long.min(cy);
        assert!((end.margin - d).abs() < 1e-9, "{} vs {d}", end.margin);
        assert!((end.tipping_angle - d.atan2(0.25)).abs() < 1e-9);
        // every stable side pose settles on that side in the physics simulation
        for p in stable.iter().filter(|p| p.normal.z.abs() < 0.5) {
            let r = Isometry3::from_parts(nalgebra::Translation3::identity(), p.rotation);
            let start = Isometry3::from_parts(
                nalgebra::Translation3::new(0.0, 0.0, 0.005 - m.lowest_height(&r)),
                p.rotation,
            );
            let s = crate::settle::settle(&m, &Default::default(), &start, &Default::default())
                .unwrap();
            assert!(s.settled);
            let down = s.t_world_object.rotation * p.normal.into_inner();
            assert!(down.z < -0.999, "{down:?}");
        }
    }

    /// A box in the default bed's groove comes to rest with its long axis along the trench,
    /// and rapier, released 5 mm above that pose into the real bed solid, leaves it there.
    #[test]
    fn groove_rest_pose_of_a_box_is_confirmed_by_rapier() {
        let (v, t) = synthetic::cuboid(Vector3::new(0.5, 0.25, 0.2));
        let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
        let bed = crate::FlipBed::default();
        let base = Isometry3::identity();
        let g = Groove::of_bed(&bed, &base, 0.0);
        let starts = [
            UnitQuaternion::from_euler_angles(0.3, 0.2, 0.4),
            UnitQuaternion::from_euler_angles(1.2, -0.4, 2.0),
        ];
        let rests = groove_rest_poses(&m, &g, &starts);
        assert!(!rests.is_empty());
        let axis = bed.axis_world(&base);
        let ground = crate::Ground::Solid(bed.solid_world(&base, 0.0));
        for r in &rests {
            let long = r.t_world_object.rotation * Vector3::x();
            assert!(long.dot(&axis).abs() > 0.99, "{long:?}");
            assert!(r.well_depth > 0.0 && r.com_height > 0.19);
            let start = nalgebra::Translation3::new(0.0, 0.0, 0.005) * r.t_world_object;
            let s = crate::settle::settle(&m, &ground, &start, &Default::default()).unwrap();
            assert!(s.settled);
            let moved = s
                .t_world_object
                .rotation
                .angle_to(&r.t_world_object.rotation);
            assert!(moved < 3f64.to_radians(), "moved {moved}");
            let dc = s.t_world_object * m.com() - r.t_world_object * m.com();
            assert!(dc.norm() < 0.03, "{dc:?}");
        }
    }

    #[test]
    fn tilt_of_a_direction() {
        let (v, _) = synthetic::cuboid(Vector3::new(0.5, 0.3, 0.2));
        let poses = hull_rest_poses(&v, &Point3::origin()).unwrap();
        let bottom = poses.iter().find(|p| p.normal.z < -0.99).unwrap();
        assert!(bottom.tilt_from_down(&-Vector3::z()) < 1e-9);
        assert!((bottom.tilt_from_down(&Vector3::x()) - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(hull_rest_poses(&v[..3], &Point3::origin()).is_err());
        assert!(hull_rest_poses(&v, &Point3::new(f64::NAN, 0.0, 0.0)).is_err());
    }
}
