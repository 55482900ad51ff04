//! Quality presets: `quality = "draft" | "standard" | "fine" | "reference"` at the top of a scene.
//!
//! A preset is a named value for every scene key that trades speed for accuracy. It fills only the keys
//! the scene (after `--set` overrides) leaves out, and only in the tables the scene has: explicit keys
//! always win, and a preset never adds a stage. The packing keys go only to the methods that read them
//! (`dt` and `shrink_rate` to compaction alone: the settle step follows from gravity and r_min).
//!
//! | key | draft | standard | fine | reference |
//! |---|---|---|---|---|
//! | `pack.dt` (s, compaction) | 1/30 | 1/60 | 1/120 | 1/240 |
//! | `pack.solver_iterations` | 2 | 4 | 8 | 16 |
//! | `pack.shrink_rate` (compaction) | adaptive | adaptive | 0.05 | 0.025 |
//! | `pack.max_overlap` | 0.02 | 0.01 | 0.005 | 0.002 |
//! | `pack.relax_kinetic_energy` | 1e-5 | 1e-6 | 1e-7 | 1e-8 |
//! | `hydration.tessellation_order` | 2 | 3 | 4 | 6 |
//! | `hydration.steps_per_decade` | 20 | 50 | 100 | 200 |
//! | `hydration.dt_h` (h) | 1 | 0.5 | 0.25 | 0.1 |
//! | `hydration.voxel_um` (µm) | 2 | 1 | 0.5 | 0.5 |
//! | `hydration.section_px` | 400 | 800 | 1600 | 1600 |
//! | `sections.spacing_um` (µm) | 1 | 0.5 | 0.25 | 0.05 |
//! | `sections.points_per_side` | 10 | 20 | 40 | 80 |
//! | `sections.lines_per_direction` | 5 | 10 | 20 | 40 |
//! | `sections.image_px` | 500 | 1000 | 2000 | 2000 |
//!
//! `standard` is exactly the documented defaults, so a scene without `quality` runs as `standard` (a unit
//! test holds the two together). Where the values come from (README, "Speed and accuracy"): the packer's
//! bench sweeps (10,000 PCA spheres to w/c 0.30: dt = 1/30 and 2 solver iterations end as valid as the
//! defaults in fewer steps; a fixed wall travel of 0.05 r_min cuts the transient overlap from 0.04 to
//! 0.005), the hydration bench (α(28 d) error roughly proportional to the step, +0.005 at 20 steps per decade,
//! +0.0007 at 100; α(10 y) moves by 0.01 between k = 1 and 6) and the sections bench (1,000 planes in
//! 0.2 s, so fine spacings are cheap). `reference` is the far finer setting `spacepack tradeoff`
//! measures the others against; the voxel edge stays at 0.5 µm there, since the pore grid's memory grows
//! as the cube of its inverse.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A quality preset.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Quality {
    Draft,
    Standard,
    Fine,
    Reference,
}

impl Quality {
    /// Every preset, coarsest first.
    pub const ALL: [Quality; 4] = [
        Quality::Draft,
        Quality::Standard,
        Quality::Fine,
        Quality::Reference,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Quality::Draft => "draft",
            Quality::Standard => "standard",
            Quality::Fine => "fine",
            Quality::Reference => "reference",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Which scenes a key applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Applies {
    /// `[pack]` with method = "compaction".
    Compaction,
    /// `[pack]` with method = "compaction" or "settle".
    Dynamic,
    /// The table of the key, when the scene has it.
    Table,
}

/// A preset value.
#[derive(Debug, Clone, Copy)]
enum V {
    F(f64),
    I(i64),
    S(&'static str),
}

impl V {
    fn toml(self) -> toml::Value {
        match self {
            V::F(x) => toml::Value::Float(x),
            V::I(x) => toml::Value::Integer(x),
            V::S(s) => toml::Value::String(s.into()),
        }
    }
}

/// One knob: table, key, where it applies, and its value at draft, standard, fine and reference.
struct Knob {
    table: &'static str,
    key: &'static str,
    applies: Applies,
    values: [V; 4],
}

const fn knob(table: &'static str, key: &'static str, applies: Applies, values: [V; 4]) -> Knob {
    Knob {
        table,
        key,
        applies,
        values,
    }
}

use Applies::{Compaction, Dynamic, Table};
use V::{F, I, S};

/// The presets (see the module documentation for the table and the measurements behind it).
const KNOBS: &[Knob] = &[
    knob(
        "pack",
        "dt",
        Compaction,
        [F(1.0 / 30.0), F(1.0 / 60.0), F(1.0 / 120.0), F(1.0 / 240.0)],
    ),
    knob(
        "pack",
        "solver_iterations",
        Dynamic,
        [I(2), I(4), I(8), I(16)],
    ),
    knob(
        "pack",
        "shrink_rate",
        Compaction,
        [S("adaptive"), S("adaptive"), F(0.05), F(0.025)],
    ),
    knob(
        "pack",
        "max_overlap",
        Dynamic,
        [F(0.02), F(0.01), F(0.005), F(0.002)],
    ),
    knob(
        "pack",
        "relax_kinetic_energy",
        Dynamic,
        [F(1e-5), F(1e-6), F(1e-7), F(1e-8)],
    ),
    knob(
        "hydration",
        "tessellation_order",
        Table,
        [I(2), I(3), I(4), I(6)],
    ),
    knob(
        "hydration",
        "steps_per_decade",
        Table,
        [F(20.0), F(50.0), F(100.0), F(200.0)],
    ),
    knob(
        "hydration",
        "dt_h",
        Table,
        [F(1.0), F(0.5), F(0.25), F(0.1)],
    ),
    knob(
        "hydration",
        "voxel_um",
        Table,
        [F(2.0), F(1.0), F(0.5), F(0.5)],
    ),
    knob(
        "hydration",
        "section_px",
        Table,
        [I(400), I(800), I(1600), I(1600)],
    ),
    knob(
        "sections",
        "spacing_um",
        Table,
        [F(1.0), F(0.5), F(0.25), F(0.05)],
    ),
    knob(
        "sections",
        "points_per_side",
        Table,
        [I(10), I(20), I(40), I(80)],
    ),
    knob(
        "sections",
        "lines_per_direction",
        Table,
        [I(5), I(10), I(20), I(40)],
    ),
    knob(
        "sections",
        "image_px",
        Table,
        [I(500), I(1000), I(2000), I(2000)],
    ),
];

/// What a preset did to a scene.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Applied {
    /// The preset, or None when the scene has no `quality`.
    pub quality: Option<Quality>,
    /// Dotted keys the preset filled in.
    pub filled: Vec<String>,
    /// Dotted keys the preset would set but the scene gives explicitly (they keep the scene's value).
    pub kept: Vec<String>,
}

/// Reads `quality` from a scene table and fills the preset's keys the scene leaves out; `source` names the
/// scene in errors.
pub fn apply(table: &mut toml::Table, source: &str) -> Result<Applied> {
    let quality = match table.get("quality") {
        None => return Ok(Applied::default()),
        Some(v) => v
            .clone()
            .try_into::<Quality>()
            .map_err(|_| Error::SceneValue {
                file: source.into(),
                key: "quality".into(),
                message: format!(
                    "must be one of \"draft\", \"standard\", \"fine\" or \"reference\", got {v}"
                ),
            })?,
    };
    let method = table
        .get("pack")
        .and_then(|p| p.get("method"))
        .and_then(|m| m.as_str())
        .unwrap_or_default()
        .to_string();
    let mut applied = Applied {
        quality: Some(quality),
        ..Applied::default()
    };
    for k in KNOBS {
        let wanted = match k.applies {
            Compaction => method == "compaction",
            Dynamic => method == "compaction" || method == "settle",
            Table => true,
        };
        let Some(toml::Value::Table(t)) = table.get_mut(k.table) else {
            continue;
        };
        if !wanted {
            continue;
        }
        let name = format!("{}.{}", k.table, k.key);
        if t.contains_key(k.key) {
            applied.kept.push(name);
        } else {
            t.insert(k.key.into(), k.values[quality.index()].toml());
            applied.filled.push(name);
        }
    }
    Ok(applied)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{LoadedScene, Scene};

    const BASE: &str = r#"
name = "q"
seed = 1
[cement]
psd = "mono"
d_um = 5
[mix]
particles = 20
water_cement = 0.5
[pack]
method = "compaction"
[sections]
[hydration]
"#;

    fn loaded(text: &str) -> LoadedScene {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.toml");
        std::fs::write(&path, text).unwrap();
        crate::scene::load(Some(&path), &[]).unwrap()
    }

    #[test]
    fn standard_is_the_defaults() {
        let plain = loaded(BASE);
        let standard = loaded(&format!("quality = \"standard\"\n{BASE}"));
        assert_eq!(standard.quality.filled.len(), KNOBS.len());
        let (a, b) = (&plain.scene, &standard.scene);
        assert_eq!(a.sections, b.sections);
        assert_eq!(a.hydration, b.hydration);
        let (sa, sb) = (
            crate::compaction::Settings::of(&plain),
            crate::compaction::Settings::of(&standard),
        );
        assert_eq!(format!("{sa:?}"), format!("{sb:?}"));
    }

    #[test]
    fn explicit_keys_win_and_absent_tables_stay_absent() {
        let text = format!("quality = \"draft\"\n{BASE}")
            .replace("[sections]\n", "[sections]\nspacing_um = 0.3\n")
            .replace("[hydration]\n", "");
        let l = loaded(&text);
        let s: &Scene = &l.scene;
        assert_eq!(s.sections.as_ref().unwrap().spacing_um, 0.3);
        assert_eq!(s.sections.as_ref().unwrap().image_px, 500);
        assert!(s.hydration.is_none());
        assert_eq!(s.pack.dt, Some(1.0 / 30.0));
        assert!(l.quality.kept.contains(&"sections.spacing_um".to_string()));
        assert!(!l.quality.filled.iter().any(|k| k.starts_with("hydration.")));
    }

    #[test]
    fn packing_keys_go_only_to_the_methods_that_read_them() {
        let rsa =
            loaded(&format!("quality = \"fine\"\n{BASE}").replace("\"compaction\"", "\"rsa\""));
        assert!(rsa.scene.pack.dt.is_none() && rsa.scene.pack.solver_iterations.is_none());
        assert_eq!(rsa.scene.sections.as_ref().unwrap().spacing_um, 0.25);
        let settle = format!("quality = \"fine\"\n{BASE}")
            .replace("\"compaction\"", "\"settle\"\nbox_um = [30, 30, 60]")
            .replace("water_cement = 0.5\n", "");
        let settle = loaded(&settle);
        assert!(settle.scene.pack.dt.is_none() && settle.scene.pack.shrink_rate.is_none());
        assert_eq!(settle.scene.pack.solver_iterations, Some(8));
    }

    #[test]
    fn an_unknown_quality_names_the_key_and_the_choices() {
        let mut t: toml::Table = toml::from_str("quality = \"best\"").unwrap();
        let e = apply(&mut t, "s.toml").unwrap_err().to_string();
        assert!(
            e.contains("s.toml") && e.contains("`quality`") && e.contains("\"fine\""),
            "{e}"
        );
    }

    #[test]
    fn the_presets_are_ordered_coarse_to_fine() {
        // Every numeric knob moves monotonically from draft to reference (never back).
        for k in KNOBS {
            let nums: Vec<f64> = k
                .values
                .iter()
                .filter_map(|v| match v {
                    F(x) => Some(*x),
                    I(x) => Some(*x as f64),
                    S(_) => None,
                })
                .collect();
            let up = nums.windows(2).all(|w| w[1] >= w[0]);
            let down = nums.windows(2).all(|w| w[1] <= w[0]);
            assert!(up || down, "{}.{}", k.table, k.key);
        }
    }
}
