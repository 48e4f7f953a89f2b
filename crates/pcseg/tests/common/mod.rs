//! Seeded synthetic scenes for pcseg's tests, benches and examples: irregular
//! star-shaped stones on rough terrain, raycast by a swinging LiDAR or a "drone".
#![allow(dead_code)]

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// A star-shaped irregular stone: surface radius R(u) in a scaled local frame.
#[derive(Clone, Debug)]
pub struct Stone {
    pub pose: Isometry3<f64>,
    pub scale: Vector3<f64>,
    pub r0: f64,
    pub waves: Vec<(Vector3<f64>, f64, f64, f64)>, // dir, freq, amp, phase
    /// When set, the stone is this committed fixture mesh (local frame, origin at
    /// the centre of mass) instead of the star-shaped implicit surface.
    pub shape: Option<std::sync::Arc<MeshShape>>,
}

/// A fixture stone mesh (fixtures/stones/*), in its own frame.
#[derive(Debug)]
pub struct MeshShape {
    pub id: String,
    pub vertices: Vec<Point3<f64>>,
    pub triangles: Vec<[u32; 3]>,
    /// Radius of the bounding sphere about the origin.
    pub radius: f64,
    pub volume: f64,
}

impl MeshShape {
    /// Nearest ray hit in the local frame (Möller–Trumbore over all triangles).
    pub fn raycast_local(&self, o: &Point3<f64>, d: &Vector3<f64>, tmax: f64) -> Option<f64> {
        let b = o.coords.dot(d);
        let disc = b * b - (o.coords.norm_squared() - self.radius * self.radius);
        if disc <= 0.0 || -b + disc.sqrt() < 0.0 {
            return None;
        }
        let mut best = tmax;
        let mut hit = false;
        for t in &self.triangles {
            let (a, b, c) = (
                self.vertices[t[0] as usize],
                self.vertices[t[1] as usize],
                self.vertices[t[2] as usize],
            );
            let (e1, e2) = (b - a, c - a);
            let p = d.cross(&e2);
            let det = e1.dot(&p);
            if det.abs() < 1e-14 {
                continue;
            }
            let inv = 1.0 / det;
            let s = o - a;
            let u = s.dot(&p) * inv;
            if !(0.0..=1.0).contains(&u) {
                continue;
            }
            let q = s.cross(&e1);
            let v = d.dot(&q) * inv;
            if v < 0.0 || u + v > 1.0 {
                continue;
            }
            let tt = e2.dot(&q) * inv;
            if tt > 1e-9 && tt < best {
                best = tt;
                hit = true;
            }
        }
        hit.then_some(best)
    }

    /// Area-weighted random surface samples (local frame).
    pub fn sample_surface(&self, n: usize, rng: &mut ChaCha8Rng) -> Vec<Point3<f64>> {
        let areas: Vec<f64> = self
            .triangles
            .iter()
            .map(|t| {
                let (a, b, c) = (
                    self.vertices[t[0] as usize],
                    self.vertices[t[1] as usize],
                    self.vertices[t[2] as usize],
                );
                (b - a).cross(&(c - a)).norm() * 0.5
            })
            .collect();
        let total: f64 = areas.iter().sum();
        let mut cum = Vec::with_capacity(areas.len());
        let mut acc = 0.0;
        for a in &areas {
            acc += a / total;
            cum.push(acc);
        }
        (0..n)
            .map(|_| {
                let r: f64 = rng.random();
                let k = cum.partition_point(|&c| c < r).min(cum.len() - 1);
                let t = self.triangles[k];
                let (a, b, c) = (
                    self.vertices[t[0] as usize],
                    self.vertices[t[1] as usize],
                    self.vertices[t[2] as usize],
                );
                let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
                if u + v > 1.0 {
                    u = 1.0 - u;
                    v = 1.0 - v;
                }
                a + (b - a) * u + (c - a) * v
            })
            .collect()
    }
}

/// Loads the fixture stones of `set` ("boulders" or "limestones") whose volume lies
/// in `[min_v, max_v]` m³; empty when the fixtures are absent.
pub fn load_fixture_stones(set: &str, min_v: f64, max_v: f64) -> Vec<std::sync::Arc<MeshShape>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/stones")
        .join(set);
    let Ok(txt) = std::fs::read_to_string(dir.join("manifest.json")) else {
        return vec![];
    };
    let Ok(serde_json::Value::Array(items)) = serde_json::from_str::<serde_json::Value>(&txt)
    else {
        return vec![];
    };
    let mut out = Vec::new();
    for it in items {
        let (Some(id), Some(file), Some(vol)) = (
            it["id"].as_str(),
            it["file"].as_str(),
            it["volume_m3"].as_f64(),
        ) else {
            continue;
        };
        if vol < min_v || vol > max_v {
            continue;
        }
        let Ok(m) = pcseg::io::read_mesh(dir.join(file)) else {
            continue;
        };
        let radius = m
            .vertices
            .iter()
            .map(|p| p.coords.norm())
            .fold(0.0, f64::max)
            * 1.0001;
        out.push(std::sync::Arc::new(MeshShape {
            id: id.to_string(),
            vertices: m.vertices,
            triangles: m.triangles,
            radius,
            volume: vol,
        }));
    }
    out
}

impl Stone {
    pub fn random(rng: &mut ChaCha8Rng, volume: f64) -> Self {
        let scale = Vector3::new(
            rng.random_range(1.0..1.3),
            rng.random_range(0.85..1.1),
            rng.random_range(0.6..0.8),
        );
        let mut waves = Vec::new();
        for _ in 0..7 {
            let d = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .try_normalize(1e-6)
            .unwrap_or(Vector3::x());
            waves.push((
                d,
                rng.random_range(1.5..4.0),
                rng.random_range(0.03..0.08),
                rng.random_range(0.0..2.0 * PI),
            ));
        }
        let mut s = Stone {
            pose: Isometry3::identity(),
            scale,
            r0: 1.0,
            waves,
            shape: None,
        };
        let v1 = s.volume();
        s.r0 = (volume / v1).cbrt();
        s
    }

    /// Radius in the unit-scaled local frame along unit direction u.
    pub fn radius(&self, u: &Vector3<f64>) -> f64 {
        let mut r = 1.0;
        for (d, f, a, ph) in &self.waves {
            r += a * (f * d.dot(u) + ph).sin();
        }
        self.r0 * r
    }

    /// Implicit value (< 0 inside) of a world point.
    pub fn f(&self, p: &Point3<f64>) -> f64 {
        let q = self
            .pose
            .inverse_transform_point(p)
            .coords
            .component_div(&self.scale);
        let n = q.norm();
        if n < 1e-12 {
            return -1.0;
        }
        (n - self.radius(&(q / n))) * self.scale.min()
    }

    pub fn bound_radius(&self) -> f64 {
        if let Some(m) = &self.shape {
            return m.radius;
        }
        self.r0 * 1.5 * self.scale.max()
    }

    /// A fixture-mesh stone at the identity pose.
    pub fn from_shape(shape: std::sync::Arc<MeshShape>) -> Self {
        Stone {
            pose: Isometry3::identity(),
            scale: Vector3::new(1.0, 1.0, 1.0),
            r0: shape.radius / 1.5,
            waves: vec![],
            shape: Some(shape),
        }
    }

    /// Volume by quadrature over the sphere: ∫ R³/3 dΩ · sx·sy·sz.
    pub fn volume(&self) -> f64 {
        let (nt, np) = (60, 120);
        let mut v = 0.0;
        for i in 0..nt {
            let th = PI * (i as f64 + 0.5) / nt as f64;
            for j in 0..np {
                let ph = 2.0 * PI * (j as f64 + 0.5) / np as f64;
                let u = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                v += self.radius(&u).powi(3) / 3.0
                    * th.sin()
                    * (PI / nt as f64)
                    * (2.0 * PI / np as f64);
            }
        }
        v * self.scale.x * self.scale.y * self.scale.z
    }

    /// Surface mesh (UV sphere mapped by R), in world coordinates, outward CCW.
    pub fn mesh(&self, nt: usize, np: usize) -> (Vec<Point3<f64>>, Vec<[u32; 3]>) {
        if let Some(m) = &self.shape {
            return (
                m.vertices.iter().map(|p| self.pose * p).collect(),
                m.triangles.clone(),
            );
        }
        let mut v = Vec::new();
        let pt = |u: Vector3<f64>| {
            self.pose * Point3::from((u * self.radius(&u)).component_mul(&self.scale))
        };
        v.push(pt(Vector3::z()));
        for i in 1..nt {
            let th = PI * i as f64 / nt as f64;
            for j in 0..np {
                let ph = 2.0 * PI * j as f64 / np as f64;
                v.push(pt(Vector3::new(
                    th.sin() * ph.cos(),
                    th.sin() * ph.sin(),
                    th.cos(),
                )));
            }
        }
        v.push(pt(-Vector3::z()));
        let last = (v.len() - 1) as u32;
        let id = |i: usize, j: usize| (1 + (i - 1) * np + j % np) as u32;
        let mut t = Vec::new();
        for j in 0..np {
            t.push([0, id(1, j), id(1, j + 1)]);
            t.push([last, id(nt - 1, j + 1), id(nt - 1, j)]);
        }
        for i in 1..nt - 1 {
            for j in 0..np {
                t.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                t.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        (v, t)
    }

    /// Lowest world z of the surface (sampled).
    pub fn min_z(&self) -> f64 {
        let (v, _) = self.mesh(24, 48);
        v.iter().map(|p| p.z).fold(f64::INFINITY, f64::min)
    }

    /// Ray hit distance, if any.
    pub fn raycast(&self, o: &Point3<f64>, d: &Vector3<f64>, tmax: f64) -> Option<f64> {
        if let Some(m) = &self.shape {
            let ol = self.pose.inverse_transform_point(o);
            let dl = self.pose.inverse_transform_vector(d);
            return m.raycast_local(&ol, &dl, tmax);
        }
        let c = self.pose.translation.vector;
        let oc = o.coords - c;
        let b = oc.dot(d);
        let rb = self.bound_radius();
        let disc = b * b - (oc.norm_squared() - rb * rb);
        if disc <= 0.0 {
            return None;
        }
        let s = disc.sqrt();
        let (t0, t1) = ((-b - s).max(0.0), (-b + s).min(tmax));
        march(|t| self.f(&(o + d * t)), t0, t1, 0.02)
    }
}

fn march(f: impl Fn(f64) -> f64, t0: f64, t1: f64, step: f64) -> Option<f64> {
    if t1 <= t0 {
        return None;
    }
    let mut a = t0;
    let mut fa = f(a);
    if fa < 0.0 {
        return Some(a);
    }
    while a < t1 {
        let b = (a + step).min(t1);
        let fb = f(b);
        if fb < 0.0 {
            let (mut lo, mut hi) = (a, b);
            for _ in 0..20 {
                let m = 0.5 * (lo + hi);
                if f(m) < 0.0 { hi = m } else { lo = m }
            }
            return Some(0.5 * (lo + hi));
        }
        a = b;
        fa = fb;
    }
    let _ = fa;
    None
}

/// Rough terrain height field.
#[derive(Clone, Debug)]
pub struct Terrain {
    pub waves: Vec<(f64, f64, f64, f64)>, // kx, ky, amp, phase
    pub slope: (f64, f64),
}

impl Terrain {
    pub fn random(rng: &mut ChaCha8Rng) -> Self {
        let mut waves = Vec::new();
        for _ in 0..6 {
            waves.push((
                rng.random_range(-2.5..2.5),
                rng.random_range(-2.5..2.5),
                rng.random_range(0.004..0.012),
                rng.random_range(0.0..2.0 * PI),
            ));
        }
        Terrain {
            waves,
            slope: (rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02)),
        }
    }
    pub fn h(&self, x: f64, y: f64) -> f64 {
        let mut z = self.slope.0 * x + self.slope.1 * y;
        for (kx, ky, a, ph) in &self.waves {
            z += a * (kx * x + ky * y + ph).sin();
        }
        z
    }
    pub fn raycast(&self, o: &Point3<f64>, d: &Vector3<f64>, tmax: f64) -> Option<f64> {
        // conservative bound of |h| along the ray: skip the part of the ray that
        // stays above every possible terrain height (the march is expensive)
        let reach = o.x.abs().max(o.y.abs()) + tmax;
        let hb = self.waves.iter().map(|w| w.2.abs()).sum::<f64>()
            + (self.slope.0.abs() + self.slope.1.abs()) * reach
            + 1e-3;
        let mut t0 = 0.0;
        if o.z > hb {
            if d.z >= 0.0 {
                return None;
            }
            t0 = (o.z - hb) / -d.z;
        }
        march(
            |t| {
                let p = o + d * t;
                p.z - self.h(p.x, p.y)
            },
            t0,
            tmax,
            0.05,
        )
    }
}

pub struct Scene {
    pub terrain: Terrain,
    pub stones: Vec<Stone>,
}

impl Scene {
    /// 7 stones of 0.5–1 m³ spread in front of the machine (x in [3.5, 9] m).
    pub fn random(seed: u64, n_stones: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let terrain = Terrain::random(&mut rng);
        let mut stones: Vec<Stone> = Vec::new();
        let mut tries = 0;
        while stones.len() < n_stones && tries < 10_000 {
            tries += 1;
            let vol = rng.random_range(0.5..1.0);
            let mut s = Stone::random(&mut rng, vol);
            let (r, a) = (rng.random_range(4.0..9.0), rng.random_range(-0.9..0.9f64));
            let (x, y) = (r * a.cos(), r * a.sin());
            let rad = s.r0 * s.scale.max() * 1.1;
            if stones.iter().any(|o| {
                let oc = o.pose.translation.vector;
                ((oc.x - x).powi(2) + (oc.y - y).powi(2)).sqrt()
                    < rad + o.r0 * o.scale.max() * 1.1 + 0.5
            }) {
                continue;
            }
            let rot = UnitQuaternion::from_euler_angles(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(0.0..2.0 * PI),
            );
            s.pose = Isometry3::from_parts(Translation3::new(x, y, 0.0), rot);
            let mz = s.min_z();
            s.pose.translation.vector.z = terrain.h(x, y) - mz - 0.03;
            stones.push(s);
        }
        Scene { terrain, stones }
    }

    /// Like [`Scene::random`] but with fixture boulders of 0.5–1 m³ (the stones the
    /// missions use) when they exist; falls back to star-shaped stones otherwise.
    pub fn random_boulders(seed: u64, n_stones: usize) -> Self {
        let shapes = load_fixture_stones("boulders", 0.5, 1.0);
        if shapes.len() < n_stones {
            return Self::random(seed, n_stones);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xb01d);
        let terrain = Terrain::random(&mut rng);
        let mut pool: Vec<usize> = (0..shapes.len()).collect();
        let mut stones: Vec<Stone> = Vec::new();
        let mut tries = 0;
        while stones.len() < n_stones && tries < 10_000 {
            tries += 1;
            let k = rng.random_range(0..pool.len());
            let mut s = Stone::from_shape(shapes[pool[k]].clone());
            let (r, a) = (rng.random_range(4.0..9.0), rng.random_range(-0.9..0.9f64));
            let (x, y) = (r * a.cos(), r * a.sin());
            let rad = s.bound_radius();
            if stones.iter().any(|o| {
                (o.pose.translation.vector.xy() - nalgebra::Vector2::new(x, y)).norm()
                    < rad + o.bound_radius() + 0.2
            }) {
                continue;
            }
            pool.swap_remove(k);
            let rot = UnitQuaternion::from_euler_angles(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(0.0..2.0 * PI),
            );
            s.pose = Isometry3::from_parts(Translation3::new(x, y, 0.0), rot);
            let mz = s.min_z();
            s.pose.translation.vector.z = terrain.h(x, y) - mz - 0.03;
            stones.push(s);
        }
        Scene { terrain, stones }
    }

    /// First hit along a ray: (distance, label 0 = terrain, k+1 = stone k).
    pub fn raycast(&self, o: &Point3<f64>, d: &Vector3<f64>, tmax: f64) -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = self.terrain.raycast(o, d, tmax).map(|t| (t, 0));
        for (k, s) in self.stones.iter().enumerate() {
            let lim = best.map_or(tmax, |b| b.0);
            if let Some(t) = s.raycast(o, d, lim)
                && best.is_none_or(|b| t < b.0)
            {
                best = Some((t, k + 1));
            }
        }
        best
    }
}

/// A labelled scan.
pub struct Scan {
    pub points: Vec<Point3<f64>>,
    pub labels: Vec<usize>,
}

fn cast_all(
    scene: &Scene,
    rays: &[(Point3<f64>, Vector3<f64>)],
    sigma: f64,
    rng: &mut ChaCha8Rng,
) -> Scan {
    let mut points = Vec::new();
    let mut labels = Vec::new();
    for (o, d) in rays {
        if let Some((t, l)) = scene.raycast(o, d, 20.0) {
            // Box-Muller-free noise: sum of uniforms (approx normal)
            let n: f64 = (0..4).map(|_| rng.random_range(-1.0..1.0)).sum::<f64>() * sigma * 0.866;
            points.push(o + d * (t + n));
            labels.push(l);
        }
    }
    Scan { points, labels }
}

/// Cabin-mounted LiDAR at 3 m height, swinging ±0.6 rad in yaw over `n_scans`
/// scans; 16 beams between −45° and −8°, azimuth ±70° in steps of `az_step`.
pub fn lidar_scan(scene: &Scene, seed: u64, n_scans: usize, az_step: f64, sigma: f64) -> Scan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let o = Point3::new(0.0, 0.0, 3.0);
    let mut rays = Vec::new();
    for s in 0..n_scans {
        let yaw =
            -0.6 + 1.2 * s as f64 / (n_scans.max(2) - 1) as f64 + rng.random_range(-0.01..0.01);
        for b in 0..16 {
            // the tilted, swinging sensor sweeps its 16 rings across the scene:
            // each scan shifts all rings by a fraction of the ring spacing
            let frac = (s as f64 * 0.618_034).fract();
            let el = (-45.0 + 37.0 * (b as f64 + frac) / 16.0).to_radians();
            let mut az = -70f64.to_radians();
            while az < 70f64.to_radians() {
                let a = yaw + az;
                rays.push((
                    o,
                    Vector3::new(el.cos() * a.cos(), el.cos() * a.sin(), el.sin()),
                ));
                az += az_step;
            }
        }
    }
    cast_all(scene, &rays, sigma, &mut rng)
}

/// A downward-looking "drone" camera-like sampler at height `h` above (6, 0):
/// a regular grid of rays in a cone, other density and noise than the LiDAR.
pub fn drone_scan(scene: &Scene, seed: u64, h: f64, n_side: usize, sigma: f64) -> Scan {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xd20e);
    let o = Point3::new(4.0, -3.0, h);
    let mut rays = Vec::new();
    for i in 0..n_side {
        for j in 0..n_side {
            let tx = 7.0 * (i as f64 / (n_side - 1) as f64) - 1.0;
            let ty = 12.0 * (j as f64 / (n_side - 1) as f64) - 6.0;
            let tgt = Point3::new(tx + 2.5, ty + 3.0, 0.0);
            let _ = &mut rng;
            rays.push((o, (tgt - o).normalize()));
        }
    }
    cast_all(scene, &rays, sigma, &mut rng)
}

/// Voxel-downsample a labelled scan (label of the first point in each voxel).
pub fn voxelize(scan: &Scan, res: f64) -> Scan {
    let (pts, reps) = pcseg::filters::voxel_grid(&scan.points, res, 1).unwrap();
    Scan {
        labels: reps.iter().map(|&i| scan.labels[i]).collect(),
        points: pts,
    }
}

/// Checks that each stone with at least `min_pts` non-ground points is its own
/// segment: the segment holding most of stone k's points contains ≥ 90 % of them
/// and is ≥ 90 % pure, and no two stones share a segment.
pub fn each_stone_own_segment(
    scan: &Scan,
    seg: &pcseg::segment::Segmentation,
    n_stones: usize,
    min_pts: usize,
) -> Result<(), String> {
    let mut seg_of = vec![usize::MAX; scan.points.len()];
    for (s, sg) in seg.segments.iter().enumerate() {
        for &i in &sg.indices {
            seg_of[i] = s;
        }
    }
    let mut used = std::collections::HashSet::new();
    for k in 1..=n_stones {
        let mine: Vec<usize> = (0..scan.points.len())
            .filter(|&i| scan.labels[i] == k)
            .collect();
        let ground: std::collections::HashSet<usize> = seg.ground.iter().copied().collect();
        let mine_ng: Vec<usize> = mine
            .iter()
            .copied()
            .filter(|i| !ground.contains(i))
            .collect();
        if mine_ng.len() < min_pts {
            continue;
        }
        let mut counts = std::collections::HashMap::new();
        for &i in &mine_ng {
            *counts.entry(seg_of[i]).or_insert(0usize) += 1;
        }
        let (&best, &cnt) = counts.iter().max_by_key(|e| *e.1).unwrap();
        if best == usize::MAX {
            return Err(format!(
                "stone {k}: most of its {} points are in no segment",
                mine_ng.len()
            ));
        }
        if (cnt as f64) < 0.9 * mine_ng.len() as f64 {
            return Err(format!(
                "stone {k}: split, best segment holds {cnt}/{}",
                mine_ng.len()
            ));
        }
        let size = seg.segments[best].indices.len();
        if (cnt as f64) < 0.9 * size as f64 {
            return Err(format!("stone {k}: segment impure, {cnt}/{size}"));
        }
        if !used.insert(best) {
            return Err(format!("stone {k}: shares a segment"));
        }
    }
    Ok(())
}

/// Random rigid transform: translation up to `max_t` (xy) and yaw up to `max_yaw`.
pub fn random_offset(rng: &mut ChaCha8Rng, max_t: f64, max_yaw: f64) -> Isometry3<f64> {
    let a = rng.random_range(0.0..2.0 * PI);
    let r = rng.random_range(0.0..max_t);
    Isometry3::from_parts(
        Translation3::new(r * a.cos(), r * a.sin(), rng.random_range(-0.5..0.5)),
        UnitQuaternion::from_euler_angles(0.0, 0.0, rng.random_range(-max_yaw..max_yaw)),
    )
}

/// Point-to-plane ICP used as the `Align` adapter in tests/examples (icp-slam
/// owns the real ICP; pcseg only declares the port). Target normals by PCA of 10
/// neighbours; the correspondence gate shrinks geometrically from `max_distance`
/// to `min_distance`; converged when the last update is below 1e-5 m / 1e-6 rad
/// at the final gate.
pub struct TestIcp {
    pub iterations: usize,
    pub max_distance: f64,
    pub min_distance: f64,
}

impl Default for TestIcp {
    fn default() -> Self {
        TestIcp {
            iterations: 40,
            max_distance: 0.3,
            min_distance: 0.05,
        }
    }
}

impl pcseg::registration::Align for TestIcp {
    fn align(
        &self,
        source: &[Point3<f64>],
        target: &[Point3<f64>],
        initial: &Isometry3<f64>,
    ) -> pcseg::registration::AlignResult {
        use nalgebra::{Matrix6, Vector6};
        let mut t = *initial;
        if target.len() < 3 || source.len() < 6 {
            return pcseg::registration::AlignResult {
                transform: t,
                converged: false,
            };
        }
        let tree = pcseg::KdTree::new(target);
        let nrm = pcseg::normals::estimate_normals_with_tree(
            target,
            &tree,
            &pcseg::normals::NormalParams {
                neighbourhood: pcseg::normals::Neighbourhood::Knn(
                    std::env::var("PCSEG_ICP_NK")
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(10),
                ),
                orientation: pcseg::normals::Orientation::None,
            },
        )
        .normals;
        let mut converged = false;
        let mut gate = self.max_distance;
        for _ in 0..self.iterations {
            use rayon::prelude::*;
            let mut a = Matrix6::<f64>::zeros();
            let mut b = Vector6::<f64>::zeros();
            let mut n_used = 0usize;
            // nearest-neighbour queries in parallel, sums in input order (deterministic)
            let terms: Vec<Option<(Vector6<f64>, f64)>> = source
                .par_iter()
                .map(|p| {
                    let q = t * p;
                    let (j, d2) = tree.nearest(&q)?;
                    (d2 <= gate * gate).then(|| {
                        let n = nrm[j];
                        let c = q.coords.cross(&n);
                        (
                            Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z),
                            (q - target[j]).dot(&n),
                        )
                    })
                })
                .collect();
            for (jac, r) in terms.iter().flatten() {
                a += jac * jac.transpose();
                b += jac * *r;
                n_used += 1;
            }
            if n_used < 6 {
                break;
            }
            let Some(ch) = a.cholesky() else { break };
            let x = -ch.solve(&b);
            let dt = Isometry3::new(
                Vector3::new(x[3], x[4], x[5]),
                Vector3::new(x[0], x[1], x[2]),
            );
            t = dt * t;
            let small = x.fixed_rows::<3>(3).norm() < 1e-4 && x.fixed_rows::<3>(0).norm() < 2e-5;
            if small && gate <= self.min_distance {
                converged = true;
                break;
            }
            if small || x.fixed_rows::<3>(3).norm() < 0.2 * gate {
                gate = (gate * 0.7).max(self.min_distance);
            }
        }
        pcseg::registration::AlignResult {
            transform: t,
            converged,
        }
    }
}
