//! Session 33: the planner's ICP refinements go to the port as one batch
//! (`WallPorts::align_batch`), at most `WallConfig::align_candidates` of them, the cheapest
//! geometric survivors.

use drystone_planner::mesh::StoneMesh;
use drystone_planner::wall::{
    AlignJob, AlignResult, AsBuilt, ElevationMap, WallConfig, WallPlanStatus, WallPorts, WallStone,
    WallTarget, plan_next_stone,
};
use nalgebra::{Isometry3, Point3, Vector3};

/// A port that "aligns" by returning the initial pose (not converged) and records the
/// size of every batch.
#[derive(Default)]
struct Recorder {
    batches: Vec<usize>,
}

impl WallPorts for Recorder {
    fn align_batch(&mut self, jobs: &[AlignJob<'_>]) -> drystone_planner::Result<Vec<AlignResult>> {
        self.batches.push(jobs.len());
        Ok(jobs
            .iter()
            .map(|j| AlignResult {
                pose: j.initial,
                rms: f64::NAN,
                converged: false,
            })
            .collect())
    }
    fn aligns(&self) -> bool {
        true
    }
}

/// A port with only `align`: the trait's default `align_batch` calls it once per job.
#[derive(Default)]
struct Singles {
    calls: usize,
}

impl WallPorts for Singles {
    fn align(
        &mut self,
        _source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> drystone_planner::Result<AlignResult> {
        assert!(
            !target.is_empty(),
            "the target holds the ground around the candidate"
        );
        self.calls += 1;
        Ok(AlignResult {
            pose: *initial,
            rms: f64::NAN,
            converged: false,
        })
    }
    fn aligns(&self) -> bool {
        true
    }
}

fn request() -> (WallTarget, AsBuilt, Vec<WallStone>) {
    let target = WallTarget::double_faced(2.0, 1.0, 0.8, 0.6, Isometry3::identity()).unwrap();
    let terrain = ElevationMap::flat(-1.5, -2.0, 1.5, 2.0, 0.1, 0.0).unwrap();
    let stones = [(0.5, 0.4, 0.3), (0.45, 0.35, 0.3), (0.4, 0.4, 0.25)]
        .iter()
        .enumerate()
        .map(|(i, &(x, y, z))| {
            WallStone::new(
                format!("box{i}"),
                &StoneMesh::cuboid(Vector3::new(x, y, z)),
                2700.0,
            )
            .unwrap()
        })
        .collect();
    (
        target,
        AsBuilt {
            terrain,
            placed: vec![],
        },
        stones,
    )
}

fn cfg(align_candidates: usize) -> WallConfig {
    WallConfig {
        max_physics_candidates: 2,
        prescreen_candidates: 4,
        align_candidates,
        ..WallConfig::default()
    }
}

#[test]
fn every_survivor_is_refined_in_one_batch_unless_budgeted() {
    let (t, ab, inv) = request();
    let mut all = Recorder::default();
    let plan_all = plan_next_stone(&t, &ab, &inv, &cfg(0), &mut all).unwrap();
    assert_eq!(plan_all.status, WallPlanStatus::Planned);
    // one batch per band the planner tried, each holding that band's geometric survivors
    assert!(!all.batches.is_empty());
    let most = *all.batches.iter().max().unwrap();
    assert!(most > 3, "survivors refined: {:?}", all.batches);
    // a budget of 3: no batch larger than 3, and since nothing converged the plan is the same
    let mut few = Recorder::default();
    let plan_few = plan_next_stone(&t, &ab, &inv, &cfg(3), &mut few).unwrap();
    assert!(few.batches.iter().all(|&n| n <= 3), "{:?}", few.batches);
    assert_eq!(few.batches.len(), all.batches.len());
    assert_eq!(plan_few.stone, plan_all.stone);
    assert_eq!(plan_few.t_world_stone, plan_all.t_world_stone);
}

#[test]
fn the_default_batch_calls_align_once_per_job() {
    let (t, ab, inv) = request();
    let mut batched = Recorder::default();
    plan_next_stone(&t, &ab, &inv, &cfg(5), &mut batched).unwrap();
    let mut singles = Singles::default();
    plan_next_stone(&t, &ab, &inv, &cfg(5), &mut singles).unwrap();
    assert!(singles.calls > 0);
    assert_eq!(singles.calls, batched.batches.iter().sum::<usize>());
}
