//! Synthetic scenes for tests, benches and examples: irregular star-shaped
//! stones (a subdivided icosahedron with smooth random radial displacement and
//! anisotropic scaling) and cluttered ground clouds. Seeded and deterministic.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;

/// A unit icosphere with `level` subdivisions (closed, outward-oriented).
pub fn icosphere(level: usize) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<Vector3<f64>> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vector3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut nf = Vec::with_capacity(f.len() * 4);
        for tri in &f {
            let mut m = [0u32; 3];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                m[k] = *mid.entry(key).or_insert_with(|| {
                    v.push(((v[a as usize] + v[b as usize]) * 0.5).normalize());
                    (v.len() - 1) as u32
                });
            }
            nf.push([tri[0], m[0], m[2]]);
            nf.push([tri[1], m[1], m[0]]);
            nf.push([tri[2], m[2], m[1]]);
            nf.push([m[0], m[1], m[2]]);
        }
        f = nf;
    }
    (v.into_iter().map(Point3::from).collect(), f)
}

/// An irregular stone of roughly `size` (largest extent, m): radial
/// displacement by a few random smooth lobes and flat cuts, scaled by random
/// axis ratios in `[0.55, 1]`. Centred at the origin.
pub fn stone_mesh(size: f64, seed: u64) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (v, f) = icosphere(3);
    let lobes: Vec<(Vector3<f64>, f64)> = (0..6)
        .map(|_| {
            let d = Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            )
            .try_normalize(1e-9)
            .unwrap_or(Vector3::z());
            (d, 0.25 * (rng.random::<f64>() - 0.5))
        })
        .collect();
    let cuts: Vec<(Vector3<f64>, f64)> = (0..3)
        .map(|_| {
            let d = Vector3::new(
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
            )
            .try_normalize(1e-9)
            .unwrap_or(Vector3::x());
            (d, 0.75 + 0.2 * rng.random::<f64>())
        })
        .collect();
    let scale = Vector3::new(
        1.0,
        0.55 + 0.45 * rng.random::<f64>(),
        0.55 + 0.45 * rng.random::<f64>(),
    );
    let pts = v
        .iter()
        .map(|p| {
            let u = p.coords;
            let mut r = 1.0;
            for (d, a) in &lobes {
                r += a * u.dot(d).powi(2);
            }
            // Flat cuts: clamp the radius so the point stays behind a plane.
            for (d, h) in &cuts {
                let c = u.dot(d);
                if c > 1e-6 {
                    r = r.min(h / c);
                }
            }
            let q = u * r;
            Point3::new(q.x * scale.x, q.y * scale.y, q.z * scale.z) * (0.5 * size)
        })
        .collect();
    (pts, f)
}

/// Points of a horizontal ground patch `z = 0` on a grid of `spacing` over
/// `[-half, half]²` around `center`, with random circular holes.
pub fn ground_points(
    center: Point3<f64>,
    half: f64,
    spacing: f64,
    holes: usize,
    seed: u64,
) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let hs: Vec<(f64, f64, f64)> = (0..holes)
        .map(|_| {
            (
                center.x + (rng.random::<f64>() - 0.5) * 2.0 * half,
                center.y + (rng.random::<f64>() - 0.5) * 2.0 * half,
                0.1 + 0.3 * rng.random::<f64>(),
            )
        })
        .collect();
    let n = (2.0 * half / spacing).ceil() as i64;
    let mut out = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            let x = center.x - half + i as f64 * spacing;
            let y = center.y - half + j as f64 * spacing;
            if hs
                .iter()
                .all(|(hx, hy, r)| (x - hx).powi(2) + (y - hy).powi(2) > r * r)
            {
                out.push(Point3::new(x, y, 0.0));
            }
        }
    }
    out
}

/// Area-weighted surface samples of a mesh (no validation).
pub fn surface_points(
    v: &[Point3<f64>],
    f: &[[u32; 3]],
    spacing: f64,
    seed: u64,
) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for t in f {
        let [a, b, c] = t.map(|i| v[i as usize]);
        let area = 0.5 * (b - a).cross(&(c - a)).norm();
        let expect = area / (spacing * spacing);
        let mut n = expect.floor() as usize;
        if rng.random::<f64>() < expect - n as f64 {
            n += 1;
        }
        for _ in 0..n {
            let (mut r1, mut r2): (f64, f64) = (rng.random(), rng.random());
            if r1 + r2 > 1.0 {
                r1 = 1.0 - r1;
                r2 = 1.0 - r2;
            }
            out.push(a + (b - a) * r1 + (c - a) * r2);
        }
    }
    out
}

/// Lowest `z` of a vertex set.
pub fn min_z(v: &[Point3<f64>]) -> f64 {
    v.iter().map(|p| p.z).fold(f64::INFINITY, f64::min)
}

/// A cluttered site: ground map with holes plus neighbouring stones (as
/// localized model clouds) around an object centred at `center` (x, y).
#[derive(Debug, Clone)]
pub struct ClutteredSite {
    /// Ground points (the "LiDAR map").
    pub map: Vec<Point3<f64>>,
    /// Surface points of each neighbouring stone (map frame).
    pub models: Vec<Vec<Point3<f64>>>,
}

/// Builds a [`ClutteredSite`]: `neighbors` stones of size `neighbor_size`
/// placed around `center` at random bearings, their surfaces `gap_min` to
/// `gap_min + 0.8 m` away from a disc of radius `object_radius`.
#[allow(clippy::too_many_arguments)]
pub fn cluttered_site(
    center: Point3<f64>,
    half: f64,
    object_radius: f64,
    neighbors: usize,
    neighbor_size: f64,
    gap_min: f64,
    spacing: f64,
    seed: u64,
) -> ClutteredSite {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let map = ground_points(Point3::new(center.x, center.y, 0.0), half, spacing, 4, seed);
    let mut models = Vec::new();
    for k in 0..neighbors {
        let (v, f) = stone_mesh(
            neighbor_size,
            seed.wrapping_mul(31).wrapping_add(k as u64 + 1),
        );
        let bearing =
            std::f64::consts::TAU * (k as f64 + rng.random::<f64>() * 0.6) / neighbors as f64;
        let dist = object_radius + 0.5 * neighbor_size + gap_min + 0.8 * rng.random::<f64>();
        let yaw = std::f64::consts::TAU * rng.random::<f64>();
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let rv: Vec<Point3<f64>> = v.iter().map(|p| rot * p).collect();
        let dz = -min_z(&rv);
        let off = Vector3::new(
            center.x + dist * bearing.cos(),
            center.y + dist * bearing.sin(),
            dz,
        );
        let pts = surface_points(&rv, &f, spacing, seed + 100 + k as u64)
            .into_iter()
            .map(|p| p + off)
            .collect();
        models.push(pts);
    }
    ClutteredSite { map, models }
}

/// The benchmark scene of `full_plan_2000x10`: a ~1 m stone picked from and
/// placed into cluttered 3.6 m sites (6 neighbouring 0.9 m stones each, ground
/// with holes), points every `spacing` m. Returns (stone mesh, pick site,
/// place site, pick pose, place pose).
#[allow(clippy::type_complexity)]
pub fn benchmark_scene(
    spacing: f64,
    seed: u64,
) -> (
    (Vec<Point3<f64>>, Vec<[u32; 3]>),
    ClutteredSite,
    ClutteredSite,
    nalgebra::Isometry3<f64>,
    nalgebra::Isometry3<f64>,
) {
    let (v, f) = stone_mesh(1.0, seed);
    let dz = -min_z(&v);
    let pick = nalgebra::Isometry3::translation(0.0, 0.0, dz);
    let place = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(8.0, 2.0, dz),
        nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.1),
    );
    let s_pick = cluttered_site(Point3::origin(), 1.8, 0.5, 6, 0.9, 0.35, spacing, seed + 1);
    let s_place = cluttered_site(
        Point3::new(8.0, 2.0, 0.0),
        1.8,
        0.5,
        6,
        0.9,
        0.35,
        spacing,
        seed + 2,
    );
    ((v, f), s_pick, s_place, pick, place)
}

/// The complete planning input of the `full_plan_2000x10` benchmark, shared
/// by `benches/plan.rs` and `examples/bench_scene.rs`: the stone of
/// [`benchmark_scene`]`(0.03, 11)` as an [`crate::ObjectModel`] (2 cm
/// surface sampling, seed 1), both sites, both poses and the ground plane
/// `z = 0`.
#[derive(Debug, Clone)]
pub struct BenchmarkSetup {
    /// The object model.
    pub object: crate::ObjectModel,
    /// Pick site.
    pub pick: ClutteredSite,
    /// Place site.
    pub place: ClutteredSite,
    /// Object pose at the pick.
    pub t_map_pick: nalgebra::Isometry3<f64>,
    /// Object pose at the place.
    pub t_map_place: nalgebra::Isometry3<f64>,
    /// Ground plane of both sites.
    pub ground: Option<crate::Plane>,
}

impl BenchmarkSetup {
    /// Builds the benchmark input.
    ///
    /// # Errors
    /// Only if the generated stone mesh were invalid (it is not for this
    /// seed; the error is passed on rather than hidden).
    pub fn new() -> crate::Result<Self> {
        let ((v, f), pick, place, t_map_pick, t_map_place) = benchmark_scene(0.03, 11);
        Ok(Self {
            object: crate::ObjectModel::new(v, f, 0.02, 1)?,
            pick,
            place,
            t_map_pick,
            t_map_place,
            ground: crate::Plane::new(Vector3::z(), Point3::origin()).ok(),
        })
    }

    /// The plan request borrowing this input.
    pub fn request(&self) -> crate::PlanRequest<'_> {
        crate::PlanRequest {
            object: &self.object,
            pick: crate::SiteInputs {
                map: &self.pick.map,
                models: &self.pick.models,
                ground: self.ground,
                t_map_object: self.t_map_pick,
            },
            place: crate::SiteInputs {
                map: &self.place.map,
                models: &self.place.models,
                ground: self.ground,
                t_map_object: self.t_map_place,
            },
        }
    }
}
