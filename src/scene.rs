//! Scene files: what a run does, as TOML.
//!
//! A scene names the cement (`[cement]`, its size distribution and density in g/cm³), the mix (`[mix]`,
//! the number of particles and the water/cement ratio or the volume fraction) and how the packing is made
//! (`[pack]`). Each later stage runs only if its table is present. Unknown keys are errors; every error names
//! the file, the key and what is allowed. `--set key.path=value` overrides any key; the value is read as a
//! TOML value (`--set mix.particles=500`, `--set pack.method=rsa` or `--set 'pack.method="rsa"'`). A top-level
//! `quality` then fills the speed/accuracy knobs the scene leaves out ([`crate::quality`]).
//!
//! The volume fraction follows from the water/cement mass ratio as φ = 1 / (1 + ρc·(w/c)/ρw), ρw = 1 g/cm³
//! (seed paper, section 3.1); the box edge follows from the sampled solid volume: L = (Σ V_i / φ)^(1/3).

use std::collections::hash_map::RandomState;
use std::hash::{BuildHasher, Hasher};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::psd::Psd;

/// The built-in default scene, `scenes/quickstart.toml`.
pub const QUICKSTART: &str = include_str!("../scenes/quickstart.toml");

/// Names of the built-in cement presets.
pub const CEMENT_PRESETS: [&str; 2] = ["PCA", "PCC"];

/// The seed paper's two model cements (section 3.1) as `[cement]` tables: Rosin–Rammler truncated to
/// 1.9–50 µm, ρc = 3.1 g/cm³; PCA n = 1.3, b = 0.0175 (Blaine 1760 cm²/g), PCC n = 1.4, b = 0.033 (2660 cm²/g).
pub fn cement_preset(name: &str) -> Option<toml::Table> {
    let (n, b) = match name {
        "PCA" => (1.3, 0.0175),
        "PCC" => (1.4, 0.033),
        _ => return None,
    };
    let text = format!(
        "psd = \"rosin-rammler\"\nn = {n}\nb = {b}\nd_min_um = 1.9\nd_max_um = 50.0\ndensity_g_cm3 = 3.1\n"
    );
    Some(toml::from_str(&text).expect("a fixed preset parses"))
}

/// Density of water, g/cm³.
pub const WATER_DENSITY_G_CM3: f64 = 1.0;

/// A whole scene.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// A name for the run (used in file and plot titles).
    pub name: String,
    /// The seed of every random stream; generated and recorded when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// A speed/accuracy preset that fills the knobs the scene leaves out (see [`crate::quality`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<crate::quality::Quality>,
    pub cement: Cement,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mix: Option<Mix>,
    pub pack: Pack,
    /// Configuration measures (nearest neighbours, pair correlation, contacts); runs when present.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub configuration: Option<crate::configuration::ConfigurationSettings>,
    /// `[hydration]`: hydrate the packing (see [`crate::hydration::Hydration`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hydration: Option<crate::hydration::Hydration>,
    /// `[sections]`: serial sections parallel to the interface (the ITZ profiles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sections: Option<crate::sections::SectionsTable>,
}

/// The kind of size distribution.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum PsdKind {
    RosinRammler,
    Mono,
    Sieve,
    Fractions,
}

/// `d_um`: one diameter (mono) or a list (fractions).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Diameters {
    One(f64),
    Many(Vec<f64>),
}

/// `[cement]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Cement {
    pub psd: PsdKind,
    /// Rosin–Rammler exponent n of G(d) = 1 − exp(−b dⁿ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n: Option<f64>,
    /// Rosin–Rammler b (d in µm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_min_um: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_max_um: Option<f64>,
    /// mono: one diameter; fractions: the list of diameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_um: Option<Diameters>,
    /// fractions: mass fraction of each diameter (sums to 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_fraction: Option<Vec<f64>>,
    /// sieve: CSV with columns d_um, passing (relative paths are relative to the scene file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Density ρc in g/cm³ (default 3.1, the seed's).
    #[serde(default = "default_density")]
    pub density_g_cm3: f64,
}

fn default_density() -> f64 {
    3.1
}

/// `[mix]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Mix {
    /// Number of spheres.
    pub particles: usize,
    /// Water/cement mass ratio (exactly one of this and `volume_fraction`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub water_cement: Option<f64>,
    /// Solid volume fraction φ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume_fraction: Option<f64>,
}

/// How the packing is made.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Static random sequential addition, largest particles first.
    Rsa,
    /// Read an existing packing file.
    File,
    /// Dynamic compaction by shrinking walls (rapier3d); see [`crate::compaction`].
    Compaction,
    /// Gravity settling into an open box (rapier3d); see [`crate::compaction`].
    Settle,
}

impl Method {
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Rsa => "rsa",
            Method::File => "file",
            Method::Compaction => "compaction",
            Method::Settle => "settle",
        }
    }
}

/// `[pack]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Pack {
    pub method: Method,
    /// file: the packing CSV (relative paths are relative to the scene file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// file: the box when no packing.json is beside the CSV (µm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_min_um: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_max_um: Option<[f64; 3]>,
    /// rsa: random positions tried per particle before RSA gives up (default 100000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_attempts: Option<u64>,
    /// compaction, settle: coefficient of restitution of every contact (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<f64>,
    /// compaction, settle: Coulomb friction coefficient (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    /// compaction, settle: linear velocity damping, 1/s (default 2).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linear_damping: Option<f64>,
    /// compaction, settle: angular velocity damping, 1/s (default 0.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angular_damping: Option<f64>,
    /// compaction, settle: gravity, µm/s² (default [0, 0, 0] for compaction, [0, 0, -9.81e6] for settle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity_um_s2: Option<[f64; 3]>,
    /// compaction: φ of the dilute random start (default 0.1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_volume_fraction: Option<f64>,
    /// compaction, settle: time step, s (default 1/60 for compaction; 0.05·√(r_min/|g|) for settle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// compaction, settle: rapier solver iterations per step (default 4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver_iterations: Option<usize>,
    /// compaction: wall travel per step as a fraction of the smallest radius, or "adaptive" (default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shrink_rate: Option<crate::compaction::ShrinkRate>,
    /// compaction, settle: allowed overlap relative to the smaller radius at export (default 0.01).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_overlap: Option<f64>,
    /// compaction, settle: kinetic-energy tolerance of the final relaxation (default 1e-6; see compaction).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relax_kinetic_energy: Option<f64>,
    /// compaction, settle: "uniform" (equal masses, default for compaction) or "physical" (∝ r³, default
    /// for settle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_model: Option<crate::compaction::MassModel>,
    /// compaction: move the spheres with the box each step (affine remap, default true) or leave them to
    /// the walls alone (false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub affine: Option<bool>,
    /// settle: the container [x, y, z] in µm (open at the top).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub box_um: Option<[f64; 3]>,
}

/// A scene with where it came from.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    pub scene: Scene,
    /// How errors and the manifest name the scene: its path, or "built-in quickstart".
    pub source: String,
    /// Folder that relative paths in the scene are relative to.
    pub dir: PathBuf,
    /// True when the seed was generated because the scene gave none.
    pub seed_generated: bool,
    /// What the `quality` preset filled in (empty without one).
    pub quality: crate::quality::Applied,
}

impl LoadedScene {
    /// The resolved seed.
    pub fn seed(&self) -> u64 {
        self.scene.seed.expect("a loaded scene always has a seed")
    }

    /// Resolves a path from the scene relative to the scene's folder.
    pub fn resolve(&self, path: &Path) -> PathBuf {
        if path.is_absolute() {
            path.to_path_buf()
        } else {
            self.dir.join(path)
        }
    }

    /// An error about `key` of this scene.
    pub fn value_error(&self, key: &str, message: impl Into<String>) -> Error {
        Error::SceneValue {
            file: self.source.clone(),
            key: key.into(),
            message: message.into(),
        }
    }

    /// Whether the scene has the top-level table `name`.
    pub fn has_table(&self, name: &str) -> bool {
        toml::from_str::<toml::Table>(&self.to_toml()).is_ok_and(|t| t.contains_key(name))
    }

    /// The resolved scene as TOML: overrides applied, the seed filled in, paths made absolute.
    pub fn to_toml(&self) -> String {
        let mut s = self.scene.clone();
        if let Some(f) = &s.cement.file {
            s.cement.file = Some(self.resolve(f));
        }
        if let Some(f) = &s.pack.file {
            s.pack.file = Some(self.resolve(f));
        }
        toml::to_string_pretty(&s).expect("a scene always serialises")
    }

    /// The target solid volume fraction of `[mix]`.
    pub fn target_fraction(&self) -> Result<f64> {
        let mix = self.mix()?;
        Ok(match (mix.water_cement, mix.volume_fraction) {
            (Some(wc), None) => volume_fraction_from_wc(wc, self.scene.cement.density_g_cm3),
            (None, Some(phi)) => phi,
            _ => unreachable!("validated: exactly one of water_cement and volume_fraction"),
        })
    }

    /// `[mix]`, which every method but "file" needs.
    pub fn mix(&self) -> Result<&Mix> {
        self.scene.mix.as_ref().ok_or_else(|| {
            self.value_error(
                "mix",
                format!(
                    "pack.method = \"{}\" needs a [mix] table with particles and water_cement or volume_fraction",
                    self.scene.pack.method.as_str()
                ),
            )
        })
    }

    /// The size distribution of `[cement]`.
    pub fn psd(&self) -> Result<Psd> {
        psd_from(&self.scene.cement, self)
    }
}

/// φ = 1 / (1 + ρc (w/c) / ρw).
pub fn volume_fraction_from_wc(water_cement: f64, density_g_cm3: f64) -> f64 {
    1.0 / (1.0 + density_g_cm3 * water_cement / WATER_DENSITY_G_CM3)
}

/// w/c = (1 − φ)/φ · ρw/ρc, the inverse of [`volume_fraction_from_wc`].
pub fn wc_from_volume_fraction(phi: f64, density_g_cm3: f64) -> f64 {
    (1.0 - phi) / phi * WATER_DENSITY_G_CM3 / density_g_cm3
}

/// Loads a scene file (or the built-in quickstart when `path` is None), applies overrides, validates it and
/// fills in the seed.
pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<LoadedScene> {
    let (text, source, dir) = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::InputFile {
                file: p.to_path_buf(),
                message: format!("cannot read the scene file: {e}"),
            })?;
            let dir = p
                .parent()
                .map(Path::to_path_buf)
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or_else(|| PathBuf::from("."));
            (text, p.display().to_string(), dir)
        }
        None => (
            QUICKSTART.to_string(),
            "built-in quickstart (scenes/quickstart.toml)".to_string(),
            PathBuf::from("."),
        ),
    };
    let dir = std::path::absolute(&dir).unwrap_or(dir);
    let (scene, quality) = parse(&text, &source, overrides)?;
    let mut loaded = LoadedScene {
        scene,
        source,
        dir,
        seed_generated: false,
        quality,
    };
    if loaded.scene.seed.is_none() {
        // TOML integers are signed 64-bit: keep generated seeds below 2^63 so the resolved scene reloads.
        loaded.scene.seed = Some(RandomState::new().build_hasher().finish() >> 1);
        loaded.seed_generated = true;
    }
    validate(&loaded)?;
    Ok(loaded)
}

fn parse(
    text: &str,
    source: &str,
    overrides: &[String],
) -> Result<(Scene, crate::quality::Applied)> {
    let syntax = |file: String, e: toml::de::Error| Error::SceneSyntax {
        file,
        message: e.to_string().trim_end().to_string(),
    };
    if overrides.is_empty() {
        // Straight from the text, so that errors point at the line.
        let scene: Scene = toml::from_str(text).map_err(|e| syntax(source.to_string(), e))?;
        if scene.quality.is_none() {
            return Ok((scene, crate::quality::Applied::default()));
        }
    }
    let mut table: toml::Table = toml::from_str(text).map_err(|e| syntax(source.to_string(), e))?;
    for arg in overrides {
        apply_override(&mut table, arg)?;
    }
    let quality = crate::quality::apply(&mut table, source)?;
    let merged = toml::to_string(&table).expect("a TOML table always serialises");
    let what = match (overrides.is_empty(), quality.quality) {
        (true, None) => source.to_string(),
        (false, None) => format!("{source} (after --set overrides)"),
        (true, Some(q)) => format!("{source} (after quality = \"{}\")", q.as_str()),
        (false, Some(q)) => format!(
            "{source} (after --set overrides and quality = \"{}\")",
            q.as_str()
        ),
    };
    let scene = toml::from_str(&merged).map_err(|e| syntax(what, e))?;
    Ok((scene, quality))
}

/// Applies one `key.path=value` override to a TOML table.
pub fn apply_override(table: &mut toml::Table, arg: &str) -> Result<()> {
    let err = |message: String| Error::Override {
        arg: arg.to_string(),
        message,
    };
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| err("expected key.path=value".into()))?;
    let key = key.trim();
    let raw = raw.trim();
    let parts: Vec<&str> = key.split('.').map(str::trim).collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(err(format!("`{key}` is not a dotted key path")));
    }
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("just parsed"),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let mut current = table;
    for part in &parts[..parts.len() - 1] {
        let entry = current
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = entry
            .as_table_mut()
            .ok_or_else(|| err(format!("`{part}` is a value, not a table")))?;
    }
    current.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

fn validate(l: &LoadedScene) -> Result<()> {
    let s = &l.scene;
    if s.name.trim().is_empty() {
        return Err(l.value_error("name", "must not be empty"));
    }
    let c = &s.cement;
    positive(l, "cement.density_g_cm3", c.density_g_cm3)?;
    l.psd()?;
    match s.pack.method {
        Method::File => {
            if s.mix.is_some() {
                return Err(l.value_error(
                    "mix",
                    "pack.method = \"file\" takes N and φ from the packing file: remove [mix]",
                ));
            }
            if s.pack.file.is_none() {
                return Err(l.value_error(
                    "pack.file",
                    "pack.method = \"file\" needs file = \"path/packing.csv\"",
                ));
            }
            if s.pack.box_min_um.is_some() != s.pack.box_max_um.is_some() {
                return Err(l.value_error(
                    "pack.box_min_um",
                    "give both pack.box_min_um and pack.box_max_um, or neither",
                ));
            }
        }
        Method::Settle => crate::compaction::validate_settle_mix(l)?,
        Method::Rsa | Method::Compaction => {
            let mix = l.mix()?;
            if mix.particles == 0 {
                return Err(l.value_error("mix.particles", "must be at least 1"));
            }
            match (mix.water_cement, mix.volume_fraction) {
                (Some(wc), None) => positive(l, "mix.water_cement", wc)?,
                (None, Some(phi)) => {
                    if !(phi > 0.0 && phi < 1.0) {
                        return Err(l.value_error(
                            "mix.volume_fraction",
                            format!("must lie in (0, 1), got {phi}"),
                        ));
                    }
                }
                _ => {
                    return Err(l.value_error(
                        "mix",
                        "give exactly one of water_cement and volume_fraction",
                    ));
                }
            }
            for key in ["file", "box_min_um", "box_max_um"] {
                let present = match key {
                    "file" => s.pack.file.is_some(),
                    "box_min_um" => s.pack.box_min_um.is_some(),
                    _ => s.pack.box_max_um.is_some(),
                };
                if present {
                    return Err(l.value_error(
                        &format!("pack.{key}"),
                        "is only used with pack.method = \"file\"",
                    ));
                }
            }
            if s.pack.max_attempts == Some(0) {
                return Err(l.value_error("pack.max_attempts", "must be at least 1"));
            }
        }
    }
    if let Some(c) = &s.configuration {
        c.validate(l)?;
    }
    if let Some(h) = &s.hydration {
        crate::hydration::validate(h, l)?;
    }
    if let Some(sections) = &s.sections {
        sections.validate(l)?;
    }
    if s.pack.method != Method::Rsa && s.pack.max_attempts.is_some() {
        return Err(l.value_error(
            "pack.max_attempts",
            "is only used with pack.method = \"rsa\"",
        ));
    }
    crate::compaction::validate_keys(l)?;
    Ok(())
}

fn positive(l: &LoadedScene, key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(l.value_error(key, format!("must be a finite number > 0, got {v}")))
    }
}

/// Builds the size distribution from `[cement]`, checking which keys the chosen kind uses.
fn psd_from(c: &Cement, l: &LoadedScene) -> Result<Psd> {
    let present: [(&str, bool); 7] = [
        ("n", c.n.is_some()),
        ("b", c.b.is_some()),
        ("d_min_um", c.d_min_um.is_some()),
        ("d_max_um", c.d_max_um.is_some()),
        ("d_um", c.d_um.is_some()),
        ("mass_fraction", c.mass_fraction.is_some()),
        ("file", c.file.is_some()),
    ];
    let (name, used): (&str, &[&str]) = match c.psd {
        PsdKind::RosinRammler => ("rosin-rammler", &["n", "b", "d_min_um", "d_max_um"]),
        PsdKind::Mono => ("mono", &["d_um"]),
        PsdKind::Sieve => ("sieve", &["file"]),
        PsdKind::Fractions => ("fractions", &["d_um", "mass_fraction"]),
    };
    for (key, is_set) in present {
        if is_set && !used.contains(&key) {
            return Err(l.value_error(
                &format!("cement.{key}"),
                format!(
                    "is not used by psd = \"{name}\", which takes {} (and density_g_cm3)",
                    used.join(", ")
                ),
            ));
        }
        if !is_set && used.contains(&key) {
            return Err(l.value_error(
                &format!("cement.{key}"),
                format!("psd = \"{name}\" needs {}", used.join(", ")),
            ));
        }
    }
    let key = |k: &str| format!("cement.{k}");
    match c.psd {
        PsdKind::RosinRammler => {
            let (n, b, lo, hi) = (
                c.n.unwrap(),
                c.b.unwrap(),
                c.d_min_um.unwrap(),
                c.d_max_um.unwrap(),
            );
            positive(l, &key("n"), n)?;
            positive(l, &key("b"), b)?;
            positive(l, &key("d_min_um"), lo)?;
            positive(l, &key("d_max_um"), hi)?;
            if hi <= lo {
                return Err(l.value_error(
                    &key("d_max_um"),
                    format!("must exceed d_min_um = {lo}, got {hi}"),
                ));
            }
            Ok(Psd::RosinRammler {
                n,
                b,
                d_min: lo,
                d_max: hi,
            })
        }
        PsdKind::Mono => match c.d_um.as_ref().unwrap() {
            Diameters::One(d) => {
                positive(l, &key("d_um"), *d)?;
                Ok(Psd::Mono { d: *d })
            }
            Diameters::Many(_) => Err(l.value_error(
                &key("d_um"),
                "psd = \"mono\" takes one diameter (d_um = 10.0), not a list",
            )),
        },
        PsdKind::Fractions => {
            let d = match c.d_um.as_ref().unwrap() {
                Diameters::Many(d) => d.clone(),
                Diameters::One(d) => vec![*d],
            };
            let m = c.mass_fraction.clone().unwrap();
            if d.is_empty() || d.len() != m.len() {
                return Err(l.value_error(
                    &key("mass_fraction"),
                    format!(
                        "needs one mass fraction per diameter: {} diameters, {} fractions",
                        d.len(),
                        m.len()
                    ),
                ));
            }
            for (i, &di) in d.iter().enumerate() {
                positive(l, &format!("cement.d_um[{i}]"), di)?;
                if i > 0 && di <= d[i - 1] {
                    return Err(
                        l.value_error(&key("d_um"), "diameters must be strictly increasing")
                    );
                }
            }
            if m.iter().any(|&w| !(w.is_finite() && w >= 0.0)) {
                return Err(l.value_error(&key("mass_fraction"), "fractions must be ≥ 0"));
            }
            let total: f64 = m.iter().sum();
            if (total - 1.0).abs() > 1e-3 {
                return Err(l.value_error(
                    &key("mass_fraction"),
                    format!("fractions must sum to 1 (±0.001), they sum to {total}"),
                ));
            }
            Ok(Psd::Fractions {
                d,
                mass: m.iter().map(|w| w / total).collect(),
            })
        }
        PsdKind::Sieve => read_sieve(&l.resolve(c.file.as_ref().unwrap())),
    }
}

/// Reads a sieve table: CSV with columns `d_um` (strictly increasing, > 0) and `passing` (cumulative mass
/// fraction, non-decreasing in [0, 1], last > first). Renormalised to the table's range.
pub fn read_sieve(path: &Path) -> Result<Psd> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(file);
    let headers = reader
        .headers()
        .map_err(|e| Error::InputFile {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?
        .clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::InputFile {
                file: path.to_path_buf(),
                message: format!("no column `{name}`: a sieve table needs columns d_um, passing"),
            })
    };
    let (cd, cp) = (col("d_um")?, col("passing")?);
    let (mut d, mut p) = (Vec::new(), Vec::new());
    for record in reader.records() {
        let record = record.map_err(|e| Error::InputFile {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let line = record.position().map_or(0, |x| x.line());
        let bad = |message: String| Error::InputLine {
            file: path.to_path_buf(),
            line,
            message,
        };
        let num = |c: usize, name: &str| -> Result<f64> {
            let t = record.get(c).unwrap_or("");
            t.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("column {name}: `{t}` is not a finite number")))
        };
        let (di, pi) = (num(cd, "d_um")?, num(cp, "passing")?);
        if di <= 0.0 || d.last().is_some_and(|&last| di <= last) {
            return Err(bad(format!(
                "d_um = {di}: sizes must be > 0 and strictly increasing"
            )));
        }
        if !(0.0..=1.0).contains(&pi) || p.last().is_some_and(|&last| pi < last) {
            return Err(bad(format!(
                "passing = {pi}: cumulative fractions must lie in [0, 1] and never decrease"
            )));
        }
        d.push(di);
        p.push(pi);
    }
    if d.len() < 2 || p[p.len() - 1] <= p[0] {
        return Err(Error::InputFile {
            file: path.to_path_buf(),
            message: "a sieve table needs at least two rows and more passing at the last than at the first"
                .into(),
        });
    }
    let (p0, p1) = (p[0], p[p.len() - 1]);
    Ok(Psd::Sieve {
        d,
        passing: p.iter().map(|x| (x - p0) / (p1 - p0)).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_text(text: &str, overrides: &[&str]) -> Result<LoadedScene> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.toml");
        std::fs::write(&path, text).unwrap();
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        load(Some(&path), &o)
    }

    const MONO: &str = r#"
name = "t"
seed = 3
[cement]
psd = "mono"
d_um = 10
[mix]
particles = 10
volume_fraction = 0.2
[pack]
method = "rsa"
"#;

    #[test]
    fn the_quickstart_loads() {
        let l = load(None, &[]).unwrap();
        assert_eq!((l.seed(), l.seed_generated), (1, false));
        let unseeded = load_text(&MONO.replace("seed = 3", ""), &[]).unwrap();
        assert!(unseeded.seed_generated && unseeded.seed() < 1 << 63);
    }

    #[test]
    fn wc_to_phi_follows_the_seed_paper() {
        // w/c 0.3 with ρc 3.1: φ = 1/(1 + 0.93) = 0.518.
        assert!((volume_fraction_from_wc(0.3, 3.1) - 0.518_134_715).abs() < 1e-9);
        assert!(
            (wc_from_volume_fraction(volume_fraction_from_wc(0.2, 3.1), 3.1) - 0.2).abs() < 1e-12
        );
    }

    #[test]
    fn unknown_keys_name_the_key_and_the_allowed_ones() {
        let e = load_text(
            &MONO.replace("particles = 10", "particles = 10\nparticle = 3"),
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("unknown field `particle`") && e.contains("`particles`"),
            "{e}"
        );
        assert!(e.contains("s.toml"), "{e}");
    }

    #[test]
    fn overrides_replace_and_add_keys() {
        let l = load_text(MONO, &["mix.particles=25", "pack.method=rsa", "seed=9"]).unwrap();
        assert_eq!(l.scene.mix.as_ref().unwrap().particles, 25);
        assert_eq!(l.seed(), 9);
        assert!(!l.seed_generated);
        let e = load_text(MONO, &["mix.particles"]).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = load_text(MONO, &["mix.bogus=1"]).unwrap_err().to_string();
        assert!(e.contains("after --set") && e.contains("bogus"), "{e}");
    }

    #[test]
    fn values_are_checked_with_their_key() {
        let cases = [
            (MONO.replace("d_um = 10", "d_um = -1"), "cement.d_um"),
            (
                MONO.replace(
                    "volume_fraction = 0.2",
                    "volume_fraction = 0.2\nwater_cement = 0.3",
                ),
                "exactly one",
            ),
            (MONO.replace("d_um = 10", "d_um = 10\nn = 1.3"), "cement.n"),
            (
                MONO.replace("volume_fraction = 0.2", "volume_fraction = 1.2"),
                "(0, 1)",
            ),
            (
                MONO.replace("particles = 10", "particles = 0"),
                "mix.particles",
            ),
            (
                MONO.replace("method = \"rsa\"", "method = \"file\""),
                "remove [mix]",
            ),
        ];
        for (text, needle) in cases {
            let e = load_text(&text, &[]).unwrap_err();
            assert_eq!(e.exit_code(), 2);
            assert!(e.to_string().contains(needle), "{needle}: {e}");
        }
    }

    #[test]
    fn the_resolved_scene_reloads_to_the_same_scene() {
        let l = load_text(MONO, &["mix.particles=25"]).unwrap();
        let again: Scene = toml::from_str(&l.to_toml()).unwrap();
        assert_eq!(again, l.scene);
    }

    #[test]
    fn sieve_tables_are_validated_by_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("psd.csv");
        std::fs::write(&path, "d_um,passing\n2,0.1\n10,0.6\n8,0.9\n").unwrap();
        let e = read_sieve(&path).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("increasing"), "{e}");
        std::fs::write(&path, "d_um,passing\n2,0.1\n10,0.6\n20,0.5\n").unwrap();
        let e = read_sieve(&path).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("never decrease"), "{e}");
        std::fs::write(&path, "d_um,passing\n2,0.2\n10,0.6\n20,1.0\n").unwrap();
        let Psd::Sieve { passing, .. } = read_sieve(&path).unwrap() else {
            panic!()
        };
        assert!(
            passing
                .iter()
                .zip([0.0, 0.5, 1.0])
                .all(|(a, b)| (a - b).abs() < 1e-12)
        );
    }
}
