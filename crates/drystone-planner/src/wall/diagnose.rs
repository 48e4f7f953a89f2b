//! Why a stone was not placed: the furthest pipeline stage each inventory stone's
//! candidates reached in one planning call (over every rim band it tried).

use std::collections::BTreeMap;

use super::{CandidateOutcome, CandidateReport};

/// The ground-map support of a simulated candidate at the pose it was fitted in, before
/// physics (session 18, reporting only): what the geometric support test saw, to compare
/// the candidates that came to rest with those that fell.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct FitSupport {
    /// Light-hull vertices within `WallConfig::support_tolerance` of the ground map.
    pub touching: usize,
    /// Signed distance (m) of the CoM's vertical projection inside the polygon of the
    /// touching vertices (negative: outside); `None` with fewer than three touching
    /// vertices or a polygon of zero area.
    pub com_inside_m: Option<f64>,
    /// Steepest ground-map slope (degrees from horizontal) under a touching vertex.
    pub max_slope_deg: f64,
    /// Fraction of the touching vertices whose ground slope exceeds the friction angle
    /// (atan of `WallConfig::friction`).
    pub steep_fraction: f64,
    /// Distinct supporters under the touching vertices (the terrain counts as one, each
    /// placed stone as one).
    pub supporters: usize,
}

/// The furthest stage a stone's candidates reached in a planning call, in pipeline
/// order (later = closer to being placed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[non_exhaustive]
pub enum FailureStage {
    /// No pose was fitted for the stone at all (no descriptor match, no resting or
    /// valley orientation).
    NoFit,
    /// Every fitted pose tilted the stone's vertical more than `WallConfig::max_tilt`
    /// (session 21).
    Tilted,
    /// Every fitted pose protruded beyond a goal face, the wall ends or the top: the
    /// stone is too big for the space left at the selected rim points.
    OutsideTarget,
    /// Inside the target, but every pose lay above the course band (course rule,
    /// session 7): the stone found no place in the lowest course.
    AboveCourse,
    /// Inside the target, but every pose failed a static heuristic (d/h, top normal,
    /// ground-map support) and physics was not asked to judge it.
    Heuristics,
    /// A geometric survivor that was never simulated: cut by the simulation budget
    /// (`prescreen_candidates`, `max_physics_candidates` × `max_physics_rounds`).
    NotSimulated,
    /// Simulated, but did not come to rest, or moved / turned too far.
    Unsettled,
    /// Came to rest but pushed a neighbour, or its equilibrium margin was too low.
    NeighbourOrMargin,
    /// Feasible, but refused by the robustness check (`WallConfig::robust_variants`,
    /// session 22).
    NotRobust,
    /// Feasible with its neighbours, but moved the wall in the whole-wall check.
    WallMoved,
    /// Feasible and passed every check, but another candidate was cheaper.
    Feasible,
    /// Chosen.
    Chosen,
}

impl FailureStage {
    /// The stage a single candidate reached.
    pub fn of(outcome: &CandidateOutcome) -> Self {
        match outcome {
            CandidateOutcome::OutsideTarget(_) | CandidateOutcome::BeyondEnds => {
                Self::OutsideTarget
            }
            CandidateOutcome::AboveCourse(_) => Self::AboveCourse,
            CandidateOutcome::Tilted(_) => Self::Tilted,
            CandidateOutcome::NoSupport(_)
            | CandidateOutcome::DepthRatio(_)
            | CandidateOutcome::TopNormal(..) => Self::Heuristics,
            CandidateOutcome::NotSimulated => Self::NotSimulated,
            CandidateOutcome::Unsettled(..) => Self::Unsettled,
            CandidateOutcome::NeighbourMoved(_) | CandidateOutcome::Unstable(_) => {
                Self::NeighbourOrMargin
            }
            CandidateOutcome::NotRobust(..) => Self::NotRobust,
            CandidateOutcome::WallMoved(..) => Self::WallMoved,
            CandidateOutcome::Feasible => Self::Feasible,
            CandidateOutcome::Chosen => Self::Chosen,
        }
    }
}

/// One inventory stone's fate in a planning call.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StoneStage {
    /// Index of the stone in the inventory.
    pub stone: usize,
    /// The furthest stage any of its candidates reached.
    pub stage: FailureStage,
    /// Its candidates over all rim bands of the call.
    pub candidates: usize,
    /// How many of them reached each stage (by the stage's name).
    pub by_stage: BTreeMap<String, usize>,
}

/// Per-stone furthest stage over the reports of every band of a call; stones without
/// any report are [`FailureStage::NoFit`].
pub(crate) fn stone_stages(n_stones: usize, reports: &[CandidateReport]) -> Vec<StoneStage> {
    let mut out: Vec<StoneStage> = (0..n_stones)
        .map(|stone| StoneStage {
            stone,
            stage: FailureStage::NoFit,
            candidates: 0,
            by_stage: BTreeMap::new(),
        })
        .collect();
    for r in reports {
        let Some(s) = out.get_mut(r.stone) else {
            continue;
        };
        let st = FailureStage::of(&r.outcome);
        s.candidates += 1;
        s.stage = s.stage.max(st);
        *s.by_stage.entry(format!("{st:?}")).or_insert(0) += 1;
    }
    out
}

/// Number of stones per furthest stage (by the stage's name).
pub fn stage_counts(stages: &[StoneStage]) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for s in stages {
        *m.entry(format!("{:?}", s.stage)).or_insert(0) += 1;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wall::{CandidateRoute, WallCostTerms};
    use nalgebra::Isometry3;

    fn report(stone: usize, outcome: CandidateOutcome) -> CandidateReport {
        CandidateReport {
            route: CandidateRoute::Resting,
            on_edge: false,
            physics_support: false,
            stone,
            face: 0,
            rim_point: [0.0; 3],
            t_world_stone: Isometry3::identity(),
            terms: WallCostTerms::default(),
            margin: None,
            outcome,
            fit_support: None,
        }
    }

    #[test]
    fn the_furthest_stage_wins_and_missing_stones_have_no_fit() {
        let reports = vec![
            report(0, CandidateOutcome::OutsideTarget(0.1)),
            report(0, CandidateOutcome::Unsettled(0.2, 0.1, 0.5)),
            report(0, CandidateOutcome::NoSupport(3)),
            report(2, CandidateOutcome::BeyondEnds),
            report(2, CandidateOutcome::WallMoved(0.01, 0.0)),
            report(7, CandidateOutcome::Chosen),
        ];
        let s = stone_stages(3, &reports);
        assert_eq!(s.len(), 3);
        assert_eq!(s[0].stage, FailureStage::Unsettled);
        assert_eq!(s[0].candidates, 3);
        assert_eq!(s[0].by_stage.get("Heuristics"), Some(&1));
        assert_eq!(s[1].stage, FailureStage::NoFit);
        assert_eq!(s[1].candidates, 0);
        assert_eq!(s[2].stage, FailureStage::WallMoved);
        let c = stage_counts(&s);
        assert_eq!(c.get("Unsettled"), Some(&1));
        assert_eq!(c.get("NoFit"), Some(&1));
        assert_eq!(c.get("WallMoved"), Some(&1));
    }
}
