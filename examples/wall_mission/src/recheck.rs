//! Placed stones that are no longer where the robot believes them (session 22,
//! `--recheck-wall`): before the planner is asked on a changed wall, the wall is rescanned
//! and a placed stone whose believed body the scan's rays pass straight through is taken
//! out of the as-built state. A stone that fell or was pushed off the wall after its
//! placement was confirmed otherwise stays in the as-built state as a "ghost" the planner
//! builds on (dev s6 / s7 with the option set C: stones 1.5–3.0 m from their believed pose).
//!
//! **Known wrong (session 22):** the one mission run with it (dev s7, option set C) took out
//! six placed stones that the final check found 2–9 cm from their plans (5 in the wall): the
//! rays pass through the believed cores of present stones. Not yet traced (a cuboid's hull
//! has outward triangles, so the planes are not inverted there); candidates are the frame of
//! the hull against the believed pose, the map frame of the believed poses against the world
//! frame of the scan, and sensor origins of rays whose returns were filtered.

use mission_sim::field::ScanRays;
use nalgebra::{Point3, Vector3};

use crate::InventoryStone;

/// Scale of the believed convex hull about its centre of mass that the rays are tested
/// against (the hull's core): a ray through the core passes well inside the stone, so a
/// pose error of a few centimetres does not make a present stone look absent.
pub const CORE_SCALE: f64 = 0.6;
/// A ray counts as passing through the core when its hit lies at least this far (m)
/// beyond the core's exit.
pub const BEYOND: f64 = 0.03;
/// Least number of rays through the core for a stone to count as absent.
pub const MIN_THROUGH: usize = 15;
/// Least fraction of the rays entering the core that pass through it for a stone to count
/// as absent (rays that stop inside or at the core are evidence the stone is there).
pub const MIN_THROUGH_FRACTION: f64 = 0.5;

/// What the rays of a scan did at one placed stone's core.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoreRays {
    /// Rays whose segment (origin to hit) enters the core.
    pub entering: usize,
    /// Of those, the rays whose hit lies more than [`BEYOND`] beyond the core's exit.
    pub through: usize,
}

impl CoreRays {
    /// Whether the scan shows the stone absent ([`MIN_THROUGH`], [`MIN_THROUGH_FRACTION`]).
    pub fn absent(&self) -> bool {
        self.through >= MIN_THROUGH
            && self.through as f64 >= MIN_THROUGH_FRACTION * self.entering as f64
    }
}

/// Outward planes (normal, offset) of a convex hull's triangles, world frame.
fn planes(vertices: &[Point3<f64>], triangles: &[[u32; 3]]) -> Vec<(Vector3<f64>, f64)> {
    triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| vertices.get(i as usize).copied());
            let (a, b, c) = (a?, b?, c?);
            let n = (b - a).cross(&(c - a));
            let l = n.norm();
            (l > 1e-12).then(|| {
                let n = n / l;
                (n, n.dot(&a.coords))
            })
        })
        .collect()
}

/// Parameter interval (along `o + t·d`) inside the convex polyhedron `planes`, if any.
fn clip(planes: &[(Vector3<f64>, f64)], o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, f64)> {
    let (mut t_in, mut t_out) = (f64::NEG_INFINITY, f64::INFINITY);
    for (n, off) in planes {
        let denom = n.dot(d);
        let num = off - n.dot(&o.coords);
        if denom.abs() < 1e-15 {
            if num < 0.0 {
                return None;
            }
        } else {
            let t = num / denom;
            if denom < 0.0 {
                t_in = t_in.max(t);
            } else {
                t_out = t_out.min(t);
            }
        }
        if t_in >= t_out {
            return None;
        }
    }
    Some((t_in, t_out))
}

/// For every placed stone, what the rays of `rays` did at the core of its believed hull
/// (see [`CORE_SCALE`]).
pub fn core_rays(rays: &[ScanRays], placed: &[InventoryStone]) -> Vec<CoreRays> {
    placed
        .iter()
        .map(|s| {
            let w = &s.wall_stone;
            let t = w.com_pose(&s.t_map_model);
            let hull = w.hull();
            let v: Vec<Point3<f64>> = hull
                .vertices
                .iter()
                .map(|p| t * Point3::from(p.coords * CORE_SCALE))
                .collect();
            let centre = Point3::from(t.translation.vector);
            let radius = v.iter().map(|p| (p - centre).norm()).fold(0.0, f64::max);
            let pl = planes(&v, &hull.triangles);
            let mut out = CoreRays::default();
            for (o, hits) in rays {
                for p in hits {
                    let d = p - o;
                    let len = d.norm();
                    if len < 1e-9 {
                        continue;
                    }
                    // cheap reject: the segment's closest approach to the core's sphere
                    let s = ((centre - o).dot(&d) / (len * len)).clamp(0.0, 1.0);
                    if (o + d * s - centre).norm() > radius {
                        continue;
                    }
                    let Some((t_in, t_out)) = clip(&pl, o, &d) else {
                        continue;
                    };
                    if t_out <= 0.0 || t_in >= 1.0 {
                        continue;
                    }
                    out.entering += 1;
                    if t_out < 1.0 - BEYOND / len {
                        out.through += 1;
                    }
                }
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_through_a_cube_is_clipped_to_its_faces() {
        // unit cube [0, 1]^3 as 12 outward triangles
        let cube = drystone_planner::mesh::StoneMesh::cuboid(Vector3::repeat(1.0));
        let v: Vec<Point3<f64>> = cube
            .vertices
            .iter()
            .map(|p| p + Vector3::repeat(0.5))
            .collect();
        let t = cube.triangles;
        let pl = planes(&v, &t);
        assert_eq!(pl.len(), 12);
        // every normal points away from the centre
        let c = Point3::new(0.5, 0.5, 0.5);
        for (n, off) in &pl {
            assert!(n.dot(&c.coords) < *off);
        }
        let (a, b) = clip(
            &pl,
            &Point3::new(-1.0, 0.5, 0.5),
            &Vector3::new(3.0, 0.0, 0.0),
        )
        .expect("the ray crosses the cube");
        assert!((a - 1.0 / 3.0).abs() < 1e-12 && (b - 2.0 / 3.0).abs() < 1e-12);
        assert!(clip(&pl, &Point3::new(-1.0, 1.5, 0.5), &Vector3::x()).is_none());
    }

    #[test]
    fn absence_needs_enough_rays_through_and_most_of_the_entering_ones() {
        let r = |entering, through| CoreRays { entering, through };
        assert!(r(20, 20).absent());
        assert!(r(40, 20).absent());
        assert!(!r(41, 20).absent(), "most rays stopped at the stone");
        assert!(!r(10, 10).absent(), "too few rays");
    }
}
