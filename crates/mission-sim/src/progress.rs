//! Terminal progress of a mission: stone k of n, stage, elapsed time and ETA, and the summary
//! table printed at the end. Output goes to stderr so stdout stays free for machine output.

use std::io::Write;
use std::time::Instant;

/// Progress of a mission over `total` work items (stones).
#[derive(Debug, Clone)]
pub struct Progress {
    start: Instant,
    total: usize,
    done: usize,
    quiet: bool,
}

/// `m:ss` for a duration in seconds.
pub fn clock(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}", s / 60, s % 60)
}

impl Progress {
    /// Starts the clock; `quiet` suppresses all output (tests).
    pub fn new(total: usize, quiet: bool) -> Self {
        Progress {
            start: Instant::now(),
            total,
            done: 0,
            quiet,
        }
    }

    /// Seconds since the start.
    pub fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Estimated seconds left, from the mean time per finished item (None before the first).
    pub fn eta(&self) -> Option<f64> {
        (self.done > 0).then(|| {
            self.elapsed() / self.done as f64 * (self.total.saturating_sub(self.done)) as f64
        })
    }

    /// Marks one more item finished.
    pub fn finish_item(&mut self) {
        self.done = (self.done + 1).min(self.total);
    }

    /// The status line for item `k` (1-based) in `stage`.
    pub fn line(&self, phase: &str, k: usize, stage: &str) -> String {
        let eta = self.eta().map(clock).unwrap_or_else(|| "?".into());
        format!(
            "[{phase} {k}/{}] {stage:<22} elapsed {}  ETA {eta}",
            self.total,
            clock(self.elapsed())
        )
    }

    /// Prints the status line (overwriting the previous one on a terminal).
    pub fn show(&self, phase: &str, k: usize, stage: &str) {
        if !self.quiet {
            let mut e = std::io::stderr();
            let _ = writeln!(e, "{}", self.line(phase, k, stage));
        }
    }

    /// Prints a free-form message.
    pub fn note(&self, msg: &str) {
        if !self.quiet {
            eprintln!("  {msg}");
        }
    }
}

/// A two-column table with aligned columns.
pub fn summary_table(rows: &[(String, String)]) -> String {
    let w = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    let v = rows.iter().map(|r| r.1.len()).max().unwrap_or(0);
    let bar = format!("+-{}-+-{}-+\n", "-".repeat(w), "-".repeat(v));
    let mut out = bar.clone();
    for (k, val) in rows {
        out.push_str(&format!("| {k:<w$} | {val:>v$} |\n"));
    }
    out.push_str(&bar);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eta_and_table() {
        let mut p = Progress::new(4, true);
        assert!(p.eta().is_none());
        p.finish_item();
        assert!(p.eta().is_some());
        assert!(p.line("stone", 2, "plan").starts_with("[stone 2/4] plan"));
        assert_eq!(clock(125.0), "2:05");
        let t = summary_table(&[("a".into(), "1".into()), ("bbb".into(), "22".into())]);
        assert!(t.contains("| a   |  1 |"), "{t}");
    }
}
