//! Polyhedral gripper queries against planes and the object mesh (object frame).

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use parry3d_f64::math::Pose;
use parry3d_f64::query::{self, PointQuery, ShapeCastOptions};
use parry3d_f64::shape::{ConvexPolyhedron, Shape};

use crate::bed::SolidGround;
use crate::convert::{g2p, g2v, iso2g, p2g, v2g};
use crate::model::{GripperGeometry, ObjectModel, Plane};

/// Farthest distance reported for a block of solid ground (m); clearances beyond it are
/// clamped (only "enough clearance" matters to the callers).
const FAR: f64 = 10.0;

/// Solid ground pieces in one frame (usually the object frame): half-spaces and convex
/// blocks, prebuilt for parry queries.
pub(crate) struct Obstacles {
    pub planes: Vec<Plane>,
    pub blocks: Vec<ConvexPolyhedron>,
}

impl Obstacles {
    pub fn from_planes(planes: &[Plane]) -> Self {
        Self {
            planes: planes.to_vec(),
            blocks: Vec::new(),
        }
    }

    /// `None` if a block is degenerate (no 3-D hull).
    pub fn new(ground: &SolidGround) -> Option<Self> {
        let mut blocks = Vec::with_capacity(ground.blocks.len());
        for b in &ground.blocks {
            let gv: Vec<_> = b.iter().map(p2g).collect();
            blocks.push(ConvexPolyhedron::from_convex_hull(&gv)?);
        }
        Some(Self {
            planes: ground.planes.clone(),
            blocks,
        })
    }

    /// Adds more pieces (e.g. the initial ground plane to a bed).
    pub fn with_planes(mut self, planes: &[Plane]) -> Self {
        let mut p = planes.to_vec();
        p.extend(self.planes);
        self.planes = p;
        self
    }

    /// Signed distance of a point to the solid (positive in free space).
    pub fn point_distance(&self, p: &Point3<f64>) -> f64 {
        let mut m = f64::INFINITY;
        for pl in &self.planes {
            m = m.min(pl.signed_distance(p));
        }
        let q = p2g(p);
        for b in &self.blocks {
            let proj = b.project_local_point(q, false);
            let d = (q - proj.point).length();
            m = m.min(if proj.is_inside { -d } else { d });
        }
        m
    }

    /// Signed distance between a convex polyhedron at `pose` and the blocks (negative =
    /// penetration depth), clamped to [`FAR`].
    fn block_clearance(&self, pose: &Pose, poly: &ConvexPolyhedron) -> f64 {
        let mut m = FAR;
        for b in &self.blocks {
            if let Ok(Some(c)) = query::contact(pose, poly, &Pose::IDENTITY, b, FAR) {
                m = m.min(c.dist);
            }
        }
        m
    }
}

/// What the moving gripper touched first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FirstContact {
    /// The object mesh.
    Object,
    /// The ground piece with this index in the list given (half-spaces first, then the
    /// convex blocks of a [`SolidGround`]).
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

/// Smallest signed distance of the gripper to the solid ground (planes by vertices, blocks
/// by parry contact queries).
pub(crate) fn obstacle_clearance(
    shapes: &GripperShapes,
    t_object_tcp: &Isometry3<f64>,
    obs: &Obstacles,
) -> f64 {
    let mut m = plane_clearance(shapes, t_object_tcp, &obs.planes);
    if !obs.blocks.is_empty() {
        let pose = iso2g(t_object_tcp);
        for (poly, _) in &shapes.parts {
            m = m.min(obs.block_clearance(&pose, poly));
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
    // the distance to the convex hull is a lower bound of the distance to the mesh, and a
    // part outside the hull can neither cross the surface nor lie inside the mesh: visit
    // the parts by hull distance and stop once it exceeds the smallest mesh distance found
    let mut order: Vec<(f64, usize)> = shapes
        .parts
        .iter()
        .enumerate()
        .map(|(i, (poly, _))| {
            let dh = object
                .query_hull()
                .and_then(|h| query::distance(&pose, poly, &Pose::IDENTITY, h).ok())
                .map_or(0.0, |d| d.distance);
            (dh, i)
        })
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut m = f64::INFINITY;
    for (dh, i) in order {
        if dh > 0.0 && dh >= m {
            break;
        }
        let (poly, verts) = &shapes.parts[i];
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
                // both witness points are in the object frame (the mesh's pose is identity)
                Ok(query::ClosestPoints::WithinMargin(a, b)) => ((a - b).length(), Some(g2p(b))),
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
    obs: &Obstacles,
    clearance: f64,
    max_travel: f64,
) -> (f64, FirstContact) {
    let dir: Vector3<f64> = t_object_tcp.rotation * Vector3::z();
    let mut best = (max_travel, FirstContact::Nothing);
    for (pi, pl) in obs.planes.iter().enumerate() {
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
    // time of impact of one gripper part moving along `dir` onto a fixed shape, if < `max`
    let cast = |poly: &ConvexPolyhedron, target: &dyn Shape, max: f64| {
        let opts = ShapeCastOptions {
            max_time_of_impact: max,
            ..opts
        };
        match query::cast_shapes(
            &pose,
            v2g(&dir),
            poly,
            &Pose::IDENTITY,
            v2g(&Vector3::zeros()),
            target,
            opts,
        ) {
            Ok(Some(hit)) if hit.time_of_impact < max => Some(hit.time_of_impact),
            _ => None,
        }
    };
    for (poly, _) in &shapes.parts {
        for (bi, block) in obs.blocks.iter().enumerate() {
            if let Some(t) = cast(poly, block, best.0) {
                best = (t, FirstContact::Plane(obs.planes.len() + bi));
            }
        }
    }
    for (poly, _) in &shapes.parts {
        if let Some(t) = cast(poly, object.query_mesh(), best.0) {
            best = (t, FirstContact::Object);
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
    obs: &Obstacles,
    open: f64,
    min_opening: f64,
    tol: f64,
) -> Result<Closure, CloseStop> {
    // None = free, Some(true) = object contact, Some(false) = plane contact
    let state = |q: f64| -> Option<bool> {
        let Some(s) = GripperShapes::jaws_only(g, q) else {
            return Some(false);
        };
        if obstacle_clearance(&s, t_object_tcp, obs) < 0.0 {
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

/// (session 21) The contact normal at each jaw: parry's contact query of each of the jaw's
/// parts (at `opening`) against the object mesh, within `prediction`; the part nearest the
/// object gives the jaw's normal, the object's outward normal at that contact (object frame,
/// unit). Between a separated jaw part and a mesh triangle it is the direction between the
/// closest points: the mesh face's normal where a jaw edge or corner (e.g. a tip) touches a
/// face, the jaw face's (pad's) normal where an object vertex or edge touches a pad face.
/// `None` for a jaw with no part within `prediction`.
pub(crate) fn jaw_contact_normals(
    g: &GripperGeometry,
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
    opening: f64,
    prediction: f64,
) -> [Option<Vector3<f64>>; 2] {
    let mut best: [Option<(f64, Vector3<f64>)>; 2] = [None, None];
    let Some(s) = GripperShapes::jaws_only(g, opening) else {
        return [None, None];
    };
    let pose = iso2g(t_object_tcp);
    let mesh = object.query_mesh();
    for ((poly, _), o) in s.parts.iter().zip(&s.owner) {
        let Some(j) = *o else { continue };
        let Ok(Some(c)) = query::contact(&pose, poly, &Pose::IDENTITY, mesh, prediction) else {
            continue;
        };
        let Some(n) = g2v(c.normal2).try_normalize(1e-9) else {
            continue;
        };
        if best[j].is_none_or(|(d, _)| c.dist < d) {
            best[j] = Some((c.dist, n));
        }
    }
    [best[0].map(|b| b.1), best[1].map(|b| b.1)]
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

/// [`gripper_clearance`] against a solid ground (half-spaces and convex blocks, e.g. a
/// flipping bed from [`crate::FlipBed::solid_world`]) expressed in the object frame:
/// (smallest signed distance to the ground, object distance or `None` if penetrating).
/// A degenerate block counts as a collision (`-inf`).
pub fn gripper_ground_clearance(
    gripper: &GripperGeometry,
    opening: f64,
    t_object_tcp: &Isometry3<f64>,
    object: &ObjectModel,
    ground_in_object: &SolidGround,
) -> (f64, Option<f64>) {
    let (Some(s), Some(obs)) = (
        GripperShapes::new(gripper, opening),
        Obstacles::new(ground_in_object),
    ) else {
        return (f64::NEG_INFINITY, None);
    };
    (
        obstacle_clearance(&s, t_object_tcp, &obs),
        object_distance(&s, t_object_tcp, object),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::CollisionApprox;
    use crate::synthetic;
    use proptest::prelude::*;

    /// The unpruned reference: every part against the mesh.
    fn brute_force(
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
            if d <= 0.0 || mesh.contains_local_point(p2g(&(t_object_tcp * verts[0]))) {
                return None;
            }
            m = m.min(d);
        }
        Some(m)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Pruning the gripper parts by their distance to the convex hull gives exactly the
        /// unpruned mesh distance (or the same penetration verdict).
        #[test]
        fn hull_pruned_distance_is_exact(
            seed in 0u64..50,
            p in prop::array::uniform3(-1.6f64..1.6),
            r in prop::array::uniform3(-3.2f64..3.2),
            opening in 0.05f64..0.8,
        ) {
            let (v, t) = synthetic::stone(seed, Vector3::new(0.5, 0.4, 0.3), 0.12, 80);
            let m = ObjectModel::new(v, t, 2700.0, CollisionApprox::ConvexHull).unwrap();
            let g = GripperGeometry::heap_like();
            let s = GripperShapes::new(&g, opening).unwrap();
            let t = Isometry3::new(Vector3::from(p), Vector3::from(r));
            let a = object_distance(&s, &t, &m);
            let b = brute_force(&s, &t, &m);
            match (a, b) {
                (Some(x), Some(y)) => prop_assert!((x - y).abs() < 1e-9, "{x} vs {y}"),
                (None, None) => {}
                _ => prop_assert!(false, "{a:?} vs {b:?}"),
            }
        }
    }
}
