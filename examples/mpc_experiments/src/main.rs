//! Chapter 3 experiments: stiffness, tracking, model mismatch, reference steps
//!
//! **Status: not yet implemented** — see the mission issue. Exits non-zero so nobody
//! mistakes this for a result.

fn main() -> std::process::ExitCode {
    eprintln!(
        "mpc_experiments: not yet implemented (the missions issue fills it); no report was written"
    );
    std::process::ExitCode::from(2)
}
