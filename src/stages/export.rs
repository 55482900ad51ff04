//! The export stage, `[export]`: the packing in the formats of the tools users already have, written by
//! every run that packs when the scene has the table, and by `spacepack export RUN_DIR` on a finished run.
//!
//! * `"lammps-dump"`: `packing.dump`, a LAMMPS text dump for OVITO and LAMMPS's `read_dump`
//!   ([`crate::geometry::lammps`]; `type` = 1 + the size fraction of `fractions_um`).
//! * `"vcctl"`: `packing.img` and `packing.pimg`, the VCCTL/CEMHYD3D phase and particle images at voxel
//!   edge `vcctl_voxel_um` ([`crate::models::vcctl`]); the manifest reports the voxel solid fraction against
//!   the exact φ. Convex grains are voxelised exactly by their face planes ([`crate::models::vcctl`]);
//!   the dump carries their orientations ([`crate::geometry::lammps`]).
//!
//! Lengths in µm.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{RunContext, Stage, to_table};
use crate::base::error::{Error, Result};
use crate::base::io::{ensure_dir, write_json_atomic};
use crate::geometry::interface::Grain;
use crate::geometry::lammps;
use crate::geometry::packing::{Packing, read_packing};
use crate::models::psd::check_edges;
use crate::models::stereology::doubling_fractions;
use crate::models::vcctl;
use crate::scene::LoadedScene;

/// The most layers of inert aggregate after x = max (VCCTL's images are at most 400 voxels across).
pub const MAX_AGGREGATE_VOXELS: usize = 400;

/// A format of `export.formats`.
#[derive(
    Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, clap::ValueEnum, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum ExportFormat {
    /// `packing.dump`, a LAMMPS text dump.
    LammpsDump,
    /// `packing.img` and `packing.pimg`, VCCTL/CEMHYD3D microstructure images.
    Vcctl,
}

/// The `[export]` table.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExportTable {
    /// What to write (default both).
    #[serde(default = "all_formats")]
    pub formats: Vec<ExportFormat>,
    /// VCCTL voxel edge, µm (default 1, VCCTL's usual resolution; a multiple of 0.01, which its header keeps).
    #[serde(default = "one_um")]
    pub vcctl_voxel_um: f64,
    /// VCCTL phase id of the spheres, 1–38 (default 1, C3S; 13 for inert aggregate grains).
    #[serde(default = "c3s")]
    pub vcctl_phase: u8,
    /// Layers of inert aggregate (phase 13) appended after x = max: the interface walls (default 1).
    #[serde(default = "one_layer")]
    pub vcctl_aggregate_voxels: usize,
    /// The order of the voxel lines: "x-slowest" (default, VCCTL's readers since 2025-08) or "x-fastest"
    /// (older VCCTL and CEMHYD3D readers).
    #[serde(default)]
    pub vcctl_order: vcctl::VoxelOrder,
    /// Size-fraction edges for the dump's atom types (diameters, µm, increasing; default: doubling from
    /// the smallest diameter of the packing to the largest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fractions_um: Option<Vec<f64>>,
}

fn all_formats() -> Vec<ExportFormat> {
    vec![ExportFormat::LammpsDump, ExportFormat::Vcctl]
}

fn one_um() -> f64 {
    1.0
}

fn c3s() -> u8 {
    vcctl::C3S
}

fn one_layer() -> usize {
    1
}

/// Why `v` is not a VCCTL voxel edge (µm), if it is not one.
pub fn voxel_edge_problem(v: f64) -> Option<String> {
    let hundredths = v * 100.0;
    if !(v.is_finite() && v > 0.0) || (hundredths - hundredths.round()).abs() > 1e-6 {
        Some(format!(
            "{v}: the voxel edge must be > 0 µm and a multiple of 0.01 µm (the image header states it as \
             Image_Resolution with two decimals), e.g. 1, 0.5 or 0.25"
        ))
    } else {
        None
    }
}

impl ExportTable {
    /// The first key whose value is not allowed, with why.
    pub fn problem(&self) -> Option<(&'static str, String)> {
        if self.formats.is_empty() {
            return Some((
                "formats",
                "is empty: list one or more of \"lammps-dump\", \"vcctl\"".into(),
            ));
        }
        if let Some(m) = voxel_edge_problem(self.vcctl_voxel_um) {
            return Some(("vcctl_voxel_um", m));
        }
        if !(1..=vcctl::MAX_SOLID_PHASE).contains(&self.vcctl_phase) {
            return Some((
                "vcctl_phase",
                format!(
                    "{}: a VCCTL solid phase id is 1–{} (1 C3S, 13 inert aggregate)",
                    self.vcctl_phase,
                    vcctl::MAX_SOLID_PHASE
                ),
            ));
        }
        if self.vcctl_aggregate_voxels > MAX_AGGREGATE_VOXELS {
            return Some((
                "vcctl_aggregate_voxels",
                format!(
                    "{}: at most {MAX_AGGREGATE_VOXELS} layers of aggregate (VCCTL takes at most 400 voxels along an edge)",
                    self.vcctl_aggregate_voxels
                ),
            ));
        }
        if let Some(Err(m)) = self.fractions_um.as_ref().map(|e| check_edges(e, 2)) {
            return Some(("fractions_um", m));
        }
        None
    }

    fn params(&self) -> vcctl::Params {
        vcctl::Params {
            voxel_um: self.vcctl_voxel_um,
            phase: self.vcctl_phase,
            aggregate_voxels: self.vcctl_aggregate_voxels,
            order: self.vcctl_order,
            grain: None,
        }
    }
}

/// Writes the formats of `table` into `out`; returns what was written for the manifest. A voxel edge that
/// gives fewer than 10 voxels along an edge is returned as its message (the caller names the key or file).
pub fn write(
    packing: &Packing,
    table: &ExportTable,
    grain: Option<Grain>,
    out: &Path,
) -> Result<std::result::Result<Value, String>> {
    let mut results = serde_json::Map::new();
    let mut files = Vec::new();
    for format in &table.formats {
        match format {
            ExportFormat::LammpsDump => {
                let edges = table.fractions_um.clone().unwrap_or_else(|| {
                    let d = packing.spheres.iter().map(|s| 2.0 * s.radius);
                    let (lo, hi) =
                        d.fold((f64::INFINITY, 0.0f64), |(a, b), d| (a.min(d), b.max(d)));
                    doubling_fractions(lo, hi)
                });
                lammps::write_dump(&out.join("packing.dump"), packing, &edges)?;
                files.push("packing.dump");
                results.insert(
                    "lammps_dump".into(),
                    json!({
                        "atoms": packing.spheres.len(),
                        "types": lammps::atom_type(f64::INFINITY, &edges),
                        "fractions_um": edges,
                    }),
                );
            }
            ExportFormat::Vcctl => {
                let params = vcctl::Params {
                    grain,
                    ..table.params()
                };
                let image = match vcctl::voxelize(packing, &params) {
                    Ok(image) => image,
                    Err(message) => return Ok(Err(message)),
                };
                if image.size.iter().any(|&n| n > vcctl::VCCTL_MAX_SIZE) {
                    tracing::warn!(
                        "the VCCTL image has {:?} voxels; VCCTL's programs take at most {} along an edge (MAXSIZE in vcctl.h)",
                        image.size,
                        vcctl::VCCTL_MAX_SIZE
                    );
                }
                vcctl::write_img(&out.join("packing.img"), &image)?;
                vcctl::write_pimg(&out.join("packing.pimg"), &image)?;
                files.extend(["packing.img", "packing.pimg"]);
                let summary = image.summary(packing, grain.as_ref());
                tracing::info!(
                    "VCCTL image {:?} voxels of {} µm: voxel solid fraction {:.4} against the exact φ = {:.4}",
                    summary.voxels,
                    summary.voxel_um,
                    summary.voxel_solid_fraction,
                    summary.volume_fraction
                );
                results.insert("vcctl".into(), json!(summary));
            }
        }
    }
    results.insert("files".into(), json!(files));
    Ok(Ok(Value::Object(results)))
}

/// The export stage.
pub struct ExportStage;

impl Stage for ExportStage {
    fn name(&self) -> &'static str {
        "export"
    }

    fn outputs(&self) -> &'static [&'static str] {
        &["packing.dump", "packing.img", "packing.pimg"]
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<ExportTable>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let t: ExportTable = l.parse_as("export", table)?;
        if let Some((key, message)) = t.problem() {
            return Err(l.value_error(&format!("export.{key}"), message));
        }
        Ok(to_table(&t))
    }

    fn run(&self, ctx: &mut RunContext) -> Result<Value> {
        let t: ExportTable = ctx.scene.typed("export")?.expect("runs only with [export]");
        let grain = ctx
            .scene
            .grain_radius()
            .map(|r| Grain::of(ctx.packing(), r));
        write(ctx.packing(), &t, grain, &ctx.out)?
            .map_err(|m| ctx.scene.value_error("export.vcctl_voxel_um", m))
    }
}

/// `spacepack export RUN_DIR`: writes the formats of `table` from a finished run's `packing.csv` (its box
/// from the `packing.json` beside it) into `out`, by default the run folder itself; returns what was
/// written. Into the run folder of a finished run (`manifest.json` with status `ok`), the files join its
/// record: `results.export` and `files` of the manifest, so that the folder stays one run's account of
/// itself (a later run into it removes them with the export stage's other outputs).
pub fn export_run(run_dir: &Path, table: &ExportTable, out: Option<&Path>) -> Result<Value> {
    let csv = run_dir.join("packing.csv");
    let not_a_run = |why: &str| Error::InputFile {
        file: run_dir.to_path_buf(),
        message: format!(
            "{why}: `spacepack export` reads a finished run's output folder (the --out of `spacepack run` \
             or `spacepack pack`, holding packing.csv and packing.json)"
        ),
    };
    if !run_dir.is_dir() {
        return Err(not_a_run("no such folder"));
    }
    if !csv.is_file() || !run_dir.join("packing.json").is_file() {
        return Err(not_a_run("no packing.csv and packing.json in it"));
    }
    let packing = read_packing(&csv, None)?;
    let out = out.unwrap_or(run_dir);
    ensure_dir(out)?;
    // Around a grain, the run's manifest records it (`results.pack.grain`; centred in the box).
    let path = run_dir.join("manifest.json");
    let recorded: Option<Value> = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let grain = recorded
        .as_ref()
        .and_then(|m| m["results"]["pack"]["grain"]["radius_um"].as_f64())
        .map(|r| Grain::of(&packing, r));
    let results = write(&packing, table, grain, out)?.map_err(|message| Error::InputFile {
        file: csv.clone(),
        message: format!("--vcctl-voxel-um: {message}"),
    })?;
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same(out, run_dir) && path.is_file() {
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let mut manifest: Value = serde_json::from_str(&text).map_err(|e| Error::InputFile {
            file: path.clone(),
            message: format!("not a spacepack manifest: {e}"),
        })?;
        if manifest["status"] == "ok" {
            manifest["results"]["export"] = results.clone();
            let mut files: Vec<String> = manifest["files"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|f| f.as_str().map(String::from))
                .chain(
                    results["files"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .filter_map(|f| f.as_str().map(String::from)),
                )
                .collect();
            files.sort();
            files.dedup();
            manifest["files"] = json!(files);
            write_json_atomic(&path, &manifest)?;
        }
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_refuses_what_the_formats_cannot_hold() {
        // The defaults of an empty [export] table.
        let ok: ExportTable = toml::from_str("").unwrap();
        assert_eq!(ok.formats, [ExportFormat::LammpsDump, ExportFormat::Vcctl]);
        assert_eq!(
            (ok.vcctl_voxel_um, ok.vcctl_phase, ok.vcctl_aggregate_voxels),
            (1.0, 1, 1)
        );
        assert_eq!(ok.problem(), None);
        let cases = [
            (
                ExportTable {
                    formats: vec![],
                    ..ok.clone()
                },
                "formats",
            ),
            (
                ExportTable {
                    vcctl_voxel_um: 0.333,
                    ..ok.clone()
                },
                "vcctl_voxel_um",
            ),
            (
                ExportTable {
                    vcctl_voxel_um: -1.0,
                    ..ok.clone()
                },
                "vcctl_voxel_um",
            ),
            (
                ExportTable {
                    vcctl_phase: 0,
                    ..ok.clone()
                },
                "vcctl_phase",
            ),
            (
                ExportTable {
                    vcctl_phase: 39,
                    ..ok.clone()
                },
                "vcctl_phase",
            ),
            (
                ExportTable {
                    fractions_um: Some(vec![4.0, 2.0]),
                    ..ok.clone()
                },
                "fractions_um",
            ),
        ];
        for (t, key) in cases {
            assert_eq!(t.problem().map(|p| p.0), Some(key));
        }
        assert_eq!(voxel_edge_problem(0.25), None);
        assert_eq!(voxel_edge_problem(0.07), None);
    }
}
