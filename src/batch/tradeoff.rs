//! `spacepack tradeoff`: the speed/accuracy frontier of a user's own scene.
//!
//! Runs the scene at each [`Quality`] preset (draft, standard, fine) and at `reference`, far finer than
//! fine, every run with the same seed, each as its own `spacepack run` process in `<out>/<quality>/` (so
//! that its peak memory is its own), and compares each headline result with the reference's:
//!
//! * packing: the final volume fraction φ (`volume_fraction_corrected`, overlaps subtracted), the largest
//!   overlap (pair or wall, relative to the smaller radius) and the contacts per sphere (gap ≤ 1 % of the
//!   smaller radius): |x − x_ref|;
//! * sections: the profiles of the area fraction A_A (= V_V) and of the mean free path λ = 4(1 − A_A)/S_V
//!   (µm): the largest |p(d) − p_ref(d)| over the reference's section distances d that the coarser profile
//!   spans from the coarsest preset's first section on (so every preset is compared over the same
//!   distances; λ diverges at the wall), A_A and S_V of p linear between its sections and λ from them, once
//!   for single sections (λ also relative, max |Δλ|/λ_ref) and once
//!   for the profiles pooled over the scene's `itz_smoothing_um` window (the rule of
//!   [`crate::models::stereology::Profile::smoothed`]); the ITZ thickness of the area fraction (µm), and the largest
//!   |Δ thickness| over the quantities of `itz_thickness.csv` that settle in both runs;
//! * hydration: α at each snapshot time, |α − α_ref|, and the largest of them.
//!
//! Different time steps give different (equally valid) packings, so for a dynamic packing the profile and
//! ITZ errors hold the realisation-to-realisation scatter as well as the discretisation error; the
//! reference row (errors 0 by definition) is in the table. `wall_s` is the sum of the run's stage wall
//! times (manifest.json) and `peak_memory_mib` its peak resident memory (`VmHWM`).
//!
//! Outputs in `<out>`: `tradeoff.csv` (one row per preset; columns in the guide, "Speed and accuracy") and
//! `tradeoff.png`/`.svg` (log10 error against wall time on a log axis). A preset whose `manifest.json` already
//! holds a finished run of the same resolved scene (same SHA-256) is not run again, so an interrupted
//! tradeoff resumes (a scene without a seed takes the one its first runs drew).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use sha2::{Digest, Sha256};

use crate::base::error::{Error, Result};
use crate::base::io::{cell, ensure_dir, write_atomic};
use crate::batch::collect::{Table, read_table};
use crate::models::stereology::pooling_windows;
use crate::render::plot::{Chart, Series, line_chart};
use crate::scene::LoadedScene;
use crate::scene::quality::Quality;

/// How to run the presets.
#[derive(Debug, Clone)]
pub struct Options {
    /// The scene file (None: the built-in quickstart).
    pub scene: Option<PathBuf>,
    /// `--set` overrides applied to every run.
    pub overrides: Vec<String>,
    /// The output folder.
    pub out: PathBuf,
    /// The `spacepack` binary that runs each preset.
    pub exe: PathBuf,
    /// `--threads` for each run.
    pub threads: Option<usize>,
    /// Run each preset with `-q` (else its log and progress bar show, as for `spacepack run`).
    pub quiet: bool,
}

/// One section row of `profile.csv`: distance (µm), planes pooled, A_A, S_V (1/µm).
#[derive(Debug, Clone, Copy)]
struct Section {
    d: f64,
    planes: f64,
    area: Option<f64>,
    sv: Option<f64>,
}

/// What one run measured.
#[derive(Debug, Clone, Default)]
struct Measured {
    status: String,
    wall_s: Option<f64>,
    peak_memory_mib: Option<f64>,
    phi: Option<f64>,
    max_overlap: Option<f64>,
    coordination: Option<f64>,
    sections: Vec<Section>,
    smoothed: Vec<Section>,
    /// The ITZ table: quantity and thickness (None: not settled).
    itz: Vec<(String, Option<f64>)>,
    alpha: Vec<(f64, f64)>,
}

/// One row of `tradeoff.csv`.
#[derive(Debug, Clone)]
pub struct TradeoffRow {
    pub quality: Quality,
    /// "ok", or "failed: <error>".
    pub status: String,
    pub wall_s: Option<f64>,
    pub peak_memory_mib: Option<f64>,
    pub phi: Option<f64>,
    pub phi_error: Option<f64>,
    pub max_overlap: Option<f64>,
    pub max_overlap_error: Option<f64>,
    /// Contacts per sphere (gap ≤ 1 % of the smaller radius, as in manifest.json).
    pub coordination: Option<f64>,
    pub coordination_error: Option<f64>,
    pub vv_profile_error: Option<f64>,
    pub vv_profile_smoothed_error: Option<f64>,
    pub lambda_profile_error_um: Option<f64>,
    pub lambda_profile_smoothed_error_um: Option<f64>,
    /// max |Δλ|/λ_ref over the single sections.
    pub lambda_profile_relative_error: Option<f64>,
    pub itz_thickness_um: Option<f64>,
    pub itz_thickness_error_um: Option<f64>,
    /// (snapshot time h, α, |α − α_ref|).
    pub alpha: Vec<(f64, f64, Option<f64>)>,
    pub alpha_max_error: Option<f64>,
}

/// The measured frontier.
#[derive(Debug, Clone)]
pub struct Tradeoff {
    pub rows: Vec<TradeoffRow>,
    pub csv: PathBuf,
    pub plot: PathBuf,
}

/// The frontier as a Markdown table (what `spacepack tradeoff` prints).
pub fn markdown(t: &Tradeoff) -> String {
    use std::fmt::Write as _;
    let f = |v: Option<f64>| v.map_or("–".to_string(), |x| format!("{x:.3}"));
    let e = |v: Option<f64>| v.map_or("–".to_string(), |x| format!("{x:.2e}"));
    let mut s = String::from(
        "| quality | wall s | peak MiB | φ error | max overlap | contacts/sphere error | V_V profile error (single / pooled) | λ profile error, µm (single / pooled) | ITZ thickness error, µm | largest α error |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &t.rows {
        writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} / {} | {} / {} | {} | {} |",
            r.quality.as_str(),
            f(r.wall_s),
            f(r.peak_memory_mib),
            e(r.phi_error),
            e(r.max_overlap),
            f(r.coordination_error),
            e(r.vv_profile_error),
            e(r.vv_profile_smoothed_error),
            e(r.lambda_profile_error_um),
            e(r.lambda_profile_smoothed_error_um),
            f(r.itz_thickness_error_um),
            e(r.alpha_max_error),
        )
        .expect("writing to a String");
    }
    s
}

/// Runs every preset and writes `tradeoff.csv` and the plot. Fails (after writing them) when a run failed.
pub fn run(o: &Options) -> Result<Tradeoff> {
    let base = crate::stages::load_scene(o.scene.as_deref(), &o.overrides)?;
    ensure_dir(&o.out)?;
    // One seed for every preset; a scene without one resumes with the seed its first runs drew.
    let seed = if base.seed_generated {
        Quality::ALL
            .iter()
            .find_map(|q| {
                read_json(&o.out.join(q.as_str()).join("manifest.json"))?["seed"].as_u64()
            })
            .unwrap_or(base.seed())
    } else {
        base.seed()
    };
    let mut measured = Vec::new();
    let mut kept = Vec::new();
    for (i, q) in Quality::ALL.into_iter().enumerate() {
        let mut set = o.overrides.clone();
        set.push(format!("seed={seed}"));
        set.push(format!("quality=\"{}\"", q.as_str()));
        let loaded = crate::stages::load_scene(o.scene.as_deref(), &set)?;
        if q == Quality::Standard {
            kept = loaded.quality.kept.clone();
        }
        let dir = o.out.join(q.as_str());
        let sha = format!("{:x}", Sha256::digest(loaded.to_toml().as_bytes()));
        if finished(&dir, &sha) {
            tracing::info!(
                "tradeoff {}/4: {} already measured in {}",
                i + 1,
                q.as_str(),
                dir.display()
            );
        } else {
            tracing::info!(
                "tradeoff {}/4: running {} into {}",
                i + 1,
                q.as_str(),
                dir.display()
            );
            spawn(o, &set, &dir)?;
            // A child refused before it ran leaves any earlier manifest in place: measure only this run's.
            let m = read_json(&dir.join("manifest.json"));
            if !m
                .as_ref()
                .is_some_and(|m| m["scene_sha256"] == sha.as_str() && m["status"] != "running")
            {
                return Err(Error::Run {
                    stage: "tradeoff",
                    message: format!(
                        "the {} run in {} wrote no manifest of its own (it was refused or stopped before its first stage): run it alone to see why",
                        q.as_str(),
                        dir.display()
                    ),
                });
            }
        }
        measured.push(measure(&dir, &loaded)?);
    }
    if !kept.is_empty() {
        tracing::warn!(
            "the scene sets {} itself: every preset keeps those values, so this tradeoff does not measure them",
            kept.join(", ")
        );
    }
    let reference = measured.last().expect("four presets").clone();
    let from = measured
        .iter()
        .filter_map(|m| m.sections.first().map(|s| s.d))
        .fold(0.0, f64::max);
    let rows: Vec<TradeoffRow> = Quality::ALL
        .into_iter()
        .zip(&measured)
        .map(|(q, m)| compare(q, m, &reference, from))
        .collect();
    let csv = o.out.join("tradeoff.csv");
    write_csv(&csv, &rows)?;
    let plot = o.out.join("tradeoff.png");
    let mut parts: Vec<String> = base.identity().into_iter().map(|p| p.1).collect();
    parts.push(format!("seed {seed}"));
    let run = crate::scene::caption(&base.scene.name, &parts);
    write_plot(&plot, &o.out.join("tradeoff.svg"), &rows, &run)?;
    let failed: Vec<String> = rows
        .iter()
        .filter(|r| r.status != "ok")
        .map(|r| format!("{} ({})", r.quality.as_str(), r.status))
        .collect();
    if !failed.is_empty() {
        return Err(Error::Run {
            stage: "tradeoff",
            message: format!(
                "{} run(s) failed, see {}: {}",
                failed.len(),
                csv.display(),
                failed.join("; ")
            ),
        });
    }
    Ok(Tradeoff { rows, csv, plot })
}

fn read_json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Whether `dir` holds a finished run of the resolved scene with this SHA-256.
fn finished(dir: &Path, sha: &str) -> bool {
    read_json(&dir.join("manifest.json"))
        .is_some_and(|m| m["status"] == "ok" && m["scene_sha256"] == sha)
}

fn spawn(o: &Options, set: &[String], dir: &Path) -> Result<()> {
    let mut cmd = Command::new(&o.exe);
    if o.quiet {
        cmd.arg("-q");
    }
    if let Some(n) = o.threads {
        cmd.arg("--threads").arg(n.to_string());
    }
    cmd.arg("run");
    if let Some(s) = &o.scene {
        cmd.arg(s);
    }
    cmd.arg("--out").arg(dir);
    for s in set {
        cmd.arg("--set").arg(s);
    }
    let status = cmd.status().map_err(|e| Error::Run {
        stage: "tradeoff",
        message: format!("cannot start {}: {e}", o.exe.display()),
    })?;
    if !status.success() && !dir.join("manifest.json").exists() {
        return Err(Error::Run {
            stage: "tradeoff",
            message: format!(
                "{} ended with {status} before writing its manifest",
                dir.display()
            ),
        });
    }
    Ok(())
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

/// Reads one run's results from its folder.
fn measure(dir: &Path, scene: &LoadedScene) -> Result<Measured> {
    let manifest_path = dir.join("manifest.json");
    let m = read_json(&manifest_path).ok_or_else(|| Error::InputFile {
        file: manifest_path.clone(),
        message: "missing or not JSON: the run did not finish".into(),
    })?;
    let status = if m["status"] == "ok" {
        "ok".to_string()
    } else {
        format!("failed: {}", m["error"].as_str().unwrap_or("unknown error"))
    };
    let r = &m["results"];
    let diag = &r["pack"]["diagnostics"];
    let mut out = Measured {
        status,
        wall_s: m["wall_time_s"]
            .as_object()
            .map(|w| w.values().filter_map(num).sum()),
        peak_memory_mib: num(&m["peak_memory_mib"]),
        phi: num(&diag["volume_fraction_corrected"]),
        max_overlap: num(&diag["max_overlap_rel"])
            .zip(num(&diag["max_wall_penetration_rel"]))
            .map(|(a, b)| a.max(b)),
        coordination: num(&diag["coordination"]),
        ..Measured::default()
    };
    if let Some(t) = scene
        .typed::<crate::stages::sections::SectionsTable>("sections")?
        .filter(|_| r["sections"].is_object())
    {
        out.sections = read_profile(&dir.join("profile.csv"))?;
        let axis = match r["sections"]["axis"].as_str() {
            Some("y") => 1,
            Some("z") => 2,
            _ => 0,
        };
        let edge = num(&r["pack"]["box_max_um"][axis]).unwrap_or(0.0)
            - num(&r["pack"]["box_min_um"][axis]).unwrap_or(0.0);
        out.smoothed = smoothed(&out.sections, t.itz_smoothing_um, 0.5 * edge);
        out.itz = read_itz(&dir.join("itz_thickness.csv"))?;
    }
    if let Some(snaps) = r["hydration"]["snapshots"].as_array() {
        out.alpha = snaps
            .iter()
            .filter_map(|s| Some((num(&s["time_h"])?, num(&s["alpha"])?)))
            .collect();
    }
    Ok(out)
}

/// `path` read as text ([`crate::batch::collect::read_table`]) with the positions of the named columns.
fn read_columns<const N: usize>(path: &Path, names: [&str; N]) -> Result<(Table, [usize; N])> {
    let table = read_table(path)?;
    let mut at = [0; N];
    for (slot, name) in at.iter_mut().zip(names) {
        *slot = table
            .header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| Error::InputFile {
                file: path.to_path_buf(),
                message: format!("no column `{name}`"),
            })?;
    }
    Ok((table, at))
}

fn read_profile(path: &Path) -> Result<Vec<Section>> {
    let (table, [d, planes, area, sv]) = read_columns(
        path,
        ["distance_um", "planes", "area_fraction", "surface_density"],
    )?;
    Ok(table
        .rows
        .iter()
        .map(|row| {
            let get = |c: usize| row[c].parse::<f64>().ok();
            Section {
                d: get(d).unwrap_or(f64::NAN),
                planes: get(planes).unwrap_or(0.0),
                area: get(area),
                sv: get(sv),
            }
        })
        .collect())
}

fn read_itz(path: &Path) -> Result<Vec<(String, Option<f64>)>> {
    let (table, [q, t]) = read_columns(path, ["quantity", "thickness_um"])?;
    Ok(table
        .rows
        .iter()
        .map(|row| (row[q].clone(), row[t].parse().ok()))
        .collect())
}

/// Sections pooled over the window of [`crate::models::stereology::Profile::smoothed`]
/// ([`pooling_windows`]; every plane has the same window, so pooling is a planes-weighted mean of A_A and
/// S_V).
fn smoothed(rows: &[Section], width: f64, half: f64) -> Vec<Section> {
    let distances: Vec<f64> = rows.iter().map(|r| r.d).collect();
    pooling_windows(&distances, width, half)
        .into_iter()
        .zip(rows)
        .map(|(window, r)| {
            let (mut w, mut a, mut s) = (0.0, 0.0, 0.0);
            let mut defined = true;
            for o in window.into_iter().map(|k| &rows[k]) {
                match (o.area, o.sv) {
                    (Some(oa), Some(os)) => {
                        w += o.planes;
                        a += o.planes * oa;
                        s += o.planes * os;
                    }
                    _ => defined = false,
                }
            }
            let ok = defined && w > 0.0;
            Section {
                d: r.d,
                planes: w,
                area: ok.then(|| a / w),
                sv: ok.then(|| s / w),
            }
        })
        .collect()
}

/// λ = 4(1 − A_A)/S_V of a section, µm.
fn lambda(s: &Section) -> Option<f64> {
    crate::models::stereology::mean_free_path(s.area?, s.sv?)
}

/// The largest deviation of p from q over q's distances d ≥ `from` within p's span: |f(p(d)) − f(q(d))|, or
/// that over |f(q(d))| when `relative`, where p(d) has A_A and S_V linear between p's sections (so λ follows
/// from the interpolated A_A and S_V, not from interpolating λ, which diverges at the wall).
fn profile_error(
    p: &[Section],
    q: &[Section],
    from: f64,
    relative: bool,
    f: impl Fn(&Section) -> Option<f64>,
) -> Option<f64> {
    let pts: Vec<(f64, f64, f64)> = p
        .iter()
        .filter_map(|s| Some((s.d, s.area?, s.sv?)))
        .collect();
    let (first, last) = (pts.first()?.0.max(from), pts.last()?.0);
    let mut worst: Option<f64> = None;
    for s in q {
        let Some(v) = f(s) else { continue };
        if s.d < first - 1e-9 || s.d > last + 1e-9 {
            continue;
        }
        let (area, sv) = if pts.len() == 1 {
            (pts[0].1, pts[0].2)
        } else {
            let k = pts.partition_point(|x| x.0 < s.d).clamp(1, pts.len() - 1);
            let ((x0, a0, s0), (x1, a1, s1)) = (pts[k - 1], pts[k]);
            let w = ((s.d - x0) / (x1 - x0)).clamp(0.0, 1.0);
            (a0 + (a1 - a0) * w, s0 + (s1 - s0) * w)
        };
        let at = Section {
            d: s.d,
            planes: 0.0,
            area: Some(area),
            sv: Some(sv),
        };
        let Some(x) = f(&at) else { continue };
        let e = if relative {
            if v == 0.0 {
                continue;
            }
            ((x - v) / v).abs()
        } else {
            (x - v).abs()
        };
        worst = Some(worst.map_or(e, |w: f64| w.max(e)));
    }
    worst
}

fn diff(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    Some((a? - b?).abs())
}

/// The ITZ thickness of the area fraction, and the largest |Δ thickness| over the ITZ table's quantities
/// that settle in both runs.
fn itz_errors(m: &Measured, r: &Measured) -> (Option<f64>, Option<f64>) {
    let own = m
        .itz
        .iter()
        .find(|x| x.0 == "area_fraction")
        .and_then(|x| x.1);
    let worst = m
        .itz
        .iter()
        .filter_map(|(name, t)| {
            let reference = r.itz.iter().find(|x| &x.0 == name)?.1;
            diff(*t, reference)
        })
        .fold(None, |w: Option<f64>, e| Some(w.map_or(e, |w| w.max(e))));
    (own, worst)
}

/// Compares run `m` with the reference `r`; profiles from `from` µm (the coarsest preset's first section,
/// so that every preset is compared over the same distances).
fn compare(q: Quality, m: &Measured, r: &Measured, from: f64) -> TradeoffRow {
    let (itz_thickness_um, itz_thickness_error_um) = itz_errors(m, r);
    let alpha: Vec<(f64, f64, Option<f64>)> = m
        .alpha
        .iter()
        .map(|&(t, a)| {
            let reference = r.alpha.iter().find(|x| (x.0 - t).abs() < 1e-9).map(|x| x.1);
            (t, a, diff(Some(a), reference))
        })
        .collect();
    let alpha_max_error = alpha
        .iter()
        .filter_map(|x| x.2)
        .fold(None, |w: Option<f64>, e| Some(w.map_or(e, |w| w.max(e))));
    TradeoffRow {
        quality: q,
        status: m.status.clone(),
        wall_s: m.wall_s,
        peak_memory_mib: m.peak_memory_mib,
        phi: m.phi,
        phi_error: diff(m.phi, r.phi),
        max_overlap: m.max_overlap,
        max_overlap_error: diff(m.max_overlap, r.max_overlap),
        coordination: m.coordination,
        coordination_error: diff(m.coordination, r.coordination),
        vv_profile_error: profile_error(&m.sections, &r.sections, from, false, |s| s.area),
        vv_profile_smoothed_error: profile_error(&m.smoothed, &r.smoothed, from, false, |s| s.area),
        lambda_profile_error_um: profile_error(&m.sections, &r.sections, from, false, lambda),
        lambda_profile_smoothed_error_um: profile_error(
            &m.smoothed,
            &r.smoothed,
            from,
            false,
            lambda,
        ),
        lambda_profile_relative_error: profile_error(&m.sections, &r.sections, from, true, lambda),
        itz_thickness_um,
        itz_thickness_error_um,
        alpha,
        alpha_max_error,
    }
}

/// The snapshot part of a column name: `77h`, `0.5h`.
fn time_name(t: f64) -> String {
    format!("{t}h")
}

fn write_csv(path: &Path, rows: &[TradeoffRow]) -> Result<()> {
    let times: Vec<f64> = rows
        .last()
        .map(|r| r.alpha.iter().map(|a| a.0).collect())
        .unwrap_or_default();
    let mut header: Vec<String> = [
        "quality",
        "status",
        "wall_s",
        "peak_memory_mib",
        "phi",
        "phi_error",
        "max_overlap",
        "max_overlap_error",
        "vv_profile_error",
        "vv_profile_smoothed_error",
        "lambda_profile_error_um",
        "lambda_profile_smoothed_error_um",
        "lambda_profile_relative_error",
        "itz_thickness_um",
        "itz_thickness_error_um",
        "coordination",
        "coordination_error",
    ]
    .map(String::from)
    .to_vec();
    for t in &times {
        header.push(format!("alpha_{}", time_name(*t)));
        header.push(format!("alpha_{}_error", time_name(*t)));
    }
    header.push("alpha_max_error".into());
    write_atomic(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        for r in rows {
            let status = r.status.replace([',', '\n', '"'], " ");
            let mut cells = vec![r.quality.as_str().to_string(), status];
            cells.extend(
                [
                    r.wall_s,
                    r.peak_memory_mib,
                    r.phi,
                    r.phi_error,
                    r.max_overlap,
                    r.max_overlap_error,
                    r.vv_profile_error,
                    r.vv_profile_smoothed_error,
                    r.lambda_profile_error_um,
                    r.lambda_profile_smoothed_error_um,
                    r.lambda_profile_relative_error,
                    r.itz_thickness_um,
                    r.itz_thickness_error_um,
                    r.coordination,
                    r.coordination_error,
                ]
                .map(cell),
            );
            for t in &times {
                let a = r.alpha.iter().find(|a| (a.0 - t).abs() < 1e-9);
                cells.push(cell(a.map(|a| a.1)));
                cells.push(cell(a.and_then(|a| a.2)));
            }
            cells.push(cell(r.alpha_max_error));
            writeln!(w, "{}", cells.join(","))?;
        }
        Ok(())
    })
}

/// A snapshot time for a legend: hours below 2 days, days below a year, else years.
fn age(t: f64) -> String {
    let round = |x: f64| (x * 10.0).round() / 10.0;
    if t < 48.0 {
        format!("{} h", round(t))
    } else if t < 8760.0 {
        format!("{} d", round(t / 24.0))
    } else {
        format!("{} y", round(t / 8760.0))
    }
}

/// A headline error of a row.
type Metric = fn(&TradeoffRow) -> Option<f64>;

/// log10 error against log10 wall time, one series per headline result, the presets but the reference.
fn write_plot(png: &Path, svg: &Path, rows: &[TradeoffRow], run: &str) -> Result<()> {
    let presets: Vec<&TradeoffRow> = rows
        .iter()
        .filter(|r| r.quality != Quality::Reference && r.status == "ok")
        .collect();
    let metrics: [(&str, Metric); 6] = [
        ("φ (final volume fraction)", |r| r.phi_error),
        ("contacts per sphere", |r| r.coordination_error),
        ("V_V profile, single sections", |r| r.vv_profile_error),
        ("V_V profile, pooled", |r| r.vv_profile_smoothed_error),
        ("λ profile, relative", |r| r.lambda_profile_relative_error),
        ("ITZ thickness (µm)", |r| r.itz_thickness_error_um),
    ];
    let curve = |label: String, f: &dyn Fn(&TradeoffRow) -> Option<f64>| {
        let mut points: Vec<(f64, f64)> = presets
            .iter()
            .filter_map(|r| {
                let (t, e) = (r.wall_s?, f(r)?);
                (t > 0.0 && e > 0.0).then(|| (t.log10(), e.log10()))
            })
            .collect();
        // In order of time: the line is the frontier whichever preset is faster.
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        (!points.is_empty()).then_some(Series {
            label,
            points,
            band: Vec::new(),
            dashed: false,
            colour: None,
        })
    };
    let mut series: Vec<Series> = metrics
        .iter()
        .filter_map(|(label, f)| curve(label.to_string(), f))
        .collect();
    // One curve per snapshot time: early and late α converge differently.
    let times: Vec<f64> = rows
        .last()
        .map(|r| r.alpha.iter().map(|a| a.0).collect())
        .unwrap_or_default();
    series.extend(times.iter().filter_map(|&t| {
        let at = move |r: &TradeoffRow| r.alpha.iter().find(|a| (a.0 - t).abs() < 1e-9)?.2;
        curve(format!("α at {}", age(t)), &at)
    }));
    let chart = Chart {
        title: "Error of each preset against the reference, by wall time".into(),
        run: run.into(),
        x_label: "wall time (log scale)".into(),
        y_label: "log10 |error|".into(),
        series,
        reference_y: None,
        reference_band: None,
        y_range: None,
        x_log10_unit: Some("s".into()),
        x_marks: presets
            .iter()
            .filter_map(|r| {
                Some((
                    r.wall_s.filter(|t| *t > 0.0)?.log10(),
                    format!(" {} ", r.quality.as_str()),
                ))
            })
            .collect(),
    };
    line_chart(&chart, png, Some(svg))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sec(d: f64, a: f64) -> Section {
        Section {
            d,
            planes: 2.0,
            area: Some(a),
            sv: Some(0.2),
        }
    }

    #[test]
    fn a_linear_profile_interpolates_without_error() {
        // p = 0.1 + 0.01 d sampled at 0.5, 1.5, …; q the same line at a finer spacing: no error.
        let p: Vec<Section> = (0..20)
            .map(|i| sec(0.5 + i as f64, 0.1 + 0.01 * (0.5 + i as f64)))
            .collect();
        let q: Vec<Section> = (0..200)
            .map(|i| sec(0.05 + 0.1 * i as f64, 0.1 + 0.01 * (0.05 + 0.1 * i as f64)))
            .collect();
        assert!(profile_error(&p, &q, 0.0, false, |s| s.area).unwrap() < 1e-12);
        // A step of 0.3 at d = 10 in q: the coarse line misses it by 0.3 right after the step.
        let q2: Vec<Section> = q
            .iter()
            .map(|s| {
                sec(
                    s.d,
                    s.area.unwrap() + if s.d > 10.0 && s.d < 10.5 { 0.3 } else { 0.0 },
                )
            })
            .collect();
        assert!((profile_error(&p, &q2, 0.0, false, |s| s.area).unwrap() - 0.3).abs() < 1e-9);
        // Rows of q outside p's span are not compared.
        let q3 = vec![sec(0.01, 0.9), sec(1.0, 0.11)];
        assert!(profile_error(&p, &q3, 0.0, false, |s| s.area).unwrap() < 1e-12);
        // Nor those short of `from`.
        let q4 = vec![sec(0.6, 0.9), sec(1.0, 0.11)];
        assert!(profile_error(&p, &q4, 0.7, false, |s| s.area).unwrap() < 1e-12);
    }

    #[test]
    fn pooling_narrows_at_the_wall_and_at_the_centre() {
        // Rows 0.25, 0.75, …, 9.75 in a box of half-length 10; a 5 µm window.
        let rows: Vec<Section> = (0..20)
            .map(|i| sec(0.25 + 0.5 * i as f64, i as f64))
            .collect();
        let s = smoothed(&rows, 5.0, 10.0);
        // At the wall only the row itself fits (reach 0.25 ⇒ |Δd| ≤ 0.25).
        assert_eq!(s[0].area, Some(0.0));
        // Mid-way (d = 5.25, row 10) the window holds rows 5..=15: a symmetric mean, 10.
        assert!((s[10].area.unwrap() - 10.0).abs() < 1e-12 && s[10].planes == 22.0);
        // At the centre (d = 9.75) the reach is 0.25: the row alone.
        assert_eq!(s[19].area, Some(19.0));
    }

    #[test]
    fn snapshot_ages_read_as_people_say_them() {
        assert_eq!(age(77.0), "3.2 d");
        assert_eq!(age(672.0), "28 d");
        assert_eq!(age(87_600.0), "10 y");
        assert_eq!(age(12.0), "12 h");
    }

    #[test]
    fn errors_are_absolute_differences_and_empty_where_undefined() {
        let reference = Measured {
            status: "ok".into(),
            phi: Some(0.5),
            alpha: vec![(0.0, 0.0), (77.0, 0.4)],
            itz: vec![
                ("area_fraction".into(), Some(3.0)),
                ("surface_density".into(), Some(2.0)),
            ],
            ..Measured::default()
        };
        let m = Measured {
            status: "ok".into(),
            phi: Some(0.49),
            alpha: vec![(0.0, 0.0), (77.0, 0.43)],
            itz: vec![
                ("area_fraction".into(), None),
                ("surface_density".into(), Some(2.5)),
            ],
            ..Measured::default()
        };
        let row = compare(Quality::Draft, &m, &reference, 0.0);
        assert!((row.phi_error.unwrap() - 0.01).abs() < 1e-12);
        assert!((row.alpha_max_error.unwrap() - 0.03).abs() < 1e-12);
        // The unsettled area-fraction thickness is left out; the surface density's differs by 0.5 µm.
        assert_eq!(row.itz_thickness_um, None);
        assert_eq!(row.itz_thickness_error_um, Some(0.5));
        assert_eq!(row.vv_profile_error, None);
    }
}
