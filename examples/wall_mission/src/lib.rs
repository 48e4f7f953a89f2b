//! The double-faced dry-stone wall mission with HEAP in a simulated site (chapter 7).
//!
//! [`run`] executes the whole loop of DESIGN.md ("Data flow of the wall mission"):
//! swing mapping with the cabin LiDARs, registration of a drone cloud, segmentation into
//! stones, per stone an initial grasp on its segment, pick, in-gripper spin scan,
//! reconstruction and set-down with ICP re-localisation; then stone by stone the wall
//! planner, grasp planning at pick and place, pick with slip detection and regrasp, in-hand
//! ICP refinement, transfer along IK-checked Hermite paths, release, settling in rapier,
//! rescan and ICP refinement of the placed pose. `report.json` is rewritten after every
//! stone.
//!
//! The robot's side of the loop ([`Robot`]) only ever sees sensor data and what it built
//! from them; the simulator's truth ([`mission_sim::site::Site`]) is read for physics,
//! sensing and, at the end, for scoring the report.

pub use mission_sim::field::{DENSITY, Robot, World};

pub mod flip;
pub mod graspcheck;
pub mod harness;
pub mod planprobe;
pub mod regrip;
pub mod replay;
pub mod shapecheck;

mod as_built;
mod config;
mod diag;
mod inventory;
mod mission;
mod place;
mod ports;
mod recheck;
mod recon;
mod stock;
mod target;

pub use as_built::*;
pub use config::*;
pub use diag::*;
pub use inventory::*;
pub use mission::*;
pub use place::*;
pub use ports::*;
pub use recon::*;
pub use stock::*;
pub use target::*;

/// Everything that can stop a mission before it starts (bad input) or break it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MissionError {
    /// Bad command-line / configuration input.
    #[error("invalid input: {0}")]
    Input(String),
    /// The output folder cannot be written.
    #[error("cannot write the output folder {path}: {reason}")]
    Output {
        /// The folder.
        path: String,
        /// Why.
        reason: String,
    },
    /// A library call failed in a way the mission cannot route around.
    #[error("{stage}: {reason}")]
    Stage {
        /// Where.
        stage: &'static str,
        /// What.
        reason: String,
    },
}

impl From<mission_sim::SimError> for MissionError {
    fn from(e: mission_sim::SimError) -> Self {
        match e {
            mission_sim::SimError::Stage { stage, reason } => MissionError::Stage { stage, reason },
            other => MissionError::Stage {
                stage: "simulation",
                reason: other.to_string(),
            },
        }
    }
}

fn stage_err(stage: &'static str) -> impl Fn(String) -> MissionError {
    move |reason| MissionError::Stage { stage, reason }
}
