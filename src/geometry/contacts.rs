//! Overlap and contact diagnostics of a packing, computed from positions (never from a solver's contacts).
//!
//! For a pair i, j with centre distance D the overlap is δ = r_i + r_j − D (δ > 0 when the spheres
//! interpenetrate); it is reported relative to the smaller radius, δ / min(r_i, r_j). A pair is a contact
//! when its surface gap −δ is at most `tolerance_rel · min(r_i, r_j)`. The coordination number is
//! 2·contacts/N. Wall penetration is the depth a sphere reaches past a box face, relative to its radius.
//!
//! The overlap-corrected volume fraction subtracts the exact lens volume of every overlapping pair,
//! V = π (r_i + r_j − D)² (D² + 2D(r_i + r_j) − 3(r_i − r_j)²) / (12 D), and the cap of every sphere beyond
//! a wall, V = π h² (3r − h)/3 for penetration depth h (triple overlaps, second order in δ, are neglected).
//! Pairs are found with the cell grid of [`crate::geometry::grid`], so the cost is linear in N, or, in the
//! step checks of a dynamic run, taken from rapier's broad phase ([`diagnose_pairs`]); the distances are
//! computed from the positions in both cases.
//!
//! **Grains** (a packing with [`crate::geometry::packing::Grains`]): the overlap of a pair is the
//! penetration depth of the two convex polyhedra (the length of the shortest translation that separates
//! them), from parry's convex–convex contact (GJK and EPA, `contact_support_map_support_map`, on the
//! support maps of the grains' vertices; single precision, but the grains are placed about their own
//! centroids and the pair's offset is formed in f64, so the error is ~10⁻⁷ of the grain size whatever the
//! box), relative to the smaller equivalent-volume radius; a pair is a contact when parry's distance is
//! within `tolerance_rel` of the smaller equivalent radius. Candidate pairs come from the grains'
//! bounding spheres, radius 2r·max|v| about the centroid, in the same cell grid. Wall penetration is the
//! farthest any world vertex lies outside the box, relative to the grain's equivalent radius (a convex
//! polyhedron's farthest point past a plane is a vertex). The corrected volume fraction of grains
//! subtracts the exact volume common to every penetrating pair and the exact volume of every grain
//! outside the box, V(A ∩ B) = ⅓ ∮ x·n dA over the boundary of A ∩ B (the divergence theorem), which is
//! made of A's faces clipped by B's face planes and B's clipped by A's (Sutherland–Hodgman; a face of B
//! in the plane of a face of A, same side out, is counted once); the
//! volume outside is V(A) − V(A ∩ box). Triple overlaps are neglected, as for spheres. [`GrainBodies`]
//! lends these pair distances, bounding spheres and each grain's centroid depth (the distance from its
//! centroid to its nearest face plane) to the configuration stage.
//!
//! **The volume fraction in a box** ([`volume_fraction_in_box`]), the bulk φ of a packing measured in a
//! central box away from its walls: Σ V(Pᵢ ∩ B) / V(B) over the particles Pᵢ, B the box. A grain whose
//! bounding sphere lies inside B counts whole, one whose bounding sphere misses it not at all, any other
//! its exact V(A ∩ B) above (B is a convex polyhedron). A sphere crossing the planes of one axis of B
//! counts its spherical segment between them (exact); one crossing the planes of two or three axes (near
//! an edge or a corner of B) counts ∫ A(z) dz, A(z) the exact area of its section disc inside B's
//! rectangle, ∫ (min(y₁, s) − max(y₀, −s))⁺ dx with s = √(ρ² − x²), split where s meets y₀ or y₁, and
//! ∫ s dx = ½ (x s + ρ² asin(x/ρ)). The z integral is Gauss–Legendre (24 nodes) on each piece between the
//! heights where the disc's radius ρ(z) meets a side or a corner of the rectangle, after the substitution
//! z = p + (q − p)(3τ² − 2τ³), which smooths the (z − p)^(3/2) behaviour of A at those heights; the tests
//! check it against the octant, quadrant and half of a ball, and against eight boxes that tile one, to
//! 10⁻¹⁰ of the ball's volume.

use glamx::DVec3;
use parry3d::math::Pose;
use parry3d::query::contact::contact_support_map_support_map;
use parry3d::shape::SupportMap;
use serde::{Deserialize, Serialize};

use crate::geometry::grid::CellGrid;
use crate::geometry::packing::{Grains, Packing, Sphere};

/// Gap (relative to the smaller radius) under which two spheres count as touching in the reports.
pub const CONTACT_TOLERANCE_REL: f64 = 0.01;

/// Overlap and contact statistics.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct Diagnostics {
    /// Largest δ / min(r_i, r_j) over all pairs (0 when nothing overlaps).
    pub max_overlap_rel: f64,
    /// Mean δ / min(r_i, r_j) over the overlapping pairs (0 when none).
    pub mean_overlap_rel: f64,
    /// Number of pairs with δ > 0.
    pub overlapping_pairs: usize,
    /// Number of pairs within the contact tolerance.
    pub contacts: usize,
    /// Mean number of contacts per sphere, 2·contacts/N.
    pub coordination: f64,
    /// Largest wall penetration relative to the sphere's radius.
    pub max_wall_penetration_rel: f64,
    /// Nominal volume fraction Σ V_i / V_box.
    pub volume_fraction: f64,
    /// Volume fraction with pair lenses and wall caps removed.
    pub volume_fraction_corrected: f64,
}

/// Computes the diagnostics of a packing; `tolerance_rel` is the contact gap relative to the smaller radius.
pub fn diagnose(packing: &Packing, tolerance_rel: f64) -> Diagnostics {
    match &packing.grains {
        None => diagnose_pairs(packing, tolerance_rel, |visit| {
            near_pairs(packing, tolerance_rel, visit)
        }),
        Some(g) => {
            let bounds = bounding_spheres(packing, g);
            diagnose_pairs(packing, tolerance_rel, |visit| {
                let r_min = packing
                    .spheres
                    .iter()
                    .map(|s| s.radius)
                    .fold(f64::INFINITY, f64::min);
                let r_max = packing.spheres.iter().map(|s| s.radius).fold(0.0, f64::max);
                let gap = tolerance_rel.max(0.0) * r_max;
                // The grid's candidates share a cell; only those whose bounding spheres come within
                // the gap can touch.
                pairs_within_gap(
                    &bounds,
                    packing.box_min,
                    packing.box_max,
                    gap,
                    2.0 * r_min,
                    |i, j, dist| {
                        if dist <= bounds[i].radius + bounds[j].radius + gap {
                            visit(i, j, dist)
                        }
                    },
                )
            })
        }
    }
}

/// The bounding sphere of every grain: its centroid, and radius 2r·max|v| over the body-frame vertices v.
fn bounding_spheres(packing: &Packing, grains: &Grains) -> Vec<Sphere> {
    let reach: Vec<f64> = grains
        .shapes
        .iter()
        .map(|p| {
            p.vertices
                .iter()
                .map(|&v| DVec3::from_array(v).length())
                .fold(0.0, f64::max)
        })
        .collect();
    packing
        .spheres
        .iter()
        .zip(&grains.poses)
        .map(|(s, p)| Sphere {
            radius: 2.0 * s.radius * reach[p.shape as usize],
            ..*s
        })
        .collect()
}

/// A grain in the world, about its centroid: its vertices 2r·R(q)·v (µm; f64, and f32 for parry), its
/// faces (the shape's) and their planes n·x = d (n the unit outward normal).
struct Body<'a> {
    offsets: Vec<DVec3>,
    support: Vec<parry3d::math::Vector>,
    faces: &'a [Vec<u32>],
    planes: Vec<(DVec3, f64)>,
}

/// parry's support map of a grain: the vertex farthest along a direction (a convex polyhedron is the
/// hull of its vertices, so GJK and EPA need nothing else).
struct Support<'a>(&'a [parry3d::math::Vector]);

impl SupportMap for Support<'_> {
    fn local_support_point(&self, dir: parry3d::math::Vector) -> parry3d::math::Vector {
        *self
            .0
            .iter()
            .max_by(|a, b| a.dot(dir).total_cmp(&b.dot(dir)))
            .expect("a grain has vertices")
    }
}

/// A convex polyhedron about some origin (µm): its vertices, faces (indices, counter-clockwise seen from
/// outside) and face planes.
struct Solid<'a> {
    points: Vec<DVec3>,
    faces: &'a [Vec<u32>],
    planes: Vec<(DVec3, f64)>,
}

impl<'a> Solid<'a> {
    /// Grain `b` about the point `origin` (µm).
    fn of(b: &'a Body, center: [f64; 3], origin: DVec3) -> Solid<'a> {
        let c = DVec3::from_array(center) - origin;
        Solid {
            points: b.offsets.iter().map(|&o| c + o).collect(),
            faces: b.faces,
            planes: b.planes.iter().map(|&(n, d)| (n, d + n.dot(c))).collect(),
        }
    }

    /// The box `lo`–`hi` (µm) about `origin`.
    fn cuboid(lo: [f64; 3], hi: [f64; 3], origin: DVec3) -> Solid<'static> {
        let points: Vec<DVec3> = (0..8)
            .map(|k| {
                let pick = |axis: usize, bit: usize| {
                    if k >> bit & 1 == 1 {
                        hi[axis]
                    } else {
                        lo[axis]
                    }
                };
                DVec3::new(pick(0, 2), pick(1, 1), pick(2, 0)) - origin
            })
            .collect();
        let planes = faces_planes(&points, &BOX_FACES[..]);
        Solid {
            points,
            faces: &BOX_FACES[..],
            planes,
        }
    }
}

/// The faces of a box whose vertex k has x from bit 2, y from bit 1, z from bit 0 of k, counter-clockwise
/// seen from outside.
static BOX_FACES: std::sync::LazyLock<[Vec<u32>; 6]> = std::sync::LazyLock::new(|| {
    [
        vec![0, 1, 3, 2],
        vec![4, 6, 7, 5],
        vec![0, 4, 5, 1],
        vec![2, 3, 7, 6],
        vec![0, 2, 6, 4],
        vec![1, 5, 7, 3],
    ]
});

/// The plane n·x = d of each face (n the unit outward normal).
fn faces_planes(points: &[DVec3], faces: &[Vec<u32>]) -> Vec<(DVec3, f64)> {
    faces
        .iter()
        .map(|f| {
            let polygon: Vec<DVec3> = f.iter().map(|&k| points[k as usize]).collect();
            let n = area_vector(&polygon).normalize();
            (n, n.dot(polygon[0]))
        })
        .collect()
}

/// ½ Σ pᵢ × pᵢ₊₁: the polygon's area times its normal (right-hand rule).
fn area_vector(polygon: &[DVec3]) -> DVec3 {
    let m = polygon.len();
    0.5 * (0..m).fold(DVec3::ZERO, |a, i| {
        a + polygon[i].cross(polygon[(i + 1) % m])
    })
}

/// Points within this distance (µm, times 1 + |d|) of a plane count as on it in the clipping: a face in the
/// plane of another solid's face is kept whole, whatever the rounding.
const ON_PLANE: f64 = 1e-12;

/// The part of the convex `polygon` on the inner side (n·x ≤ d) of every plane (Sutherland–Hodgman).
fn clip(polygon: Vec<DVec3>, planes: &[(DVec3, f64)]) -> Vec<DVec3> {
    let mut poly = polygon;
    for &(n, d) in planes {
        if poly.is_empty() {
            break;
        }
        let mut kept = Vec::with_capacity(poly.len() + 1);
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let eps = ON_PLANE * (1.0 + d.abs());
            let (da, db) = (n.dot(a) - d, n.dot(b) - d);
            if da <= eps {
                kept.push(a);
            }
            if (da < -eps && db > eps) || (da > eps && db < -eps) {
                kept.push(a + (b - a) * (da / (da - db)));
            }
        }
        poly = kept;
    }
    poly
}

/// ⅓ ∮ x·n dA over the faces of `a` clipped by the planes of `b`: A's share of the boundary integral of
/// A ∩ B. Only the planes of `b` that some vertex of `a` lies beyond can cut it; a face beyond one of them
/// with all its vertices is skipped; a face in the plane of one of `skip`'s faces, same side out, is
/// left to that face.
fn clipped_cones(a: &Solid, b: &Solid, skip: Option<&Solid>) -> f64 {
    let cutting: Vec<(DVec3, f64)> = b
        .planes
        .iter()
        .copied()
        .filter(|&(n, d)| {
            a.points
                .iter()
                .any(|&p| n.dot(p) > d + ON_PLANE * (1.0 + d.abs()))
        })
        .collect();
    let same = |p: &(DVec3, f64), q: &(DVec3, f64)| {
        (p.0 - q.0).length() < 1e-9 && (p.1 - q.1).abs() < 1e-9 * (1.0 + p.1.abs())
    };
    let mut v = 0.0;
    for (face, plane) in a.faces.iter().zip(&a.planes) {
        let beyond = cutting.iter().any(|&(n, d)| {
            face.iter()
                .all(|&k| n.dot(a.points[k as usize]) > d + ON_PLANE * (1.0 + d.abs()))
        });
        if beyond {
            continue;
        }
        let polygon = clip(
            face.iter().map(|&k| a.points[k as usize]).collect(),
            &cutting,
        );
        if polygon.len() < 3 || skip.is_some_and(|s| s.planes.iter().any(|q| same(q, plane))) {
            continue;
        }
        v += polygon[0].dot(area_vector(&polygon)) / 3.0;
    }
    v
}

/// The volume of A ∩ B (µm³) by the divergence theorem (see the module doc).
fn intersection_volume(a: &Solid, b: &Solid) -> f64 {
    clipped_cones(a, b, None) + clipped_cones(b, a, Some(a))
}

fn bodies<'a>(packing: &Packing, grains: &'a Grains) -> Vec<Body<'a>> {
    packing
        .spheres
        .iter()
        .zip(&grains.poses)
        .map(|(s, p)| {
            let shape = &grains.shapes[p.shape as usize];
            let offsets: Vec<DVec3> = shape
                .world_vertices([0.0; 3], s.radius, p.q)
                .into_iter()
                .map(DVec3::from_array)
                .collect();
            Body {
                support: offsets.iter().map(|o| o.as_vec3()).collect(),
                planes: faces_planes(&offsets, &shape.faces),
                offsets,
                faces: &shape.faces,
            }
        })
        .collect()
}

/// The signed distance of grains `a` and `b` (µm; negative: minus the penetration depth) when it is at
/// most `prediction` µm, from parry's GJK/EPA on the grains about `a`'s centre.
fn grain_distance(a: (&Sphere, &Body), b: (&Sphere, &Body), prediction: f64) -> Option<f64> {
    let offset = DVec3::from_array(b.0.center) - DVec3::from_array(a.0.center);
    contact_support_map_support_map(
        &Pose::from_translation(offset.as_vec3()),
        &Support(&a.1.support),
        &Support(&b.1.support),
        prediction as f32,
    )
    .map(|c| c.dist as f64)
}

/// The grains of a packing set up for exact pair distances (the configuration stage's gaps): each grain
/// about its centroid, its bounding sphere, and parry's distance of any two.
pub struct GrainBodies<'a> {
    spheres: &'a [Sphere],
    bodies: Vec<Body<'a>>,
    /// The bounding sphere of every grain: its centroid, radius 2r·max|v| (µm).
    pub bounds: Vec<Sphere>,
}

impl<'a> GrainBodies<'a> {
    /// The grains of `packing`; None for spheres.
    pub fn of(packing: &'a Packing) -> Option<GrainBodies<'a>> {
        let grains = packing.grains.as_ref()?;
        Some(GrainBodies {
            spheres: &packing.spheres,
            bodies: bodies(packing, grains),
            bounds: bounding_spheres(packing, grains),
        })
    }

    /// The signed surface distance of grains `i` and `j` (µm; negative: minus the penetration depth) when
    /// it is at most `prediction` µm, None when they are farther apart.
    pub fn distance(&self, i: usize, j: usize, prediction: f64) -> Option<f64> {
        grain_distance(
            (&self.spheres[i], &self.bodies[i]),
            (&self.spheres[j], &self.bodies[j]),
            prediction,
        )
    }

    /// The distance from grain `i`'s centroid to its nearest face plane (µm): the support function's
    /// minimum over directions, so the least distance from a plane at which its centroid can lie, whatever
    /// the orientation (for a sphere its radius).
    pub fn centroid_depth(&self, i: usize) -> f64 {
        self.bodies[i]
            .planes
            .iter()
            .map(|&(_, d)| d)
            .fold(f64::INFINITY, f64::min)
    }
}

/// [`diagnose`] over the candidate pairs that `pairs` passes to its visitor (i, j, centre distance),
/// each unordered pair at most once: they must include every overlapping pair and every pair within the
/// contact tolerance that is to be counted. For grains the centre distance is not used: each candidate
/// pair's distance is parry's (see the module doc). A dynamic run's step checks take them from rapier's broad
/// phase ([`crate::methods`]); the distances are the positions' either way.
pub fn diagnose_pairs(
    packing: &Packing,
    tolerance_rel: f64,
    pairs: impl FnOnce(&mut dyn FnMut(usize, usize, f64)),
) -> Diagnostics {
    let spheres = &packing.spheres;
    let n = spheres.len();
    let mut d = Diagnostics {
        volume_fraction: packing.volume_fraction(),
        ..Diagnostics::default()
    };
    if n == 0 {
        return d;
    }
    if let Some(g) = &packing.grains {
        return diagnose_grains(packing, g, tolerance_rel, d, pairs);
    }
    let mut lens_volume = 0.0;
    let mut overlap_sum = 0.0;
    pairs(&mut |i, j, dist| {
        let (a, b) = (&spheres[i], &spheres[j]);
        let small = a.radius.min(b.radius);
        let delta = a.radius + b.radius - dist;
        if -delta <= tolerance_rel * small {
            d.contacts += 1;
        }
        if delta > 0.0 {
            let rel = delta / small;
            d.overlapping_pairs += 1;
            overlap_sum += rel;
            d.max_overlap_rel = d.max_overlap_rel.max(rel);
            lens_volume += lens(a.radius, b.radius, dist);
        }
    });
    let mut cap_volume = 0.0;
    for s in spheres {
        for k in 0..3 {
            for depth in [
                packing.box_min[k] - (s.center[k] - s.radius),
                (s.center[k] + s.radius) - packing.box_max[k],
            ] {
                if depth > 0.0 {
                    let h = depth.min(2.0 * s.radius);
                    cap_volume += std::f64::consts::PI * h * h * (3.0 * s.radius - h) / 3.0;
                    d.max_wall_penetration_rel = d.max_wall_penetration_rel.max(depth / s.radius);
                }
            }
        }
    }
    if d.overlapping_pairs > 0 {
        d.mean_overlap_rel = overlap_sum / d.overlapping_pairs as f64;
    }
    d.coordination = 2.0 * d.contacts as f64 / n as f64;
    d.volume_fraction_corrected =
        (packing.solid_volume() - lens_volume - cap_volume) / packing.box_volume();
    d
}

/// [`diagnose_pairs`] of a packing of grains (see the module doc): `d` holds the nominal volume fraction.
fn diagnose_grains(
    packing: &Packing,
    grains: &Grains,
    tolerance_rel: f64,
    mut d: Diagnostics,
    pairs: impl FnOnce(&mut dyn FnMut(usize, usize, f64)),
) -> Diagnostics {
    let spheres = &packing.spheres;
    let bodies = bodies(packing, grains);
    // A grain's solid about the point `origin` (µm).
    let solid = |i: usize, origin: DVec3| Solid::of(&bodies[i], spheres[i].center, origin);
    let mut overlap_sum = 0.0;
    let mut common_volume = 0.0;
    pairs(&mut |i, j, _| {
        let small = spheres[i].radius.min(spheres[j].radius);
        let tolerance = tolerance_rel.max(0.0) * small;
        let Some(dist) = grain_distance(
            (&spheres[i], &bodies[i]),
            (&spheres[j], &bodies[j]),
            tolerance,
        ) else {
            return;
        };
        if dist <= tolerance {
            d.contacts += 1;
        }
        if dist < 0.0 {
            let rel = -dist / small;
            d.overlapping_pairs += 1;
            overlap_sum += rel;
            d.max_overlap_rel = d.max_overlap_rel.max(rel);
            let origin = DVec3::from_array(spheres[i].center);
            common_volume += intersection_volume(&solid(i, origin), &solid(j, origin));
        }
    });
    let mut outside_volume = 0.0;
    for (i, (s, b)) in spheres.iter().zip(&bodies).enumerate() {
        let mut out = false;
        for o in &b.offsets {
            for (k, (c, o)) in s.center.iter().zip(o.to_array()).enumerate() {
                let p = c + o;
                let depth = (packing.box_min[k] - p).max(p - packing.box_max[k]);
                if depth > 0.0 {
                    out = true;
                    d.max_wall_penetration_rel = d.max_wall_penetration_rel.max(depth / s.radius);
                }
            }
        }
        if out {
            let origin = DVec3::from_array(s.center);
            let inside = intersection_volume(
                &solid(i, origin),
                &Solid::cuboid(packing.box_min, packing.box_max, origin),
            );
            outside_volume += s.volume() - inside;
        }
    }
    if d.overlapping_pairs > 0 {
        d.mean_overlap_rel = overlap_sum / d.overlapping_pairs as f64;
    }
    d.coordination = 2.0 * d.contacts as f64 / spheres.len() as f64;
    d.volume_fraction_corrected =
        (packing.solid_volume() - common_volume - outside_volume) / packing.box_volume();
    d
}

/// Calls `visit(i, j, distance)` once for every pair i < j whose gap may be within `tolerance_rel` of the
/// smaller radius (the cell grid of [`crate::geometry::grid`] finds the candidates), in a fixed order.
/// The search gap is `tolerance_rel` of the largest radius, the largest tolerance any pair has (a pair of
/// two large spheres is a contact up to `tolerance_rel · r_large`); the cells stay sized on r_min.
fn near_pairs(packing: &Packing, tolerance_rel: f64, visit: impl FnMut(usize, usize, f64)) {
    let spheres = &packing.spheres;
    if spheres.is_empty() {
        return;
    }
    let (r_min, r_max) = spheres.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), s| {
        (lo.min(s.radius), hi.max(s.radius))
    });
    pairs_within_gap(
        spheres,
        packing.box_min,
        packing.box_max,
        tolerance_rel.max(0.0) * r_max,
        2.0 * r_min,
        visit,
    );
}

/// Calls `visit(i, j, distance)` once for every pair i < j of `spheres` whose surface gap may be within
/// `gap` µm (every pair within it, and some beyond), in a fixed order (by i, then by the grid's cells).
/// Each sphere is registered with its radius + gap/2 in a [`CellGrid`] of cells of at least `cell` µm over
/// [lo, hi] (centres outside fall into the border cells), so the cost is linear in the number of spheres.
pub fn pairs_within_gap(
    spheres: &[Sphere],
    lo: [f64; 3],
    hi: [f64; 3],
    gap: f64,
    cell: f64,
    mut visit: impl FnMut(usize, usize, f64),
) {
    let n = spheres.len();
    let margin = 0.5 * gap;
    let mut grid = CellGrid::new(lo, hi, cell);
    for (i, s) in spheres.iter().enumerate() {
        grid.insert(i as u32, s.center, s.radius + margin);
    }
    let mut stamp = vec![u32::MAX; n];
    for (i, a) in spheres.iter().enumerate() {
        grid.neighbours(a.center, a.radius + margin, i as u32, &mut stamp, |j| {
            let j = j as usize;
            if j > i {
                visit(i, j, distance(a.center, spheres[j].center));
            }
        });
    }
}

/// Contacts a sphere needs to be held in place (d + 1 in d = 3 dimensions); fewer makes it a rattler.
pub const RATTLER_BELOW: usize = 4;

/// A frictional sphere with fewer contacts than this carries no force (two forces balance only when equal
/// and opposite): it is a rattler of a frictional packing.
pub const FRICTIONAL_RATTLER_BELOW: usize = 2;

/// The mechanically rigid part of a packing: spheres and box walls in contact (gap within `tolerance_rel`
/// of the smaller radius, or of the sphere's radius for a wall) form the contact network; spheres with
/// fewer than `min_contacts` contacts are removed with their contacts, repeatedly, until every sphere
/// left has at least that many (the rattler removal of O'Hern, Silbert, Liu & Nagel, Phys. Rev. E 68,
/// 011306, 2003, with [`RATTLER_BELOW`] for frictionless spheres; [`FRICTIONAL_RATTLER_BELOW`] with
/// friction).
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Backbone {
    /// Spheres removed as rattlers.
    pub rattlers: usize,
    /// Mean contacts (spheres and walls) per sphere of the backbone; 0 when every sphere rattles.
    pub coordination: f64,
}

/// The [`Backbone`] of `packing`. For grains the contacts are parry's distances within the tolerance of
/// the smaller equivalent radius, and a wall is a contact when the grain's nearest vertex is within the
/// tolerance of its equivalent radius from it.
pub fn backbone(packing: &Packing, tolerance_rel: f64, min_contacts: usize) -> Backbone {
    let spheres = &packing.spheres;
    let n = spheres.len();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut link = |i: usize, j: usize| {
        neighbours[i].push(j as u32);
        neighbours[j].push(i as u32);
    };
    // Each grain's smallest gap to each of the six walls (µm; the sphere's for spheres).
    let wall_gaps: Vec<[f64; 6]> = match &packing.grains {
        None => {
            near_pairs(packing, tolerance_rel, |i, j, dist| {
                let (a, b) = (&spheres[i], &spheres[j]);
                if dist - a.radius - b.radius <= tolerance_rel * a.radius.min(b.radius) {
                    link(i, j);
                }
            });
            spheres
                .iter()
                .map(|s| {
                    let k = |k: usize| {
                        [
                            s.center[k] - s.radius - packing.box_min[k],
                            packing.box_max[k] - s.center[k] - s.radius,
                        ]
                    };
                    let ([a, b], [c, d], [e, f]) = (k(0), k(1), k(2));
                    [a, b, c, d, e, f]
                })
                .collect()
        }
        Some(g) => {
            let bodies = bodies(packing, g);
            let bounds = bounding_spheres(packing, g);
            let (r_min, r_max) = spheres.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), s| {
                (lo.min(s.radius), hi.max(s.radius))
            });
            let gap = tolerance_rel.max(0.0) * r_max;
            pairs_within_gap(
                &bounds,
                packing.box_min,
                packing.box_max,
                gap,
                2.0 * r_min,
                |i, j, dist| {
                    if dist > bounds[i].radius + bounds[j].radius + gap {
                        return;
                    }
                    let tolerance = tolerance_rel * spheres[i].radius.min(spheres[j].radius);
                    let dist = grain_distance(
                        (&spheres[i], &bodies[i]),
                        (&spheres[j], &bodies[j]),
                        tolerance,
                    );
                    if dist.is_some_and(|d| d <= tolerance) {
                        link(i, j);
                    }
                },
            );
            spheres
                .iter()
                .zip(&bodies)
                .map(|(s, b)| {
                    let mut gaps = [f64::INFINITY; 6];
                    for o in &b.offsets {
                        for k in 0..3 {
                            let p = s.center[k] + o[k];
                            gaps[2 * k] = gaps[2 * k].min(p - packing.box_min[k]);
                            gaps[2 * k + 1] = gaps[2 * k + 1].min(packing.box_max[k] - p);
                        }
                    }
                    gaps
                })
                .collect()
        }
    };
    let walls: Vec<usize> = spheres
        .iter()
        .zip(&wall_gaps)
        .map(|(s, gaps)| {
            gaps.iter()
                .filter(|&&gap| gap <= tolerance_rel * s.radius)
                .count()
        })
        .collect();
    backbone_of(&neighbours, &walls, min_contacts)
}

/// The [`Backbone`] of a contact network: each particle's neighbours and its number of wall contacts.
fn backbone_of(neighbours: &[Vec<u32>], walls: &[usize], min_contacts: usize) -> Backbone {
    let n = neighbours.len();
    let mut degree: Vec<usize> = (0..n).map(|i| neighbours[i].len() + walls[i]).collect();
    let mut alive = vec![true; n];
    let mut queue: Vec<usize> = (0..n).filter(|&i| degree[i] < min_contacts).collect();
    while let Some(i) = queue.pop() {
        if !alive[i] {
            continue;
        }
        alive[i] = false;
        for &j in &neighbours[i] {
            let j = j as usize;
            if alive[j] {
                degree[j] -= 1;
                if degree[j] < min_contacts {
                    queue.push(j);
                }
            }
        }
    }
    let kept: Vec<usize> = (0..n).filter(|&i| alive[i]).collect();
    Backbone {
        rattlers: n - kept.len(),
        coordination: if kept.is_empty() {
            0.0
        } else {
            kept.iter().map(|&i| degree[i]).sum::<usize>() as f64 / kept.len() as f64
        },
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Volume of the lens common to two spheres of radii r1, r2 at centre distance d (0 if apart; the smaller
/// sphere's volume if one contains the other).
pub fn lens(r1: f64, r2: f64, d: f64) -> f64 {
    if d >= r1 + r2 {
        return 0.0;
    }
    if d <= (r1 - r2).abs() {
        return 4.0 / 3.0 * std::f64::consts::PI * r1.min(r2).powi(3);
    }
    std::f64::consts::PI
        * (r1 + r2 - d).powi(2)
        * (d * d + 2.0 * d * (r1 + r2) - 3.0 * (r1 - r2).powi(2))
        / (12.0 * d)
}

/// The volume fraction of the particles in the box `lo`–`hi` (µm), a bulk region away from the walls: the
/// volume of every particle inside the box over the box's volume (see the module doc, "The volume fraction
/// in a box"). Pair overlaps are not removed: they are within `max_overlap` in a valid packing.
pub fn volume_fraction_in_box(packing: &Packing, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    let volume: f64 = (0..3).map(|k| hi[k] - lo[k]).product();
    if volume <= 0.0 {
        return 0.0;
    }
    // How a ball of centre c and radius r lies against the box: None if it misses it, else whether it
    // crosses one of the box's planes.
    let against = |c: [f64; 3], r: f64| {
        if (0..3).any(|k| c[k] + r <= lo[k] || c[k] - r >= hi[k]) {
            return None;
        }
        Some((0..3).any(|k| c[k] - r < lo[k] || c[k] + r > hi[k]))
    };
    let inside: f64 = match &packing.grains {
        None => packing
            .spheres
            .iter()
            .filter(|s| against(s.center, s.radius).is_some())
            .map(|s| sphere_volume_in_box(s.center, s.radius, lo, hi))
            .sum(),
        Some(g) => {
            let bodies = bodies(packing, g);
            let bounds = bounding_spheres(packing, g);
            packing
                .spheres
                .iter()
                .zip(&bodies)
                .zip(&bounds)
                .map(
                    |((s, b), bound)| match against(bound.center, bound.radius) {
                        None => 0.0,
                        Some(false) => s.volume(),
                        Some(true) => {
                            let origin = DVec3::from_array(s.center);
                            intersection_volume(
                                &Solid::of(b, s.center, origin),
                                &Solid::cuboid(lo, hi, origin),
                            )
                        }
                    },
                )
                .sum()
        }
    };
    inside / volume
}

/// Gauss–Legendre nodes per piece of the section-area integral of [`sphere_volume_in_box`].
const BALL_NODES: usize = 24;

/// The volume (µm³) of the ball of centre `c` and radius `r` inside the box `lo`–`hi`: the spherical
/// segment of [`crate::geometry::interface::slab_volume`] when it crosses the planes of one axis at most,
/// else ∫ A(u) du over the heights u along z, A the area of its section disc inside the box's rectangle
/// ([`disc_area_in_rectangle`], exact), by Gauss–Legendre between the heights where the disc's radius
/// meets the rectangle's sides or corners, on each piece after the substitution u = p + (q − p)(3τ² − 2τ³)
/// that smooths the square-root behaviour at its ends (see the module doc).
fn sphere_volume_in_box(c: [f64; 3], r: f64, lo: [f64; 3], hi: [f64; 3]) -> f64 {
    let crossed: Vec<usize> = (0..3)
        .filter(|&k| c[k] - r < lo[k] || c[k] + r > hi[k])
        .collect();
    match crossed[..] {
        [] => return 4.0 / 3.0 * std::f64::consts::PI * r.powi(3),
        [k] => return crate::geometry::interface::slab_volume(c[k], r, lo[k], hi[k]),
        _ => {}
    }
    let (a, b) = ((lo[2] - c[2]).max(-r), (hi[2] - c[2]).min(r));
    if b <= a {
        return 0.0;
    }
    let dx = [lo[0] - c[0], hi[0] - c[0]];
    let dy = [lo[1] - c[1], hi[1] - c[1]];
    // The section radii at which the disc's topology against the rectangle changes.
    let mut radii: Vec<f64> = dx.iter().chain(&dy).map(|d| d.abs()).collect();
    for x in dx {
        for y in dy {
            radii.push(x.hypot(y));
        }
    }
    let mut cuts = vec![a, b];
    for rho in radii.into_iter().filter(|&rho| rho < r) {
        let u = (r * r - rho * rho).sqrt();
        cuts.extend([-u, u].into_iter().filter(|&u| a < u && u < b));
    }
    cuts.sort_by(f64::total_cmp);
    let (nodes, weights) = crate::base::quadrature::gauss_legendre(BALL_NODES);
    let area = |u: f64| {
        let rho = (r * r - u * u).max(0.0).sqrt();
        disc_area_in_rectangle(rho, dx, dy)
    };
    let mut v = 0.0;
    for w in cuts.windows(2) {
        let (p, q) = (w[0], w[1]);
        for (x, wt) in nodes.iter().zip(&weights) {
            let t = 0.5 * (x + 1.0);
            let u = p + (q - p) * t * t * (3.0 - 2.0 * t);
            v += 0.5 * wt * (q - p) * 6.0 * t * (1.0 - t) * area(u);
        }
    }
    v
}

/// The exact area of the disc of radius `rho` centred at the origin inside the rectangle `x[0]`–`x[1]` ×
/// `y[0]`–`y[1]`: ∫ (min(y₁, s) − max(y₀, −s))⁺ dx, s = √(ρ² − x²), split where s meets y₀ or y₁, each piece
/// a sum of constants and of ∫ s dx = ½ (x s + ρ² asin(x/ρ)).
fn disc_area_in_rectangle(rho: f64, x: [f64; 2], y: [f64; 2]) -> f64 {
    let (a, b) = (x[0].max(-rho), x[1].min(rho));
    if b <= a || y[1] <= y[0] || rho <= 0.0 {
        return 0.0;
    }
    let s = |t: f64| (rho * rho - t * t).max(0.0).sqrt();
    let primitive = |t: f64| 0.5 * (t * s(t) + rho * rho * (t / rho).clamp(-1.0, 1.0).asin());
    let mut cuts = vec![a, b];
    for h in y.into_iter().filter(|h| h.abs() < rho) {
        let t = s(h);
        cuts.extend([-t, t].into_iter().filter(|&t| a < t && t < b));
    }
    cuts.sort_by(f64::total_cmp);
    let mut area = 0.0;
    for w in cuts.windows(2) {
        let (p, q) = (w[0], w[1]);
        let sm = s(0.5 * (p + q));
        // Within a piece the chord's top is the arc or y₁ throughout, its bottom the arc or y₀.
        let (top_arc, bottom_arc) = (sm <= y[1], -sm >= y[0]);
        let top = if top_arc { sm } else { y[1] };
        let bottom = if bottom_arc { -sm } else { y[0] };
        if top <= bottom {
            continue;
        }
        let arcs = f64::from(u8::from(top_arc) + u8::from(bottom_arc));
        let constant = if top_arc { 0.0 } else { y[1] } - if bottom_arc { 0.0 } else { y[0] };
        area += arcs * (primitive(q) - primitive(p)) + constant * (q - p);
    }
    area
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::packing::Sphere;
    use crate::geometry::polyhedron::normalised_cube;

    fn two(d: f64, r1: f64, r2: f64) -> Packing {
        Packing {
            box_min: [0.0; 3],
            box_max: [20.0; 3],
            spheres: vec![
                Sphere {
                    id: 0,
                    center: [10.0 - d / 2.0, 10.0, 10.0],
                    radius: r1,
                },
                Sphere {
                    id: 1,
                    center: [10.0 + d / 2.0, 10.0, 10.0],
                    radius: r2,
                },
            ],
            grains: None,
        }
    }

    #[test]
    fn lens_of_equal_spheres_matches_the_cap_formula() {
        // Two unit spheres at distance 1: two caps of height 1/2, each π h² (3 − h)/3.
        let h: f64 = 0.5;
        let cap = std::f64::consts::PI * h * h * (3.0 - h) / 3.0;
        assert!((lens(1.0, 1.0, 1.0) - 2.0 * cap).abs() < 1e-12);
        assert_eq!(lens(1.0, 2.0, 3.5), 0.0);
        assert!((lens(1.0, 3.0, 0.5) - 4.0 / 3.0 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn overlap_contact_and_corrected_fraction_of_two_spheres() {
        let p = two(2.9, 1.0, 2.0);
        let d = diagnose(&p, 0.01);
        assert!((d.max_overlap_rel - 0.1).abs() < 1e-12);
        assert_eq!((d.overlapping_pairs, d.contacts), (1, 1));
        assert_eq!(d.coordination, 1.0);
        let expected = (p.solid_volume() - lens(1.0, 2.0, 2.9)) / 8000.0;
        assert!((d.volume_fraction_corrected - expected).abs() < 1e-15);

        let apart = diagnose(&two(3.005, 1.0, 2.0), 0.01);
        assert_eq!((apart.overlapping_pairs, apart.contacts), (0, 1));
        let far = diagnose(&two(3.02, 1.0, 2.0), 0.01);
        assert_eq!(far.contacts, 0);
        assert_eq!(far.max_overlap_rel, 0.0);
    }

    #[test]
    fn two_large_spheres_within_their_tolerance_are_a_contact_among_small_ones() {
        // Two spheres of radius 10 with a gap of 0.05 (0.005 of their radius, within a tolerance of 0.01)
        // among small spheres of radius 0.5 far from them: one contact, whose gap is beyond 0.01 r_min.
        // The gap straddles a boundary of the grid's cells (1 µm: 2 r_min), x = 29.99 to 30.04.
        let sphere = |id: u64, center: [f64; 3], radius: f64| Sphere { id, center, radius };
        let mut spheres = vec![
            sphere(0, [19.99, 50.0, 50.0], 10.0),
            sphere(1, [40.04, 50.0, 50.0], 10.0),
        ];
        for k in 0..4 {
            spheres.push(sphere(2 + k, [10.0 + 20.0 * k as f64, 10.0, 10.0], 0.5));
        }
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [100.0; 3],
            spheres,
            grains: None,
        };
        let d = diagnose(&p, 0.01);
        assert_eq!((d.contacts, d.overlapping_pairs), (1, 0));
        assert_eq!(d.coordination, 2.0 / 6.0);
        // Just beyond their tolerance (gap 0.11 > 0.1): none.
        let mut far = p.clone();
        far.spheres[1].center[0] = 40.10;
        assert_eq!(diagnose(&far, 0.01).contacts, 0);
    }

    #[test]
    fn wall_penetration_is_measured_per_face() {
        let mut p = two(5.0, 1.0, 1.0);
        p.spheres[0].center[2] = 0.5;
        let d = diagnose(&p, 0.0);
        assert!((d.max_wall_penetration_rel - 0.5).abs() < 1e-12);
    }

    /// Cubes (one shape) at `centres` with radii `radii` and orientations `qs`, in the box 0–20 µm.
    fn cubes(centres: &[[f64; 3]], radii: &[f64], qs: &[[f64; 4]]) -> Packing {
        use crate::geometry::packing::{Grains, Pose};
        Packing {
            box_min: [0.0; 3],
            box_max: [20.0; 3],
            spheres: centres
                .iter()
                .zip(radii)
                .enumerate()
                .map(|(i, (&center, &radius))| Sphere {
                    id: i as u64,
                    center,
                    radius,
                })
                .collect(),
            grains: Some(Grains {
                shapes: vec![normalised_cube().0],
                poses: qs.iter().map(|&q| Pose { shape: 0, q }).collect(),
            }),
        }
    }

    const IDENTITY: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

    #[test]
    fn two_cubes_face_to_face_penetrate_by_their_offset() {
        // Cube A (r = 1: half-edge e µm) and cube B (r = 0.5: half-edge e/2), faces parallel, centres
        // 1.5 e − δ apart along x: the penetration depth is δ, reported relative to the smaller r = 0.5.
        // B is turned 90° about x (a cube's symmetry) to exercise the rotation.
        let (_, e) = normalised_cube();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for delta in [0.002, 0.03, 0.2] {
            let p = cubes(
                &[[10.0, 10.0, 10.0], [10.0 + 1.5 * e - delta, 10.2, 9.9]],
                &[1.0, 0.5],
                &[IDENTITY, [h, h, 0.0, 0.0]],
            );
            let d = diagnose(&p, 0.01);
            assert_eq!((d.overlapping_pairs, d.contacts), (1, 1), "δ = {delta}");
            assert!(
                (d.max_overlap_rel - delta / 0.5).abs() < 1e-5,
                "δ = {delta}: {}",
                d.max_overlap_rel
            );
            assert_eq!(d.mean_overlap_rel, d.max_overlap_rel);
            assert_eq!(d.coordination, 1.0);
            assert_eq!(d.max_wall_penetration_rel, 0.0);
            // B's face (e × e) lies inside A's: the common volume is δ e².
            let expected = (p.solid_volume() - delta * e * e) / 8000.0;
            assert!(
                (d.volume_fraction_corrected - expected).abs() < 1e-15,
                "δ = {delta}: {} against {expected}",
                d.volume_fraction_corrected
            );
        }
    }

    #[test]
    fn a_cube_edge_pressed_into_a_face_penetrates_by_its_offset() {
        // Cube B (r = 1) turned 45° about z presses its vertical edge δ into the face x = e of cube A:
        // the penetration is δ, and the common volume a prism of length 2e (both cubes span z ± e, so
        // their top and bottom faces lie in one plane) over the right isosceles triangle of height δ,
        // area δ²: 2e δ².
        let (_, e) = normalised_cube();
        let (c, s) = (
            std::f64::consts::FRAC_PI_8.cos(),
            std::f64::consts::FRAC_PI_8.sin(),
        );
        for delta in [0.003, 0.05] {
            let p = cubes(
                &[
                    [10.0, 10.0, 10.0],
                    [10.0 + e + e * 2f64.sqrt() - delta, 10.0, 10.0],
                ],
                &[1.0, 1.0],
                &[IDENTITY, [c, 0.0, 0.0, s]],
            );
            let d = diagnose(&p, 0.01);
            assert_eq!(d.overlapping_pairs, 1);
            assert!(
                (d.max_overlap_rel - delta).abs() < 1e-5,
                "δ = {delta}: {}",
                d.max_overlap_rel
            );
            let expected = (p.solid_volume() - 2.0 * e * delta * delta) / 8000.0;
            assert!(
                (d.volume_fraction_corrected - expected).abs() < 1e-15,
                "δ = {delta}: {} against {expected}",
                d.volume_fraction_corrected
            );
        }
    }

    #[test]
    fn a_tilted_cube_reaches_a_wall_with_its_corner() {
        // A cube of half-edge e (r = 1) turned by θ about y: its corners reach e (cos θ + sin θ) along x
        // from the centre. With the centre that much less p from the wall x = 0, the corner pokes p out.
        let (_, e) = normalised_cube();
        let theta = 30f64.to_radians();
        let q = [(theta / 2.0).cos(), 0.0, (theta / 2.0).sin(), 0.0];
        let reach = e * (theta.cos() + theta.sin());
        for poke in [0.0, 0.004, 0.05] {
            let p = cubes(&[[reach - poke, 10.0, 10.0]], &[1.0], &[q]);
            let d = diagnose(&p, 0.01);
            assert!(
                (d.max_wall_penetration_rel - poke).abs() < 1e-12,
                "poke {poke}: {}",
                d.max_wall_penetration_rel
            );
            // Outside the wall: a prism of length 2e (the edge along y) over the right triangle of
            // height p at the corner, whose legs make θ and 90° − θ with the wall normal: area
            // ½ p² (tan θ + cot θ) = p² / sin 2θ.
            let outside = 2.0 * e * poke * poke / (2.0 * theta).sin();
            let expected = (p.solid_volume() - outside) / 8000.0;
            assert!(
                (d.volume_fraction_corrected - expected).abs() < 1e-15,
                "poke {poke}: {} against {expected}",
                d.volume_fraction_corrected
            );
        }
    }

    #[test]
    fn cubes_whose_bounding_spheres_overlap_but_not_the_cubes() {
        // Two cubes of half-edge e, faces parallel, gap g: their bounding spheres (radius e√3) overlap
        // deeply. No penetration; a contact only when the gap is within 0.01 of the radius.
        let (_, e) = normalised_cube();
        for (gap, contacts) in [(0.05, 0), (0.005, 1)] {
            let p = cubes(
                &[[10.0, 10.0, 10.0], [10.0 + 2.0 * e + gap, 10.3, 9.8]],
                &[1.0, 1.0],
                &[IDENTITY, IDENTITY],
            );
            let d = diagnose(&p, 0.01);
            assert_eq!(
                (d.overlapping_pairs, d.contacts),
                (0, contacts),
                "gap {gap}"
            );
            assert_eq!(d.max_overlap_rel, 0.0);
        }
        // Edge to edge along the xy diagonal, 0.1 µm apart: centres 2√2 s apart, within the bounding
        // spheres' 2√3 e.
        let s = e + 0.1 / (2.0 * 2f64.sqrt());
        let p = cubes(
            &[[10.0, 10.0, 10.0], [10.0 + 2.0 * s, 10.0 + 2.0 * s, 10.0]],
            &[1.0, 1.0],
            &[IDENTITY, IDENTITY],
        );
        let d = diagnose(&p, 0.01);
        assert_eq!((d.overlapping_pairs, d.contacts), (0, 0));
    }

    #[test]
    fn the_backbone_of_cubes_counts_their_faces_and_vertices() {
        // Cube A (half-edge e) in the corner of the box, on three walls; cube B beside it along x, on the
        // walls y = 0 and z = 0, with a face gap g. At g = 0.005 (within 0.01 r) they touch: A has 4
        // contacts, B 3; at g = 0.05 they do not (their equivalent spheres, r = 1 > e, would still
        // overlap): A has 3, B 2.
        let (_, e) = normalised_cube();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for (gap, coordination) in [(0.005, 3.5), (0.05, 2.5)] {
            let p = cubes(
                &[[e, e, e], [3.0 * e + gap, e, e]],
                &[1.0, 1.0],
                &[IDENTITY, [h, 0.0, 0.0, h]],
            );
            let b = backbone(&p, 0.01, FRICTIONAL_RATTLER_BELOW);
            assert_eq!(b.rattlers, 0, "gap {gap}");
            assert!(
                (b.coordination - coordination).abs() < 1e-12,
                "gap {gap}: {b:?}"
            );
        }
        // Frictionless (4 contacts needed): B rattles at g = 0.005, and then A.
        let p = cubes(
            &[[e, e, e], [3.0 * e + 0.005, e, e]],
            &[1.0, 1.0],
            &[IDENTITY, IDENTITY],
        );
        let b = backbone(&p, 0.01, RATTLER_BELOW);
        assert_eq!((b.rattlers, b.coordination), (2, 0.0));
    }

    #[test]
    fn disc_areas_in_rectangles_are_exact() {
        use std::f64::consts::PI;
        let rho: f64 = 2.0;
        let disc = PI * rho * rho;
        let close = |got: f64, want: f64| assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        close(disc_area_in_rectangle(rho, [-3.0, 5.0], [-2.5, 2.0]), disc);
        close(
            disc_area_in_rectangle(rho, [0.0, 5.0], [-3.0, 3.0]),
            disc / 2.0,
        );
        close(
            disc_area_in_rectangle(rho, [0.0, 5.0], [0.0, 3.0]),
            disc / 4.0,
        );
        // A segment above y = h: ρ² acos(h/ρ) − h √(ρ² − h²).
        let h: f64 = 0.7;
        let segment = rho * rho * (h / rho).acos() - h * (rho * rho - h * h).sqrt();
        close(disc_area_in_rectangle(rho, [-2.0, 2.0], [h, 9.0]), segment);
        close(
            disc_area_in_rectangle(rho, [-9.0, 9.0], [-9.0, -h]),
            segment,
        );
        // A square of half-side a: inside the disc for a ≤ ρ/√2; for ρ/√2 < a < ρ, the disc less four
        // segments.
        close(
            disc_area_in_rectangle(rho, [-1.2, 1.2], [-1.2, 1.2]),
            4.0 * 1.44,
        );
        let a: f64 = 1.6;
        let cut = rho * rho * (a / rho).acos() - a * (rho * rho - a * a).sqrt();
        close(
            disc_area_in_rectangle(rho, [-a, a], [-a, a]),
            disc - 4.0 * cut,
        );
        assert_eq!(disc_area_in_rectangle(rho, [2.5, 3.0], [-1.0, 1.0]), 0.0);
    }

    #[test]
    fn the_volume_of_a_ball_in_a_box_is_exact() {
        use std::f64::consts::PI;
        let r = 1.5;
        let ball = 4.0 / 3.0 * PI * r * r * r;
        let close =
            |got: f64, want: f64| assert!((got - want).abs() < 1e-10 * ball, "{got} vs {want}");
        let c = [2.0, 3.0, 4.0];
        // Centred on a corner (three axes crossed: the quadrature), on an edge, on a face.
        close(sphere_volume_in_box(c, r, c, [9.0; 3]), ball / 8.0);
        close(
            sphere_volume_in_box(c, r, [2.0, 3.0, -9.0], [9.0; 3]),
            ball / 4.0,
        );
        close(
            sphere_volume_in_box(c, r, [-9.0, 3.0, -9.0], [9.0; 3]),
            ball / 2.0,
        );
        // On the plane x = 2 and cut by y = 3.4: half the ball less half the cap beyond y = 3.4.
        let h: f64 = r - 0.4;
        let cap = PI * h * h * (3.0 * r - h) / 3.0;
        close(
            sphere_volume_in_box(c, r, [2.0, -9.0, -9.0], [9.0, 3.4, 9.0]),
            (ball - cap) / 2.0,
        );
        // The eight boxes about a point inside the ball, off every symmetry, tile it.
        let m = [2.3, 2.1, 4.9];
        let far = |k: usize, side: usize| {
            if side == 0 {
                c[k] - 2.0 * r
            } else {
                c[k] + 2.0 * r
            }
        };
        let mut sum = 0.0;
        for corner in 0..8 {
            let (mut lo, mut hi) = ([0.0; 3], [0.0; 3]);
            for k in 0..3 {
                if corner >> k & 1 == 0 {
                    (lo[k], hi[k]) = (far(k, 0), m[k]);
                } else {
                    (lo[k], hi[k]) = (m[k], far(k, 1));
                }
            }
            let v = sphere_volume_in_box(c, r, lo, hi);
            assert!(v > 0.0 && v < ball);
            sum += v;
        }
        close(sum, ball);
    }

    #[test]
    fn the_volume_fraction_in_a_box_counts_what_lies_inside() {
        // A cube (half-edge e) half inside the box 5–15 µm (its centre on the face x = 5), one wholly
        // inside, one outside, one tilted by θ about y with a corner poking p through the face x = 15:
        // the prism of length 2e over the triangle p²/sin 2θ lies outside (see the wall test above).
        let (_, e) = normalised_cube();
        let theta = 30f64.to_radians();
        let q = [(theta / 2.0).cos(), 0.0, (theta / 2.0).sin(), 0.0];
        let poke = 0.3;
        let reach = e * (theta.cos() + theta.sin());
        let p = cubes(
            &[
                [5.0, 10.0, 10.0],
                [10.0, 10.0, 10.0],
                [2.0, 2.0, 2.0],
                [15.0 - reach + poke, 10.0, 8.0],
            ],
            &[1.0; 4],
            &[IDENTITY, IDENTITY, IDENTITY, q],
        );
        let v = 8.0 * e * e * e;
        let outside = 2.0 * e * poke * poke / (2.0 * theta).sin();
        let want = (0.5 * v + v + v - outside) / 1000.0;
        let got = volume_fraction_in_box(&p, [5.0; 3], [15.0; 3]);
        assert!((got - want).abs() < 1e-14, "{got} vs {want}");
        // Spheres: one on a corner of the box, one inside, one outside.
        let spheres = Packing {
            grains: None,
            spheres: [[5.0, 5.0, 5.0], [10.0, 10.0, 10.0], [1.0, 10.0, 10.0]]
                .iter()
                .enumerate()
                .map(|(i, &center)| Sphere {
                    id: i as u64,
                    center,
                    radius: 1.0,
                })
                .collect(),
            ..p
        };
        let ball = 4.0 / 3.0 * std::f64::consts::PI;
        let got = volume_fraction_in_box(&spheres, [5.0; 3], [15.0; 3]);
        assert!((got - 1.125 * ball / 1000.0).abs() < 1e-13, "{got}");
        assert_eq!(volume_fraction_in_box(&spheres, [5.0; 3], [5.0; 3]), 0.0);
    }
}
