//! The ports the wall planner calls, served by the mission (ICP through the robot's aligner).

use std::time::Instant;

use drystone_planner::wall::{AlignJob, AlignResult, WallPorts};
use mission_sim::adapters::IcpAlign;
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

/// Ports of the wall planner: pcseg's FPFH-style descriptors are not exposed as a
/// rotation-invariant per-point call on arbitrary query points, so the planner's built-in
/// SPFH is kept; ICP refinement is icp-slam's through [`IcpAlign`].
pub struct PlannerPorts {
    pub(crate) icp: IcpAlign,
    /// ICP calls made through the port so far.
    pub(crate) align_calls: usize,
    /// Wall-clock seconds spent in them (a batch counts once, however many threads ran it).
    pub(crate) align_seconds: f64,
}

impl PlannerPorts {
    /// The mission's planner ports around an ICP adapter.
    pub fn new(icp: IcpAlign) -> Self {
        PlannerPorts {
            icp,
            align_calls: 0,
            align_seconds: 0.0,
        }
    }

    /// ICP calls made through the port so far.
    pub fn align_calls(&self) -> usize {
        self.align_calls
    }
}

/// One ICP refinement of a candidate pose: source in the stone frame, target in the world.
fn refine(
    icp: &IcpAlign,
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    initial: &Isometry3<f64>,
) -> AlignResult {
    // the target is the planner's ground map around the candidate (a 5 cm grid, ≈ 1300
    // nodes): a 10 cm grid carries the same surface for a 0.5–1 m stone at a quarter of
    // the normal-estimation and nearest-neighbour cost
    let thinned = pcseg::filters::voxel_grid(target, 0.1, 1).map(|r| r.0);
    let target = thinned.as_deref().unwrap_or(target);
    match icp.refine(source, target, initial) {
        Ok(r) => AlignResult {
            pose: r.transform,
            rms: r.rmse,
            converged: r.converged(),
        },
        Err(_) => AlignResult {
            pose: *initial,
            rms: f64::NAN,
            converged: false,
        },
    }
}

impl WallPorts for PlannerPorts {
    fn align(
        &mut self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> drystone_planner::Result<AlignResult> {
        let t0 = Instant::now();
        let r = refine(&self.icp, source, target, initial);
        self.align_calls += 1;
        self.align_seconds += t0.elapsed().as_secs_f64();
        Ok(r)
    }
    /// The jobs in parallel: each refinement is independent and deterministic, so the
    /// results are those of [`WallPorts::align`] in turn.
    fn align_batch(&mut self, jobs: &[AlignJob<'_>]) -> drystone_planner::Result<Vec<AlignResult>> {
        let t0 = Instant::now();
        let icp = &self.icp;
        let out = jobs
            .par_iter()
            .map(|j| refine(icp, j.source, &j.target, &j.initial))
            .collect();
        self.align_calls += jobs.len();
        self.align_seconds += t0.elapsed().as_secs_f64();
        Ok(out)
    }
    fn aligns(&self) -> bool {
        true
    }
}
