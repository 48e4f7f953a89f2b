//! Inverse kinematics of the gripper TCP: a geometric solution (cabin yaw from the wrist
//! point, law of cosines for the planar boom/stick chain at sampled telescope extensions,
//! Y-Z-X decomposition for pitch/tilt/rotate), refined by an SVD pseudo-inverse with
//! singular-value thresholding and a null-space reconfiguration term (dissertation
//! eqs. 2.7–2.13). A solution is returned only after forward kinematics confirms it.

use std::f64::consts::PI;

use nalgebra::{Isometry3, SMatrix, SVector, UnitQuaternion, Vector2, Vector3};

use crate::arm::{HeapArm, rot_neg_y};
use crate::error::{HeapError, Result};
use crate::kinematics::{Data, forward_kinematics, frame_jacobian};
use crate::model::Model;

/// IK parameters. `Default`: σ_min and k_P in the spirit of §2.5.3 (the dissertation gives
/// no numbers for HEAP; these are chosen for a 10 m arm).
#[derive(Debug, Clone, PartialEq)]
pub struct IkConfig {
    /// Position tolerance (m) for success.
    pub pos_tol: f64,
    /// Rotation tolerance (rad) for success.
    pub rot_tol: f64,
    /// Maximum refinement iterations.
    pub max_iters: usize,
    /// Singular values below this are treated as zero (eq. 2.9).
    pub sigma_min: f64,
    /// Proportional gain k_P of eq. 2.12 per iteration (1 = full Gauss-Newton step).
    pub gain: f64,
    /// Gain of the null-space reconfiguration towards the reference configuration.
    pub null_gain: f64,
    /// Telescope extensions sampled by the geometric solver when the reference extension
    /// gives no solution inside the limits (tried nearest-to-reference first; the first
    /// extension with a solution inside the limits is used).
    pub telescope_samples: usize,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            pos_tol: 1e-9,
            rot_tol: 1e-9,
            max_iters: 30,
            sigma_min: 1e-4,
            gain: 1.0,
            null_gain: 0.5,
            telescope_samples: 33,
        }
    }
}

impl IkConfig {
    /// Validate the parameters.
    ///
    /// # Errors
    /// [`HeapError::InvalidParameter`] naming the bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(HeapError::InvalidParameter {
                    name,
                    reason: format!("{v} must be finite and > 0"),
                })
            }
        };
        pos("pos_tol", self.pos_tol)?;
        pos("rot_tol", self.rot_tol)?;
        pos("sigma_min", self.sigma_min)?;
        pos("gain", self.gain)?;
        if !(self.null_gain.is_finite() && self.null_gain >= 0.0) {
            return Err(HeapError::InvalidParameter {
                name: "null_gain",
                reason: format!("{} must be finite and >= 0", self.null_gain),
            });
        }
        if self.max_iters == 0 || self.telescope_samples < 2 {
            return Err(HeapError::InvalidParameter {
                name: "max_iters/telescope_samples",
                reason: "max_iters >= 1 and telescope_samples >= 2 required".into(),
            });
        }
        Ok(())
    }
}

/// A verified IK solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Full joint vector (the jaw keeps the reference value).
    pub q: Vec<f64>,
    /// Final position error (m), checked by FK.
    pub pos_err: f64,
    /// Final rotation error (rad), checked by FK.
    pub rot_err: f64,
    /// Refinement iterations used.
    pub iterations: usize,
}

/// Check that a pose is finite and its quaternion has unit norm (±1e-9).
///
/// # Errors
/// [`HeapError::NonFinitePose`], [`HeapError::NonUnitQuaternion`].
pub fn validate_pose(t: &Isometry3<f64>) -> Result<()> {
    if !t.translation.vector.iter().all(|x| x.is_finite()) {
        return Err(HeapError::NonFinitePose {
            what: "translation",
        });
    }
    let q = t.rotation.quaternion();
    if !q.coords.iter().all(|x| x.is_finite()) {
        return Err(HeapError::NonFinitePose { what: "rotation" });
    }
    let n = q.norm();
    if (n - 1.0).abs() > 1e-9 {
        return Err(HeapError::NonUnitQuaternion { norm: n });
    }
    Ok(())
}

/// Pose error (position, rotation) of `t` w.r.t. the target, as a 6-vector
/// [p_des − p; log(R_des Rᵀ)] in world axes.
pub fn pose_error(target: &Isometry3<f64>, t: &Isometry3<f64>) -> SVector<f64, 6> {
    let dp = target.translation.vector - t.translation.vector;
    let dr = (target.rotation * t.rotation.inverse()).scaled_axis();
    SVector::<f64, 6>::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// Wrap `v` by multiples of 2π into `[lo, hi]` if possible (else the closest wrap).
fn wrap_into(v: f64, lo: f64, hi: f64) -> f64 {
    if v >= lo && v <= hi {
        return v;
    }
    let mut best = v;
    let mut best_d = f64::INFINITY;
    for k in -2..=2 {
        let w = v + k as f64 * 2.0 * PI;
        let d = if w < lo {
            lo - w
        } else if w > hi {
            w - hi
        } else {
            0.0
        };
        if d < best_d {
            best_d = d;
            best = w;
        }
    }
    best
}

fn violation(arm: &HeapArm, q: &[f64; 7]) -> (f64, usize) {
    let mut worst = 0.0;
    let mut which = 0;
    for k in 0..7 {
        let v = (arm.lower[k] - q[k]).max(q[k] - arm.upper[k]).max(0.0);
        if v > worst {
            worst = v;
            which = k;
        }
    }
    (worst, which)
}

/// Outcome of the geometric stage.
enum Geometric {
    Found([f64; 7]),
    Limits { joint: usize, violation: f64 },
    Reach { distance: f64 },
}

/// Geometric candidate solutions for the 7 arm joints; returns the feasible candidate closest
/// to `q_ref`, or why there is none.
fn geometric(
    arm: &HeapArm,
    target: &Isometry3<f64>,
    q_ref: &[f64; 7],
    samples: usize,
) -> Geometric {
    let w = arm.wrist_point(target) - arm.yaw_origin;
    let rho = w.x.hypot(w.y);
    let phi = w.y.atan2(w.x);
    let mut psis: Vec<f64> = Vec::with_capacity(2);
    if rho < 1e-9 {
        psis.push(arm.s_yaw * q_ref[0]);
    } else if rho < arm.lateral.abs() {
        return Geometric::Reach { distance: rho };
    } else {
        let a = (arm.lateral / rho).asin();
        psis.push(phi - a);
        psis.push(phi - (PI - a));
    }
    let r_target = target.rotation.to_rotation_matrix() * arm.r_rot_tcp.inverse();
    let l1n = arm.l1.norm();
    let psi1 = arm.l1.y.atan2(arm.l1.x);
    let mut best: Option<([f64; 7], f64)> = None;
    let mut best_bad: Option<(f64, usize)> = None;
    let mut any_geom = false;
    let mut min_dist = f64::INFINITY;
    let (tlo, thi) = (arm.lower[3], arm.upper[3]);
    let mut try_t = |t: f64, best: &mut Option<([f64; 7], f64)>| {
        for &psi in &psis {
            let (s, c) = psi.sin_cos();
            // wrist in the cabin frame (x forward, z up)
            let wc = Vector2::new(c * w.x + s * w.y, w.z);
            let d = wc - arm.boom_pivot;
            let r = d.norm();
            min_dist = min_dist.min(r);
            let v = arm.v_of(t);
            let l2 = v.norm();
            let psi2 = v.y.atan2(v.x);
            let cd = (r * r - l1n * l1n - l2 * l2) / (2.0 * l1n * l2);
            if !(-1.0..=1.0).contains(&cd) {
                continue;
            }
            any_geom = true;
            let delta0 = cd.acos();
            for sigma in [1.0, -1.0] {
                let delta = sigma * delta0;
                let phis = delta + psi1 - psi2;
                let phib = d.y.atan2(d.x) - psi1 - (l2 * delta.sin()).atan2(l1n + l2 * delta.cos());
                let mut q = [0.0; 7];
                q[0] = wrap_into(arm.s_yaw * psi, arm.lower[0], arm.upper[0]);
                q[1] = wrap_into(arm.s_boom * phib, arm.lower[1], arm.upper[1]);
                q[2] = wrap_into(arm.s_stick * phis, arm.lower[2], arm.upper[2]);
                q[3] = t;
                let chain = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), psi)
                    * rot_neg_y(phib + phis);
                let m = chain.inverse() * r_target;
                let sb = m[(1, 0)].clamp(-1.0, 1.0);
                let beta0 = sb.asin();
                for branch in 0..2 {
                    let (beta, phip) = if branch == 0 {
                        (beta0, m[(2, 0)].atan2(m[(0, 0)]))
                    } else {
                        (PI - beta0, (-m[(2, 0)]).atan2(-m[(0, 0)]))
                    };
                    let n = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), -beta)
                        * rot_neg_y(phip).inverse()
                        * m;
                    let gamma = n[(2, 1)].atan2(n[(1, 1)]);
                    q[4] = wrap_into(arm.s_pitch * phip, arm.lower[4], arm.upper[4]);
                    q[5] = wrap_into(arm.s_tilt * beta, arm.lower[5], arm.upper[5]);
                    q[6] = wrap_into(arm.s_rot * gamma, arm.lower[6], arm.upper[6]);
                    let (viol, joint) = violation(arm, &q);
                    if viol > 0.0 {
                        if best_bad.is_none_or(|(v, _)| viol < v) {
                            best_bad = Some((viol, joint));
                        }
                        continue;
                    }
                    let mut cost = 0.0;
                    for k in 0..7 {
                        let range = (arm.upper[k] - arm.lower[k]).max(1e-9);
                        cost += ((q[k] - q_ref[k]) / range).powi(2);
                    }
                    if best.as_ref().is_none_or(|(_, c)| cost < *c) {
                        *best = Some((q, cost));
                    }
                }
            }
        }
    };
    let t_ref = q_ref[3].clamp(tlo, thi);
    try_t(t_ref, &mut best);
    if best.is_none() {
        // sampled extensions, nearest to the reference first; stop at the first that works
        let mut ts: Vec<f64> = (0..samples)
            .map(|i| tlo + (thi - tlo) * i as f64 / (samples - 1) as f64)
            .collect();
        ts.sort_by(|a, b| (a - t_ref).abs().total_cmp(&(b - t_ref).abs()));
        for t in ts {
            try_t(t, &mut best);
            if best.is_some() {
                break;
            }
        }
    }
    if let Some((q, _)) = best {
        return Geometric::Found(q);
    }
    if !any_geom {
        return Geometric::Reach { distance: min_dist };
    }
    match best_bad {
        Some((v, j)) => Geometric::Limits {
            joint: j,
            violation: v,
        },
        None => Geometric::Reach { distance: min_dist },
    }
}

/// Solve the IK for the TCP pose `t_world_tcp` (in the root frame).
///
/// `q_ref` (full joint vector; `None` = mid-range) selects among the solutions (closest
/// geometric candidate), is the null-space attractor of the refinement, and provides the
/// jaw value of the result.
///
/// # Errors
/// Bad input ([`HeapError::NonUnitQuaternion`], [`HeapError::NonFinitePose`],
/// [`HeapError::DimensionMismatch`], …), or why the pose cannot be reached:
/// [`HeapError::OutOfReach`], [`HeapError::JointLimit`], [`HeapError::Singular`],
/// [`HeapError::NotConverged`]. `Ok` is returned only if FK of the result is within
/// `pos_tol`/`rot_tol` of the target and inside the joint limits.
pub fn solve_ik(
    model: &Model,
    arm: &HeapArm,
    data: &mut Data,
    t_world_tcp: &Isometry3<f64>,
    q_ref: Option<&[f64]>,
    config: &IkConfig,
) -> Result<IkSolution> {
    config.validate()?;
    validate_pose(t_world_tcp)?;
    let neutral;
    let q_ref: &[f64] = match q_ref {
        Some(q) => {
            model.check_q(q)?;
            q
        }
        None => {
            neutral = model.neutral();
            &neutral
        }
    };
    let mut ref7 = [0.0; 7];
    for k in 0..7 {
        ref7[k] = q_ref[arm.arm_coords[k]].clamp(arm.lower[k], arm.upper[k]);
    }
    let q7 = match geometric(arm, t_world_tcp, &ref7, config.telescope_samples) {
        Geometric::Found(q) => q,
        Geometric::Reach { distance } => {
            let (min_reach, max_reach) = arm.reach_bounds();
            return Err(HeapError::OutOfReach {
                distance,
                min_reach,
                max_reach,
            });
        }
        Geometric::Limits { joint, violation } => {
            return Err(HeapError::JointLimit {
                joint: arm.names[joint].clone(),
                violation,
            });
        }
    };
    refine(model, arm, data, t_world_tcp, q_ref, q7, config)
}

fn refine(
    model: &Model,
    arm: &HeapArm,
    data: &mut Data,
    target: &Isometry3<f64>,
    q_ref: &[f64],
    q7: [f64; 7],
    config: &IkConfig,
) -> Result<IkSolution> {
    let mut q = q_ref.to_vec();
    for k in 0..7 {
        q[arm.arm_coords[k]] = q7[k];
    }
    let null_target = q7;
    let mut sigma_small = f64::INFINITY;
    let mut last = (f64::INFINITY, f64::INFINITY);
    for it in 0..=config.max_iters {
        forward_kinematics(model, data, &q)?;
        let e = pose_error(target, &data.link_poses[arm.tcp_frame]);
        let pe = e.fixed_rows::<3>(0).norm();
        let re = e.fixed_rows::<3>(3).norm();
        last = (pe, re);
        if pe <= config.pos_tol && re <= config.rot_tol {
            return Ok(IkSolution {
                q,
                pos_err: pe,
                rot_err: re,
                iterations: it,
            });
        }
        if it == config.max_iters {
            break;
        }
        let jfull = frame_jacobian(model, data, arm.tcp_frame)?;
        let mut j = SMatrix::<f64, 6, 7>::zeros();
        for k in 0..7 {
            j.set_column(k, &jfull.column(arm.arm_coords[k]));
        }
        // eqs. 2.7-2.9: thresholded pseudo-inverse via the SVD of J^T (7x6, full rank 6 at most)
        let svd = j.transpose().svd(true, true);
        let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
            return Err(HeapError::Singular { sigma_min: 0.0 });
        };
        // J^T = U S V^T  =>  J = V S U^T,  J^+ = U S^+ V^T
        let mut s_inv = SVector::<f64, 6>::zeros();
        sigma_small = f64::INFINITY;
        for i in 0..6 {
            let s = svd.singular_values[i];
            sigma_small = sigma_small.min(s);
            if s > config.sigma_min {
                s_inv[i] = 1.0 / s;
            }
        }
        let jpinv: SMatrix<f64, 7, 6> = u * SMatrix::<f64, 6, 6>::from_diagonal(&s_inv) * vt;
        // eq. 2.10-2.12: null-space reconfiguration towards the geometric candidate
        let mut e_null = SVector::<f64, 7>::zeros();
        for k in 0..7 {
            e_null[k] = config.null_gain * (null_target[k] - q[arm.arm_coords[k]]);
        }
        let proj = SMatrix::<f64, 7, 7>::identity() - jpinv * j;
        let dq = (jpinv * e + proj * e_null) * config.gain;
        for k in 0..7 {
            let c = arm.arm_coords[k];
            q[c] = (q[c] + dq[k]).clamp(arm.lower[k], arm.upper[k]);
        }
    }
    if sigma_small <= config.sigma_min {
        return Err(HeapError::Singular {
            sigma_min: sigma_small,
        });
    }
    Err(HeapError::NotConverged {
        pos_err: last.0,
        rot_err: last.1,
    })
}

/// Convenience: is the TCP pose reachable (IK succeeds with default settings)?
pub fn can_reach(
    model: &Model,
    arm: &HeapArm,
    data: &mut Data,
    t_world_tcp: &Isometry3<f64>,
) -> bool {
    solve_ik(model, arm, data, t_world_tcp, None, &IkConfig::default()).is_ok()
}

/// A TCP pose whose approach direction (−x of the TCP) is `approach` and whose closing
/// direction (y) is as close to `closing_hint` as orthogonality allows.
///
/// # Errors
/// [`HeapError::InvalidParameter`] for zero/parallel/non-finite directions.
pub fn pose_from_approach(
    position: Vector3<f64>,
    approach: Vector3<f64>,
    closing_hint: Vector3<f64>,
) -> Result<Isometry3<f64>> {
    let bad = |reason: &str| HeapError::InvalidParameter {
        name: "approach",
        reason: reason.into(),
    };
    if !(position
        .iter()
        .chain(approach.iter())
        .chain(closing_hint.iter()))
    .all(|v| v.is_finite())
    {
        return Err(bad("non-finite input"));
    }
    let x = -approach
        .try_normalize(1e-12)
        .ok_or_else(|| bad("zero approach direction"))?;
    let y = (closing_hint - x * x.dot(&closing_hint))
        .try_normalize(1e-9)
        .ok_or_else(|| bad("closing hint parallel to approach"))?;
    let z = x.cross(&y);
    let r = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    Ok(Isometry3::from_parts(
        position.into(),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}
