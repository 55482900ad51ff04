//! `spacepack bench-pack`: the speed–accuracy benchmark of the dynamic packer (run it from a `--release`
//! build).
//!
//! For each particle count and each value of each swept key (one key at a time, the others at the scene's
//! values) the scene is compacted and one row is written to `bench.csv` in the output folder: `particles`,
//! `key`, `value`, `status` (ok or the error), `wall_s` (wall time of the whole packing, s), `steps`,
//! `ms_per_step` (wall), `peak_overlap` (the largest pair or wall overlap during the compression),
//! `max_overlap` and `mean_overlap` (relative to the smaller radius, after the relaxation), `phi_error` ((φ_corrected − φ_target)/φ_target) and `contacts`. A Markdown table of the
//! same rows goes to standard output.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use crate::base::error::Result;
use crate::base::io::{ensure_dir, write_atomic};
use crate::geometry::contacts::CONTACT_TOLERANCE_REL;
use crate::geometry::contacts::diagnose;

/// One benchmark row.
#[derive(Debug, Clone)]
pub struct BenchRow {
    pub particles: usize,
    pub key: String,
    pub value: String,
    pub status: String,
    pub wall_s: f64,
    pub steps: u64,
    pub ms_per_step: f64,
    pub peak_overlap: f64,
    pub max_overlap: f64,
    pub mean_overlap: f64,
    pub phi_error: f64,
    pub contacts: usize,
}

/// Runs the sweep. `sweeps` are `key=v1,v2,…` with keys of `[pack]` (`dt`, `solver_iterations`,
/// `shrink_rate`, …); an empty list runs the scene as it is.
pub fn run(
    scene_path: &Path,
    overrides: &[String],
    particles: &[usize],
    sweeps: &[String],
    out: &Path,
) -> Result<Vec<BenchRow>> {
    ensure_dir(out)?;
    println!(
        "| N | setting | wall s | steps | ms/step | peak overlap | final max overlap | final mean overlap | φ error | contacts | status |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut cases: Vec<(String, String)> = vec![("base".into(), "-".into())];
    for s in sweeps {
        let (key, values) = s.split_once('=').ok_or_else(|| crate::Error::Override {
            arg: s.clone(),
            message: "expected key=v1,v2,…".into(),
        })?;
        for v in values.split(',') {
            cases.push((key.trim().to_string(), v.trim().to_string()));
        }
    }
    let mut rows = Vec::new();
    for &n in particles {
        for (key, value) in &cases {
            let mut set = overrides.to_vec();
            set.push(format!("mix.particles={n}"));
            if key != "base" {
                set.push(format!("pack.{key}={value}"));
            }
            let loaded = crate::stages::load_scene(Some(scene_path), &set)?;
            if loaded.jammed() {
                return Err(loaded.value_error(
                    "mix.volume_fraction",
                    "bench-pack measures the error against a target φ, which \"jammed\" has not: give a number or water_cement (bench-jamming measures jamming)",
                ));
            }
            let target = loaded.target_fraction()?;
            let dir = out.join(format!("n{n}-{key}-{value}").replace(['"', '/'], ""));
            ensure_dir(&dir)?;
            let t = Instant::now();
            let (method, params) = crate::stages::pack::scene_method(&loaded)?;
            let result = method.pack(&params, &loaded, &dir);
            let wall = t.elapsed().as_secs_f64();
            let row = match result {
                Ok(r) => {
                    let d = diagnose(&r.packing, CONTACT_TOLERANCE_REL);
                    let m = &r.results["dynamics"];
                    let steps = m["steps_compression"].as_u64().unwrap_or(0)
                        + m["steps_hold"].as_u64().unwrap_or(0);
                    BenchRow {
                        particles: n,
                        key: key.clone(),
                        value: value.clone(),
                        status: "ok".into(),
                        wall_s: wall,
                        steps,
                        ms_per_step: 1e3 * wall / steps.max(1) as f64,
                        peak_overlap: m["peak_overlap_during_compression"]
                            .as_f64()
                            .unwrap_or(f64::NAN),
                        max_overlap: d.max_overlap_rel.max(d.max_wall_penetration_rel),
                        mean_overlap: d.mean_overlap_rel,
                        phi_error: (d.volume_fraction_corrected - target) / target,
                        contacts: d.contacts,
                    }
                }
                Err(e) => BenchRow {
                    particles: n,
                    key: key.clone(),
                    value: value.clone(),
                    status: e.to_string().replace(',', ";"),
                    wall_s: wall,
                    steps: 0,
                    ms_per_step: f64::NAN,
                    peak_overlap: f64::NAN,
                    max_overlap: f64::NAN,
                    mean_overlap: f64::NAN,
                    phi_error: f64::NAN,
                    contacts: 0,
                },
            };
            println!(
                "| {} | {} = {} | {:.1} | {} | {:.2} | {:.3} | {:.2e} | {:.2e} | {:+.2e} | {} | {} |",
                row.particles,
                row.key,
                row.value,
                row.wall_s,
                row.steps,
                row.ms_per_step,
                row.peak_overlap,
                row.max_overlap,
                row.mean_overlap,
                row.phi_error,
                row.contacts,
                if row.status == "ok" { "ok" } else { "failed" }
            );
            rows.push(row);
            write_table(&out.join("bench.csv"), &rows)?;
        }
    }
    Ok(rows)
}

fn write_table(path: &Path, rows: &[BenchRow]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "particles,key,value,status,wall_s,steps,ms_per_step,peak_overlap,max_overlap,mean_overlap,phi_error,contacts"
        )?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                r.particles,
                r.key,
                r.value.replace(',', ";"),
                r.status,
                r.wall_s,
                r.steps,
                r.ms_per_step,
                r.peak_overlap,
                r.max_overlap,
                r.mean_overlap,
                r.phi_error,
                r.contacts
            )?;
        }
        Ok(())
    })
}
