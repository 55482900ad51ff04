//! Scene files: what a run does, as TOML.
//!
//! A scene names the cement (`[cement]`, its size distribution and density in g/cm³) and the mix (`[mix]`,
//! the number of particles and the water/cement ratio or the volume fraction) and what the ITZ forms
//! against (`[interface]`: `shape = "walls"`, the default, or `"sphere"` with `radius_um`, a grain at the
//! box centre, [`LoadedScene::grain`]) and the particles' shape (`[shape]`, [`crate::models::shape`]:
//! spheres without it; with a non-spherical kind, `[hydration]`, a model of spheres, is refused); every
//! other table belongs
//! to a stage (`[pack]`, `[configuration]`, `[sections]`, `[hydration]`), which reads, checks and resolves
//! it ([`crate::stages::load_scene`]). This module reads the file, applies the `--set key.path=value`
//! overrides (the value is read as a TOML value: `--set mix.particles=500`, `--set pack.method=rsa` or
//! `--set 'pack.method="rsa"'`), checks the core tables, fills in the seed, and holds the stage tables as
//! written. Unknown keys are errors; every error names the file, the key and what is allowed. A
//! top-level `quality` fills the speed/accuracy knobs the scene leaves out ([`quality`]).
//!
//! The volume fraction follows from the water/cement mass ratio as φ = 1 / (1 + ρc·(w/c)/ρw), ρw = 1 g/cm³
//! (seed paper, section 3.1); the box edge follows from the sampled solid volume: L = (Σ V_i / φ)^(1/3), or
//! around a grain of radius R, where φ is the paste's, L = (Σ V_i / φ + 4πR³/3)^(1/3).

use std::collections::hash_map::RandomState;
use std::hash::{BuildHasher, Hasher};
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::base::error::{Error, Result};
use crate::geometry::interface::Grain;
use crate::geometry::packing::Sphere;
use crate::models::psd::{Psd, check_edges};
use crate::models::shape::ShapeTable;

pub mod keys;
pub mod quality;

/// The built-in default scene, `scenes/quickstart.toml`.
pub const QUICKSTART: &str = include_str!("../../scenes/quickstart.toml");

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

/// The range of `cement.density_g_cm3`, g/cm³ (cements are 2.6–3.2; the densest solids about 22).
pub const DENSITY_RANGE_G_CM3: (f64, f64) = (0.5, 25.0);
/// The range of every particle diameter of `[cement]`, µm (10 nm to 10 cm: below, no cement grain; above,
/// no paste).
pub const DIAMETER_RANGE_UM: (f64, f64) = (0.01, 1e5);
/// The range of the target solid volume fraction of `[mix]`: below 0.01 the box (and every grid over it)
/// grows without a paste in it; above 0.9 no packing of spheres reaches it.
pub const VOLUME_FRACTION_RANGE: (f64, f64) = (0.01, 0.9);
/// The least mass fraction of a Rosin–Rammler law between d_min_um and d_max_um that can be sampled.
pub const MIN_LAW_MASS: f64 = 1e-6;

/// The keys of a scene that are not stage tables.
pub const CORE_KEYS: [&str; 7] = [
    "name",
    "seed",
    "quality",
    "cement",
    "mix",
    "interface",
    "shape",
];

/// The core of a scene: what every stage shares.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct Core {
    /// A name for the run (the default output folder out/<name>, file and plot titles).
    name: String,
    /// The seed of every random stream, 0 to 2^63 − 1 (default: generated, and recorded in the run's
    /// scene.toml and manifest.json).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    /// A speed/accuracy preset that fills the quality knobs the scene leaves out (default: none, which
    /// runs as "standard").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    quality: Option<quality::Quality>,
    /// `[cement]`: the size distribution and density, or a preset by name ("PCA", "PCC").
    cement: Cement,
    /// `[mix]`: the number of particles and the water/cement ratio or volume fraction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mix: Option<Mix>,
    /// `[interface]`: what the ITZ forms against (default: the box walls).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    interface: Option<InterfaceTable>,
    /// `[shape]`: the particles' shape (default: spheres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    shape: Option<ShapeTable>,
}

/// A whole scene: the core tables, typed, and the stage tables as TOML.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// A name for the run (used in file and plot titles).
    pub name: String,
    /// The seed of every random stream; generated and recorded when absent.
    pub seed: Option<u64>,
    /// A speed/accuracy preset that fills the knobs the scene leaves out (see [`quality`]).
    pub quality: Option<quality::Quality>,
    pub cement: Cement,
    pub mix: Option<Mix>,
    /// `[interface]`: what the ITZ forms against (None: the pair of box walls).
    pub interface: Option<InterfaceTable>,
    /// `[shape]`: the particles' shape (None: spheres); after loading, resolved (its kind's defaults
    /// filled in, `file` absolute).
    pub shape: Option<ShapeTable>,
    /// The stage tables (`pack`, `sections`, …) in the order of the file; after loading, each is the
    /// stage's resolved table (defaults filled in).
    pub tables: toml::Table,
}

impl Scene {
    /// The scene as one TOML table: the core keys, then the stage tables.
    pub fn to_table(&self) -> toml::Table {
        let core = Core {
            name: self.name.clone(),
            seed: self.seed,
            quality: self.quality,
            cement: self.cement.clone(),
            mix: self.mix.clone(),
            interface: self.interface.clone(),
            shape: self.shape.clone(),
        };
        let mut t = toml::Table::try_from(&core).expect("the core tables serialise");
        t.extend(self.tables.clone());
        t
    }
}

/// The kind of size distribution.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum PsdKind {
    RosinRammler,
    Mono,
    Sieve,
    Fractions,
}

/// `d_um`: one diameter (mono) or a list (fractions).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(untagged)]
pub enum Diameters {
    One(f64),
    Many(Vec<f64>),
}

/// `[cement]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Cement {
    /// The size distribution: "rosin-rammler" (n, b, d_min_um, d_max_um), "mono" (d_um), "sieve" (file)
    /// or "fractions" (d_um, mass_fraction).
    pub psd: PsdKind,
    /// Rosin–Rammler exponent n of G(d) = 1 − exp(−b dⁿ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n: Option<f64>,
    /// Rosin–Rammler b (d in µm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<f64>,
    /// Rosin–Rammler: the smallest diameter of the truncated law, µm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_min_um: Option<f64>,
    /// Rosin–Rammler: the largest diameter, µm (> d_min_um).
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
    /// Density ρc in g/cm³, 0.5–25 (default 3.1, the seed's).
    #[serde(default = "default_density")]
    pub density_g_cm3: f64,
}

fn default_density() -> f64 {
    3.1
}

impl Cement {
    /// The cement as chart titles name it: the preset's name when the table is one of
    /// [`CEMENT_PRESETS`] (`cement = "PCA"`), else its size distribution ("Rosin–Rammler n 1.3, b 0.0175,
    /// 1.9–50 µm", "mono 10 µm", "sizes 5, 10, 20 µm", "sieve grading.csv"), with the density when it is
    /// not the default 3.1 g/cm³.
    pub fn label(&self) -> String {
        let preset = CEMENT_PRESETS.iter().find(|p| {
            cement_preset(p)
                .and_then(|t| Cement::deserialize(toml::Value::Table(t)).ok())
                .is_some_and(|c| c == *self)
        });
        if let Some(p) = preset {
            return p.to_string();
        }
        let range = match (self.d_min_um, self.d_max_um) {
            (Some(a), Some(b)) => format!(", {a}–{b} µm"),
            _ => String::new(),
        };
        let psd = match (self.psd, &self.d_um) {
            (PsdKind::RosinRammler, _) => format!(
                "Rosin–Rammler n {}, b {}{range}",
                self.n.unwrap_or(f64::NAN),
                self.b.unwrap_or(f64::NAN)
            ),
            (PsdKind::Mono, Some(Diameters::One(d))) => format!("mono {d} µm"),
            (PsdKind::Fractions, Some(Diameters::Many(d))) if d.len() <= 4 => {
                let list: Vec<String> = d.iter().map(|x| x.to_string()).collect();
                format!("sizes {} µm", list.join(", "))
            }
            (PsdKind::Fractions, Some(Diameters::Many(d))) => format!(
                "{} sizes {}–{} µm",
                d.len(),
                d.iter().copied().fold(f64::INFINITY, f64::min),
                d.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            ),
            (PsdKind::Sieve, _) => format!(
                "sieve {}{range}",
                self.file
                    .as_deref()
                    .and_then(Path::file_name)
                    .map_or("?".into(), |f| f.to_string_lossy())
            ),
            (kind, _) => format!("{kind:?}").to_lowercase(),
        };
        if self.density_g_cm3 == default_density() {
            psd
        } else {
            format!("{psd}, ρc {} g/cm³", self.density_g_cm3)
        }
    }
}

/// A chart's or image's run line: "quickstart — PCA, w/c 0.40, seed 1" (the name, then the parts).
pub fn caption(name: &str, parts: &[String]) -> String {
    if parts.is_empty() {
        name.to_string()
    } else {
        format!("{name} — {}", parts.join(", "))
    }
}

/// A ratio with two decimals or, when it needs them, three: 0.40, 0.325.
fn ratio(v: f64) -> String {
    let s = format!("{v:.3}");
    s.strip_suffix('0').map_or(s.clone(), str::to_string)
}

/// `[mix]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Mix {
    /// Number of spheres, at least 1 (the up-front estimate refuses more than the machine can hold).
    #[schemars(range(min = 1))]
    pub particles: usize,
    /// Water/cement mass ratio (exactly one of this and `volume_fraction`); it must give a solid volume
    /// fraction φ in [0.01, 0.9].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub water_cement: Option<f64>,
    /// Solid volume fraction φ in [0.01, 0.9], or "jammed" (compaction only: compress until the packing
    /// jams).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume_fraction: Option<VolumeFraction>,
}

/// `interface.shape`.
#[derive(
    Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// The pair of box walls normal to the sections' (configuration's) axis: the planar ITZ.
    #[default]
    Walls,
    /// A spherical aggregate grain of `radius_um` at the box centre.
    Sphere,
}

/// `[interface]`: what the ITZ forms against. Without the table, the box walls.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InterfaceTable {
    /// "walls" (default) or "sphere".
    #[serde(default)]
    pub shape: Shape,
    /// The grain's radius R, µm (shape = "sphere" only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_um: Option<f64>,
}

/// The smallest clearance between the grain and the box walls, in largest particle diameters: the box
/// walls' own wall effect (about one d_max deep) must stay clear of the grain's ITZ and leave a bulk.
pub const GRAIN_CLEARANCE_D_MAX: f64 = 3.0;

/// `mix.volume_fraction`: a number in (0, 1), or "jammed".
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
#[serde(untagged)]
pub enum VolumeFraction {
    Value(f64),
    Named(Jammed),
}

/// `"jammed"`.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Jammed {
    Jammed,
}

/// Its schema by hand, as its reader ([`Deserialize`] below) is: a number in (0, 1) or the text "jammed".
impl schemars::JsonSchema for VolumeFraction {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "VolumeFraction".into()
    }

    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "anyOf": [
                {"type": "number", "minimum": VOLUME_FRACTION_RANGE.0, "maximum": VOLUME_FRACTION_RANGE.1},
                {"const": "jammed", "description": "compress until the packing jams (pack.method = \"compaction\" only)"},
            ]
        })
    }
}

impl<'de> Deserialize<'de> for VolumeFraction {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct Visit;
        impl serde::de::Visitor<'_> for Visit {
            type Value = VolumeFraction;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number in (0, 1) or \"jammed\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> std::result::Result<Self::Value, E> {
                Ok(VolumeFraction::Value(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> std::result::Result<Self::Value, E> {
                Ok(VolumeFraction::Value(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> std::result::Result<Self::Value, E> {
                Ok(VolumeFraction::Value(v as f64))
            }
            fn visit_str<E: serde::de::Error>(
                self,
                v: &str,
            ) -> std::result::Result<Self::Value, E> {
                if v == "jammed" {
                    Ok(VolumeFraction::Named(Jammed::Jammed))
                } else {
                    Err(E::custom(format!(
                        "must be a number in (0, 1) or \"jammed\", got \"{v}\""
                    )))
                }
            }
        }
        d.deserialize_any(Visit)
    }
}

/// What a packing method takes from `[mix]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MixUse {
    /// `particles` and exactly one of `water_cement` and `volume_fraction`: the box follows from them.
    Target,
    /// `particles` only (the volume fraction comes out of the packing).
    Particles,
    /// No `[mix]` (the packing is read from a file).
    Nothing,
}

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
    pub quality: quality::Applied,
    /// True when `--set` overrides changed the file's keys (errors then say so).
    pub overridden: bool,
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
            file: if self.overridden {
                format!("{} (after --set overrides)", self.source)
            } else {
                self.source.clone()
            },
            key: key.into(),
            message: message.into(),
        }
    }

    /// Whether the scene has the top-level table `name`.
    pub fn has_table(&self, name: &str) -> bool {
        self.scene.tables.contains_key(name)
    }

    /// The stage table `name`, if the scene has it.
    pub fn table(&self, name: &str) -> Option<&toml::Table> {
        self.scene.tables.get(name).and_then(toml::Value::as_table)
    }

    /// The stage table `name` read as `T` (None when absent); errors name the table.
    pub fn typed<T: DeserializeOwned>(&self, name: &str) -> Result<Option<T>> {
        self.table(name).map(|t| self.parse_as(name, t)).transpose()
    }

    /// `table` read as `T`; errors name the scene and `key` (the table's dotted name).
    pub fn parse_as<T: DeserializeOwned>(&self, key: &str, table: &toml::Table) -> Result<T> {
        T::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
            let (key, message) = plain_error(key, table, &e.to_string());
            self.value_error(&key, message)
        })
    }

    /// The resolved scene as TOML: overrides applied, the seed filled in, each stage table resolved,
    /// paths made absolute.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.scene.to_table()).expect("a scene always serialises")
    }

    /// The target solid volume fraction of `[mix]` (an error for `volume_fraction = "jammed"`, which has
    /// none: see [`LoadedScene::jammed`]).
    pub fn target_fraction(&self) -> Result<f64> {
        let mix = self.mix()?;
        match (mix.water_cement, mix.volume_fraction) {
            (Some(wc), None) => Ok(volume_fraction_from_wc(wc, self.scene.cement.density_g_cm3)),
            (None, Some(VolumeFraction::Value(phi))) => Ok(phi),
            (None, Some(VolumeFraction::Named(Jammed::Jammed))) => Err(self.value_error(
                "mix.volume_fraction",
                "\"jammed\" has no target φ: the packing method finds it",
            )),
            _ => unreachable!("validated: exactly one of water_cement and volume_fraction"),
        }
    }

    /// Whether `[mix]` asks to compress until the packing jams (`volume_fraction = "jammed"`).
    pub fn jammed(&self) -> bool {
        self.scene
            .mix
            .as_ref()
            .is_some_and(|m| m.volume_fraction == Some(VolumeFraction::Named(Jammed::Jammed)))
    }

    /// `[mix]`, which every packing method but "file" needs.
    pub fn mix(&self) -> Result<&Mix> {
        self.scene.mix.as_ref().ok_or_else(|| {
            self.value_error(
                "mix",
                "this packing method needs a [mix] table with particles (and water_cement or volume_fraction)",
            )
        })
    }

    /// The size distribution of `[cement]`.
    pub fn psd(&self) -> Result<Psd> {
        psd_from(&self.scene.cement, self)
    }

    /// Samples `[mix]` from `[cement]`: N diameters and the cube of edge L = (Σ V_i / φ)^(1/3) that
    /// they fill at the target φ, its lower corner at the origin. With a grain (`[interface] shape =
    /// "sphere"`) φ is the paste's, outside the grain: L = (Σ V_i / φ + 4πR³/3)^(1/3), and the box is
    /// checked against the grain ([`LoadedScene::grain`]).
    pub fn sample_mix(&self) -> Result<MixSample> {
        let mix = self.mix()?;
        let diameters = self.psd()?.sample(mix.particles);
        let target_fraction = self.target_fraction()?;
        let solid: f64 = diameters
            .iter()
            .map(|&d| Sphere::volume_of_diameter(d))
            .sum();
        let grain_volume = self
            .grain_radius()
            .map_or(0.0, |r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3));
        let edge = (solid / target_fraction + grain_volume).cbrt();
        let d_max = diameters.iter().copied().fold(0.0, f64::max);
        self.grain([0.0; 3], [edge; 3], d_max, Some(mix.particles))?;
        Ok(MixSample {
            diameters,
            target_fraction,
            box_min: [0.0; 3],
            box_max: [edge; 3],
        })
    }

    /// The mix as chart titles name it: "w/c 0.40", "φ 0.500 (w/c 0.65)", "φ jammed"; None without a
    /// `[mix]` (a packing read from a file).
    pub fn mix_label(&self) -> Option<String> {
        let mix = self.scene.mix.as_ref()?;
        let rho = self.scene.cement.density_g_cm3;
        Some(match (mix.water_cement, mix.volume_fraction) {
            (Some(wc), _) => format!("w/c {}", ratio(wc)),
            (None, Some(VolumeFraction::Value(phi))) => format!(
                "φ {phi:.3} (w/c {})",
                ratio(wc_from_volume_fraction(phi, rho))
            ),
            (None, Some(VolumeFraction::Named(Jammed::Jammed))) => "φ jammed".into(),
            (None, None) => format!("{} particles", mix.particles),
        })
    }

    /// What a run is of, for titles, each part with the scene key it shows: the cement
    /// ([`Cement::label`], `cement`), the mix ([`Self::mix_label`], `mix.water_cement`,
    /// `mix.volume_fraction` or `mix.particles`, whichever it names), around a grain its radius
    /// (`interface.radius_um`) and, for particles that are not spheres, their shape (`shape`: "shape
    /// cement"; nothing for spheres).
    pub fn identity(&self) -> Vec<(&'static str, String)> {
        let mut parts = vec![("cement", self.scene.cement.label())];
        if let (Some(mix), Some(label)) = (&self.scene.mix, self.mix_label()) {
            let key = match (mix.water_cement, mix.volume_fraction) {
                (Some(_), _) => "mix.water_cement",
                (None, Some(_)) => "mix.volume_fraction",
                (None, None) => "mix.particles",
            };
            parts.push((key, label));
        }
        if let Some(r) = self.grain_radius() {
            parts.push(("interface.radius_um", format!("grain R {r} µm")));
        }
        if let Some(shape) = self.grain_shape() {
            parts.push(("shape", format!("shape {}", shape.kind.name())));
        }
        parts
    }

    /// The run line of every chart and image of a run: "quickstart — PCA, w/c 0.40, seed 1" (the scene's
    /// name, [`Self::identity`], the seed).
    pub fn caption(&self) -> String {
        let mut parts: Vec<String> = self.identity().into_iter().map(|p| p.1).collect();
        parts.push(format!("seed {}", self.seed()));
        caption(&self.scene.name, &parts)
    }

    /// The `[shape]` table when the particles are not spheres (None: no table, or kind = "sphere").
    pub fn grain_shape(&self) -> Option<&ShapeTable> {
        self.scene.shape.as_ref().filter(|s| !s.is_sphere())
    }

    /// The grain's radius R (µm) when `[interface] shape = "sphere"`.
    pub fn grain_radius(&self) -> Option<f64> {
        self.scene
            .interface
            .as_ref()
            .filter(|i| i.shape == Shape::Sphere)
            .and_then(|i| i.radius_um)
    }

    /// The grain of `[interface] shape = "sphere"` at the centre of the box [box_min, box_max] (None for
    /// the walls), checked: it fits in the box and leaves at least [`GRAIN_CLEARANCE_D_MAX`] × `d_max`
    /// (the largest particle diameter) to every wall. `particles`, when the box follows from `[mix]`, is N,
    /// and the error then says how many particles would do.
    pub fn grain(
        &self,
        box_min: [f64; 3],
        box_max: [f64; 3],
        d_max: f64,
        particles: Option<usize>,
    ) -> Result<Option<Grain>> {
        let Some(r) = self.grain_radius() else {
            return Ok(None);
        };
        let grain = Grain::centred(box_min, box_max, r);
        let edge = (0..3)
            .map(|k| box_max[k] - box_min[k])
            .fold(f64::INFINITY, f64::min);
        let from = if particles.is_some() {
            "the box of mix.particles at the target φ"
        } else {
            "the packing file's box"
        };
        if 2.0 * r >= edge {
            return Err(self.value_error(
                "interface.radius_um",
                format!(
                    "the grain (diameter {:.3} µm) is larger than {from} (smallest edge {edge:.3} µm): lower interface.radius_um{}",
                    2.0 * r,
                    if particles.is_some() { " or raise mix.particles" } else { "" }
                ),
            ));
        }
        let clearance = grain.clearance(box_min, box_max);
        let needed = GRAIN_CLEARANCE_D_MAX * d_max;
        if clearance < needed {
            let hint = match particles {
                Some(n) => {
                    // The paste volume grows with N: the box edge that leaves `needed` to every wall.
                    let v_grain = grain.volume();
                    let paste_now = edge.powi(3) - v_grain;
                    let paste_needed = (2.0 * (r + needed)).powi(3) - v_grain;
                    format!(
                        ": raise mix.particles to at least {} or lower interface.radius_um",
                        (n as f64 * paste_needed / paste_now).ceil() as u64
                    )
                }
                None => ": lower interface.radius_um or use a larger packing".into(),
            };
            return Err(self.value_error(
                "interface.radius_um",
                format!(
                    "the grain of radius {r} µm leaves only {clearance:.3} µm between its surface and the walls of {from} (edge {edge:.3} µm); at least {GRAIN_CLEARANCE_D_MAX} d_max = {needed:.3} µm is needed so that the walls' own wall effect stays clear of the grain's ITZ{hint}"
                ),
            ));
        }
        Ok(Some(grain))
    }

    /// Checks `[mix]` against what the packing method `method` takes from it; `jams` says whether the
    /// method can compress to `volume_fraction = "jammed"`.
    pub fn check_mix(&self, method: &str, used: MixUse, jams: bool) -> Result<()> {
        let mix = match (used, &self.scene.mix) {
            (MixUse::Nothing, None) => return Ok(()),
            (MixUse::Nothing, Some(_)) => {
                return Err(self.value_error(
                    "mix",
                    format!(
                        "pack.method = \"{method}\" takes N and φ from the packing file: remove [mix]"
                    ),
                ));
            }
            (_, None) => {
                return Err(self.value_error(
                    "mix",
                    format!(
                        "pack.method = \"{method}\" needs a [mix] table with particles{}",
                        if used == MixUse::Target {
                            " and water_cement or volume_fraction"
                        } else {
                            ""
                        }
                    ),
                ));
            }
            (_, Some(mix)) => mix,
        };
        if mix.particles == 0 {
            return Err(
                self.value_error("mix.particles", format!("got 0; allowed: {AT_LEAST_ONE}"))
            );
        }
        match (used, mix.water_cement, mix.volume_fraction) {
            (MixUse::Particles, None, None) => Ok(()),
            (MixUse::Particles, _, _) => Err(self.value_error(
                "mix",
                format!(
                    "pack.method = \"{method}\" takes φ from the packed bed: give only particles"
                ),
            )),
            (_, Some(wc), None) => {
                let rho = self.scene.cement.density_g_cm3;
                let (lo, hi) = VOLUME_FRACTION_RANGE;
                let (wc_lo, wc_hi) = (
                    wc_from_volume_fraction(hi, rho),
                    wc_from_volume_fraction(lo, rho),
                );
                if wc.is_finite() && wc >= wc_lo && wc <= wc_hi {
                    Ok(())
                } else {
                    Err(self.value_error(
                        "mix.water_cement",
                        format!(
                            "must lie in [{wc_lo:.4}, {wc_hi:.4}] with cement.density_g_cm3 = {rho} (a solid volume fraction φ in [{lo}, {hi}]), got {wc}"
                        ),
                    ))
                }
            }
            (_, None, Some(VolumeFraction::Named(Jammed::Jammed))) => {
                if jams {
                    Ok(())
                } else {
                    Err(self.value_error(
                        "mix.volume_fraction",
                        format!(
                            "\"jammed\" needs pack.method = \"compaction\" (\"{method}\" cannot compress until the packing jams): give a number in (0, 1) or water_cement"
                        ),
                    ))
                }
            }
            (_, None, Some(VolumeFraction::Value(phi))) => {
                let (lo, hi) = VOLUME_FRACTION_RANGE;
                if (lo..=hi).contains(&phi) {
                    Ok(())
                } else {
                    Err(self.value_error(
                        "mix.volume_fraction",
                        format!("must lie in [{lo}, {hi}] or be \"jammed\", got {phi}"),
                    ))
                }
            }
            _ => Err(self.value_error(
                "mix",
                "give exactly one of mix.water_cement and mix.volume_fraction",
            )),
        }
    }
}

/// `value` (a stage's or a packing method's typed table, resolved) as a TOML table.
pub fn to_table(value: &impl Serialize) -> toml::Table {
    toml::Table::try_from(value).expect("a scene table serialises")
}

/// φ = 1 / (1 + ρc (w/c) / ρw).
pub fn volume_fraction_from_wc(water_cement: f64, density_g_cm3: f64) -> f64 {
    1.0 / (1.0 + density_g_cm3 * water_cement / WATER_DENSITY_G_CM3)
}

/// w/c = (1 − φ)/φ · ρw/ρc, the inverse of [`volume_fraction_from_wc`].
pub fn wc_from_volume_fraction(phi: f64, density_g_cm3: f64) -> f64 {
    (1.0 - phi) / phi * WATER_DENSITY_G_CM3 / density_g_cm3
}

/// Reads a scene file (or the built-in quickstart when `path` is None), applies the overrides, checks the
/// core tables and fills in the seed. The stage tables stay as written: [`crate::stages::load_scene`] is
/// the loader that checks them too.
pub fn read(path: Option<&Path>, overrides: &[String]) -> Result<LoadedScene> {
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
    let label = if overrides.is_empty() {
        source.clone()
    } else {
        format!("{source} (after --set overrides)")
    };
    let mut table: toml::Table = toml::from_str(&text).map_err(|e| Error::SceneSyntax {
        file: source.clone(),
        message: e.to_string().trim_end().to_string(),
    })?;
    for arg in overrides {
        apply_override(&mut table, arg)?;
    }
    // `cement = "PCA"`: a preset by name, as in a study's sweep.
    if let Some(toml::Value::String(name)) = table.get("cement") {
        let preset = cement_preset(name).ok_or_else(|| Error::SceneValue {
            file: label.clone(),
            key: "cement".into(),
            message: format!(
                "got the text \"{name}\"; allowed: a [cement] table, or a preset by name: {}",
                CEMENT_PRESETS.join(", ")
            ),
        })?;
        table.insert("cement".into(), toml::Value::Table(preset));
    }
    if let Some(q) = table.get("quality") {
        quality::Quality::from_value(q, &label)?;
    }
    let mut core = toml::Table::new();
    let mut tables = toml::Table::new();
    for (k, v) in table {
        if CORE_KEYS.contains(&k.as_str()) {
            core.insert(k, v);
        } else {
            tables.insert(k, v);
        }
    }
    let core: Core = Core::deserialize(toml::Value::Table(core.clone())).map_err(|e| {
        let (key, message) = plain_error("", &core, &e.to_string());
        if key.is_empty() {
            Error::SceneSyntax {
                file: label.clone(),
                message,
            }
        } else {
            Error::SceneValue {
                file: label.clone(),
                key,
                message,
            }
        }
    })?;
    let mut loaded = LoadedScene {
        scene: Scene {
            name: core.name,
            seed: core.seed,
            quality: core.quality,
            cement: core.cement,
            mix: core.mix,
            interface: core.interface,
            shape: core.shape,
            tables,
        },
        source,
        dir,
        seed_generated: false,
        quality: quality::Applied::default(),
        overridden: !overrides.is_empty(),
    };
    if loaded.scene.seed.is_none() {
        // TOML integers are signed 64-bit: keep generated seeds below 2^63 so the resolved scene reloads.
        loaded.scene.seed = Some(RandomState::new().build_hasher().finish() >> 1);
        loaded.seed_generated = true;
    }
    if let Some(f) = &loaded.scene.cement.file {
        loaded.scene.cement.file = Some(loaded.resolve(f));
    }
    validate(&loaded)?;
    if let Some(t) = &loaded.scene.shape {
        loaded.scene.shape = Some(t.resolve(&loaded)?);
    }
    Ok(loaded)
}

/// What a count of at least one allows, in the words of every message about it.
const AT_LEAST_ONE: &str = "a whole number ≥ 1";
/// The whole-number keys that must be at least 1: their type errors say so too, as their value checks do.
const COUNTS: [&str; 1] = ["mix.particles"];

/// A deserialiser's message about `table` (the table `prefix`, "" for the top level) in the scene's
/// language: the key in full, the value given as TOML writes it and what is allowed in words, never a Rust
/// type. Returns (key, message).
fn plain_error(prefix: &str, table: &toml::Table, message: &str) -> (String, String) {
    let message = message.trim_end();
    let join = |inner: &str| {
        if prefix.is_empty() {
            inner.to_string()
        } else {
            format!("{prefix}.{inner}")
        }
    };
    // The deserialiser names the key inside the table last ("…\nin `mix.particles`").
    let (message, inner) = match message.rsplit_once("\nin `") {
        Some((m, inner)) => (m, Some(inner.trim_end_matches('`').to_string())),
        None => (message, None),
    };
    // serde's deny_unknown_fields: "unknown field `x`, expected one of `a`, `b`" (or "expected `a`").
    if let Some(rest) = message.strip_prefix("unknown field `")
        && let Some((field, expected)) = rest.split_once('`')
    {
        let table = inner.as_deref().map_or(prefix.to_string(), &join);
        let known: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
        let key = if table.is_empty() {
            field.to_string()
        } else {
            format!("{table}.{field}")
        };
        let text = format!(
            "{}; {} takes {}",
            keys::unknown_key(&table, field, known.iter().copied()),
            if table.is_empty() {
                "a scene".to_string()
            } else {
                format!("[{table}]")
            },
            known.join(", ")
        );
        return (key, text);
    }
    let Some((got, expected)) = message
        .strip_prefix("invalid type: ")
        .or_else(|| message.strip_prefix("invalid value: "))
        .and_then(|m| m.split_once(", expected "))
    else {
        return (
            inner.map_or(prefix.to_string(), |i| join(&i)),
            message.to_string(),
        );
    };
    let lookup = |path: &str| {
        let mut parts = path.split('.');
        let mut v = table.get(parts.next()?)?;
        for k in parts {
            v = v.get(k)?;
        }
        Some(v)
    };
    // Without the inner key (flattened tables lose it), the one key whose value the message describes.
    let inner = inner.or_else(|| {
        let mut hits = table.iter().filter(|(_, v)| serde_description(v) == got);
        match (hits.next(), hits.next()) {
            (Some((k, _)), None) => Some(k.clone()),
            _ => None,
        }
    });
    let given = inner
        .as_deref()
        .and_then(lookup)
        .map_or(got.to_string(), |v| match v {
            toml::Value::String(t) => format!("the text \"{t}\""),
            toml::Value::Table(_) => "a table".into(),
            other => other.to_string(),
        });
    let key_name = inner.as_deref().map_or(prefix.to_string(), &join);
    let allowed = match expected {
        "u8" | "u16" | "u32" | "u64" | "usize" if COUNTS.contains(&key_name.as_str()) => {
            AT_LEAST_ONE
        }
        "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number ≥ 0",
        "i8" | "i16" | "i32" | "i64" | "isize" => "a whole number",
        "f32" | "f64" => "a number",
        "a boolean" | "bool" => "true or false",
        "a string" | "string only" | "a borrowed string" | "string" => "text in quotes",
        "a sequence" | "sequence" => "an array, [a, b, …]",
        other if other.starts_with("struct ") || other.starts_with("a map") => "a table",
        other => other,
    };
    let key = key_name;
    let mut text = format!("got {given}; allowed: {allowed}");
    // A number too large for TOML is read as text; a seed is a TOML integer too.
    let digits = given
        .strip_prefix("the text \"")
        .and_then(|t| t.strip_suffix('"'))
        .is_some_and(|t| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()));
    if allowed.starts_with("a whole number") && (digits || key == "seed") {
        text += " up to 9223372036854775807 (2^63 − 1, the largest TOML integer)";
    }
    (key, text)
}

/// How serde's messages describe a TOML value ("string \"abc\"", "integer `3`").
fn serde_description(v: &toml::Value) -> String {
    match v {
        toml::Value::String(t) => format!("string {t:?}"),
        toml::Value::Integer(i) => format!("integer `{i}`"),
        // serde writes a float with a decimal point ("1e308" as `1000…0.0`).
        toml::Value::Float(f) if f.is_finite() && !f.to_string().contains('.') => {
            format!("floating point `{f}.0`")
        }
        toml::Value::Float(f) => format!("floating point `{f}`"),
        toml::Value::Boolean(b) => format!("boolean `{b}`"),
        toml::Value::Array(_) => "sequence".into(),
        toml::Value::Table(_) => "map".into(),
        toml::Value::Datetime(d) => d.to_string(),
    }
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
    if l.scene.name.trim().is_empty() {
        return Err(l.value_error("name", "must not be empty"));
    }
    let rho = l.scene.cement.density_g_cm3;
    let (lo, hi) = DENSITY_RANGE_G_CM3;
    if !(rho.is_finite() && rho >= lo && rho <= hi) {
        return Err(l.value_error(
            "cement.density_g_cm3",
            format!("must be a density in [{lo}, {hi}] g/cm³, got {rho}"),
        ));
    }
    l.psd()?;
    if let Some(i) = &l.scene.interface {
        match (i.shape, i.radius_um) {
            (Shape::Sphere, Some(r)) => positive(l, "interface.radius_um", r)?,
            (Shape::Sphere, None) => {
                return Err(l.value_error(
                    "interface.radius_um",
                    "shape = \"sphere\" needs the grain's radius, radius_um = … (µm, > 0)",
                ));
            }
            (Shape::Walls, Some(_)) => {
                return Err(l.value_error(
                    "interface.radius_um",
                    "is only used with shape = \"sphere\" (the walls are the box faces)",
                ));
            }
            (Shape::Walls, None) => {}
        }
    }
    if let Some(shape) = l.grain_shape()
        && l.has_table("hydration")
    {
        return Err(l.value_error(
            "hydration",
            format!(
                "[hydration] cannot run with [shape] kind = \"{}\": the concentric-sphere hydration model is a model of spheres (each grain a core of cement in shells of gel), and equivalent-volume spheres would not be an honest stand-in for angular grains; remove [hydration] or [shape] (or give kind = \"sphere\")",
                shape.kind.name()
            ),
        ));
    }
    Ok(())
}

/// Checks that `d` is a diameter in [`DIAMETER_RANGE_UM`], naming `key`.
fn diameter(l: &LoadedScene, key: &str, d: f64) -> Result<()> {
    let (lo, hi) = DIAMETER_RANGE_UM;
    if d.is_finite() && d >= lo && d <= hi {
        Ok(())
    } else {
        Err(l.value_error(
            key,
            format!("must be a diameter in [{lo}, {hi}] µm, got {d}"),
        ))
    }
}

/// Checks that `v` is a finite number > 0, naming `key`.
pub fn positive(l: &LoadedScene, key: &str, v: f64) -> Result<()> {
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
            diameter(l, &key("d_min_um"), lo)?;
            diameter(l, &key("d_max_um"), hi)?;
            if hi <= lo {
                return Err(l.value_error(
                    &key("d_max_um"),
                    format!("must exceed cement.d_min_um = {lo}, got {hi}"),
                ));
            }
            // G(d) = 1 − exp(−b dⁿ): the mass of the law between the two sizes, G(hi) − G(lo).
            let mass = (-b * lo.powf(n)).exp() - (-b * hi.powf(n)).exp();
            if mass.is_nan() || mass < MIN_LAW_MASS {
                return Err(l.value_error(
                    &key("b"),
                    format!(
                        "cement.n = {n} and cement.b = {b} put a mass fraction {mass:.3e} of the law 1 − exp(−b dⁿ) between cement.d_min_um = {lo} and cement.d_max_um = {hi} µm: at least {MIN_LAW_MASS} is needed to sample it (the PCA cement: n = 1.3, b = 0.0175)"
                    ),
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
                diameter(l, &key("d_um"), *d)?;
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
            check_edges(&d, 1).map_err(|m| l.value_error(&key("d_um"), m))?;
            for x in &d {
                diameter(l, &key("d_um"), *x)?;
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
    let (mut reader, headers) =
        crate::base::io::open_csv(path, "the sieve table that cement.file names")?;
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

    #[test]
    fn wc_to_phi_follows_the_seed_paper() {
        // w/c 0.3 with ρc 3.1: φ = 1/(1 + 0.93) = 0.518.
        assert!((volume_fraction_from_wc(0.3, 3.1) - 0.518_134_715).abs() < 1e-9);
        assert!(
            (wc_from_volume_fraction(volume_fraction_from_wc(0.2, 3.1), 3.1) - 0.2).abs() < 1e-12
        );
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

    #[test]
    fn type_errors_speak_the_scenes_language() {
        let table: toml::Table =
            toml::from_str("seed = \"2^63\"\n[mix]\nparticles = 1.5\n[x]\ndt = \"abc\"").unwrap();
        let (k, m) = plain_error(
            "",
            &table,
            "invalid type: floating point `1.5`, expected usize\nin `mix.particles`\n",
        );
        assert_eq!(
            (k.as_str(), m.as_str()),
            ("mix.particles", "got 1.5; allowed: a whole number ≥ 1")
        );
        let (k, m) = plain_error(
            "",
            &table,
            "invalid type: string \"2^63\", expected u64\nin `seed`",
        );
        assert_eq!(k, "seed");
        assert!(
            m.starts_with("got the text \"2^63\"; allowed: a whole number ≥ 0 up to"),
            "{m}"
        );
        // A flattened table loses the inner key: it is found by the value the message describes.
        let x = table["x"].as_table().unwrap();
        let (k, m) = plain_error("pack", x, "invalid type: string \"abc\", expected f64");
        assert_eq!(
            (k.as_str(), m.as_str()),
            ("pack.dt", "got the text \"abc\"; allowed: a number")
        );
        // An unknown key is named in full, with the closest known key.
        let (k, m) = plain_error("pack", x, "unknown field `d`, expected `dt`");
        assert_eq!(
            (k.as_str(), m.as_str()),
            (
                "pack.d",
                "unknown key pack.d: did you mean pack.dt?; [pack] takes dt"
            )
        );
        let (k, m) = plain_error(
            "",
            &table,
            "unknown field `particle`, expected one of `particles`, `water_cement`\nin `mix`",
        );
        assert_eq!(k, "mix.particle");
        assert!(
            m.starts_with("unknown key mix.particle: did you mean mix.particles?"),
            "{m}"
        );
        // Other messages pass through with their key.
        let (k, m) = plain_error("pack", x, "missing field `dt`");
        assert_eq!((k.as_str(), m.as_str()), ("pack", "missing field `dt`"));
        // A table-typed key speaks of a table, not of a Rust struct.
        let table: toml::Table = toml::from_str("cement = 3").unwrap();
        let (k, m) = plain_error(
            "",
            &table,
            "invalid type: integer `3`, expected struct Cement",
        );
        assert_eq!(
            (k.as_str(), m.as_str()),
            ("cement", "got 3; allowed: a table")
        );
    }

    #[test]
    fn a_cement_preset_can_be_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.toml");
        let write = |cement: &str| {
            std::fs::write(&path, format!("name = \"s\"\ncement = \"{cement}\"\n[mix]\nparticles = 10\nwater_cement = 0.4\n")).unwrap();
        };
        write("PCC");
        let by_name = read(Some(&path), &[]).unwrap();
        let preset: Cement =
            Cement::deserialize(toml::Value::Table(cement_preset("PCC").unwrap())).unwrap();
        assert_eq!(by_name.scene.cement, preset);
        write("PCX");
        let e = read(Some(&path), &[]).unwrap_err().to_string();
        assert!(
            e.contains("key `cement`") && e.contains("\"PCX\"") && e.contains("PCA, PCC"),
            "{e}"
        );
    }

    #[test]
    fn a_caption_names_the_scene_its_cement_mix_and_seed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.toml");
        let load = |core: &str| {
            std::fs::write(&path, format!("name = \"quick\"\nseed = 7\n{core}")).unwrap();
            read(Some(&path), &[]).unwrap()
        };
        let mix = "[mix]\nparticles = 10\nwater_cement = 0.4\n";
        let l = load(&format!("cement = \"PCA\"\n{mix}"));
        assert_eq!(l.caption(), "quick — PCA, w/c 0.40, seed 7");
        // The preset's numbers written out are the preset.
        let l = load(&format!(
            "[cement]\npsd = \"rosin-rammler\"\nn = 1.4\nb = 0.033\nd_min_um = 1.9\nd_max_um = 50.0\n{mix}"
        ));
        assert_eq!(l.caption(), "quick — PCC, w/c 0.40, seed 7");
        let l = load(&format!(
            "[cement]\npsd = \"rosin-rammler\"\nn = 1.3\nb = 0.02\nd_min_um = 1.9\nd_max_um = 50.0\n{mix}"
        ));
        assert_eq!(
            l.caption(),
            "quick — Rosin–Rammler n 1.3, b 0.02, 1.9–50 µm, w/c 0.40, seed 7"
        );
        let l = load(
            "[cement]\npsd = \"mono\"\nd_um = 10.0\ndensity_g_cm3 = 3.15\n\
             [mix]\nparticles = 10\nvolume_fraction = 0.5\n",
        );
        // w/c = (1 − φ)/φ · ρw/ρc = 1/3.15.
        assert_eq!(
            l.caption(),
            "quick — mono 10 µm, ρc 3.15 g/cm³, φ 0.500 (w/c 0.317), seed 7"
        );
        let l = load(
            "[cement]\npsd = \"fractions\"\nd_um = [5.0, 10.0]\nmass_fraction = [0.5, 0.5]\n\
             [mix]\nparticles = 10\nvolume_fraction = \"jammed\"\n",
        );
        assert_eq!(l.caption(), "quick — sizes 5, 10 µm, φ jammed, seed 7");
        // Grains name their shape; kind = "sphere" is the spheres' caption.
        let l = load(&format!(
            "cement = \"PCA\"\n{mix}[shape]\nkind = \"cement\"\n"
        ));
        assert_eq!(l.caption(), "quick — PCA, w/c 0.40, shape cement, seed 7");
        let l = load(&format!(
            "cement = \"PCA\"\n{mix}[shape]\nkind = \"sphere\"\n"
        ));
        assert_eq!(l.caption(), "quick — PCA, w/c 0.40, seed 7");
        assert_eq!(caption("study", &[]), "study");
    }
}
