//! The hydration stage: runs [`crate::models::hydration::Model`] on the packing of the run and writes its files.
//!
//! Runs when the scene has a `[hydration]` table (or through `spacepack hydrate`). Writes, into the output
//! folder:
//!
//! * `hydration.csv`: one row per time step (and t = 0): `time_h`, `alpha` (degree of hydration by volume
//!   of cement), `cement`, `gel`, `water`, `air` (volume fractions of the box, summing to 1),
//!   `free_water_left` (free water over the initial water), `omega1_mean`, `omega2_mean`, `omega3_mean`
//!   (free-surface fractions averaged over the particles with cement left), `n_diffusion` (particles with
//!   cement left whose gel is at least δtr thick: in diffusion control), `gel_contact_area_density` (µm²/µm³:
//!   the area where neighbouring gel shells meet per box volume, [`crate::models::hydration::Model::gel_contact_area`];
//!   the seed's strength proxy, section 3.3).
//! * `hydrated_<t>h.csv` at each snapshot: `id,x,y,z,r_in,r_out,r_fw` (µm).
//! * `section_<t>h.png` at each snapshot: the phase map of the plane z = section_z of the box (Fig. 10).
//! * `pore_connectivity.csv`: one row per snapshot (see [`crate::models::microstructure`]).
//! * `hydration.png` / `.svg`: α and mean ω1 against time on a log axis (ticks at whole decades of hours),
//!   with the water-limited ceiling as a grey reference line.
//!
//! The hardened ITZ (the seed's section 3.3 and Fig. 10), against the scene's interface as the sections
//! stage defines it ([`super::sections::profile_space`]: the walls normal to `[sections] axis`, or the
//! grain; the same reach, bulk region, `itz_tolerance` and `itz_smoothing_um`, `[sections]`'s defaults
//! when the scene has none), measured at every snapshot by [`crate::models::phase_profile`]:
//!
//! * `hydration_profile.csv`: one row per snapshot and layer of width `profile_spacing_um`: `time_h`,
//!   `alpha`, `distance_um` (the layer's centre: from the nearer wall, both walls pooled; around a grain,
//!   from its surface), `cement`, `gel`, `water`, `air` (the layer's phase fractions, summing to 1), `pores`
//!   (water + air), `cement_norm`, `gel_norm`, `pores_norm` (over the same snapshot's bulk region), then
//!   `layer_from_um`, `layer_to_um` and `samples` (the voxels behind the row; voxels of half the layer
//!   width).
//! * `hydration_itz.csv`: one row per snapshot and phase (`quantity` = cement, gel, pores), with the
//!   columns of the sections stage's `itz_thickness.csv` after `time_h` and `alpha`; `status` is
//!   `settled`, `not settled before the bulk region` or `none in the bulk region` (no such phase in the
//!   bulk: a thickness is undefined). Also in the manifest, `results.hydration.itz`.
//! * `pore_regions.csv`: the capillary pores of the whole box, of the bulk region and of the ITZ layer
//!   (the paste nearer the interface than the fresh paste's cement ITZ, the composition ITZ; the whole
//!   near region when that does not settle), at each voxel edge of `pore_voxels_um`: `time_h`, `alpha`,
//!   `voxel_um`, `region`, `from_um`, `to_um` (the region's distances; empty: to the box's edge),
//!   `pore_fraction` (of the region), `clusters`, `largest_cluster_fraction`, and per axis
//!   `connected_fraction_<a>` and `percolates_<a>` (1 or 0: a cluster of the region touches both box faces
//!   normal to a), empty for an axis the region does not cross (between walls the bulk and ITZ regions
//!   only cross the two axes parallel to them; the shell around a grain crosses none).
//! * `hydration_profile_cement.png`, `_gel`, `_pores` (and `.svg`): each phase's normalised profile, one
//!   curve per snapshot; `hydration_itz.png` / `.svg`: the three thicknesses against time (log axis).
//!
//! A `profile_spacing_um` wider than the distance the profile reaches is refused, naming the key.

use std::fmt::Write as _;
use std::time::Instant;

use serde_json::{Value, json};

use serde::Serialize;

use super::sections::{ProfileSpace, profile_space};
use super::{PlotSpec, RunContext, Stage, defaults_of, to_table};
use crate::base::error::Result;
use crate::base::io::{cell, write_csv_rows, write_string_atomic};
use crate::base::progress::Progress;
use crate::geometry::interface::{Grain, Interface, Layers, Specimen};
use crate::models::hydration::{Hydration, HydrationRow, Model, Params, next_step};
use crate::models::microstructure::{AGGREGATE, Clusters, Connectivity, PhaseGrid};
use crate::models::phase_profile::{Phase, PhaseProfile, profile};
use crate::render::phase_image::write_section_png;
use crate::render::plot::{Chart, Series, line_chart};
use crate::scene::LoadedScene;
use crate::scene::quality::{Presets, V, knob};

/// 28 days in hours.
pub const DAYS_28_H: f64 = 672.0;

/// The hydration stage.
pub struct HydrationStage;

impl Stage for HydrationStage {
    fn name(&self) -> &'static str {
        "hydration"
    }

    fn outputs(&self) -> &'static [&'static str] {
        &[
            "hydration.csv",
            "hydration.png",
            "hydration.svg",
            "pore_connectivity.csv",
            "hydrated_*h.csv",
            "section_*h.png",
            "hydration_profile.csv",
            "hydration_itz.csv",
            "pore_regions.csv",
            "hydration_profile_*.png",
            "hydration_profile_*.svg",
            "hydration_itz.png",
            "hydration_itz.svg",
        ]
    }

    fn collected(&self) -> &'static [&'static str] {
        &["hydration_profile.csv", "hydration_itz.csv"]
    }

    fn plots(&self) -> &'static [PlotSpec] {
        &PLOTS
    }

    fn presets(&self, _table: &toml::Table, _scene: &LoadedScene) -> Result<Presets> {
        Ok(Presets {
            knobs: vec![
                knob("tessellation_order", [V::I(2), V::I(4), V::I(6)]),
                knob("steps_per_decade", [V::F(20.0), V::F(100.0), V::F(200.0)]),
                knob("dt_h", [V::F(1.0), V::F(0.25), V::F(0.1)]),
                knob("voxel_um", [V::F(2.0), V::F(0.5), V::F(0.5)]),
                knob("section_px", [V::I(400), V::I(1600), V::I(1600)]),
            ],
            defaults: defaults_of::<Hydration>(),
        })
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<Hydration>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let mut h: Hydration = l.parse_as("hydration", table)?;
        if !table.contains_key("snapshots_h") {
            // The default snapshots that fall within the run, and its end.
            h.snapshots_h.retain(|&t| t < h.end_h);
            h.snapshots_h.push(h.end_h);
        }
        h.check(l.scene.cement.density_g_cm3)
            .map_err(|(key, message)| l.value_error(&format!("hydration.{key}"), message))?;
        Ok(to_table(&h))
    }

    fn run(&self, ctx: &mut RunContext) -> Result<Value> {
        let scene = ctx.scene;
        let h: &Hydration = &scene
            .typed("hydration")?
            .expect("runs only with [hydration]");
        let params = Params::new(h, scene.scene.cement.density_g_cm3);
        let start = Instant::now();
        let mut model = Model::new(ctx.packing(), params, scene.seed())?;
        if let Some(r) = scene.grain_radius() {
            model.set_grain(Grain::of(ctx.packing(), r))?;
        }
        let space = profile_space(scene, ctx.packing())?;
        if h.profile_spacing_um > space.reach_um {
            return Err(scene.value_error(
                "hydration.profile_spacing_um",
                format!(
                    "{} µm is wider than the region it profiles: the profile reaches {:.3} µm from the {} ({}); use at most that",
                    h.profile_spacing_um,
                    space.reach_um,
                    if space.interface.kind() == "walls" { "walls" } else { "grain's surface" },
                    if space.interface.kind() == "walls" {
                        "half the distance between the walls"
                    } else {
                        "the grain's clearance to the walls less sections.side_margin_um"
                    },
                ),
            ));
        }
        let layers = Layers {
            width: h.profile_spacing_um,
            reach: space.reach_um,
        };
        let timed = Instant::now();
        // The composition ITZ of the fresh paste bounds the ITZ region of the pores at every snapshot.
        let fresh = profile(
            &PhaseGrid::of(&model, h.profile_voxel()),
            &space.interface,
            space.window,
            layers,
            space.bulk_from_um,
        );
        let itz_layer = fresh
            .itz(Phase::Cement, space.tolerance, space.smoothing_um)
            .unwrap_or(space.bulk_from_um);
        let mut hardened = Hardened {
            space,
            layers,
            itz_layer,
            wall_s: timed.elapsed().as_secs_f64(),
        };
        let mut rows = vec![model.row()];
        let mut snapshots = Vec::new();
        let progress = Progress::new("hydration (h)", h.end_h.ceil() as u64);
        simulate(
            &mut model,
            h,
            &h.snapshots_h,
            |m, t| {
                snapshots.push(write_snapshot(ctx, h, m, t, &mut hardened)?);
                Ok(())
            },
            |m| {
                rows.push(m.row());
                progress.set(m.time_h as u64);
            },
        )?;
        progress.finish();
        let wall = start.elapsed().as_secs_f64();
        let (space, profile_s) = (hardened.space, hardened.wall_s);
        write_rows(&ctx.out.join("hydration.csv"), &rows)?;
        write_pores(&ctx.out.join("pore_connectivity.csv"), h, &snapshots)?;
        let profile_rows: Vec<ProfileRow> = snapshots.iter().flat_map(profile_rows).collect();
        write_csv_rows(&ctx.out.join("hydration_profile.csv"), &profile_rows)?;
        let itz: Vec<ItzRow> = snapshots.iter().flat_map(|s| itz_rows(s, &space)).collect();
        write_csv_rows(&ctx.out.join("hydration_itz.csv"), &itz)?;
        let regions: Vec<&RegionRow> = snapshots.iter().flat_map(|s| &s.regions).collect();
        write_csv_rows(&ctx.out.join("pore_regions.csv"), &regions)?;
        plot_alpha(ctx, &rows, model.alpha_ceiling())?;
        let fresh_itz = fresh.itz(Phase::Cement, space.tolerance, space.smoothing_um);
        plot_profiles(ctx, &snapshots, &space)?;
        plot_itz(ctx, &itz, fresh_itz)?;
        let last = rows.last().expect("at least the t = 0 row");
        tracing::info!(
            "hydrated {} particles to {} h: α = {:.4} (ceiling {:.4}), {} steps, {:.1} s ({:.1} s of it the profiles and pores)",
            model.r_in.len(),
            last.time_h,
            last.alpha,
            model.alpha_ceiling(),
            rows.len() - 1,
            wall,
            profile_s
        );
        for s in &snapshots {
            let part = |p: Phase| {
                itz.iter()
                    .find(|r| r.time_h == s.time_h && r.quantity == p.name())
                    .map_or("—".into(), |r| {
                        r.thickness_um
                            .map_or(r.status.to_string(), |t| format!("{t:.1} µm"))
                    })
            };
            tracing::info!(
                "ITZ at {} h (α = {:.3}): cement {}, gel {}, pores {}",
                time_label(s.time_h),
                s.alpha,
                part(Phase::Cement),
                part(Phase::Gel),
                part(Phase::Pores)
            );
        }
        Ok(json!({
            "particles": model.r_in.len(),
            "patches_per_sphere": model.patches(),
            "steps": rows.len() - 1,
            "neighbour_rebuilds": model.rebuilds,
            "model_wall_time_s": wall,
            "profile_wall_time_s": profile_s,
            "alpha_ceiling": model.alpha_ceiling(),
            "alpha_28d": alpha_at(&rows, DAYS_28_H),
            "alpha_final": last.alpha,
            "free_water_left": last.free_water_left,
            "snapshots": snapshots.iter().map(|s| json!({
                "time_h": s.time_h, "alpha": s.alpha, "pores": s.pores,
            })).collect::<Vec<_>>(),
            "profile": {
                "interface": space.interface.kind(),
                "spacing_um": h.profile_spacing_um,
                "voxel_um": h.profile_voxel(),
                "reach_um": space.reach_um,
                "bulk_from_um": space.bulk_from_um,
                "itz_tolerance": space.tolerance,
                "itz_smoothing_um": space.smoothing_um,
                "fresh_cement_itz_um": fresh_itz,
                "pore_itz_layer_um": itz_layer,
                "pore_voxels_um": h.pore_voxels(),
            },
            "itz": snapshots.iter().map(|s| {
                let mut o = serde_json::Map::new();
                o.insert("time_h".into(), json!(s.time_h));
                o.insert("alpha".into(), json!(s.alpha));
                for r in itz.iter().filter(|r| r.time_h == s.time_h) {
                    o.insert(r.quantity.into(), json!({
                        "thickness_um": r.thickness_um,
                        "status": r.status,
                        "bulk_value": r.bulk_value,
                    }));
                }
                Value::Object(o)
            }).collect::<Vec<_>>(),
            "pore_regions": regions,
        }))
    }
}

/// The profiles `sweep collect` draws: each phase's normalised profile at 28 days (672 h, where the
/// snapshots have it). The ITZ thicknesses are not drawn: a mean over the replicates that settled would
/// stand for all of them; `hydration_itz.csv` gives the mean, its count and the statuses.
const PLOTS: [PlotSpec; 3] = [
    profile_plot("cement_norm", "anhydrous cement / bulk"),
    profile_plot("gel_norm", "gel / bulk"),
    profile_plot("pores_norm", "capillary pores / bulk"),
];

const fn profile_plot(quantity: &'static str, y_label: &'static str) -> PlotSpec {
    PlotSpec {
        table: "hydration_profile.csv",
        x: "distance_um",
        x_label: "distance to the interface (µm), at 28 days",
        quantity,
        y_label,
        filter: Some(("time_h", "672")),
        cut_outliers: false,
    }
}

/// Steps `model` from its time to `h.end_h` on the schedule of `h`, landing exactly on every time of
/// `stops` (in any order; those ≤ the start are taken at once), where `at_stop` is called; `each` is called
/// after every step.
pub fn simulate(
    model: &mut Model,
    h: &Hydration,
    stops: &[f64],
    mut at_stop: impl FnMut(&Model, f64) -> Result<()>,
    mut each: impl FnMut(&Model),
) -> Result<()> {
    let mut stops: Vec<f64> = stops.to_vec();
    stops.sort_by(f64::total_cmp);
    stops.dedup();
    let mut pending = stops.into_iter().peekable();
    while let Some(t) = pending.next_if(|&t| t <= model.time_h) {
        at_stop(model, t)?;
    }
    while model.time_h < h.end_h {
        let stop = pending.peek().copied().unwrap_or(h.end_h).min(h.end_h);
        let dt = next_step(h, model.time_h, stop);
        model.step(dt);
        if (model.time_h - stop).abs() <= 1e-9 * stop.max(1.0) {
            model.time_h = stop;
        }
        each(model);
        while let Some(t) = pending.next_if(|&t| t <= model.time_h) {
            at_stop(model, t)?;
        }
    }
    Ok(())
}

/// α at time `t` by linear interpolation between rows; None past the last row.
pub fn alpha_at(rows: &[HydrationRow], t: f64) -> Option<f64> {
    let k = rows.iter().position(|r| r.time_h >= t)?;
    if k == 0 {
        return Some(rows[0].alpha);
    }
    let (a, b) = (rows[k - 1], rows[k]);
    Some(a.alpha + (t - a.time_h) / (b.time_h - a.time_h) * (b.alpha - a.alpha))
}

/// A snapshot's time as written in file names: `77`, `0.5`, `87600`.
pub fn time_label(t: f64) -> String {
    format!("{t}")
}

/// What one snapshot measured: the pores between the walls, the phase profile and the pores by region.
struct Snapshot {
    time_h: f64,
    alpha: f64,
    pores: Connectivity,
    profile: PhaseProfile,
    regions: Vec<RegionRow>,
}

/// One row of `hydration_profile.csv`: a layer of one snapshot.
#[derive(Debug, Clone, Serialize)]
struct ProfileRow {
    #[serde(serialize_with = "as_label")]
    time_h: f64,
    alpha: f64,
    distance_um: f64,
    cement: Option<f64>,
    gel: Option<f64>,
    water: Option<f64>,
    air: Option<f64>,
    pores: Option<f64>,
    cement_norm: Option<f64>,
    gel_norm: Option<f64>,
    pores_norm: Option<f64>,
    layer_from_um: f64,
    layer_to_um: f64,
    samples: u64,
}

fn profile_rows(s: &Snapshot) -> Vec<ProfileRow> {
    use crate::models::microstructure::{AIR, WATER};
    let p = &s.profile;
    p.rows
        .iter()
        .map(|r| ProfileRow {
            time_h: s.time_h,
            alpha: s.alpha,
            distance_um: r.distance_um,
            cement: r.phase(Phase::Cement),
            gel: r.phase(Phase::Gel),
            water: r.fraction(WATER),
            air: r.fraction(AIR),
            pores: r.phase(Phase::Pores),
            cement_norm: p.normalised(Phase::Cement, r),
            gel_norm: p.normalised(Phase::Gel, r),
            pores_norm: p.normalised(Phase::Pores, r),
            layer_from_um: r.from_um,
            layer_to_um: r.to_um,
            samples: r.samples(),
        })
        .collect()
}

/// One row of `hydration_itz.csv`: a phase's ITZ thickness at one snapshot (the columns of the sections
/// stage's `itz_thickness.csv` after `time_h` and `alpha`).
#[derive(Debug, Clone, Serialize)]
struct ItzRow {
    #[serde(serialize_with = "as_label")]
    time_h: f64,
    alpha: f64,
    quantity: &'static str,
    thickness_um: Option<f64>,
    tolerance: f64,
    smoothing_um: f64,
    bulk_value: Option<f64>,
    status: &'static str,
    bulk_from_um: f64,
    thickness_lower_bound_um: Option<f64>,
}

/// A time as its file-name label ([`time_label`]: `672`, not `672.0`), so that a table's `time_h` matches
/// the snapshot files and `sweep collect`'s filters.
fn as_label<S: serde::Serializer>(t: &f64, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&time_label(*t))
}

fn itz_rows(s: &Snapshot, space: &ProfileSpace) -> Vec<ItzRow> {
    Phase::ALL
        .iter()
        .map(|&phase| {
            let t = s.profile.itz(phase, space.tolerance, space.smoothing_um);
            let bulk = s.profile.bulk.phase(phase);
            let absent = bulk.is_none_or(|b| b <= 0.0);
            ItzRow {
                time_h: s.time_h,
                alpha: s.alpha,
                quantity: phase.name(),
                thickness_um: t,
                tolerance: space.tolerance,
                smoothing_um: space.smoothing_um,
                bulk_value: bulk,
                status: match (t, absent) {
                    (Some(_), _) => "settled",
                    (None, true) => "none in the bulk region",
                    (None, false) => "not settled before the bulk region",
                },
                bulk_from_um: space.bulk_from_um,
                thickness_lower_bound_um: t.or((!absent).then_some(space.bulk_from_um)),
            }
        })
        .collect()
}

/// One row of `pore_regions.csv`: the pores of one region at one voxel size and snapshot.
#[derive(Debug, Clone, Serialize)]
struct RegionRow {
    #[serde(serialize_with = "as_label")]
    time_h: f64,
    alpha: f64,
    voxel_um: f64,
    region: &'static str,
    from_um: f64,
    to_um: Option<f64>,
    pore_fraction: f64,
    clusters: usize,
    largest_cluster_fraction: f64,
    connected_fraction_x: Option<f64>,
    percolates_x: Option<u8>,
    connected_fraction_y: Option<f64>,
    percolates_y: Option<u8>,
    connected_fraction_z: Option<f64>,
    percolates_z: Option<u8>,
}

/// The pores of `grid` in the whole box (the grain, where there is one, a solid in it as in
/// `pore_connectivity.csv`), and in the profiles' window ([`ProfileSpace::window`]) those of the bulk
/// region and of the ITZ layer (the paste at distances below `itz_layer`): each region's clusters, and
/// their spanning along the axes it crosses (between the faces of the box, or of the window: every axis
/// for the box and a grain's bulk; the two axes parallel to walls for the bulk and the ITZ between walls;
/// none for the shell around a grain). Returns the rows and the whole box's clusters.
fn regions(
    grid: &PhaseGrid,
    voxel_um: f64,
    (time_h, alpha): (f64, f64),
    space: &ProfileSpace,
    itz_layer: f64,
) -> (Vec<RegionRow>, Clusters) {
    let all = [true; 3];
    let (bulk_axes, itz_axes) = match space.interface {
        Specimen::Walls(w) => {
            let parallel = [0, 1, 2].map(|k| k != w.axis);
            (parallel, parallel)
        }
        Specimen::Grain(_) => (all, [false; 3]),
    };
    let distance = |v: usize| space.interface.distance(grid.centre(v));
    let bulk_from = space.bulk_from_um;
    let box_clusters = grid.pore_clusters(grid.all(), |_| true);
    let window = grid.bounds(space.window);
    let parts = [
        ("box", 0.0, None, all, box_clusters),
        (
            "bulk",
            bulk_from,
            None,
            bulk_axes,
            grid.pore_clusters(window, |v| distance(v) >= bulk_from),
        ),
        (
            "itz",
            0.0,
            Some(itz_layer),
            itz_axes,
            grid.pore_clusters(window, |v| {
                grid.codes[v] != AGGREGATE && distance(v) < itz_layer
            }),
        ),
    ];
    let rows = parts
        .into_iter()
        .map(|(region, from_um, to_um, axes, c)| {
            let along =
                |k: usize| axes[k].then(|| (c.share(c.spanning[k]), u8::from(c.spanning[k] > 0)));
            let [x, y, z] = [0, 1, 2].map(along);
            RegionRow {
                time_h,
                alpha,
                voxel_um,
                region,
                from_um,
                to_um,
                pore_fraction: c.pore_fraction(),
                clusters: c.clusters,
                largest_cluster_fraction: c.share(c.largest),
                connected_fraction_x: x.map(|a| a.0),
                percolates_x: x.map(|a| a.1),
                connected_fraction_y: y.map(|a| a.0),
                percolates_y: y.map(|a| a.1),
                connected_fraction_z: z.map(|a| a.0),
                percolates_z: z.map(|a| a.1),
            }
        })
        .collect();
    (rows, box_clusters)
}

/// What every snapshot measures of the hardened ITZ, and the wall time it has taken so far (s).
struct Hardened {
    space: ProfileSpace,
    layers: Layers,
    /// The ITZ layer of the pores: the fresh paste's cement ITZ (µm).
    itz_layer: f64,
    wall_s: f64,
}

fn write_snapshot(
    ctx: &RunContext,
    h: &Hydration,
    m: &Model,
    t: f64,
    hardened: &mut Hardened,
) -> Result<Snapshot> {
    let Hardened {
        space,
        layers,
        itz_layer,
        ..
    } = hardened;
    let label = time_label(t);
    let mut text = String::from("id,x,y,z,r_in,r_out,r_fw\n");
    for i in 0..m.r_in.len() {
        let c = m.centres[i];
        writeln!(
            text,
            "{},{},{},{},{},{},{}",
            m.ids[i], c[0], c[1], c[2], m.r_in[i], m.r_out[i], m.r_fw[i]
        )
        .expect("writing to a String cannot fail");
    }
    write_string_atomic(&ctx.out.join(format!("hydrated_{label}h.csv")), &text)?;
    let z = m.box_min[2] + h.section_z * (m.box_max[2] - m.box_min[2]);
    let alpha = m.alpha();
    let title = format!("Phases at t = {label} h, α = {alpha:.3}, z = {z:.1} µm");
    write_section_png(
        &ctx.out.join(format!("section_{label}h.png")),
        m,
        z,
        h.section_px,
        &title,
        &ctx.scene.caption(),
    )?;
    // Each voxel edge is rasterised once: the pores between the walls (voxel_um), the profile (half the
    // layer width) and the pores by region (pore_voxels_um) share the grids of equal edges.
    let timed = Instant::now();
    let pore_voxels = h.pore_voxels();
    let mut edges = pore_voxels.clone();
    edges.extend([h.voxel_um, h.profile_voxel()]);
    edges.sort_by(|a, b| b.total_cmp(a));
    edges.dedup();
    let (mut pores, mut phase_profile, mut rows) = (None, None, Vec::new());
    for e in edges {
        let grid = PhaseGrid::of(m, e);
        let box_clusters = if pore_voxels.contains(&e) {
            let (r, c) = regions(&grid, e, (t, alpha), space, *itz_layer);
            rows.extend(r);
            Some(c)
        } else {
            None
        };
        if e == h.voxel_um {
            let c = box_clusters.unwrap_or_else(|| grid.pore_clusters(grid.all(), |_| true));
            pores = Some(Connectivity::of(grid.n, &c));
        }
        if e == h.profile_voxel() {
            phase_profile = Some(profile(
                &grid,
                &space.interface,
                space.window,
                *layers,
                space.bulk_from_um,
            ));
        }
    }
    hardened.wall_s += timed.elapsed().as_secs_f64();
    Ok(Snapshot {
        time_h: t,
        alpha,
        pores: pores.expect("voxel_um is among the edges"),
        profile: phase_profile.expect("the profile's voxel is among the edges"),
        regions: rows,
    })
}

fn write_rows(path: &std::path::Path, rows: &[HydrationRow]) -> Result<()> {
    let mut text = String::from(
        "time_h,alpha,cement,gel,water,air,free_water_left,omega1_mean,omega2_mean,omega3_mean,n_diffusion,gel_contact_area_density\n",
    );
    for r in rows {
        writeln!(
            text,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            r.time_h,
            cell(r.alpha),
            cell(r.cement),
            cell(r.gel),
            cell(r.water),
            cell(r.air),
            cell(r.free_water_left),
            cell(r.omega1_mean),
            cell(r.omega2_mean),
            cell(r.omega3_mean),
            r.n_diffusion,
            cell(r.gel_contact_area_density)
        )
        .expect("writing to a String cannot fail");
    }
    write_string_atomic(path, &text)
}

fn write_pores(path: &std::path::Path, h: &Hydration, snapshots: &[Snapshot]) -> Result<()> {
    let mut text = String::from(
        "time_h,alpha,voxel_um,pore_fraction,clusters,largest_cluster_fraction,connected_fraction,percolates\n",
    );
    for s in snapshots {
        let (t, alpha, c) = (s.time_h, s.alpha, &s.pores);
        writeln!(
            text,
            "{t},{alpha},{},{},{},{},{},{}",
            h.voxel_um,
            cell(c.pore_fraction),
            c.clusters,
            cell(c.largest_cluster_fraction),
            cell(c.connected_fraction),
            u8::from(c.percolates)
        )
        .expect("writing to a String cannot fail");
    }
    write_string_atomic(path, &text)
}

fn plot_alpha(ctx: &RunContext, rows: &[HydrationRow], ceiling: f64) -> Result<()> {
    let series = |label: &str, f: fn(&HydrationRow) -> f64| Series {
        label: label.into(),
        points: rows
            .iter()
            .filter(|r| r.time_h > 0.0)
            .map(|r| (r.time_h.log10(), f(r)))
            .collect(),
        band: Vec::new(),
        dashed: false,
        colour: None,
    };
    let chart = Chart {
        title: "Degree of hydration α(t) and mean ω1".into(),
        run: ctx.scene.caption(),
        x_label: "time (log scale)".into(),
        y_label: "α, mean ω1 (-)".into(),
        series: vec![
            series("α (by volume of cement)", |r| r.alpha),
            series("mean ω1 (active surface)", |r| r.omega1_mean),
        ],
        reference_y: Some((ceiling, format!("water-limited ceiling {ceiling:.3}"))),
        reference_band: None,
        y_range: Some((0.0, 1.05)),
        x_log10_unit: Some("h".into()),
        x_marks: Vec::new(),
    };
    line_chart(
        &chart,
        &ctx.out.join("hydration.png"),
        Some(&ctx.out.join("hydration.svg")),
    )
}

/// `hydration_profile_<phase>.png`/`.svg`: each phase's fraction over the bulk's against the distance from
/// the interface, one curve per snapshot, with the ITZ tolerance band around 1.
fn plot_profiles(ctx: &RunContext, snapshots: &[Snapshot], space: &ProfileSpace) -> Result<()> {
    let x_label = match space.interface {
        Specimen::Walls(_) => "distance to the nearer wall (µm)",
        Specimen::Grain(_) => "distance δ from the grain's surface (µm)",
    };
    for (phase, what) in [
        (Phase::Cement, "Anhydrous cement"),
        (Phase::Gel, "Gel (hydration products)"),
        (Phase::Pores, "Capillary pores (water + air)"),
    ] {
        // Seven colours: the eighth snapshot and after are drawn dashed.
        let series = snapshots
            .iter()
            .enumerate()
            .map(|(i, s)| Series {
                label: format!("t = {} h, α = {:.2}", time_label(s.time_h), s.alpha),
                points: s
                    .profile
                    .rows
                    .iter()
                    .filter_map(|r| Some((r.distance_um, s.profile.normalised(phase, r)?)))
                    .collect(),
                band: Vec::new(),
                dashed: i >= 7,
                colour: None,
            })
            .collect();
        let chart = Chart {
            title: format!(
                "{what} against the interface, over its bulk (d ≥ {:.1} µm)",
                space.bulk_from_um
            ),
            run: ctx.scene.caption(),
            x_label: x_label.into(),
            y_label: format!("{} / bulk {} (-)", phase.name(), phase.name()),
            series,
            reference_y: None,
            reference_band: Some((
                1.0 - space.tolerance,
                1.0 + space.tolerance,
                format!(
                    "bulk ± {:.0} % (the ITZ tolerance)",
                    100.0 * space.tolerance
                ),
            )),
            y_range: None,
            x_log10_unit: None,
            x_marks: vec![(space.bulk_from_um, "bulk region".into())],
        };
        let stem = format!("hydration_profile_{}", phase.name());
        line_chart(
            &chart,
            &ctx.out.join(format!("{stem}.png")),
            Some(&ctx.out.join(format!("{stem}.svg"))),
        )?;
    }
    Ok(())
}

/// `hydration_itz.png`/`.svg`: each phase's ITZ thickness against time (log axis; the snapshots after
/// t = 0 where it settles), beside the fresh paste's composition ITZ.
fn plot_itz(ctx: &RunContext, itz: &[ItzRow], fresh: Option<f64>) -> Result<()> {
    let series = Phase::ALL
        .iter()
        .map(|p| {
            let points: Vec<(f64, f64)> = itz
                .iter()
                .filter(|r| r.quantity == p.name() && r.time_h > 0.0)
                .filter_map(|r| Some((r.time_h.log10(), r.thickness_um?)))
                .collect();
            let label = if points.is_empty() {
                format!("{} ITZ: settles at no snapshot after t = 0", p.name())
            } else {
                format!("{} ITZ", p.name())
            };
            Series {
                label,
                points,
                band: Vec::new(),
                dashed: false,
                colour: None,
            }
        })
        .collect();
    let chart = Chart {
        title: "ITZ thickness of each phase against time (snapshots where it settles)".into(),
        run: ctx.scene.caption(),
        x_label: "time (log scale)".into(),
        y_label: "ITZ thickness (µm)".into(),
        series,
        reference_y: fresh.map(|t| (t, format!("fresh paste: cement ITZ {t:.1} µm at t = 0"))),
        reference_band: None,
        y_range: None,
        x_log10_unit: Some("h".into()),
        x_marks: Vec::new(),
    };
    line_chart(
        &chart,
        &ctx.out.join("hydration_itz.png"),
        Some(&ctx.out.join("hydration_itz.svg")),
    )
}
