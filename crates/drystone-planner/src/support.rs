//! Support polygons from contact points (§6.3.3): merge, PCA plane, 2-D triangulated
//! region, area and normal.
//!
//! The dissertation triangulates the projected contacts with a 2-D Delaunay triangulation
//! and sums the triangle areas. The union of the Delaunay triangles of a point set is its
//! convex hull, so the area and boundary are computed directly from the 2-D convex hull
//! (monotone chain), which gives the same polygon without building the triangulation.

use nalgebra::{Matrix3, Point2, Point3, Vector3};

/// A planar support polygon.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportPolygon {
    /// Centroid of the polygon's area (m).
    pub centroid: Point3<f64>,
    /// Unit normal of the PCA plane, oriented to have a non-negative dot product with the
    /// `up` direction given at construction.
    pub normal: Vector3<f64>,
    /// Area (m²); zero for fewer than three non-collinear points.
    pub area: f64,
    /// Hull vertices in 3-D (on the plane), counter-clockwise about `normal`.
    pub hull: Vec<Point3<f64>>,
    /// Number of distinct contact points after merging.
    pub n_points: usize,
}

/// Merges points closer than `tol` (greedy; the first point of a cluster is kept and
/// moved to the cluster mean).
pub fn merge_points(points: &[Point3<f64>], tol: f64) -> Vec<Point3<f64>> {
    let mut sums: Vec<(Vector3<f64>, usize)> = Vec::new();
    for p in points {
        if let Some(s) = sums
            .iter_mut()
            .find(|(s, n)| (s / *n as f64 - p.coords).norm() <= tol)
        {
            s.0 += p.coords;
            s.1 += 1;
        } else {
            sums.push((p.coords, 1));
        }
    }
    sums.into_iter()
        .map(|(s, n)| Point3::from(s / n as f64))
        .collect()
}

fn hull_2d(pts: &mut [Point2<f64>]) -> Vec<Point2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut h: Vec<Point2<f64>> = Vec::with_capacity(pts.len() * 2);
    for p in pts.iter() {
        while h.len() >= 2 && cross(&h[h.len() - 2], &h[h.len() - 1], p) <= 0.0 {
            h.pop();
        }
        h.push(*p);
    }
    let lower = h.len() + 1;
    for p in pts.iter().rev().skip(1) {
        while h.len() >= lower && cross(&h[h.len() - 2], &h[h.len() - 1], p) <= 0.0 {
            h.pop();
        }
        h.push(*p);
    }
    h.pop();
    h
}

impl SupportPolygon {
    /// Builds the support polygon of `points` (merged within `merge_tol`), with the plane
    /// normal oriented towards `up`. Returns `None` for no finite point.
    pub fn from_points(points: &[Point3<f64>], merge_tol: f64, up: &Vector3<f64>) -> Option<Self> {
        let finite: Vec<Point3<f64>> = points
            .iter()
            .filter(|p| p.coords.iter().all(|c| c.is_finite()))
            .copied()
            .collect();
        let pts = merge_points(&finite, merge_tol);
        if pts.is_empty() {
            return None;
        }
        let n = pts.len() as f64;
        let mean = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
        let mut cov = Matrix3::zeros();
        for p in &pts {
            let d = p.coords - mean;
            cov += d * d.transpose();
        }
        let eig = cov.symmetric_eigen();
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let mut normal = eig.eigenvectors.column(idx[0]).into_owned();
        // With < 3 points (or collinear ones) the PCA normal is arbitrary: use `up`
        // projected orthogonally to the points' main direction instead.
        let upn = up.try_normalize(1e-12).unwrap_or(Vector3::z());
        if pts.len() < 3 || eig.eigenvalues[idx[1]] <= 1e-18 {
            let main = eig.eigenvectors.column(idx[2]).into_owned();
            let cand = upn - main * main.dot(&upn);
            normal = cand.try_normalize(1e-9).unwrap_or(upn);
        }
        if normal.dot(&upn) < 0.0 {
            normal = -normal;
        }
        let u = normal
            .cross(&if normal.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            })
            .normalize();
        let v = normal.cross(&u);
        let mut p2: Vec<Point2<f64>> = pts
            .iter()
            .map(|p| {
                let d = p.coords - mean;
                Point2::new(d.dot(&u), d.dot(&v))
            })
            .collect();
        let hull = if p2.len() >= 3 {
            hull_2d(&mut p2)
        } else {
            p2.clone()
        };
        let (mut area2, mut cx, mut cy) = (0.0, 0.0, 0.0);
        if hull.len() >= 3 {
            for i in 0..hull.len() {
                let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
                let c = a.x * b.y - b.x * a.y;
                area2 += c;
                cx += (a.x + b.x) * c;
                cy += (a.y + b.y) * c;
            }
        }
        let area = area2 / 2.0;
        let (gx, gy) = if area > 1e-14 {
            (cx / (3.0 * area2), cy / (3.0 * area2))
        } else {
            let m = hull.iter().fold((0.0, 0.0), |s, p| (s.0 + p.x, s.1 + p.y));
            (m.0 / hull.len() as f64, m.1 / hull.len() as f64)
        };
        let to3 = |q: &Point2<f64>| Point3::from(mean + u * q.x + v * q.y);
        Some(Self {
            centroid: to3(&Point2::new(gx, gy)),
            normal,
            area: area.max(0.0),
            hull: hull.iter().map(to3).collect(),
            n_points: pts.len(),
        })
    }

    /// Whether the projection of `p` along `direction` onto the polygon's plane lies inside
    /// the polygon, shrunk by `margin` (m; negative values grow it).
    pub fn contains_projection(
        &self,
        p: &Point3<f64>,
        direction: &Vector3<f64>,
        margin: f64,
    ) -> bool {
        if self.hull.len() < 3 || self.area <= 0.0 {
            return false;
        }
        let denom = direction.dot(&self.normal);
        let q = if denom.abs() > 1e-9 {
            let t = (self.centroid - p).dot(&self.normal) / denom;
            p + direction * t
        } else {
            return false;
        };
        let k = self.hull.len();
        (0..k).all(|i| {
            let a = self.hull[i];
            let b = self.hull[(i + 1) % k];
            let edge = b - a;
            let inward = self.normal.cross(&edge).normalize();
            (q - a).dot(&inward) >= margin
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn square_area_and_centroid() {
        let pts = [
            Point3::new(0.0, 0.0, 1.0),
            Point3::new(0.2, 0.0, 1.0),
            Point3::new(0.2, 0.1, 1.0),
            Point3::new(0.0, 0.1, 1.0),
            Point3::new(0.1, 0.05, 1.0),
            Point3::new(0.1000001, 0.05, 1.0),
        ];
        let s = SupportPolygon::from_points(&pts, 1e-4, &Vector3::z()).unwrap();
        assert_relative_eq!(s.area, 0.02, epsilon = 1e-12);
        assert_relative_eq!(s.centroid, Point3::new(0.1, 0.05, 1.0), epsilon = 1e-12);
        assert_relative_eq!(s.normal, Vector3::z(), epsilon = 1e-12);
        assert_eq!(s.n_points, 5);
        assert!(s.contains_projection(&Point3::new(0.15, 0.02, 3.0), &-Vector3::z(), 0.0));
        assert!(!s.contains_projection(&Point3::new(0.25, 0.02, 3.0), &-Vector3::z(), 0.0));
        assert!(!s.contains_projection(&Point3::new(0.15, 0.02, 3.0), &-Vector3::z(), 0.03));
    }

    #[test]
    fn two_points_have_zero_area() {
        let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let s = SupportPolygon::from_points(&pts, 1e-4, &Vector3::z()).unwrap();
        assert_eq!(s.area, 0.0);
        assert_relative_eq!(s.normal, Vector3::z(), epsilon = 1e-12);
        assert!(SupportPolygon::from_points(&[], 1e-3, &Vector3::z()).is_none());
    }
}
