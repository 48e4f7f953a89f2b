//! The double-faced dry-stone wall mission with HEAP in a simulated site (chapter 7)
//!
//! **Status: not yet implemented** — see the mission issue. Exits non-zero so nobody
//! mistakes this for a result.

fn main() -> std::process::ExitCode {
    eprintln!(
        "wall_mission: not yet implemented (the missions issue fills it); no report was written"
    );
    std::process::ExitCode::from(2)
}
