//! The sections stage around a grain (`[interface] shape = "sphere"`): radial profiles in spherical
//! shells and the apparent ITZ of random sections (see [`crate::models::radial`] for what is measured and
//! how), written as tables, an ITZ thickness table and plots. [`super`] runs it in place of the
//! planar sections when the scene has a grain.
//!
//! Settings from `[sections]` (µm): `spacing_um` is the shell (and annulus) thickness; `side_margin_um` the
//! distance the outermost shell keeps from the box walls (default the largest particle diameter), so the
//! shells reach δ_max = clearance − margin from the grain's surface (clearance: grain surface to the
//! nearest wall); `bulk_from_um` (default δ_max / 2), `fractions_um`, `itz_tolerance` and
//! `itz_smoothing_um` as for planar sections; `random_planes` (default 500) the number of IUR planes
//! drawn through the box. The keys of planar sections only (axis, offset, point and line counts, images)
//! are not used.
//!
//! Outputs: `radial_profile.csv` (`distance_um`, `shell_from_um`, `shell_to_um`, `particles`,
//! `volume_fraction`, `surface_density`, `mean_free_path_um`, `bond_capacity` and their `_norm` columns),
//! `radial_profile_fractions.csv` (`distance_um`, `d_from_um`, `d_to_um`, `particles`, `volume_fraction`,
//! `volume_fraction_norm`), `itz_thickness.csv` (the planar table's columns, for the radial quantities),
//! `random_sections.csv` (one row per plane that cuts the grain: `plane`, `offset_um` (|h|, from the grain
//! centre), `grain_radius_um` (√(R² − h²)), `annuli`, then `apparent_itz_<quantity>_um` for volume
//! fraction, surface density, mean free path and bond capacity, empty where the plane's profile does not
//! settle before its bulk), `random_sections_profile.csv` (the apparent profile of all those sections
//! pooled, [`radial::pooled`], with the columns of `radial_profile.csv`: `distance_um` is then from the
//! grain circle's edge, `particles` counts circles), the charts `radial_profile_*.png`/`.svg`,
//! `random_sections_profile.png`/`.svg` (the true normalised profiles against the pooled apparent ones) and
//! `random_sections_histogram.png`/`.svg`.

use std::io::Write;
use std::path::Path;

use serde_json::{Map, Value, json};

use super::{SectionsTable, write_itz};
use crate::base::error::Result;
use crate::base::io::{cell, write_atomic};
use crate::geometry::interface::Grain;
use crate::geometry::packing::Packing;
use crate::models::radial::{self, Profile, Quantity, Section, Settings, Shell};
use crate::models::stereology::{self, ItzThickness};
use crate::render::plot::{Chart, Series, line_chart};
use crate::scene::LoadedScene;

/// Default number of random planes.
pub const DEFAULT_RANDOM_PLANES: usize = 500;

const DISTANCE: &str = "distance δ from the grain's surface (µm)";

/// The resolved settings of `table` for `packing` around `grain`; errors name the key.
pub fn settings(
    table: &SectionsTable,
    l: &LoadedScene,
    packing: &Packing,
    grain: &Grain,
) -> Result<Settings> {
    let r_max = packing.spheres.iter().map(|s| s.radius).fold(0.0, f64::max);
    let r_min = packing
        .spheres
        .iter()
        .map(|s| s.radius)
        .fold(f64::INFINITY, f64::min);
    let margin = table.side_margin_um.unwrap_or(2.0 * r_max);
    let clearance = grain.clearance(packing.box_min, packing.box_max);
    let reach = clearance - margin;
    if reach < 4.0 * table.spacing_um {
        return Err(l.value_error(
            "sections.side_margin_um",
            format!(
                "the shells around the grain would end {reach:.3} µm from its surface (clearance to the walls {clearance:.3} µm less the margin {margin:.3} µm): fewer than 4 shells of spacing_um = {}; lower side_margin_um or spacing_um, or make the box larger",
                table.spacing_um
            ),
        ));
    }
    let bulk_from = table.bulk_from_um.unwrap_or(0.5 * reach);
    if bulk_from >= reach {
        return Err(l.value_error(
            "sections.bulk_from_um",
            format!(
                "must lie below the reach of the shells, {reach:.3} µm from the grain's surface, got {bulk_from}"
            ),
        ));
    }
    Ok(Settings {
        spacing_um: table.spacing_um,
        reach_um: reach,
        bulk_from_um: bulk_from,
        fractions_um: table
            .fractions_um
            .clone()
            .unwrap_or_else(|| stereology::doubling_fractions(2.0 * r_min.min(r_max), 2.0 * r_max)),
        tolerance: table.itz_tolerance,
        smoothing_um: table.itz_smoothing_um,
    })
}

/// Runs the radial profiles and the random sections into `out`; returns the manifest's results.
pub fn run(
    table: &SectionsTable,
    l: &LoadedScene,
    packing: &Packing,
    grain: &Grain,
    out: &Path,
) -> Result<Value> {
    let s = settings(table, l, packing, grain)?;
    let profile = radial::shells(packing, grain, &s);
    write_profile(&out.join("radial_profile.csv"), &profile)?;
    write_fractions(&out.join("radial_profile_fractions.csv"), &profile)?;
    let itz = itz_table(&profile, &s);
    write_itz(&out.join("itz_thickness.csv"), &itz, table, s.bulk_from_um)?;
    let count = table.random_planes.unwrap_or(DEFAULT_RANDOM_PLANES);
    let planes = radial::random_planes(packing, grain, count, l.seed());
    let cut = radial::sections(packing, grain, &planes, &s);
    let apparent: Vec<Vec<Option<f64>>> = cut
        .iter()
        .map(|c| {
            Quantity::MAIN
                .iter()
                .map(|q| c.profile.itz(*q, s.tolerance, s.smoothing_um))
                .collect()
        })
        .collect();
    write_sections(&out.join("random_sections.csv"), &cut, &apparent)?;
    let mut files = vec![
        "radial_profile.csv".to_string(),
        "radial_profile_fractions.csv".into(),
        "itz_thickness.csv".into(),
        "random_sections.csv".into(),
    ];
    let pool = radial::pooled(&cut, &s);
    if let Some(pool) = &pool {
        write_profile(&out.join("random_sections_profile.csv"), pool)?;
        files.push("random_sections_profile.csv".into());
    }
    files.extend(write_plots(
        out,
        &l.caption(),
        &profile,
        pool.as_ref(),
        &s,
        &itz,
        &apparent,
    )?);
    let mut random = Map::new();
    random.insert("planes".into(), json!(count));
    random.insert("planes_cutting_grain".into(), json!(cut.len()));
    for (j, q) in Quantity::MAIN.iter().enumerate() {
        let settled: Vec<f64> = apparent.iter().filter_map(|a| a[j]).collect();
        let mean =
            (!settled.is_empty()).then(|| settled.iter().sum::<f64>() / settled.len() as f64);
        let truth = profile.itz(*q, s.tolerance, s.smoothing_um);
        let bias = mean
            .zip(truth)
            .filter(|(_, t)| *t > 0.0)
            .map(|(m, t)| m / t);
        let pooled = pool
            .as_ref()
            .and_then(|p| p.itz(*q, s.tolerance, s.smoothing_um));
        let pooled_bias = pooled
            .zip(truth)
            .filter(|(_, t)| *t > 0.0)
            .map(|(m, t)| m / t);
        tracing::info!(
            "random sections ({}): apparent ITZ {} µm on {} of {} planes cutting the grain, true {} µm, bias {}",
            q.name(&profile.fractions),
            mean.map_or("—".into(), |m| format!("{m:.2}")),
            settled.len(),
            cut.len(),
            truth.map_or("not settled".into(), |t| format!("{t:.2}")),
            bias.map_or("—".into(), |b| format!("{b:.3}")),
        );
        random.insert(
            q.name(&profile.fractions),
            json!({
                "true_itz_um": truth,
                "apparent_itz_mean_um": mean,
                "bias": bias,
                "planes_settled": settled.len(),
                "apparent_itz_pooled_um": pooled,
                "bias_pooled": pooled_bias,
            }),
        );
    }
    let bulk = &profile.bulk;
    Ok(json!({
        "interface": "sphere",
        "grain_radius_um": grain.radius,
        "grain_centre_um": grain.centre,
        "spacing_um": s.spacing_um,
        "side_margin_um": grain.clearance(packing.box_min, packing.box_max) - s.reach_um,
        "reach_um": s.reach_um,
        "bulk_from_um": s.bulk_from_um,
        "bulk_shells": profile.bulk_rows,
        "fractions_um": s.fractions_um,
        "shells": profile.rows.len(),
        "bulk": Quantity::MAIN.iter().map(|q| (q.name(&profile.fractions), json!(profile.value(*q, bulk)))).collect::<Map<_, _>>(),
        "itz_tolerance": s.tolerance,
        "itz_smoothing_um": s.smoothing_um,
        "itz_thickness_um": itz.iter().map(|t| (t.quantity.clone(), json!(t.thickness_um))).collect::<Map<_, _>>(),
        "random_sections": random,
        "files": files,
    }))
}

/// The ITZ table of the radial profile: each quantity, then `size_grading` (the largest fraction
/// thickness, None when any fraction is not settled).
fn itz_table(p: &Profile, s: &Settings) -> Vec<ItzThickness> {
    let mut out: Vec<ItzThickness> = p
        .itz_quantities()
        .into_iter()
        .map(|q| ItzThickness {
            quantity: q.name(&p.fractions),
            thickness_um: p.itz(q, s.tolerance, s.smoothing_um),
            bulk_value: p.value(q, &p.bulk),
        })
        .collect();
    if !p.fractions.is_empty() {
        let thickness = out
            .iter()
            .filter(|t| t.quantity.starts_with("fraction_"))
            .try_fold(0.0f64, |m, t| t.thickness_um.map(|v| m.max(v)));
        out.push(ItzThickness {
            quantity: "size_grading".into(),
            thickness_um: thickness,
            bulk_value: None,
        });
    }
    out
}

fn write_profile(path: &Path, p: &Profile) -> Result<()> {
    let mut header = vec![
        "distance_um".to_string(),
        "shell_from_um".into(),
        "shell_to_um".into(),
        "particles".into(),
    ];
    let names: Vec<String> = Quantity::MAIN
        .iter()
        .map(|q| q.name(&p.fractions))
        .collect();
    header.extend(names.iter().cloned());
    header.extend(names.iter().map(|n| format!("{n}_norm")));
    write_atomic(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        for r in &p.rows {
            let mut cells = vec![
                r.distance_um.to_string(),
                r.from_um.to_string(),
                r.to_um.to_string(),
                r.particles.to_string(),
            ];
            cells.extend(Quantity::MAIN.iter().map(|q| cell(p.value(*q, r))));
            cells.extend(Quantity::MAIN.iter().map(|q| cell(p.normalised(*q, r))));
            writeln!(w, "{}", cells.join(","))?;
        }
        Ok(())
    })
}

fn write_fractions(path: &Path, p: &Profile) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "distance_um,d_from_um,d_to_um,particles,volume_fraction,volume_fraction_norm"
        )?;
        for r in &p.rows {
            for (k, (a, b)) in p.fractions.iter().enumerate() {
                writeln!(
                    w,
                    "{},{a},{b},{},{},{}",
                    r.distance_um,
                    r.fractions[k].0,
                    cell(p.value(Quantity::Fraction(k), r)),
                    cell(p.normalised(Quantity::Fraction(k), r)),
                )?;
            }
        }
        Ok(())
    })
}

/// The column of `random_sections.csv` for quantity `q`: `apparent_itz_<name without _um>_um`.
fn apparent_column(q: Quantity) -> String {
    let name = q.name(&[]);
    format!("apparent_itz_{}_um", name.trim_end_matches("_um"))
}

fn write_sections(path: &Path, cut: &[Section], apparent: &[Vec<Option<f64>>]) -> Result<()> {
    let mut header = vec![
        "plane".to_string(),
        "offset_um".into(),
        "grain_radius_um".into(),
        "annuli".into(),
    ];
    header.extend(Quantity::MAIN.iter().map(|q| apparent_column(*q)));
    write_atomic(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        for (c, a) in cut.iter().zip(apparent) {
            let mut cells = vec![
                c.plane.to_string(),
                c.offset_um.abs().to_string(),
                c.grain_radius_um.to_string(),
                c.profile.rows.len().to_string(),
            ];
            cells.extend(a.iter().map(|v| cell(*v)));
            writeln!(w, "{}", cells.join(","))?;
        }
        Ok(())
    })
}

fn series(label: &str, rows: &[Shell], f: impl Fn(&Shell) -> Option<f64>) -> Series {
    Series {
        label: label.into(),
        points: rows
            .iter()
            .filter_map(|r| Some((r.distance_um, f(r)?)))
            .filter(|p| p.1.is_finite())
            .collect(),
        band: Vec::new(),
        dashed: false,
        colour: None,
    }
}

/// A histogram as a step curve: bins of `width` from 0 holding the share of `values`.
fn histogram(label: &str, values: &[f64], width: f64) -> Series {
    let top = values.iter().copied().fold(0.0, f64::max);
    let bins = ((top / width).floor() as usize + 1).max(1);
    let mut counts = vec![0usize; bins];
    for v in values {
        counts[((v / width) as usize).min(bins - 1)] += 1;
    }
    let n = values.len().max(1) as f64;
    let mut points = vec![(0.0, 0.0)];
    for (i, c) in counts.iter().enumerate() {
        let share = *c as f64 / n;
        points.push((i as f64 * width, share));
        points.push(((i + 1) as f64 * width, share));
    }
    points.push((bins as f64 * width, 0.0));
    Series {
        label: label.into(),
        points,
        band: Vec::new(),
        dashed: false,
        colour: None,
    }
}

fn write_plots(
    out: &Path,
    run: &str,
    p: &Profile,
    pool: Option<&Profile>,
    s: &Settings,
    itz: &[ItzThickness],
    apparent: &[Vec<Option<f64>>],
) -> Result<Vec<String>> {
    let rows = &p.rows;
    let smooth = p.smoothed(s.smoothing_um);
    let bulk_mark = vec![(
        s.bulk_from_um,
        format!("bulk from {:.2} µm", s.bulk_from_um),
    )];
    let value = |q: Quantity| move |r: &Shell| p.value(q, r);
    let chart =
        |title: &str, y: &str, series: Vec<Series>, reference: Option<(f64, String)>| Chart {
            title: title.into(),
            run: run.into(),
            x_label: DISTANCE.into(),
            y_label: y.into(),
            series,
            reference_y: reference,
            reference_band: None,
            y_range: None,
            x_log10_unit: None,
            x_marks: bulk_mark.clone(),
        };
    // The bulk value of a quantity as the reference line, labelled.
    let bulk = |q: Quantity, label: &str| p.value(q, &p.bulk).map(|b| (b, format!("bulk {label}")));
    let mut charts = vec![
        (
            "radial_profile_volume_fraction",
            chart(
                "Volume fraction of cement in shells around the grain (exact)",
                "volume fraction V_V",
                vec![series(
                    "V_V of the shell",
                    rows,
                    value(Quantity::VolumeFraction),
                )],
                bulk(Quantity::VolumeFraction, "V_V"),
            ),
        ),
        (
            "radial_profile_surface_density",
            chart(
                "Surface density of cement in shells around the grain (exact)",
                "surface density S_V (1/µm)",
                vec![series(
                    "S_V of the shell",
                    rows,
                    value(Quantity::SurfaceDensity),
                )],
                bulk(Quantity::SurfaceDensity, "S_V"),
            ),
        ),
        (
            "radial_profile_mean_free_path",
            Chart {
                y_range: p
                    .value(Quantity::MeanFreePath, &p.bulk)
                    .filter(|b| *b > 0.0)
                    .map(|b| (0.0, 4.0 * b)),
                ..chart(
                    "Mean free path λ = 4(1 − V_V)/S_V around the grain",
                    "mean free path λ (µm)",
                    vec![series(
                        "λ of the shell",
                        rows,
                        value(Quantity::MeanFreePath),
                    )],
                    bulk(Quantity::MeanFreePath, "λ"),
                )
            },
        ),
        (
            "radial_profile_bond_capacity",
            chart(
                "Global bond capacity λ⁻³ around the grain",
                "bond capacity λ⁻³ (µm⁻³)",
                vec![series(
                    "λ⁻³ of the shell",
                    rows,
                    value(Quantity::BondCapacity),
                )],
                bulk(Quantity::BondCapacity, "λ⁻³"),
            ),
        ),
        (
            "radial_profile_fractions",
            chart(
                "Volume fraction of each size fraction alone around the grain",
                "volume fraction V_V",
                (0..p.fractions.len())
                    .map(|k| {
                        let (a, b) = p.fractions[k];
                        series(&format!("d {a}–{b} µm"), rows, value(Quantity::Fraction(k)))
                    })
                    .collect(),
                None,
            ),
        ),
    ];
    let norm = |q: Quantity, label: &str| series(label, &smooth, move |r| p.normalised(q, r));
    charts.push((
        "radial_profile_normalised",
        Chart {
            reference_band: Some((
                1.0 - s.tolerance,
                1.0 + s.tolerance,
                format!("1 ± {} (itz_tolerance)", s.tolerance),
            )),
            y_range: Some((0.0, 2.5)),
            ..chart(
                &format!(
                    "Around the grain, normalised by bulk (pooled over {} µm)",
                    s.smoothing_um
                ),
                "value / bulk value",
                vec![
                    norm(Quantity::VolumeFraction, "volume fraction"),
                    norm(Quantity::SurfaceDensity, "surface density"),
                    norm(Quantity::MeanFreePath, "mean free path"),
                    norm(Quantity::BondCapacity, "bond capacity"),
                ],
                Some((1.0, "1: the bulk".into())),
            )
        },
    ));
    if let Some(pool) = pool {
        let smooth_pool = pool.smoothed(s.smoothing_um);
        let mut curves = Vec::new();
        for (q, label) in [
            (Quantity::VolumeFraction, "volume fraction"),
            (Quantity::BondCapacity, "bond capacity λ⁻³"),
        ] {
            curves.push(norm(q, &format!("{label}, 3-D shells")));
            curves.push(Series {
                dashed: true,
                ..series(
                    &format!("{label}, random sections (dashed)"),
                    &smooth_pool,
                    move |r| pool.normalised(q, r),
                )
            });
        }
        charts.push((
            "random_sections_profile",
            Chart {
                x_label:
                    "distance from the grain's surface (3-D) or its circle's edge (sections) (µm)"
                        .into(),
                reference_band: Some((
                    1.0 - s.tolerance,
                    1.0 + s.tolerance,
                    format!("1 ± {} (itz_tolerance)", s.tolerance),
                )),
                y_range: Some((0.0, 2.5)),
                ..chart(
                    &format!(
                        "True profile against the sections' apparent one (pooled over {} µm)",
                        s.smoothing_um
                    ),
                    "value / bulk value",
                    curves,
                    Some((1.0, "1: the bulk".into())),
                )
            },
        ));
    }
    // The apparent thicknesses of the random sections against the true 3-D ones.
    let width = (2.0 * s.spacing_um).max(s.reach_um / 60.0);
    let mut marks = Vec::new();
    let mut hist = Vec::new();
    for (q, label) in [
        (Quantity::VolumeFraction, "volume fraction"),
        (Quantity::BondCapacity, "bond capacity λ⁻³"),
    ] {
        let k = Quantity::MAIN
            .iter()
            .position(|m| *m == q)
            .expect("a main quantity");
        let values: Vec<f64> = apparent.iter().filter_map(|a| a[k]).collect();
        hist.push(histogram(
            &format!("{label}: {} planes settled", values.len()),
            &values,
            width,
        ));
        if let Some(t) = itz
            .iter()
            .find(|t| t.quantity == q.name(&p.fractions))
            .and_then(|t| t.thickness_um)
        {
            marks.push((t, format!("true {label} {t:.1} µm")));
        }
    }
    charts.push((
        "random_sections_histogram",
        Chart {
            title: "Apparent ITZ thickness on random sections against the true 3-D thickness"
                .into(),
            run: run.into(),
            x_label: "apparent ITZ thickness on a section (µm)".into(),
            y_label: "share of the planes that settled".into(),
            series: hist,
            reference_y: None,
            reference_band: None,
            y_range: None,
            x_log10_unit: None,
            x_marks: marks,
        },
    ));
    let mut files = Vec::new();
    for (name, chart) in charts {
        let png = format!("{name}.png");
        let svg = format!("{name}.svg");
        line_chart(&chart, &out.join(&png), Some(&out.join(&svg)))?;
        files.extend([png, svg]);
    }
    Ok(files)
}
