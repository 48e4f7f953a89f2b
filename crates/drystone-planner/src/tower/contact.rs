//! Face-on-face contact manifolds for convex stones with many-cornered faces.
//!
//! parry 0.31 builds a convex–convex manifold by clipping the two support faces, but
//! `ConvexPolyhedron`'s support face keeps only the **first four corners** of a face
//! polygon (its source says "TODO: if there are more than 4 vertices, we need to select
//! four vertices that maximize the area"). A planarised stone face has 6–20 corners, and
//! four consecutive ones can span a sliver: the l007-on-l011 seat of `tests/tower_seats.rs`
//! (10 cm² of face contact) got three manifold points within 0.3 mm of each other and one
//! 2 cm away, i.e. a line contact, so the stone rocked and slid.
//!
//! [`FaceQuadDispatcher`] handles polyhedron/polyhedron and polyhedron/cuboid pairs with
//! the same parry routine (`contact_manifold_pfm_pfm`) but a support face made of the four
//! corners of largest quadrilateral area (exact, O(n³) over the face's n corners), so the
//! clipped manifold spans the face. Every other pair and query falls through to parry's
//! default dispatcher (see [`tower_dispatcher`]).

use rapier3d_f64::math::{Pose, Real, Vector};
use rapier3d_f64::parry::query::details::{
    ContactManifoldsWorkspace, NormalConstraints, contact_manifold_pfm_pfm,
};
use rapier3d_f64::parry::query::{
    ClosestPoints, Contact, ContactManifold, DefaultQueryDispatcher, NonlinearRigidMotion,
    PersistentQueryDispatcher, QueryDispatcher, QueryDispatcherChain, ShapeCastHit,
    ShapeCastOptions, ShapeDistance, ShapeIntersection, Unsupported,
};
use rapier3d_f64::parry::shape::{
    ConvexPolyhedron, Cuboid, PackedFeatureId, PolygonalFeature, PolygonalFeatureMap, Shape,
    SupportMap,
};

/// The tower's query dispatcher: [`FaceQuadDispatcher`], then parry's default.
pub fn tower_dispatcher() -> QueryDispatcherChain<FaceQuadDispatcher, DefaultQueryDispatcher> {
    FaceQuadDispatcher.chain(DefaultQueryDispatcher)
}

/// Indices (ascending, i.e. in polygon order) of the four corners of `pts` (a convex
/// polygon in order) spanning the largest quadrilateral; `[0, 1, 2, 3]` for ≤ 4 corners. Exact: for every diagonal (i, j)
/// the best corners on either side are those farthest from it.
pub fn max_area_quad(pts: &[Vector]) -> [usize; 4] {
    let n = pts.len();
    let mut best = [0, 1, 2, 3];
    if n <= 4 {
        return best;
    }
    // twice the triangle area (i, j, k)
    let tri = |i: usize, j: usize, k: usize| (pts[j] - pts[i]).cross(pts[k] - pts[i]).length();
    let mut best_area = -1.0;
    for i in 0..n {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue;
            }
            let side = |range: &mut dyn Iterator<Item = usize>| {
                range.fold((0.0, usize::MAX), |acc: (f64, usize), k| {
                    let a = tri(i, j, k);
                    if a > acc.0 { (a, k) } else { acc }
                })
            };
            let (a1, k1) = side(&mut (i + 1..j));
            let (a2, k2) = side(&mut (j + 1..n).chain(0..i));
            if k1 != usize::MAX && k2 != usize::MAX && a1 + a2 > best_area {
                best_area = a1 + a2;
                let mut q = [i, k1, j, k2];
                q.sort_unstable();
                best = q;
            }
        }
    }
    best
}

/// A convex polyhedron whose support faces are the largest 4-corner sub-polygons.
struct QuadFaces<'a>(&'a ConvexPolyhedron);

impl SupportMap for QuadFaces<'_> {
    fn local_support_point(&self, dir: Vector) -> Vector {
        self.0.local_support_point(dir)
    }
}

impl PolygonalFeatureMap for QuadFaces<'_> {
    fn local_support_feature(&self, dir: Vector, out: &mut PolygonalFeature) {
        let p = self.0;
        let faces = p.faces();
        let Some((best_fid, face)) = faces
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.normal.dot(dir).total_cmp(&b.1.normal.dot(dir)))
        else {
            return;
        };
        let n = face.num_vertices_or_edges as usize;
        if n <= 4 {
            p.local_support_feature(dir, out);
            return;
        }
        let first = face.first_vertex_or_edge as usize;
        let vids = &p.vertices_adj_to_face()[first..first + n];
        let eids = &p.edges_adj_to_face()[first..first + n];
        let pts: Vec<Vector> = vids.iter().map(|&v| p.points()[v as usize]).collect();
        let q = max_area_quad(&pts);
        let n_edges = p.edges().len() as u32;
        let n_pts = p.points().len() as u32;
        for (slot, &k) in q.iter().enumerate() {
            let next = q[(slot + 1) % 4];
            out.vertices[slot] = pts[k];
            out.vids[slot] = PackedFeatureId::vertex(vids[k]);
            // a real edge if the next corner is adjacent, else a chord with its own id
            out.eids[slot] = if next == (k + 1) % n {
                PackedFeatureId::edge(eids[k])
            } else {
                PackedFeatureId::edge(n_edges + vids[k] * n_pts + vids[next])
            };
        }
        out.fid = PackedFeatureId::face(best_fid as u32);
        out.num_vertices = 4;
    }

    fn is_convex_polyhedron(&self) -> bool {
        true
    }
}

/// A shape this dispatcher handles.
enum Pfm<'a> {
    Poly(QuadFaces<'a>),
    Cuboid(&'a Cuboid),
}

impl<'a> Pfm<'a> {
    fn of(s: &'a dyn Shape) -> Option<Self> {
        if let Some(p) = s.as_convex_polyhedron() {
            Some(Pfm::Poly(QuadFaces(p)))
        } else {
            s.as_cuboid().map(Pfm::Cuboid)
        }
    }
}

impl SupportMap for Pfm<'_> {
    fn local_support_point(&self, dir: Vector) -> Vector {
        match self {
            Pfm::Poly(p) => p.local_support_point(dir),
            Pfm::Cuboid(c) => c.local_support_point(dir),
        }
    }
}

impl PolygonalFeatureMap for Pfm<'_> {
    fn local_support_feature(&self, dir: Vector, out: &mut PolygonalFeature) {
        match self {
            Pfm::Poly(p) => p.local_support_feature(dir, out),
            Pfm::Cuboid(c) => c.local_support_feature(dir, out),
        }
    }

    fn is_convex_polyhedron(&self) -> bool {
        matches!(self, Pfm::Poly(_))
    }
}

/// Contact manifolds of convex polyhedra (and cuboids) from max-area support quads; every
/// other query is `Unsupported` (chain it with parry's default, [`tower_dispatcher`]).
pub struct FaceQuadDispatcher;

impl QueryDispatcher for FaceQuadDispatcher {
    fn intersection_test(
        &self,
        _: &Pose,
        _: &dyn Shape,
        _: &dyn Shape,
    ) -> Result<ShapeIntersection, Unsupported> {
        Err(Unsupported)
    }

    fn distance(
        &self,
        _: &Pose,
        _: &dyn Shape,
        _: &dyn Shape,
    ) -> Result<ShapeDistance, Unsupported> {
        Err(Unsupported)
    }

    fn contact(
        &self,
        _: &Pose,
        _: &dyn Shape,
        _: &dyn Shape,
        _: Real,
    ) -> Result<Option<Contact>, Unsupported> {
        Err(Unsupported)
    }

    fn closest_points(
        &self,
        _: &Pose,
        _: &dyn Shape,
        _: &dyn Shape,
        _: Real,
    ) -> Result<ClosestPoints, Unsupported> {
        Err(Unsupported)
    }

    fn cast_shapes(
        &self,
        _: &Pose,
        _: Vector,
        _: &dyn Shape,
        _: &dyn Shape,
        _: ShapeCastOptions,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        Err(Unsupported)
    }

    fn cast_shapes_nonlinear(
        &self,
        _: &NonlinearRigidMotion,
        _: &dyn Shape,
        _: &NonlinearRigidMotion,
        _: &dyn Shape,
        _: Real,
        _: Real,
        _: bool,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        Err(Unsupported)
    }
}

impl<M, C> PersistentQueryDispatcher<M, C> for FaceQuadDispatcher
where
    M: Default + Clone + Send + Sync,
    C: Default + Copy + Send + Sync,
{
    fn contact_manifolds(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
        manifolds: &mut Vec<ContactManifold<M, C>>,
        _: &mut Option<ContactManifoldsWorkspace>,
    ) -> Result<(), Unsupported> {
        if Pfm::of(g1).is_none() || Pfm::of(g2).is_none() {
            return Err(Unsupported);
        }
        if manifolds.is_empty() {
            manifolds.push(ContactManifold::new());
        }
        manifolds.truncate(1);
        self.contact_manifold_convex_convex(
            pos12,
            g1,
            g2,
            None,
            None,
            prediction,
            &mut manifolds[0],
        )
    }

    fn contact_manifold_convex_convex(
        &self,
        pos12: &Pose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        nc1: Option<&dyn NormalConstraints>,
        nc2: Option<&dyn NormalConstraints>,
        prediction: Real,
        manifold: &mut ContactManifold<M, C>,
    ) -> Result<(), Unsupported> {
        match (Pfm::of(g1), Pfm::of(g2)) {
            (Some(a), Some(b)) => {
                contact_manifold_pfm_pfm(pos12, &a, 0.0, nc1, &b, 0.0, nc2, prediction, manifold);
                Ok(())
            }
            _ => Err(Unsupported),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_area_quad_of_a_regular_octagon_is_a_square_of_alternate_corners() {
        let pts: Vec<Vector> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / 8.0;
                Vector::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let q = max_area_quad(&pts);
        // area of the square inscribed in the unit circle is 2
        let area = |q: [usize; 4]| {
            0.5 * (pts[q[2]] - pts[q[0]])
                .cross(pts[q[3]] - pts[q[1]])
                .length()
        };
        assert!((area(q) - 2.0).abs() < 1e-12, "{q:?} area {}", area(q));
        // consecutive corners span far less: what parry used
        assert!(area([0, 1, 2, 3]) < 1.3);
    }

    #[test]
    fn max_area_quad_beats_every_other_quad_of_a_random_convex_polygon() {
        // corners of an irregular convex polygon (sorted angles on an ellipse)
        let angles = [0.1, 0.5, 0.7, 1.9, 2.0, 2.2, 3.5, 4.4, 5.0, 5.9];
        let pts: Vec<Vector> = angles
            .iter()
            .map(|a: &f64| Vector::new(2.0 * a.cos(), a.sin(), 0.0))
            .collect();
        let area = |q: [usize; 4]| {
            0.5 * (pts[q[2]] - pts[q[0]])
                .cross(pts[q[3]] - pts[q[1]])
                .length()
        };
        let best = area(max_area_quad(&pts));
        let n = pts.len();
        for a in 0..n {
            for b in a + 1..n {
                for c in b + 1..n {
                    for d in c + 1..n {
                        assert!(area([a, b, c, d]) <= best + 1e-12);
                    }
                }
            }
        }
    }
}
