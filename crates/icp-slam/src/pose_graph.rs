//! SE(3) pose graph (eq. 4.1) solved by Levenberg–Marquardt on the sparse normal
//! equations with faer's sparse Cholesky.
//!
//! Node 0 is fixed (gauge). Errors are `e_ij = log(z_ij⁻¹ · T_i⁻¹ · T_j)` with right
//! perturbations `T ← T·exp(δ)`, tangents `[translation; rotation]`. "Incremental" here
//! means warm start only: [`PoseGraph::optimize`] starts from the current estimates, so
//! after appending a node (initialised by composing its odometry) one or two iterations
//! suffice. Per call the sparsity pattern and the symbolic Cholesky are built once; every
//! iteration re-linearises ALL edges and re-factorises numerically (no partial
//! re-linearisation).

use std::collections::VecDeque;

use faer::prelude::*;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use nalgebra::{DVector, Isometry3, Matrix6, Vector6};

use crate::error::{IcpError, Result, check_pose};
use crate::se3;

/// A relative-pose constraint between two nodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// Node `i`.
    pub from: usize,
    /// Node `j`.
    pub to: usize,
    /// Measured pose of `j` in `i` (`t_i_j`).
    pub measurement: Isometry3<f64>,
    /// 6×6 information matrix for `[translation; rotation]` (symmetric PSD).
    pub information: Matrix6<f64>,
}

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphConfig {
    /// Maximum LM iterations per call (default 10).
    pub max_iterations: usize,
    /// Stop when the largest step component is below this (default 1e-7).
    pub step_tolerance: f64,
    /// Initial LM damping, relative to the Hessian diagonal (default 1e-6).
    pub initial_lambda: f64,
    /// Also stop when an accepted step lowers the cost by less than this fraction of it
    /// (default 1e-9; 0 disables).
    pub cost_tolerance: f64,
}

impl Default for GraphConfig {
    fn default() -> Self {
        Self {
            max_iterations: 10,
            step_tolerance: 1e-7,
            initial_lambda: 1e-6,
            cost_tolerance: 1e-9,
        }
    }
}

/// What [`PoseGraph::optimize`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct OptimizeReport {
    /// Accepted + rejected LM iterations.
    pub iterations: usize,
    /// Cost `Σ eᵀΩe` before.
    pub initial_cost: f64,
    /// Cost after.
    pub final_cost: f64,
    /// True if the step tolerance was reached.
    pub converged: bool,
}

/// Nodes (poses in the graph's world frame) and edges.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    nodes: Vec<Isometry3<f64>>,
    edges: Vec<Edge>,
}

fn edge_error(ti: &Isometry3<f64>, tj: &Isometry3<f64>, z: &Isometry3<f64>) -> Vector6<f64> {
    se3::log(&(z.inverse() * ti.inverse() * tj))
}

impl PoseGraph {
    /// Empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append a node, returning its id. Errors on a non-finite pose.
    pub fn add_node(&mut self, pose: Isometry3<f64>) -> Result<usize> {
        check_pose("pose-graph node", &pose)?;
        self.nodes.push(se3::renormalize(&pose));
        Ok(self.nodes.len() - 1)
    }

    /// Append an edge, returning its id. Errors on unknown nodes, non-finite measurement
    /// or an information matrix that is not finite, symmetric PSD.
    pub fn add_edge(&mut self, edge: Edge) -> Result<usize> {
        let id = self.edges.len();
        for node in [edge.from, edge.to] {
            if node >= self.nodes.len() {
                return Err(IcpError::UnknownNode { edge: id, node });
            }
        }
        check_pose("pose-graph edge measurement", &edge.measurement)?;
        let om = &edge.information;
        let sym = (om - om.transpose()).norm() <= 1e-9 * (1.0 + om.norm());
        let psd = om.iter().all(|v| v.is_finite())
            && sym
            && om.symmetric_eigenvalues().min() >= -1e-9 * (1.0 + om.norm());
        if !psd || edge.from == edge.to {
            return Err(IcpError::InvalidInformation { edge: id });
        }
        self.edges.push(Edge {
            measurement: se3::renormalize(&edge.measurement),
            ..edge
        });
        Ok(id)
    }

    /// Node poses.
    pub fn nodes(&self) -> &[Isometry3<f64>] {
        &self.nodes
    }

    /// Edges.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Overwrite a node's current estimate (e.g. an initial guess).
    pub fn set_node(&mut self, id: usize, pose: Isometry3<f64>) -> Result<()> {
        check_pose("pose-graph node", &pose)?;
        match self.nodes.get_mut(id) {
            Some(n) => {
                *n = se3::renormalize(&pose);
                Ok(())
            }
            None => Err(IcpError::UnknownNode {
                edge: usize::MAX,
                node: id,
            }),
        }
    }

    /// Total cost `Σ eᵀ Ω e` at the current estimates.
    pub fn cost(&self) -> f64 {
        Self::cost_of(&self.nodes, &self.edges)
    }

    fn cost_of(nodes: &[Isometry3<f64>], edges: &[Edge]) -> f64 {
        edges
            .iter()
            .map(|e| {
                let r = edge_error(&nodes[e.from], &nodes[e.to], &e.measurement);
                (r.transpose() * e.information * r)[0]
            })
            .sum()
    }

    /// Error if some node is not connected (through edges) to node 0.
    pub fn check_connected(&self) -> Result<()> {
        let n = self.nodes.len();
        let mut adj = vec![Vec::new(); n];
        for e in &self.edges {
            adj[e.from].push(e.to);
            adj[e.to].push(e.from);
        }
        let mut seen = vec![false; n];
        let mut queue = VecDeque::from([0usize]);
        if n > 0 {
            seen[0] = true;
        }
        while let Some(a) = queue.pop_front() {
            for &b in &adj[a] {
                if !seen[b] {
                    seen[b] = true;
                    queue.push_back(b);
                }
            }
        }
        match seen.iter().position(|s| !s) {
            Some(node) => Err(IcpError::DisconnectedGraph { node }),
            None => Ok(()),
        }
    }

    /// Levenberg–Marquardt from the current estimates (warm start), node 0 fixed.
    ///
    /// Per call, the block sparsity pattern of the normal equations, its compressed-column
    /// structure and the symbolic Cholesky factorisation are built once; every iteration
    /// re-linearises all edges straight into that structure's value array and runs a
    /// numeric factorisation only.
    pub fn optimize(&mut self, cfg: &GraphConfig) -> Result<OptimizeReport> {
        self.check_connected()?;
        let initial_cost = self.cost();
        let mut report = OptimizeReport {
            iterations: 0,
            initial_cost,
            final_cost: initial_cost,
            converged: false,
        };
        let n = self.nodes.len();
        if n < 2 || self.edges.is_empty() {
            report.converged = true;
            return Ok(report);
        }
        let dim = 6 * (n - 1);
        let pattern = Pattern::new(&self.edges, n)?;
        let mut lambda = cfg.initial_lambda;
        let mut cost = initial_cost;
        while report.iterations < cfg.max_iterations {
            report.iterations += 1;
            let (values, g) = self.linearize(&pattern);
            let delta = pattern.solve(values, &g, dim, lambda)?;
            let max_step = delta.amax();
            let mut trial = self.nodes.clone();
            for (k, node) in trial.iter_mut().enumerate().skip(1) {
                let d = Vector6::from_iterator(delta.rows(6 * (k - 1), 6).iter().copied());
                *node = se3::renormalize(&(*node * se3::exp(&d)));
            }
            let new_cost = Self::cost_of(&trial, &self.edges);
            let mut small_gain = false;
            if new_cost <= cost {
                small_gain = cost - new_cost <= cfg.cost_tolerance * cost;
                self.nodes = trial;
                cost = new_cost;
                lambda = (lambda * 0.1).max(1e-12);
            } else {
                lambda *= 10.0;
            }
            if max_step < cfg.step_tolerance || small_gain {
                report.converged = true;
                break;
            }
        }
        report.final_cost = cost;
        Ok(report)
    }

    /// Lower triangle of the Gauss–Newton Hessian as the value array of `pattern`'s
    /// compressed-column structure, and the gradient (node 0 fixed, so variable `k − 1`
    /// is node `k`).
    fn linearize(&self, pattern: &Pattern) -> (Vec<f64>, DVector<f64>) {
        let n = self.nodes.len();
        let mut values = vec![0.0; pattern.nnz];
        let mut g = DVector::zeros(6 * (n - 1));
        for (e, slots) in self.edges.iter().zip(&pattern.edge_slots) {
            let (ti, tj) = (&self.nodes[e.from], &self.nodes[e.to]);
            let err = edge_error(ti, tj, &e.measurement);
            let jr_inv = Matrix6::identity() + 0.5 * se3::ad(&err);
            let jj = jr_inv;
            let ji = -jr_inv * se3::adjoint(&(tj.inverse() * ti));
            let om = &e.information;
            let vars = [(e.from, ji), (e.to, jj)];
            for (a, ja) in &vars {
                if *a == 0 {
                    continue;
                }
                let ga = ja.transpose() * om * err;
                let mut seg = g.rows_mut(6 * (a - 1), 6);
                seg += ga;
            }
            for (slot, (a, b)) in slots.iter().zip([(0, 0), (1, 1), (1, 0)]) {
                let Some(slot) = slot else { continue };
                let (row, col) = (&vars[a], &vars[b]);
                // the stored block is (larger variable, smaller variable)
                let h = if row.0 >= col.0 {
                    row.1.transpose() * om * col.1
                } else {
                    col.1.transpose() * om * row.1
                };
                let idx = &pattern.value_index[*slot];
                for (k, &pos) in idx.iter().enumerate() {
                    if pos != usize::MAX {
                        values[pos] += h[(k / 6, k % 6)];
                    }
                }
            }
        }
        (values, g)
    }
}

/// Block sparsity of the normal equations, built once per [`PoseGraph::optimize`] call:
/// the compressed-column structure of the lower triangle, where each 6×6 block's entries
/// go, and the symbolic Cholesky factorisation.
struct Pattern {
    /// Per edge: value slots of its (from, from), (to, to) and off-diagonal blocks
    /// (`None` for blocks of the fixed node 0).
    edge_slots: Vec<[Option<usize>; 3]>,
    /// Per block slot: position in the value array of entry `(r, c)` at `6 r + c`
    /// (`usize::MAX` above the diagonal of a diagonal block).
    value_index: Vec<[usize; 36]>,
    /// Positions of the diagonal entries in the value array.
    diagonal: Vec<usize>,
    nnz: usize,
    symbolic: SymbolicSparseColMat<usize>,
    llt: SymbolicLlt<usize>,
}

impl Pattern {
    fn new(edges: &[Edge], n: usize) -> Result<Self> {
        let dim = 6 * (n - 1);
        // block keys (column, row) with row >= column, variables = node - 1
        let key = |a: usize, b: usize| (a.min(b) - 1, a.max(b) - 1);
        let mut keys: Vec<(usize, usize)> = (1..n).map(|k| (k - 1, k - 1)).collect();
        for e in edges {
            if e.from != 0 && e.to != 0 {
                keys.push(key(e.from, e.to));
            }
        }
        keys.sort_unstable();
        keys.dedup();
        let slot_of = |k: (usize, usize)| keys.binary_search(&k).ok();
        let edge_slots = edges
            .iter()
            .map(|e| {
                let diag = |v: usize| {
                    if v == 0 {
                        None
                    } else {
                        slot_of((v - 1, v - 1))
                    }
                };
                let off = if e.from != 0 && e.to != 0 {
                    slot_of(key(e.from, e.to))
                } else {
                    None
                };
                [diag(e.from), diag(e.to), off]
            })
            .collect();
        // compressed columns: block column by block column, its blocks in row order
        let mut value_index = vec![[usize::MAX; 36]; keys.len()];
        let mut col_ptr = Vec::with_capacity(dim + 1);
        let mut row_idx = Vec::new();
        let mut diagonal = Vec::with_capacity(dim);
        col_ptr.push(0);
        let mut start = 0;
        while start < keys.len() {
            let bc = keys[start].0;
            let end = start + keys[start..].iter().take_while(|k| k.0 == bc).count();
            for c in 0..6 {
                for (slot, &(_, br)) in keys.iter().enumerate().take(end).skip(start) {
                    let r0 = if br == bc { c } else { 0 };
                    for r in r0..6 {
                        if br == bc && r == c {
                            diagonal.push(row_idx.len());
                        }
                        value_index[slot][6 * r + c] = row_idx.len();
                        row_idx.push(6 * br + r);
                    }
                }
                col_ptr.push(row_idx.len());
            }
            start = end;
        }
        let nnz = row_idx.len();
        let symbolic = SymbolicSparseColMat::new_checked(dim, dim, col_ptr, None, row_idx);
        let llt = SymbolicLlt::try_new(symbolic.as_ref(), faer::Side::Lower)
            .map_err(|e| IcpError::Solver(format!("symbolic Cholesky: {e:?}")))?;
        Ok(Self {
            edge_slots,
            value_index,
            diagonal,
            nnz,
            symbolic,
            llt,
        })
    }

    /// Solve `(H + λ·diag(H)) δ = −g` (damping floored at 1e-9 per diagonal entry).
    fn solve(
        &self,
        mut values: Vec<f64>,
        g: &DVector<f64>,
        dim: usize,
        lambda: f64,
    ) -> Result<DVector<f64>> {
        for &d in &self.diagonal {
            values[d] += lambda * values[d].abs().max(1e-9);
        }
        let h = SparseColMat::<usize, f64>::new(self.symbolic.clone(), values);
        let llt = Llt::try_new_with_symbolic(self.llt.clone(), h.as_ref(), faer::Side::Lower)
            .map_err(|e| {
                IcpError::Solver(format!("sparse Cholesky: {e} (under-constrained graph?)"))
            })?;
        let mut rhs = Mat::<f64>::from_fn(dim, 1, |i, _| -g[i]);
        llt.solve_in_place(rhs.as_mut());
        let out = DVector::from_fn(dim, |i, _| rhs[(i, 0)]);
        if out.iter().all(|v| v.is_finite()) {
            Ok(out)
        } else {
            Err(IcpError::Solver("non-finite step".into()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn info() -> Matrix6<f64> {
        Matrix6::identity() * 100.0
    }

    #[test]
    fn stored_poses_are_renormalised() {
        let q = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            1.01, 0.0, 0.0, 0.02,
        ));
        let p = Isometry3::from_parts(nalgebra::Translation3::new(1.0, 0.0, 0.0), q);
        let mut g = PoseGraph::new();
        let a = g.add_node(Isometry3::identity()).unwrap();
        let b = g.add_node(p).unwrap();
        g.add_edge(Edge {
            from: a,
            to: b,
            measurement: p,
            information: info(),
        })
        .unwrap();
        g.set_node(b, p * p).unwrap();
        g.optimize(&GraphConfig::default()).unwrap();
        for n in g.nodes() {
            assert!((n.rotation.norm() - 1.0).abs() < 1e-12);
        }
        assert!((g.edges()[0].measurement.rotation.norm() - 1.0).abs() < 1e-12);
        // the optimum is the (renormalised) measurement
        let d = g.nodes()[b].inverse() * se3::renormalize(&p);
        assert!(d.translation.vector.norm() < 1e-9 && d.rotation.angle() < 1e-9);
    }

    #[test]
    fn loop_closure_corrects_drift() {
        // square loop of 4 sides x 5 steps, odometry with a yaw bias, one loop closure
        let step = Isometry3::new(Vector3::new(1.0, 0.0, 0.0), Vector3::zeros());
        let turn = Isometry3::rotation(Vector3::z() * std::f64::consts::FRAC_PI_2);
        let mut truth = vec![Isometry3::identity()];
        let mut rel = Vec::new();
        for k in 0..20 {
            let r = if k % 5 == 4 { step * turn } else { step };
            rel.push(r);
            let last = *truth.last().unwrap();
            truth.push(last * r);
        }
        let bias = Isometry3::rotation(Vector3::z() * 0.02);
        let mut g = PoseGraph::new();
        g.add_node(Isometry3::identity()).unwrap();
        for (k, r) in rel.iter().enumerate() {
            let z = r * bias;
            let guess = g.nodes()[k] * z;
            g.add_node(guess).unwrap();
            g.add_edge(Edge {
                from: k,
                to: k + 1,
                measurement: z,
                information: info(),
            })
            .unwrap();
        }
        let drift = (g.nodes()[20].translation.vector - truth[20].translation.vector).norm();
        assert!(drift > 0.5, "{drift}");
        g.add_edge(Edge {
            from: 20,
            to: 0,
            measurement: truth[20].inverse(),
            information: info() * 100.0,
        })
        .unwrap();
        let rep = g.optimize(&GraphConfig::default()).unwrap();
        assert!(rep.final_cost < rep.initial_cost * 0.01, "{rep:?}");
        let after = (g.nodes()[20].translation.vector - truth[20].translation.vector).norm();
        assert!(after < 0.05, "{after}");
    }

    #[test]
    fn bad_graphs() {
        let mut g = PoseGraph::new();
        g.add_node(Isometry3::identity()).unwrap();
        g.add_node(Isometry3::identity()).unwrap();
        g.add_node(Isometry3::identity()).unwrap();
        let e = Edge {
            from: 0,
            to: 1,
            measurement: Isometry3::identity(),
            information: info(),
        };
        g.add_edge(e.clone()).unwrap();
        assert!(matches!(
            g.optimize(&GraphConfig::default()),
            Err(IcpError::DisconnectedGraph { node: 2 })
        ));
        assert!(g.add_edge(Edge { to: 7, ..e.clone() }).is_err());
        assert!(
            g.add_edge(Edge {
                information: -info(),
                ..e.clone()
            })
            .is_err()
        );
        let mut nan = Isometry3::identity();
        nan.translation.y = f64::NAN;
        assert!(g.add_node(nan).is_err());
        // rank-deficient information: the solver reports, does not panic
        g.add_edge(Edge {
            from: 1,
            to: 2,
            measurement: Isometry3::identity(),
            information: Matrix6::zeros(),
        })
        .unwrap();
        assert!(
            g.optimize(&GraphConfig {
                initial_lambda: 0.0,
                ..GraphConfig::default()
            })
            .is_err()
        );
    }
}
