//! Static equilibrium of rigid-block assemblies (limit analysis in the manner of
//! Livesley and Whiting et al.), beyond the dissertation.
//!
//! Every contact point carries a force `f = f_n n + f_t1 t1 + f_t2 t2` inside the exact
//! (second-order) Coulomb cone `‖(f_t1, f_t2)‖ ≤ μ f_n` — no tension. Every block must
//! balance its own weight plus a horizontal load `α m g d` (same factor α for all blocks)
//! in force and moment. The *stability margin* is the smallest, over a set of horizontal
//! directions `d`, of the largest α for which a feasible set of contact forces exists
//! (one second-order cone program per direction, solved with Clarabel). A margin ≥ 0
//! means the assembly can stand under gravity alone; a negative margin means no set of
//! compressive, friction-bounded contact forces can hold it: it will move.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rapier3d_f64::prelude::RigidBodyType;

use crate::mesh::{MassProperties, StoneMesh};
use crate::physics::{PhysStone, add_ground, add_stone, contacts_between, new_world};

use crate::error::{PlannerError, Result};

/// One rigid block: mass and centre of mass in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass (m, world frame).
    pub com: Point3<f64>,
}

/// What a contact touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContactBody {
    /// Immovable support (terrain, fixed body).
    Ground,
    /// Block with this index.
    Block(usize),
}

/// A contact point between bodies `a` and `b`; the force of `a` on `b` is compressive
/// along `normal` (which points from `a` into `b`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Contact point (m, world frame).
    pub point: Point3<f64>,
    /// Unit normal from `a` into `b`.
    pub normal: Vector3<f64>,
    /// The pushing body.
    pub a: ContactBody,
    /// The pushed body.
    pub b: ContactBody,
}

/// Parameters of the equilibrium check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EquilibriumConfig {
    /// Coulomb friction coefficient μ (> 0).
    pub friction: f64,
    /// Gravity magnitude (m/s²).
    pub gravity: f64,
    /// Number of horizontal load directions, evenly spread over 360° (≥ 1).
    pub n_directions: usize,
    /// Cap on |α| so every program is bounded.
    pub max_load_factor: f64,
}

impl Default for EquilibriumConfig {
    fn default() -> Self {
        Self {
            friction: 0.6,
            gravity: 9.81,
            n_directions: 8,
            max_load_factor: 2.0,
        }
    }
}

impl EquilibriumConfig {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`PlannerError::InvalidConfig`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field, value: f64, reason| {
            Err(PlannerError::InvalidConfig {
                field,
                value: value.to_string(),
                reason,
            })
        };
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return bad("friction", self.friction, "must be > 0");
        }
        if !(self.gravity.is_finite() && self.gravity > 0.0) {
            return bad("gravity", self.gravity, "must be > 0");
        }
        if self.n_directions == 0 {
            return bad("n_directions", 0.0, "must be >= 1");
        }
        if !(self.max_load_factor.is_finite() && self.max_load_factor > 0.0) {
            return bad("max_load_factor", self.max_load_factor, "must be > 0");
        }
        Ok(())
    }
}

/// Outcome of the check.
#[derive(Debug, Clone, PartialEq)]
pub struct EquilibriumReport {
    /// Smallest over directions of the largest admissible lateral load factor α
    /// (clamped to ±`max_load_factor`). `margin ≥ 0` ⇔ stands under gravity.
    pub margin: f64,
    /// Whether the assembly stands under gravity alone (`margin ≥ -1e-6`).
    pub stable: bool,
    /// The horizontal direction of the weakest load.
    pub weakest_direction: Vector3<f64>,
    /// Per direction: (direction, α*), α* = −max_load_factor where infeasible.
    pub per_direction: Vec<(Vector3<f64>, f64)>,
    /// Number of directions where the solver did not report a (near) solution or an
    /// infeasibility certificate.
    pub solver_failures: usize,
}

fn tangent_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let t1 = n.cross(&a).normalize();
    let t2 = n.cross(&t1);
    (t1, t2)
}

/// Largest lateral load factor along the horizontal unit `dir`, or `None` when the solver
/// failed numerically. Infeasible (for all |α| ≤ cap) gives `Some(-cap)`.
fn max_load_factor(
    blocks: &[Block],
    contacts: &[Contact],
    dir: &Vector3<f64>,
    cfg: &EquilibriumConfig,
) -> Option<f64> {
    let nc = contacts.len();
    let nx = 3 * nc + 1; // (fn, ft1, ft2) per contact, then α
    let ia = 3 * nc;
    let (mut ri, mut ci, mut vv) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    // Equality rows: 6 per block.
    let neq = 6 * blocks.len();
    b.resize(neq, 0.0);
    for (k, c) in contacts.iter().enumerate() {
        let (t1, t2) = tangent_basis(&c.normal);
        let basis = [c.normal, t1, t2];
        for (body, sign) in [(c.a, -1.0), (c.b, 1.0)] {
            if let ContactBody::Block(j) = body {
                let arm = c.point - blocks[j].com;
                for (m, e) in basis.iter().enumerate() {
                    let f = e * sign;
                    let tq = arm.cross(&f);
                    for r in 0..3 {
                        ri.push(6 * j + r);
                        ci.push(3 * k + m);
                        vv.push(f[r]);
                        ri.push(6 * j + 3 + r);
                        ci.push(3 * k + m);
                        vv.push(tq[r]);
                    }
                }
            }
        }
    }
    for (j, blk) in blocks.iter().enumerate() {
        let w = blk.mass * cfg.gravity;
        // Σf + α w d − w z = 0  →  Σf + α w d = w z
        for r in 0..3 {
            ri.push(6 * j + r);
            ci.push(ia);
            vv.push(w * dir[r]);
        }
        b[6 * j + 2] = w;
    }
    // Cone rows: s = (μ fn, ft1, ft2) ∈ SOC  ⇔  −[μ fn, ft1, ft2] + s = 0.
    let mut row = neq;
    for k in 0..nc {
        ri.push(row);
        ci.push(3 * k);
        vv.push(-cfg.friction);
        ri.push(row + 1);
        ci.push(3 * k + 1);
        vv.push(-1.0);
        ri.push(row + 2);
        ci.push(3 * k + 2);
        vv.push(-1.0);
        b.extend([0.0, 0.0, 0.0]);
        row += 3;
    }
    // Bounds −cap ≤ α ≤ cap.
    ri.push(row);
    ci.push(ia);
    vv.push(1.0);
    ri.push(row + 1);
    ci.push(ia);
    vv.push(-1.0);
    b.extend([cfg.max_load_factor, cfg.max_load_factor]);
    let m = row + 2;
    // Scale rows of the equality block by 1/w for conditioning.
    for (idx, &r) in ri.iter().enumerate() {
        if r < neq {
            let s = 1.0 / (blocks[r / 6].mass * cfg.gravity).max(1e-12);
            vv[idx] *= s;
        }
    }
    for (r, bi) in b.iter_mut().enumerate().take(neq) {
        *bi /= (blocks[r / 6].mass * cfg.gravity).max(1e-12);
    }
    let a = CscMatrix::new_from_triplets(m, nx, ri, ci, vv);
    let p = CscMatrix::<f64>::zeros((nx, nx));
    let mut q = vec![0.0; nx];
    q[ia] = -1.0;
    let mut cones = vec![SupportedConeT::ZeroConeT(neq)];
    cones.extend((0..nc).map(|_| SupportedConeT::SecondOrderConeT(3)));
    cones.push(SupportedConeT::NonnegativeConeT(2));
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .build()
        .ok()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Some(solver.solution.x[ia]),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Some(-cfg.max_load_factor)
        }
        _ => None,
    }
}

/// Checks static equilibrium of `blocks` held by `contacts` and computes the stability
/// margin.
///
/// # Errors
/// Invalid config, no block, a contact referring to a missing block or with a
/// non-finite/zero normal, a non-positive mass.
///
/// # Example
/// ```
/// use drystone_planner::equilibrium::*;
/// use nalgebra::{Point3, Vector3};
/// // A 1 m cube resting on the ground on its four bottom corners.
/// let blocks = [Block { mass: 100.0, com: Point3::new(0.0, 0.0, 0.5) }];
/// let contacts: Vec<Contact> = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
///     .iter()
///     .map(|&(x, y)| Contact {
///         point: Point3::new(x, y, 0.0),
///         normal: Vector3::z(),
///         a: ContactBody::Ground,
///         b: ContactBody::Block(0),
///     })
///     .collect();
/// let r = check_equilibrium(&blocks, &contacts, &EquilibriumConfig::default()).unwrap();
/// assert!(r.stable);
/// // it slides (μ = 0.6) before it tips (half-width / height = 1)
/// assert!((r.margin - 0.6).abs() < 1e-3);
/// ```
pub fn check_equilibrium(
    blocks: &[Block],
    contacts: &[Contact],
    cfg: &EquilibriumConfig,
) -> Result<EquilibriumReport> {
    cfg.validate()?;
    if blocks.is_empty() {
        return Err(PlannerError::InvalidInput {
            what: "equilibrium blocks".into(),
            reason: "no block".into(),
        });
    }
    for (i, bl) in blocks.iter().enumerate() {
        if !(bl.mass.is_finite() && bl.mass > 0.0 && bl.com.coords.iter().all(|c| c.is_finite())) {
            return Err(PlannerError::InvalidInput {
                what: format!("block {i}"),
                reason: "mass must be positive and the centre of mass finite".into(),
            });
        }
    }
    let mut unit = Vec::with_capacity(contacts.len());
    for (k, c) in contacts.iter().enumerate() {
        let n = c.normal.norm();
        let bad_ref = [c.a, c.b]
            .iter()
            .any(|b| matches!(b, ContactBody::Block(j) if *j >= blocks.len()));
        if !(n.is_finite() && n > 1e-12) || bad_ref || !c.point.coords.iter().all(|x| x.is_finite())
        {
            return Err(PlannerError::InvalidInput {
                what: format!("contact {k}"),
                reason: "needs a finite point, a non-zero finite normal and existing blocks".into(),
            });
        }
        unit.push(Contact {
            normal: c.normal / n,
            ..*c
        });
    }
    let mut per_direction = Vec::with_capacity(cfg.n_directions);
    let mut failures = 0;
    for i in 0..cfg.n_directions {
        let th = 2.0 * std::f64::consts::PI * i as f64 / cfg.n_directions as f64;
        let d = Vector3::new(th.cos(), th.sin(), 0.0);
        match max_load_factor(blocks, &unit, &d, cfg) {
            Some(a) => per_direction.push((d, a)),
            None => failures += 1,
        }
    }
    let (weakest_direction, margin) = per_direction
        .iter()
        .copied()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((Vector3::x(), -cfg.max_load_factor));
    Ok(EquilibriumReport {
        margin,
        stable: margin >= -1e-6,
        weakest_direction,
        per_direction,
        solver_failures: failures,
    })
}

/// A stone of an assembly for [`assembly_equilibrium`]: mesh in its centre-of-mass frame,
/// mass, and world pose.
#[derive(Debug, Clone, Copy)]
pub struct AssemblyStone<'a> {
    /// Mesh with the origin at the centre of mass.
    pub mesh: &'a StoneMesh,
    /// Mass (kg).
    pub mass: f64,
    /// Pose of the centre-of-mass frame in the world.
    pub pose: Isometry3<f64>,
}

/// Contact points of an assembly (stones and an optional ground plane z = `ground_z`),
/// from rapier's narrow phase on the stones' convex hulls, keeping points with a gap up
/// to `max_gap` (m). Non-convex stones are approximated by their hulls.
///
/// # Errors
/// A mesh whose hull is degenerate.
pub fn assembly_contacts(
    stones: &[AssemblyStone<'_>],
    ground_z: Option<f64>,
    max_gap: f64,
) -> Result<Vec<Contact>> {
    let mut world = new_world(1.0 / 240.0);
    let ground = ground_z.map(|z| add_ground(&mut world, z, 0.5));
    let mut colls = Vec::with_capacity(stones.len());
    for s in stones {
        let mp = MassProperties {
            volume: 1.0,
            mass: s.mass.max(1e-9),
            com: Point3::origin(),
            inertia_com: nalgebra::Matrix3::identity(),
        };
        let phys = PhysStone::new(s.mesh, mp)?;
        colls.push(add_stone(&mut world, &phys, &s.pose, RigidBodyType::Dynamic, 0.5).1);
    }
    world.detect_collisions(&(), &());
    let mut out = Vec::new();
    for (j, &cj) in colls.iter().enumerate() {
        if let Some(g) = ground {
            for c in contacts_between(&world, g, cj, max_gap) {
                out.push(Contact {
                    point: c.point,
                    normal: c.normal,
                    a: ContactBody::Ground,
                    b: ContactBody::Block(j),
                });
            }
        }
        for (i, &ci) in colls.iter().enumerate().take(j) {
            for c in contacts_between(&world, ci, cj, max_gap) {
                out.push(Contact {
                    point: c.point,
                    normal: c.normal,
                    a: ContactBody::Block(i),
                    b: ContactBody::Block(j),
                });
            }
        }
    }
    Ok(out)
}

/// [`assembly_contacts`] followed by [`check_equilibrium`].
///
/// # Errors
/// As the two functions.
pub fn assembly_equilibrium(
    stones: &[AssemblyStone<'_>],
    ground_z: Option<f64>,
    max_gap: f64,
    cfg: &EquilibriumConfig,
) -> Result<EquilibriumReport> {
    let contacts = assembly_contacts(stones, ground_z, max_gap)?;
    let blocks: Vec<Block> = stones
        .iter()
        .map(|s| Block {
            mass: s.mass,
            com: Point3::from(s.pose.translation.vector),
        })
        .collect();
    check_equilibrium(&blocks, &contacts, cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_contacts(
        cx: f64,
        cy: f64,
        hx: f64,
        hy: f64,
        z: f64,
        a: ContactBody,
        b: ContactBody,
    ) -> Vec<Contact> {
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(sx, sy)| Contact {
                point: Point3::new(cx + sx * hx, cy + sy * hy, z),
                normal: Vector3::z(),
                a,
                b,
            })
            .collect()
    }

    #[test]
    fn tall_box_tips_before_sliding() {
        // half-width 0.1, CoM height 0.5: tipping at α = 0.2 < μ
        let blocks = [Block {
            mass: 10.0,
            com: Point3::new(0.0, 0.0, 0.5),
        }];
        let c = square_contacts(
            0.0,
            0.0,
            0.1,
            0.1,
            0.0,
            ContactBody::Ground,
            ContactBody::Block(0),
        );
        let r = check_equilibrium(&blocks, &c, &EquilibriumConfig::default()).unwrap();
        assert!(r.stable);
        assert!((r.margin - 0.2).abs() < 2e-3, "margin {}", r.margin);
        assert_eq!(r.solver_failures, 0);
    }

    #[test]
    fn cantilever_beyond_com_is_rejected() {
        // lower block 1 x 1 x 1 on ground; upper block CoM at x = 0.7 beyond the edge x = 0.5
        let blocks = [
            Block {
                mass: 100.0,
                com: Point3::new(0.0, 0.0, 0.5),
            },
            Block {
                mass: 100.0,
                com: Point3::new(0.7, 0.0, 1.25),
            },
        ];
        let mut c = square_contacts(
            0.0,
            0.0,
            0.5,
            0.5,
            0.0,
            ContactBody::Ground,
            ContactBody::Block(0),
        );
        // overlap region x ∈ [0.2, 0.5]
        c.extend(square_contacts(
            0.35,
            0.0,
            0.15,
            0.5,
            1.0,
            ContactBody::Block(0),
            ContactBody::Block(1),
        ));
        let r = check_equilibrium(&blocks, &c, &EquilibriumConfig::default()).unwrap();
        assert!(!r.stable, "margin {}", r.margin);
        // shift the upper CoM back over the support: stable again
        let blocks2 = [
            blocks[0],
            Block {
                com: Point3::new(0.4, 0.0, 1.25),
                ..blocks[1]
            },
        ];
        let r2 = check_equilibrium(&blocks2, &c, &EquilibriumConfig::default()).unwrap();
        assert!(r2.stable, "margin {}", r2.margin);
    }

    #[test]
    fn bad_input_errors() {
        let cfg = EquilibriumConfig::default();
        assert!(check_equilibrium(&[], &[], &cfg).is_err());
        let blocks = [Block {
            mass: 1.0,
            com: Point3::origin(),
        }];
        let c = [Contact {
            point: Point3::origin(),
            normal: Vector3::z(),
            a: ContactBody::Ground,
            b: ContactBody::Block(3),
        }];
        assert!(check_equilibrium(&blocks, &c, &cfg).is_err());
        let bad = EquilibriumConfig {
            friction: 0.0,
            ..cfg
        };
        assert!(check_equilibrium(&blocks, &[], &bad).is_err());
        // no contacts: a free block falls
        let r = check_equilibrium(&blocks, &[], &cfg).unwrap();
        assert!(!r.stable);
    }
}
