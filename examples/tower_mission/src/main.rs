//! The vertical stone tower mission with the 6-DoF SEA arm (chapter 6)
//!
//! **Status: not yet implemented** — see the mission issue. Exits non-zero so nobody
//! mistakes this for a result.

fn main() -> std::process::ExitCode {
    eprintln!(
        "tower_mission: not yet implemented (the missions issue fills it); no report was written"
    );
    std::process::ExitCode::from(2)
}
