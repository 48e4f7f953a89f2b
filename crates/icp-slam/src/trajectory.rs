//! Trajectories: TUM text format I/O (`timestamp tx ty tz qx qy qz qw`, read by evo),
//! pose interpolation, and ATE / RPE metrics.

use std::io::{BufRead, Write};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::error::{IcpError, Result, check_pose};

/// A stamped pose `(time s, pose)`.
pub type StampedPose = (f64, Isometry3<f64>);

/// Write poses in TUM format, one per line.
pub fn write_tum<W: Write>(mut w: W, poses: &[StampedPose]) -> Result<()> {
    for (t, p) in poses {
        let (v, q) = (p.translation.vector, p.rotation.quaternion());
        writeln!(
            w,
            "{t:.6} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}",
            v.x, v.y, v.z, q.i, q.j, q.k, q.w
        )?;
    }
    Ok(())
}

/// Read a TUM file (`#` comments and blank lines skipped). Errors name the line.
pub fn read_tum<R: BufRead>(r: R) -> Result<Vec<StampedPose>> {
    let mut out = Vec::new();
    for (k, line) in r.lines().enumerate() {
        let line = line?;
        let s = line.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = s
            .split_whitespace()
            .map(|x| x.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|e| IcpError::Parse {
                line: k + 1,
                reason: e.to_string(),
            })?;
        if v.len() != 8 {
            return Err(IcpError::Parse {
                line: k + 1,
                reason: format!("expected 8 numbers, got {}", v.len()),
            });
        }
        let q = Quaternion::new(v[7], v[4], v[5], v[6]);
        if q.norm().is_nan() || q.norm() <= 1e-9 || v.iter().any(|x| !x.is_finite()) {
            return Err(IcpError::Parse {
                line: k + 1,
                reason: "non-finite value or zero quaternion".into(),
            });
        }
        let pose = Isometry3::from_parts(
            Translation3::new(v[1], v[2], v[3]),
            UnitQuaternion::from_quaternion(q),
        );
        out.push((v[0], pose));
    }
    Ok(out)
}

/// Pose at time `t` by linear / spherical interpolation of a time-sorted trajectory;
/// `None` outside its time span or for an empty trajectory.
pub fn interpolate(traj: &[StampedPose], t: f64) -> Option<Isometry3<f64>> {
    let k = traj.partition_point(|(s, _)| *s < t);
    if k == 0 {
        return traj
            .first()
            .filter(|(s, _)| (*s - t).abs() < 1e-12)
            .map(|(_, p)| *p);
    }
    let (t1, p1) = traj.get(k)?;
    let (t0, p0) = traj[k - 1];
    let a = if *t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    Some(p0.lerp_slerp(p1, a))
}

/// Absolute trajectory error: RMS of position differences of matching entries (same
/// index), without alignment (both trajectories share their first pose by construction).
pub fn ate_rmse(truth: &[StampedPose], est: &[StampedPose]) -> Result<f64> {
    if truth.len() != est.len() || truth.is_empty() {
        return Err(IcpError::LengthMismatch {
            what: "ATE trajectories",
            a: truth.len(),
            b: est.len(),
        });
    }
    for (_, p) in truth.iter().chain(est) {
        check_pose("trajectory pose", p)?;
    }
    let s: f64 = truth
        .iter()
        .zip(est)
        .map(|((_, a), (_, b))| (a.translation.vector - b.translation.vector).norm_squared())
        .sum();
    Ok((s / truth.len() as f64).sqrt())
}

/// Relative pose error in translation, percent of distance travelled: for consecutive
/// pairs, `Σ |trans(Δtruth⁻¹·Δest)| / Σ |trans(Δtruth)| · 100`.
pub fn rpe_trans_pct(truth: &[StampedPose], est: &[StampedPose]) -> Result<f64> {
    if truth.len() != est.len() || truth.len() < 2 {
        return Err(IcpError::LengthMismatch {
            what: "RPE trajectories",
            a: truth.len(),
            b: est.len(),
        });
    }
    let (mut err, mut dist) = (0.0, 0.0);
    for k in 1..truth.len() {
        let dt = truth[k - 1].1.inverse() * truth[k].1;
        let de = est[k - 1].1.inverse() * est[k].1;
        err += (dt.inverse() * de).translation.vector.norm();
        dist += dt.translation.vector.norm();
    }
    Ok(if dist > 0.0 { 100.0 * err / dist } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn tum_roundtrip_and_errors() {
        let poses: Vec<StampedPose> = (0..5)
            .map(|k| {
                (
                    k as f64 * 0.1,
                    Isometry3::new(
                        Vector3::new(k as f64, 0.5, -1.0),
                        Vector3::new(0.0, 0.1 * k as f64, 0.2),
                    ),
                )
            })
            .collect();
        let mut buf = Vec::new();
        write_tum(&mut buf, &poses).unwrap();
        let back = read_tum(std::io::Cursor::new(buf)).unwrap();
        assert_eq!(back.len(), 5);
        for (a, b) in poses.iter().zip(&back) {
            assert!((a.0 - b.0).abs() < 1e-9);
            assert!((a.1.translation.vector - b.1.translation.vector).norm() < 1e-5);
            assert!(a.1.rotation.angle_to(&b.1.rotation) < 1e-7);
        }
        let bad = read_tum(std::io::Cursor::new(
            "# c\n0 1 2 3 0 0 0 1\n1 2 x 4 0 0 0 1\n",
        ));
        assert!(matches!(bad, Err(IcpError::Parse { line: 3, .. })));
        assert!(read_tum(std::io::Cursor::new("0 1 2 3 0 0 0\n")).is_err());
        let mid = interpolate(&poses, 0.15).unwrap();
        assert!((mid.translation.x - 1.5).abs() < 1e-9);
        assert!(interpolate(&poses, 1.0).is_none());
        assert!(ate_rmse(&poses, &poses).unwrap() < 1e-12);
        assert!(rpe_trans_pct(&poses, &poses).unwrap() < 1e-9);
        let shifted: Vec<_> = poses
            .iter()
            .map(|(t, p)| (*t, Isometry3::translation(0.0, 0.0, 0.1) * p))
            .collect();
        assert!((ate_rmse(&poses, &shifted).unwrap() - 0.1).abs() < 1e-9);
    }
}
