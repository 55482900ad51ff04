//! Static random sequential addition (RSA), the conventional method the seed paper contrasts with SPACE
//! (section 2.1).
//!
//! Particles are placed one at a time, largest first, at uniformly random centres in
//! [box_min + r, box_max − r]³ (each sphere wholly inside the container, whose walls are the interfaces). A
//! position that overlaps an earlier sphere (centre distance < r_i + r_j) is rejected and a new one drawn,
//! up to `max_attempts` times per particle; then RSA stops with [`Error::RsaJammed`]. Rejection tests use the
//! cell grid of [`crate::grid`], so one attempt costs O(1). For equal spheres RSA saturates at φ ≈ 0.384,
//! approached as φ(∞) − φ(t) ∝ t^(−1/3) (Feder 1980; Talbot, Tarjus & Schaaf 1991): the number of attempts
//! per particle, which this module records, grows without bound near that limit — the paper's point that
//! static methods become impractical at high density.
//!
//! Randomness: one ChaCha8 stream (stream 1 of the scene seed), consumed in a fixed order, so the packing
//! is the same bit for bit on every machine and thread count.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::grid::CellGrid;
use crate::packing::{Packing, Sphere};
use crate::progress::Progress;

/// The ChaCha stream RSA draws its positions from.
pub const RSA_STREAM: u64 = 1;

/// Default number of positions tried per particle.
pub const DEFAULT_MAX_ATTEMPTS: u64 = 100_000;

/// The outcome of an RSA run.
#[derive(Debug, Clone)]
pub struct RsaResult {
    pub packing: Packing,
    /// Positions tried for each placed sphere, in placement order (largest first).
    pub attempts: Vec<u64>,
}

/// Places spheres of the given diameters (µm, any order) in the box by RSA.
pub fn pack(
    diameters: &[f64],
    box_min: [f64; 3],
    box_max: [f64; 3],
    seed: u64,
    max_attempts: u64,
    progress: &Progress,
) -> Result<RsaResult> {
    let mut order: Vec<usize> = (0..diameters.len()).collect();
    // Largest first; ties in input order, so the placement order is fully determined.
    order.sort_by(|&a, &b| diameters[b].total_cmp(&diameters[a]).then(a.cmp(&b)));
    let r_min = diameters.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let box_volume: f64 = (0..3).map(|k| box_max[k] - box_min[k]).product();
    let target_fraction = diameters
        .iter()
        .map(|d| std::f64::consts::PI / 6.0 * d.powi(3))
        .sum::<f64>()
        / box_volume;

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(RSA_STREAM);
    let mut grid = CellGrid::new(box_min, box_max, 2.0 * r_min);
    let mut spheres: Vec<Sphere> = Vec::with_capacity(diameters.len());
    let mut attempts = Vec::with_capacity(diameters.len());
    let mut solid = 0.0;
    for (placed, &index) in order.iter().enumerate() {
        let r = diameters[index] / 2.0;
        let lo = [0, 1, 2].map(|k| box_min[k] + r);
        let hi = [0, 1, 2].map(|k| box_max[k] - r);
        if (0..3).any(|k| hi[k] < lo[k]) {
            return Err(Error::Run {
                stage: "rsa",
                message: format!(
                    "a particle of d = {} µm does not fit in the box {box_min:?}–{box_max:?} µm",
                    diameters[index]
                ),
            });
        }
        let mut tries = 0;
        let center = loop {
            if tries == max_attempts {
                return Err(Error::RsaJammed {
                    reached_fraction: solid / box_volume,
                    attempts: tries,
                    placed,
                    total: diameters.len(),
                    diameter_um: diameters[index],
                    target_fraction,
                });
            }
            tries += 1;
            let c = [0, 1, 2].map(|k| {
                if hi[k] > lo[k] {
                    rng.random_range(lo[k]..hi[k])
                } else {
                    lo[k]
                }
            });
            let mut free = true;
            grid.visit(c, r, |j| {
                if free {
                    let s = &spheres[j as usize];
                    let d2: f64 = (0..3).map(|k| (s.center[k] - c[k]).powi(2)).sum();
                    if d2 < (s.radius + r).powi(2) {
                        free = false;
                    }
                }
            });
            if free {
                break c;
            }
        };
        grid.insert(spheres.len() as u32, center, r);
        spheres.push(Sphere {
            id: index as u64,
            center,
            radius: r,
        });
        attempts.push(tries);
        solid += std::f64::consts::PI / 6.0 * diameters[index].powi(3);
        progress.inc(1);
    }
    Ok(RsaResult {
        packing: Packing {
            box_min,
            box_max,
            spheres,
        },
        attempts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contacts::diagnose;

    fn cube_for(diameters: &[f64], phi: f64) -> [f64; 3] {
        let v: f64 = diameters
            .iter()
            .map(|d| std::f64::consts::PI / 6.0 * d.powi(3))
            .sum();
        [(v / phi).cbrt(); 3]
    }

    #[test]
    fn mono_size_reaches_030_without_overlap_inside_the_box() {
        let d = vec![2.0; 2000];
        let top = cube_for(&d, 0.30);
        let r = pack(
            &d,
            [0.0; 3],
            top,
            5,
            DEFAULT_MAX_ATTEMPTS,
            &Progress::hidden(),
        )
        .unwrap();
        let diag = diagnose(&r.packing, 0.0);
        assert_eq!(r.packing.spheres.len(), 2000);
        assert!((r.packing.volume_fraction() - 0.30).abs() < 1e-9);
        assert_eq!(diag.max_overlap_rel, 0.0);
        assert_eq!(diag.max_wall_penetration_rel, 0.0);
        // Attempts per particle rise with density: the last tenth needs more tries than the first.
        let first: u64 = r.attempts[..200].iter().sum();
        let last: u64 = r.attempts[1800..].iter().sum();
        assert!(last > first);
    }

    #[test]
    fn above_the_rsa_limit_it_fails_in_bounded_time() {
        let d = vec![2.0; 400];
        let top = cube_for(&d, 0.45);
        let e = pack(&d, [0.0; 3], top, 1, 20_000, &Progress::hidden()).unwrap_err();
        let text = e.to_string();
        assert_eq!(e.exit_code(), 1);
        assert!(text.starts_with("RSA jammed at φ = 0."), "{text}");
        let Error::RsaJammed {
            reached_fraction,
            placed,
            ..
        } = e
        else {
            panic!("{text}")
        };
        assert!(reached_fraction < 0.384 && placed < 400);
        assert!(text.contains("after 20000 attempts"), "{text}");
    }

    #[test]
    fn same_seed_same_packing_other_seed_other_packing() {
        let d: Vec<f64> = (0..300).map(|i| 1.0 + (i % 7) as f64).collect();
        let top = cube_for(&d, 0.25);
        let a = pack(&d, [0.0; 3], top, 11, 10_000, &Progress::hidden()).unwrap();
        let b = pack(&d, [0.0; 3], top, 11, 10_000, &Progress::hidden()).unwrap();
        let c = pack(&d, [0.0; 3], top, 12, 10_000, &Progress::hidden()).unwrap();
        assert_eq!(a.packing, b.packing);
        assert_ne!(a.packing, c.packing);
        // Largest first.
        assert_eq!(a.packing.spheres[0].radius, 3.5);
    }
}
