//! The stock area: where the inventory phase sets the scanned stones down.

use mission_sim::mesh::Mesh;
use mission_sim::stones::{Stone, StoneParams, generate};
use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{MissionError, WallMissionConfig};

pub(crate) fn stock_slots() -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    // three rings inside HEAP's reach (see `cargo run -p mission-sim --example reach_map`),
    // on the 280° that the wall (around +y) leaves free; nearest ring first
    for (ri, r) in [4.4f64, 5.5, 6.6].iter().enumerate() {
        let arc = (280f64).to_radians();
        let n = ((r * arc) / 1.6).floor() as usize;
        for k in 0..n {
            let a =
                (130f64).to_radians() + (k as f64 + 0.5 + 0.25 * (ri % 2) as f64) * arc / n as f64;
            out.push((r * a.cos(), r * a.sin()));
        }
    }
    out
}

/// Where the stock field may put stones (site frame, m), for [`stock_layout`].
#[derive(Debug, Clone, PartialEq)]
pub struct StockArea {
    /// Smallest and largest distance of a stone's centre from the cabin axis, m.
    pub radius: [f64; 2],
    /// Smallest distance of a stone's footprint from the cabin axis, m (the segmentation
    /// keeps points farther than 2.8 m).
    pub inner_edge: f64,
    /// Axis-aligned boxes `[x_lo, y_lo, x_hi, y_hi]` no footprint may come closer to than
    /// the gap (the wall's segmentation cut-out).
    pub keep_out_boxes: Vec<[f64; 4]>,
    /// Discs `[x, y, radius]` no footprint may come closer to than the gap (the flipping
    /// zone).
    pub keep_out_discs: Vec<[f64; 3]>,
    /// Spacing of the candidate centres along the radius and along the arc, m.
    pub step: f64,
}

/// Lays out stones of footprint radii `radii` (m, in the order given) in `area` so that
/// the footprints of any two are at least `gap` apart and clear of the keep-out regions:
/// greedy, each stone at the free candidate nearest to the cabin (ties: smallest angle
/// from 130°, so the field fills ring-like away from the wall). Deterministic.
///
/// # Errors
/// A non-finite or negative radius or gap, a bad area, or a stone that finds no free
/// candidate (the message says which and how many fitted).
pub fn stock_layout(
    radii: &[f64],
    gap: f64,
    area: &StockArea,
) -> Result<Vec<(f64, f64)>, MissionError> {
    let [r_lo, r_hi] = area.radius;
    if !(gap.is_finite() && gap >= 0.0) {
        return Err(MissionError::Input(format!(
            "stock gap {gap} m must be >= 0"
        )));
    }
    let area_ok = r_lo.is_finite() && r_hi.is_finite() && r_lo > 0.0 && r_hi >= r_lo;
    if !(area_ok && area.step.is_finite() && area.step > 1e-3) {
        return Err(MissionError::Input(format!(
            "bad stock area: radius {:?}, step {}",
            area.radius, area.step
        )));
    }
    if let Some((k, r)) = radii
        .iter()
        .enumerate()
        .find(|(_, r)| !(r.is_finite() && **r >= 0.0))
    {
        return Err(MissionError::Input(format!(
            "stone {k}: footprint radius {r} m is not a finite non-negative number"
        )));
    }
    let a0 = 130f64.to_radians();
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(radii.len());
    for (k, &rho) in radii.iter().enumerate() {
        let mut found = None;
        let mut r = r_lo;
        'radius: while r <= r_hi + 1e-9 {
            if r - rho >= area.inner_edge {
                let n = ((std::f64::consts::TAU * r) / area.step).ceil().max(8.0) as usize;
                for j in 0..n {
                    let a = a0 + std::f64::consts::TAU * j as f64 / n as f64;
                    let (x, y) = (r * a.cos(), r * a.sin());
                    let clear_boxes = area.keep_out_boxes.iter().all(|b| {
                        let dx = (b[0] - x).max(x - b[2]).max(0.0);
                        let dy = (b[1] - y).max(y - b[3]).max(0.0);
                        (dx * dx + dy * dy).sqrt() >= rho + gap
                    });
                    let clear_discs = area.keep_out_discs.iter().all(|d| {
                        ((x - d[0]).powi(2) + (y - d[1]).powi(2)).sqrt() >= d[2] + rho + gap
                    });
                    let clear_stones = out.iter().zip(radii).all(|(p, rq)| {
                        ((x - p.0).powi(2) + (y - p.1).powi(2)).sqrt() >= rho + rq + gap
                    });
                    if clear_boxes && clear_discs && clear_stones {
                        found = Some((x, y));
                        break 'radius;
                    }
                }
            }
            r += area.step;
        }
        match found {
            Some(p) => out.push(p),
            None => {
                return Err(MissionError::Input(format!(
                    "stock field full: stone {k} (footprint radius {rho:.2} m) finds no place \
                     {gap:.2} m clear of the others; {} of {} fitted in radius {r_lo}..{r_hi} m",
                    out.len(),
                    radii.len()
                )));
            }
        }
    }
    Ok(out)
}

/// The default smallest centre radius of the stock field, m (sessions 16-22).
pub const STOCK_INNER_RADIUS: f64 = 3.7;

/// (session 23) The mission's stock stones for `cfg` (its seed, stone count and mass range),
/// each with the yaw it is laid with: the same draws, in the same order, as every session
/// before. `cfg` is not validated here.
///
/// # Errors
/// The stone generator's error (a bad mass range), as text.
pub fn stock_stones(cfg: &WallMissionConfig) -> Result<Vec<(Stone, f64)>, String> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut out = Vec::with_capacity(cfg.stones);
    for k in 0..cfg.stones {
        let mass = rng.random_range(cfg.mass_range[0]..=cfg.mass_range[1]);
        let stone = generate(
            &StoneParams {
                mass_kg: mass,
                ..Default::default()
            },
            cfg.seed.wrapping_mul(7919).wrapping_add(k as u64),
        )
        .map_err(|x| x.to_string())?;
        let yaw = rng.random_range(-3.1..3.1);
        out.push((stone, yaw));
    }
    Ok(out)
}

/// The mission's stock field laid into `site` (the truth) as [`crate::run`] lays it: the
/// stones of [`stock_stones`] named `s00`, `s01`, … at the fixed ring slots
/// (`cfg.stock_rings`) or at the centres [`lay_out_stock_field`] finds in
/// [`mission_stock_area`] around `wall_centre`. Not settled. Returns how many stones were
/// laid and the layout's notes (for `report.json`).
///
/// # Errors
/// The stone generator's, the layout's or the site's error ([`MissionError::Stage`]
/// "site" for the generator and the site).
pub fn lay_stock_field(
    cfg: &WallMissionConfig,
    site: &mut mission_sim::site::Site,
    wall_centre: &Vector3<f64>,
) -> Result<(usize, Vec<String>), MissionError> {
    let e_site = crate::stage_err("site");
    let stones = stock_stones(cfg).map_err(&e_site)?;
    let (slots, notes) = if cfg.stock_rings {
        (stock_slots(), Vec::new())
    } else {
        let radii: Vec<f64> = stones
            .iter()
            .map(|(s, _)| footprint_radius(&s.mesh))
            .collect();
        let field =
            lay_out_stock_field(&radii, cfg.stock_gap, &mission_stock_area(cfg, wall_centre))?;
        (field.centres, field.notes)
    };
    let mut laid = 0;
    for (k, ((stone, yaw), &(x, y))) in stones.iter().zip(&slots).enumerate() {
        site.lay_stone(&format!("s{k:02}"), stone, x, y, *yaw)
            .map_err(|x| e_site(x.to_string()))?;
        laid += 1;
    }
    Ok((laid, notes))
}

/// (session 23) A stock stone's footprint radius: the largest horizontal distance of a mesh
/// vertex from the mesh frame's origin (the point [`stock_layout`] places), m.
pub fn footprint_radius(mesh: &Mesh) -> f64 {
    mesh.vertices
        .iter()
        .map(|v| v.coords.xy().norm())
        .fold(0.0, f64::max)
}

/// (session 23) The mission's stock area: centre radius from
/// [`WallMissionConfig::stock_inner_radius`] to 6.6 m, footprints 2.95 m from the cabin
/// axis, clear of the wall's box (its length + 1 m on either side, ±2 m across) around
/// `wall_centre` and of the flipping zone (0.9 m), candidates every 0.05 m.
pub fn mission_stock_area(cfg: &WallMissionConfig, wall_centre: &Vector3<f64>) -> StockArea {
    StockArea {
        radius: [cfg.stock_inner_radius, cfg.stock_inner_radius.max(6.6)],
        inner_edge: 2.95,
        keep_out_boxes: vec![[
            wall_centre.x - 0.5 * cfg.wall[0] - 1.0,
            wall_centre.y - 2.0,
            wall_centre.x + 0.5 * cfg.wall[0] + 1.0,
            wall_centre.y + 2.0,
        ]],
        keep_out_discs: vec![[cfg.flip_zone[0], cfg.flip_zone[1], 0.9]],
        step: 0.05,
    }
}

/// (session 23) A laid-out stock field: [`lay_out_stock_field`]'s answer.
#[derive(Debug, Clone, PartialEq)]
pub struct StockField {
    /// Each stone's centre (x, y), m, in the order of the radii given.
    pub centres: Vec<(f64, f64)>,
    /// The gap between footprints the layout kept, m.
    pub gap: f64,
    /// The largest centre radius the layout was allowed, m.
    pub outer_radius: f64,
    /// What the layout gave up on its way (for `report.json`'s notes), the last line the
    /// layout that held.
    pub notes: Vec<String>,
}

/// (session 23) The mission's stock layout: [`stock_layout`] at `gap`; when the field is
/// full, the gap is lowered by 0.1 m while it stays >= 0.15 m, then the area's outer radius
/// is raised by 0.2 m up to 7.2 m (beyond 6.6 m the stones are at the edge of HEAP's
/// straight-down reach): the steps and notes of sessions 16-22. Then an inner radius above
/// [`STOCK_INNER_RADIUS`] is lowered by 0.1 m steps down to it.
///
/// # Errors
/// [`stock_layout`]'s error once neither step is left.
pub fn lay_out_stock_field(
    radii: &[f64],
    gap: f64,
    area: &StockArea,
) -> Result<StockField, MissionError> {
    let mut area = area.clone();
    let mut gap = gap;
    let mut notes = Vec::new();
    loop {
        match stock_layout(radii, gap, &area) {
            Ok(l) => {
                notes.push(format!(
                    "stock field: {} stones laid out with footprints >= {gap:.2} m apart \
                     (footprint radii {:.2}..{:.2} m)",
                    l.len(),
                    radii.iter().copied().fold(f64::MAX, f64::min),
                    radii.iter().copied().fold(0.0, f64::max)
                ));
                return Ok(StockField {
                    centres: l,
                    gap,
                    outer_radius: area.radius[1],
                    notes,
                });
            }
            Err(e) if gap - 0.1 >= 0.15 - 1e-9 => {
                notes.push(format!("{e}; gap lowered by 0.1 m"));
                gap -= 0.1;
            }
            Err(e) if area.radius[1] < 7.2 - 1e-9 => {
                notes.push(format!("{e}; outer radius raised by 0.2 m"));
                area.radius[1] += 0.2;
            }
            // a raised inner radius (--stock-inner-radius) comes back toward the default
            Err(e) if area.radius[0] > STOCK_INNER_RADIUS + 1e-9 => {
                notes.push(format!("{e}; inner radius lowered by 0.1 m"));
                area.radius[0] = (area.radius[0] - 0.1).max(STOCK_INNER_RADIUS);
            }
            Err(e) => return Err(e),
        }
    }
}

/// (session 20) Splits a stock-field segment that holds several stones bridged by low
/// points (the one ground plane of the segmentation leaves the rolling terrain between close
/// stones above its margin). The points more than `cut` (m) above the lowest segment point
/// within 1 m (horizontally) are clustered with `tolerance`; when that gives two or more
/// clusters of at least `min_points`, every point of the segment goes to the cluster of its
/// nearest high point. Otherwise (one stone, or too few points) the segment is returned whole.
pub fn split_bridged_segment(
    points: &[Point3<f64>],
    cut: f64,
    tolerance: f64,
    min_points: usize,
) -> Vec<Vec<Point3<f64>>> {
    let whole = || vec![points.to_vec()];
    if points.len() < 2 * min_points.max(1) {
        return whole();
    }
    // the lowest point within 1 m of each point: the local ground or the bridge
    let high: Vec<Point3<f64>> = points
        .iter()
        .filter(|p| {
            let base = points
                .iter()
                .filter(|q| (q.coords - p.coords).xy().norm_squared() < 1.0)
                .map(|q| q.z)
                .fold(f64::INFINITY, f64::min);
            p.z > base + cut
        })
        .copied()
        .collect();
    if high.len() < 2 * min_points.max(1) {
        return whole();
    }
    let Ok(cl) = pcseg::cluster::euclidean_clustering(
        &high,
        &pcseg::cluster::ClusterParams {
            tolerance,
            min_points,
            max_points: usize::MAX,
        },
    ) else {
        return whole();
    };
    if cl.clusters.len() < 2 {
        return whole();
    }
    let mut label = vec![usize::MAX; high.len()];
    for (c, idx) in cl.clusters.iter().enumerate() {
        for &i in idx {
            if let Some(l) = label.get_mut(i) {
                *l = c;
            }
        }
    }
    let labelled: Vec<(Point3<f64>, usize)> = high
        .iter()
        .zip(&label)
        .filter(|(_, l)| **l != usize::MAX)
        .map(|(p, l)| (*p, *l))
        .collect();
    let mut out = vec![Vec::new(); cl.clusters.len()];
    for p in points {
        let nearest = labelled.iter().min_by(|a, b| {
            (a.0 - p)
                .norm_squared()
                .total_cmp(&(b.0 - p).norm_squared())
        });
        if let Some((_, l)) = nearest
            && let Some(g) = out.get_mut(*l)
        {
            g.push(*p);
        }
    }
    out
}
