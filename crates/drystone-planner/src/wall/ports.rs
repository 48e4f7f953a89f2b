//! Ports of the wall planner: shape descriptors (FPFH in the dissertation) and ICP
//! alignment, with built-in defaults so the planner runs without adapters.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::Result;

/// Result of an [`WallPorts::align`] call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignResult {
    /// Refined pose (replaces the initial guess).
    pub pose: Isometry3<f64>,
    /// Root-mean-square residual of the final correspondences (m).
    pub rms: f64,
    /// Whether the method converged.
    pub converged: bool,
}

/// One refinement of [`WallPorts::align_batch`]: the arguments of one
/// [`WallPorts::align`] call.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignJob<'a> {
    /// Sample points of the stone, in the stone's frame.
    pub source: &'a [Point3<f64>],
    /// Neighbour surface points around the candidate (world frame).
    pub target: Vec<Point3<f64>>,
    /// The candidate pose to refine.
    pub initial: Isometry3<f64>,
}

/// Capabilities the wall planner borrows from other crates (descriptors from pcseg, ICP
/// from icp-slam). Every method has a built-in default; an adapter overrides what it can
/// do better. [`DefaultPorts`] uses only the defaults.
pub trait WallPorts {
    /// Rotation-invariant local shape descriptors of the oriented cloud
    /// (`points`, unit `normals`) at each query point in `at`, from neighbours within
    /// `radius`. All returned vectors must have the same length.
    ///
    /// Default: a simplified point-feature histogram (the SPFH stage of FPFH: the three
    /// Darboux-frame angles of every neighbour relative to the query's mean normal,
    /// 11 bins each, 33 values, normalised to sum 1 per angle).
    ///
    /// # Errors
    /// Implementations may fail on bad input; the default does not.
    fn describe(
        &mut self,
        points: &[Point3<f64>],
        normals: &[Vector3<f64>],
        at: &[Point3<f64>],
        radius: f64,
    ) -> Result<Vec<Vec<f64>>> {
        Ok(spfh(points, normals, at, radius))
    }

    /// Refines a candidate pose `initial` of a stone (sample points `source` in the
    /// stone's frame) against `target` points (neighbour surfaces, ground and goal face
    /// samples, world frame).
    ///
    /// Default: no refinement (returns `initial`, `converged = false`). The planner then
    /// relies on its own geometric fit (drop onto the ground map, push to the goal face)
    /// and physics settling.
    ///
    /// # Errors
    /// Implementations may fail on bad input; the default does not.
    fn align(
        &mut self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> Result<AlignResult> {
        let _ = (source, target);
        Ok(AlignResult {
            pose: *initial,
            rms: f64::NAN,
            converged: false,
        })
    }

    /// [`WallPorts::align`] of every job, results in the jobs' order. The planner refines
    /// all geometric survivors of a call in one batch, so an adapter whose alignment is
    /// thread-safe can run the jobs in parallel (the wall mission does).
    ///
    /// Default: `align` of each job in turn, stopping at the first error.
    ///
    /// # Errors
    /// The first error of `align`.
    fn align_batch(&mut self, jobs: &[AlignJob<'_>]) -> Result<Vec<AlignResult>> {
        jobs.iter()
            .map(|j| self.align(j.source, &j.target, &j.initial))
            .collect()
    }

    /// Whether [`WallPorts::align`] does anything (the planner skips building point sets
    /// for it otherwise).
    fn aligns(&self) -> bool {
        false
    }
}

/// The built-in ports (SPFH descriptors, no ICP).
#[derive(Debug, Clone, Copy, Default)]
pub struct DefaultPorts;

impl WallPorts for DefaultPorts {}

/// Number of values of the default descriptor.
pub const SPFH_LEN: usize = 33;

/// Simplified point-feature histogram at each query point (see [`WallPorts::describe`]).
pub fn spfh(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    at: &[Point3<f64>],
    radius: f64,
) -> Vec<Vec<f64>> {
    const BINS: usize = 11;
    let r2 = radius * radius;
    at.iter()
        .map(|q| {
            let mut h = vec![0.0; 3 * BINS];
            let nb: Vec<usize> = (0..points.len().min(normals.len()))
                .filter(|&i| (points[i] - q).norm_squared() <= r2)
                .collect();
            let mean: Vector3<f64> = nb.iter().map(|&i| normals[i]).sum();
            let Some(u) = mean.try_normalize(1e-12) else {
                return h;
            };
            let mut n = 0usize;
            for &i in &nb {
                let d = points[i] - q;
                let dist = d.norm();
                if dist < 1e-9 {
                    continue;
                }
                let dn = d / dist;
                let Some(v) = dn.cross(&u).try_normalize(1e-9) else {
                    continue;
                };
                let w = u.cross(&v);
                let nt = normals[i];
                let alpha = v.dot(&nt).clamp(-1.0, 1.0);
                let phi = u.dot(&dn).clamp(-1.0, 1.0);
                let theta = w.dot(&nt).atan2(u.dot(&nt));
                let bin = |x: f64| (((x + 1.0) / 2.0 * BINS as f64) as usize).min(BINS - 1);
                h[bin(alpha)] += 1.0;
                h[BINS + bin(phi)] += 1.0;
                h[2 * BINS + bin(theta / std::f64::consts::PI)] += 1.0;
                n += 1;
            }
            if n > 0 {
                for x in &mut h {
                    *x /= n as f64;
                }
            }
            h
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// A floor and a wall meeting at the x axis, sampled on a jittered grid (so no
    /// angle sits exactly on a histogram bin border).
    fn plane_and_wall() -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        let mut p = Vec::new();
        let mut n = Vec::new();
        let jit = |i: i32, j: i32| ((i * 7919 + j * 104729) % 97) as f64 / 97.0 * 0.006;
        for i in -5..=5 {
            for j in 0..=5 {
                let (x, y) = (i as f64 * 0.02 + jit(i, j), j as f64 * 0.02 + jit(j, i));
                p.push(Point3::new(x, y + 0.003, 0.0));
                n.push(Vector3::z());
                p.push(Point3::new(x, 0.0, y + 0.02));
                n.push(-Vector3::y());
            }
        }
        (p, n)
    }

    #[test]
    fn spfh_is_rotation_invariant_and_discriminative() {
        let (p, n) = plane_and_wall();
        let q = [Point3::new(0.001, 0.002, 0.001)];
        let a = spfh(&p, &n, &q, 0.08);
        let r = Isometry3::from_parts(
            nalgebra::Translation3::new(0.3, -1.0, 2.0),
            UnitQuaternion::from_euler_angles(0.4, -0.7, 1.9),
        );
        let pr: Vec<_> = p.iter().map(|x| r * x).collect();
        let nr: Vec<_> = n.iter().map(|x| r * x).collect();
        let b = spfh(&pr, &nr, &[r * q[0]], 0.08);
        let diff: f64 = a[0].iter().zip(&b[0]).map(|(x, y)| (x - y).abs()).sum();
        assert!(diff < 1e-6, "{diff}");
        // a flat patch looks different from the corner
        let flat: Vec<_> = (0..p.len())
            .map(|i| Point3::new(p[i].x, p[i].y, 0.0))
            .collect();
        let nf = vec![Vector3::z(); p.len()];
        let c = spfh(&flat, &nf, &q, 0.08);
        let diff2: f64 = a[0].iter().zip(&c[0]).map(|(x, y)| (x - y).abs()).sum();
        assert!(diff2 > 0.3, "{diff2}");
        assert_eq!(a[0].len(), SPFH_LEN);
    }

    #[test]
    fn default_align_is_identity() {
        let t = Isometry3::translation(1.0, 2.0, 3.0);
        let r = DefaultPorts.align(&[], &[], &t).unwrap();
        assert_eq!(r.pose, t);
        assert!(!r.converged);
        assert!(!DefaultPorts.aligns());
    }
}
