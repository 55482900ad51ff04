//! `spacepack bench-jamming`: the jamming density against the friction of the compression (run it from a
//! `--release` build; it is a benchmark, not a test).
//!
//! For each friction µ and seed, N equal spheres (d = 10 µm) are compacted with `mix.volume_fraction =
//! "jammed"` and `pack.friction = µ` (acting in the compression and the hold, see
//! [`crate::methods::compaction`]); then the PCA and PCC cements of the seed paper at µ 0 and 0.5. One row
//! per run goes to `jamming.csv` in the output folder: `case`, `friction`, `seed`, `particles`, `status`
//! (ok or the error), `phi_j` (the box), `phi_j_central` (the central cube 2 d_max inside the walls),
//! `coordination` (all spheres), `backbone_coordination` and `rattlers` (rattlers removed, walls counted),
//! `water_cement` (the w/c of φ_J) and `wall_s`. A Markdown table of the means and standard deviations
//! over the seeds goes to standard output, and `jamming.png`/`.svg` plots φ_J of the central cube
//! against µ with the literature bands the guide quotes ("Jamming against friction").

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use serde::Deserialize;
use serde_json::Value;

use crate::base::error::Result;
use crate::base::io::{ensure_dir, write_string_atomic};
use crate::batch::collect::mean_std;
use crate::render::plot::{Chart, Series, line_chart};
use crate::scene::{Cement, caption};

/// What to run.
pub struct Options {
    pub particles: usize,
    pub cement_particles: usize,
    pub seeds: Vec<u64>,
    pub frictions: Vec<f64>,
    /// Also the PCA and PCC cements at µ 0 and 0.5.
    pub cements: bool,
}

/// One run.
#[derive(Debug, Clone)]
struct Run {
    case: String,
    friction: f64,
    seed: u64,
    particles: usize,
    status: String,
    values: [Option<f64>; 6],
    wall_s: f64,
}

const VALUES: [&str; 6] = [
    "phi_j",
    "phi_j_central",
    "coordination",
    "backbone_coordination",
    "rattlers",
    "water_cement",
];

fn scene(case: &str, particles: usize, friction: f64, seed: u64) -> String {
    let cement = match case {
        "mono" => "psd = \"mono\"\nd_um = 10.0\n".to_string(),
        preset => {
            let t = crate::scene::cement_preset(preset).expect("a known preset");
            toml::to_string(&t).expect("a preset serialises")
        }
    };
    format!(
        "name = \"jam-{case}-{friction}-{seed}\"\nseed = {seed}\n[cement]\n{cement}[mix]\nparticles = {particles}\nvolume_fraction = \"jammed\"\n[pack]\nmethod = \"compaction\"\nfriction = {friction:?}\n"
    )
}

/// Runs the benchmark into `out`.
pub fn run(o: &Options, out: &Path) -> Result<()> {
    ensure_dir(out)?;
    let mut cases: Vec<(&str, usize, f64)> = o
        .frictions
        .iter()
        .map(|&mu| ("mono", o.particles, mu))
        .collect();
    if o.cements {
        for c in ["PCA", "PCC"] {
            for mu in [0.0, 0.5] {
                cases.push((c, o.cement_particles, mu));
            }
        }
    }
    let mut runs = Vec::new();
    for &(case, n, mu) in &cases {
        for &seed in &o.seeds {
            let dir = out.join(format!("{case}-mu{mu}-seed{seed}"));
            ensure_dir(&dir)?;
            let path = dir.join("scene.in.toml");
            write_string_atomic(&path, &scene(case, n, mu, seed))?;
            let t = Instant::now();
            let result = crate::stages::load_scene(Some(&path), &[])
                .and_then(|l| crate::stages::run(&l, &dir.join("run"), None));
            let wall_s = t.elapsed().as_secs_f64();
            let (status, values) = match result {
                Ok(m) => {
                    let j = &m.results["pack"]["jamming"];
                    let num = |v: &Value| v.as_f64();
                    (
                        "ok".to_string(),
                        [
                            num(&j["phi_j"]),
                            num(&j["phi_j_central"]),
                            num(&j["coordination"]),
                            num(&j["backbone"]["coordination"]),
                            num(&j["backbone"]["rattlers"]),
                            num(&j["water_cement"]),
                        ],
                    )
                }
                Err(e) => (e.to_string().replace([',', '\n'], ";"), [None; 6]),
            };
            tracing::info!("{case} µ {mu} seed {seed}: {status} ({wall_s:.1} s)");
            runs.push(Run {
                case: case.into(),
                friction: mu,
                seed,
                particles: n,
                status,
                values,
                wall_s,
            });
        }
    }
    write_csv(&out.join("jamming.csv"), &runs)?;
    print!("{}", table(&cases, &runs));
    plot(out, &o.frictions, &runs)
}

fn write_csv(path: &Path, runs: &[Run]) -> Result<()> {
    let mut s = format!(
        "case,friction,seed,particles,status,{},wall_s\n",
        VALUES.join(",")
    );
    for r in runs {
        let v: Vec<String> = r
            .values
            .iter()
            .map(|x| x.map_or(String::new(), |x| x.to_string()))
            .collect();
        writeln!(
            s,
            "{},{},{},{},{},{},{}",
            r.case,
            r.friction,
            r.seed,
            r.particles,
            r.status,
            v.join(","),
            r.wall_s
        )
        .expect("writing to a String");
    }
    write_string_atomic(path, &s)
}

fn table(cases: &[(&str, usize, f64)], runs: &[Run]) -> String {
    let mut s = String::from(
        "| case | N | µ | runs ok / all | φ_J (box) | φ_J (central cube) | z (all) | z (backbone) | rattlers | w/c at φ_J | wall s |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for &(case, n, mu) in cases {
        let group: Vec<&Run> = runs
            .iter()
            .filter(|r| r.case == case && r.friction == mu)
            .collect();
        let ok = group.iter().filter(|r| r.status == "ok").count();
        let cell = |k: usize, digits: usize| {
            let v: Vec<f64> = group.iter().filter_map(|r| r.values[k]).collect();
            match mean_std(&v) {
                (Some(m), Some(sd)) => format!("{m:.digits$} ± {sd:.digits$}"),
                (Some(m), None) => format!("{m:.digits$}"),
                _ => "–".into(),
            }
        };
        let wall: f64 = group.iter().map(|r| r.wall_s).sum::<f64>() / group.len().max(1) as f64;
        writeln!(
            s,
            "| {case} | {n} | {mu} | {ok} / {} | {} | {} | {} | {} | {} | {} | {wall:.0} |",
            group.len(),
            cell(0, 3),
            cell(1, 3),
            cell(2, 2),
            cell(3, 2),
            cell(4, 0),
            cell(5, 3)
        )
        .expect("writing to a String");
    }
    s
}

/// The literature bands of φ_J (central) for equal spheres against µ (the guide, "Jamming against friction").
const BANDS: [(f64, f64, f64); 4] = [
    (0.0, 0.630, 0.645),
    (0.1, 0.600, 0.630),
    (0.5, 0.570, 0.605),
    (1.0, 0.550, 0.590),
];

fn plot(out: &Path, frictions: &[f64], runs: &[Run]) -> Result<()> {
    let mut points = Vec::new();
    for &mu in frictions {
        let v: Vec<f64> = runs
            .iter()
            .filter(|r| r.case == "mono" && r.friction == mu)
            .filter_map(|r| r.values[1])
            .collect();
        if let (Some(m), sd) = mean_std(&v) {
            let sd = sd.unwrap_or(0.0);
            points.push((mu, m, sd));
        }
    }
    // The run line: the mono scene's cement, its mix and the seeds the means are over.
    let mono = runs.iter().filter(|r| r.case == "mono");
    let n = mono.clone().map(|r| r.particles).next().unwrap_or(0);
    let mut seeds: Vec<u64> = mono.map(|r| r.seed).collect();
    seeds.sort_unstable();
    seeds.dedup();
    let spec: toml::Table =
        toml::from_str(&scene("mono", n, 0.0, 0)).expect("the benchmark's scene parses");
    let cement = spec
        .get("cement")
        .cloned()
        .and_then(|c| Cement::deserialize(c).ok())
        .map_or_else(|| "mono".into(), |c| c.label());
    let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
    let run = caption(
        "bench-jamming",
        &[
            cement,
            "φ jammed".into(),
            format!("{n} particles"),
            format!("seeds {}", seeds.join("/")),
        ],
    );
    let chart = Chart {
        title: "Jamming density of equal spheres against the friction of the compression".into(),
        run,
        x_label: "friction coefficient µ".into(),
        y_label: "φ_J in the central cube (mean ± 1 sd over seeds)".into(),
        series: vec![
            Series {
                label: "spacepack".into(),
                points: points.iter().map(|&(x, y, _)| (x, y)).collect(),
                band: points.iter().map(|&(x, y, e)| (x, y - e, y + e)).collect(),
                dashed: false,
                colour: None,
            },
            Series {
                label: "literature band (middle and range)".into(),
                points: BANDS
                    .iter()
                    .map(|&(x, lo, hi)| (x, 0.5 * (lo + hi)))
                    .collect(),
                band: BANDS.to_vec(),
                dashed: true,
                colour: None,
            },
        ],
        ..Chart::default()
    };
    line_chart(
        &chart,
        &out.join("jamming.png"),
        Some(&out.join("jamming.svg")),
    )
}
