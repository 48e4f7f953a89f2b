//! Grasp-cost distributions of a mission: the dissertation's Fig. 4.10 (the cascade's three
//! costs over all planned grasps against the grasps the robot executed) and Table 5.4 (the
//! normalised costs of grasps that held against grasps that slipped).
//!
//! Every cost is normalised by its median over the grasps of the same plan, as in Fig. 4.10,
//! so plans of different stones can be pooled. A plan whose median of a cost is not positive
//! leaves that cost out (counted in [`GraspCostLog::unnormalised`]).
//!
//! ```
//! use mission_sim::grasp_costs::{GraspCostLog, grasp_costs_svg};
//! let mut log = GraspCostLog::default();
//! log.add_normalised_plan(&[[1.0, 1.0, 1.0], [0.5, 1.5, 2.0]]);
//! log.add_normalised_try(0, [0.5, 1.5, 2.0], "held");
//! assert_eq!(log.plans, 1);
//! assert_eq!(log.all[2].iter().sum::<u32>(), 2);
//! assert!(grasp_costs_svg(&[&log]).starts_with("<svg"));
//! ```

use grasp2jaw::RankedGrasp;
use serde::Serialize;

/// Histogram bins of a normalised cost (the last bin also holds everything above).
pub const BINS: usize = 40;
/// Width of one bin of a normalised cost.
pub const BIN_WIDTH: f64 = 0.1;
/// Names of the three costs, in the order of every `[_; 3]` here.
pub const COSTS: [&str; 3] = ["align", "enclosing", "distance"];

/// The grasp costs one stone's plans produced.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct GraspCostLog {
    /// Grasp plans with at least one grasp.
    pub plans: usize,
    /// Per cost ([`COSTS`]), histogram of the normalised cost of every ranked grasp of every
    /// plan ([`BINS`] bins of [`BIN_WIDTH`] from 0).
    pub all: [Vec<u32>; 3],
    /// Per cost, plans that left it out because its median was not positive.
    pub unnormalised: [usize; 3],
    /// The grasps the robot executed, in order.
    pub tried: Vec<TriedGrasp>,
}

/// One executed grasp.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TriedGrasp {
    /// Its rank in the plan (0 = best).
    pub rank: usize,
    /// Its costs normalised by the plan's medians (NaN = left out).
    pub normalised: [f64; 3],
    /// How the attempt ended (`GraspTry::class`: "held", "slip", "miss: …", "low load", or
    /// "motion" when the arm could not execute it).
    pub outcome: String,
}

/// Means and standard deviations of the normalised costs ([`COSTS`] order) of executed
/// grasps, split by outcome (the dissertation's Table 5.4).
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct CostTable {
    /// Executed grasps that held.
    pub held: usize,
    /// Mean of each normalised cost over the held grasps.
    pub held_mean: [f64; 3],
    /// Standard deviation of the same.
    pub held_std: [f64; 3],
    /// Executed grasps that slipped.
    pub slipped: usize,
    /// Mean of each normalised cost over the slipped grasps.
    pub slipped_mean: [f64; 3],
    /// Standard deviation of the same.
    pub slipped_std: [f64; 3],
}

fn costs(g: &RankedGrasp) -> [f64; 3] {
    [g.costs.align, g.costs.enclosing, g.costs.distance]
}

/// The median of each cost over `grasps` (NaN where it is not positive or there are none).
pub fn medians(grasps: &[[f64; 3]]) -> [f64; 3] {
    std::array::from_fn(|k| {
        let mut v: Vec<f64> = grasps
            .iter()
            .map(|c| c[k])
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let m = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        if m > 0.0 { m } else { f64::NAN }
    })
}

/// `c` divided by the medians, cost by cost (NaN where the median is NaN).
pub fn normalise(c: [f64; 3], m: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|k| c[k] / m[k])
}

impl GraspCostLog {
    /// True when nothing was logged.
    pub fn is_empty(&self) -> bool {
        self.plans == 0 && self.tried.is_empty()
    }

    /// Adds one plan's ranked grasps. Returns the plan's cost medians, to normalise its
    /// executed grasps with ([`GraspCostLog::add_try`]).
    pub fn add_plan(&mut self, grasps: &[RankedGrasp]) -> [f64; 3] {
        let c: Vec<[f64; 3]> = grasps.iter().map(costs).collect();
        let m = medians(&c);
        let n: Vec<[f64; 3]> = c.iter().map(|c| normalise(*c, m)).collect();
        self.add_normalised_plan(&n);
        for (u, m) in self.unnormalised.iter_mut().zip(m) {
            if m.is_nan() && !grasps.is_empty() {
                *u += 1;
            }
        }
        m
    }

    /// Adds one plan's grasps whose costs are already normalised (NaN entries are left out).
    pub fn add_normalised_plan(&mut self, normalised: &[[f64; 3]]) {
        if normalised.is_empty() {
            return;
        }
        self.plans += 1;
        for h in &mut self.all {
            if h.len() != BINS {
                h.resize(BINS, 0);
            }
        }
        for c in normalised {
            for (h, v) in self.all.iter_mut().zip(c) {
                if v.is_finite() && *v >= 0.0 {
                    h[((v / BIN_WIDTH) as usize).min(BINS - 1)] += 1;
                }
            }
        }
    }

    /// Adds the executed grasp `g` with its outcome; `medians` are its plan's, as
    /// [`GraspCostLog::add_plan`] returned them.
    pub fn add_try(&mut self, medians: [f64; 3], g: &RankedGrasp, outcome: &str) {
        self.add_normalised_try(g.rank, normalise(costs(g), medians), outcome);
    }

    /// Adds an executed grasp whose costs are already normalised.
    pub fn add_normalised_try(&mut self, rank: usize, normalised: [f64; 3], outcome: &str) {
        self.tried.push(TriedGrasp {
            rank,
            normalised,
            outcome: outcome.to_string(),
        });
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// Table 5.4 over the executed grasps of `logs` (NaN means and deviations for an empty
/// group; a cost left out of a grasp is left out of its group's statistics).
pub fn cost_table(logs: &[&GraspCostLog]) -> CostTable {
    let group = |pred: &dyn Fn(&str) -> bool| -> (usize, [f64; 3], [f64; 3]) {
        let tried: Vec<&TriedGrasp> = logs
            .iter()
            .flat_map(|l| l.tried.iter())
            .filter(|t| pred(&t.outcome))
            .collect();
        let mut mean = [f64::NAN; 3];
        let mut std = [f64::NAN; 3];
        for k in 0..3 {
            let v: Vec<f64> = tried
                .iter()
                .map(|t| t.normalised[k])
                .filter(|x| x.is_finite())
                .collect();
            (mean[k], std[k]) = mean_std(&v);
        }
        (tried.len(), mean, std)
    };
    let (held, held_mean, held_std) = group(&|o| o == "held");
    let (slipped, slipped_mean, slipped_std) = group(&|o| o.starts_with("slip"));
    CostTable {
        held,
        held_mean,
        held_std,
        slipped,
        slipped_mean,
        slipped_std,
    }
}

/// An SVG of Fig. 4.10's kind: per cost a histogram (grey, as a fraction of all ranked
/// grasps) of the normalised cost over all plans of `logs`, and a tick per executed grasp
/// below it (green held, red slipped, orange missed, blue any other outcome).
pub fn grasp_costs_svg(logs: &[&GraspCostLog]) -> String {
    let (pw, ph, x0, top) = (300.0, 160.0, 40.0, 40.0);
    let mut body = String::new();
    let plans: usize = logs.iter().map(|l| l.plans).sum();
    let tried: usize = logs.iter().map(|l| l.tried.len()).sum();
    body.push_str(&format!(
        "<text x=\"{x0}\" y=\"20\" font-family=\"sans-serif\" font-size=\"14\">Grasp costs normalised by each plan's median: {plans} plans (grey: all ranked grasps), {tried} executed (green held, red slip, orange miss, blue other)</text>\n"
    ));
    for (k, name) in COSTS.iter().enumerate() {
        let ox = x0 + k as f64 * (pw + 40.0);
        let mut hist = vec![0u64; BINS];
        for l in logs {
            for (b, n) in l.all[k].iter().enumerate().take(BINS) {
                hist[b] += u64::from(*n);
            }
        }
        let total: u64 = hist.iter().sum();
        let peak = hist.iter().copied().max().unwrap_or(0).max(1) as f64;
        let bw = pw / BINS as f64;
        for (b, n) in hist.iter().enumerate() {
            let h = ph * (*n as f64) / peak;
            body.push_str(&format!(
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{h:.1}\" fill=\"rgb(170,170,170)\"/>\n",
                ox + b as f64 * bw,
                top + ph - h,
                bw - 0.5
            ));
        }
        let peak_frac = if total > 0 { peak / total as f64 } else { 0.0 };
        body.push_str(&format!(
            "<text x=\"{ox}\" y=\"{:.0}\" font-family=\"sans-serif\" font-size=\"12\">{} (peak bin {:.0} % of {total})</text>\n",
            top - 6.0,
            name,
            100.0 * peak_frac
        ));
        let axis = top + ph;
        body.push_str(&format!(
            "<line x1=\"{ox}\" y1=\"{axis}\" x2=\"{:.1}\" y2=\"{axis}\" stroke=\"black\"/>\n",
            ox + pw
        ));
        for t in 0..=4 {
            let x = ox + pw * t as f64 / 4.0;
            let label = t as f64 * BINS as f64 * BIN_WIDTH / 4.0;
            body.push_str(&format!(
                "<line x1=\"{x:.1}\" y1=\"{axis}\" x2=\"{x:.1}\" y2=\"{:.0}\" stroke=\"black\"/><text x=\"{:.1}\" y=\"{:.0}\" font-family=\"sans-serif\" font-size=\"10\">{label:.0}</text>\n",
                axis + 4.0,
                x - 3.0,
                axis + 15.0
            ));
        }
        for t in logs.iter().flat_map(|l| l.tried.iter()) {
            let v = t.normalised[k];
            if !v.is_finite() || v < 0.0 {
                continue;
            }
            let x = ox + pw * (v / (BINS as f64 * BIN_WIDTH)).min(1.0);
            let (colour, row) = match t.outcome.as_str() {
                "held" => ("rgb(30,150,60)", 0.0),
                o if o.starts_with("slip") => ("rgb(200,40,40)", 1.0),
                o if o.starts_with("miss") => ("rgb(230,140,20)", 2.0),
                _ => ("rgb(40,80,200)", 3.0),
            };
            let y = axis + 22.0 + row * 10.0;
            body.push_str(&format!(
                "<line x1=\"{x:.1}\" y1=\"{y:.0}\" x2=\"{x:.1}\" y2=\"{:.0}\" stroke=\"{colour}\" stroke-width=\"1.5\"/>\n",
                y + 8.0
            ));
        }
    }
    let width = x0 + 3.0 * (pw + 40.0);
    let height = top + ph + 70.0;
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n{body}</svg>\n"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_normalise_each_cost_and_skip_non_positive_ones() {
        let c = [[0.0, 2.0, 1.0], [0.0, 4.0, 3.0], [0.0, 6.0, 2.0]];
        let m = medians(&c);
        assert!(m[0].is_nan(), "a zero median cannot normalise");
        assert_eq!(m[1], 4.0);
        assert_eq!(m[2], 2.0);
        let n = normalise(c[1], m);
        assert!(n[0].is_nan());
        assert_eq!(n[1], 1.0);
        assert_eq!(n[2], 1.5);
        // an even count takes the mean of the middle two
        assert_eq!(medians(&[[1.0, 1.0, 1.0], [3.0, 3.0, 3.0]]), [2.0; 3]);
    }

    #[test]
    fn histograms_bin_and_clip_the_normalised_costs() {
        let mut log = GraspCostLog::default();
        log.add_normalised_plan(&[[0.05, 1.0, 99.0], [0.15, f64::NAN, 1.0]]);
        assert_eq!(log.plans, 1);
        assert_eq!(log.all[0][0], 1);
        assert_eq!(log.all[0][1], 1);
        assert_eq!(log.all[1].iter().sum::<u32>(), 1, "NaN is left out");
        assert_eq!(
            log.all[2][BINS - 1],
            1,
            "above the range goes to the last bin"
        );
        assert_eq!(log.all[2][10], 1);
        log.add_normalised_plan(&[]);
        assert_eq!(log.plans, 1, "an empty plan is not counted");
    }

    #[test]
    fn the_table_splits_held_from_slipped_grasps() {
        let mut a = GraspCostLog::default();
        a.add_normalised_try(0, [1.0, 1.0, 1.0], "held");
        a.add_normalised_try(1, [3.0, 1.0, f64::NAN], "held");
        let mut b = GraspCostLog::default();
        b.add_normalised_try(0, [2.0, 2.0, 2.0], "slip (outside the cone)");
        b.add_normalised_try(2, [9.0, 9.0, 9.0], "miss: closed on nothing");
        let t = cost_table(&[&a, &b]);
        assert_eq!((t.held, t.slipped), (2, 1));
        assert_eq!(t.held_mean[0], 2.0);
        assert_eq!(t.held_std[0], 1.0);
        assert_eq!(t.held_mean[2], 1.0, "the NaN cost is left out of its group");
        assert_eq!(t.slipped_mean, [2.0; 3]);
        assert_eq!(t.slipped_std, [0.0; 3]);
    }

    #[test]
    fn the_svg_draws_one_tick_per_executed_grasp_and_cost() {
        let mut log = GraspCostLog::default();
        log.add_normalised_plan(&[[1.0, 1.0, 1.0]]);
        log.add_normalised_try(0, [1.0, 1.0, 1.0], "held");
        log.add_normalised_try(1, [2.0, f64::NAN, 0.5], "slip");
        let s = grasp_costs_svg(&[&log]);
        assert_eq!(s.matches("rgb(30,150,60)").count(), 3);
        assert_eq!(
            s.matches("rgb(200,40,40)").count(),
            2,
            "the NaN cost draws no tick"
        );
        assert!(s.contains("1 plans"));
    }
}
