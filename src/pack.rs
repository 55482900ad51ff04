//! The packing stage: sample the mix, make the packing by the scene's method, check it, write it.
//!
//! Outputs (µm): `packing.csv`, `packing.json`, `packing.vtu` (see [`crate::packing`]); `psd.csv`
//! (columns `d_um`, `target_passing`, `sampled_passing`: cumulative mass fraction passing each size); and
//! for RSA `rsa_attempts.csv` (columns `order`, `id`, `d_um`, `attempts`, `volume_fraction`: the positions
//! tried for each sphere in placement order and φ once it was placed).
//!
//! For every method but "file" the box is a cube of edge L = (Σ V_i / φ)^(1/3) from the N sampled diameters
//! and the target φ of `[mix]`; its lower corner is the origin. For "file" the paste's water is the box
//! volume the particles leave, w/c = (1 − φ)/φ · ρw/ρc.

use std::io::Write;
use std::path::Path;

use serde_json::{Value, json};

use crate::contacts::{Diagnostics, diagnose};
use crate::error::Result;
use crate::io::write_atomic;
use crate::packing::{self, Packing, PackingMeta};
use crate::pipeline::{RunContext, Stage};
use crate::progress::Progress;
use crate::psd::{self, PsdReport};
use crate::rsa;
use crate::scene::{LoadedScene, Method, Scene, wc_from_volume_fraction};

/// Gap (relative to the smaller radius) under which two spheres count as touching in the reports.
pub const CONTACT_TOLERANCE_REL: f64 = 0.01;

/// The sampled mix: N diameters and the box they fill at the target volume fraction.
#[derive(Debug, Clone)]
pub struct MixSample {
    /// Diameters in µm, increasing.
    pub diameters: Vec<f64>,
    pub target_fraction: f64,
    pub box_min: [f64; 3],
    pub box_max: [f64; 3],
}

impl MixSample {
    /// Cube edge (µm).
    pub fn edge(&self) -> f64 {
        self.box_max[0] - self.box_min[0]
    }
}

/// Samples `[mix]` from `[cement]`.
pub fn sample_mix(scene: &LoadedScene) -> Result<MixSample> {
    let mix = scene.mix()?;
    let psd = scene.psd()?;
    let diameters = psd.sample(mix.particles);
    let target_fraction = scene.target_fraction()?;
    let solid: f64 = diameters
        .iter()
        .map(|d| std::f64::consts::PI / 6.0 * d.powi(3))
        .sum();
    let edge = (solid / target_fraction).cbrt();
    Ok(MixSample {
        diameters,
        target_fraction,
        box_min: [0.0; 3],
        box_max: [edge; 3],
    })
}

/// The PSD report of a scene: of the sampled mix, or of the packing file's spheres for method "file".
pub fn psd_report(scene: &LoadedScene) -> Result<(PsdReport, Option<MixSample>)> {
    let psd = scene.psd()?;
    let density = scene.scene.cement.density_g_cm3;
    if scene.scene.pack.method == Method::File {
        let p = read_file_packing(scene)?;
        let d: Vec<f64> = p.spheres.iter().map(|s| 2.0 * s.radius).collect();
        return Ok((psd::report(&psd, &d, density), None));
    }
    if scene.scene.pack.method == Method::Settle {
        let d = psd.sample(scene.mix()?.particles);
        return Ok((psd::report(&psd, &d, density), None));
    }
    let mix = sample_mix(scene)?;
    Ok((psd::report(&psd, &mix.diameters, density), Some(mix)))
}

fn read_file_packing(scene: &LoadedScene) -> Result<Packing> {
    let pack = &scene.scene.pack;
    let file = scene.resolve(pack.file.as_ref().expect("validated: file is set"));
    let bounds = pack.box_min_um.zip(pack.box_max_um);
    packing::read_packing(&file, bounds)
}

/// The packing stage.
pub struct PackStage;

impl Stage for PackStage {
    fn name(&self) -> &'static str {
        "pack"
    }

    fn wanted(&self, _scene: &Scene) -> bool {
        true
    }

    fn run(&self, ctx: &mut RunContext) -> Result<Value> {
        let scene = ctx.scene;
        let density = scene.scene.cement.density_g_cm3;
        let mut extra = json!({});
        let packing = match scene.scene.pack.method {
            Method::File => read_file_packing(scene)?,
            Method::Rsa => {
                let (report, mix) = psd_report(scene)?;
                let mix = mix.expect("rsa samples a mix");
                write_psd_csv(&ctx.out.join("psd.csv"), &report)?;
                let max_attempts = scene
                    .scene
                    .pack
                    .max_attempts
                    .unwrap_or(rsa::DEFAULT_MAX_ATTEMPTS);
                let progress = Progress::new("rsa", mix.diameters.len() as u64);
                let result = rsa::pack(
                    &mix.diameters,
                    mix.box_min,
                    mix.box_max,
                    scene.seed(),
                    max_attempts,
                    &progress,
                );
                progress.finish();
                let result = result?;
                write_attempts_csv(&ctx.out.join("rsa_attempts.csv"), &result)?;
                let total: u64 = result.attempts.iter().sum();
                extra = json!({
                    "psd": report,
                    "box_edge_um": mix.edge(),
                    "rsa_attempts_total": total,
                    "rsa_attempts_max": result.attempts.iter().max(),
                    "rsa_attempts_mean": total as f64 / result.attempts.len() as f64,
                });
                result.packing
            }
            Method::Compaction | Method::Settle => {
                let (report, _) = psd_report(scene)?;
                write_psd_csv(&ctx.out.join("psd.csv"), &report)?;
                let run = crate::compaction::run(scene, &ctx.out)?;
                extra = json!({ "psd": report, "dynamics": run.manifest });
                run.packing
            }
        };
        let diagnostics = diagnose(&packing, CONTACT_TOLERANCE_REL);
        write_packing(&ctx.out, &packing, &diagnostics, scene, density)?;
        let mut results = json!({
            "method": scene.scene.pack.method.as_str(),
            "n": packing.spheres.len(),
            "box_min_um": packing.box_min,
            "box_max_um": packing.box_max,
            "water_cement": wc_from_volume_fraction(packing.volume_fraction(), density),
            "diagnostics": diagnostics,
        });
        if let (Value::Object(r), Value::Object(e)) = (&mut results, extra) {
            r.extend(e);
        }
        tracing::info!(
            "packed {} spheres: φ = {:.4}, max overlap {:.2e} of the smaller radius",
            packing.spheres.len(),
            diagnostics.volume_fraction,
            diagnostics.max_overlap_rel
        );
        ctx.packing = Some(packing);
        Ok(results)
    }
}

/// Writes packing.csv, packing.json and packing.vtu into `out`.
pub fn write_packing(
    out: &Path,
    packing: &Packing,
    diagnostics: &Diagnostics,
    scene: &LoadedScene,
    density: f64,
) -> Result<()> {
    let phi = packing.volume_fraction();
    let meta = PackingMeta {
        box_min: packing.box_min,
        box_max: packing.box_max,
        n: packing.spheres.len(),
        volume_fraction: phi,
        max_overlap_rel: diagnostics.max_overlap_rel,
        max_wall_penetration_rel: diagnostics.max_wall_penetration_rel,
        seed: Some(scene.seed()),
        method: scene.scene.pack.method.as_str().to_string(),
        density_g_cm3: Some(density),
        water_cement: Some(wc_from_volume_fraction(phi, density)),
    };
    packing::write_csv(&out.join("packing.csv"), packing)?;
    packing::write_meta(&out.join("packing.json"), &meta)?;
    packing::write_vtu(&out.join("packing.vtu"), packing)
}

/// Writes `psd.csv`.
pub fn write_psd_csv(path: &Path, report: &PsdReport) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "d_um,target_passing,sampled_passing")?;
        for row in &report.rows {
            writeln!(
                w,
                "{},{},{}",
                row.d_um, row.target_passing, row.sampled_passing
            )?;
        }
        Ok(())
    })
}

fn write_attempts_csv(path: &Path, result: &rsa::RsaResult) -> Result<()> {
    let box_volume = result.packing.box_volume();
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
