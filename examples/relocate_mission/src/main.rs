//! Map, segment, register, grasp and relocate stones repeatedly (chapter 4)
//!
//! **Status: not yet implemented** — see the mission issue. Exits non-zero so nobody
//! mistakes this for a result.

fn main() -> std::process::ExitCode {
    eprintln!(
        "relocate_mission: not yet implemented (the missions issue fills it); no report was written"
    );
    std::process::ExitCode::from(2)
}
