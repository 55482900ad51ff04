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

use serde::{Deserialize, Serialize};

use crate::geometry::grid::CellGrid;
use crate::geometry::packing::{Packing, Sphere};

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
    diagnose_pairs(packing, tolerance_rel, |visit| {
        near_pairs(packing, tolerance_rel, visit)
    })
}

/// [`diagnose`] over the candidate pairs that `pairs` passes to its visitor (i, j, centre distance),
/// each unordered pair at most once: they must include every overlapping pair and every pair within the
/// contact tolerance that is to be counted. A dynamic run's step checks take them from rapier's broad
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

/// The [`Backbone`] of `packing`.
pub fn backbone(packing: &Packing, tolerance_rel: f64, min_contacts: usize) -> Backbone {
    let spheres = &packing.spheres;
    let n = spheres.len();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    near_pairs(packing, tolerance_rel, |i, j, dist| {
        let (a, b) = (&spheres[i], &spheres[j]);
        if dist - a.radius - b.radius <= tolerance_rel * a.radius.min(b.radius) {
            neighbours[i].push(j as u32);
            neighbours[j].push(i as u32);
        }
    });
    let walls: Vec<usize> = spheres
        .iter()
        .map(|s| {
            (0..3)
                .flat_map(|k| {
                    [
                        s.center[k] - s.radius - packing.box_min[k],
                        packing.box_max[k] - s.center[k] - s.radius,
                    ]
                })
                .filter(|&gap| gap <= tolerance_rel * s.radius)
                .count()
        })
        .collect();
    backbone_of(&neighbours, &walls, min_contacts)
}

/// The [`Backbone`] of a contact network: each particle's neighbours and its number of wall contacts.
pub fn backbone_of(neighbours: &[Vec<u32>], walls: &[usize], min_contacts: usize) -> Backbone {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::packing::Sphere;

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
}
