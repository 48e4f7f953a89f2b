//! RANSAC plane fitting with least-squares refinement.

use crate::error::{PcError, Result, check_cloud};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A plane `normal · p + d = 0` with unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Offset.
    pub d: f64,
}

impl Plane {
    /// Signed distance of `p` to the plane.
    pub fn signed_distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.d
    }

    fn through(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> Option<Self> {
        let n = (b - a).cross(&(c - a)).try_normalize(1e-12)?;
        Some(Self {
            normal: n,
            d: -n.dot(&a.coords),
        })
    }
}

/// Parameters of [`ransac_plane`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Inlier distance threshold (m). Default d_plane = 0.10 m (Table 4.3).
    pub distance: f64,
    /// Number of hypotheses.
    pub iterations: usize,
    /// Hypotheses are scored on at most this many random points (speed); the final
    /// inlier set is computed on all points.
    pub score_samples: usize,
    /// If set, only planes whose normal is within this angle (rad) of the axis are
    /// accepted (e.g. ground: +z, 30°).
    pub axis: Option<(Vector3<f64>, f64)>,
    /// Seed of the random sampler.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        Self {
            distance: 0.10,
            iterations: 200,
            score_samples: 4000,
            axis: None,
            seed: 0,
        }
    }
}

impl RansacParams {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        if !(self.distance > 0.0 && self.distance.is_finite())
            || self.iterations == 0
            || self.score_samples < 3
        {
            return Err(PcError::InvalidParam(format!(
                "RANSAC parameters invalid: {self:?}"
            )));
        }
        Ok(())
    }
}

/// Result of [`ransac_plane`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// The refined plane.
    pub plane: Plane,
    /// Indices of the points within the distance threshold.
    pub inliers: Vec<usize>,
}

/// Fits a plane with RANSAC; `Ok(None)` when no admissible plane was found
/// (e.g. all points collinear or none matches the axis constraint).
pub fn ransac_plane(points: &[Point3<f64>], p: &RansacParams) -> Result<Option<PlaneFit>> {
    check_cloud(points, "RANSAC input")?;
    p.validate()?;
    if points.len() < 3 {
        return Ok(None);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let n = points.len();
    let sample: Vec<usize> = if n <= p.score_samples {
        (0..n).collect()
    } else {
        (0..p.score_samples)
            .map(|_| rng.random_range(0..n))
            .collect()
    };
    let ok_axis = |pl: &Plane| match p.axis {
        Some((a, ang)) => pl.normal.dot(&a).abs() >= ang.cos(),
        None => true,
    };
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..p.iterations {
        let a = &points[rng.random_range(0..n)];
        let b = &points[rng.random_range(0..n)];
        let c = &points[rng.random_range(0..n)];
        let Some(pl) = Plane::through(a, b, c) else {
            continue;
        };
        if !ok_axis(&pl) {
            continue;
        }
        let score = sample
            .iter()
            .filter(|&&i| pl.signed_distance(&points[i]).abs() <= p.distance)
            .count();
        if best.is_none_or(|b| score > b.0) {
            best = Some((score, pl));
        }
    }
    let Some((_, mut pl)) = best else {
        return Ok(None);
    };
    let mut inliers = inliers_of(points, &pl, p.distance);
    // least-squares refinement on the inliers (two rounds)
    for _ in 0..2 {
        if let Some((nrm, _)) = crate::normals::pca_normal(points, inliers.iter().copied()) {
            let c = crate::types::centroid(&inliers.iter().map(|&i| points[i]).collect::<Vec<_>>());
            let nrm = if nrm.dot(&pl.normal) < 0.0 { -nrm } else { nrm };
            let cand = Plane {
                normal: nrm,
                d: -nrm.dot(&c.coords),
            };
            if ok_axis(&cand) {
                let ci = inliers_of(points, &cand, p.distance);
                if ci.len() >= inliers.len() {
                    pl = cand;
                    inliers = ci;
                }
            }
        }
    }
    Ok(Some(PlaneFit { plane: pl, inliers }))
}

fn inliers_of(points: &[Point3<f64>], pl: &Plane, d: f64) -> Vec<usize> {
    points
        .iter()
        .enumerate()
        .filter(|(_, q)| pl.signed_distance(q).abs() <= d)
        .map(|(i, _)| i)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_tilted_plane_among_outliers() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut pts = Vec::new();
        for _ in 0..2000 {
            let (x, y): (f64, f64) = (rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
            pts.push(Point3::new(
                x,
                y,
                0.1 * x + 0.5 + rng.random_range(-0.01..0.01),
            ));
        }
        for _ in 0..500 {
            pts.push(Point3::new(
                rng.random_range(-5.0..5.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(1.0..3.0),
            ));
        }
        let f = ransac_plane(
            &pts,
            &RansacParams {
                distance: 0.03,
                ..Default::default()
            },
        )
        .unwrap()
        .unwrap();
        assert!(f.inliers.len() >= 1990 && f.inliers.len() < 2050);
        let expect = Vector3::new(-0.1, 0.0, 1.0).normalize();
        assert!(f.plane.normal.dot(&expect).abs() > 0.9999);
    }

    #[test]
    fn one_repeated_point_gives_none() {
        let pts = vec![Point3::new(1.0, 1.0, 1.0); 50];
        assert!(
            ransac_plane(&pts, &RansacParams::default())
                .unwrap()
                .is_none()
        );
    }
}
