//! The packing stage, `[pack]`: make the packing by the scene's method ([`crate::methods`]), check it,
//! write it. Without a `[pack]` table the method is "rsa".
//!
//! Outputs (µm): `packing.csv`, `packing.json`, `packing.vtu`, and for a packing of grains `shapes.json`
//! (see [`crate::geometry::packing`]); for the
//! methods that sample `[mix]`, `psd.csv` (columns `d_um`, `target_passing`, `sampled_passing`: cumulative
//! mass fraction passing each size); and each method's own files (`rsa_attempts.csv`, `compaction.csv`).
//!
//! For every method but "file" the box is a cube of edge L = (Σ V_i / φ)^(1/3) from the N sampled diameters
//! and the target φ of `[mix]`; its lower corner is the origin. Around a grain (`[interface] shape =
//! "sphere"`) φ is the paste's, L = (Σ V_i / φ + 4πR³/3)^(1/3), w/c is that of the paste, and
//! `results.pack.grain` records the grain (centre, radius, clearance to the walls, paste φ, the deepest
//! reach of a sphere into it relative to its radius). For "file" the paste's water is the box
//! volume the particles leave, w/c = (1 − φ)/φ · ρw/ρc.

use std::io::Write;
use std::path::Path;

use serde_json::{Value, json};

use super::{RunContext, Stage};
use crate::base::error::Result;
use crate::base::io::write_atomic;
use crate::geometry::contacts::{CONTACT_TOLERANCE_REL, Diagnostics, diagnose};
use crate::geometry::interface::Grain;
use crate::geometry::packing::{self, Packing, PackingMeta};
use crate::methods::lammps_engine::{self, LammpsSettings};
use crate::methods::{self, Method};
use crate::models::psd::{self, PsdReport};
use crate::scene::quality::Presets;
use crate::scene::{LoadedScene, MixSample, MixUse, wc_from_volume_fraction};

/// `pack.method` when `[pack]` names none.
pub const DEFAULT_METHOD: &str = "rsa";

/// The method of `table` (a `[pack]` table; "rsa" when it names none) and its keys without `method`.
pub fn method_of(
    table: &toml::Table,
    l: &LoadedScene,
) -> Result<(&'static dyn Method, toml::Table)> {
    let mut params = table.clone();
    let engine = params.remove("engine");
    let lammps = params.remove("lammps");
    let name = match params.remove("method") {
        None => DEFAULT_METHOD.to_string(),
        Some(toml::Value::String(s)) => s,
        Some(v) => {
            return Err(l.value_error(
                "pack.method",
                format!("must be one of {}, got {v}", methods::names()),
            ));
        }
    };
    let method = methods::find(&name).ok_or_else(|| {
        l.value_error(
            "pack.method",
            format!("must be one of {}, got \"{name}\"", methods::names()),
        )
    })?;
    // The engine's keys are checked here and read by [`engine_of`].
    let mut engine_keys = toml::Table::new();
    engine_keys.extend(engine.map(|v| ("engine".to_string(), v)));
    engine_keys.extend(lammps.map(|v| ("lammps".to_string(), v)));
    lammps_engine::take(&mut engine_keys, method, l)?;
    Ok((method, params))
}

/// The LAMMPS settings of a `[pack]` table with `engine = "lammps"`, None for the rapier engine.
pub fn engine_of(table: &toml::Table, l: &LoadedScene) -> Result<Option<LammpsSettings>> {
    let (method, _) = method_of(table, l)?;
    let mut t = table.clone();
    lammps_engine::take(&mut t, method, l)
}

/// The scene's packing method and its keys.
pub fn scene_method(l: &LoadedScene) -> Result<(&'static dyn Method, toml::Table)> {
    let empty = toml::Table::new();
    method_of(l.table("pack").unwrap_or(&empty), l)
}

/// The PSD report of a scene: of the sampled mix, or of the packing file's spheres for method "file"; with
/// the sampled mix's box where the method fills one from `[mix]`.
pub fn psd_report(l: &LoadedScene) -> Result<(PsdReport, Option<MixSample>)> {
    let psd = l.psd()?;
    let density = l.scene.cement.density_g_cm3;
    let (method, params) = scene_method(l)?;
    let (diameters, mix) = match (method.diameters(&params, l)?, method.mix()) {
        (Some(d), _) => (d, None),
        (None, MixUse::Target) if !l.jammed() => {
            let mix = l.sample_mix()?;
            (mix.diameters.clone(), Some(mix))
        }
        (None, _) => (psd.sample(l.mix()?.particles), None),
    };
    Ok((psd::report(&psd, &diameters, density), mix))
}

/// The packing stage.
pub struct PackStage;

impl Stage for PackStage {
    fn name(&self) -> &'static str {
        "pack"
    }

    fn always(&self) -> bool {
        true
    }

    fn outputs(&self) -> &'static [&'static str] {
        &[
            "packing.csv",
            "packing.json",
            "packing.vtu",
            "shapes.json",
            "psd.csv",
            "rsa_attempts.csv",
            "compaction.csv",
        ]
    }

    fn presets(&self, table: &toml::Table, l: &LoadedScene) -> Result<Presets> {
        Ok(method_of(table, l)?.0.presets())
    }

    /// One branch per method: its keys and `method = "<name>"` (optional for "rsa", the default), no other.
    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let branches: Vec<serde_json::Value> = methods::METHODS
            .iter()
            .map(|m| {
                let mut s = m.schema(g).to_value();
                let o = s.as_object_mut().expect("a method's keys are a table");
                o.remove("title");
                let description = format!("pack.method = \"{}\"", m.name());
                o.insert("description".into(), description.into());
                let props = o
                    .entry("properties")
                    .or_insert_with(|| json!({}))
                    .as_object_mut()
                    .expect("properties are a table");
                let mut all = serde_json::Map::new();
                all.insert(
                    "method".into(),
                    json!({"const": m.name(), "description": format!("The packing method: one of {} (default \"rsa\").", methods::names())}),
                );
                if lammps_engine::LAMMPS_METHODS.contains(&m.name()) {
                    all.insert(
                        "engine".into(),
                        json!({"enum": lammps_engine::ENGINES, "default": "rapier", "description": "The dynamics engine: \"rapier\" (in-process rapier3d) or \"lammps\" (an external LAMMPS run of the GRANULAR package; the guide's LAMMPS chapter)."}),
                    );
                    let mut l = g.subschema_for::<LammpsSettings>().to_value();
                    if let Some(o) = l.as_object_mut() {
                        o.insert("description".into(), "`[pack.lammps]`: how LAMMPS is run (only with engine = \"lammps\").".into());
                    }
                    all.insert("lammps".into(), l);
                }
                all.extend(std::mem::take(props));
                *props = all;
                if m.name() != DEFAULT_METHOD {
                    let required = o.entry("required").or_insert_with(|| json!([]));
                    let list = required.as_array_mut().expect("required is a list");
                    list.insert(0, "method".into());
                }
                o.insert("additionalProperties".into(), false.into());
                s
            })
            .collect();
        schemars::json_schema!({
            "type": "object",
            "description": "The packing: its method and the method's keys (a scene without [pack] packs by \"rsa\").",
            "oneOf": branches,
        })
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let (method, params) = method_of(table, l)?;
        l.check_mix(method.name(), method.mix(), method.jams())?;
        let mut resolved = toml::Table::new();
        resolved.insert("method".into(), method.name().into());
        let lammps = engine_of(table, l)?;
        if let Some(shape) = l.grain_shape() {
            let why = if method.name() == "file" {
                Some("a packing file brings its own shapes (shapes.json beside packing.csv)")
            } else if lammps.is_some() {
                Some("pack.engine = \"lammps\" packs spheres only (its deck has no convex bodies)")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(l.value_error(
                    "shape",
                    format!(
                        "kind = \"{}\" cannot be used with pack.method = \"{}\": {why}; remove [shape] or give kind = \"sphere\"",
                        shape.kind.name(),
                        method.name()
                    ),
                ));
            }
        }
        if lammps.is_some() {
            lammps_engine::refuse(method.name(), &params, l)?;
        }
        resolved.extend(method.check(&params, l)?);
        // The rapier engine's resolved scene is as before the engines (no `engine` key).
        if let Some(s) = lammps {
            // What the deck does not use leaves the resolved scene, which then reruns as it ran.
            for k in lammps_engine::NOT_EXPRESSED {
                resolved.remove(k);
            }
            if method.name() == "compaction" {
                resolved.insert("remap".into(), "positions".into());
            }
            resolved.insert("engine".into(), "lammps".into());
            resolved.insert("lammps".into(), methods::to_table(&s).into());
        }
        Ok(resolved)
    }

    fn run(&self, ctx: &mut RunContext) -> Result<Value> {
        let scene = ctx.scene;
        let density = scene.scene.cement.density_g_cm3;
        let (method, params) = scene_method(scene)?;
        let mut extra = serde_json::Map::new();
        if method.mix() != MixUse::Nothing {
            let (report, _) = psd_report(scene)?;
            write_psd_csv(&ctx.out.join("psd.csv"), &report)?;
            extra.insert("psd".into(), json!(report));
        }
        let table = scene.table("pack").cloned().unwrap_or_default();
        let lammps = engine_of(&table, scene)?;
        if lammps_engine::LAMMPS_METHODS.contains(&method.name()) {
            let engine = if lammps.is_some() { "lammps" } else { "rapier" };
            extra.insert("engine".into(), engine.into());
        }
        let packed = match lammps {
            Some(s) => lammps_engine::pack(method, &params, &s, scene, &ctx.out)?,
            None => method.pack(&params, scene, &ctx.out)?,
        };
        extra.extend(packed.results);
        let packing = packed.packing;
        let diagnostics = diagnose(&packing, CONTACT_TOLERANCE_REL);
        let grain = scene.grain_radius().map(|r| Grain::of(&packing, r));
        // Around a grain the paste is the box less the grain.
        let paste_fraction = grain.map_or_else(
            || packing.volume_fraction(),
            |g| packing.solid_volume() / (packing.box_volume() - g.volume()),
        );
        // A bed poured by `settle` is aggregate without water: it has no w/c.
        let water_cement = (method.mix() != MixUse::Particles)
            .then(|| wc_from_volume_fraction(paste_fraction, density));
        write_packing(
            &ctx.out,
            &packing,
            &diagnostics,
            scene,
            method.name(),
            density,
            water_cement,
        )?;
        let d_max = packing.max_diameter();
        let mut results = json!({
            "method": method.name(),
            "n": packing.spheres.len(),
            "box_min_um": packing.box_min,
            "box_max_um": packing.box_max,
            "d_max_um": d_max,
            "diagnostics": diagnostics,
        });
        // The walls' distance in largest diameters (the sections' axis; under 4 a run warns).
        if grain.is_none() && d_max > 0.0 {
            let axis = super::sections_axis(scene);
            if let Value::Object(r) = &mut results {
                r.insert(
                    "walls_apart_d_max".into(),
                    json!((packing.box_max[axis] - packing.box_min[axis]) / d_max),
                );
            }
        }
        if let (Some(wc), Value::Object(r)) = (water_cement, &mut results) {
            r.insert("water_cement".into(), json!(wc));
        }
        if let (Some(g), Value::Object(r)) = (grain, &mut results) {
            let reach = packing
                .spheres
                .iter()
                .map(|s| g.penetration(s.center, s.radius) / s.radius)
                .fold(0.0, f64::max);
            r.insert(
                "grain".into(),
                json!({
                    "centre_um": g.centre,
                    "radius_um": g.radius,
                    "clearance_to_walls_um": g.clearance(packing.box_min, packing.box_max),
                    "paste_volume_fraction": paste_fraction,
                    "max_penetration_rel": reach,
                }),
            );
        }
        if let Value::Object(r) = &mut results {
            r.extend(extra);
        }
        if packing.grains.is_some() {
            tracing::info!(
                "packed {} grains: φ = {:.4}, max penetration {:.2e} of the smaller equivalent radius, a vertex at most {:.2e} of its equivalent radius outside the box",
                packing.spheres.len(),
                diagnostics.volume_fraction,
                diagnostics.max_overlap_rel,
                diagnostics.max_wall_penetration_rel
            );
        } else {
            tracing::info!(
                "packed {} spheres: φ = {:.4}, max overlap {:.2e} of the smaller radius",
                packing.spheres.len(),
                diagnostics.volume_fraction,
                diagnostics.max_overlap_rel
            );
        }
        ctx.packing = Some(packing);
        Ok(results)
    }
}

/// Writes packing.csv, packing.json and packing.vtu into `out` (and shapes.json for a packing of grains);
/// `water_cement` is None for a packing without water (an aggregate bed).
pub fn write_packing(
    out: &Path,
    packing: &Packing,
    diagnostics: &Diagnostics,
    scene: &LoadedScene,
    method: &str,
    density: f64,
    water_cement: Option<f64>,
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
        method: method.to_string(),
        density_g_cm3: Some(density),
        water_cement,
        shapes_file: packing
            .grains
            .as_ref()
            .map(|_| packing::SHAPES_FILE.to_string()),
        shape_count: packing.grains.as_ref().map(|g| g.shapes.len()),
    };
    if let Some(g) = &packing.grains {
        packing::write_shapes(&out.join(packing::SHAPES_FILE), &g.shapes)?;
    }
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

/// The size distribution as `spacepack psd` prints it: the sample against the target law.
pub fn psd_text(l: &LoadedScene, r: &PsdReport, mix: Option<&MixSample>) -> String {
    use std::fmt::Write as _;
    let c = &l.scene.cement;
    let mut s = format!(
        "{}: {} particles, d {}–{} µm, ρ = {} g/cm³\n",
        l.scene.name, r.particles, r.d_min_um, r.d_max_um, c.density_g_cm3
    );
    if let Some(m) = mix {
        s += &format!(
            "container: cube of edge {:.2} µm at φ = {:.4} (w/c {:.3})\n",
            m.edge(),
            m.target_fraction,
            wc_from_volume_fraction(m.target_fraction, c.density_g_cm3)
        );
    }
    s += &format!("{:>26} {:>10} {:>10}\n", "", "target", "sample");
    for (name, t, v) in [
        ("d10 (µm)", r.target.d10_um, r.sample.d10_um),
        ("d50 (µm)", r.target.d50_um, r.sample.d50_um),
        ("d90 (µm)", r.target.d90_um, r.sample.d90_um),
        (
            "specific surface (cm²/g)",
            r.target.specific_surface_cm2_g,
            r.sample.specific_surface_cm2_g,
        ),
    ] {
        writeln!(s, "{name:>26} {t:>10.2} {v:>10.2}").expect("writing to a String");
    }
    writeln!(
        s,
        "largest deviation of the sampled mass-passing curve: {:.4} (no {}-particle sample can do better than {:.4}, half its largest particle's mass fraction)",
        r.max_mass_deviation, r.particles, r.deviation_bound
    )
    .expect("writing to a String");
    s
}
