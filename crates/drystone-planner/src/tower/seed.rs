//! Analytic seating of a stone on the stack (beyond the dissertation): the bottom face of
//! the new stone is laid flat on a top face of the stack and slid so that the vertical
//! projection of its centre of mass lies as deep inside the contact polygon (the
//! intersection of the two faces) as possible, while the combined centre of mass of every
//! stone above each lower level stays inside that level's support polygon. Physics
//! (Algorithm 1 and the settling checks) then only has to confirm the seat.
//!
//! Both hulls are convex and the two faces are hull faces, so with the planes coincident
//! the stones are separated by the common plane and touch exactly in the intersection of
//! the face polygons. For a point inside two convex polygons, its distance from the
//! boundary of the intersection is the smaller of its distances from the two boundaries;
//! this splits the search into a 2-D position search (the top face and the load terms) and
//! a yaw search (the bottom face), see [`seat_on_face`].
//!
//! The look-ahead ([`rest_states`], [`bottleneck`]) rates a partial tower by the smallest
//! margin any later level would get: a stone resting on its face `B` offers the inradius
//! of its most upward face to the next stone, which keeps its CoM inside with its own
//! face margin at most.

use nalgebra::{Isometry3, Point2, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use super::facets::HullFace;
use super::{PlacedStone, TowerStone};
use crate::support::SupportPolygon;

/// A planar face in the world frame: upward unit normal, polygon counter-clockwise about it.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldFace {
    /// Upward unit normal.
    pub normal: Vector3<f64>,
    /// Corners, counter-clockwise about `normal`.
    pub polygon: Vec<Point3<f64>>,
    /// Area (m²).
    pub area: f64,
    /// Index of the face in the top stone's [`TowerStone::faces`].
    pub face: usize,
}

/// The load a lower level carries: its support polygon and the mass and first moment of
/// every stone resting on it (itself included).
#[derive(Debug, Clone)]
pub struct Load {
    /// Support polygon of the level on the stone below (or the ground).
    pub support: SupportPolygon,
    /// Mass of the level and every stone above it (kg).
    pub mass: f64,
    /// Σ mass · CoM of the same stones (kg m).
    pub moment: Vector3<f64>,
}

/// A seat of a stone's bottom face on a top face of the stack (or on the ground).
#[derive(Debug, Clone, PartialEq)]
pub struct Seat {
    /// Pose of the stone's CoM frame with the bottom face exactly on the top plane.
    pub pose: Isometry3<f64>,
    /// Index of the bottom face in the stone's [`TowerStone::faces`].
    pub bottom_face: usize,
    /// Index of the top face in the top stone's faces (`None` = the ground).
    pub top_face: Option<usize>,
    /// Smallest of the contact margin and the load margins (m).
    pub margin: f64,
    /// Distance of the vertical CoM projection from the boundary of the contact polygon (m).
    pub contact_margin: f64,
    /// Area of the contact polygon (m²; `inf` on the ground).
    pub area: f64,
}

/// The faces of the top stone of `placed` whose world normal is within `max_tilt` of
/// `up` and above which no vertex of the stack rises by more than `clearance` (m).
pub fn stack_top_faces(
    inventory: &[TowerStone],
    placed: &[PlacedStone],
    up: &Vector3<f64>,
    max_tilt: f64,
    clearance: f64,
) -> Vec<WorldFace> {
    let Some(top) = placed.last() else {
        return Vec::new();
    };
    let c = max_tilt.cos();
    inventory[top.stone]
        .faces
        .iter()
        .enumerate()
        .filter_map(|(k, f)| {
            let n = top.pose.rotation * f.normal;
            if n.dot(up) < c || f.polygon.len() < 3 {
                return None;
            }
            let poly: Vec<Point3<f64>> = f.polygon.iter().map(|p| top.pose * p).collect();
            let d = n.dot(&poly[0].coords);
            let pokes = placed.iter().any(|p| {
                inventory[p.stone]
                    .mesh
                    .vertices
                    .iter()
                    .any(|v| n.dot(&(p.pose * v).coords) > d + clearance)
            });
            (!pokes).then_some(WorldFace {
                normal: n,
                polygon: poly,
                area: f.area,
                face: k,
            })
        })
        .collect()
}

/// Signed distance of `p` from the boundary of the convex counter-clockwise polygon `poly`
/// (positive inside; outside, a lower bound of minus the distance).
pub(crate) fn sd_convex(poly: &[Point2<f64>], p: &Point2<f64>) -> f64 {
    let k = poly.len();
    if k < 3 {
        return f64::NEG_INFINITY;
    }
    let mut m = f64::INFINITY;
    for i in 0..k {
        let (a, b) = (poly[i], poly[(i + 1) % k]);
        let e = b - a;
        let len = e.norm();
        if len < 1e-12 {
            continue;
        }
        m = m.min((e.x * (p.y - a.y) - e.y * (p.x - a.x)) / len);
    }
    m
}

/// Signed area of a polygon (positive if counter-clockwise).
pub(crate) fn signed_area(poly: &[Point2<f64>]) -> f64 {
    let k = poly.len();
    (0..k)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % k]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0
}

/// Intersection of two convex counter-clockwise polygons (Sutherland–Hodgman).
pub(crate) fn clip_convex(subject: &[Point2<f64>], clip: &[Point2<f64>]) -> Vec<Point2<f64>> {
    let mut out = subject.to_vec();
    let k = clip.len();
    for i in 0..k {
        if out.is_empty() {
            break;
        }
        let (a, b) = (clip[i], clip[(i + 1) % k]);
        let e = b - a;
        let side = |p: &Point2<f64>| e.x * (p.y - a.y) - e.y * (p.x - a.x);
        let input = std::mem::take(&mut out);
        for j in 0..input.len() {
            let (p, q) = (input[j], input[(j + 1) % input.len()]);
            let (sp, sq) = (side(&p), side(&q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                out.push(p + (q - p) * t);
            }
        }
    }
    out
}

/// Maximises a concave function over a box by a grid and a shrinking pattern search.
fn maximise_2d(
    lo: Point2<f64>,
    hi: Point2<f64>,
    f: impl Fn(&Point2<f64>) -> f64,
) -> (Point2<f64>, f64) {
    const N: usize = 16;
    let span = hi - lo;
    let mut best = (nalgebra::center(&lo, &hi), f64::NEG_INFINITY);
    for i in 0..=N {
        for j in 0..=N {
            let p = Point2::new(
                lo.x + span.x * i as f64 / N as f64,
                lo.y + span.y * j as f64 / N as f64,
            );
            let v = f(&p);
            if v > best.1 {
                best = (p, v);
            }
        }
    }
    let mut h = span.x.max(span.y) / N as f64;
    while h > 1e-5 {
        let mut moved = false;
        for (dx, dy) in [
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 1.0),
            (0.0, -1.0),
            (0.7, 0.7),
            (-0.7, 0.7),
            (0.7, -0.7),
            (-0.7, -0.7),
        ] {
            let p = Point2::new(best.0.x + dx * h, best.0.y + dy * h);
            let v = f(&p);
            if v > best.1 {
                best = (p, v);
                moved = true;
            }
        }
        if !moved {
            h /= 2.0;
        }
    }
    best
}

/// Orthonormal in-plane axes (u, w) with u × w = n.
fn plane_axes(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = (a - n * n.dot(&a)).normalize();
    (u, n.cross(&u))
}

/// Rotation taking `from` onto `to` (unit vectors), also when they are opposite.
fn rotation_onto(from: &Vector3<f64>, to: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(from, to).unwrap_or_else(|| {
        let (u, _) = plane_axes(from);
        UnitQuaternion::from_axis_angle(&Unit::new_normalize(u), std::f64::consts::PI)
    })
}

/// Distance of the plane of `face` from the CoM (origin) and the foot of the CoM on it.
fn face_height(face: &HullFace) -> (f64, Point3<f64>) {
    let d = face.normal.dot(&face.centroid.coords);
    (d, Point3::from(face.normal * d))
}

/// Seats face `bottom` of `stone` on `top` (a face of the stack, `None` = the ground at
/// `ground_point`): orientation with the bottom normal opposite the top normal, the best
/// of `n_yaw` yaw angles about it, and the in-plane position maximising the smallest of
/// (a) the distance of the vertical CoM projection from the contact polygon's boundary
/// and (b) every lower level's load margin (the combined CoM of the stones it carries,
/// the new one included, inside its support polygon). Among yaws within 0.5 mm of the
/// best margin the largest contact area wins. `None` if the face is degenerate.
pub fn seat_on_face(
    stone: &TowerStone,
    bottom: usize,
    top: Option<&WorldFace>,
    ground_point: &Point3<f64>,
    loads: &[Load],
    n_yaw: usize,
) -> Option<Seat> {
    let face = stone.faces.get(bottom)?;
    if face.polygon.len() < 3 {
        return None;
    }
    let (d_b, foot) = face_height(face);
    if d_b <= 0.0 {
        return None;
    }
    let mass = stone.mass.mass;
    let Some(top) = top else {
        // the ground: any position, no load terms; yaw is free
        let q = rotation_onto(&face.normal, &-Vector3::z());
        let com = ground_point.coords + Vector3::z() * d_b;
        return Some(Seat {
            pose: Isometry3::from_parts(Translation3::from(com), q),
            bottom_face: bottom,
            top_face: None,
            margin: face.com_margin,
            contact_margin: face.com_margin,
            area: f64::INFINITY,
        });
    };
    let n = top.normal;
    if n.z <= 1e-3 {
        return None;
    }
    let origin = top
        .polygon
        .iter()
        .fold(Vector3::zeros(), |s, p| s + p.coords)
        / top.polygon.len() as f64;
    let (u, w) = plane_axes(&n);
    let to2 = |v: &Vector3<f64>| Point2::new(v.dot(&u), v.dot(&w));
    let mut t2: Vec<Point2<f64>> = top
        .polygon
        .iter()
        .map(|p| to2(&(p.coords - origin)))
        .collect();
    if signed_area(&t2) < 0.0 {
        t2.reverse();
    }
    let q0 = rotation_onto(&face.normal, &-n);
    let mut b2: Vec<Point2<f64>> = face
        .polygon
        .iter()
        .map(|p| to2(&(q0 * (p - foot))))
        .collect();
    if signed_area(&b2) < 0.0 {
        b2.reverse();
    }
    // vertical projection of the CoM relative to its foot along the normal
    let delta = -Point2::new(u.z, w.z).coords * (d_b / n.z);
    let com_of = |x: &Point2<f64>| origin + u * x.x + w * x.y + n * d_b;
    let down = -Vector3::z();
    let f = |x: &Point2<f64>| {
        let mut m = sd_convex(&t2, &(x + delta));
        let c = com_of(x);
        for l in loads {
            let combined = (l.moment + c * mass) / (l.mass + mass);
            m = m.min(super::facets::signed_margin(
                &l.support,
                &Point3::from(combined),
                &down,
            ));
        }
        m
    };
    let (lo, hi) = t2.iter().fold(
        (
            Point2::new(f64::INFINITY, f64::INFINITY),
            Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), p| {
            let p = p - delta;
            (
                Point2::new(lo.x.min(p.x), lo.y.min(p.y)),
                Point2::new(hi.x.max(p.x), hi.y.max(p.y)),
            )
        },
    );
    let (x, fx) = maximise_2d(lo, hi, f);
    let t_margin = sd_convex(&t2, &(x + delta));
    let mut cands = Vec::with_capacity(n_yaw.max(1));
    for k in 0..n_yaw.max(1) {
        let psi = std::f64::consts::TAU * k as f64 / n_yaw.max(1) as f64;
        let (s, c) = psi.sin_cos();
        let rb: Vec<Point2<f64>> = b2
            .iter()
            .map(|p| Point2::new(c * p.x - s * p.y + x.x, s * p.x + c * p.y + x.y))
            .collect();
        let h = sd_convex(&rb, &(x + delta));
        let area = signed_area(&clip_convex(&t2, &rb)).max(0.0);
        cands.push((psi, fx.min(h), t_margin.min(h), area));
    }
    let best_m = cands.iter().map(|c| c.1).fold(f64::NEG_INFINITY, f64::max);
    let (psi, margin, contact_margin, area) = cands
        .into_iter()
        .filter(|c| c.1 >= best_m - 5e-4)
        .max_by(|a, b| a.3.total_cmp(&b.3))?;
    let q = UnitQuaternion::from_axis_angle(&Unit::new_normalize(n), psi) * q0;
    Some(Seat {
        pose: Isometry3::from_parts(Translation3::from(com_of(&x)), q),
        bottom_face: bottom,
        top_face: Some(top.face),
        margin,
        contact_margin,
        area,
    })
}

/// Radius of the largest disc inside a face polygon (m).
pub(crate) fn inradius(face: &HullFace) -> f64 {
    if face.polygon.len() < 3 {
        return 0.0;
    }
    let (u, w) = plane_axes(&face.normal);
    let mut p2: Vec<Point2<f64>> = face
        .polygon
        .iter()
        .map(|p| Point2::new(p.coords.dot(&u), p.coords.dot(&w)))
        .collect();
    if signed_area(&p2) < 0.0 {
        p2.reverse();
    }
    let (lo, hi) = p2.iter().fold(
        (
            Point2::new(f64::INFINITY, f64::INFINITY),
            Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        ),
        |(lo, hi), p| {
            (
                Point2::new(lo.x.min(p.x), lo.y.min(p.y)),
                Point2::new(hi.x.max(p.x), hi.y.max(p.y)),
            )
        },
    );
    maximise_2d(lo, hi, |x| sd_convex(&p2, x)).1.max(0.0)
}

/// One way a stone can rest: on face `face` (CoM margin `margin` on a level plane),
/// offering a top face of inradius `top_radius` (0 if no face is within `max_tilt` of
/// straight up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestState {
    /// Bottom face index.
    pub face: usize,
    /// CoM margin of the bottom face (m).
    pub margin: f64,
    /// Inradius of the best top face (m).
    pub top_radius: f64,
}

/// The stable rest states of a stone (bottom faces with a positive CoM margin).
pub fn rest_states(stone: &TowerStone, max_tilt: f64) -> Vec<RestState> {
    let c = max_tilt.cos();
    stone
        .faces
        .iter()
        .enumerate()
        .filter(|(_, f)| f.com_margin > 0.0)
        .map(|(k, b)| RestState {
            face: k,
            margin: b.com_margin,
            top_radius: top_radius(&stone.faces, &-b.normal, c),
        })
        .collect()
}

/// Inradius of the best face whose normal is within `cos_tilt` of `up` (stone frame).
pub(crate) fn top_radius(faces: &[HullFace], up: &Vector3<f64>, cos_tilt: f64) -> f64 {
    faces
        .iter()
        .filter(|f| f.normal.dot(up) >= cos_tilt)
        .map(inradius)
        .fold(0.0, f64::max)
}

/// Best smallest margin of `depth` more levels built from the stones `remaining` (each
/// with its rest states) on a top face of inradius `radius`: each level's margin is the
/// smaller of the top face's inradius less `slack` (the placement error a translation
/// eats from it) and the new stone's face margin. `inf` for depth 0.
pub fn bottleneck(radius: f64, remaining: &[&[RestState]], depth: usize, slack: f64) -> f64 {
    if depth == 0 {
        return f64::INFINITY;
    }
    let mut best = f64::NEG_INFINITY;
    for (i, states) in remaining.iter().enumerate() {
        let rest: Vec<&[RestState]> = remaining
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, s)| *s)
            .collect();
        for s in states.iter() {
            let here = (radius - slack).min(s.margin);
            if here <= best {
                continue;
            }
            let v = here.min(bottleneck(s.top_radius, &rest, depth - 1, slack));
            best = best.max(v);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::StoneMesh;

    fn sq(a: f64, x: f64, y: f64) -> Vec<Point2<f64>> {
        vec![
            Point2::new(x, y),
            Point2::new(x + a, y),
            Point2::new(x + a, y + a),
            Point2::new(x, y + a),
        ]
    }

    #[test]
    fn clip_and_distance_of_squares() {
        let a = sq(2.0, 0.0, 0.0);
        let b = sq(2.0, 1.0, 1.0);
        let c = clip_convex(&a, &b);
        assert!((signed_area(&c) - 1.0).abs() < 1e-12);
        assert!((sd_convex(&a, &Point2::new(1.0, 0.5)) - 0.5).abs() < 1e-12);
        assert!(sd_convex(&a, &Point2::new(3.0, 1.0)) < 0.0);
        assert!(clip_convex(&a, &sq(1.0, 5.0, 5.0)).len() < 3);
    }

    #[test]
    fn box_on_box_seat_is_centred_and_flat() {
        let base = TowerStone::new(
            "a",
            &StoneMesh::cuboid(Vector3::new(0.2, 0.1, 0.05)),
            2700.0,
        )
        .unwrap();
        let small = TowerStone::new(
            "b",
            &StoneMesh::cuboid(Vector3::new(0.06, 0.06, 0.04)),
            2700.0,
        )
        .unwrap();
        let inv = vec![base, small];
        let placed = vec![PlacedStone {
            stone: 0,
            pose: Isometry3::translation(0.3, -0.1, 0.025),
        }];
        let tops = stack_top_faces(&inv, &placed, &Vector3::z(), 0.3, 1e-3);
        assert_eq!(tops.len(), 1);
        assert!((tops[0].area - 0.02).abs() < 1e-9);
        // the small box's largest face (0.06 x 0.06) down, seated on the base's top
        let s = seat_on_face(&inv[1], 0, Some(&tops[0]), &Point3::origin(), &[], 12).unwrap();
        assert!((s.pose.translation.z - 0.07).abs() < 1e-9, "{:?}", s.pose);
        // the CoM is at least 2 cm from the top face's edges (its inradius is 5 cm) and
        // limited by the small face's own margin (3 cm)
        assert!((s.margin - 0.03).abs() < 1e-4, "{}", s.margin);
        assert!((s.area - 0.0036).abs() < 1e-6, "{}", s.area);
        let n_down = s.pose.rotation * inv[1].faces[0].normal;
        assert!((n_down + Vector3::z()).norm() < 1e-9);
    }

    #[test]
    fn load_margin_pulls_the_seat_over_the_support() {
        let base = TowerStone::new(
            "a",
            &StoneMesh::cuboid(Vector3::new(0.2, 0.1, 0.05)),
            2700.0,
        )
        .unwrap();
        let inv = vec![base.clone(), base];
        let placed = vec![PlacedStone {
            stone: 0,
            pose: Isometry3::translation(0.0, 0.0, 0.025),
        }];
        let tops = stack_top_faces(&inv, &placed, &Vector3::z(), 0.3, 1e-3);
        // a support polygon only under the base's +x half: the seat must move to +x
        let pts = [
            Point3::new(0.0, -0.05, 0.0),
            Point3::new(0.1, -0.05, 0.0),
            Point3::new(0.1, 0.05, 0.0),
            Point3::new(0.0, 0.05, 0.0),
        ];
        let support = SupportPolygon::from_points(&pts, 1e-6, &Vector3::z()).unwrap();
        let m = inv[0].mass.mass;
        let loads = [Load {
            support,
            mass: m,
            moment: Vector3::new(0.0, 0.0, 0.025) * m,
        }];
        let s = seat_on_face(&inv[1], 0, Some(&tops[0]), &Point3::origin(), &loads, 8).unwrap();
        // max over x of min(x/2, 0.1 - x): x = 1/15 m, margin 1/30 m (centred without load)
        assert!(
            (s.pose.translation.x - 0.2 / 3.0).abs() < 1e-4,
            "{:?}",
            s.pose
        );
        assert!((s.margin - 0.1 / 3.0).abs() < 1e-4, "{}", s.margin);
        assert!((s.pose.translation.z - 0.075).abs() < 1e-9);
        let free = seat_on_face(&inv[1], 0, Some(&tops[0]), &Point3::origin(), &[], 8).unwrap();
        assert!((free.margin - 0.05).abs() < 1e-4, "{}", free.margin);
    }

    #[test]
    fn bottleneck_prefers_the_chain_that_keeps_going() {
        let wide = [RestState {
            face: 0,
            margin: 0.02,
            top_radius: 0.02,
        }];
        let dead_end = [RestState {
            face: 0,
            margin: 0.03,
            top_radius: 0.001,
        }];
        let rem: Vec<&[RestState]> = vec![&dead_end, &wide];
        // one level: the larger face margin wins (limited by the radius 0.025)
        assert!((bottleneck(0.025, &rem, 1, 0.0) - 0.025).abs() < 1e-12);
        // two levels: wide first, then dead_end on it (0.02), not dead_end first (0.001)
        assert!((bottleneck(0.025, &rem, 2, 0.0) - 0.02).abs() < 1e-12);
        // the slack comes off the top faces only: 0.025 - 0.004 and 0.02 - 0.004
        assert!((bottleneck(0.025, &rem, 2, 0.004) - 0.016).abs() < 1e-12);
        assert_eq!(bottleneck(0.01, &rem, 0, 0.0), f64::INFINITY);
    }
}
