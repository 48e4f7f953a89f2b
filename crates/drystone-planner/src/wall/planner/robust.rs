//! The plan robustness check (session 22, `WallConfig::robust_variants`): a feasible
//! candidate settled again from perturbed starts — tilted about its centre of mass or
//! shifted horizontally — as a model of the robot's pose and shape errors.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::{Ctx, settle};
use crate::error::Result;
use crate::wall::{AsBuilt, WallConfig};

/// The perturbed starts of a candidate at its settled centre-of-mass pose `t`: the first
/// `cfg.robust_variants` (at most 8) of tilt about +x, shift +x, tilt about −y, shift −y,
/// tilt about −x, shift −x, tilt about +y, shift +y.
pub(super) fn robust_starts(t: &Isometry3<f64>, cfg: &WallConfig) -> Vec<Isometry3<f64>> {
    let (a, d) = (cfg.robust_tilt, cfg.robust_shift);
    let tilt = |axis: Vector3<f64>| {
        let q = UnitQuaternion::from_scaled_axis(axis * a);
        Isometry3::from_parts(t.translation, q * t.rotation)
    };
    let shift = |v: Vector3<f64>| {
        Isometry3::from_parts(Translation3::from(t.translation.vector + v * d), t.rotation)
    };
    let (x, y) = (Vector3::x(), Vector3::y());
    let all = [
        tilt(x),
        shift(x),
        tilt(-y),
        shift(-y),
        tilt(-x),
        shift(-x),
        tilt(y),
        shift(y),
    ];
    all.into_iter().take(cfg.robust_variants.min(8)).collect()
}

/// Settles inventory stone `stone` from each of [`robust_starts`] of its settled pose
/// `t_settled` (centre of mass; started at contact, no equilibrium check): the largest
/// distance of an end from `t_settled` (m) and the largest final speed (m/s).
///
/// # Errors
/// A failed physics world (see the candidate settle).
pub(super) fn robust_worst(
    ctx: &Ctx<'_>,
    as_built: &AsBuilt,
    stone: usize,
    t_settled: &Isometry3<f64>,
) -> Result<(f64, f64)> {
    let cfg = WallConfig {
        contact_start: true,
        use_equilibrium: false,
        settle_extend: 0.0,
        ..*ctx.cfg
    };
    let vctx = Ctx { cfg: &cfg, ..*ctx };
    let mut worst = (0.0f64, 0.0f64);
    for start in robust_starts(t_settled, ctx.cfg) {
        let st = settle(&vctx, as_built, stone, &start)?;
        let d = (st.t_world_com.translation.vector - t_settled.translation.vector).norm();
        worst = (worst.0.max(d), worst.1.max(st.speed));
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_starts_tilt_about_the_centre_and_shift_horizontally() {
        let t = Isometry3::from_parts(
            Translation3::new(1.0, 2.0, 0.5),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
        );
        let cfg = WallConfig {
            robust_variants: 8,
            ..WallConfig::default()
        };
        let s = robust_starts(&t, &cfg);
        assert_eq!(s.len(), 8);
        for (k, p) in s.iter().enumerate() {
            let dp = p.translation.vector - t.translation.vector;
            let da = p.rotation.angle_to(&t.rotation);
            if k % 2 == 0 {
                // a tilt: same centre, rotated by robust_tilt about a horizontal axis
                assert!(dp.norm() < 1e-12, "start {k}: moved {dp:?}");
                assert!((da - cfg.robust_tilt).abs() < 1e-9, "start {k}: {da}");
                let axis = (p.rotation * t.rotation.inverse())
                    .axis()
                    .map(|a| a.into_inner())
                    .unwrap_or_else(Vector3::zeros);
                assert!(axis.z.abs() < 1e-9, "start {k}: axis {axis:?}");
            } else {
                // a shift: same orientation, moved robust_shift horizontally
                assert!(da < 1e-12, "start {k}: turned {da}");
                assert!((dp.norm() - cfg.robust_shift).abs() < 1e-12);
                assert!(dp.z.abs() < 1e-12);
            }
        }
        let four = WallConfig {
            robust_variants: 4,
            ..cfg
        };
        assert_eq!(robust_starts(&t, &four).len(), 4);
        let many = WallConfig {
            robust_variants: 20,
            ..cfg
        };
        assert_eq!(robust_starts(&t, &many).len(), 8);
    }
}
