//! Normals and curvature by PCA of k-nearest or radius neighbourhoods, with
//! consistent orientation (towards a viewpoint, or outward from the centroid).

use crate::error::{PcError, Result, check_cloud};
use crate::kdtree::KdTree;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

/// Which neighbourhood to use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Neighbourhood {
    /// The k nearest points (including the query point).
    Knn(usize),
    /// All points within the radius (m).
    Radius(f64),
}

/// How to orient normals consistently.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Orientation {
    /// Flip so that each normal points towards this viewpoint (sensor origin).
    Viewpoint(Point3<f64>),
    /// Flip so that each normal points away from the cloud's centroid (closed objects).
    Outward,
    /// Leave the PCA sign as it comes.
    None,
}

/// Parameters of [`estimate_normals`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalParams {
    /// Neighbourhood for the covariance.
    pub neighbourhood: Neighbourhood,
    /// Orientation rule.
    pub orientation: Orientation,
}

impl Default for NormalParams {
    fn default() -> Self {
        Self {
            neighbourhood: Neighbourhood::Knn(16),
            orientation: Orientation::Outward,
        }
    }
}

/// Per-point PCA results.
#[derive(Debug, Clone, PartialEq)]
pub struct Normals {
    /// Unit normals (eigenvector of the smallest covariance eigenvalue, oriented).
    pub normals: Vec<Vector3<f64>>,
    /// Surface variation λ0 / (λ0 + λ1 + λ2) in [0, 1/3] (0 = flat).
    pub curvature: Vec<f64>,
}

/// PCA normal and curvature of a neighbourhood given by indices; `None` when fewer
/// than 3 points or the neighbourhood is degenerate (all points equal).
pub fn pca_normal(
    points: &[Point3<f64>],
    idx: impl IntoIterator<Item = usize> + Clone,
) -> Option<(Vector3<f64>, f64)> {
    let mut n = 0usize;
    let mut mean = Vector3::zeros();
    for i in idx.clone() {
        mean += points[i].coords;
        n += 1;
    }
    if n < 3 {
        return None;
    }
    mean /= n as f64;
    let mut c = Matrix3::zeros();
    for i in idx {
        let d = points[i].coords - mean;
        c += d * d.transpose();
    }
    c /= n as f64;
    if c.trace() <= 1e-300 {
        return None;
    }
    let e = SymmetricEigen::new(c);
    let mut k = 0;
    for j in 1..3 {
        if e.eigenvalues[j] < e.eigenvalues[k] {
            k = j;
        }
    }
    let tr = e.eigenvalues.iter().map(|v| v.max(0.0)).sum::<f64>();
    let curv = if tr > 0.0 {
        e.eigenvalues[k].max(0.0) / tr
    } else {
        0.0
    };
    Some((e.eigenvectors.column(k).into_owned(), curv))
}

/// Estimates normals and curvature for every point. Points whose neighbourhood is
/// degenerate get the normal +z and curvature 0 (reported count in the error-free
/// result is not needed: they are rare and harmless for the pipelines here).
pub fn estimate_normals(points: &[Point3<f64>], p: &NormalParams) -> Result<Normals> {
    check_cloud(points, "normal estimation input")?;
    match p.neighbourhood {
        Neighbourhood::Knn(k) if k < 3 => {
            return Err(PcError::InvalidParam(format!(
                "normals need k >= 3, got {k}"
            )));
        }
        Neighbourhood::Radius(r) if !(r > 0.0 && r.is_finite()) => {
            return Err(PcError::InvalidParam(format!(
                "normal radius must be > 0, got {r}"
            )));
        }
        _ => {}
    }
    let tree = KdTree::new(points);
    Ok(estimate_normals_with_tree(points, &tree, p))
}

/// As [`estimate_normals`] with a prebuilt tree over `points` (no validation).
pub fn estimate_normals_with_tree(
    points: &[Point3<f64>],
    tree: &KdTree,
    p: &NormalParams,
) -> Normals {
    use rayon::prelude::*;
    let c = crate::types::centroid(points);
    let per: Vec<(Vector3<f64>, f64)> = points
        .par_iter()
        .enumerate()
        .map_init(
            || (Vec::new(), Vec::new()),
            |(nn, ri), (i, q)| {
                let r = match p.neighbourhood {
                    Neighbourhood::Knn(k) => {
                        tree.knn(q, k, nn);
                        pca_normal(points, nn.iter().map(|e| e.0))
                    }
                    Neighbourhood::Radius(rad) => {
                        tree.radius(q, rad, ri);
                        pca_normal(points, ri.iter().copied())
                    }
                };
                let (mut n, cv) = r.unwrap_or((Vector3::z(), 0.0));
                let flip = match p.orientation {
                    Orientation::Viewpoint(v) => n.dot(&(v - points[i])) < 0.0,
                    Orientation::Outward => n.dot(&(points[i] - c)) < 0.0,
                    Orientation::None => false,
                };
                if flip {
                    n = -n;
                }
                (n, cv)
            },
        )
        .collect();
    let (normals, curvature) = per.into_iter().unzip();
    Normals { normals, curvature }
}

/// Two unit vectors that make a right-handed orthonormal frame with the unit vector `n`:
/// `u = n × x` (or `n × y` when `n` is near x), normalized, and `v = n × u`.
pub(crate) fn perpendicular_pair(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = n.cross(&helper).normalize();
    (u, n.cross(&u))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_normals_point_outward() {
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..80 {
                let th = std::f64::consts::PI * (i as f64 + 0.5) / 40.0;
                let ph = 2.0 * std::f64::consts::PI * j as f64 / 80.0;
                pts.push(Point3::new(
                    th.sin() * ph.cos(),
                    th.sin() * ph.sin(),
                    th.cos(),
                ));
            }
        }
        let n = estimate_normals(&pts, &NormalParams::default()).unwrap();
        for (p, v) in pts.iter().zip(&n.normals) {
            assert!(p.coords.dot(v) > 0.99, "{p:?} {v:?}");
        }
        let nv = estimate_normals(
            &pts,
            &NormalParams {
                orientation: Orientation::Viewpoint(Point3::origin()),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(
            nv.normals
                .iter()
                .zip(&pts)
                .all(|(v, p)| p.coords.dot(v) < -0.99)
        );
    }

    #[test]
    fn plane_has_zero_curvature() {
        let pts: Vec<Point3<f64>> = (0..400)
            .map(|i| Point3::new((i % 20) as f64 * 0.01, (i / 20) as f64 * 0.01, 0.0))
            .collect();
        let n = estimate_normals(
            &pts,
            &NormalParams {
                neighbourhood: Neighbourhood::Radius(0.03),
                orientation: Orientation::Viewpoint(Point3::new(0.0, 0.0, 1.0)),
            },
        )
        .unwrap();
        assert!(n.curvature.iter().all(|c| *c < 1e-9));
        assert!(n.normals.iter().all(|v| v.z > 0.999));
    }
}
