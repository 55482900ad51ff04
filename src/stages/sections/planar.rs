//! The sections stage between walls: serial sections parallel to the interface walls (see
//! [`crate::models::stereology`] for what is measured and how), written as profiles, an ITZ thickness
//! table, the peaks, the bulk's homogeneity, plots and section images (the files are listed in
//! [`super`]).

use std::io::Write;
use std::path::Path;

use serde_json::{Value, json};

use super::{DISTANCE, MIN_WINDOW_D_MAX, SectionsTable, write_itz};
use crate::base::error::Result;
use crate::base::io::{cell, write_atomic};
use crate::models::stereology::{self, ItzPeak, Profile, Quantity, SectionRow, bulk_homogeneity};
use crate::render::plot::{Chart, Series, line_chart};
use crate::render::section_image::{section_png, thin_section_png};
use crate::stages::RunContext;

/// Runs the planar sections of `ctx`'s packing with `table`; returns the manifest's results.
pub fn run(ctx: &mut RunContext, table: &SectionsTable) -> Result<Value> {
    let packing = ctx.packing();
    let settings = table.settings(ctx.scene, packing)?;
    let profile = stereology::analyse(packing, &settings)?;
    let out = &ctx.out;
    write_profile(&out.join("profile.csv"), &profile)?;
    write_fractions(&out.join("profile_fractions.csv"), &profile)?;
    let itz = profile.itz(table.itz_tolerance, table.itz_smoothing_um);
    write_itz(
        &out.join("itz_thickness.csv"),
        &itz,
        table,
        settings.bulk_from_um,
    )?;
    let peaks = profile.peaks(table.peak_smoothing_um);
    write_peaks(&out.join("itz_peaks.csv"), &peaks, table.peak_smoothing_um)?;
    let ell = stereology::bulk_correlation_lengths(packing.spheres.iter().map(|s| 2.0 * s.radius));
    let homogeneity = bulk_homogeneity(&profile, table.itz_tolerance, ell);
    write_homogeneity(&out.join("bulk_homogeneity.csv"), &homogeneity)?;
    let mut files = vec![
        "profile.csv".to_string(),
        "profile_fractions.csv".into(),
        "itz_thickness.csv".into(),
        "itz_peaks.csv".into(),
        "bulk_homogeneity.csv".into(),
    ];
    let run = ctx.scene.caption();
    files.extend(write_plots(
        out,
        &profile,
        table,
        &run,
        packing.grains.is_some(),
    )?);
    let edges = table
        .colour_by_fraction
        .then_some(settings.fractions_um.as_slice());
    for d in table.image_distances(packing) {
        let name = format!("section_{d}um.png");
        section_png(
            &out.join(&name),
            packing,
            &profile.frame,
            d,
            table.image_px,
            edges,
            &run,
        )?;
        files.push(name);
        if table.thin_section_um > 0.0 {
            let name = format!("thin_section_{d}um.png");
            thin_section_png(
                &out.join(&name),
                packing,
                &profile.frame,
                d,
                table.thin_section_um,
                table.image_px,
                &run,
            )?;
            files.push(name);
        }
    }
    let mut warnings = Vec::new();
    let d_max = packing.max_diameter();
    let window = profile.frame.width.min(profile.frame.height);
    if window < MIN_WINDOW_D_MAX * d_max {
        warnings.push(format!(
            "the sections' window is {window:.1} µm across, {:.2} × the largest particle diameter \
             d_max = {d_max:.1} µm (under {MIN_WINDOW_D_MAX} d_max): each section meets only a few \
             large particles, so its area fraction and the profiles scatter by more than the ITZ; \
             raise mix.particles (a wider box) or lower sections.side_margin_um",
            window / d_max
        ));
    }
    let homogeneous = homogeneity.verdict != "not homogeneous";
    if !homogeneous {
        let worst = homogeneity
            .quantities
            .iter()
            .filter(|q| q.differs)
            .map(|q| format!("{} by {:+.1} %", q.quantity, 100.0 * q.relative_difference))
            .collect::<Vec<_>>()
            .join(", ");
        warnings.push(format!(
            "the bulk region (d ≥ {:.2} µm) is not homogeneous: from its outer to its inner half {worst}; \
             the normalised profiles, ITZ thicknesses and peaks divide by a bulk that is not one; \
             raise mix.particles or move sections.bulk_from_um",
            settings.bulk_from_um
        ));
    }
    // What a reader of the thicknesses and the peak must know about the profile behind them.
    let small_box = !crate::stages::box_warnings(ctx.scene, packing).is_empty();
    let caveat = match (small_box, homogeneous) {
        (true, _) => " [an artefact of a box under 4 d_max between the walls: see the warnings]",
        (false, false) => " [the bulk is not homogeneous: see the warnings]",
        (false, true) => "",
    };
    for line in itz_log_lines(&itz, table.itz_tolerance, settings.bulk_from_um, caveat) {
        tracing::info!("{line}");
    }
    if let Some(ItzPeak {
        distance_um: Some(d),
        value_norm: Some(v),
        bulk_excursion,
        above_bulk_noise,
        ..
    }) = peaks.iter().find(|p| p.quantity == "bond_capacity")
    {
        let band = bulk_excursion.map_or(String::new(), |e| {
            format!(" (the bulk itself strays ±{e:.2})")
        });
        if *above_bulk_noise == Some(false) {
            tracing::info!(
                "λ⁻³ has no peak above the bulk's own scatter{band}: its largest value short of the bulk \
                 is {v:.2} × bulk, {d:.2} µm from the interface{caveat}"
            );
        } else {
            tracing::info!(
                "λ⁻³ peaks at {v:.2} × bulk, {d:.2} µm from the interface{band}{caveat}"
            );
        }
    }
    for w in warnings {
        ctx.warn(w);
    }
    let f = &profile.frame;
    let bulk = &profile.bulk;
    let axis = ["x", "y", "z"][settings.axis];
    Ok(json!({
        "axis": axis,
        "spacing_um": settings.spacing_um,
        "offset_um": settings.offset_um,
        "side_margin_um": settings.side_margin_um,
        "window_um": [[f.u0, f.u0 + f.width], [f.v0, f.v0 + f.height]],
        "bulk_from_um": settings.bulk_from_um,
        "bulk_rows": profile.bulk_rows,
        "fractions_um": settings.fractions_um,
        "rows": profile.rows.len(),
        "planes": profile.rows.iter().map(|r| r.planes).sum::<u32>(),
        "bulk": {
            "area_fraction": bulk.area_fraction(),
            "surface_density": bulk.surface_density(),
            "mean_free_path_um": bulk.mean_free_path(),
            "bond_capacity": bulk.bond_capacity(),
            "slab_volume_fraction": bulk.slab_volume_fraction(),
            "slab_surface_density": bulk.slab_surface_density(),
            "slab_mean_free_path_um": bulk.slab_mean_free_path(),
            "point_fraction": bulk.point_fraction(),
            "intercept_density": bulk.intercept_density(),
        },
        "bulk_homogeneity": homogeneity,
        "sampling_rms_error": sampling_errors(&profile),
        "itz_tolerance": table.itz_tolerance,
        "itz_smoothing_um": table.itz_smoothing_um,
        "peak_smoothing_um": table.peak_smoothing_um,
        "itz_peaks": peaks,
        "itz_thickness_um": itz.iter().map(|t| (t.quantity.clone(), json!(t.thickness_um))).collect::<serde_json::Map<_, _>>(),
        "files": files,
    }))
}

/// RMS differences over the rows between the sampled and the exact estimates: point fraction − A_A and
/// (π/2)·P_L / L_A − 1.
fn sampling_errors(p: &Profile) -> Value {
    let rms = |pairs: Vec<f64>| {
        (!pairs.is_empty())
            .then(|| (pairs.iter().map(|x| x * x).sum::<f64>() / pairs.len() as f64).sqrt())
    };
    let points = p
        .rows
        .iter()
        .filter_map(|r| Some(r.point_fraction()? - r.area_fraction()?))
        .collect();
    let lines = p
        .rows
        .iter()
        .filter_map(|r| {
            let la = r.perimeter_density().filter(|l| *l > 0.0)?;
            Some(std::f64::consts::FRAC_PI_2 * r.intercept_density()? / la - 1.0)
        })
        .collect();
    json!({"point_fraction": rms(points), "perimeter_density_relative": rms(lines)})
}

fn write_profile(path: &Path, p: &Profile) -> Result<()> {
    let section = [
        Quantity::AreaFraction,
        Quantity::PerimeterDensity,
        Quantity::SurfaceDensity,
        Quantity::MeanFreePath,
        Quantity::BondCapacity,
    ];
    let slab = [
        Quantity::SlabVolumeFraction,
        Quantity::SlabSurfaceDensity,
        Quantity::SlabMeanFreePath,
    ];
    let mut header = vec![
        "distance_um".to_string(),
        "planes".into(),
        "particle_sections".into(),
    ];
    header.extend(section.iter().map(|q| q.name(&p.fractions)));
    header.extend(section.iter().map(|q| q.norm_name(&p.fractions)));
    header.extend(["slab_from_um".into(), "slab_to_um".into()]);
    header.extend(slab.iter().map(|q| q.name(&p.fractions)));
    header.extend(slab.iter().map(|q| q.norm_name(&p.fractions)));
    header.extend(
        [
            "surface_density_ratio",
            "points",
            "point_fraction",
            "line_length_um",
            "intercepts",
            "intercept_density",
            "lineal_fraction",
            "mean_free_path_sampled_um",
        ]
        .map(String::from),
    );
    write_atomic(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        for r in &p.rows {
            let mut cells = vec![
                r.distance_um.to_string(),
                r.planes.to_string(),
                r.particle_sections.to_string(),
            ];
            cells.extend(section.iter().map(|q| cell(q.of(r))));
            cells.extend(section.iter().map(|q| cell(p.normalised(*q, r))));
            cells.extend([r.slab_from_um.to_string(), r.slab_to_um.to_string()]);
            cells.extend(slab.iter().map(|q| cell(q.of(r))));
            cells.extend(slab.iter().map(|q| cell(p.normalised(*q, r))));
            cells.extend([
                cell(r.surface_density_ratio()),
                r.points.to_string(),
                cell(r.point_fraction()),
                r.line_length_um.to_string(),
                r.intercepts.to_string(),
                cell(r.intercept_density()),
                cell(r.lineal_fraction()),
                cell(r.mean_free_path_sampled()),
            ]);
            writeln!(w, "{}", cells.join(","))?;
        }
        Ok(())
    })
}

fn write_fractions(path: &Path, p: &Profile) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "distance_um,d_from_um,d_to_um,particle_sections,area_fraction,area_fraction_norm,slab_volume_fraction"
        )?;
        for r in &p.rows {
            for (k, (a, b)) in p.fractions.iter().enumerate() {
                writeln!(
                    w,
                    "{},{a},{b},{},{},{},{}",
                    r.distance_um,
                    r.fractions[k].particle_sections,
                    cell(r.fraction_area(k)),
                    cell(p.normalised(Quantity::Fraction(k), r)),
                    cell(r.fraction_slab_volume(k)),
                )?;
            }
        }
        Ok(())
    })
}

/// `bulk_homogeneity.csv`: one row per quantity (slab V_V, S_V; empty cells where a half has too few
/// sections) with the outer and inner halves' means, their relative difference, its standard error
/// (empty when a half is no wider than the correlation length), `differs` (1 when the halves differ,
/// else 0), the `verdict` of the whole table, the `correlation_length_um` ℓ and the
/// `independent_samples` of a half (width / ℓ).
fn write_homogeneity(path: &Path, h: &stereology::BulkHomogeneity) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "quantity,split_um,outer,inner,relative_difference,standard_error,differs,verdict,\
             correlation_length_um,independent_samples"
        )?;
        for name in stereology::BULK_QUANTITIES {
            let q = h.quantities.iter().find(|q| q.quantity == name);
            writeln!(
                w,
                "{name},{},{},{},{},{},{},{},{},{}",
                h.split_um,
                cell(q.map(|q| q.outer)),
                cell(q.map(|q| q.inner)),
                cell(q.map(|q| q.relative_difference)),
                cell(q.and_then(|q| q.standard_error)),
                q.map_or(String::new(), |q| u8::from(q.differs).to_string()),
                h.verdict,
                cell(q.map(|q| q.correlation_length_um)),
                cell(q.map(|q| q.independent_samples))
            )?;
        }
        Ok(())
    })
}

/// `itz_peaks.csv`: one row per quantity of [`Profile::peaks`] (`quantity`, `smoothing_um`,
/// `peak_distance_um`, `peak_norm`: the largest pooled normalised value short of the bulk and where it
/// is; empty when no row has a value).
fn write_peaks(path: &Path, peaks: &[ItzPeak], smoothing_um: f64) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "quantity,smoothing_um,peak_distance_um,peak_norm,bulk_excursion,above_bulk_noise"
        )?;
        for p in peaks {
            writeln!(
                w,
                "{},{smoothing_um},{},{},{},{}",
                p.quantity,
                cell(p.distance_um),
                cell(p.value_norm),
                cell(p.bulk_excursion),
                cell(p.above_bulk_noise.map(|b| f64::from(u8::from(b))))
            )?;
        }
        Ok(())
    })
}

fn series(label: &str, rows: &[SectionRow], f: impl Fn(&SectionRow) -> Option<f64>) -> Series {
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

/// A y range from 0 to `cap` × the bulk value, when the bulk value is known and positive.
fn capped(bulk: Option<f64>, cap: f64) -> Option<(f64, f64)> {
    bulk.filter(|b| *b > 0.0).map(|b| (0.0, cap * b))
}

/// The log lines of the ITZ thicknesses: one per settled quantity, and one for all those that did not
/// settle before the bulk region (they share the reason and the advice, so a profile where most
/// quantities keep leaving the tolerance band gives one line, not one per quantity).
fn itz_log_lines(
    itz: &[stereology::ItzThickness],
    tolerance: f64,
    bulk_from_um: f64,
    caveat: &str,
) -> Vec<String> {
    let mut lines: Vec<String> = itz
        .iter()
        .filter_map(|t| {
            t.thickness_um
                .map(|v| format!("ITZ thickness ({}): {v:.2} µm{caveat}", t.quantity))
        })
        .collect();
    let open: Vec<&str> = itz
        .iter()
        .filter(|t| t.thickness_um.is_none())
        .map(|t| t.quantity.as_str())
        .collect();
    if !open.is_empty() {
        lines.push(format!(
            "ITZ thickness not settled before the bulk region for {} of {} quantities ({}): each profile \
             still leaves 1 ± {tolerance} just short of {bulk_from_um:.2} µm, so the ITZ is at least that \
             thick (in a small box the sampling noise alone can do this: more particles, a wider \
             sections.itz_tolerance or a longer sections.itz_smoothing_um may settle it){caveat}",
            open.len(),
            itz.len(),
            open.join(", ")
        ));
    }
    lines
}

/// Writes the profile plots (PNG and SVG); returns their file names.
/// `grains`: the particles are convex grains (the slab's surface is then their exact polyhedral surface).
fn write_plots(
    out: &Path,
    p: &Profile,
    t: &SectionsTable,
    run: &str,
    grains: bool,
) -> Result<Vec<String>> {
    let rows = &p.rows;
    let smooth = p.smoothed(t.itz_smoothing_um);
    let bulk_from = p.settings.bulk_from_um;
    let bulk_mark = vec![(bulk_from, format!("bulk from {bulk_from:.2} µm"))];
    let mut charts = vec![
        (
            "profile_volume_fraction",
            Chart {
                title: "Volume fraction of particles".into(),
                run: run.into(),
                x_label: DISTANCE.into(),
                y_label: "volume fraction".into(),
                series: vec![
                    Series {
                        dashed: true,
                        ..series(
                            "V_V of the slab, exact 3-D (dashed: drawn over A_A)",
                            rows,
                            SectionRow::slab_volume_fraction,
                        )
                    },
                    series("P_P, point count", rows, SectionRow::point_fraction),
                    series(
                        "A_A, exact on each section",
                        rows,
                        SectionRow::area_fraction,
                    ),
                ],
                reference_y: p.bulk.area_fraction().map(|b| (b, "bulk A_A".into())),
                reference_band: None,
                y_range: None,
                x_log10_unit: None,
                x_marks: bulk_mark.clone(),
            },
        ),
        (
            "profile_mean_free_path",
            Chart {
                title: "Mean free path λ = 4(1 − V_V)/S_V".into(),
                run: run.into(),
                x_label: DISTANCE.into(),
                y_label: "mean free path λ (µm)".into(),
                series: vec![
                    series("sections: A_A, (4/π) L_A", rows, SectionRow::mean_free_path),
                    series("slab, exact 3-D", rows, SectionRow::slab_mean_free_path),
                    series(
                        "point count and intercepts",
                        rows,
                        SectionRow::mean_free_path_sampled,
                    ),
                ],
                reference_y: p.bulk.mean_free_path().map(|b| (b, "bulk λ".into())),
                reference_band: None,
                y_range: capped(p.bulk.mean_free_path(), 4.0),
                x_log10_unit: None,
                x_marks: bulk_mark.clone(),
            },
        ),
        (
            "profile_bond_capacity",
            Chart {
                title: "Global bond capacity ∝ λ⁻³".into(),
                run: run.into(),
                x_label: DISTANCE.into(),
                y_label: "bond capacity λ⁻³ (µm⁻³)".into(),
                series: vec![
                    series("sections", rows, SectionRow::bond_capacity),
                    series("slab, exact 3-D", rows, |r| {
                        stereology::bond_capacity(
                            r.slab_volume_fraction()?,
                            r.slab_surface_density()?,
                        )
                    }),
                ],
                reference_y: p.bulk.bond_capacity().map(|b| (b, "bulk λ⁻³".into())),
                reference_band: None,
                y_range: None,
                x_log10_unit: None,
                x_marks: bulk_mark.clone(),
            },
        ),
        (
            "profile_surface_density",
            Chart {
                title: "Surface density: parallel sections against the 3-D truth".into(),
                run: run.into(),
                x_label: DISTANCE.into(),
                y_label: "surface density S_V (1/µm)".into(),
                series: vec![
                    series("(4/π) L_A on sections", rows, SectionRow::surface_density),
                    series(
                        if grains {
                            "true S_V of the slab (the grains' faces inside it)"
                        } else {
                            "true S_V of the slab (2πrh)"
                        },
                        rows,
                        SectionRow::slab_surface_density,
                    ),
                ],
                reference_y: None,
                reference_band: None,
                y_range: None,
                x_log10_unit: None,
                x_marks: bulk_mark.clone(),
            },
        ),
        (
            "profile_fractions",
            Chart {
                title: "Area fraction of each size fraction alone".into(),
                run: run.into(),
                x_label: DISTANCE.into(),
                y_label: "area fraction A_A".into(),
                series: (0..p.fractions.len())
                    .map(|k| {
                        let (a, b) = p.fractions[k];
                        series(&format!("d {a}–{b} µm"), rows, move |r| {
                            r.fraction_area(k)
                        })
                    })
                    .collect(),
                reference_y: None,
                reference_band: None,
                y_range: None,
                x_log10_unit: None,
                x_marks: bulk_mark.clone(),
            },
        ),
    ];
    let norm = |q: Quantity, label: &str| series(label, &smooth, move |r| p.normalised(q, r));
    charts.push((
        "profile_normalised",
        Chart {
            title: format!(
                "Normalised by bulk (pooled over {} µm; ITZ where outside the band)",
                t.itz_smoothing_um
            ),
            run: run.into(),
            x_label: DISTANCE.into(),
            y_label: "value / bulk value".into(),
            series: vec![
                norm(Quantity::AreaFraction, "area fraction"),
                norm(Quantity::SurfaceDensity, "surface density"),
                norm(Quantity::MeanFreePath, "mean free path"),
                norm(Quantity::BondCapacity, "bond capacity"),
            ],
            reference_y: Some((1.0, "1: the bulk".into())),
            reference_band: Some((
                1.0 - t.itz_tolerance,
                1.0 + t.itz_tolerance,
                format!("1 ± {} (itz_tolerance)", t.itz_tolerance),
            )),
            y_range: Some((0.0, 2.5)),
            x_log10_unit: None,
            x_marks: bulk_mark.clone(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thicknesses_that_did_not_settle_are_logged_in_one_line() {
        let t = |q: &str, v: Option<f64>| stereology::ItzThickness {
            quantity: q.into(),
            thickness_um: v,
            bulk_value: None,
        };
        let itz = [
            t("area_fraction", Some(12.5)),
            t("surface_density", None),
            t("mean_free_path", None),
            t("bond_capacity", Some(3.0)),
            t("fraction_4_8", None),
        ];
        let lines = itz_log_lines(&itz, 0.05, 20.0, "");
        assert_eq!(lines.len(), 3, "{lines:#?}");
        assert_eq!(lines[0], "ITZ thickness (area_fraction): 12.50 µm");
        assert_eq!(lines[1], "ITZ thickness (bond_capacity): 3.00 µm");
        assert!(
            lines[2].starts_with(
                "ITZ thickness not settled before the bulk region for 3 of 5 quantities \
                 (surface_density, mean_free_path, fraction_4_8): each profile still leaves 1 ± 0.05 \
                 just short of 20.00 µm"
            ),
            "{}",
            lines[2]
        );
        // All settled: no summary line; none: one line.
        assert_eq!(itz_log_lines(&itz[..1], 0.05, 20.0, "").len(), 1);
        assert_eq!(itz_log_lines(&itz[1..3], 0.05, 20.0, "").len(), 1);
        assert!(itz_log_lines(&[], 0.05, 20.0, "").is_empty());
    }
}
