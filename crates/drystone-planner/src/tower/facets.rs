//! Planar faces of a stone's convex hull: the faces it can rest on and offer to the next
//! stone. Coplanar hull triangles (normals within `angle_tol`, plane offsets within
//! `offset_tol`) are merged into one face; its polygon is the 2-D hull of its vertices.

use nalgebra::{Isometry3, Point2, Point3, Vector3};

use crate::convert::pt_to_glam;
use crate::mesh::StoneMesh;
use crate::support::SupportPolygon;

/// One planar face of a convex hull, in the stone's centre-of-mass frame.
#[derive(Debug, Clone, PartialEq)]
pub struct HullFace {
    /// Outward unit normal.
    pub normal: Vector3<f64>,
    /// Area (m²).
    pub area: f64,
    /// Area centroid (m).
    pub centroid: Point3<f64>,
    /// Signed distance of the CoM's projection onto the face from the face boundary (m):
    /// positive inside (the stone can rest on this face on a level plane), negative outside.
    pub com_margin: f64,
    /// Corners of the face polygon (on its plane), counter-clockwise about `normal`.
    pub polygon: Vec<Point3<f64>>,
}

/// Planar faces of the convex hull of `mesh` (origin = CoM), largest first.
pub fn hull_faces(mesh: &StoneMesh, angle_tol: f64, offset_tol: f64) -> Vec<HullFace> {
    let pts: Vec<_> = mesh.vertices.iter().map(pt_to_glam).collect();
    let (v, t) = rapier3d_f64::parry::transformation::convex_hull(&pts);
    let p: Vec<Point3<f64>> = v.iter().map(|q| Point3::new(q.x, q.y, q.z)).collect();
    let tris: Vec<(Vector3<f64>, f64, [usize; 3])> = t
        .iter()
        .filter_map(|tr| {
            let [a, b, c] = tr.map(|i| i as usize);
            let n = (p[b] - p[a]).cross(&(p[c] - p[a]));
            let area = n.norm() / 2.0;
            (area > 1e-12).then(|| (n / (2.0 * area), area, [a, b, c]))
        })
        .collect();
    let mut order: Vec<usize> = (0..tris.len()).collect();
    order.sort_by(|&i, &j| tris[j].1.total_cmp(&tris[i].1));
    let mut used = vec![false; tris.len()];
    let cos_tol = angle_tol.cos();
    let mut faces = Vec::new();
    for &seed in &order {
        if used[seed] {
            continue;
        }
        let (n0, _, [a0, ..]) = tris[seed];
        let d0 = n0.dot(&p[a0].coords);
        let mut members = Vec::new();
        for &k in &order {
            let (n, _, idx) = tris[k];
            if !used[k]
                && n.dot(&n0) >= cos_tol
                && idx
                    .iter()
                    .all(|&i| (n0.dot(&p[i].coords) - d0).abs() <= offset_tol)
            {
                used[k] = true;
                members.push(k);
            }
        }
        let area: f64 = members.iter().map(|&k| tris[k].1).sum();
        let normal = members
            .iter()
            .fold(Vector3::zeros(), |s, &k| s + tris[k].0 * tris[k].1)
            .normalize();
        let corners: Vec<Point3<f64>> = members
            .iter()
            .flat_map(|&k| tris[k].2.map(|i| p[i]))
            .collect();
        let Some(poly) = SupportPolygon::from_points(&corners, 1e-6, &normal) else {
            continue;
        };
        let com_margin = signed_margin(&poly, &Point3::origin(), &normal);
        faces.push(HullFace {
            normal,
            area,
            centroid: poly.centroid,
            com_margin,
            polygon: poly.hull,
        });
    }
    faces.sort_by(|a, b| b.area.total_cmp(&a.area));
    faces
}

/// The convex hull of `mesh` with its nearly coplanar facets (normals within `angle_tol`,
/// offsets within `offset_tol`) snapped to exact planes: the intersection of the
/// half-spaces `n_k · x ≤ max_v n_k · v` of the merged faces (so it contains the hull and
/// exceeds it by about `offset_tol` at most). Returns its vertices (with duplicates
/// possible) or `None` if the origin (CoM) is not strictly inside.
///
/// Why: rapier/parry build one contact manifold per convex pair from a single pair of
/// features, so a stone whose "flat" face is a fan of slightly non-coplanar triangles
/// touches a plane through one small triangle and rocks; a real rigid stone rests on the
/// extreme points of the whole face. With exactly planar faces parry merges them into
/// polygons and the manifold spans the face.
pub fn planar_hull(mesh: &StoneMesh, angle_tol: f64, offset_tol: f64) -> Option<Vec<Point3<f64>>> {
    let faces = hull_faces(mesh, angle_tol, offset_tol);
    let dual: Vec<_> = faces
        .iter()
        .map(|f| {
            let d = mesh
                .vertices
                .iter()
                .map(|v| f.normal.dot(&v.coords))
                .fold(f64::NEG_INFINITY, f64::max);
            (f.normal, d)
        })
        .collect();
    if dual.len() < 4 || dual.iter().any(|(_, d)| *d <= 1e-6) {
        return None;
    }
    let pts: Vec<_> = dual
        .iter()
        .map(|(n, d)| pt_to_glam(&Point3::from(n / *d)))
        .collect();
    let (dv, dt) = rapier3d_f64::parry::transformation::convex_hull(&pts);
    let find = |q: &rapier3d_f64::math::Vector| {
        pts.iter()
            .position(|p| (*p - *q).length() < 1e-12)
            .unwrap_or(0)
    };
    let idx: Vec<usize> = dv.iter().map(find).collect();
    let mut out = Vec::with_capacity(dt.len());
    for tri in &dt {
        let [a, b, c] = tri.map(|i| idx[i as usize]);
        let m = nalgebra::Matrix3::from_rows(&[
            dual[a].0.transpose(),
            dual[b].0.transpose(),
            dual[c].0.transpose(),
        ]);
        let rhs = Vector3::new(dual[a].1, dual[b].1, dual[c].1);
        if let Some(x) = m.lu().solve(&rhs)
            && x.iter().all(|c| c.is_finite())
            && x.norm() < 10.0
        {
            out.push(Point3::from(x));
        }
    }
    (out.len() >= 4).then_some(out)
}

/// Signed distance (m) of the projection of `p` along `dir` onto `poly`'s plane from the
/// polygon boundary: positive inside. `-inf` for a degenerate polygon.
pub fn signed_margin(poly: &SupportPolygon, p: &Point3<f64>, dir: &Vector3<f64>) -> f64 {
    let k = poly.hull.len();
    if k < 3 || poly.area <= 0.0 {
        return f64::NEG_INFINITY;
    }
    let denom = dir.dot(&poly.normal);
    if denom.abs() < 1e-9 {
        return f64::NEG_INFINITY;
    }
    let q = p + dir * ((poly.centroid - p).dot(&poly.normal) / denom);
    let u = (poly.hull[0] - poly.centroid).normalize();
    let w = poly.normal.cross(&u);
    let to2 = |x: &Point3<f64>| {
        let d = x - poly.centroid;
        Point2::new(d.dot(&u), d.dot(&w))
    };
    let q2 = to2(&q);
    let h: Vec<Point2<f64>> = poly.hull.iter().map(to2).collect();
    let mut m = f64::INFINITY;
    for i in 0..k {
        let (a, b) = (h[i], h[(i + 1) % k]);
        let e = b - a;
        let len = e.norm();
        if len < 1e-12 {
            continue;
        }
        // counter-clockwise hull: inside is to the left of each edge
        let s = (e.x * (q2.y - a.y) - e.y * (q2.x - a.x)) / len;
        m = m.min(s);
    }
    m
}

/// The most upward-facing large face of a posed stone: returns (area, world normal,
/// world centroid) of the face maximising `area · (n·up)` among faces whose normal is
/// within `max_tilt` of `up`.
pub fn top_face(
    faces: &[HullFace],
    pose: &Isometry3<f64>,
    up: &Vector3<f64>,
    max_tilt: f64,
) -> Option<(f64, Vector3<f64>, Point3<f64>)> {
    let c = max_tilt.cos();
    faces
        .iter()
        .filter_map(|f| {
            let n = pose.rotation * f.normal;
            let a = n.dot(up);
            (a >= c).then(|| (f.area * a, f.area, n, pose * f.centroid))
        })
        .max_by(|x, y| x.0.total_cmp(&y.0))
        .map(|(_, a, n, c)| (a, n, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_has_six_faces_with_positive_margins() {
        let m = StoneMesh::cuboid(Vector3::new(0.2, 0.1, 0.05));
        let f = hull_faces(&m, 3f64.to_radians(), 1e-4);
        assert_eq!(f.len(), 6);
        assert!((f[0].area - 0.02).abs() < 1e-9);
        assert!((f[5].area - 0.005).abs() < 1e-9);
        // the CoM projects onto the face centre: margin = half the shorter side
        assert!((f[0].com_margin - 0.05).abs() < 1e-9, "{}", f[0].com_margin);
        let top = top_face(&f, &Isometry3::identity(), &Vector3::z(), 0.3).unwrap();
        assert!((top.0 - 0.02).abs() < 1e-9);
        assert!((top.1 - Vector3::z()).norm() < 1e-9);
        assert!((top.2.z - 0.025).abs() < 1e-9);
    }

    #[test]
    fn planar_hull_of_a_bumpy_box_is_a_box() {
        // a box whose top face is split into slightly non-coplanar triangles
        let mut m = StoneMesh::cuboid(Vector3::new(0.2, 0.1, 0.05));
        for v in &mut m.vertices {
            if v.z > 0.0 && v.x > 0.0 && v.y > 0.0 {
                v.z += 2e-4;
            }
        }
        let faces = hull_faces(&m, 3f64.to_radians(), 5e-4);
        assert_eq!(faces.len(), 6, "{faces:?}");
        let v = planar_hull(&m, 3f64.to_radians(), 5e-4).unwrap();
        let top = v.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        // every top vertex lies on one plane at the raised corner's height (or its hull)
        let n_top = v.iter().filter(|p| p.z > 0.02).count();
        assert!(n_top >= 4);
        assert!(
            v.iter()
                .filter(|p| p.z > 0.02)
                .all(|p| (p.z - top).abs() < 3e-4)
        );
        assert!(
            v.iter()
                .all(|p| p.x.abs() < 0.1 + 1e-6 && p.y.abs() < 0.05 + 1e-6)
        );
    }

    #[test]
    fn margin_sign() {
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.1, 0.1, 0.0),
            Point3::new(0.0, 0.1, 0.0),
        ];
        let s = SupportPolygon::from_points(&pts, 1e-6, &Vector3::z()).unwrap();
        let d = -Vector3::z();
        assert!((signed_margin(&s, &Point3::new(0.05, 0.02, 1.0), &d) - 0.02).abs() < 1e-12);
        assert!((signed_margin(&s, &Point3::new(0.13, 0.05, 1.0), &d) + 0.03).abs() < 1e-12);
    }
}
