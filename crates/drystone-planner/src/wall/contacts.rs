//! Contact sets for the equilibrium check from the geometry of the simulated shapes
//! (session 6), instead of rapier's contact manifolds.
//!
//! rapier keeps one manifold per pair of convex shapes, built from one pair of features:
//! a stone resting on three corners of different facets, or on a face whose support
//! polygon parry truncates, gets a manifold that is a line or a point, and the limit
//! analysis cannot balance the stone on it (margin −2 for a single boulder lying still on
//! flat ground). Here the contact set of two convex polyhedra is built from their faces:
//!
//! - **face on face**: for every pair of nearly anti-parallel faces (within
//!   [`FACE_ANGLE`]) the polygon of one face projected onto the other is clipped against
//!   it (Sutherland–Hodgman, both convex); the corners of the clipped polygon whose gap
//!   between the two planes is within `[-pen, gap]` are contacts with the lower face's
//!   normal;
//! - **corner on face**: every corner of one body whose signed distance to the other
//!   (largest plane distance) is within `[-pen, gap]` and that projects into the face
//!   attaining it is a contact with that face's normal;
//! - **terrain**: corners of the stone within `[-pen, gap]` of the elevation map (along
//!   its normal) and map nodes under the stone within `[-pen, gap]` of the stone's
//!   surface.
//!
//! Each pair's contact set is reduced to the corners of its 2-D convex hull (in the plane
//! normal to the mean contact normal) when it has more than [`MAX_PAIR_POINTS`] points:
//! for a planar contact every admissible force distribution is a combination of forces
//! at the hull corners.

use nalgebra::{Isometry3, Point2, Point3, Vector2, Vector3};

use super::maps::ElevationMap;
use crate::convert::vec_from_glam;
use crate::equilibrium::{Contact, ContactBody};
use crate::physics::PhysStone;

/// Two faces whose outward normals are within this angle of anti-parallel are clipped
/// against each other (rad; 10°).
pub(crate) const FACE_ANGLE: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// Deepest accepted interpenetration of two contacting shapes (m): rapier's soft
/// contacts let a resting boulder sink a few millimetres.
pub(crate) const PENETRATION: f64 = 0.02;

/// A pair's contact set above this size is reduced to its 2-D hull corners.
pub(crate) const MAX_PAIR_POINTS: usize = 12;

/// One planar face of a convex body in the world frame.
struct Face {
    /// Outward unit normal.
    n: Vector3<f64>,
    /// Plane offset: `n · x = d` on the face.
    d: f64,
    /// Corners in polygon order (counter-clockwise about `n`).
    corners: Vec<Point3<f64>>,
}

/// A convex polyhedron (the physics shape of a stone) placed in the world.
pub(crate) struct PolyBody {
    verts: Vec<Point3<f64>>,
    faces: Vec<Face>,
    centre: Point3<f64>,
    radius: f64,
}

impl PolyBody {
    /// The physics shape of `s` at `pose` (centre-of-mass frame in the world); `None`
    /// when the shape is not a convex polyhedron.
    pub(crate) fn new(s: &PhysStone, pose: &Isometry3<f64>) -> Option<Self> {
        let p = s.shape.as_convex_polyhedron()?;
        let verts: Vec<Point3<f64>> = p
            .points()
            .iter()
            .map(|v| pose * Point3::from(vec_from_glam(*v)))
            .collect();
        let adj = p.vertices_adj_to_face();
        let faces = p
            .faces()
            .iter()
            .map(|f| {
                let first = f.first_vertex_or_edge as usize;
                let n_c = f.num_vertices_or_edges as usize;
                let n = pose.rotation * vec_from_glam(f.normal);
                let corners: Vec<Point3<f64>> = adj[first..first + n_c]
                    .iter()
                    .map(|&i| verts[i as usize])
                    .collect();
                let d = corners.first().map_or(0.0, |c| n.dot(&c.coords));
                Face { n, d, corners }
            })
            .collect();
        let centre = Point3::from(pose.translation.vector);
        let radius = verts
            .iter()
            .map(|v| (v - centre).norm())
            .fold(0.0, f64::max);
        Some(Self {
            verts,
            faces,
            centre,
            radius,
        })
    }

    /// Faces whose outward normal has `n.z >= min_nz` and whose area is at least
    /// `min_area` (m²): (area centroid, unit normal, area).
    pub(crate) fn up_faces(
        &self,
        min_nz: f64,
        min_area: f64,
    ) -> Vec<(Point3<f64>, Vector3<f64>, f64)> {
        let mut out = Vec::new();
        for f in &self.faces {
            if f.n.z < min_nz || f.corners.len() < 3 {
                continue;
            }
            let o = f.corners[0];
            let (mut area, mut c) = (0.0, Vector3::zeros());
            for w in f.corners[1..].windows(2) {
                let a = 0.5 * (w[0] - o).cross(&(w[1] - o)).dot(&f.n);
                area += a;
                c += (o.coords + w[0].coords + w[1].coords) * (a / 3.0);
            }
            if area.abs() >= min_area {
                out.push((Point3::from(c / area), f.n, area.abs()));
            }
        }
        out
    }

    /// Largest plane distance of `x` (the signed distance for points inside or near a
    /// face) and the face attaining it.
    fn plane_distance(&self, x: &Point3<f64>) -> (f64, usize) {
        let mut best = (f64::NEG_INFINITY, 0);
        for (k, f) in self.faces.iter().enumerate() {
            let s = f.n.dot(&x.coords) - f.d;
            if s > best.0 {
                best = (s, k);
            }
        }
        best
    }
}

/// A tangent frame (u, v) of a plane with normal `n`.
fn tangent_frame(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = n.cross(&a).normalize();
    (u, n.cross(&u))
}

fn cross2(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Whether `q` lies inside the convex polygon `poly` (any orientation), with `tol` (m).
fn inside_convex(poly: &[Point2<f64>], q: &Point2<f64>, tol: f64) -> bool {
    if poly.len() < 3 {
        return false;
    }
    let area: f64 = (0..poly.len())
        .map(|i| cross2(&poly[i].coords, &poly[(i + 1) % poly.len()].coords))
        .sum();
    let sign = if area >= 0.0 { 1.0 } else { -1.0 };
    (0..poly.len()).all(|i| {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        let e = b - a;
        let len = e.norm();
        len < 1e-12 || sign * cross2(&e, &(q - a)) / len >= -tol
    })
}

/// Sutherland–Hodgman clip of the convex `subject` by the convex `clip` polygon.
fn clip_convex(subject: &[Point2<f64>], clip: &[Point2<f64>]) -> Vec<Point2<f64>> {
    if clip.len() < 3 {
        return Vec::new();
    }
    let area: f64 = (0..clip.len())
        .map(|i| cross2(&clip[i].coords, &clip[(i + 1) % clip.len()].coords))
        .sum();
    let sign = if area >= 0.0 { 1.0 } else { -1.0 };
    let mut out = subject.to_vec();
    for i in 0..clip.len() {
        if out.is_empty() {
            break;
        }
        let a = clip[i];
        let e = clip[(i + 1) % clip.len()] - a;
        let side = |p: &Point2<f64>| sign * cross2(&e, &(p - a));
        let input = std::mem::take(&mut out);
        for j in 0..input.len() {
            let p = input[j];
            let q = input[(j + 1) % input.len()];
            let (sp, sq) = (side(&p), side(&q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                out.push(p + (q - p) * t);
            }
        }
    }
    out
}

/// Contacts between two convex bodies: points (world) with the unit normal from `a`
/// into `b`, for gaps in `[-pen, gap]`.
pub(crate) fn pair_contacts(
    a: &PolyBody,
    b: &PolyBody,
    gap: f64,
    pen: f64,
) -> Vec<(Point3<f64>, Vector3<f64>)> {
    let mut out: Vec<(Point3<f64>, Vector3<f64>)> = Vec::new();
    if (a.centre - b.centre).norm() > a.radius + b.radius + gap {
        return out;
    }
    let cos_tol = FACE_ANGLE.cos();
    // face on face; `lower` carries the contact normal (its outward normal points into
    // the other body), `sgn` turns it into "from a into b"
    for (lower, upper, sgn) in [(a, b, 1.0), (b, a, -1.0)] {
        for fl in &lower.faces {
            let (u, v) = tangent_frame(&fl.n);
            let o = fl.corners.first().copied().unwrap_or_else(Point3::origin);
            let to2 = |p: &Point3<f64>| Point2::new((p - o).dot(&u), (p - o).dot(&v));
            let mut clip2: Option<Vec<Point2<f64>>> = None;
            for fu in &upper.faces {
                let c = fu.n.dot(&fl.n);
                if c > -cos_tol {
                    continue;
                }
                // heights of the upper face's corners above the lower plane
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for p in &fu.corners {
                    let h = fl.n.dot(&p.coords) - fl.d;
                    lo = lo.min(h);
                    hi = hi.max(h);
                }
                if lo > gap || hi < -pen {
                    continue;
                }
                let clip = clip2.get_or_insert_with(|| fl.corners.iter().map(to2).collect());
                let subject: Vec<Point2<f64>> = fu.corners.iter().map(to2).collect();
                for q in clip_convex(&subject, clip) {
                    let on_lower = o + u * q.x + v * q.y;
                    // gap along n_l from the lower plane to the upper face's plane
                    let t = (fu.d - fu.n.dot(&on_lower.coords)) / c;
                    if (-pen..=gap).contains(&t) {
                        out.push((on_lower + fl.n * (0.5 * t), fl.n * sgn));
                    }
                }
            }
        }
    }
    // corner on face
    for (body, other, sgn) in [(a, b, 1.0), (b, a, -1.0)] {
        // corners of `body` on faces of `other`: normal from other into body
        for x in &body.verts {
            if (x - other.centre).norm() > other.radius + gap {
                continue;
            }
            let (s, k) = other.plane_distance(x);
            if !(-pen..=gap).contains(&s) {
                continue;
            }
            let f = &other.faces[k];
            let (u, v) = tangent_frame(&f.n);
            let o = f.corners.first().copied().unwrap_or_else(Point3::origin);
            let to2 = |p: &Point3<f64>| Point2::new((p - o).dot(&u), (p - o).dot(&v));
            let poly: Vec<Point2<f64>> = f.corners.iter().map(to2).collect();
            if inside_convex(&poly, &to2(x), gap) {
                // normal from `other` into `body` is f.n; from a into b it is
                // −f.n when body = a (sgn 1), f.n when body = b
                out.push((x - f.n * (0.5 * s), -f.n * sgn));
            }
        }
    }
    reduce(dedupe(out))
}

/// Contacts between the terrain (below) and a body: normal from the terrain into it.
pub(crate) fn terrain_contacts(
    t: &ElevationMap,
    b: &PolyBody,
    gap: f64,
    pen: f64,
) -> Vec<(Point3<f64>, Vector3<f64>)> {
    let mut out = Vec::new();
    for x in &b.verts {
        let h = t.height_at(x.x, x.y);
        let n = t.normal_at(x.x, x.y);
        let s = (x.z - h) * n.z;
        if (-pen..=gap).contains(&s) {
            out.push((x - n * (0.5 * s), n));
        }
    }
    // map nodes under the stone (bumps under a face)
    let (mut x0, mut y0, mut x1, mut y1, mut zmin) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
    );
    for v in &b.verts {
        x0 = x0.min(v.x);
        y0 = y0.min(v.y);
        x1 = x1.max(v.x);
        y1 = y1.max(v.y);
        zmin = zmin.min(v.z);
    }
    let ix0 = ((x0 - t.x0) / t.cell).ceil().max(0.0) as usize;
    let iy0 = ((y0 - t.y0) / t.cell).ceil().max(0.0) as usize;
    let ix1 = (((x1 - t.x0) / t.cell).floor().max(-1.0) + 1.0) as usize;
    let iy1 = (((y1 - t.y0) / t.cell).floor().max(-1.0) + 1.0) as usize;
    for iy in iy0..iy1.min(t.ny) {
        for ix in ix0..ix1.min(t.nx) {
            let g = Point3::new(
                t.x0 + ix as f64 * t.cell,
                t.y0 + iy as f64 * t.cell,
                t.node(ix, iy),
            );
            if g.z < zmin - gap {
                continue;
            }
            let (s, k) = b.plane_distance(&g);
            if (-pen..=gap).contains(&s) {
                let n = b.faces[k].n;
                // only faces of the stone's underside carry the terrain
                if n.z < -0.2 {
                    out.push((g - n * (0.5 * s), -n));
                }
            }
        }
    }
    reduce(dedupe(out))
}

/// The contact set of an assembly: `blocks` (dynamic, `ContactBody::Block(i)` in this
/// order) on the terrain and on `fixed` bodies (both `ContactBody::Ground`), gaps up to
/// `gap` (m).
pub(crate) fn assembly_contacts(
    terrain: &ElevationMap,
    blocks: &[PolyBody],
    fixed: &[PolyBody],
    gap: f64,
) -> Vec<Contact> {
    let mut out = Vec::new();
    let mut push = |pts: Vec<(Point3<f64>, Vector3<f64>)>, a: ContactBody, b: ContactBody| {
        out.extend(pts.into_iter().map(|(point, normal)| Contact {
            point,
            normal,
            a,
            b,
        }));
    };
    for (j, bj) in blocks.iter().enumerate() {
        let b = ContactBody::Block(j);
        push(
            terrain_contacts(terrain, bj, gap, PENETRATION),
            ContactBody::Ground,
            b,
        );
        for f in fixed {
            push(
                pair_contacts(f, bj, gap, PENETRATION),
                ContactBody::Ground,
                b,
            );
        }
        for (i, bi) in blocks.iter().enumerate().take(j) {
            push(
                pair_contacts(bi, bj, gap, PENETRATION),
                ContactBody::Block(i),
                b,
            );
        }
    }
    out
}

/// Merges points within 2 mm of each other with normals within ~8°.
fn dedupe(pts: Vec<(Point3<f64>, Vector3<f64>)>) -> Vec<(Point3<f64>, Vector3<f64>)> {
    let mut out: Vec<(Point3<f64>, Vector3<f64>)> = Vec::with_capacity(pts.len());
    for (p, n) in pts {
        if !out
            .iter()
            .any(|(q, m)| (p - q).norm() < 2e-3 && n.dot(m) > 0.99)
        {
            out.push((p, n));
        }
    }
    out
}

/// The corners of the 2-D convex hull of the points (in the plane normal to their mean
/// normal) when there are more than [`MAX_PAIR_POINTS`].
fn reduce(pts: Vec<(Point3<f64>, Vector3<f64>)>) -> Vec<(Point3<f64>, Vector3<f64>)> {
    if pts.len() <= MAX_PAIR_POINTS {
        return pts;
    }
    let mean: Vector3<f64> = pts.iter().map(|(_, n)| n).sum();
    let Some(n) = mean.try_normalize(1e-9) else {
        return pts;
    };
    let (u, v) = tangent_frame(&n);
    let mut idx: Vec<usize> = (0..pts.len()).collect();
    let q: Vec<Point2<f64>> = pts
        .iter()
        .map(|(p, _)| Point2::new(p.coords.dot(&u), p.coords.dot(&v)))
        .collect();
    idx.sort_by(|&i, &j| q[i].x.total_cmp(&q[j].x).then(q[i].y.total_cmp(&q[j].y)));
    // Andrew's monotone chain
    let mut hull: Vec<usize> = Vec::with_capacity(2 * idx.len());
    for pass in 0..2 {
        let start = hull.len();
        let order: Vec<usize> = if pass == 0 {
            idx.clone()
        } else {
            idx.iter().rev().copied().collect()
        };
        for i in order {
            while hull.len() >= start + 2 {
                let a = q[hull[hull.len() - 2]];
                let b = q[hull[hull.len() - 1]];
                if cross2(&(b - a), &(q[i] - a)) <= 1e-12 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(i);
        }
        hull.pop();
    }
    if hull.len() < 3 {
        return pts;
    }
    hull.into_iter().map(|i| pts[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::StoneMesh;

    fn cube_body(h: f64, pose: Isometry3<f64>) -> PolyBody {
        let m = StoneMesh::cuboid(Vector3::new(2.0 * h, 2.0 * h, 2.0 * h));
        let mp = m.mass_properties(2700.0).unwrap();
        let s = PhysStone::new(&m, mp).unwrap();
        PolyBody::new(&s, &pose).unwrap()
    }

    #[test]
    fn offset_cubes_touch_over_their_overlap() {
        // lower cube [−0.5, 0.5]², top at z = 0.5; upper cube shifted 0.3 in x, 1 mm gap
        let a = cube_body(0.5, Isometry3::identity());
        let b = cube_body(0.5, Isometry3::translation(0.3, 0.0, 1.001));
        let c = pair_contacts(&a, &b, 0.005, 0.02);
        assert!(c.len() >= 4, "{c:?}");
        for (p, n) in &c {
            assert!((n - Vector3::z()).norm() < 1e-9, "normal {n}");
            assert!((p.z - 0.5005).abs() < 1e-6, "{p}");
            assert!(p.x > -0.2 - 1e-9 && p.x < 0.5 + 1e-9, "{p}");
        }
        let xs: Vec<f64> = c.iter().map(|(p, _)| p.x).collect();
        let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (lo + 0.2).abs() < 1e-6 && (hi - 0.5).abs() < 1e-6,
            "{lo} {hi}"
        );
        // swapped order: normals from a into b flip
        let d = pair_contacts(&b, &a, 0.005, 0.02);
        assert!(d.iter().all(|(_, n)| (n + Vector3::z()).norm() < 1e-9));
        // 1 cm apart: no contact
        let far = cube_body(0.5, Isometry3::translation(0.3, 0.0, 1.01));
        assert!(pair_contacts(&a, &far, 0.005, 0.02).is_empty());
    }

    #[test]
    fn crossed_bars_touch_at_the_crossing_square() {
        let bar = |pose: Isometry3<f64>| {
            let m = StoneMesh::cuboid(Vector3::new(1.0, 0.2, 0.2));
            let mp = m.mass_properties(2700.0).unwrap();
            let s = PhysStone::new(&m, mp).unwrap();
            PolyBody::new(&s, &pose).unwrap()
        };
        let a = bar(Isometry3::identity());
        let b = bar(Isometry3::new(
            Vector3::new(0.0, 0.0, 0.2),
            Vector3::z() * std::f64::consts::FRAC_PI_2,
        ));
        let c = pair_contacts(&a, &b, 0.005, 0.02);
        // the crossing square |x|, |y| <= 0.1: no corner of either bar lies inside the
        // other's face, so all four corners come from the clipping
        assert_eq!(c.len(), 4, "{c:?}");
        for (p, _) in &c {
            assert!((p.x.abs() - 0.1).abs() < 1e-6 && (p.y.abs() - 0.1).abs() < 1e-6);
        }
    }

    #[test]
    fn cube_on_flat_terrain_touches_at_its_corners() {
        let t = ElevationMap::flat(-2.0, -2.0, 2.0, 2.0, 0.05, 0.0).unwrap();
        let b = cube_body(0.25, Isometry3::translation(0.013, -0.02, 0.252));
        let c = terrain_contacts(&t, &b, 0.005, 0.02);
        assert!(c.len() >= 4 && c.len() <= MAX_PAIR_POINTS, "{}", c.len());
        let span_x = c.iter().map(|(p, _)| p.x).fold(f64::NEG_INFINITY, f64::max)
            - c.iter().map(|(p, _)| p.x).fold(f64::INFINITY, f64::min);
        assert!((span_x - 0.5).abs() < 1e-6, "{span_x}");
        assert!(c.iter().all(|(_, n)| (n - Vector3::z()).norm() < 1e-9));
        // lifted 1 cm: none
        let up = cube_body(0.25, Isometry3::translation(0.0, 0.0, 0.26));
        assert!(terrain_contacts(&t, &up, 0.005, 0.02).is_empty());
    }
}
