//! Convex grains in the packers: the random pose of each particle, its body as a parry shape, and the exact
//! overlap check of a shaped packing.
//!
//! **Poses.** A particle of a shaped packing takes one shape of the library (uniform over its shapes) and a
//! uniformly random orientation: the unit quaternion of Shoemake's method (K. Shoemake, "Uniform random
//! rotations", Graphics Gems III, 1992, pp. 124–132), from three uniform numbers u₁, u₂, u₃ ∈ [0, 1):
//! q = (√(1−u₁) sin 2πu₂, √(1−u₁) cos 2πu₂, √u₁ sin 2πu₃, √u₁ cos 2πu₃) as (x, y, z, w), which is uniform on
//! the unit 3-sphere, i.e. distributed by the Haar measure of SO(3). The draws come from their own ChaCha8
//! stream of the scene seed, [`POSE_STREAM`], so the streams of the spheres (RSA's positions, the
//! compaction's velocities) are drawn exactly as without shapes. The equivalent-volume diameters are the
//! PSD's, as for spheres.
//!
//! **Bodies.** Shape s of the library is a body-frame polyhedron of unit equivalent-volume diameter
//! ([`crate::geometry::polyhedron`]); particle i of equivalent-volume radius rᵢ is that body scaled by 2rᵢ,
//! centred on its centroid. Two radii bound it for any orientation: the bounding radius 2rᵢ·max|v| (no vertex
//! is farther from the centroid) and the inradius 2rᵢ·min over the faces of the face plane's distance to the
//! centroid (the ball of that radius lies inside the body, so the centroid is at least that far from any
//! wall the body does not cross).
//!
//! **Exact check** ([`diagnose`]): the candidate pairs are those whose bounding spheres come within the
//! contact tolerance (a cell grid, [`crate::geometry::grid`]), and each is measured with parry's
//! `query::contact` between the two convex polyhedra (GJK, and EPA for penetrating pairs), in the frame of
//! the first particle (the offset of the centres taken in f64, then single precision as rapier is). The
//! overlap of a pair is its penetration depth δ (the shortest translation that separates the two bodies),
//! relative to the smaller equivalent radius, as δ/min(rᵢ, rⱼ) is for spheres; a wall penetration is the
//! distance of the farthest vertex beyond the wall, relative to the particle's equivalent radius. φ is
//! Σ Vᵢ / V_box with the exact volumes Vᵢ = 4/3 π rᵢ³ of the bodies; the overlap volume of two polyhedra is
//! not computed, so `volume_fraction_corrected` is φ itself.

use parry3d::math::{Pose, Rotation, Vector};
use parry3d::shape::{ConvexPolyhedron, Shape};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::base::error::{Error, Result};
use crate::geometry::contacts::Diagnostics;
use crate::geometry::packing::Packing;
use crate::geometry::polyhedron::Polyhedron;

/// The ChaCha stream of the shapes and orientations (RSA uses stream 1, the compaction 2).
pub const POSE_STREAM: u64 = 11;

/// The shapes and orientations of a packing's particles, drawn in a fixed order from [`POSE_STREAM`].
pub struct PoseSampler {
    rng: ChaCha8Rng,
    shapes: u32,
}

impl PoseSampler {
    /// The sampler of scene seed `seed` for a library of `shapes` shapes (at least 1).
    pub fn new(seed: u64, shapes: usize) -> PoseSampler {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(POSE_STREAM);
        PoseSampler {
            rng,
            shapes: shapes.max(1) as u32,
        }
    }

    /// A shape index, uniform over the library.
    pub fn shape(&mut self) -> u32 {
        self.rng.random_range(0..self.shapes)
    }

    /// A uniformly random orientation, [w, x, y, z] (Shoemake 1992; see the module doc).
    pub fn orientation(&mut self) -> [f64; 4] {
        shoemake(
            self.rng.random_range(0.0..1.0),
            self.rng.random_range(0.0..1.0),
            self.rng.random_range(0.0..1.0),
        )
    }
}

/// Shoemake's unit quaternion of three uniform numbers in [0, 1), as [w, x, y, z].
pub fn shoemake(u1: f64, u2: f64, u3: f64) -> [f64; 4] {
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    [
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ]
}

/// The largest distance of a vertex of the body-frame `shape` from its centroid (unit equivalent diameter).
pub fn bounding_radius(shape: &Polyhedron) -> f64 {
    shape
        .vertices
        .iter()
        .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .fold(0.0, f64::max)
}

/// The smallest distance from the centroid of the body-frame `shape` to the plane of a face.
pub fn inradius(shape: &Polyhedron) -> f64 {
    shape
        .faces
        .iter()
        .map(|face| {
            // Newell's normal of the polygon; its plane through the first vertex.
            let mut n = [0.0; 3];
            for (k, &a) in face.iter().enumerate() {
                let p = shape.vertices[a as usize];
                let q = shape.vertices[face[(k + 1) % face.len()] as usize];
                n[0] += (p[1] - q[1]) * (p[2] + q[2]);
                n[1] += (p[2] - q[2]) * (p[0] + q[0]);
                n[2] += (p[0] - q[0]) * (p[1] + q[1]);
            }
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            let p = shape.vertices[face[0] as usize];
            (n[0] * p[0] + n[1] * p[1] + n[2] * p[2]) / len
        })
        .fold(f64::INFINITY, f64::min)
}

/// The body-frame `shape` scaled to equivalent-volume radius `radius` (µm) as parry's convex polyhedron (its
/// vertices 2r·v in single precision); an error when the hull degenerates in single precision.
pub fn hull(shape: &Polyhedron, radius: f64) -> Result<ConvexPolyhedron> {
    let points = scaled_points(shape, radius);
    ConvexPolyhedron::from_convex_hull(&points).ok_or_else(|| Error::Run {
        stage: "pack",
        message: format!(
            "a grain of d = {:.4} µm has a degenerate hull in single precision ({} vertices)",
            2.0 * radius,
            shape.vertices.len()
        ),
    })
}

/// The vertices 2r·v of the body-frame `shape` at equivalent-volume radius `radius`, single precision.
pub fn scaled_points(shape: &Polyhedron, radius: f64) -> Vec<Vector> {
    shape
        .vertices
        .iter()
        .map(|v| Vector::new(v[0] as f32, v[1] as f32, v[2] as f32) * (2.0 * radius) as f32)
        .collect()
}

/// [w, x, y, z] as parry's (and rapier's) rotation, normalised.
pub fn rotation(q: [f64; 4]) -> Rotation {
    Rotation::from_xyzw(q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32).normalize()
}

/// A rapier rotation as the unit quaternion [w, x, y, z], renormalised in f64, with w ≥ 0 (q and −q are the
/// same rotation).
pub fn quaternion(r: Rotation) -> [f64; 4] {
    let q = [r.w, r.x, r.y, r.z].map(|x| x as f64);
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    let s = if q[0] < 0.0 { -1.0 / n } else { 1.0 / n };
    q.map(|x| x * s)
}

/// Whether two shapes (centres in µm, rotations, shapes in their body frames) intersect, tested in the
/// frame of the first with the offset of the centres taken in f64.
pub fn intersect(
    c1: [f64; 3],
    r1: Rotation,
    h1: &dyn Shape,
    c2: [f64; 3],
    r2: Rotation,
    h2: &dyn Shape,
) -> bool {
    let (p1, p2) = relative(c1, r1, c2, r2);
    parry3d::query::intersection_test(&p1, h1, &p2, h2).is_ok_and(|x| x.intersecting)
}

/// The poses of two particles in the frame centred on the first.
fn relative(c1: [f64; 3], r1: Rotation, c2: [f64; 3], r2: Rotation) -> (Pose, Pose) {
    let d = [0, 1, 2].map(|k| (c2[k] - c1[k]) as f32);
    (
        Pose::from_parts(Vector::ZERO, r1),
        Pose::from_parts(Vector::from_array(d), r2),
    )
}

/// The signed surface distance of two particles (negative: the penetration depth), when it is below
/// `within` µm (None beyond).
pub fn signed_distance(
    c1: [f64; 3],
    r1: Rotation,
    h1: &dyn Shape,
    c2: [f64; 3],
    r2: Rotation,
    h2: &dyn Shape,
    within: f64,
) -> Option<f64> {
    let (p1, p2) = relative(c1, r1, c2, r2);
    parry3d::query::contact(&p1, h1, &p2, h2, within as f32)
        .ok()
        .flatten()
        .map(|c| c.dist as f64)
}

/// The gaps between each particle of the shaped `packing` and the six walls (low x, high x, low y, …): the
/// distance from the wall to the nearest vertex, µm, negative when a vertex lies beyond it; in the
/// packing's order.
pub fn wall_gaps(packing: &Packing) -> Vec<[f64; 6]> {
    let g = packing.grains.as_ref().expect("a shaped packing");
    packing
        .spheres
        .iter()
        .zip(&g.poses)
        .map(|(s, pose)| {
            let mut gaps = [f64::INFINITY; 6];
            for v in g.shapes[pose.shape as usize].world_vertices(s.center, s.radius, pose.q) {
                for k in 0..3 {
                    gaps[2 * k] = gaps[2 * k].min(v[k] - packing.box_min[k]);
                    gaps[2 * k + 1] = gaps[2 * k + 1].min(packing.box_max[k] - v[k]);
                }
            }
            gaps
        })
        .collect()
}

/// How far the farthest vertex of each particle of the shaped `packing` lies beyond a wall, relative to its
/// equivalent radius (0 inside), in the packing's order.
pub fn wall_penetrations(packing: &Packing) -> Vec<f64> {
    wall_gaps(packing)
        .iter()
        .zip(&packing.spheres)
        .map(|(g, s)| g.iter().fold(0.0f64, |a, &x| a.max(-x)) / s.radius)
        .collect()
}

/// The diagnostics of the shaped `packing` from the signed distances of its near pairs, given by `pairs` as
/// (i, j, distance) with i < j: contacts within `tolerance_rel` of the smaller equivalent radius, overlaps
/// δ = −distance, walls by [`wall_penetrations`] (see the module doc).
pub fn diagnose_pairs(
    packing: &Packing,
    tolerance_rel: f64,
    pairs: impl FnOnce(&mut dyn FnMut(usize, usize, f64)),
) -> Diagnostics {
    let spheres = &packing.spheres;
    let mut d = Diagnostics {
        volume_fraction: packing.volume_fraction(),
        volume_fraction_corrected: packing.volume_fraction(),
        ..Diagnostics::default()
    };
    if spheres.is_empty() {
        return d;
    }
    let mut overlap_sum = 0.0;
    pairs(&mut |i, j, dist| {
        let small = spheres[i].radius.min(spheres[j].radius);
        if dist <= tolerance_rel * small {
            d.contacts += 1;
        }
        if dist < 0.0 {
            let rel = -dist / small;
            d.overlapping_pairs += 1;
            overlap_sum += rel;
            d.max_overlap_rel = d.max_overlap_rel.max(rel);
        }
    });
    d.max_wall_penetration_rel = wall_penetrations(packing).into_iter().fold(0.0, f64::max);
    if d.overlapping_pairs > 0 {
        d.mean_overlap_rel = overlap_sum / d.overlapping_pairs as f64;
    }
    d.coordination = 2.0 * d.contacts as f64 / spheres.len() as f64;
    d
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::contacts::diagnose;
    use crate::geometry::packing::{Grains, Pose as GrainPose, Sphere};

    /// The convex hull of `n` points of a Fibonacci lattice on the ellipsoid of semi-axes `axes`, in its body
    /// frame.
    pub(crate) fn ellipsoid(axes: [f64; 3], n: usize) -> Polyhedron {
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let points: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
                let s = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                [axes[0] * s * a.cos(), axes[1] * s * a.sin(), axes[2] * z]
            })
            .collect();
        Polyhedron::hull(&points).unwrap().normalised()
    }

    /// The worst pair penetration (relative to the smaller equivalent radius) and the worst vertex beyond a
    /// wall (relative to the equivalent radius) of a shaped packing, over all pairs by brute force with
    /// parry's contact query in world coordinates; panics on a non-finite centre or pose.
    pub(crate) fn worst_overlaps(p: &Packing) -> (f64, f64) {
        let g = p.grains.as_ref().unwrap();
        assert_eq!(g.poses.len(), p.spheres.len());
        let world: Vec<(Pose, ConvexPolyhedron, f64)> = p
            .spheres
            .iter()
            .zip(&g.poses)
            .map(|(s, pose)| {
                assert!(s.center.iter().chain(&pose.q).all(|x| x.is_finite()));
                let norm: f64 = pose.q.iter().map(|x| x * x).sum();
                assert!((norm - 1.0).abs() < 1e-12, "{pose:?}");
                let shape = &g.shapes[pose.shape as usize];
                let points: Vec<Vector> = shape
                    .vertices
                    .iter()
                    .map(|v| {
                        Vector::new(v[0] as f32, v[1] as f32, v[2] as f32) * (2.0 * s.radius) as f32
                    })
                    .collect();
                let at = Pose::from_parts(
                    Vector::new(s.center[0] as f32, s.center[1] as f32, s.center[2] as f32),
                    Rotation::from_xyzw(
                        pose.q[1] as f32,
                        pose.q[2] as f32,
                        pose.q[3] as f32,
                        pose.q[0] as f32,
                    ),
                );
                (
                    at,
                    ConvexPolyhedron::from_convex_hull(&points).unwrap(),
                    2.0 * s.radius * bounding_radius(shape),
                )
            })
            .collect();
        let mut pair = 0.0f64;
        for i in 0..world.len() {
            for j in i + 1..world.len() {
                let d = (world[i].0.translation - world[j].0.translation).length() as f64;
                if d > world[i].2 + world[j].2 {
                    continue;
                }
                if let Some(c) =
                    parry3d::query::contact(&world[i].0, &world[i].1, &world[j].0, &world[j].1, 0.0)
                        .unwrap()
                {
                    let small = p.spheres[i].radius.min(p.spheres[j].radius);
                    pair = pair.max(-c.dist as f64 / small);
                }
            }
        }
        let mut wall = 0.0f64;
        for (s, pose) in p.spheres.iter().zip(&g.poses) {
            for v in g.shapes[pose.shape as usize].world_vertices(s.center, s.radius, pose.q) {
                for ((lo, hi), x) in p.box_min.iter().zip(&p.box_max).zip(v) {
                    wall = wall.max((lo - x) / s.radius).max((x - hi) / s.radius);
                }
            }
        }
        (pair, wall)
    }

    #[test]
    fn shoemake_gives_unit_quaternions_spread_uniformly_over_rotations() {
        // Uniform rotations send the x axis to a uniform direction: each component of R·x has mean 0 and
        // mean square 1/3; the quaternions are unit.
        let mut s = PoseSampler::new(3, 4);
        let n = 20_000;
        let (mut mean, mut square) = ([0.0; 3], [0.0; 3]);
        let mut counts = [0usize; 4];
        for _ in 0..n {
            let q = s.orientation();
            assert!((q.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12);
            let x = crate::geometry::polyhedron::quat(q) * glamx::DVec3::X;
            for k in 0..3 {
                mean[k] += x[k] / n as f64;
                square[k] += x[k] * x[k] / n as f64;
            }
            counts[s.shape() as usize] += 1;
        }
        for k in 0..3 {
            assert!(mean[k].abs() < 0.02, "{mean:?}");
            assert!((square[k] - 1.0 / 3.0).abs() < 0.02, "{square:?}");
        }
        // Shapes uniform over the library: 5,000 ± 3σ (σ ≈ 61) each.
        assert!(counts.iter().all(|&c| c.abs_diff(5000) < 200), "{counts:?}");
        // u1 = 0: a half-turn (w = 0) about the axis (sin 2πu2, cos 2πu2, 0) of the xy plane.
        let q = shoemake(0.0, 0.25, 0.5);
        assert!((q[1] - 1.0).abs() < 1e-15 && q[0].abs() < 1e-15 && q[2].abs() < 1e-15);
    }

    #[test]
    fn the_bounding_and_inscribed_radii_of_a_cube() {
        // A cube of unit volume scaled to volume π/6: edge (π/6)^(1/3); half-diagonal √3/2 edges, inradius 1/2.
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|c| [c & 1, c >> 1 & 1, c >> 2 & 1].map(|x| x as f64))
            .collect();
        let cube = Polyhedron::hull(&corners).unwrap().normalised();
        let a = (std::f64::consts::PI / 6.0).cbrt();
        assert!((bounding_radius(&cube) - 0.5 * 3f64.sqrt() * a).abs() < 1e-12);
        assert!((inradius(&cube) - 0.5 * a).abs() < 1e-12);
    }

    #[test]
    fn the_exact_check_measures_the_penetration_of_two_cubes() {
        // Two unit-volume-class cubes of edge e = 2r·(π/6)^(1/3), axis-aligned, centres 0.9 e apart on x:
        // they penetrate by 0.1 e; turned 45° about z the second reaches e/2 + e/√2 towards the first.
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|c| [c & 1, c >> 1 & 1, c >> 2 & 1].map(|x| x as f64))
            .collect();
        let cube = Polyhedron::hull(&corners).unwrap().normalised();
        let r = 2.0;
        let e = 2.0 * r * (std::f64::consts::PI / 6.0).cbrt();
        let packing = |x: f64, q: [f64; 4]| Packing {
            box_min: [-20.0; 3],
            box_max: [20.0; 3],
            spheres: vec![
                Sphere {
                    id: 0,
                    center: [0.0; 3],
                    radius: r,
                },
                Sphere {
                    id: 1,
                    center: [x, 0.0, 0.0],
                    radius: r,
                },
            ],
            grains: Some(Grains {
                shapes: vec![cube.clone()],
                poses: vec![
                    GrainPose {
                        shape: 0,
                        q: [1.0, 0.0, 0.0, 0.0],
                    },
                    GrainPose { shape: 0, q },
                ],
            }),
        };
        let d = diagnose(&packing(0.9 * e, [1.0, 0.0, 0.0, 0.0]), 0.01);
        assert!((d.max_overlap_rel - 0.1 * e / r).abs() < 1e-4, "{d:?}");
        assert_eq!((d.overlapping_pairs, d.contacts), (1, 1));
        let h = std::f64::consts::FRAC_PI_8;
        let turned = [h.cos(), 0.0, 0.0, h.sin()];
        let x = 0.5 * e + e / 2f64.sqrt() - 0.05 * e;
        let d = diagnose(&packing(x, turned), 0.01);
        assert!((d.max_overlap_rel - 0.05 * e / r).abs() < 1e-4, "{d:?}");
        // Apart by more than the tolerance: no contact.
        let d = diagnose(&packing(1.1 * e, [1.0, 0.0, 0.0, 0.0]), 0.01);
        assert_eq!((d.contacts, d.max_overlap_rel), (0, 0.0));
        // A cube at the wall: its corner 0.1 e beyond x = 20.
        let mut p = packing(1.1 * e, [1.0, 0.0, 0.0, 0.0]);
        p.spheres[1].center[0] = 20.0 - 0.4 * e;
        let d = diagnose(&p, 0.01);
        assert!(
            (d.max_wall_penetration_rel - 0.1 * e / r).abs() < 1e-12,
            "{d:?}"
        );
    }
}
