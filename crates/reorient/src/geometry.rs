//! Polyhedral gripper queries against planes and the object mesh (object frame).

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use parry3d_f64::math::Pose;
use parry3d_f64::query::{self, PointQuery, ShapeCastOptions};
use parry3d_f64::shape::ConvexPolyhedron;

use crate::convert::{g2p, iso2g, p2g, v2g};
use crate::model::{GripperGeometry, ObjectModel, Plane};

/// What the moving gripper touched first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FirstContact {
    /// The object mesh.
    Object,
    /// The ground plane with this index in the list given.
    Plane(usize),
    /// Nothing within the travel limit.
    Nothing,
}

/// Convex polyhedra of the gripper at one opening, in the TCP frame, with their owner
/// (`None` = palm, `Some(i)` = jaw i).
pub(crate) struct GripperShapes {
    pub parts: Vec<(ConvexPolyhedron, Vec<Point3<f64>>)>,
    pub owner: Vec<Option<usize>>,
}

impl GripperShapes {
    pub fn new(g: &GripperGeometry, opening: f64) -> Option<Self> {
        let mut parts = Vec::new();
        let mut owner = Vec::new();
        for (o, v) in g.polyhedra(opening) {
            let gv: Vec<_> = v.iter().map(p2g).collect();
            parts.push((ConvexPolyhedron::from_convex_hull(&gv)?, v));
            owner.push(o);
        }
        Some(Self { parts, owner })
    }
    pub fn jaws_only(g: &GripperGeometry, opening: f64) -> Option<Self> {
        let s = Self::new(g, opening)?;
        let (parts, owner) = s
            .parts
            .into_iter()
            .zip(s.owner)
            .filter(|(_, o)| o.is_some())
            .unzip();
        Some(Self { parts, owner })
    }
}

/// Smallest signed distance of any gripper vertex to any of the planes.
pub(crate) fn plane_clearance(
    shapes: &GripperShapes,
    t_object_tcp: &Isometry3<f64>,
    planes: &[Plane],
) -> f64 {
    let mut m = f64::INFINITY;
    for (_, v) in &shapes.parts {
        for p in v {
            let q = t_object_tcp * p;
            for pl in planes {
                m = m.min(pl.signed_distance(&q));
            }
        }
    }
    m
}

/// Distance from the gripper to the object (0 if touching or overlapping); `None` if any
/// part penetrates the object (surface crossing or a vertex inside the closed mesh).
pub(crate) fn object_distance(
    shapes: &GripperShapes,
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
) -> Option<f64> {
    let pose = iso2g(t_object_tcp);
    let mesh = object.query_mesh();
    let mut m = f64::INFINITY;
    for (poly, verts) in &shapes.parts {
        let d = query::distance(&pose, poly, &Pose::IDENTITY, mesh)
            .ok()?
            .distance;
        if d <= 0.0 {
            return None;
        }
        // a part entirely inside the mesh has positive surface distance: catch it
        if let Some(p) = verts.first()
            && mesh.contains_local_point(p2g(&(t_object_tcp * p)))
        {
            return None;
        }
        m = m.min(d);
    }
    Some(m)
}

/// Per-part distance (in the order of `shapes`) to the object with witness
/// points on the object (object frame). Overlapping parts give distance 0.
pub(crate) fn part_distances(
    shapes: &GripperShapes,
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
) -> Vec<(f64, Option<Point3<f64>>)> {
    let pose = iso2g(t_object_tcp);
    let mesh = object.query_mesh();
    shapes
        .parts
        .iter()
        .map(
            |(poly, _)| match query::closest_points(&pose, poly, &Pose::IDENTITY, mesh, 1e3) {
                Ok(query::ClosestPoints::WithinMargin(_, b)) => {
                    let d = query::distance(&pose, poly, &Pose::IDENTITY, mesh)
                        .map(|d| d.distance)
                        .unwrap_or(f64::INFINITY);
                    (d, Some(g2p(b)))
                }
                Ok(query::ClosestPoints::Intersecting) => (0.0, None),
                _ => (f64::INFINITY, None),
            },
        )
        .collect()
}

/// Moves the gripper from `t_object_tcp` along its own `z` axis by up to `max_travel` and
/// returns the travel at first contact (within `clearance`) and what was hit.
pub(crate) fn slide_until_contact(
    shapes: &GripperShapes,
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
    planes: &[Plane],
    clearance: f64,
    max_travel: f64,
) -> (f64, FirstContact) {
    let dir: Vector3<f64> = t_object_tcp.rotation * Vector3::z();
    let mut best = (max_travel, FirstContact::Nothing);
    for (pi, pl) in planes.iter().enumerate() {
        let rate = pl.normal.dot(&dir);
        if rate >= -1e-12 {
            continue;
        }
        for (_, v) in &shapes.parts {
            for p in v {
                let d = pl.signed_distance(&(t_object_tcp * p)) - clearance;
                let s = (d / -rate).max(0.0);
                if s < best.0 {
                    best = (s, FirstContact::Plane(pi));
                }
            }
        }
    }
    let pose = iso2g(t_object_tcp);
    let opts = ShapeCastOptions {
        max_time_of_impact: best.0,
        target_distance: clearance,
        stop_at_penetration: true,
        compute_impact_geometry_on_penetration: false,
    };
    for (poly, _) in &shapes.parts {
        if let Ok(Some(hit)) = query::cast_shapes(
            &pose,
            v2g(&dir),
            poly,
            &Pose::IDENTITY,
            v2g(&Vector3::zeros()),
            object.query_mesh(),
            opts,
        ) && hit.time_of_impact < best.0
        {
            best = (hit.time_of_impact, FirstContact::Object);
        }
    }
    best
}

/// `t_object_tcp` translated by `s` along its own approach axis.
pub(crate) fn advance(t_object_tcp: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    t_object_tcp * Translation3::new(0.0, 0.0, s)
}

/// Result of closing the jaws.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Closure {
    /// Opening at first jaw–object contact.
    pub opening: f64,
    /// Distance of each jaw to the object at that opening.
    pub jaw_gaps: [f64; 2],
    /// Closest object points to each jaw (object frame).
    pub contacts: [Option<Point3<f64>>; 2],
}

/// Why closing the jaws stopped without a usable contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CloseStop {
    /// A jaw would cross a ground plane before touching the object.
    Plane,
    /// The jaws closed to the minimum opening without touching.
    NoContact,
}

/// Closes the jaws from `open` until the first jaw is within `tol` of the object.
pub(crate) fn close_until_contact(
    g: &GripperGeometry,
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
    planes: &[Plane],
    open: f64,
    min_opening: f64,
    tol: f64,
) -> Result<Closure, CloseStop> {
    // None = free, Some(true) = object contact, Some(false) = plane contact
    let state = |q: f64| -> Option<bool> {
        let Some(s) = GripperShapes::jaws_only(g, q) else {
            return Some(false);
        };
        if plane_clearance(&s, t_object_tcp, planes) < 0.0 {
            return Some(false);
        }
        match object_distance(&s, t_object_tcp, object) {
            None => Some(true),
            Some(d) if d <= tol => Some(true),
            Some(_) => None,
        }
    };
    match state(open) {
        Some(true) => {}
        Some(false) => return Err(CloseStop::Plane),
        None => {}
    }
    let step = 0.03;
    let mut hi = open; // free (or already touching)
    let mut lo = open;
    let mut hit = state(open);
    while hit.is_none() {
        if lo <= min_opening {
            return Err(CloseStop::NoContact);
        }
        hi = lo;
        lo = (lo - step).max(min_opening);
        hit = state(lo);
    }
    if hit == Some(false) {
        return Err(CloseStop::Plane);
    }
    if lo < hi {
        for _ in 0..10 {
            let mid = 0.5 * (lo + hi);
            match state(mid) {
                None => hi = mid,
                Some(true) => lo = mid,
                Some(false) => return Err(CloseStop::Plane),
            }
        }
    }
    let q = if state(hi).is_none() { hi } else { lo };
    let s = GripperShapes::jaws_only(g, q).ok_or(CloseStop::NoContact)?;
    let d = part_distances(&s, t_object_tcp, object);
    let band = tol + 0.02;
    let mut gaps = [f64::INFINITY; 2];
    let mut closest: [Option<Point3<f64>>; 2] = [None, None];
    let mut polys: [Vec<&ConvexPolyhedron>; 2] = [Vec::new(), Vec::new()];
    for (k, o) in s.owner.iter().enumerate() {
        let Some(j) = *o else { continue };
        if d[k].0 < gaps[j] {
            gaps[j] = d[k].0;
            closest[j] = d[k].1;
        }
        polys[j].push(&s.parts[k].0);
    }
    // patch centroid, or the closest point for edge/vertex contacts between samples
    Ok(Closure {
        opening: q,
        jaw_gaps: gaps,
        contacts: [
            contact_patch(&polys[0], t_object_tcp, object, band).or(closest[0]),
            contact_patch(&polys[1], t_object_tcp, object, band).or(closest[1]),
        ],
    })
}

/// Centroid of the object's surface samples within `band` of any of the given parts.
pub(crate) fn contact_patch(
    polys: &[&ConvexPolyhedron],
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
    band: f64,
) -> Option<Point3<f64>> {
    let inv = t_object_tcp.inverse();
    let mut sum = Vector3::zeros();
    let mut n = 0usize;
    for p in object.surface_samples() {
        let q = inv * p;
        if polys
            .iter()
            .any(|poly| poly.distance_to_local_point(p2g(&q), true) <= band)
        {
            sum += p.coords;
            n += 1;
        }
    }
    (n > 0).then(|| Point3::from(sum / n as f64))
}

/// Collision status of a gripper at a pose against the object and ground planes: the
/// smallest plane clearance and the object distance (`None` = penetrating).
///
/// Everything is expressed in the object frame. Jaws may touch the object; "penetrating"
/// means deeper than zero. This is the crate's own polyhedral check; missions normally
/// use their point-cloud collision checker through [`crate::GraspCheck`].
pub fn gripper_clearance(
    gripper: &GripperGeometry,
    opening: f64,
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
    planes_in_object: &[Plane],
) -> (f64, Option<f64>) {
    match GripperShapes::new(gripper, opening) {
        Some(s) => (
            plane_clearance(&s, t_object_tcp, planes_in_object),
            object_distance(&s, t_object_tcp, object),
        ),
        None => (f64::NEG_INFINITY, None),
    }
}

/// Smallest signed distance of the gripper (at `opening`, TCP pose in the object frame) to
/// the planes: the cheap half of [`gripper_clearance`] (no mesh query), useful as a
/// prefilter in grasp checks since most infeasible grasps hit the ground.
pub fn gripper_plane_clearance(
    gripper: &GripperGeometry,
    opening: f64,
    t_object_tcp: &Isometry3<f64>,
    planes_in_object: &[Plane],
) -> f64 {
    let mut m = f64::INFINITY;
    for (_, v) in gripper.polyhedra(opening) {
        for p in &v {
            let q = t_object_tcp * p;
            for pl in planes_in_object {
                m = m.min(pl.signed_distance(&q));
            }
        }
    }
    m
}
