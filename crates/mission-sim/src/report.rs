//! Mission reports: `report.json` (schema in the crate README), written again after every
//! stone so nothing is lost when a mission stops early; stage timers; an elevation SVG of the
//! as-built wall coloured by distance to the target face (Fig. 7.8 style).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::error::{Result, SimError};
use crate::grasp_costs::{CostTable, GraspCostLog, cost_table, grasp_costs_svg};

/// What happened to one stone.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct StoneRecord {
    /// Fixture / generator id of the stone (for the reader; the robot used `inventory_id`).
    pub name: String,
    /// Id in the robot's inventory.
    pub inventory_id: Option<u64>,
    /// "placed", "failed" or "skipped".
    pub status: String,
    /// Why it failed / was skipped.
    pub reason: Option<String>,
    /// Grasp attempts (jaw closings) for this stone, all stages.
    pub grasp_attempts: usize,
    /// Successful grasps (held through the lift).
    pub grasp_successes: usize,
    /// Slips detected.
    pub slips: usize,
    /// Reorientations executed.
    pub reorientations: usize,
    /// Planned pose (x, y, z, qx, qy, qz, qw) of the robot's stone model in the wall.
    pub planned_pose: Option<[f64; 7]>,
    /// ICP-refined pose after settling (the robot's estimate).
    pub refined_pose: Option<[f64; 7]>,
    /// |planned − refined| translation, m.
    pub placement_deviation_m: Option<f64>,
    /// How far the true stone moved while settling after release, m (simulator truth).
    pub settle_displacement_m: Option<f64>,
    /// Whether the true stone centre ended inside the target wall volume (+10 cm).
    pub in_wall: Option<bool>,
    /// Wall-clock seconds per stage for this stone.
    pub stage_seconds: BTreeMap<String, f64>,
    /// The costs of this stone's grasp plans and executed grasps, all stages
    /// ([`crate::grasp_costs`]).
    #[serde(skip_serializing_if = "GraspCostLog::is_empty")]
    pub grasp_costs: GraspCostLog,
}

/// The mission report; serialised as `report.json`.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Report {
    /// Mission name ("wall", "tower", "relocate").
    pub mission: String,
    /// Seed of the run.
    pub seed: u64,
    /// Stones available to the mission.
    pub stones_total: usize,
    /// Stones placed and left standing in the structure.
    pub stones_placed: usize,
    /// Placed stones whose true centre is outside the target volume.
    pub placements_out_of_wall: usize,
    /// Jaw closings in the build phase (pick for placement).
    pub grasp_attempts: usize,
    /// Grasps held through the lift in the build phase.
    pub grasp_successes: usize,
    /// Fraction of stones whose first build-phase grasp held.
    pub first_attempt_success: f64,
    /// Slips detected (load drop while lifting).
    pub slips: usize,
    /// Reorientations executed.
    pub reorientations: usize,
    /// Build-phase grasp attempts per placed stone.
    pub attempts_per_placement: f64,
    /// Mean |planned − ICP-refined| position of placed stones, m.
    pub placement_deviation_mean_m: f64,
    /// Mean |distance| of the as-built outer faces to the target faces, m (truth).
    pub face_deviation_mean_m: f64,
    /// Fraction of the target face area with the as-built face within 10 cm (truth).
    pub face_within_10cm_fraction: f64,
    /// No placed stone moved more than 2 cm in the final 5 s check (truth).
    pub stable: bool,
    /// Largest displacement in that check, m.
    pub max_settle_displacement_m: f64,
    /// (session 21) Wall mission: placed stones that had left the site at the final check
    /// (fell through the terrain or off its edge; simulator truth,
    /// [`crate::site::Site::stone_left`]). They stay counted in `stones_placed`; their
    /// `reason` says so, and the wall is not `stable`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub placed_left_site: Option<usize>,
    /// Median wall-clock seconds per stage over all stones.
    pub stage_seconds: BTreeMap<String, f64>,
    /// Wall-clock seconds of the whole run.
    pub wall_clock_s: f64,
    /// How the map was built (e.g. "swing scans fused with the known HEAP pose").
    pub mapping: String,
    /// Which planner placed the stones.
    pub planner: String,
    /// False while the mission is still running (the file is rewritten after every stone).
    pub complete: bool,
    /// Free-form notes (simplifications, warnings).
    pub notes: Vec<String>,
    /// Relocate mission: relocation rounds run without resetting the map.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rounds: Option<usize>,
    /// Relocate mission: inventory objects the robot still tracked (realigned by ICP after
    /// every release) at the end.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objects_tracked: Option<usize>,
    /// Normalised costs of the executed grasps that held against those that slipped, over
    /// all stones and stages (Table 5.4; [`crate::grasp_costs::cost_table`]).
    pub grasp_cost_table: CostTable,
    /// Per-stone records.
    pub stones: Vec<StoneRecord>,
}

impl Report {
    /// Recomputes the aggregate fields from the per-stone records (leaves face and stability
    /// fields alone).
    pub fn aggregate(&mut self) {
        let placed: Vec<&StoneRecord> = self
            .stones
            .iter()
            .filter(|s| s.status == "placed")
            .collect();
        self.stones_placed = placed.len();
        self.placements_out_of_wall = placed.iter().filter(|s| s.in_wall == Some(false)).count();
        self.grasp_attempts = self.stones.iter().map(|s| s.grasp_attempts).sum();
        self.grasp_successes = self.stones.iter().map(|s| s.grasp_successes).sum();
        self.slips = self.stones.iter().map(|s| s.slips).sum();
        self.reorientations = self.stones.iter().map(|s| s.reorientations).sum();
        let tried: Vec<&StoneRecord> = self
            .stones
            .iter()
            .filter(|s| s.grasp_attempts > 0)
            .collect();
        let first_ok = tried
            .iter()
            .filter(|s| s.grasp_successes > 0 && s.grasp_attempts == s.grasp_successes)
            .count();
        self.first_attempt_success = ratio(first_ok, tried.len());
        self.attempts_per_placement = if placed.is_empty() {
            0.0
        } else {
            placed.iter().map(|s| s.grasp_attempts).sum::<usize>() as f64 / placed.len() as f64
        };
        let dev: Vec<f64> = placed
            .iter()
            .filter_map(|s| s.placement_deviation_m)
            .collect();
        self.placement_deviation_mean_m = mean(&dev);
        let mut stages: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for s in &self.stones {
            for (k, v) in &s.stage_seconds {
                stages.entry(k.clone()).or_default().push(*v);
            }
        }
        self.stage_seconds = stages.into_iter().map(|(k, v)| (k, median(&v))).collect();
        self.grasp_cost_table = cost_table(&self.grasp_cost_logs());
    }

    /// The per-stone grasp-cost logs.
    pub fn grasp_cost_logs(&self) -> Vec<&GraspCostLog> {
        self.stones.iter().map(|s| &s.grasp_costs).collect()
    }

    /// Writes `report.json` into `dir` atomically (temporary file + rename), and
    /// `grasp_costs.svg` ([`grasp_costs_svg`]) once any grasp was planned.
    ///
    /// # Errors
    /// I/O errors with the path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = dir.join("report.json");
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| SimError::param("report", e.to_string()))?;
        write_atomic(&path, &text)?;
        let logs = self.grasp_cost_logs();
        if logs.iter().any(|l| !l.is_empty()) {
            write_atomic(&dir.join("grasp_costs.svg"), &grasp_costs_svg(&logs))?;
        }
        Ok(path)
    }
}

/// Writes `text` to `path` through a temporary file and a rename.
fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, text).map_err(|e| SimError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| SimError::io(path, e))?;
    Ok(())
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 { 0.0 } else { a as f64 / b as f64 }
}

/// Mean (0 for an empty slice).
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Median (0 for an empty slice).
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Accumulates wall-clock seconds per named stage.
#[derive(Debug, Clone, Default)]
pub struct StageTimer {
    /// Seconds per stage.
    pub seconds: BTreeMap<String, f64>,
}

impl StageTimer {
    /// Runs `f`, adding its duration to `stage`.
    pub fn time<T>(&mut self, stage: &str, f: impl FnOnce() -> T) -> T {
        let t0 = Instant::now();
        let out = f();
        *self.seconds.entry(stage.to_string()).or_default() += t0.elapsed().as_secs_f64();
        out
    }
}

/// A regular grid over a wall face: `values[j * nx + i]` is the signed distance of the
/// as-built face from the target at column `i` (along the wall) and row `j` (height), or
/// `None` where nothing was built.
#[derive(Debug, Clone, PartialEq)]
pub struct ElevationGrid {
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub nz: usize,
    /// Cell size, m.
    pub cell: f64,
    /// Values, row-major from the bottom row.
    pub values: Vec<Option<f64>>,
}

impl ElevationGrid {
    /// Fraction of cells with a value within `tol` of the target, over all cells.
    pub fn within_fraction(&self, tol: f64) -> f64 {
        let n = self.values.len();
        ratio(
            self.values
                .iter()
                .filter(|v| v.is_some_and(|d| d.abs() <= tol))
                .count(),
            n,
        )
    }

    /// Mean |value| over the cells with a value.
    pub fn mean_abs(&self) -> f64 {
        let v: Vec<f64> = self.values.iter().flatten().map(|d| d.abs()).collect();
        mean(&v)
    }
}

fn colour(d: f64) -> String {
    // 0 → green, 0.1 m → yellow, ≥ 0.3 m → red
    let t = (d.abs() / 0.3).clamp(0.0, 1.0);
    let (r, g) = if t < 1.0 / 3.0 {
        ((t * 3.0 * 255.0) as u8, 200u8)
    } else {
        (
            255u8,
            (200.0 * (1.0 - (t - 1.0 / 3.0) * 1.5)).max(0.0) as u8,
        )
    };
    format!("rgb({r},{g},60)")
}

/// An SVG elevation of one or more faces (stacked vertically, titled), coloured by the
/// distance to the target; empty cells are grey.
pub fn elevation_svg(faces: &[(&str, &ElevationGrid)]) -> String {
    let px = 12.0;
    let width = faces.iter().map(|f| f.1.nx).max().unwrap_or(0) as f64 * px + 40.0;
    let mut y0 = 10.0;
    let mut body = String::new();
    for (title, g) in faces {
        body.push_str(&format!(
            "<text x=\"20\" y=\"{:.0}\" font-family=\"sans-serif\" font-size=\"14\">{title} (cell {:.2} m; green 0, yellow 0.1 m, red ≥ 0.3 m)</text>\n",
            y0 + 14.0,
            g.cell
        ));
        y0 += 22.0;
        for j in 0..g.nz {
            for i in 0..g.nx {
                let fill = match g.values[j * g.nx + i] {
                    Some(d) => colour(d),
                    None => "rgb(225,225,225)".into(),
                };
                let y = y0 + (g.nz - 1 - j) as f64 * px;
                body.push_str(&format!(
                    "<rect x=\"{:.0}\" y=\"{y:.0}\" width=\"{px}\" height=\"{px}\" fill=\"{fill}\"/>\n",
                    20.0 + i as f64 * px
                ));
            }
        }
        y0 += g.nz as f64 * px + 10.0;
    }
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{y0:.0}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n{body}</svg>\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregate_counts_and_medians() {
        let mut r = Report::default();
        let mut a = StoneRecord {
            status: "placed".into(),
            grasp_attempts: 1,
            grasp_successes: 1,
            placement_deviation_m: Some(0.02),
            in_wall: Some(true),
            ..Default::default()
        };
        a.stage_seconds.insert("plan".into(), 1.0);
        let mut b = StoneRecord {
            status: "placed".into(),
            grasp_attempts: 3,
            grasp_successes: 1,
            slips: 2,
            placement_deviation_m: Some(0.04),
            in_wall: Some(false),
            ..Default::default()
        };
        b.stage_seconds.insert("plan".into(), 3.0);
        let c = StoneRecord {
            status: "failed".into(),
            reason: Some("no grasp".into()),
            ..Default::default()
        };
        r.stones = vec![a, b, c];
        r.aggregate();
        assert_eq!(r.stones_placed, 2);
        assert_eq!(r.placements_out_of_wall, 1);
        assert_eq!(r.slips, 2);
        assert!((r.attempts_per_placement - 2.0).abs() < 1e-12);
        assert!((r.first_attempt_success - 0.5).abs() < 1e-12);
        assert!((r.placement_deviation_mean_m - 0.03).abs() < 1e-12);
        assert!((r.stage_seconds["plan"] - 2.0).abs() < 1e-12);
        let dir = std::env::temp_dir().join(format!("ms-report-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = r.write(&dir).unwrap();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        for k in [
            "mission",
            "stones_placed",
            "stage_seconds",
            "wall_clock_s",
            "stable",
        ] {
            assert!(v.get(k).is_some(), "{k}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn elevation_fraction_and_svg() {
        let g = ElevationGrid {
            nx: 2,
            nz: 2,
            cell: 0.5,
            values: vec![Some(0.05), Some(-0.2), None, Some(0.0)],
        };
        assert!((g.within_fraction(0.1) - 0.5).abs() < 1e-12);
        assert!((g.mean_abs() - 0.25 / 3.0).abs() < 1e-12);
        let s = elevation_svg(&[("front", &g)]);
        assert_eq!(s.matches("<rect").count(), 5);
    }
}
