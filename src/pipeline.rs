//! The run: stages in order, the resolved scene and `manifest.json` in the output folder.
//!
//! A stage is one type implementing [`Stage`] in its own file, registered by one line in [`STAGES`]. A stage
//! runs when its scene table is present ([`Stage::wanted`]); the packing stage always runs, since every
//! other stage works on its packing. Each stage returns its key results, which go into `manifest.json`
//! with its wall time, the spacepack version, the resolved seed and the SHA-256 of the resolved scene. A
//! failed run still writes the manifest, with `status = "failed"` and the error.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use serde_json::{Map, Value};
use sha2::{Digest, Sha256};

use crate::error::Result;
use crate::io::{ensure_dir, write_json_atomic, write_string_atomic};
use crate::packing::Packing;
use crate::scene::{LoadedScene, Scene};

/// One step of a run.
pub trait Stage: Sync {
    /// The stage's name in the manifest and in `--only`-style subcommands.
    fn name(&self) -> &'static str;
    /// Whether the scene asks for this stage.
    fn wanted(&self, scene: &Scene) -> bool;
    /// Does the work, writing files into `ctx.out`; returns the key results for the manifest.
    fn run(&self, ctx: &mut RunContext) -> Result<Value>;
}

/// The registered stages, in the order they run.
pub const STAGES: &[&dyn Stage] = &[
    &crate::pack::PackStage,
    &crate::configuration::ConfigurationStage,
    &crate::sections::SectionsStage,
    &crate::hydrate::HydrationStage, // [hydration]
];

/// What the stages share.
pub struct RunContext<'a> {
    pub scene: &'a LoadedScene,
    /// The output folder.
    pub out: PathBuf,
    /// The packing, once the packing stage has made or read it.
    pub packing: Option<Packing>,
}

impl RunContext<'_> {
    /// The packing (the packing stage always runs first).
    pub fn packing(&self) -> &Packing {
        self.packing
            .as_ref()
            .expect("the packing stage runs before every other stage")
    }
}

/// `manifest.json`.
#[derive(Debug, Serialize)]
pub struct Manifest {
    pub spacepack_version: &'static str,
    pub scene_name: String,
    pub scene_source: String,
    /// SHA-256 of the resolved scene (`scene.toml` in the output folder).
    pub scene_sha256: String,
    pub seed: u64,
    /// True when the scene had no seed and this one was generated.
    pub seed_generated: bool,
    /// Threads of the worker pool (results do not depend on it).
    pub threads: usize,
    /// "ok" or "failed".
    pub status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The `quality` preset and the keys it filled (absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality: Option<crate::quality::Applied>,
    /// Wall time of each stage that ran, seconds.
    pub wall_time_s: Map<String, Value>,
    /// Peak resident memory of the process so far, MiB (Linux `VmHWM`; absent elsewhere).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_memory_mib: Option<f64>,
    /// Key results of each stage.
    pub results: Map<String, Value>,
}

/// Runs the scene's stages into `out`. With `only`, runs just the named stages (and the packing stage).
pub fn run(scene: &LoadedScene, out: &Path, only: Option<&[&str]>) -> Result<Manifest> {
    ensure_dir(out)?;
    if let Some(q) = scene.quality.quality {
        tracing::info!(
            "quality = \"{}\": filled {}{}",
            q.as_str(),
            if scene.quality.filled.is_empty() {
                "nothing".to_string()
            } else {
                scene.quality.filled.join(", ")
            },
            if scene.quality.kept.is_empty() {
                String::new()
            } else {
                format!("; the scene's own {} kept", scene.quality.kept.join(", "))
            }
        );
    }
    let resolved = scene.to_toml();
    write_string_atomic(&out.join("scene.toml"), &resolved)?;
    let mut manifest = Manifest {
        spacepack_version: env!("CARGO_PKG_VERSION"),
        scene_name: scene.scene.name.clone(),
        scene_source: scene.source.clone(),
        scene_sha256: format!("{:x}", Sha256::digest(resolved.as_bytes())),
        seed: scene.seed(),
        seed_generated: scene.seed_generated,
        threads: rayon::current_num_threads(),
        status: "ok",
        error: None,
        quality: scene
            .quality
            .quality
            .is_some()
            .then(|| scene.quality.clone()),
        wall_time_s: Map::new(),
        peak_memory_mib: None,
        results: Map::new(),
    };
    let mut ctx = RunContext {
        scene,
        out: out.to_path_buf(),
        packing: None,
    };
    for stage in STAGES {
        let name = stage.name();
        let selected = only.is_none_or(|o| o.contains(&name));
        if name != crate::pack::PackStage.name() && !(selected && stage.wanted(&scene.scene)) {
            continue;
        }
        tracing::info!("stage {name}");
        let start = Instant::now();
        let outcome = stage.run(&mut ctx);
        manifest
            .wall_time_s
            .insert(name.into(), Value::from(start.elapsed().as_secs_f64()));
        match outcome {
            Ok(results) => {
                manifest.results.insert(name.into(), results);
            }
            Err(e) => {
                manifest.status = "failed";
                manifest.error = Some(e.to_string());
                manifest.peak_memory_mib = peak_memory_mib();
                write_json_atomic(&out.join("manifest.json"), &manifest)?;
                return Err(e);
            }
        }
    }
    manifest.peak_memory_mib = peak_memory_mib();
    write_json_atomic(&out.join("manifest.json"), &manifest)?;
    Ok(manifest)
}

/// The peak resident set size of this process, MiB: `VmHWM` of `/proc/self/status` (Linux only).
pub fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}
