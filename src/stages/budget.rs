//! An up-front estimate of what a run needs, so that one the machine cannot hold is refused before it
//! starts, not after minutes of allocation (`--force` runs it anyway).
//!
//! Memory (MiB) is estimated from the particle count and the method, and from the pore voxels of the
//! hydration stage; the packing time (seconds) only for `compaction`, whose cost grows faster than N.
//! The coefficients were measured on this project's 2-core machine (peak resident memory, `VmHWM`, against
//! N: RSA of equal spheres at 50,000 and 200,000, the PCA size sample at 1 and 4 million, compaction of
//! the PCA cement at 10⁵ and 10⁶; wall time of the compaction at 10⁴, 10⁵ and 10⁶ under either schedule,
//! serial and with the `parallel` build; convex grains at 10⁴): within 20 % of those runs, they catch
//! absurd runs (50 million particles), size a job and decide the default checkpoints. The machine itself
//! drifts: the same 10⁴ compaction took 5.3–6.4 s on 2026-12-15 and 8.5–14.2 s on 2026-12-22. A packing
//! read from a file is not estimated: its size is the file's.
//!
//! **Time model** (release build, PCA to w/c 0.3, an idle 2-core machine): the serial compaction takes
//! T = T₀ (N/10⁴)^e, with T₀ = 6.4 s, e = 1.36 under the default schedule (the steps grow as N^0.27,
//! their cost as N^1.10) and T₀ = 7.7 s, e = 1.20 under `shrink_rate = "adaptive-strain"` (the steps stay
//! near 350; a step costs more, the compression reaching the dense, contact-rich states sooner). Convex
//! grains take [`GRAIN_FACTOR`] times as long, and `hold_from_rest = true` [`HOLD_FROM_REST_FACTOR`]
//! times. A `parallel` build on two or more threads divides T by its measured speed-up
//! ([`parallel_speedup`]).

use crate::base::error::Result;
use crate::geometry::packing::Sphere;
use crate::models::hydration::Hydration;
use crate::scene::LoadedScene;
use crate::stages::pack::scene_method;

/// Random loose packing of equal frictional spheres (Farrell, Martini & Menon, Soft Matter 6, 2925, 2010),
/// the loosest φ a jammed packing reaches.
const RANDOM_LOOSE_PACKING: f64 = 0.55;

/// Resident memory of a run with no particles, MiB.
const BASE_MIB: f64 = 20.0;
/// Bytes per particle of the size sample and the packing (RSA: 212 + 46 measured).
const BYTES_PER_PARTICLE_STATIC: f64 = 300.0;
/// Resident memory of a dynamic packing (compaction, settle): a fixed part, MiB, and bytes per particle,
/// the line through 853 MiB at 10⁵ and 6.4 GiB at 10⁶ PCA particles (`VmHWM`, the default compaction to
/// w/c 0.3, 2-core machine). Below 10⁵ it errs high (about 250 MiB at 4,000 against 60 measured), which
/// only matters for runs that fit anywhere.
const DYNAMIC_BASE_MIB: f64 = 220.0;
const BYTES_PER_PARTICLE_DYNAMIC: f64 = 6_640.0;
/// Bytes per voxel of the hydration stage's finest grid: one for its phase, one for the labels, up to four
/// for the labelling stack.
const BYTES_PER_VOXEL: f64 = 6.0;
/// Compaction wall time at 10,000 PCA particles, serial release build, 2 cores, and the exponent of its
/// growth with N, under the default schedule: 6.4 s at 10⁴, 158 s at 10⁵ and 3,364 s at 10⁶ (to w/c 0.3,
/// an idle machine), a growth as N^1.36 (the steps as N^0.27, their cost as N^1.10); the fit is within
/// 8 % of all three.
const COMPACTION_S_AT_10K: f64 = 6.4;
const COMPACTION_EXPONENT: f64 = 1.36;
/// The same under `shrink_rate = "adaptive-strain"`: 7.7 s at 10⁴ (350 steps of 1.13 × the default's
/// cost, against 330), 104 s at 10⁵ (34 % less than the default's 158 s, measured side by side) and
/// 1,890 s at 10⁶ (the `parallel` build's 1,241 s times its speed-up of 1.52 measured at that N), a growth
/// as N^1.20 (within 15 % of the three).
const STRAIN_S_AT_10K: f64 = 7.7;
const STRAIN_EXPONENT: f64 = 1.20;
/// How much longer convex grains take than spheres of the same sizes: `scenes/shape-speed.toml` (10⁴ PCA
/// particles to w/c 0.4, the default `"cement"` grains), 37.6–39.1 s against 7.8 s of CPU, serial.
pub const GRAIN_FACTOR: f64 = 4.9;
/// How much of the time remains with `hold_from_rest = true`, whose hold takes 2–3 steps instead of the
/// 72–93 that wait for the compression's motion to damp out (among the densest steps), measured
/// 2026-12-22: 0.64–0.70 for 10⁴ PCA particles to w/c 0.3 (three pairs of runs side by side, 9.6–10.7 s
/// against 13.7–16.5 s), 0.77 for 10⁶ under the strain schedule (the same compression, 938–1,057 s, and
/// a hold and export of 13 s against 332 s).
pub const HOLD_FROM_REST_FACTOR: f64 = 0.72;
/// Runs estimated to take longer than this are refused without `--force`, seconds (two days).
const MAX_TIME_S: f64 = 2.0 * 86_400.0;
/// Diameters sampled to estimate the box volume (the sample is deterministic; its mean volume converges).
const PROBE_SAMPLE: usize = 10_000;

/// What a run is estimated to need.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub particles: usize,
    pub memory_mib: f64,
    /// The part of `memory_mib` that is the hydration stage's pore voxels.
    pub voxel_mib: f64,
    /// Packing time of a release build, s (compaction only).
    pub pack_time_s: Option<f64>,
}

/// The estimate for `l` running the stages `only` names (None: every stage it has a table for); None for
/// a packing read from a file.
pub fn estimate(l: &LoadedScene, only: Option<&[&str]>) -> Result<Option<Estimate>> {
    let (method, params) = scene_method(l)?;
    if method.name() == "file" {
        return Ok(None);
    }
    let n = l.mix()?.particles;
    let dynamic = matches!(method.name(), "compaction" | "settle");
    let bytes = if dynamic {
        DYNAMIC_BASE_MIB * 1024.0 * 1024.0 + n as f64 * BYTES_PER_PARTICLE_DYNAMIC
    } else {
        n as f64 * BYTES_PER_PARTICLE_STATIC
    };
    let mut voxel_bytes = 0.0;
    let hydrates = l.has_table("hydration") && only.is_none_or(|o| o.contains(&"hydration"));
    if hydrates {
        // The finest of the pores' and the profiles' grids ([`Hydration::finest_voxel`]).
        let voxel = l
            .typed::<Hydration>("hydration")
            .ok()
            .flatten()
            .map(|h| h.finest_voxel());
        let volume = match params.get("box_um").and_then(toml::Value::as_array) {
            Some(b) => b
                .iter()
                .filter_map(|v| v.as_float().or(v.as_integer().map(|i| i as f64)))
                .product::<f64>(),
            None => {
                let probe = l.psd()?.sample(n.min(PROBE_SAMPLE));
                let mean: f64 = probe
                    .iter()
                    .map(|&d| Sphere::volume_of_diameter(d))
                    .sum::<f64>()
                    / probe.len().max(1) as f64;
                // "jammed" has no target: random loose packing, a lower bound, errs on the large side.
                let phi = if l.jammed() {
                    RANDOM_LOOSE_PACKING
                } else {
                    l.target_fraction()?
                };
                n as f64 * mean / phi
            }
        };
        if let Some(v) = voxel.filter(|v| *v > 0.0) {
            voxel_bytes = volume / v.powi(3) * BYTES_PER_VOXEL;
        }
    }
    let strain = params.get("shrink_rate").and_then(toml::Value::as_str) == Some("adaptive-strain");
    let hold_from_rest = params.get("hold_from_rest").and_then(toml::Value::as_bool) == Some(true);
    let threads = if cfg!(feature = "parallel") {
        rayon::current_num_threads()
    } else {
        1
    };
    let pack_time_s = (method.name() == "compaction").then(|| {
        compaction_time_s(
            n,
            strain,
            l.grain_shape().is_some(),
            hold_from_rest,
            threads,
        )
    });
    Ok(Some(Estimate {
        particles: n,
        memory_mib: BASE_MIB + (bytes + voxel_bytes) / (1024.0 * 1024.0),
        voxel_mib: voxel_bytes / (1024.0 * 1024.0),
        pack_time_s,
    }))
}

/// The estimated wall time of a compaction of `n` particles (s; see the module documentation): under the
/// strain schedule or the default one, of convex grains or spheres, with the hold from rest or the
/// default one, by rapier on `threads` threads (1: the serial build).
pub fn compaction_time_s(
    n: usize,
    strain: bool,
    grains: bool,
    hold_from_rest: bool,
    threads: usize,
) -> f64 {
    let x = n as f64 / 1e4;
    let serial = if strain {
        STRAIN_S_AT_10K * x.powf(STRAIN_EXPONENT)
    } else {
        COMPACTION_S_AT_10K * x.powf(COMPACTION_EXPONENT)
    };
    let serial = if grains {
        serial * GRAIN_FACTOR
    } else {
        serial
    };
    let serial = if hold_from_rest {
        serial * HOLD_FROM_REST_FACTOR
    } else {
        serial
    };
    if threads >= 2 {
        serial / parallel_speedup(n, grains)
    } else {
        serial
    }
}

/// The speed-up of the `parallel` build on the 2-core machine (both threads; the same bytes as serial),
/// measured 2026-12-22 with the runs side by side: 0.98–1.43 (mean 1.15) for 10⁴ spheres, 1.35–1.57
/// (1.45) at 40,000 (the default and the strain schedule, two runs each), 1.52 at 10⁶ (steps 202–218
/// from one checkpoint), 1.47–1.59 for 10⁴ convex grains, whose narrow phase (two thirds of a step)
/// parallelises. Spheres: 1.15 up to 10⁴, 1.5 from 40,000, linear in log N between.
pub fn parallel_speedup(n: usize, grains: bool) -> f64 {
    if grains {
        return 1.5;
    }
    let t = ((n as f64 / 1e4).log10() / 4f64.log10()).clamp(0.0, 1.0);
    1.15 + t * (1.5 - 1.15)
}

/// Memory this machine has available now, MiB (Linux `MemAvailable`; None elsewhere).
pub fn available_mib() -> Option<f64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Whether the pore voxels are at least half of the estimated memory.
fn voxels_dominate(e: &Estimate) -> bool {
    e.voxel_mib.is_nan() || e.voxel_mib >= 0.5 * e.memory_mib
}

/// Why `e` will not fit a machine with `available` MiB free, if it will not.
pub fn refusal(e: &Estimate, available: Option<f64>) -> Option<String> {
    if let Some(free) = available
        && e.memory_mib > free
    {
        let what = if voxels_dominate(e) {
            format!(
                "the pore voxels of the hydration stage ({} particles) need",
                e.particles
            )
        } else {
            format!("{} particles need", e.particles)
        };
        return Some(format!(
            "{what} about {:.0} MiB, and this machine has {free:.0} MiB available",
            e.memory_mib
        ));
    }
    match e.pack_time_s {
        Some(t) if t > MAX_TIME_S => Some(format!(
            "{} particles take about {:.0} hours to compact (release build, 2 cores), more than {:.0}",
            e.particles,
            t / 3600.0,
            MAX_TIME_S / 3600.0
        )),
        _ => None,
    }
}

/// Refuses a run of `l` that will not fit this machine, naming `mix.particles` (or `hydration.voxel_um`
/// when the pore voxels are most of the memory), unless `force`.
pub fn check(l: &LoadedScene, only: Option<&[&str]>, force: bool) -> Result<Option<Estimate>> {
    let Some(e) = estimate(l, only)? else {
        return Ok(None);
    };
    tracing::debug!(
        "estimate: {:.0} MiB peak memory{}",
        e.memory_mib,
        e.pack_time_s
            .map_or(String::new(), |t| format!(", about {t:.0} s to compact"))
    );
    match refusal(&e, available_mib()) {
        Some(why) if !force && voxels_dominate(&e) => Err(l.value_error(
            "hydration.voxel_um",
            format!(
                "{why}: use a coarser voxel (voxel_um, pore_voxels_um, profile_spacing_um: the finest sets the memory) or fewer particles, or pass --force to run it anyway"
            ),
        )),
        Some(why) if !force => Err(l.value_error(
            "mix.particles",
            format!("{why}: use fewer particles, or pass --force to run it anyway"),
        )),
        Some(why) => {
            tracing::warn!("{why}; running anyway (--force)");
            Ok(Some(e))
        }
        None => Ok(Some(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stages::load_scene;

    fn with(set: &[&str]) -> LoadedScene {
        let s: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        load_scene(None, &s).unwrap()
    }

    #[test]
    fn fifty_million_particles_are_refused_and_the_quickstart_is_not() {
        let small = estimate(&with(&[]), None).unwrap().unwrap();
        assert!(small.memory_mib < 100.0, "{small:?}");
        assert_eq!(refusal(&small, Some(4096.0)), None);
        let huge = estimate(&with(&["mix.particles=50000000"]), None)
            .unwrap()
            .unwrap();
        assert!(huge.memory_mib > 10_000.0, "{huge:?}");
        let why = refusal(&huge, Some(4096.0)).unwrap();
        assert!(
            why.contains("50000000 particles") && why.contains("MiB"),
            "{why}"
        );
        // A compaction of a million particles fits in memory but is estimated; 50 million take too long.
        let dynamic = with(&["pack.method=compaction", "mix.particles=50000000"]);
        let e = estimate(&dynamic, None).unwrap().unwrap();
        assert!(refusal(&e, Some(1e9)).unwrap().contains("hours to compact"));
        // The hydration's voxels count: 10,000 PCA particles at 0.05 µm voxels are far too many.
        let voxels = with(&["hydration.voxel_um=0.05", "mix.particles=10000"]);
        let e = estimate(&voxels, None).unwrap().unwrap();
        assert!(e.memory_mib > 50_000.0, "{e:?}");
        let e = estimate(&voxels, Some(&["pack"])).unwrap().unwrap();
        assert!(e.memory_mib < 100.0, "{e:?}");
    }

    #[test]
    fn the_compaction_estimate_is_within_20_percent_of_the_measured_runs() {
        // PCA to w/c 0.3, the default compaction, release build, 2 cores (issue 25's table): wall time and
        // peak resident memory (MiB; None where not measured).
        let measured = [
            (10_000, 6.4, None),
            (100_000, 158.0, Some(853.0)),
            (1_000_000, 3364.0, Some(6.4 * 1024.0)),
        ];
        for (n, seconds, mib) in measured {
            let l = with(&[
                "pack.method=compaction",
                &format!("mix.particles={n}"),
                "mix.water_cement=0.3",
            ]);
            let e = estimate(&l, Some(&["pack"])).unwrap().unwrap();
            let t = compaction_time_s(n, false, false, false, 1);
            if !cfg!(feature = "parallel") {
                assert_eq!(e.pack_time_s, Some(t));
            }
            assert!(
                (t / seconds - 1.0).abs() < 0.2,
                "{n}: {t} s against {seconds} s"
            );
            if let Some(m) = mib {
                assert!(
                    (e.memory_mib / m - 1.0).abs() < 0.2,
                    "{n}: {} MiB against {m}",
                    e.memory_mib
                );
            }
        }
        // The 1–100 µm law at 820,000 particles (scenes/pca-full-range-4dmax.toml): 4,731 MiB measured, its
        // time not measured on a free machine.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenes/pca-full-range-4dmax.toml");
        let full = crate::scene::read(Some(&path), &[]).unwrap();
        let e = estimate(&full, Some(&["pack"])).unwrap().unwrap();
        assert!(
            (e.memory_mib / 4731.0 - 1.0).abs() < 0.2,
            "{} MiB",
            e.memory_mib
        );
    }

    #[test]
    fn the_strain_schedule_the_parallel_build_and_grains_are_estimated_within_20_percent() {
        // (particles, strain schedule, grains, hold from rest, threads, measured wall time s): the
        // strain schedule serial at 10⁴ and 10⁵ (the module's T₀ and the default's 158 s less 34 %), the
        // parallel build at 10⁶ (1,241 s, 2026-12-22, the same bytes as the serial run; 951 and 937 s with the
        // hold from rest), convex grains serial (37.6–39.1 s CPU) and parallel (25.2 and 29.1 s).
        let measured = [
            (10_000, true, false, false, 1, 7.7),
            (100_000, true, false, false, 1, 104.0),
            (1_000_000, true, false, false, 2, 1241.0),
            (1_000_000, true, false, true, 2, 951.0),
            (10_000, true, true, false, 1, 38.2),
            (10_000, true, true, false, 2, 27.2),
        ];
        for (n, strain, grains, rest, threads, seconds) in measured {
            let t = compaction_time_s(n, strain, grains, rest, threads);
            assert!(
                (t / seconds - 1.0).abs() < 0.2,
                "{n} (strain {strain}, grains {grains}, hold from rest {rest}, {threads} threads): {t} s against {seconds} s"
            );
        }
        // The hold from rest, side by side at 10⁴ (the default schedule, three pairs): 0.64–0.70 of the
        // default hold's time.
        let rest = compaction_time_s(10_000, false, false, true, 1)
            / compaction_time_s(10_000, false, false, false, 1);
        assert!((0.64..=0.77).contains(&rest), "{rest}");
        // At 40,000 spheres the parallel build took 53.0 and 66.7 s against the serial 83.4 and 94.3 s
        // (side by side on a slow day: the ratio is what carries over).
        let ratio = compaction_time_s(40_000, false, false, false, 1)
            / compaction_time_s(40_000, false, false, false, 2);
        assert!((1.35..=1.57).contains(&ratio), "{ratio}");
        // The scene key picks the model: a million under the strain schedule is estimated at a third of
        // the default's time.
        let l = with(&[
            "pack.method=compaction",
            "mix.particles=1000000",
            "pack.shrink_rate=\"adaptive-strain\"",
        ]);
        let e = estimate(&l, Some(&["pack"])).unwrap().unwrap();
        let default = compaction_time_s(1_000_000, false, false, false, 1);
        assert!(e.pack_time_s.unwrap() < 0.6 * default, "{e:?}");
        // And the hold from rest shortens it.
        let l = with(&[
            "pack.method=compaction",
            "mix.particles=1000000",
            "pack.shrink_rate=\"adaptive-strain\"",
            "pack.hold_from_rest=true",
        ]);
        let rest = estimate(&l, Some(&["pack"])).unwrap().unwrap();
        assert!(
            (rest.pack_time_s.unwrap() / e.pack_time_s.unwrap() - HOLD_FROM_REST_FACTOR).abs()
                < 1e-12,
            "{rest:?} {e:?}"
        );
    }
}
