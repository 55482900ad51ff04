//! Gravity settling into an open box, `pack.method = "settle"` (the seed paper's dynamic stage under
//! gravity, for aggregate beds): rapier3d dynamics ([`super::sim`]) of spheres poured into a container.
//!
//! **Settling.** The spheres start by RSA in the container `box_um` = [X, Y, Z] (lower corner at the
//! origin) at rest, and fall under `gravity_um_s2` onto a fixed floor between four fixed side walls; the
//! top is open. The bed is at rest when the kinetic criterion holds, after at least the free-fall time
//! √(2Z/|g|); if the load then still presses contacts beyond `max_overlap` (rapier's soft contacts carry
//! weight by overlapping), gravity is switched off and the structure relaxes, every sphere set at rest
//! after each step so that only rapier's overlap correction moves them, until the overlaps are within
//! `max_overlap` (the steps are in the manifest). The contact springs are [`SETTLE_CONTACT_STIFFENING`]
//! times stiffer than rapier's, so that the weight of a bed rarely needs that relaxation. The exported box is the container up to the bed height
//! H = max(z_i + r_i). The bulk volume fraction is that of the slab 2 d_max ≤ z ≤ H − 2 d_max, from the exact
//! volume of each sphere between two planes, [`crate::geometry::interface::slab_volume`].
//!
//! **Failures** (exit code 1, `Error::Run{stage: "settle"}`): those of [`super::sim`], a pour denser than
//! φ = 0.3 at the start, a bed that does not come to rest in 20 free-fall times, and a relaxation that does
//! not meet its tolerances within [`MAX_HOLD_STEPS`] steps. `compaction.csv` (the bed height in
//! `box_edge_um`) is written in every case. `[pack.attraction]` ([`super::attraction`]) adds an attraction
//! between the grains; the manifest then gives its granular Bond number.
//!
//! **Checkpoints** ([`super::checkpoint`], as for the compaction): at the end of a step, every
//! `checkpoint_every_steps` steps, by the wall-time default of a long run, or on SIGTERM/SIGINT (which then
//! stops the run), the whole state (`Saved`: the simulation, the rows, the step, the simulated time and
//! the step the bed came to rest) is written into the run folder; `--resume` carries on from it and ends
//! with the bytes of a run that never stopped.
//!
//! **Convex grains** ([`settle_shaped`] with a shape library; [`super::sim`], "Convex grains"): the dilute
//! start is the exact RSA of the grains ([`dilute_start_shaped`]), the bed height is the highest vertex, and
//! the bulk volume fraction counts each grain by the slab volume of its equivalent-volume sphere (the exact
//! slab volume of a polyhedron is not used here, so it is an estimate for grains).

use std::path::Path;

use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{Map, json};

use super::checkpoint::{self, Checkpoints, Due};
use super::sim::{
    CHECK_EVERY, DEFAULT_DT, DYNAMIC_KEYS, DYNAMIC_KNOBS, DynamicRun, Dynamics, MAX_HOLD_STEPS,
    MassModel, Sim, StepRow, fail, note_attraction, switched_off, write_rows,
};
use super::{Method, Packed, refuse_unknown, to_table};
use crate::base::error::{Error, Result};
use crate::base::progress::Progress;
use crate::geometry::contacts::{CONTACT_TOLERANCE_REL, diagnose};
use crate::geometry::interface::slab_volume;
use crate::geometry::packing::{Packing, Sphere};
use crate::geometry::polyhedron::Polyhedron;
use crate::scene::quality::Presets;
use crate::scene::{LoadedScene, MixUse};

/// The contact springs of a settling bed, in multiples of rapier's natural frequency ([`Sim::stiffen_contacts`]):
/// the weight of the bed is then carried with about a sixteenth of the overlap, so that a bed usually
/// meets `max_overlap` at rest without the relaxation with gravity off (10,240 equal spheres of 10 µm,
/// μ 0.5: 510 steps and 26 s instead of 1,550 steps, 1,090 of them relaxing, and 87 s; bulk φ 0.572
/// against 0.568). Twice that was slower to come to rest (1,730 steps on 2,560 spheres).
pub const SETTLE_CONTACT_STIFFENING: f64 = 4.0;

/// Gravity by default, µm/s² (9.81 m/s² downwards along z).
pub const DEFAULT_GRAVITY_UM_S2: [f64; 3] = [0.0, 0.0, -9.81e6];

/// The `[pack]` keys of `method = "settle"`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct SettleParams {
    #[serde(flatten)]
    pub dynamics: Dynamics,
    /// The container [x, y, z] in µm (open at the top).
    pub box_um: [f64; 3],
    /// Steps between two checkpoints in the run folder, ≥ 0 (0: none on a schedule; default: one every 10
    /// minutes of wall time for a packing the budget estimates above 10 minutes, else none). SIGTERM and
    /// SIGINT write one whatever it says (see the guide, "Checkpoints").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_every_steps: Option<i64>,
}

impl SettleParams {
    /// Reads and resolves the keys (gravity 9.81 m/s², masses ∝ r³ by default; dt from the radii).
    fn read(table: &toml::Table, l: &LoadedScene) -> Result<SettleParams> {
        refuse_unknown(&Settle, table, l)?;
        if !table.contains_key("box_um") {
            return Err(l.value_error(
                "pack.box_um",
                "pack.method = \"settle\" needs the container box_um = [x, y, z] (µm)",
            ));
        }
        super::attraction::precheck(table, l)?;
        let mut p: SettleParams = l.parse_as("pack", table)?;
        p.dynamics
            .resolve(DEFAULT_GRAVITY_UM_S2, None, MassModel::Physical);
        Ok(p)
    }
}

/// `pack.method = "settle"`.
pub struct Settle;

impl Method for Settle {
    fn name(&self) -> &'static str {
        "settle"
    }

    fn mix(&self) -> MixUse {
        MixUse::Particles
    }

    fn keys(&self) -> Vec<&'static str> {
        let mut k = DYNAMIC_KEYS.to_vec();
        k.extend(["box_um", "checkpoint_every_steps"]);
        k
    }

    fn presets(&self) -> Presets {
        let mut defaults: Dynamics = toml::Value::Table(toml::Table::new())
            .try_into()
            .expect("every key has a default");
        defaults.resolve(DEFAULT_GRAVITY_UM_S2, None, MassModel::Physical);
        Presets {
            knobs: DYNAMIC_KNOBS.to_vec(),
            defaults: to_table(&defaults),
        }
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<SettleParams>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let p = SettleParams::read(table, l)?;
        p.dynamics.check(l)?;
        if l.grain_radius().is_some() {
            // The bed's height, hence the centre of its box, is known only once it has settled.
            return Err(l.value_error(
                "interface.shape",
                "pack.method = \"settle\" pours a bed whose box (and centre) is known only once it has settled: a grain ([interface] shape = \"sphere\") needs pack.method = \"rsa\", \"compaction\" or \"file\"",
            ));
        }
        if let Some(n) = p.checkpoint_every_steps
            && n < 0
        {
            return Err(l.value_error(
                "pack.checkpoint_every_steps",
                format!(
                    "must be ≥ 0 (steps between two checkpoints; 0: none on a schedule), got {n}"
                ),
            ));
        }
        if p.box_um.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(l.value_error(
                "pack.box_um",
                format!("must be three finite lengths > 0, got {:?}", p.box_um),
            ));
        }
        Ok(to_table(&p))
    }

    fn pack(&self, table: &toml::Table, l: &LoadedScene, out: &Path) -> Result<Packed> {
        let shapes = crate::models::shape::library(l)?;
        self.pack_with(table, l, out, shapes.as_deref())
    }
}

impl Settle {
    /// [`Method::pack`] with the scene's shape library (None: spheres).
    pub fn pack_with(
        &self,
        table: &toml::Table,
        l: &LoadedScene,
        out: &Path,
        shapes: Option<&[Polyhedron]>,
    ) -> Result<Packed> {
        let p = SettleParams::read(table, l)?;
        super::compaction::refuse_attraction_with_shapes(&p.dynamics, shapes, l)?;
        let diameters = l.psd()?.sample(l.mix()?.particles);
        let mut rows = Vec::new();
        let every = p.checkpoint_every_steps.map(|n| n.max(0) as u64);
        let (mut checkpoints, state) = Checkpoints::open(out, l, "settle", every)?;
        let resume = state
            .map(|b| {
                checkpoint::decode::<Saved<Sim, Vec<StepRow>>>(&out.join(checkpoint::FILE), &b)
            })
            .transpose()?;
        let run = settle_checkpointed(
            &diameters,
            p.box_um,
            l.seed(),
            &p.dynamics,
            l.scene.cement.density_g_cm3,
            &mut rows,
            shapes,
            Some(&mut checkpoints),
            resume,
        );
        write_rows(&out.join("compaction.csv"), &rows)?;
        if !matches!(run, Err(Error::Interrupted { .. })) {
            // Finished or failed: nothing to resume.
            checkpoints.remove()?;
        }
        let run = run.map_err(|e| note_attraction(&p.dynamics, e))?;
        let mut results = Map::new();
        results.insert("dynamics".into(), run.manifest);
        results.insert("resumed_from_step".into(), json!(checkpoints.resumed_from));
        results.insert("checkpoints".into(), checkpoints.to_json());
        Ok(Packed {
            packing: run.packing,
            results,
        })
    }
}

/// Settles spheres of the given diameters (µm) under gravity into the open box [0, b]; `density_g_cm3`
/// converts an attraction into the packer's mass units.
pub fn settle(
    diameters: &[f64],
    b: [f64; 3],
    seed: u64,
    settings: &Dynamics,
    density_g_cm3: f64,
    rows: &mut Vec<StepRow>,
) -> Result<DynamicRun> {
    settle_shaped(diameters, b, seed, settings, density_g_cm3, rows, None)
}

/// [`settle`] of convex grains of the library `shapes` (None: spheres; see the module doc).
pub fn settle_shaped(
    diameters: &[f64],
    b: [f64; 3],
    seed: u64,
    settings: &Dynamics,
    density_g_cm3: f64,
    rows: &mut Vec<StepRow>,
    shapes: Option<&[Polyhedron]>,
) -> Result<DynamicRun> {
    settle_checkpointed(
        diameters,
        b,
        seed,
        settings,
        density_g_cm3,
        rows,
        shapes,
        None,
        None,
    )
}

/// The state of a settling bed between two steps, as a checkpoint holds it ([`super::checkpoint`]): the
/// simulation (rapier's world whole, gravity included, which the relaxation switches off), the rows of
/// `compaction.csv`, the step, the simulated time and the step the bed came to rest. Written from
/// references, read back owned. The pour draws no random numbers after its start, so no RNG.
#[derive(Serialize, Deserialize)]
struct Saved<S, W> {
    sim: S,
    rows: W,
    /// Steps done.
    step: u64,
    /// Simulated time, s.
    time: f64,
    /// The step at which the bed came to rest (gravity off from then on).
    rest: Option<u64>,
    /// Wall time so far, s.
    elapsed_s: f64,
}

/// [`settle`] with checkpoints written into `checkpoints` (see [`super::checkpoint`]), continuing from
/// `resume` when given (the state of a checkpoint of the same scene).
#[allow(clippy::too_many_arguments)]
fn settle_checkpointed(
    diameters: &[f64],
    b: [f64; 3],
    seed: u64,
    settings: &Dynamics,
    density_g_cm3: f64,
    rows: &mut Vec<StepRow>,
    shapes: Option<&[Polyhedron]>,
    mut checkpoints: Option<&mut Checkpoints>,
    resume: Option<Saved<Sim, Vec<StepRow>>>,
) -> Result<DynamicRun> {
    let mut started = std::time::Instant::now();
    // Grains always turn (normal forces off their centroid).
    let lock = settings.friction == 0.0 && shapes.is_none();
    let r_min = diameters.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let d_max = diameters.iter().cloned().fold(0.0, f64::max);
    let g: f64 = settings.gravity().iter().map(|x| x * x).sum::<f64>().sqrt();
    let dt = settings.dt.unwrap_or_else(|| {
        if g > 0.0 {
            0.05 * (r_min / g).sqrt()
        } else {
            DEFAULT_DT
        }
    });
    let (mut sim, mut step, mut time, mut rest) = match resume {
        Some(mut s) => {
            s.sim.restored("settle");
            *rows = s.rows;
            started = std::time::Instant::now()
                .checked_sub(std::time::Duration::from_secs_f64(s.elapsed_s))
                .unwrap_or(started);
            (s.sim, s.step, s.time, s.rest)
        }
        None => {
            let start = dilute_start_shaped(diameters, b, seed, shapes)?;
            let mut sim = Sim::with_grains(
                "settle",
                &start.spheres,
                start.grains.as_ref(),
                settings,
                dt,
                lock,
            )?;
            sim.stiffen_contacts(SETTLE_CONTACT_STIFFENING);
            sim.set_friction(settings.friction);
            sim.set_attraction(settings, density_g_cm3);
            let middle = [0.5 * b[0], 0.5 * b[1], 0.5 * b[2]];
            let span = middle;
            for (axis, &edge) in b.iter().enumerate() {
                for sign in [-1.0, 1.0] {
                    if axis == 2 && sign > 0.0 {
                        continue; // open top
                    }
                    let face = if sign < 0.0 { 0.0 } else { edge };
                    sim.add_wall(axis, sign, face, middle, span, false);
                }
            }
            // The step at which the bed came to rest and gravity was switched off for the final
            // relaxation: none yet.
            (sim, 0u64, 0.0, None)
        }
    };
    let fall_time = if g > 0.0 {
        (2.0 * b[2] / g).sqrt()
    } else {
        0.0
    };
    let max_time = 20.0 * fall_time.max(1e3 * dt);
    let final_diag = loop {
        // The end of step `step`: the state a checkpoint holds.
        if let Some(c) = checkpoints.as_deref_mut()
            && let Some(due) = c.due(step)
        {
            c.write(
                step,
                &Saved {
                    sim: &sim,
                    rows: &*rows,
                    step,
                    time,
                    rest,
                    elapsed_s: started.elapsed().as_secs_f64(),
                },
            )?;
            if due == Due::Stop {
                return Err(c.stopped(step));
            }
        }
        step += 1;
        time += sim.dt;
        let state = sim.step(step, [0.0; 3], b, dt, 0.0)?;
        if rest.is_some() {
            sim.quench();
        }
        if !step.is_multiple_of(CHECK_EVERY) {
            continue;
        }
        let checks_started = std::time::Instant::now();
        let mut packing = sim.packing([0.0; 3], b, [0.0; 3]);
        let top = bed_height(&packing);
        // φ over the bed, the box the packing is exported with, not over the whole container.
        packing.box_max[2] = top;
        let diag = sim.diagnose(&packing, CONTACT_TOLERANCE_REL);
        rows.push(StepRow {
            step,
            box_edge_um: top,
            diagnostics: diag,
            kinetic_energy: state.kinetic_energy,
            wall_force: sim.wall_force(),
        });
        sim.profile.checks += checks_started.elapsed().as_secs_f64();
        let worst = diag.max_overlap_rel.max(diag.max_wall_penetration_rel);
        sim.check_attraction(step, worst, &packing)?;
        let ke = sim.kinetic_rel(state.kinetic_energy);
        let still = ke <= settings.relax_kinetic_energy;
        // Within tolerance: the step checks see rapier's tracked pairs, the export is checked over all.
        let done = |worst: f64| {
            if worst > settings.max_overlap {
                return None;
            }
            let e = diagnose(&packing, CONTACT_TOLERANCE_REL);
            (e.max_overlap_rel.max(e.max_wall_penetration_rel) <= settings.max_overlap).then_some(e)
        };
        match rest {
            None if time >= fall_time && still => {
                if let Some(e) = done(worst) {
                    break e;
                }
                // The load of the bed keeps contacts pressed (soft contacts carry it by overlapping):
                // relax the overlaps of the settled structure with gravity off, every sphere set at rest
                // after each step, so that the spheres move only by the overlap correction.
                rest = Some(step);
                sim.world.gravity = Vector::ZERO;
            }
            None => {}
            Some(_) if let Some(e) = done(worst) => break e,
            Some(s0) if step - s0 > MAX_HOLD_STEPS => {
                return Err(fail(
                    "settle",
                    step,
                    format!(
                        "stalled: the settled bed did not relax in {MAX_HOLD_STEPS} steps: kinetic energy {ke:.2e} (tolerance {:.1e}), max overlap {worst:.4} (tolerance {})",
                        settings.relax_kinetic_energy, settings.max_overlap
                    ),
                ));
            }
            Some(_) => {}
        }
        if time > max_time {
            return Err(fail(
                "settle",
                step,
                format!(
                    "stalled: the pour did not come to rest in {max_time:.3e} s (20 free-fall times): kinetic energy {ke:.2e} (tolerance {:.1e}), max overlap {worst:.4}",
                    settings.relax_kinetic_energy
                ),
            ));
        }
    };
    if let Some(c) = checkpoints {
        c.release();
    }
    let packing = sim.packing([0.0; 3], b, [0.0; 3]);
    let top = bed_height(&packing);
    let (z0, z1) = (2.0 * d_max, top - 2.0 * d_max);
    let bulk = if z1 > z0 {
        let v: f64 = packing
            .spheres
            .iter()
            .map(|s| slab_volume(s.center[2], s.radius, z0, z1))
            .sum();
        Some(v / (b[0] * b[1] * (z1 - z0)))
    } else {
        None
    };
    let mut packing = packing;
    packing.box_max[2] = top;
    let wall = started.elapsed().as_secs_f64();
    let mut manifest = json!({
        "settings": settings,
        "length_unit_um": r_min,
        "dt_start_s": dt,
        "dt_final_s": sim.dt,
        "dt_min_s": sim.dt_min,
        "dt_halvings": sim.dt_halvings,
        "steps": step,
        "steps_relaxation_without_gravity": rest.map(|s0| step - s0),
        "simulated_time_s": time,
        "bed_height_um": top,
        "bulk_volume_fraction": bulk,
        "bulk_slab_um": [z0, z1],
        "switched_off": switched_off(settings, lock),
        "wall_time_s": wall,
        "ms_per_step": 1e3 * wall / step as f64,
        "step_profile": sim.profile.to_json(),
        "final": final_diag,
    });
    if sim.attraction.is_some() {
        manifest["attraction"] = sim.attraction_summary(0.0, g, dt);
    }
    Ok(DynamicRun { packing, manifest })
}

/// Height of the bed: the highest sphere top (with convex grains, the highest vertex), µm.
fn bed_height(p: &Packing) -> f64 {
    if let Some(g) = &p.grains {
        return p
            .spheres
            .iter()
            .zip(&g.poses)
            .flat_map(|(s, pose)| {
                g.shapes[pose.shape as usize].world_vertices(s.center, s.radius, pose.q)
            })
            .map(|v| v[2])
            .fold(0.0, f64::max);
    }
    p.spheres
        .iter()
        .map(|s| s.center[2] + s.radius)
        .fold(0.0, f64::max)
}

/// The dilute start of a pour: the spheres of `diameters` placed without overlap (RSA, `seed`) in the box
/// [0, b]; refused when they would fill more than φ = 0.3 of it (the box must be tall enough to pour from).
pub fn dilute_start(diameters: &[f64], b: [f64; 3], seed: u64) -> Result<Packing> {
    dilute_start_shaped(diameters, b, seed, None)
}

/// [`dilute_start`] of convex grains of the library `shapes` (None: spheres): their exact RSA
/// ([`crate::methods::rsa::pack_shaped`]), φ counted with their volumes.
pub fn dilute_start_shaped(
    diameters: &[f64],
    b: [f64; 3],
    seed: u64,
    shapes: Option<&[Polyhedron]>,
) -> Result<Packing> {
    let solid: f64 = diameters
        .iter()
        .map(|&d| Sphere::volume_of_diameter(d))
        .sum();
    let phi0 = solid / (b[0] * b[1] * b[2]);
    if phi0 > 0.3 {
        return Err(Error::Run {
            stage: "settle",
            message: format!(
                "the pour fills {phi0:.3} of box_um {b:?}: make the box taller so the dilute start is below φ = 0.3"
            ),
        });
    }
    let start = crate::methods::rsa::pack_shaped(
        diameters,
        [0.0; 3],
        b,
        None,
        seed,
        crate::methods::rsa::DEFAULT_MAX_ATTEMPTS,
        &Progress::hidden(),
        shapes,
    )?
    .packing;
    Ok(start)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settling_under_gravity_fills_the_floor() {
        let d = vec![2000.0; 60];
        let mut s: Dynamics = toml::Value::Table(toml::Table::new()).try_into().unwrap();
        s.resolve(DEFAULT_GRAVITY_UM_S2, None, MassModel::Physical);
        let mut rows = Vec::new();
        let run = settle(&d, [10_000.0, 10_000.0, 20_000.0], 2, &s, 2.65, &mut rows).unwrap();
        let p = &run.packing;
        let diag = diagnose(p, 0.0);
        assert!(
            diag.max_overlap_rel <= 0.01 && diag.max_wall_penetration_rel <= 0.01,
            "{diag:?}"
        );
        // 60 spheres of 2 mm on a 1 cm² floor: a bed a few layers high, well below the pour.
        let top = run.manifest["bed_height_um"].as_f64().unwrap();
        assert!(top < 8_000.0 && top > 2_000.0, "{top}");
    }

    #[test]
    fn attraction_in_a_settling_bed_reports_its_bond_number() {
        // 2 mm sand grains (2.65 g/cm³) with the vdW defaults in real time (time_scale 1): the granular Bond
        // number F_0/(m g) of two grains, F_0 = A R_eff/(6 h0²) = 1e-20 · 5e-4 m / (6 · (2e-9 m)²), m g the
        // weight of one grain, is 2e-3: too weak to change the bed, which settles as without it.
        let d = vec![2000.0; 60];
        let mut s: Dynamics =
            toml::from_str("[attraction]\nmodel = \"vdw\"\ntime_scale = 1.0\n").unwrap();
        s.resolve(DEFAULT_GRAVITY_UM_S2, None, MassModel::Physical);
        let mut rows = Vec::new();
        let run = settle(&d, [10_000.0, 10_000.0, 20_000.0], 2, &s, 2.65, &mut rows).unwrap();
        let diag = diagnose(&run.packing, 0.0);
        assert!(diag.max_overlap_rel <= 0.01 && diag.max_wall_penetration_rel <= 0.01);
        let f0 = 1e-20 * 5e-4 / (6.0 * 4e-18);
        let weight = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * 1e-9 * 9.81;
        let bond = run.manifest["attraction"]["bond_number"].as_f64().unwrap();
        assert!(
            (bond / (f0 / weight) - 1.0).abs() < 1e-6,
            "{bond} {}",
            f0 / weight
        );
        assert!(
            (run.manifest["attraction"]["contact_force_n"]
                .as_f64()
                .unwrap()
                / f0
                - 1.0)
                .abs()
                < 1e-9
        );
    }

    #[test]
    fn ellipsoid_grains_settle_into_a_valid_bed() {
        let shapes = vec![crate::methods::grains::tests::ellipsoid(
            [1.25, 1.0, 0.8],
            32,
        )];
        let d = vec![2000.0; 60];
        let mut s: Dynamics = toml::Value::Table(toml::Table::new()).try_into().unwrap();
        s.friction = 0.5;
        s.resolve(DEFAULT_GRAVITY_UM_S2, None, MassModel::Physical);
        let mut rows = Vec::new();
        let b = [10_000.0, 10_000.0, 20_000.0];
        let run = settle_shaped(&d, b, 2, &s, 2.65, &mut rows, Some(&shapes)).unwrap();
        let p = &run.packing;
        let (pair, wall) = crate::methods::grains::tests::worst_overlaps(p);
        assert!(pair <= 0.0101 && wall <= 0.0101, "{pair} {wall}");
        // The bed is a few layers high, its top the highest vertex: the box's top.
        let top = run.manifest["bed_height_um"].as_f64().unwrap();
        assert!(top < 8_000.0 && top > 2_000.0, "{top}");
        assert_eq!(p.box_max[2], top);
    }
}
