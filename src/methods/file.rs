//! A packing read from a file, `pack.method = "file"`: our own `packing.csv` (with its `packing.json`
//! beside it for the box) or a plain `x,y,z,r` CSV of another tool, with the box given by `box_min_um` and
//! `box_max_um` (see [`crate::geometry::packing::read_packing`]); a LAMMPS/LIGGGHTS text dump, box from its
//! BOX BOUNDS ([`crate::geometry::lammps`]); or packing-generation's binary `.xyzd`, box from the
//! `packing.nfo` beside it or from `box_min_um` / `box_max_um` ([`crate::geometry::xyzd`]). The format is
//! `pack.format` ("csv", "lammps-dump", "xyzd"), or when absent the file's extension: `.dump`,
//! `.lammpstrj` and `.liggghts` are dumps, `.xyzd` packing-generation, anything else CSV; the resolved
//! scene states it. `pack.length_unit_um` (default 1) converts the file's lengths to µm. N and φ come from the file, so the scene has no `[mix]`; the paste's water is the box
//! volume the particles leave, w/c = (1 − φ)/φ · ρw/ρc. Around a grain (`[interface] shape = "sphere"`) the
//! grain sits at the centre of the file's box, which must keep 3 d_max from it, and no sphere may reach into it.
//!
//! A CSV with the columns `shape,qw,qx,qy,qz` is a packing of convex grains, read with its shape library
//! (`shapes.json` beside it, or the file its `packing.json` names; checks in
//! [`crate::geometry::packing`]); `length_unit_um` scales the centres and equivalent radii, the library
//! being in units of the equivalent-volume diameter. Around a grain it is the equivalent spheres that are
//! checked against it, not the grains' vertices (a vertex beyond its equivalent sphere is not tested).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Map;

use super::{Method, Packed, refuse_unknown, to_table};
use crate::base::error::{Error, Result};
use crate::geometry::packing::{self, Packing};
use crate::geometry::{lammps, xyzd};
use crate::scene::{LoadedScene, MixUse};

/// The formats `method = "file"` reads.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FileFormat {
    /// `id,x,y,z,r` CSV (`packing.csv`, or columns x, y, z, r of another tool).
    Csv,
    /// A LAMMPS or LIGGGHTS text dump.
    LammpsDump,
    /// packing-generation's binary `packing.xyzd`.
    Xyzd,
}

impl FileFormat {
    /// The format a file's extension implies.
    pub fn of_path(path: &Path) -> FileFormat {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "dump" | "lammpstrj" | "liggghts" => FileFormat::LammpsDump,
            "xyzd" => FileFormat::Xyzd,
            _ => FileFormat::Csv,
        }
    }
}

/// The `[pack]` keys of `method = "file"`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct FileParams {
    /// The packing file (relative paths are relative to the scene file).
    pub file: PathBuf,
    /// Its format (default: from the extension, see [`FileFormat::of_path`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<FileFormat>,
    /// The box when no packing.json is beside the CSV (µm): its lower corner…
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_min_um: Option<[f64; 3]>,
    /// …and its upper corner.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_max_um: Option<[f64; 3]>,
    /// How many µm one length unit of the file is (default 1; 1e6 for a LIGGGHTS run in SI metres, 1000
    /// for millimetres). Everything read from the file is scaled by it; the box keys are µm.
    #[serde(default = "one_um")]
    pub length_unit_um: f64,
}

fn one_um() -> f64 {
    1.0
}

impl FileParams {
    fn read(table: &toml::Table, l: &LoadedScene) -> Result<FileParams> {
        refuse_unknown(&FromFile, table, l)?;
        if !table.contains_key("file") {
            return Err(l.value_error(
                "pack.file",
                "pack.method = \"file\" needs file = \"path/packing.csv\"",
            ));
        }
        let mut p: FileParams = l.parse_as("pack", table)?;
        p.file = l.resolve(&p.file);
        p.format = Some(p.format.unwrap_or_else(|| FileFormat::of_path(&p.file)));
        if !(p.length_unit_um.is_finite() && p.length_unit_um > 0.0) {
            return Err(l.value_error(
                "pack.length_unit_um",
                format!(
                    "{}: the µm in one length unit of the file must be finite and > 0 (1e6 for metres)",
                    p.length_unit_um
                ),
            ));
        }
        Ok(p)
    }

    fn packing(&self) -> Result<Packing> {
        let u = self.length_unit_um;
        // The scene's box (µm) in the file's units.
        let bounds = self
            .box_min_um
            .zip(self.box_max_um)
            .map(|(lo, hi)| (lo.map(|v| v / u), hi.map(|v| v / u)));
        let mut p = match self
            .format
            .unwrap_or_else(|| FileFormat::of_path(&self.file))
        {
            FileFormat::Csv => packing::read_packing(&self.file, bounds)?,
            FileFormat::LammpsDump => lammps::read_dump(&self.file)?,
            FileFormat::Xyzd => xyzd::read_xyzd(&self.file, bounds)?,
        };
        if u != 1.0 {
            p.box_min = p.box_min.map(|v| v * u);
            p.box_max = p.box_max.map(|v| v * u);
            for s in &mut p.spheres {
                s.center = s.center.map(|v| v * u);
                s.radius *= u;
            }
        }
        Ok(p)
    }
}

/// `pack.method = "file"`.
pub struct FromFile;

impl Method for FromFile {
    fn name(&self) -> &'static str {
        "file"
    }

    fn mix(&self) -> MixUse {
        MixUse::Nothing
    }

    fn keys(&self) -> Vec<&'static str> {
        vec![
            "file",
            "format",
            "box_min_um",
            "box_max_um",
            "length_unit_um",
        ]
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<FileParams>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let p = FileParams::read(table, l)?;
        if p.box_min_um.is_some() != p.box_max_um.is_some() {
            return Err(l.value_error(
                "pack.box_min_um",
                "give both pack.box_min_um and pack.box_max_um, or neither",
            ));
        }
        if p.format == Some(FileFormat::LammpsDump) && p.box_min_um.is_some() {
            return Err(l.value_error(
                "pack.box_min_um",
                "a LAMMPS dump states its box (ITEM: BOX BOUNDS): remove pack.box_min_um and pack.box_max_um",
            ));
        }
        Ok(to_table(&p))
    }

    fn diameters(&self, table: &toml::Table, l: &LoadedScene) -> Result<Option<Vec<f64>>> {
        let p = FileParams::read(table, l)?.packing()?;
        Ok(Some(p.spheres.iter().map(|s| 2.0 * s.radius).collect()))
    }

    fn pack(&self, table: &toml::Table, l: &LoadedScene, _out: &Path) -> Result<Packed> {
        let p = FileParams::read(table, l)?;
        let packing = p.packing()?;
        check_grain(&packing, l, &p.file)?;
        Ok(Packed {
            packing,
            results: Map::new(),
        })
    }
}

/// With `[interface] shape = "sphere"`: the grain at the centre of the file's box must fit it with the
/// clearance [`LoadedScene::grain`] asks, and no sphere may reach into it by more than
/// [`packing::WALL_TOLERANCE_REL`] of its radius (the tolerance of the box walls). The error names the
/// file, the sphere (its id and its place in the file) and `interface.radius_um`.
fn check_grain(packing: &Packing, l: &LoadedScene, file: &Path) -> Result<()> {
    let d_max = packing
        .spheres
        .iter()
        .map(|s| 2.0 * s.radius)
        .fold(0.0, f64::max);
    let Some(grain) = l.grain(packing.box_min, packing.box_max, d_max, None)? else {
        return Ok(());
    };
    for (k, s) in packing.spheres.iter().enumerate() {
        let depth = grain.penetration(s.center, s.radius);
        if depth > packing::WALL_TOLERANCE_REL * s.radius {
            let [x, y, z] = s.center;
            return Err(Error::InputFile {
                file: file.to_path_buf(),
                message: format!(
                    "the file's sphere no. {} (id {}) at ({x}, {y}, {z}) with r = {} µm reaches {depth:.4} µm into the grain of interface.radius_um = {} µm at the box centre {:?}: a packing around a grain must leave it free (allowed: {} r)",
                    k + 1,
                    s.id,
                    s.radius,
                    grain.radius,
                    grain.centre,
                    packing::WALL_TOLERANCE_REL
                ),
            });
        }
    }
    Ok(())
}
