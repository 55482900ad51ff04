//! Static random sequential addition (RSA), the conventional method the seed paper contrasts with SPACE
//! (section 2.1).
//!
//! Particles are placed one at a time, largest first, at uniformly random centres in
//! [box_min + r, box_max − r]³ (each sphere wholly inside the container, whose walls are the interfaces). A
//! position that overlaps an earlier sphere (centre distance < r_i + r_j) is rejected and a new one drawn,
//! up to `max_attempts` times per particle; then RSA stops with [`Error::RsaJammed`]. Rejection tests use the
//! cell grid of [`crate::geometry::grid`], so one attempt costs O(1). For equal spheres RSA saturates at φ ≈ 0.384,
//! approached as φ(∞) − φ(t) ∝ t^(−1/3) (Feder 1980; Talbot, Tarjus & Schaaf 1991): the number of attempts
//! per particle, which this module records, grows without bound near that limit — the paper's point that
//! static methods become impractical at high density.
//!
//! Around a grain (`[interface] shape = "sphere"`, [`pack_around`]) a position whose sphere would reach into
//! the grain is rejected as an overlap is; φ is then over the paste volume, box − grain.
//!
//! Randomness: one ChaCha8 stream (stream 1 of the scene seed), consumed in a fixed order, so the packing
//! is the same bit for bit on every machine and thread count.
//!
//! **Convex grains** ([`pack_shaped`] with a shape library): particle i of equivalent-volume diameter dᵢ
//! (the PSD's) takes a shape of the library and, at every attempt, a new uniformly random orientation with
//! its random centre (both from the pose stream of [`super::grains`]; the centres from stream 1 as for
//! spheres). An attempt is rejected when a vertex lies outside the box, when the grain intersects an
//! earlier one (exact convex–convex test, parry's `intersection_test` on the two convex polyhedra, for the
//! candidates whose bounding spheres overlap), or when it intersects the grain of `[interface]` (parry's
//! ball–polyhedron test). The centres are drawn in the box shrunk by the inradius, which no placement can
//! come nearer a wall. Redrawing the orientation with the position is the RSA of anisotropic particles
//! (e.g. Sherwood, J. Phys. A 30, L839, 1997, for ellipsoids): near a wall the accepted grains lie flatter
//! than uniform, as a real suspension's do.
//!
//! As `pack.method = "rsa"` (the default when a scene has no `[pack]`) it fills the cube of `[mix]` and
//! writes `rsa_attempts.csv` (columns `order`, `id`, `d_um`, `attempts`, `volume_fraction`: the positions
//! tried for each sphere in placement order and φ once it was placed).

use std::io::Write;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::{Method, Packed, params, to_table};
use crate::base::error::{Error, Result};
use crate::base::io::write_atomic;
use crate::base::progress::Progress;
use crate::geometry::grid::CellGrid;
use crate::geometry::interface::Grain;
use crate::geometry::packing::{Grains, Packing, Pose, Sphere};
use crate::geometry::polyhedron::Polyhedron;
use crate::scene::{LoadedScene, MixUse};

/// The ChaCha stream RSA draws its positions from.
pub const RSA_STREAM: u64 = 1;

/// Default number of positions tried per particle.
pub const DEFAULT_MAX_ATTEMPTS: u64 = 100_000;

/// The `[pack]` keys of `method = "rsa"`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct RsaParams {
    /// Random positions tried per particle before RSA gives up (default 100000).
    #[serde(default = "default_max_attempts")]
    pub max_attempts: u64,
}

fn default_max_attempts() -> u64 {
    DEFAULT_MAX_ATTEMPTS
}

/// `pack.method = "rsa"`.
pub struct Rsa;

impl Method for Rsa {
    fn name(&self) -> &'static str {
        "rsa"
    }

    fn mix(&self) -> MixUse {
        MixUse::Target
    }

    fn keys(&self) -> Vec<&'static str> {
        vec!["max_attempts"]
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<RsaParams>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let p: RsaParams = params(self, table, l)?;
        if p.max_attempts == 0 {
            return Err(l.value_error("pack.max_attempts", "must be at least 1"));
        }
        Ok(to_table(&p))
    }

    fn pack(&self, table: &toml::Table, l: &LoadedScene, out: &Path) -> Result<Packed> {
        let shapes = crate::models::shape::library(l)?;
        self.pack_with(table, l, out, shapes.as_deref())
    }
}

impl Rsa {
    /// [`Method::pack`] with the scene's shape library (None: spheres).
    pub fn pack_with(
        &self,
        table: &toml::Table,
        l: &LoadedScene,
        out: &Path,
        shapes: Option<&[Polyhedron]>,
    ) -> Result<Packed> {
        let p: RsaParams = params(self, table, l)?;
        let mix = l.sample_mix()?;
        let grain = l
            .grain_radius()
            .map(|r| Grain::centred(mix.box_min, mix.box_max, r));
        let progress = Progress::new("rsa", mix.diameters.len() as u64);
        let result = pack_shaped(
            &mix.diameters,
            mix.box_min,
            mix.box_max,
            grain.as_ref(),
            l.seed(),
            p.max_attempts,
            &progress,
            shapes,
        );
        progress.finish();
        let result = result?;
        write_attempts_csv(
            &out.join("rsa_attempts.csv"),
            &result,
            grain.as_ref().map_or(0.0, Grain::volume),
        )?;
        let total: u64 = result.attempts.iter().sum();
        let mut results = Map::new();
        results.insert("box_edge_um".into(), Value::from(mix.edge()));
        results.insert("rsa_attempts_total".into(), Value::from(total));
        results.insert(
            "rsa_attempts_max".into(),
            result.attempts.iter().max().copied().into(),
        );
        results.insert(
            "rsa_attempts_mean".into(),
            Value::from(total as f64 / result.attempts.len() as f64),
        );
        Ok(Packed {
            packing: result.packing,
            results,
        })
    }
}

/// Writes `rsa_attempts.csv`; φ is over the paste volume, the box less `grain_volume` (µm³).
fn write_attempts_csv(path: &Path, result: &RsaResult, grain_volume: f64) -> Result<()> {
    let box_volume = result.packing.box_volume() - grain_volume;
    write_atomic(path, |w| {
        writeln!(w, "order,id,d_um,attempts,volume_fraction")?;
        let mut solid = 0.0;
        for (k, (s, a)) in result
            .packing
            .spheres
            .iter()
            .zip(&result.attempts)
            .enumerate()
        {
            solid += s.volume();
            writeln!(
                w,
                "{k},{},{},{a},{}",
                s.id,
                2.0 * s.radius,
                solid / box_volume
            )?;
        }
        Ok(())
    })
}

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
    pack_around(
        diameters,
        box_min,
        box_max,
        None,
        seed,
        max_attempts,
        progress,
    )
}

/// [`pack`] around a fixed grain: a position whose sphere would reach into `grain` is rejected like one
/// that overlaps an earlier sphere (φ and the jamming report then count the paste volume, box − grain).
pub fn pack_around(
    diameters: &[f64],
    box_min: [f64; 3],
    box_max: [f64; 3],
    grain: Option<&Grain>,
    seed: u64,
    max_attempts: u64,
    progress: &Progress,
) -> Result<RsaResult> {
    let mut order: Vec<usize> = (0..diameters.len()).collect();
    // Largest first; ties in input order, so the placement order is fully determined.
    order.sort_by(|&a, &b| diameters[b].total_cmp(&diameters[a]).then(a.cmp(&b)));
    let r_min = diameters.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let box_volume: f64 =
        (0..3).map(|k| box_max[k] - box_min[k]).product::<f64>() - grain.map_or(0.0, Grain::volume);
    let target_fraction = diameters
        .iter()
        .map(|&d| Sphere::volume_of_diameter(d))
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
            let c = uniform_point(&mut rng, lo, hi);
            let mut free = grain.is_none_or(|g| g.penetration(c, r) <= 0.0);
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
        solid += Sphere::volume_of_diameter(diameters[index]);
        progress.inc(1);
    }
    Ok(RsaResult {
        packing: Packing {
            box_min,
            box_max,
            spheres,
            grains: None,
        },
        attempts,
    })
}

/// [`pack_around`] with convex grains of the library `shapes` (see the module doc); None: spheres, exactly
/// as [`pack_around`].
#[allow(clippy::too_many_arguments)]
pub fn pack_shaped(
    diameters: &[f64],
    box_min: [f64; 3],
    box_max: [f64; 3],
    grain: Option<&Grain>,
    seed: u64,
    max_attempts: u64,
    progress: &Progress,
    shapes: Option<&[Polyhedron]>,
) -> Result<RsaResult> {
    let Some(shapes) = shapes else {
        return pack_around(
            diameters,
            box_min,
            box_max,
            grain,
            seed,
            max_attempts,
            progress,
        );
    };
    use super::grains::{self, PoseSampler};
    let mut order: Vec<usize> = (0..diameters.len()).collect();
    order.sort_by(|&a, &b| diameters[b].total_cmp(&diameters[a]).then(a.cmp(&b)));
    let box_volume: f64 =
        (0..3).map(|k| box_max[k] - box_min[k]).product::<f64>() - grain.map_or(0.0, Grain::volume);
    let target_fraction = diameters
        .iter()
        .map(|&d| Sphere::volume_of_diameter(d))
        .sum::<f64>()
        / box_volume;
    let bound: Vec<f64> = shapes.iter().map(grains::bounding_radius).collect();
    let inner: Vec<f64> = shapes.iter().map(grains::inradius).collect();
    let r_min = diameters.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let b_min = bound.iter().copied().fold(f64::INFINITY, f64::min);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(RSA_STREAM);
    let mut poses = PoseSampler::new(seed, shapes.len());
    let mut grid = CellGrid::new(box_min, box_max, 4.0 * r_min * b_min);
    let interface = grain.map(|g| parry3d::shape::Ball::new(g.radius as f32));
    let mut spheres: Vec<Sphere> = Vec::with_capacity(diameters.len());
    let mut placed_poses: Vec<Pose> = Vec::with_capacity(diameters.len());
    let mut bodies: Vec<(parry3d::shape::ConvexPolyhedron, parry3d::math::Rotation)> =
        Vec::with_capacity(diameters.len());
    let mut reach: Vec<f64> = Vec::with_capacity(diameters.len());
    let mut stamp = vec![u32::MAX; diameters.len()];
    let mut attempts = Vec::with_capacity(diameters.len());
    let mut solid = 0.0;
    let mut query = 0u32;
    for (placed, &index) in order.iter().enumerate() {
        let r = diameters[index] / 2.0;
        let shape = poses.shape();
        let s = shape as usize;
        let (big, small) = (2.0 * r * bound[s], 2.0 * r * inner[s]);
        let hull = grains::hull(&shapes[s], r)?;
        let lo = [0, 1, 2].map(|k| box_min[k] + small);
        let hi = [0, 1, 2].map(|k| box_max[k] - small);
        if (0..3).any(|k| hi[k] < lo[k]) {
            return Err(Error::Run {
                stage: "rsa",
                message: format!(
                    "a grain of d = {} µm does not fit in the box {box_min:?}–{box_max:?} µm",
                    diameters[index]
                ),
            });
        }
        let mut tries = 0;
        let (center, q) = loop {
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
            let c = uniform_point(&mut rng, lo, hi);
            let q = poses.orientation();
            // Every vertex inside the box (only when the bounding sphere is not).
            if (0..3).any(|k| c[k] - big < box_min[k] || c[k] + big > box_max[k])
                && shapes[s]
                    .world_vertices(c, r, q)
                    .iter()
                    .any(|v| (0..3).any(|k| v[k] < box_min[k] || v[k] > box_max[k]))
            {
                continue;
            }
            let rot = grains::rotation(q);
            if let (Some(g), Some(ball)) = (grain, &interface) {
                let d: f64 = (0..3)
                    .map(|k| (c[k] - g.centre[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d < g.radius + big
                    && grains::intersect(
                        g.centre,
                        parry3d::math::Rotation::IDENTITY,
                        ball,
                        c,
                        rot,
                        &hull,
                    )
                {
                    continue;
                }
            }
            let mut free = true;
            query = query.wrapping_add(1);
            grid.neighbours(c, big, query, &mut stamp, |j| {
                let j = j as usize;
                if !free {
                    return;
                }
                let o: &Sphere = &spheres[j];
                let d2: f64 = (0..3).map(|k| (o.center[k] - c[k]).powi(2)).sum();
                if d2 < (reach[j] + big).powi(2) {
                    let (h, rj) = &bodies[j];
                    if grains::intersect(o.center, *rj, h, c, rot, &hull) {
                        free = false;
                    }
                }
            });
            if free {
                break (c, q);
            }
        };
        grid.insert(spheres.len() as u32, center, big);
        spheres.push(Sphere {
            id: index as u64,
            center,
            radius: r,
        });
        placed_poses.push(Pose { shape, q });
        bodies.push((hull, grains::rotation(q)));
        reach.push(big);
        attempts.push(tries);
        solid += Sphere::volume_of_diameter(diameters[index]);
        progress.inc(1);
    }
    Ok(RsaResult {
        packing: Packing {
            box_min,
            box_max,
            spheres,
            grains: Some(Grains {
                shapes: shapes.to_vec(),
                poses: placed_poses,
            }),
        },
        attempts,
    })
}

/// A point drawn uniformly in the box [lo, hi] (µm), a flat axis (lo = hi) taking its one value: the
/// trial centre of an RSA attempt.
fn uniform_point(rng: &mut ChaCha8Rng, lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|k| {
        if hi[k] > lo[k] {
            rng.random_range(lo[k]..hi[k])
        } else {
            lo[k]
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::contacts::diagnose;

    fn cube_for(diameters: &[f64], phi: f64) -> [f64; 3] {
        let v: f64 = diameters
            .iter()
            .map(|&d| Sphere::volume_of_diameter(d))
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

    use crate::methods::grains::tests::{ellipsoid, worst_overlaps};

    #[test]
    fn ellipsoid_grains_by_rsa_neither_intersect_nor_leave_the_box() {
        // 300 hulls of 1.25 : 1 : 0.8 ellipsoids, sizes 2–5 µm, at φ = 0.25 in a cube around a grain.
        let shapes = vec![
            ellipsoid([1.25, 1.0, 0.8], 32),
            ellipsoid([1.25, 1.0, 0.8], 64),
        ];
        let d: Vec<f64> = (0..300)
            .map(|i| 2.0 + 3.0 * (i % 10) as f64 / 9.0)
            .collect();
        let top = cube_for(&d, 0.25);
        let run = |seed: u64| {
            pack_shaped(
                &d,
                [0.0; 3],
                top,
                None,
                seed,
                DEFAULT_MAX_ATTEMPTS,
                &Progress::hidden(),
                Some(&shapes),
            )
            .unwrap()
        };
        let r = run(4);
        let p = &r.packing;
        assert_eq!(p.spheres.len(), 300);
        assert!((p.volume_fraction() - 0.25).abs() < 1e-9);
        let (pair, wall) = worst_overlaps(p);
        // Exact intersection tests: any contact depth left is single-precision noise.
        assert!(pair < 1e-4, "{pair}");
        assert_eq!(wall, 0.0);
        let g = p.grains.as_ref().unwrap();
        assert!(g.poses.iter().any(|q| q.shape == 0) && g.poses.iter().any(|q| q.shape == 1));
        // Deterministic, and the same for any rayon thread count (RSA is serial).
        let two = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        assert_eq!(two.install(|| run(4)).packing, r.packing);
        assert_ne!(run(5).packing, r.packing);
        // The sphere stream is the spheres' own: without shapes, the packing of pack_around.
        let spheres = pack_shaped(
            &d,
            [0.0; 3],
            top,
            None,
            4,
            10_000,
            &Progress::hidden(),
            None,
        )
        .unwrap();
        let plain = pack(&d, [0.0; 3], top, 4, 10_000, &Progress::hidden()).unwrap();
        assert_eq!(spheres.packing, plain.packing);
        assert!(spheres.packing.grains.is_none());
    }

    #[test]
    fn grains_by_rsa_keep_out_of_the_interface_grain() {
        let shapes = vec![ellipsoid([2.0, 1.0, 0.5], 24)];
        let d = vec![3.0; 150];
        let (lo, hi) = ([0.0; 3], [40.0; 3]);
        let g = Grain::centred(lo, hi, 10.0);
        let r = pack_shaped(
            &d,
            lo,
            hi,
            Some(&g),
            2,
            DEFAULT_MAX_ATTEMPTS,
            &Progress::hidden(),
            Some(&shapes),
        )
        .unwrap();
        let p = &r.packing;
        let gr = p.grains.as_ref().unwrap();
        let ball = parry3d::shape::Ball::new(10.0);
        let at_ball = parry3d::math::Pose::from_translation(parry3d::math::Vector::splat(20.0));
        let mut near = 0;
        for (s, pose) in p.spheres.iter().zip(&gr.poses) {
            let hull = crate::methods::grains::hull(&gr.shapes[0], s.radius).unwrap();
            let at = parry3d::math::Pose::from_parts(
                parry3d::math::Vector::from_array(s.center.map(|x| x as f32)),
                crate::methods::grains::rotation(pose.q),
            );
            let c = parry3d::query::contact(&at_ball, &ball, &at, &hull, 1.0).unwrap();
            if let Some(c) = c {
                assert!(c.dist > -1e-4, "{c:?}");
                near += 1;
            }
        }
        // Some grains lie against the interface grain (within 1 µm of it).
        assert!(near > 0);
        assert!(worst_overlaps(p).0 < 1e-4);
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
