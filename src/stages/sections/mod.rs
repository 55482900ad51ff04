//! The sections stage: `[sections]` of a scene, serial sections parallel to the interface of the packing
//! (see [`crate::models::stereology`] for what is measured and how), written as profiles, an ITZ thickness table,
//! plots and section images.
//!
//! One [`ProfileSpace`] says where every profile against the interface is measured (shared with the
//! hydration stage's phase profiles): between the walls the stage runs [`planar`]; around a grain
//! (`[interface] shape = "sphere"`) it measures radial shells and random sections instead ([`radial`]).
//! Packings of convex grains are sectioned between the walls, exactly, by the same stereology; around a
//! grain they are refused when the scene is checked (naming `interface.shape`: the radial shells need each
//! particle's volume inside spherical shells, which exists for spheres only).
//!
//! Outputs (µm): `profile.csv` (one row per section distance), `profile_fractions.csv` (one row per
//! distance and size fraction), `itz_thickness.csv`, `itz_peaks.csv` (each normalised profile's peak short of the bulk: [`Profile::peaks`]), `bulk_homogeneity.csv` (below), the plots `profile_*.png`/`.svg`, and for each
//! `image_at_um` distance d a `section_<d>um.png` and (when `thin_section_um` > 0) a
//! `thin_section_<d>um.png`. The columns are documented in the guide ("Sections and the ITZ").
//!
//! **Is the bulk a bulk?** `manifest.json` has `results.sections.bulk_homogeneity`
//! ([`crate::models::stereology::bulk_homogeneity`]): the bulk region split at the middle of
//! [bulk_from_um, L/2], the slab V_V and S_V of its outer and inner halves, their difference against its
//! standard error under a homogeneous bulk (each half's rows a correlated series worth width / ℓ
//! independent samples, ℓ the mean diameter weighted by volume for V_V, Σd⁴/Σd³, and by surface for S_V,
//! Σd³/Σd², the rows' variance corrected for the bias of a short correlated series), and the verdict `homogeneous` or `not
//! homogeneous` (a difference beyond both `itz_tolerance` and two standard errors), `too narrow` (no half
//! wider than ℓ) or `too few rows`. A bulk that is not one is also a
//! warning on stderr: the normalised profiles divide by it. The same numbers per quantity are in
//! `bulk_homogeneity.csv` (`quantity`, `split_um`, `outer`, `inner`, `relative_difference`,
//! `standard_error`, `differs` = 1 or 0, `verdict`, `correlation_length_um`, `independent_samples`), which `sweep collect` combines over replicates (the
//! mean of `differs` is the share of replicates whose bulk is not one; `verdict` is counted per value).

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

pub mod planar;
pub mod radial;

use super::{PlotSpec, RunContext, Stage, defaults_of, to_table};
use crate::base::error::Result;
use crate::base::io::{cell, write_atomic};
use crate::geometry::interface::{Axis, Grain, Interface, Specimen, Walls};
use crate::geometry::packing::Packing;
use crate::models::psd::check_edges;
use crate::models::stereology::{self, Settings};
use crate::scene::LoadedScene;
use crate::scene::quality::{Presets, V, knob};

/// How many largest diameters the sections' window must span across the axis for a section to meet a
/// fair sample of the particles (warned below it).
pub const MIN_WINDOW_D_MAX: f64 = 2.0;

/// `[sections]`. Keys left out take the documented defaults; those that depend on the packing are
/// resolved when the stage runs and recorded in manifest.json.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SectionsTable {
    /// The axis normal to the two interfaces (box walls): "x", "y" or "z" (default "x").
    #[serde(default)]
    pub axis: Axis,
    /// Distance between successive sections, µm (default 0.5; at most 100,000 sections in half the box).
    #[serde(default = "default_spacing")]
    pub spacing_um: f64,
    /// Distance of the first section from the walls, in [0, spacing_um) (default spacing_um / 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_um: Option<f64>,
    /// Distance kept from the four walls parallel to the axis, µm (default: the largest sphere radius).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub side_margin_um: Option<f64>,
    /// Sections at least this far from the interfaces are the bulk, µm (default L/4: the central half of
    /// the box along the axis).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_from_um: Option<f64>,
    /// Size-fraction edges (diameters, µm, increasing; default: doubling from the smallest diameter of the
    /// packing up to the largest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fractions_um: Option<Vec<f64>>,
    /// ITZ thickness: the normalised profile stays within ±this of 1 (default 0.05).
    #[serde(default = "default_tolerance")]
    pub itz_tolerance: f64,
    /// ITZ thickness and the normalised plot use the profile pooled over a moving window of this many µm
    /// (default 5; 0: single sections).
    #[serde(default = "default_smoothing")]
    pub itz_smoothing_um: f64,
    /// `itz_peaks.csv` finds each peak on the profile pooled over a moving window of this many µm
    /// (default 1: an overshoot a few µm wide, as the seed's Fig. 9, survives it; 0: single sections).
    #[serde(default = "default_peak_smoothing")]
    pub peak_smoothing_um: f64,
    /// Point counting: points per side of the square grid on each section, 1–4000 (default 20: 400 points).
    #[serde(default = "default_points")]
    pub points_per_side: usize,
    /// Line intercepts: test lines per in-plane direction on each section, 1–4000 (default 10).
    #[serde(default = "default_lines")]
    pub lines_per_direction: usize,
    /// Distances (µm from the first wall) of the section images (default: the smallest sphere diameter,
    /// and the box centre).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_at_um: Option<Vec<f64>>,
    /// Image pixels across the longer side of the box cross-section (default 1000).
    #[serde(default = "default_px")]
    pub image_px: u32,
    /// Colour the particles of section images by size fraction (default true; false: dark grey).
    #[serde(default = "default_true")]
    pub colour_by_fraction: bool,
    /// Thickness of the thin-section projections beside each section image, µm (default 10; 0: none).
    #[serde(default = "default_thin")]
    pub thin_section_um: f64,
    /// Around a grain (`[interface] shape = "sphere"`): isotropic uniform random planes drawn through the
    /// box (default 500); not used with the walls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_planes: Option<usize>,
}

fn default_spacing() -> f64 {
    0.5
}
fn default_tolerance() -> f64 {
    0.05
}
fn default_smoothing() -> f64 {
    5.0
}
fn default_peak_smoothing() -> f64 {
    1.0
}
fn default_points() -> usize {
    20
}
fn default_lines() -> usize {
    10
}
fn default_px() -> u32 {
    1000
}
fn default_true() -> bool {
    true
}
fn default_thin() -> f64 {
    10.0
}

/// The most sections the stage cuts (a spacing finer than the box's half length over this is refused).
pub const MAX_SECTIONS: f64 = 100_000.0;
/// The most test points per side and test lines per direction on a section.
pub const MAX_TEST_GRID: usize = 4000;

fn finite_at_least(l: &LoadedScene, key: &str, v: f64, min: f64, strict: bool) -> Result<()> {
    let ok = v.is_finite() && if strict { v > min } else { v >= min };
    if ok {
        Ok(())
    } else {
        let rel = if strict { ">" } else { "≥" };
        Err(l.value_error(key, format!("must be a finite number {rel} {min}, got {v}")))
    }
}

impl SectionsTable {
    /// Checks what can be checked without the packing (the rest is checked when the stage runs).
    pub fn validate(&self, l: &LoadedScene) -> Result<()> {
        finite_at_least(l, "sections.spacing_um", self.spacing_um, 0.0, true)?;
        if let Some(o) = self.offset_um
            && !(o >= 0.0 && o < self.spacing_um)
        {
            return Err(l.value_error(
                "sections.offset_um",
                format!("must lie in [0, spacing_um = {}), got {o}", self.spacing_um),
            ));
        }
        if let Some(m) = self.side_margin_um {
            finite_at_least(l, "sections.side_margin_um", m, 0.0, false)?;
        }
        if let Some(b) = self.bulk_from_um {
            finite_at_least(l, "sections.bulk_from_um", b, 0.0, false)?;
        }
        if let Some(e) = &self.fractions_um {
            check_edges(e, 2).map_err(|m| l.value_error("sections.fractions_um", m))?;
        }
        if !(self.itz_tolerance > 0.0 && self.itz_tolerance < 1.0) {
            return Err(l.value_error(
                "sections.itz_tolerance",
                format!("must lie in (0, 1), got {}", self.itz_tolerance),
            ));
        }
        finite_at_least(
            l,
            "sections.itz_smoothing_um",
            self.itz_smoothing_um,
            0.0,
            false,
        )?;
        finite_at_least(
            l,
            "sections.peak_smoothing_um",
            self.peak_smoothing_um,
            0.0,
            false,
        )?;
        for (k, n) in [
            ("points_per_side", self.points_per_side),
            ("lines_per_direction", self.lines_per_direction),
        ] {
            if !(1..=MAX_TEST_GRID).contains(&n) {
                return Err(l.value_error(
                    &format!("sections.{k}"),
                    format!("must lie in 1..={MAX_TEST_GRID}, got {n}"),
                ));
            }
        }
        for (i, d) in self.image_at_um.iter().flatten().enumerate() {
            finite_at_least(l, &format!("sections.image_at_um[{i}]"), *d, 0.0, false)?;
        }
        if !(16..=8000).contains(&self.image_px) {
            return Err(l.value_error(
                "sections.image_px",
                format!("must lie in 16..=8000, got {}", self.image_px),
            ));
        }
        finite_at_least(
            l,
            "sections.thin_section_um",
            self.thin_section_um,
            0.0,
            false,
        )?;
        if let (Some(_), Some(shape)) = (l.grain_radius(), l.grain_shape()) {
            return Err(l.value_error(
                "interface.shape",
                format!(
                    "[sections] around a grain ([interface] shape = \"sphere\") cannot run with [shape] kind = \"{}\": \
                     its radial shells need the volume of each particle inside spherical shells, exact for spheres \
                     but not built for polyhedra; give [interface] shape = \"walls\" (exact polygon sections \
                     between the walls), or remove [shape] (or give kind = \"sphere\")",
                    shape.kind.name()
                ),
            ));
        }
        match (l.grain_radius(), self.random_planes) {
            (Some(_), Some(0)) => Err(l.value_error(
                "sections.random_planes",
                "must be at least 1 around a grain ([interface] shape = \"sphere\"): the random sections measure the apparent ITZ",
            )),
            (None, Some(_)) => Err(l.value_error(
                "sections.random_planes",
                "is only used around a grain ([interface] shape = \"sphere\"); the walls are sectioned in parallel planes",
            )),
            _ => Ok(()),
        }
    }

    /// The settings for `packing`, defaults resolved, checked against the packing (errors name the key).
    pub fn settings(&self, l: &LoadedScene, packing: &Packing) -> Result<Settings> {
        let axis = self.axis.index();
        let (r_min, r_max) = radius_range(packing);
        let length = packing.box_max[axis] - packing.box_min[axis];
        // The sections fill half the box along the axis (the other half is its mirror).
        let planes = 0.5 * length / self.spacing_um;
        if planes > MAX_SECTIONS {
            return Err(l.value_error(
                "sections.spacing_um",
                format!(
                    "{} µm gives {planes:.0} sections in half the box ({:.3} µm): at most {MAX_SECTIONS} are allowed, so at least {:.3e} µm",
                    self.spacing_um,
                    0.5 * length,
                    0.5 * length / MAX_SECTIONS
                ),
            ));
        }
        if self.offset_um.is_none() && 0.5 * self.spacing_um > 0.5 * length {
            return Err(l.value_error(
                "sections.spacing_um",
                format!(
                    "{} µm is larger than the box along the axis ({length:.3} µm): the first section, at spacing_um / 2, would lie outside",
                    self.spacing_um
                ),
            ));
        }
        let settings = Settings {
            axis,
            spacing_um: self.spacing_um,
            offset_um: self.offset_um.unwrap_or(0.5 * self.spacing_um),
            side_margin_um: self.side_margin_um.unwrap_or(r_max),
            bulk_from_um: self
                .bulk_from_um
                .unwrap_or_else(|| Walls::of(packing, axis).default_bulk_from()),
            fractions_um: self
                .fractions_um
                .clone()
                .unwrap_or_else(|| stereology::doubling_fractions(2.0 * r_min, 2.0 * r_max)),
            points_per_side: self.points_per_side,
            lines_per_direction: self.lines_per_direction,
            seed: l.seed(),
        };
        settings
            .check(packing)
            .map_err(|(key, message)| l.value_error(key, message))?;
        for (i, d) in self.image_distances(packing).iter().enumerate() {
            if *d > length {
                return Err(l.value_error(
                    &format!("sections.image_at_um[{i}]"),
                    format!("{d} µm lies outside the box (length {length} µm along the axis)"),
                ));
            }
        }
        Ok(settings)
    }

    /// The image distances, defaults resolved.
    pub fn image_distances(&self, packing: &Packing) -> Vec<f64> {
        self.image_at_um.clone().unwrap_or_else(|| {
            let axis = self.axis.index();
            let half = 0.5 * (packing.box_max[axis] - packing.box_min[axis]);
            vec![2.0 * radius_range(packing).0, half]
        })
    }
}

/// Where a scene's profiles against its interface are measured, by the sections stage's rules (those of
/// `[sections]`, or its defaults when the scene has none): the interface, the window of the box the
/// profiles see (between walls, the box less `side_margin_um` at the four side faces, as the sections'
/// window; around a grain, the box less the margin at all six), the distance they reach (half the box
/// between walls; around a grain, the clearance to the walls less the margin), where the bulk region
/// begins, and the ITZ definition (tolerance, smoothing). The side faces are walls of their own, with an
/// ITZ of their own: the window keeps them out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileSpace {
    pub interface: Specimen,
    /// The window's [low, high] along x, y, z (µm).
    pub window: [[f64; 2]; 3],
    pub reach_um: f64,
    pub bulk_from_um: f64,
    pub tolerance: f64,
    pub smoothing_um: f64,
}

/// The [`ProfileSpace`] of `l`'s packing `packing`; errors name the `[sections]` key.
pub fn profile_space(l: &LoadedScene, packing: &Packing) -> Result<ProfileSpace> {
    let table: SectionsTable = match l.typed("sections")? {
        Some(t) => t,
        None => l.parse_as("sections", &toml::Table::new())?,
    };
    let inset = |k: usize, m: f64| [packing.box_min[k] + m, packing.box_max[k] - m];
    let (interface, window, reach_um, bulk_from_um) = match l.grain_radius() {
        Some(r) => {
            let grain = Grain::of(packing, r);
            let s = radial::settings(&table, l, packing, &grain)?;
            let margin = grain.clearance(packing.box_min, packing.box_max) - s.reach_um;
            let window = [0, 1, 2].map(|k| inset(k, margin));
            (Specimen::Grain(grain), window, s.reach_um, s.bulk_from_um)
        }
        None => {
            let axis = table.axis.index();
            let walls = Walls::of(packing, axis);
            let s = table.settings(l, packing)?;
            let window =
                [0, 1, 2].map(|k| inset(k, if k == axis { 0.0 } else { s.side_margin_um }));
            (Specimen::Walls(walls), window, walls.half, s.bulk_from_um)
        }
    };
    Ok(ProfileSpace {
        interface,
        window,
        reach_um,
        bulk_from_um,
        tolerance: table.itz_tolerance,
        smoothing_um: table.itz_smoothing_um,
    })
}

/// Smallest and largest sphere radius (0, 0 for an empty packing).
fn radius_range(p: &Packing) -> (f64, f64) {
    if p.spheres.is_empty() {
        return (0.0, 0.0);
    }
    p.spheres
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), s| {
            (lo.min(s.radius), hi.max(s.radius))
        })
}

const fn profile_plot(quantity: &'static str, y_label: &'static str) -> PlotSpec {
    PlotSpec {
        table: "profile.csv",
        x: "distance_um",
        x_label: DISTANCE,
        quantity,
        y_label,
        filter: None,
        cut_outliers: true,
    }
}

const fn radial_plot(quantity: &'static str, y_label: &'static str) -> PlotSpec {
    PlotSpec {
        table: "radial_profile.csv",
        x: "distance_um",
        x_label: "distance from the grain's surface (µm)",
        quantity,
        y_label,
        filter: None,
        cut_outliers: true,
    }
}

/// The x label of the planar profiles.
const DISTANCE: &str = "distance to the interface (µm)";

/// The profiles `sweep collect` draws (each only where its table is there).
const PLOTS: [PlotSpec; 9] = [
    profile_plot("area_fraction", "volume fraction of cement V_V"),
    profile_plot("area_fraction_norm", "V_V / bulk V_V"),
    profile_plot("mean_free_path_um", "mean free path λ (µm)"),
    profile_plot("bond_capacity", "bond capacity λ⁻³ (µm⁻³)"),
    profile_plot("bond_capacity_norm", "λ⁻³ / bulk λ⁻³"),
    profile_plot(
        "surface_density_ratio",
        "(4/π) L_A / exact slab S_V (1: unbiased)",
    ),
    radial_plot("volume_fraction", "volume fraction of cement V_V"),
    radial_plot("volume_fraction_norm", "V_V / bulk V_V"),
    radial_plot("bond_capacity_norm", "λ⁻³ / bulk λ⁻³"),
];

/// The sections stage.
pub struct SectionsStage;

impl Stage for SectionsStage {
    fn name(&self) -> &'static str {
        "sections"
    }

    fn outputs(&self) -> &'static [&'static str] {
        &[
            "profile.csv",
            "profile_fractions.csv",
            "itz_thickness.csv",
            "itz_peaks.csv",
            "bulk_homogeneity.csv",
            "profile_*.png",
            "profile_*.svg",
            "section_*um.png",
            "thin_section_*um.png",
            "radial_profile.csv",
            "radial_profile_fractions.csv",
            "random_sections.csv",
            "random_sections_profile.csv",
            "radial_profile_*.png",
            "radial_profile_*.svg",
            "random_sections_*.png",
            "random_sections_*.svg",
        ]
    }

    fn presets(&self, _table: &toml::Table, _scene: &LoadedScene) -> Result<Presets> {
        Ok(Presets {
            knobs: vec![
                knob("spacing_um", [V::F(1.0), V::F(0.25), V::F(0.05)]),
                knob("points_per_side", [V::I(10), V::I(40), V::I(80)]),
                knob("lines_per_direction", [V::I(5), V::I(20), V::I(40)]),
                knob("image_px", [V::I(500), V::I(2000), V::I(2000)]),
            ],
            defaults: defaults_of::<SectionsTable>(),
        })
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<SectionsTable>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let mut t: SectionsTable = l.parse_as("sections", table)?;
        t.validate(l)?;
        if l.grain_radius().is_some() {
            t.random_planes = Some(t.random_planes.unwrap_or(radial::DEFAULT_RANDOM_PLANES));
        }
        Ok(to_table(&t))
    }

    fn collected(&self) -> &'static [&'static str] {
        &[
            "profile.csv",
            "profile_fractions.csv",
            "itz_thickness.csv",
            "itz_peaks.csv",
            "bulk_homogeneity.csv",
            "radial_profile.csv",
            "radial_profile_fractions.csv",
        ]
    }

    fn plots(&self) -> &'static [PlotSpec] {
        &PLOTS
    }

    fn run(&self, ctx: &mut RunContext) -> Result<Value> {
        let table: &SectionsTable = &ctx
            .scene
            .typed("sections")?
            .expect("runs only with a [sections] table");
        let packing = ctx.packing();
        match profile_space(ctx.scene, packing)?.interface {
            Specimen::Grain(grain) => radial::run(table, ctx.scene, packing, &grain, &ctx.out),
            Specimen::Walls(_) => planar::run(ctx, table),
        }
    }
}

/// Writes `itz_thickness.csv` (also for the radial quantities around a grain).
pub(super) fn write_itz(
    path: &Path,
    itz: &[stereology::ItzThickness],
    t: &SectionsTable,
    bulk_from_um: f64,
) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "quantity,thickness_um,tolerance,smoothing_um,bulk_value,status,bulk_from_um,thickness_lower_bound_um"
        )?;
        for row in itz {
            let status = if row.thickness_um.is_some() {
                "settled"
            } else {
                "not settled before the bulk region"
            };
            writeln!(
                w,
                "{},{},{},{},{},{status},{bulk_from_um},{}",
                row.quantity,
                cell(row.thickness_um),
                t.itz_tolerance,
                t.itz_smoothing_um,
                cell(row.bulk_value),
                row.thickness_um.unwrap_or(bulk_from_um),
            )?;
        }
        Ok(())
    })
}
