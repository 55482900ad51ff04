//! Compaction by shrinking walls, `pack.method = "compaction"` (seed paper, section 2.2, the "dynamic
//! stage" of SPACE): rapier3d rigid-body dynamics of the spheres in a box whose walls move inward until
//! the target w/c or volume fraction of `[mix]` is reached.
//!
//! **Compaction.** The N spheres of `[mix]` start non-overlapping at φ0 = `initial_volume_fraction` (random
//! sequential addition, [`crate::methods::rsa`], in a cube of edge L0 = L (φ/φ0)^(1/3), L the target edge of
//! [`crate::scene::LoadedScene::sample_mix`]), with random velocities (ChaCha8 stream [`COMPACTION_STREAM`] of the seed;
//! uniform directions, speed [`INITIAL_SPEED_PER_STEP`]·r_min per default step, angular speed v0/r when
//! rotations are integrated). Six thick kinematic cuboid walls (thickness 2 r_max) move inward each step by
//! `shrink_rate`·r_min, or by the adaptive schedule a(φ) = f · (0.04 + 0.21 · clamp((φ_t − φ)/0.15, 0, 1))
//! r_min per default step of 1/60 s (so a·r_min·dt·60 per step: its wall speed does not depend on `dt`,
//! and a coarser dt takes fewer, longer steps), where the feedback factor f ∈ {0} ∪ [1/64, 1] halves
//! whenever the measured overlap exceeds 10·`max_overlap` (at least 0.05) and doubles again once it falls
//! below half of that. `shrink_rate = "adaptive-strain"` applies a(φ) as a strain of the box instead, a travel of
//! a·[`STRAIN_PER_RATE`]·h per default step (h the half-edge), so that the step count does not grow with
//! the box; with the affine remap the time-step rule then bounds the strain over a largest diameter, how
//! fast neighbours close in, instead of the walls' travel (measured at 10⁵ PCA spheres to w/c 0.3: 340
//! steps against 570, the same V_V and λ⁻³ profiles within their bulk scatter; the guide, "Speed of the
//! packer"). When the walls
//! reach L they stop and the packing relaxes until the kinetic energy and the overlaps meet the tolerances;
//! then it is exported with its lower corner at the origin. Masses are equal by default: with
//! position-driven walls that keeps dense polydisperse packings overlap-free (measured:
//! docs/src/rapier-notes.md, "Shrink rate, solver and masses").
//!
//! **Friction.** `friction` (µ) acts throughout: in the compression and in the final hold. `compaction_friction`
//! overrides it during the compression only (the convention of Yade's triaxial compaction, which compacts
//! at one friction and then gives the packing its own), so a dense state can be reached frictionless and
//! then given its friction. While friction acts in the compression, the walls move no faster than a strain
//! of [`FRICTIONAL_STRAIN_PER_STEP`] of the box per step (a quasi-static compression: a frictional packing
//! cannot undo the overlaps of a fast one). The walls are frictionless, as in DEM compaction cells, so that
//! converging walls cannot wedge a sphere in a corner. In the hold a lower friction applies at once and a higher one
//! once the overlaps are within `max_overlap`; overlaps left by a frictional compression are first relaxed
//! without friction (`hold_relaxed_without_friction` in the manifest). Frictional spheres jam below
//! random close packing, down to random loose packing (φ ≈ 0.55) as µ grows (Silbert, Soft Matter 6, 2918,
//! 2010; Farrell, Martini & Menon, Soft Matter 6, 2925, 2010): a target above the jamming density of the
//! compaction friction is refused with the φ it jammed at.
//!
//! **Affine remap** (`affine`, default true). Each step the box deforms by h_{n+1}/h_n, the ratio of the new
//! to the old half-edge, and the spheres follow it about the box centre, as DEM codes deform a periodic or
//! walled box (e.g. the Lubachevsky–Stillinger protocol): the compression then reaches the whole packing
//! at once. With `remap = "velocity"` (default) the remap is a velocity field the solver sees: each sphere
//! gets v = x·(h_{n+1}/h_n − 1)/dt on top of its own velocity for the step and loses it after (see
//! [`super::sim`]), so the contacts resist the approach the compression imposes (the transient overlap
//! stays near 0.03–0.06 r instead of the 0.1–0.2 r of moved centres, and the walls can keep the
//! schedule's full speed: 237 instead of 2,564 compression steps for 10,000 PCA spheres to w/c 0.3),
//! and friction and restitution act on it. rapier damps the whole velocity at the end of the step; the
//! damped field is removed, so the damping acts on the peculiar velocity alone. `remap = "positions"` is
//! the protocol before 2026-12-15: the centres are scaled before each frictionless step and the solver
//! removes the overlaps that made (with friction in the compression, where moved centres and friction
//! would fight, it is the velocity field).
//! Without the remap only the walls push, the compression travels in from them, and at moderate densities
//! (φ ≲ 0.5, w/c ≳ 0.4) the walls sweep the spheres into dense layers against themselves that the
//! relaxation does not undo — measured on PCA at w/c 0.6 (10,000 spheres): V_V/bulk V_V of 1.9 over
//! 5–20 µm from the walls without the remap, against 0.72 (5–10 µm) rising to 1.0 beyond 20 µm with it,
//! the wall depletion the seed paper's Fig. 4 shows.
//!
//! **Agitation** (`agitation` = A ≥ 0, dimensionless). The seed's dynamic stage gives every element random
//! velocities; A keeps them up: before each compression step, while the rms sphere speed is below A times
//! the wall speed v_w = Δh/dt, every sphere gets an isotropic random kick (normal components of variance
//! (A² v_w² − v_rms²)/3, from the compaction's ChaCha stream) that tops it up to A·v_w. A = 0 (default)
//! keeps only the initial velocities, which the damping removes: the walls sweep. A ≫ 1 lets the spheres
//! explore the box many times while it shrinks by one sphere, the well-mixed limit that `affine = true`
//! imposes directly. The energy it added is `agitation_energy_um2_s2` in the manifest. Dissipation
//! (`restitution`, `linear_damping`) sets how much must be added. An agitation that drives the overlap
//! past 0.5 of the smaller radius is an error that names the key.
//!
//! **Jamming on demand** (`mix.volume_fraction = "jammed"`). The walls aim at φ = [`JAMMED_AIM`] with the
//! adaptive schedule slowing at 2·`max_overlap`, checked every step, and no faster than the quasi-static
//! strain [`FRICTIONAL_STRAIN_PER_STEP`] per step (the velocity remap's contacts absorb the compression
//! until the packing jams, so the walls must stop within a step or two of it). The packing is jammed when the schedule has held the walls
//! for [`JAM_HOLD_STEPS`] steps with the overlap above that limit; the walls are then withdrawn (the box
//! grows by a quarter of the mean overlap as a strain, at least [`WITHDRAW_STEP`], whenever the overlap has
//! not fallen by 1 % in [`WITHDRAW_AFTER`] steps) until the overlaps are within `max_overlap` and the
//! packing is at rest. The friction of the compression (`compaction_friction`, else `friction`) acts
//! throughout, the hold included, so φ_J is that friction's. The manifest reports φ_J of the box
//! and of the central cube 2 d_max inside the walls, the coordination with and without rattlers and the
//! w/c that φ_J corresponds to ([`Jamming`]).
//!
//! **Around a grain** (`[interface] shape = "sphere"`, [`compact_around`]): a fixed rapier ball at the box
//! centre, frictionless like the walls; φ is the paste's, and a sphere's reach into the grain counts in
//! the overlap tolerance. Not with `volume_fraction = "jammed"`.
//!
//! The engine, its units, kinetic criterion and time-step rule: [`super::sim`].
//!
//! **Refused targets** (exit code 2, before packing): a target φ above the random close packing predicted
//! for the sampled sizes plus [`jamming::REACH_MARGIN`] ([`crate::models::jamming`], Farr & Groot 2009),
//! which no compaction reaches; the error names `mix.water_cement` or `mix.volume_fraction`. Every run
//! records the prediction as `jamming_estimate` (φ, method, w/c, refuse_above) in the manifest.
//!
//! **The hold.** With the walls at the target the packing is held until K·dt²/r_min² ≤
//! `relax_kinetic_energy` and every overlap is within `max_overlap` (checked every [`CHECK_EVERY`] steps),
//! by default while the compression's motion damps out at `linear_damping` (K × e^(−2c·dt) a step: 72–93
//! steps for PCA at w/c 0.3). `hold_from_rest = true` sets every particle at rest ([`Sim::quench`]) when
//! the walls stop and at every check of the hold after, so the hold waits only for the solver to relax the
//! overlaps (2–3 steps for PCA at w/c 0.3): φ, the V_V and λ⁻³ profiles are unchanged within a sixteenth of
//! the scatter between replicates, and 3.4 × as many pairs end within the contact tolerance (the guide,
//! "The hold", measured at 10⁵).
//!
//! **Failures** (exit code 1, `Error::Run{stage: "compaction"}`, with the step): those of
//! [`super::sim`], a target above the jamming density (the walls held for
//! [`JAM_HOLD_STEPS`] steps and the overlap still above the transient limit, or, at the target, not falling
//! by 1 % in that many steps while above `max_overlap`), a fixed shrink rate that
//! drives the overlap past 0.5, a relaxation that does not meet its tolerances within
//! [`MAX_HOLD_STEPS`] steps, and, with `[pack.attraction]` ([`super::attraction`]), a hold that the
//! attraction keeps above `max_overlap` for [`JAM_HOLD_STEPS`] steps (the error names the attraction's keys).
//! `compaction.csv` is written in every case.
//!
//! **Checkpoints** ([`super::checkpoint`]): at the end of a step, every `checkpoint_every_steps` steps, by
//! default every 10 minutes for a packing estimated above 10 minutes, and on SIGTERM or SIGINT (which then
//! stops the run), the whole state (`Saved`: the simulation, the ChaCha stream, the schedule, the rows) is
//! written into the run folder; a run resumed from it ends with the bytes of one that never stopped.

use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{Map, json};

use super::checkpoint::{self, Checkpoints, Due};
use super::sim::{
    CHECK_EVERY, DEFAULT_DT, DYNAMIC_KEYS, DYNAMIC_KNOBS, DynamicRun, Dynamics, MAX_HOLD_STEPS,
    MassModel, Sim, StepRow, fail, note_attraction, switched_off, write_rows,
};
use super::{Method, Packed, params, to_table};
use crate::base::error::{Error, Result};
use crate::base::progress::Progress;
use crate::geometry::contacts::{
    Backbone, CONTACT_TOLERANCE_REL, FRICTIONAL_RATTLER_BELOW, RATTLER_BELOW, backbone, diagnose,
};
use crate::geometry::interface::Grain;
use crate::geometry::packing::{Packing, Sphere};
use crate::geometry::polyhedron::Polyhedron;
use crate::models::jamming::{self, REACH_MARGIN};
use crate::scene::quality::{Presets, V, knob};
use crate::scene::{LoadedScene, MixUse, wc_from_volume_fraction};

/// The ChaCha stream of the initial velocities (RSA uses stream 1).
pub const COMPACTION_STREAM: u64 = 2;
/// Initial speed as a displacement per default step, in units of r_min.
pub const INITIAL_SPEED_PER_STEP: f64 = 0.02;
/// Steps with the walls held (adaptive schedule) before a compaction counts as jammed.
pub const JAM_HOLD_STEPS: u64 = 500;
/// The slowest fixed shrink rate, r_min per step (slower takes millions of steps to compress).
pub const MIN_SHRINK_RATE: f64 = 1e-4;
/// A fixed shrink rate fails when the overlap exceeds this (relative to the smaller radius).
pub const FIXED_RATE_OVERLAP_LIMIT: f64 = 0.5;

/// `pack.shrink_rate`: a fixed wall travel per step (fraction of r_min) or `"adaptive"`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(untagged)]
pub enum ShrinkRate {
    Fixed(f64),
    Schedule(ShrinkSchedule),
}

impl Default for ShrinkRate {
    fn default() -> Self {
        ShrinkRate::Schedule(ShrinkSchedule::Adaptive)
    }
}

/// `pack.remap`: how the affine remap of `affine = true` moves the spheres.
#[derive(
    Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum Remap {
    /// A velocity field the solver sees during each step (see the module documentation).
    #[default]
    Velocity,
    /// The centres are moved before each frictionless step, and the solver removes the overlaps that
    /// made; with friction in the compression the remap is the velocity field.
    Positions,
}

/// Named shrink schedules.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ShrinkSchedule {
    /// The wall travel a(φ)·r_min per default step (the default).
    Adaptive,
    /// The strain a(φ)·[`STRAIN_PER_RATE`] of the box per default step, whatever its size: the step count
    /// does not grow with N (see the module documentation).
    AdaptiveStrain,
}

/// The box strain per default step of `shrink_rate = "adaptive-strain"` for each r_min of travel of
/// the adaptive schedule: a(φ) = 0.25 (far from the target) is a strain of 0.0025 per step, the
/// travel a(φ) r_min of the 10⁴-particle PCA box (half-edge 66–114 µm, r_min 0.95 µm) within a factor
/// of 1.4 either way.
pub const STRAIN_PER_RATE: f64 = 0.01;
/// The size ratio d_max/d_min up to which the strain schedule's step count does not depend on it, and the
/// exponent of its growth beyond, for the progress bar's estimate (measured: see [`compact_checkpointed`]).
const STRAIN_STEPS_SIZE_RATIO: f64 = 26.0;
const STRAIN_STEPS_EXPONENT: f64 = 0.72;

impl ShrinkRate {
    /// Whether it is one of the adaptive schedules (with the overlap feedback and the jam detection).
    pub fn adaptive(&self) -> bool {
        matches!(self, ShrinkRate::Schedule(_))
    }
}

/// The `[pack]` keys of `method = "compaction"`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct CompactionParams {
    #[serde(flatten)]
    pub dynamics: Dynamics,
    /// φ of the dilute random start (default 0.1).
    #[serde(default = "default_initial_fraction")]
    pub initial_volume_fraction: f64,
    /// Wall travel per step as a fraction of the smallest radius, in [1e-4, 1], or "adaptive" (default), or
    /// "adaptive-strain" (the same schedule as a strain of the box per step, whatever its size).
    #[serde(default)]
    pub shrink_rate: ShrinkRate,
    /// Move the spheres with the box each step (affine remap, default true) or leave them to the walls
    /// alone (false).
    #[serde(default = "default_affine")]
    pub affine: bool,
    /// How the affine remap acts: "velocity" (default: a velocity field the solver sees) or "positions"
    /// (the centres are moved when the compression is frictionless: the protocol before 2026-12-15).
    #[serde(default)]
    pub remap: Remap,
    /// Coulomb friction during the compression only (default: `friction`, which then acts throughout).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compaction_friction: Option<f64>,
    /// The rms speed kept up during the compression, as a multiple of the wall speed (default 0: none).
    #[serde(default)]
    pub agitation: f64,
    /// Steps between two checkpoints in the run folder, ≥ 0 (0: none on a schedule; default: one every 10
    /// minutes of wall time for a packing the budget estimates above 10 minutes, else none). SIGTERM and
    /// SIGINT write one whatever it says (see the guide, "Checkpoints").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint_every_steps: Option<i64>,
    /// Set every particle at rest when the compression ends and at every check of the hold, every 10 steps
    /// (default false: the hold waits for the compression's motion to damp out at `linear_damping`). True
    /// shortens the hold to the few steps that bring the overlaps within `max_overlap`; more pairs end in
    /// contact (see the guide, "The hold").
    #[serde(default)]
    pub hold_from_rest: bool,
}

fn default_initial_fraction() -> f64 {
    0.1
}
fn default_affine() -> bool {
    true
}

impl CompactionParams {
    /// Reads and resolves the keys (gravity off, dt 1/60 s, equal masses by default).
    fn read(table: &toml::Table, l: &LoadedScene) -> Result<CompactionParams> {
        super::attraction::precheck(table, l)?;
        let mut p: CompactionParams = params(&Compaction, table, l)?;
        p.dynamics
            .resolve([0.0; 3], Some(DEFAULT_DT), MassModel::Uniform);
        Ok(p)
    }

    /// The defaults, resolved.
    pub fn defaults() -> CompactionParams {
        let mut p: CompactionParams = toml::Value::Table(toml::Table::new())
            .try_into()
            .expect("every key has a default");
        p.dynamics
            .resolve([0.0; 3], Some(DEFAULT_DT), MassModel::Uniform);
        p
    }
}

/// `pack.method = "compaction"`.
pub struct Compaction;

impl Method for Compaction {
    fn name(&self) -> &'static str {
        "compaction"
    }

    fn mix(&self) -> MixUse {
        MixUse::Target
    }

    fn jams(&self) -> bool {
        true
    }

    fn keys(&self) -> Vec<&'static str> {
        let mut k = DYNAMIC_KEYS.to_vec();
        k.extend([
            "initial_volume_fraction",
            "shrink_rate",
            "affine",
            "remap",
            "compaction_friction",
            "agitation",
            "checkpoint_every_steps",
            "hold_from_rest",
        ]);
        k
    }

    fn presets(&self) -> Presets {
        let [solver, overlap, relax] = DYNAMIC_KNOBS;
        Presets {
            knobs: vec![
                knob(
                    "dt",
                    [V::F(1.0 / 30.0), V::F(1.0 / 120.0), V::F(1.0 / 240.0)],
                ),
                solver,
                overlap,
                relax,
                knob("initial_volume_fraction", [V::F(0.3), V::F(0.1), V::F(0.1)]),
            ],
            defaults: to_table(&CompactionParams::defaults()),
        }
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<CompactionParams>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let p = CompactionParams::read(table, l)?;
        p.dynamics.check(l)?;
        if l.jammed() && l.grain_radius().is_some() {
            return Err(l.value_error(
                "mix.volume_fraction",
                "\"jammed\" is not available around a grain ([interface] shape = \"sphere\"): give water_cement or a number",
            ));
        }
        let phi0 = p.initial_volume_fraction;
        if !(phi0.is_finite() && (1e-4..=0.3).contains(&phi0)) {
            return Err(l.value_error(
                "pack.initial_volume_fraction",
                format!(
                    "must be in [1e-4, 0.3] (random sequential addition places the start), got {phi0}"
                ),
            ));
        }
        if let ShrinkRate::Fixed(r) = p.shrink_rate
            && !(r.is_finite() && (MIN_SHRINK_RATE..=1.0).contains(&r))
        {
            return Err(l.value_error(
                "pack.shrink_rate",
                format!(
                    "must be \"adaptive\" or a wall travel per step in [{MIN_SHRINK_RATE}, 1] of the smallest radius, got {r}"
                ),
            ));
        }
        if let Some(mu) = p.compaction_friction
            && !(mu.is_finite() && (0.0..=10.0).contains(&mu))
        {
            return Err(l.value_error(
                "pack.compaction_friction",
                format!("must be in [0, 10], got {mu}"),
            ));
        }
        if !(p.agitation.is_finite() && (0.0..=100.0).contains(&p.agitation)) {
            return Err(l.value_error(
                "pack.agitation",
                format!(
                    "must be in [0, 100] (the rms speed kept up, in wall speeds), got {}",
                    p.agitation
                ),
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
        if l.jammed() && !p.shrink_rate.adaptive() {
            return Err(l.value_error(
                "pack.shrink_rate",
                "mix.volume_fraction = \"jammed\" needs the adaptive schedule (it detects the jam): remove shrink_rate",
            ));
        }
        if let Ok(phi) = l.target_fraction()
            && phi0 >= phi
            && !preset_start(l)
        {
            return Err(l.value_error(
                "pack.initial_volume_fraction",
                format!(
                    "must be below the target φ = {phi:.4} (of mix.water_cement or mix.volume_fraction), got {phi0}"
                ),
            ));
        }
        // The estimate is of spheres: convex grains jam denser (near-spherical ellipsoids, 0.735 against
        // 0.64 for equal spheres; Donev et al. 2004) or looser (needles), so a grain target it would refuse
        // is tried, and a compaction that jams short of it fails naming φ_J.
        if !l.jammed() && l.grain_shape().is_none() {
            refuse_beyond_jamming(l)?;
        }
        Ok(to_table(&p))
    }

    fn pack(&self, table: &toml::Table, l: &LoadedScene, out: &Path) -> Result<Packed> {
        let shapes = crate::models::shape::library(l)?;
        self.pack_with(table, l, out, shapes.as_deref())
    }
}

impl Compaction {
    /// [`Method::pack`] with the scene's shape library (None: spheres; see [`super::sim`], "Convex
    /// grains").
    pub fn pack_with(
        &self,
        table: &toml::Table,
        l: &LoadedScene,
        out: &Path,
        shapes: Option<&[Polyhedron]>,
    ) -> Result<Packed> {
        let mut p = CompactionParams::read(table, l)?;
        refuse_attraction_with_shapes(&p.dynamics, shapes, l)?;
        if preset_start(l)
            && let Ok(phi) = l.target_fraction()
        {
            // A preset's dense start is at most half the target.
            p.initial_volume_fraction = p.initial_volume_fraction.min(0.5 * phi);
        }
        let (diameters, edge) = if l.jammed() {
            (l.psd()?.sample(l.mix()?.particles), None)
        } else {
            let sample = l.sample_mix()?;
            let edge = sample.edge();
            (sample.diameters, Some(edge))
        };
        let mut rows = Vec::new();
        let every = p.checkpoint_every_steps.map(|n| n.max(0) as u64);
        let (mut checkpoints, state) = Checkpoints::open(out, l, "compaction", every)?;
        let resume = state
            .map(|b| {
                checkpoint::decode::<Saved<Sim, ChaCha8Rng, Vec<StepRow>>>(
                    &out.join(checkpoint::FILE),
                    &b,
                )
            })
            .transpose()?;
        let run = compact_checkpointed(
            &diameters,
            edge,
            l.grain_radius(),
            l.seed(),
            &p,
            l.scene.cement.density_g_cm3,
            &mut rows,
            Some(&mut checkpoints),
            resume,
            shapes,
        );
        write_rows(&out.join("compaction.csv"), &rows)?;
        if !matches!(run, Err(Error::Interrupted { .. })) {
            // Finished or failed: nothing to resume.
            checkpoints.remove()?;
        }
        let run = run
            .map_err(|e| note_attraction(&p.dynamics, e))
            .map_err(|e| note_jamming(e, &diameters, edge))?;
        let mut results = Map::new();
        if l.jammed() {
            let j = jamming(
                &run.packing,
                l.scene.cement.density_g_cm3,
                p.compaction_friction.unwrap_or(p.dynamics.friction) > 0.0,
            )?;
            tracing::info!(
                "jammed at φ_J = {:.4} (central cube {}), coordination {:.2} ({:.2} without the {} rattlers), w/c {:.3}",
                j.phi_j,
                j.phi_j_central
                    .map_or("too small".to_string(), |p| format!("{p:.4}")),
                j.coordination,
                j.backbone.coordination,
                j.backbone.rattlers,
                j.water_cement
            );
            results.insert("jamming".into(), json!(j));
        }
        let estimate = jamming::estimate(&diameters);
        results.insert(
            "jamming_estimate".into(),
            json!({
                "phi": estimate.phi,
                "method": estimate.method,
                "water_cement": wc_from_volume_fraction(estimate.phi, l.scene.cement.density_g_cm3),
                "refuse_above": estimate.refuse_above,
            }),
        );
        results.insert("dynamics".into(), run.manifest);
        results.insert("resumed_from_step".into(), json!(checkpoints.resumed_from));
        results.insert("checkpoints".into(), checkpoints.to_json());
        Ok(Packed {
            packing: run.packing,
            results,
        })
    }
}

/// `[pack.attraction]` acts between spheres: refused with a shape library.
pub(super) fn refuse_attraction_with_shapes(
    d: &super::sim::Dynamics,
    shapes: Option<&[Polyhedron]>,
    l: &LoadedScene,
) -> Result<()> {
    if d.attraction.is_some() && shapes.is_some() {
        return Err(l.value_error(
            "pack.attraction",
            "the attraction acts between spheres: it is not available with convex grains ([shape] other than \"sphere\")",
        ));
    }
    Ok(())
}

/// A run that jammed short of its target, with what the jamming estimate says of these sizes: the
/// unbounded packing's φ_J, and the walls' distance in largest diameters (walls loosen the layers next to
/// them, so a small box jams below φ_J).
fn note_jamming(e: Error, diameters: &[f64], edge: Option<f64>) -> Error {
    match e {
        Error::Run { stage, message } if message.contains("jammed at") => {
            let estimate = jamming::estimate(diameters);
            let d_max = diameters.iter().copied().fold(0.0, f64::max);
            let walls = edge.map_or(String::new(), |l| {
                format!(
                    "; the walls of this box are {:.1} d_max apart, and walls loosen the layers next to \
                     them, so a small box jams below φ_J (more particles get closer to it)",
                    l / d_max
                )
            });
            Error::Run {
                stage,
                message: format!(
                    "{message} (for these sizes an unbounded random close packing is predicted at φ_J = \
                     {:.4}, {}{walls})",
                    estimate.phi, estimate.method
                ),
            }
        }
        e => e,
    }
}

/// The most diameters the jamming estimate samples from the size law (a quantile sample of 10⁶ sizes
/// gives the law's estimate to far better than the refusal's margin, in about 50 ms).
const JAMMING_SAMPLE: usize = 1_000_000;

/// Refuses a target φ of `[mix]` that no compaction of its sizes reaches: above the random close packing
/// predicted for the sampled sizes plus [`jamming::REACH_MARGIN`] (see [`crate::models::jamming`]). The
/// error names the key the scene used and the w/c or φ that would be accepted.
fn refuse_beyond_jamming(l: &LoadedScene) -> Result<()> {
    let mix = l.mix()?;
    let phi = l.target_fraction()?;
    // The quantile sample of the law: the mix's own diameters up to JAMMING_SAMPLE particles, and as many
    // quantiles of the same law beyond (the estimate is then the law's; the memory estimate, which runs
    // after the scene is read, is what refuses a count the machine cannot hold).
    let e = jamming::estimate(&l.psd()?.sample(mix.particles.min(JAMMING_SAMPLE)));
    if phi <= e.refuse_above {
        return Ok(());
    }
    let wc = |p: f64| wc_from_volume_fraction(p, l.scene.cement.density_g_cm3);
    let (key, target, accepted) = match mix.water_cement {
        Some(w) => (
            "mix.water_cement",
            format!("w/c {w} (φ = {phi:.4})"),
            format!(
                "w/c of at least {:.4}",
                (wc(e.refuse_above) * 1e4).ceil() / 1e4
            ),
        ),
        None => (
            "mix.volume_fraction",
            format!("φ = {phi}"),
            format!("φ of at most {:.4}", (e.refuse_above * 1e4).floor() / 1e4),
        ),
    };
    let jammed = if l.grain_radius().is_none() {
        ", or mix.volume_fraction = \"jammed\" to compress until the packing jams"
    } else {
        ""
    };
    Err(l.value_error(
        key,
        format!(
            "the target {target} is denser than these sizes can pack: their random close packing is predicted at φ_J = {:.4} (w/c {:.4}; {}), and no compaction reaches beyond φ_J + {REACH_MARGIN} = {:.4}; give a {accepted}{jammed}",
            e.phi,
            wc(e.phi),
            e.method,
            e.refuse_above,
        ),
    ))
}

/// Whether a quality preset (not the scene) chose `initial_volume_fraction`: its start is then at most
/// half the target φ (`draft` starts at 0.3, which a dilute target would not allow).
fn preset_start(l: &LoadedScene) -> bool {
    l.quality
        .filled
        .iter()
        .any(|k| k == "pack.initial_volume_fraction")
}

/// What a compaction to `volume_fraction = "jammed"` reports.
#[derive(Debug, Clone, Serialize)]
pub struct Jamming {
    /// φ_J of the whole box: solid volume (overlaps removed) over the box volume.
    pub phi_j: f64,
    /// φ_J in the central cube 2 d_max inside every wall: the volume of the spheres whose centres lie in
    /// it over its volume (None when the box is narrower than 4 d_max).
    pub phi_j_central: Option<f64>,
    /// The central cube's edge, µm.
    pub central_cube_um: f64,
    /// Mean sphere contacts per sphere, all spheres (2·contacts/N).
    pub coordination: f64,
    /// The rigid backbone: rattlers removed, wall contacts counted.
    pub backbone: Backbone,
    /// The water/cement ratio φ_J corresponds to, (1 − φ)/φ · ρw/ρc.
    pub water_cement: f64,
}

/// The jamming measures of a jammed packing of cement of density `density` g/cm³ (`frictional`: its
/// contacts carry friction, which sets the rattler criterion of [`backbone`]). With convex grains the
/// contacts are parry's exact ones and a wall contact is a vertex within the tolerance of the wall
/// ([`crate::geometry::contacts`]).
pub fn jamming(p: &Packing, density: f64, frictional: bool) -> Result<Jamming> {
    let min_contacts = if frictional {
        FRICTIONAL_RATTLER_BELOW
    } else {
        RATTLER_BELOW
    };
    let (diag, backbone) = (
        diagnose(p, CONTACT_TOLERANCE_REL),
        backbone(p, CONTACT_TOLERANCE_REL, min_contacts),
    );
    let d_max = 2.0 * p.spheres.iter().map(|s| s.radius).fold(0.0, f64::max);
    let (lo, hi) = (
        p.box_min.map(|x| x + 2.0 * d_max),
        p.box_max.map(|x| x - 2.0 * d_max),
    );
    let edge = (0..3).map(|k| hi[k] - lo[k]).fold(f64::INFINITY, f64::min);
    let central = (edge > 0.0).then(|| {
        let inside: f64 = p
            .spheres
            .iter()
            .filter(|s| (0..3).all(|k| s.center[k] >= lo[k] && s.center[k] < hi[k]))
            .map(Sphere::volume)
            .sum();
        inside / (0..3).map(|k| hi[k] - lo[k]).product::<f64>()
    });
    Ok(Jamming {
        phi_j: diag.volume_fraction_corrected,
        phi_j_central: central,
        central_cube_um: edge.max(0.0),
        coordination: diag.coordination,
        backbone,
        water_cement: wc_from_volume_fraction(diag.volume_fraction_corrected, density),
    })
}

/// Frictionless adaptive wall travel per step, in r_min, at φ for target φ_t (before the feedback factor).
pub fn adaptive_rate(phi: f64, target: f64) -> f64 {
    0.04 + 0.21 * ((target - phi) / 0.15).clamp(0.0, 1.0)
}

/// The volume fraction a compaction to "jammed" aims at: the schedule's target, which the packing never
/// reaches (it jams first; random close packing of equal spheres is ≈ 0.64, of wide cement mixes ≈ 0.7).
pub const JAMMED_AIM: f64 = 0.80;
/// Least relative growth of the half-edge each time the walls of a jammed packing are withdrawn.
pub const WITHDRAW_STEP: f64 = 5e-4;
/// Largest strain of the box per step while friction acts in the compression, and in a compaction to
/// "jammed": a quasi-static compression, since a frictional packing cannot relax the overlaps a fast
/// compression leaves, and a jam must be met within a step or two.
pub const FRICTIONAL_STRAIN_PER_STEP: f64 = 1e-3;
/// Steps without a 1 % fall of the overlap before the walls of a jammed packing are withdrawn again.
pub const WITHDRAW_AFTER: u64 = 50;

/// Compacts spheres of the given diameters (µm) to the cube of edge `edge` (µm), or, with `edge` None,
/// until the packing jams (see the module documentation); `density_g_cm3`, the cement's, converts an
/// attraction into the packer's mass units.
pub fn compact(
    diameters: &[f64],
    edge: Option<f64>,
    seed: u64,
    settings: &CompactionParams,
    density_g_cm3: f64,
    rows: &mut Vec<StepRow>,
) -> Result<DynamicRun> {
    compact_around(diameters, edge, None, seed, settings, density_g_cm3, rows)
}

/// [`compact`] around a fixed grain of radius `grain` (µm) at the box centre: a rapier fixed ball,
/// frictionless like the walls, that the spheres start outside of (RSA around it) and that the overlap
/// tolerance covers (a sphere's reach into it relative to its radius counts as a wall penetration). φ is
/// the paste's, the solid over the box less the grain.
pub fn compact_around(
    diameters: &[f64],
    edge: Option<f64>,
    grain: Option<f64>,
    seed: u64,
    settings: &CompactionParams,
    density_g_cm3: f64,
    rows: &mut Vec<StepRow>,
) -> Result<DynamicRun> {
    compact_checkpointed(
        diameters,
        edge,
        grain,
        seed,
        settings,
        density_g_cm3,
        rows,
        None,
        None,
        None,
    )
}

/// [`compact`] of convex grains of the library `shapes` (None: spheres; see [`super::sim`], "Convex
/// grains"): the dilute start is the exact RSA of the grains ([`crate::methods::rsa::pack_shaped`]).
pub fn compact_shaped(
    diameters: &[f64],
    edge: Option<f64>,
    seed: u64,
    settings: &CompactionParams,
    density_g_cm3: f64,
    rows: &mut Vec<StepRow>,
    shapes: Option<&[Polyhedron]>,
) -> Result<DynamicRun> {
    compact_checkpointed(
        diameters,
        edge,
        None,
        seed,
        settings,
        density_g_cm3,
        rows,
        None,
        None,
        shapes,
    )
}

/// The state of a compaction between two steps, as a checkpoint holds it ([`super::checkpoint`]): the
/// simulation, the ChaCha stream, the rows of `compaction.csv`, and the schedule's variables. Written from
/// references (`S = &Sim`, …), read back owned; postcard encodes both alike.
#[derive(Serialize, Deserialize)]
struct Saved<S, R, W> {
    sim: S,
    rng: R,
    rows: W,
    /// Steps done.
    step: u64,
    /// The walls' half-edge, µm.
    h: f64,
    /// The adaptive schedule's feedback factor.
    f: f64,
    /// Steps the schedule has held the walls.
    held: u64,
    hold_start: Option<u64>,
    best: (f64, u64),
    peak: f64,
    compress_time: f64,
    agitation_energy: f64,
    jam: Option<f64>,
    withdrawals: u32,
    relaxed_without_friction: bool,
    friction_now: f64,
    /// Wall time so far, s.
    elapsed_s: f64,
}

/// [`compact_around`] with checkpoints written into `checkpoints` (see [`super::checkpoint`]), continuing
/// from `resume` when given (the state of a checkpoint of the same scene).
#[allow(clippy::too_many_arguments)]
fn compact_checkpointed(
    diameters: &[f64],
    edge: Option<f64>,
    grain: Option<f64>,
    seed: u64,
    settings: &CompactionParams,
    density_g_cm3: f64,
    rows: &mut Vec<StepRow>,
    mut checkpoints: Option<&mut Checkpoints>,
    resume: Option<Saved<Sim, ChaCha8Rng, Vec<StepRow>>>,
    shapes: Option<&[Polyhedron]>,
) -> Result<DynamicRun> {
    let v_grain = grain.map_or(0.0, |r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3));
    let mut started = std::time::Instant::now();
    let d_max = diameters.iter().cloned().fold(0.0, f64::max);
    let solid: f64 = diameters
        .iter()
        .map(|&d| Sphere::volume_of_diameter(d))
        .sum();
    let to_jam = edge.is_none();
    let edge = edge.unwrap_or_else(|| (solid / JAMMED_AIM).cbrt());
    if d_max >= edge {
        return Err(fail(
            "compaction",
            0,
            format!(
                "the target box edge {edge:.3} µm is not larger than the largest particle (d = {d_max:.3} µm): more particles or a lower φ"
            ),
        ));
    }
    let target = solid / (edge.powi(3) - v_grain);
    let h_target = 0.5 * edge;
    let h0 = if v_grain > 0.0 {
        0.5 * (solid / settings.initial_volume_fraction + v_grain).cbrt()
    } else {
        h_target * (target / settings.initial_volume_fraction).cbrt()
    };
    let grain = grain.map(|r| Grain::centred([-h0; 3], [h0; 3], r));
    let mu = settings.dynamics.friction;
    let mu_compression = settings.compaction_friction.unwrap_or(mu);
    // Grains always turn (normal forces off their centroid).
    let lock = mu == 0.0 && mu_compression == 0.0 && shapes.is_none();
    // A compaction to "jammed" keeps the compression's friction in its hold: φ_J is that friction's.
    let mu_hold = if to_jam { mu_compression } else { mu };
    let dt = settings.dynamics.dt.expect("compaction always has dt");
    let resumed = resume.is_some();
    let saved = match resume {
        Some(mut s) => {
            s.sim.restored("compaction");
            s
        }
        None => start(
            diameters,
            h0,
            grain.as_ref(),
            seed,
            settings,
            density_g_cm3,
            lock,
            mu_compression,
            shapes,
        )?,
    };
    let Saved {
        mut sim,
        mut rng,
        rows: saved_rows,
        mut step,
        mut h,
        mut f,
        mut held,
        mut hold_start,
        mut best,
        mut peak,
        mut compress_time,
        mut agitation_energy,
        mut jam,
        mut withdrawals,
        mut relaxed_without_friction,
        mut friction_now,
        elapsed_s,
    } = saved;
    if resumed {
        *rows = saved_rows;
        started = std::time::Instant::now()
            .checked_sub(std::time::Duration::from_secs_f64(elapsed_s))
            .unwrap_or(started);
    }
    let r_min = sim.r_min;
    let v0 = INITIAL_SPEED_PER_STEP * r_min / DEFAULT_DT;
    // The overlap at which the adaptive schedule slows the walls; to find the jam, close to the tolerance.
    let limit = if to_jam {
        2.0 * settings.dynamics.max_overlap
    } else {
        (10.0 * settings.dynamics.max_overlap).max(0.05)
    };
    // The overlap is checked every CHECK_EVERY steps; to find the jam, every step (the walls must stop
    // within a step or two of it, since the velocity remap's contacts hide the approach until then).
    let check_every = if to_jam { 1 } else { CHECK_EVERY };
    // The expected compression steps, for the progress bar's ETA and the stall limit: the walls' travel
    // over their mean travel per step (the adaptive schedule averages about 0.2 r_min per 1/60 s with
    // the velocity remap: 237 steps for 10,000 PCA spheres to w/c 0.3, 510 for 100,000), or the
    // quasi-static strain steps where friction or a jam search caps the rate.
    let per_step = match settings.shrink_rate {
        ShrinkRate::Fixed(r) => r,
        ShrinkRate::Schedule(ShrinkSchedule::Adaptive) => 0.2 * dt / DEFAULT_DT,
        ShrinkRate::Schedule(ShrinkSchedule::AdaptiveStrain) => 0.0,
    };
    let mut nominal = if per_step > 0.0 {
        (h0 - h_target) / (per_step * r_min)
    } else {
        // The strain schedule's steps grow with the size range, where the time-step rule halves dt to
        // keep the fastest sphere under r_min/2 a step: 268–288 compression steps for 1.9–50 µm
        // (d_max/d_min 26, 10⁴–10⁶ PCA particles), 648 and 787 for 1–100 µm (100, 820,000 particles,
        // dt halved five times), so the count grows as (d_max/d_min / 26)^0.72 beyond 26.
        let r_max = sim.radii.iter().copied().fold(0.0, f64::max);
        let range = (r_max / r_min / STRAIN_STEPS_SIZE_RATIO).max(1.0);
        (h0 / h_target).ln() / (0.2 * STRAIN_PER_RATE * dt / DEFAULT_DT)
            * range.powf(STRAIN_STEPS_EXPONENT)
    };
    if mu_compression > 0.0 || to_jam {
        nominal =
            nominal.max((h0 / h_target).ln() / (FRICTIONAL_STRAIN_PER_STEP * dt / DEFAULT_DT));
    }
    let nominal = nominal.ceil() as u64;
    let max_compress_steps = nominal.saturating_mul(20).saturating_add(10_000);
    // The hold: about 100 steps of damping (72–93 measured), one check from rest.
    let expected_hold = if settings.hold_from_rest {
        CHECK_EVERY
    } else {
        100
    };
    let progress = Progress::new("compaction", nominal + expected_hold);
    progress.start_at(step);
    let offset = [h_target; 3];
    let final_diag = loop {
        // The end of step `step`: the state a checkpoint holds.
        if let Some(c) = checkpoints.as_deref_mut()
            && let Some(due) = c.due(step)
        {
            c.write(
                step,
                &Saved {
                    sim: &sim,
                    rng: &rng,
                    rows: &*rows,
                    step,
                    h,
                    f,
                    held,
                    hold_start,
                    best,
                    peak,
                    compress_time,
                    agitation_energy,
                    jam,
                    withdrawals,
                    relaxed_without_friction,
                    friction_now,
                    elapsed_s: started.elapsed().as_secs_f64(),
                },
            )?;
            if due == Due::Stop {
                return Err(c.stopped(step));
            }
        }
        step += 1;
        let mut strain = 0.0;
        let schedule_started = std::time::Instant::now();
        if hold_start.is_none() {
            let phi = solid / ((2.0 * h).powi(3) - v_grain);
            // The travel per step and the step it is per: a fixed rate per step of the scene's dt, the
            // adaptive schedule per default step (1/60 s), so that its wall speed does not depend on dt; a
            // halved dt halves the travel, keeping the wall speed.
            let (mut rate, per) = match settings.shrink_rate {
                ShrinkRate::Fixed(r) => (r, sim.dt / dt),
                ShrinkRate::Schedule(ShrinkSchedule::Adaptive) => {
                    (adaptive_rate(phi, target), sim.dt / DEFAULT_DT)
                }
                // The same a(φ) as a strain of the box: a travel of a·STRAIN_PER_RATE·h.
                ShrinkRate::Schedule(ShrinkSchedule::AdaptiveStrain) => (
                    adaptive_rate(phi, target) * STRAIN_PER_RATE * h / r_min,
                    sim.dt / DEFAULT_DT,
                ),
            };
            if friction_now > 0.0 || to_jam {
                rate = rate.min(FRICTIONAL_STRAIN_PER_STEP * h / r_min);
            }
            if settings.shrink_rate.adaptive() {
                // The feedback slows the quasi-static frictional rate too.
                rate *= f;
            }
            // The walls' speed enters the time-step rule, so that their travel per step follows it. Under
            // the strain schedule with the affine remap the spheres next to a wall move with it, and what
            // the rule must bound is how fast neighbours close in: the strain over a largest diameter.
            sim.wall_speed = rate * r_min * per / sim.dt;
            if settings.shrink_rate == ShrinkRate::Schedule(ShrinkSchedule::AdaptiveStrain)
                && settings.affine
            {
                sim.wall_speed *=
                    (2.0 * sim.radii.iter().cloned().fold(0.0, f64::max) / h).min(1.0);
            }
            sim.time_step_rule(step, dt)?;
            let per = match settings.shrink_rate {
                ShrinkRate::Fixed(_) => sim.dt / dt,
                ShrinkRate::Schedule(_) => sim.dt / DEFAULT_DT,
            };
            let h_next = (h - rate * r_min * per).max(h_target);
            if settings.affine {
                if settings.remap == Remap::Positions && friction_now == 0.0 {
                    sim.scale_centres(h_next / h);
                } else {
                    // The remap as a velocity field the solver sees (see the module doc).
                    strain = h_next / h - 1.0;
                }
            }
            if settings.agitation > 0.0 {
                let wall_speed = (h - h_next) / sim.dt;
                agitation_energy += sim.agitate(settings.agitation * wall_speed, &mut rng);
            }
            h = h_next;
            sim.move_walls(h);
            if h <= h_target {
                sim.wall_speed = 0.0;
            }
        }
        sim.profile.schedule += schedule_started.elapsed().as_secs_f64();
        let state = sim.step(step, [-h; 3], [h; 3], dt, strain)?;
        progress.set(step);
        let reached = hold_start.is_none() && h <= h_target;
        if !step.is_multiple_of(check_every) && !reached {
            continue;
        }
        let checks_started = std::time::Instant::now();
        let packing = sim.packing([-h; 3], [h; 3], offset);
        let diag = sim.diagnose(&packing, CONTACT_TOLERANCE_REL);
        if step.is_multiple_of(CHECK_EVERY) || reached {
            rows.push(StepRow {
                step,
                box_edge_um: 2.0 * h,
                diagnostics: diag,
                kinetic_energy: state.kinetic_energy,
                wall_force: sim.wall_force(),
            });
        }
        sim.profile.checks += checks_started.elapsed().as_secs_f64();
        let into_grain = grain.map_or(0.0, |g| {
            let g = Grain {
                centre: [h_target; 3],
                ..g
            };
            if sim.shaped() {
                return sim.grain_reach_into_ball(&packing, g.centre, g.radius);
            }
            packing
                .spheres
                .iter()
                .map(|s| g.penetration(s.center, s.radius) / s.radius)
                .fold(0.0, f64::max)
        });
        let worst = diag
            .max_overlap_rel
            .max(diag.max_wall_penetration_rel)
            .max(into_grain);
        match hold_start {
            None => {
                peak = peak.max(worst);
                if settings.agitation > 0.0 && worst > FIXED_RATE_OVERLAP_LIMIT {
                    return Err(fail(
                        "compaction",
                        step,
                        format!(
                            "the agitation drove the overlap to {worst:.3} of the smaller radius at φ = {:.4}: the solver cannot hold pack.agitation = {}; lower pack.agitation",
                            diag.volume_fraction, settings.agitation
                        ),
                    ));
                }
                match settings.shrink_rate {
                    ShrinkRate::Fixed(r) => {
                        if worst > FIXED_RATE_OVERLAP_LIMIT {
                            return Err(fail(
                                "compaction",
                                step,
                                format!(
                                    "the overlap grew to {worst:.3} of the smaller radius at φ = {:.4} (target {target:.4}) with shrink_rate = {r}: lower shrink_rate or use \"adaptive\"; if it persists the target is above the jamming density",
                                    diag.volume_fraction
                                ),
                            ));
                        }
                    }
                    ShrinkRate::Schedule(_) => {
                        if worst > limit {
                            f = if f <= 1.0 / 64.0 { 0.0 } else { 0.5 * f };
                        } else if worst < 0.5 * limit {
                            f = if f == 0.0 {
                                1.0 / 64.0
                            } else {
                                (2.0 * f).min(1.0)
                            };
                        }
                        if f == 0.0 {
                            held += check_every;
                            if held >= JAM_HOLD_STEPS && to_jam {
                                // Jammed, as asked: hold, withdrawing the walls until it relaxes.
                                jam = Some(diag.volume_fraction);
                                hold_start = Some(step);
                                compress_time = started.elapsed().as_secs_f64();
                                if settings.hold_from_rest {
                                    sim.quench();
                                }
                                best = (worst, step);
                                continue;
                            }
                            if held >= JAM_HOLD_STEPS {
                                return Err(fail(
                                    "compaction",
                                    step,
                                    format!(
                                        "jammed at φ = {:.4} before the target φ = {target:.4}: with the walls held for {held} steps the overlap stays at {worst:.3} of the smaller radius (limit {limit:.3}, coordination {:.2}). The target is above the jamming density of this mix (random close packing of equal spheres is ≈ 0.64, lower with friction during the compression: see pack.compaction_friction): lower it, or ask for mix.volume_fraction = \"jammed\"",
                                        diag.volume_fraction, diag.coordination
                                    ),
                                ));
                            }
                        } else {
                            held = 0;
                        }
                    }
                }
                if reached && to_jam {
                    return Err(fail(
                        "compaction",
                        step,
                        format!(
                            "did not jam before φ = {JAMMED_AIM}: this mix packs denser than the aim of mix.volume_fraction = \"jammed\"; give a volume_fraction or water_cement instead"
                        ),
                    ));
                }
                if reached {
                    hold_start = Some(step);
                    compress_time = started.elapsed().as_secs_f64();
                    if settings.hold_from_rest {
                        sim.quench();
                    }
                    if friction_now > 0.0 && worst > settings.dynamics.max_overlap {
                        // Overlaps a frictional hold cannot undo: relax them without friction first
                        // (the friction of the hold comes back once they are within tolerance).
                        sim.set_friction(0.0);
                        friction_now = 0.0;
                        relaxed_without_friction = true;
                    }
                } else if step > max_compress_steps {
                    return Err(fail(
                        "compaction",
                        step,
                        format!(
                            "stalled: the walls did not reach the target within {max_compress_steps} steps (φ = {:.4} of {target:.4})",
                            diag.volume_fraction
                        ),
                    ));
                }
            }
            Some(s0) => {
                // With the walls held, an overlap this large is the attraction's (the compression's
                // transients reach it without any).
                sim.check_attraction(step, worst, &packing)?;
                // The hold takes `friction`: a lower friction at once, a higher one once the hold has
                // brought the overlaps within tolerance (a frictional hold cannot undo overlaps).
                if friction_now != mu_hold
                    && (mu_hold < friction_now || worst <= settings.dynamics.max_overlap)
                {
                    sim.set_friction(mu_hold);
                    friction_now = mu_hold;
                    best = (worst, step);
                }
                let ke = sim.kinetic_rel(state.kinetic_energy);
                if friction_now == mu_hold
                    && ke <= settings.dynamics.relax_kinetic_energy
                    && worst <= settings.dynamics.max_overlap
                {
                    // The step checks see rapier's tracked pairs; the export is checked over all pairs.
                    let exact = diagnose(&packing, CONTACT_TOLERANCE_REL);
                    let worst = exact
                        .max_overlap_rel
                        .max(exact.max_wall_penetration_rel)
                        .max(into_grain);
                    if worst <= settings.dynamics.max_overlap {
                        break exact;
                    }
                }
                if worst < 0.99 * best.0 {
                    best = (worst, step);
                }
                if jam.is_some()
                    && worst > settings.dynamics.max_overlap
                    && step - best.1 >= WITHDRAW_AFTER
                {
                    // Withdraw by a quarter of the mean overlap (as a strain), at least WITHDRAW_STEP.
                    let strain = (0.25 * diag.mean_overlap_rel * r_min / h).max(WITHDRAW_STEP);
                    let grown = h * (1.0 + strain);
                    if settings.affine {
                        sim.scale_centres(grown / h);
                    }
                    h = grown;
                    sim.move_walls(h);
                    withdrawals += 1;
                    best = (worst, step);
                }
                if !to_jam
                    && worst > settings.dynamics.max_overlap
                    && step - best.1 >= JAM_HOLD_STEPS
                {
                    if let Some(e) = sim.attraction_holds_overlap(
                        step,
                        worst,
                        settings.dynamics.max_overlap,
                        JAM_HOLD_STEPS,
                    ) {
                        return Err(e);
                    }
                    return Err(fail(
                        "compaction",
                        step,
                        format!(
                            "jammed at the target φ = {target:.4}: with the walls held the overlap has stayed at {worst:.4} of the smaller radius for {JAM_HOLD_STEPS} steps (tolerance {}, coordination {:.2}). The target is above the jamming density of this mix in this box (random close packing of equal spheres is ≈ 0.64; walls lower it in small boxes, friction during the compression too): lower it, use more particles, or ask for mix.volume_fraction = \"jammed\"",
                            settings.dynamics.max_overlap, diag.coordination
                        ),
                    ));
                }
                if step - s0 >= MAX_HOLD_STEPS {
                    return Err(fail(
                        "compaction",
                        step,
                        format!(
                            "stalled: the relaxation at φ = {:.4} did not converge in {MAX_HOLD_STEPS} steps: kinetic energy {ke:.2e} (tolerance {:.1e}), max overlap {worst:.4} (tolerance {}). Raise linear_damping, lower restitution or the target",
                            diag.volume_fraction,
                            settings.dynamics.relax_kinetic_energy,
                            settings.dynamics.max_overlap
                        ),
                    ));
                }
                if settings.hold_from_rest && step.is_multiple_of(CHECK_EVERY) {
                    sim.quench();
                }
            }
        }
    };
    if let Some(c) = checkpoints {
        c.release();
    }
    progress.finish();
    let hold_steps = step - hold_start.expect("broke out of the hold");
    let wall = started.elapsed().as_secs_f64();
    let mut manifest = json!({
        "settings": settings,
        "length_unit_um": r_min,
        "dt_final_s": sim.dt,
        "dt_min_s": sim.dt_min,
        "dt_halvings": sim.dt_halvings,
        "initial_speed_um_s": v0,
        "box_edge_start_um": 2.0 * h0,
        "steps_compression": hold_start.unwrap(),
        "steps_hold": hold_steps,
        "peak_overlap_during_compression": peak,
        "friction_during_compression": mu_compression,
        "hold_relaxed_without_friction": relaxed_without_friction,
        "agitation_energy_um2_s2": agitation_energy,
        "switched_off": switched_off(&settings.dynamics, lock),
        "wall_time_compression_s": compress_time,
        "wall_time_s": wall,
        "ms_per_step": 1e3 * wall / step as f64,
        "step_profile": sim.profile.to_json(),
        "final": final_diag,
    });
    if sim.shaped() {
        manifest["spin_capped"] = json!(sim.spin_capped);
    }
    if sim.attraction.is_some() {
        // The speed that agitates a sphere: the agitation at the top wall speed, else the initial speed.
        let wall_speed = match settings.shrink_rate {
            ShrinkRate::Fixed(r) => r * r_min / dt,
            ShrinkRate::Schedule(ShrinkSchedule::Adaptive) => {
                adaptive_rate(0.0, 1.0) * r_min / DEFAULT_DT
            }
            ShrinkRate::Schedule(ShrinkSchedule::AdaptiveStrain) => {
                adaptive_rate(0.0, 1.0) * STRAIN_PER_RATE * h0 / DEFAULT_DT
            }
        };
        let v_ref = if settings.agitation > 0.0 {
            settings.agitation * wall_speed
        } else {
            v0
        };
        manifest["attraction"] = sim.attraction_summary(v_ref, 0.0, dt);
    }
    if let Some(phi) = jam {
        manifest["jam"] = json!({
            "phi_when_the_walls_stopped": phi,
            "withdrawals": withdrawals,
            "box_edge_um": 2.0 * h,
        });
    }
    Ok(DynamicRun {
        packing: sim.packing([-h; 3], [h; 3], [h; 3]),
        manifest,
    })
}

/// The start of a compaction: the spheres by RSA in the cube of half-edge `h0` (around `grain`), the
/// rapier world with its six kinematic walls (and the grain's fixed ball), the friction of the compression,
/// the attraction, and the initial velocities from the compaction's ChaCha stream.
#[allow(clippy::too_many_arguments)]
fn start(
    diameters: &[f64],
    h0: f64,
    grain: Option<&Grain>,
    seed: u64,
    settings: &CompactionParams,
    density_g_cm3: f64,
    lock: bool,
    mu_compression: f64,
    shapes: Option<&[Polyhedron]>,
) -> Result<Saved<Sim, ChaCha8Rng, Vec<StepRow>>> {
    let start = crate::methods::rsa::pack_shaped(
        diameters,
        [-h0; 3],
        [h0; 3],
        grain,
        seed,
        crate::methods::rsa::DEFAULT_MAX_ATTEMPTS,
        &Progress::hidden(),
        shapes,
    )?
    .packing;
    let dt = settings.dynamics.dt.expect("compaction always has dt");
    let mut sim = Sim::with_grains(
        "compaction",
        &start.spheres,
        start.grains.as_ref(),
        &settings.dynamics,
        dt,
        lock,
    )?;
    // A compression is quasi-static: the grains' spin is capped (see `super::sim`, "Convex grains").
    sim.spin_cap = sim.shaped();
    let mut friction_now = 0.0;
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            sim.add_wall(axis, sign, sign * h0, [0.0; 3], [h0; 3], true);
        }
    }
    if !lock {
        sim.make_walls_frictionless();
    }
    if let Some(g) = grain {
        let body = sim.world.bodies.insert(RigidBodyBuilder::fixed());
        let ball = ColliderBuilder::ball(g.radius as f32)
            .friction(0.0)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .restitution(settings.dynamics.restitution as f32);
        sim.world
            .colliders
            .insert_with_parent(ball, body, &mut sim.world.bodies);
    }
    if mu_compression > 0.0 {
        sim.set_friction(mu_compression);
        friction_now = mu_compression;
    }
    sim.set_attraction(&settings.dynamics, density_g_cm3);
    // Initial velocities.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(COMPACTION_STREAM);
    let v0 = INITIAL_SPEED_PER_STEP * sim.r_min / DEFAULT_DT;
    for (i, &h) in sim.balls.iter().enumerate() {
        let dir = random_direction(&mut rng);
        let wdir = random_direction(&mut rng);
        let b = &mut sim.world.bodies[h];
        b.set_linvel(Vector::from_array(dir.map(|x| (x * v0) as f32)), true);
        if !lock {
            // For a grain, ω·R ≤ v0 (R its bounding radius), so no vertex starts faster than 2 v0.
            let w = v0 / sim.reach.get(i).copied().unwrap_or(sim.radii[i]);
            b.set_angvel(Vector::from_array(wdir.map(|x| (x * w) as f32)), true);
        }
    }
    Ok(Saved {
        sim,
        rng,
        rows: Vec::new(),
        step: 0,
        h: h0,
        f: 1.0,
        held: 0,
        hold_start: None,
        // The smallest overlap of the hold and its step: a hold that stops improving is jammed.
        best: (f64::INFINITY, 0),
        // The largest overlap (pair or wall, relative) seen during the compression.
        peak: 0.0,
        compress_time: 0.0,
        // Kinetic energy per unit mass the agitation added (µm²/s²).
        agitation_energy: 0.0,
        // A compaction to "jammed": φ when the jam stopped the walls, and the withdrawals since.
        jam: None,
        withdrawals: 0,
        // Whether the hold had to relax the compression's overlaps without friction.
        relaxed_without_friction: false,
        friction_now,
        elapsed_s: 0.0,
    })
}

fn random_direction(rng: &mut ChaCha8Rng) -> [f64; 3] {
    let z: f64 = rng.random_range(-1.0..1.0);
    let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let s = (1.0 - z * z).sqrt();
    [s * a.cos(), s * a.sin(), z]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::interface::wall_profile;
    use crate::geometry::packing::Packing;

    #[test]
    fn the_adaptive_rate_slows_to_its_floor_at_the_target() {
        assert!((adaptive_rate(0.1, 0.5) - 0.25).abs() < 1e-15);
        assert!((adaptive_rate(0.5, 0.5) - 0.04).abs() < 1e-15);
        assert!((adaptive_rate(0.425, 0.5) - 0.145).abs() < 1e-15);
    }

    /// The settings of these tests: the defaults with a weaker linear damping (0.5 instead of 2 1/s) and a
    /// tighter relaxation (relax_kinetic_energy 1e-8 instead of 1e-6), the harder case for the checks.
    fn tuned() -> CompactionParams {
        let mut p = CompactionParams::defaults();
        p.dynamics.linear_damping = 0.5;
        p.dynamics.relax_kinetic_energy = 1e-8;
        p
    }

    /// [`tuned`] changed by `f`.
    fn with(f: impl FnOnce(&mut CompactionParams)) -> CompactionParams {
        let mut p = tuned();
        f(&mut p);
        p
    }

    fn edge_for(d: &[f64], phi: f64) -> f64 {
        let v: f64 = d.iter().map(|&d| Sphere::volume_of_diameter(d)).sum();
        (v / phi).cbrt()
    }

    /// Compacts to φ and checks the export: every sphere inside the box (centre inside, wall penetration
    /// and pair overlap within tolerance), the requested φ within 0.5 %.
    fn compact_ok(d: &[f64], phi: f64, s: &CompactionParams) -> (DynamicRun, Vec<StepRow>) {
        let mut rows = Vec::new();
        let run = compact(d, Some(edge_for(d, phi)), 3, s, 3.1, &mut rows).unwrap();
        let p = &run.packing;
        assert_eq!(p.spheres.len(), d.len());
        let diag = diagnose(p, 0.0);
        assert!(diag.max_overlap_rel <= s.dynamics.max_overlap, "{diag:?}");
        assert!(
            diag.max_wall_penetration_rel <= s.dynamics.max_overlap,
            "{diag:?}"
        );
        for sp in &p.spheres {
            assert!((0..3).all(|k| sp.center[k] > p.box_min[k] && sp.center[k] < p.box_max[k]));
        }
        assert!(
            (diag.volume_fraction_corrected - phi).abs() <= 0.005 * phi,
            "{diag:?}"
        );
        assert!(!rows.is_empty());
        (run, rows)
    }

    fn pca(n: usize) -> Vec<f64> {
        crate::models::psd::Psd::RosinRammler {
            n: 1.3,
            b: 0.0175,
            d_min: 1.9,
            d_max: 50.0,
        }
        .sample(n)
    }

    /// Sizes 2–8 µm, evenly spaced: a polydisperse mix whose largest sphere is small against the box.
    fn mild(n: usize) -> Vec<f64> {
        (0..n).map(|i| 2.0 + 6.0 * i as f64 / n as f64).collect()
    }

    #[test]
    fn restitution_zero_and_one() {
        let d = mild(200);
        for e in [0.0, 1.0] {
            let s = with(|p| p.dynamics.restitution = e);
            compact_ok(&d, 0.5, &s);
        }
    }

    #[test]
    fn friction_acts_in_the_compression_and_lowers_the_jamming_density() {
        let d = vec![10.0; 500];
        let jam = |mu: f64| {
            let s = with(|p| {
                p.dynamics.friction = mu;
                p.dynamics.relax_kinetic_energy = 1e-6;
            });
            let mut rows = Vec::new();
            let run = compact(&d, None, 5, &s, 3.1, &mut rows).unwrap();
            let diag = diagnose(&run.packing, 0.0);
            assert!(diag.max_overlap_rel <= 0.01 && diag.max_wall_penetration_rel <= 0.01);
            assert_eq!(run.manifest["friction_during_compression"], mu);
            let j = jamming(&run.packing, 3.1, mu > 0.0).unwrap();
            (j.phi_j, j.backbone.coordination)
        };
        let (phi0, z0) = jam(0.0);
        let (phi1, z1) = jam(0.5);
        // Frictionless equal spheres jam near random close packing (walls lower the whole box's φ in a box
        // of 8 diameters); friction lowers φ_J and the backbone's coordination.
        assert!((0.55..0.66).contains(&phi0), "{phi0}");
        assert!(phi1 < phi0 - 0.02, "µ 0.5: {phi1}, µ 0: {phi0}");
        assert!(z0 > 5.0 && z1 < z0, "z {z0} {z1}");
    }

    #[test]
    fn compaction_friction_zero_compresses_frictionless_and_agitation_adds_energy() {
        let d = mild(200);
        let s = with(|p| {
            p.dynamics.friction = 0.5;
            p.compaction_friction = Some(0.0);
        });
        let (run, _) = compact_ok(&d, 0.5, &s);
        assert_eq!(run.manifest["friction_during_compression"], 0.0);
        let s = with(|p| p.agitation = 2.0);
        let (run, _) = compact_ok(&d, 0.5, &s);
        assert!(run.manifest["agitation_energy_um2_s2"].as_f64().unwrap() > 0.0);
    }

    #[test]
    fn friction_zero_and_two() {
        let d = mild(200);
        for mu in [0.0, 2.0] {
            let s = with(|p| p.dynamics.friction = mu);
            let (run, _) = compact_ok(&d, 0.5, &s);
            let off = run.manifest["switched_off"].to_string();
            assert_eq!(off.contains("rotations"), mu == 0.0, "{off}");
        }
    }

    #[test]
    fn one_and_two_particles() {
        compact_ok(&[10.0], 0.1, &tuned());
        compact_ok(&[10.0, 4.0], 0.1, &tuned());
        // A box smaller than the particle is refused up front.
        let e = compact(&[10.0], Some(9.0), 1, &tuned(), 3.1, &mut Vec::new()).unwrap_err();
        assert_eq!(e.exit_code(), 1);
        assert!(
            e.to_string()
                .contains("not larger than the largest particle"),
            "{e}"
        );
    }

    #[test]
    fn size_ratios_26_and_100() {
        for (big, small, n, phi) in [(26.0, 1.0, 1500, 0.3), (20.0, 0.2, 300, 0.27)] {
            let mut d = vec![big];
            d.extend(std::iter::repeat_n(small, n));
            compact_ok(&d, phi, &tuned());
        }
    }

    #[test]
    fn pca_size_law_at_wc_020() {
        // The PCA Rosin–Rammler law cut at 16 µm: 300 spheres of the full 1.9–50 µm law hold a sphere of
        // some 27 µm in a 38 µm box, which jams geometrically (the full law is the ignored test below).
        let phi = crate::scene::volume_fraction_from_wc(0.2, 3.1);
        assert!((phi - 0.617).abs() < 1e-3);
        let d = crate::models::psd::Psd::RosinRammler {
            n: 1.3,
            b: 0.0175,
            d_min: 1.9,
            d_max: 16.0,
        }
        .sample(800);
        compact_ok(&d, phi, &tuned());
    }

    /// Heavy for the debug profile (2000 spheres): `cargo test --release -- --ignored`.
    #[test]
    #[ignore]
    fn pca_at_wc_020() {
        let phi = crate::scene::volume_fraction_from_wc(0.2, 3.1);
        compact_ok(&pca(2000), phi, &tuned());
    }

    /// Peak and minimum of φ against the distance from the walls, in units of d.
    fn wall_extrema(p: &Packing, d: f64) -> (f64, f64) {
        let bin = d / 20.0;
        let prof = wall_profile(p, bin, 40);
        let at = |i: usize| (i as f64 + 0.5) * bin / d;
        let peak = (0..16)
            .max_by(|&a, &b| prof[a].total_cmp(&prof[b]))
            .unwrap();
        let valley = (peak + 1..30)
            .min_by(|&a, &b| prof[a].total_cmp(&prof[b]))
            .unwrap();
        assert!(prof[valley] < prof[peak], "{prof:?}");
        (at(peak), at(valley))
    }

    #[test]
    fn the_wall_effect_of_a_dense_mono_packing() {
        // 500 spheres fill a box of 7.4 d, where the looser wall layers hold the jamming point near φ = 0.57.
        let d = vec![2.0; 500];
        let (run, _) = compact_ok(&d, 0.55, &tuned());
        let (peak, valley) = wall_extrema(&run.packing, 2.0);
        assert!((peak - 0.5).abs() <= 0.1, "first peak at {peak} d");
        assert!((valley - 1.0).abs() <= 0.2, "minimum at {valley} d");
    }

    /// Solid fraction of the cube lying `margin` inside the box, by voxels of edge `h` (the voxel
    /// estimate converges as h → 0; d/16 gives about 0.1 %).
    fn interior_fraction(p: &Packing, margin: f64, h: f64) -> f64 {
        let lo = p.box_min[0] + margin;
        let n = ((p.box_max[0] - margin - lo) / h) as usize;
        let mut solid = vec![false; n * n * n];
        let at = |i: usize| lo + (i as f64 + 0.5) * h;
        for s in &p.spheres {
            let range = |c: f64| {
                let a = ((c - s.radius - lo) / h).floor().max(0.0) as usize;
                let b = (((c + s.radius - lo) / h).ceil().max(0.0) as usize).min(n);
                a..b
            };
            for i in range(s.center[0]) {
                for j in range(s.center[1]) {
                    for k in range(s.center[2]) {
                        let r2 = (at(i) - s.center[0]).powi(2)
                            + (at(j) - s.center[1]).powi(2)
                            + (at(k) - s.center[2]).powi(2);
                        if r2 <= s.radius * s.radius {
                            solid[(i * n + j) * n + k] = true;
                        }
                    }
                }
            }
        }
        solid.iter().filter(|&&x| x).count() as f64 / solid.len() as f64
    }

    /// Heavy (4000 spheres, minutes in the debug profile): `cargo test --release -- --ignored`. The walls
    /// lower the mean φ of a box a few tens of diameters wide (the first layers are looser, see the wall
    /// effect test), so the bulk is measured 2 d inside the walls.
    #[test]
    #[ignore]
    fn mono_frictionless_bulk_reaches_062() {
        let d = vec![2.0; 4000];
        let (run, _) = compact_ok(&d, 0.59, &tuned());
        let bulk = interior_fraction(&run.packing, 4.0, 2.0 / 16.0);
        assert!(bulk >= 0.62, "bulk φ {bulk}");
        let (peak, valley) = wall_extrema(&run.packing, 2.0);
        assert!(
            (peak - 0.5).abs() <= 0.1 && (valley - 1.0).abs() <= 0.2,
            "{peak} {valley}"
        );
    }

    #[test]
    fn mono_at_070_is_unreachable_and_fails_in_bounded_time() {
        let d = vec![2.0; 200];
        let e = compact(
            &d,
            Some(edge_for(&d, 0.70)),
            1,
            &tuned(),
            3.1,
            &mut Vec::new(),
        )
        .unwrap_err();
        let text = e.to_string();
        assert_eq!(e.exit_code(), 1);
        assert!(
            text.starts_with("compaction: step ") && text.contains("jammed"),
            "{text}"
        );
        let fixed = with(|p| p.shrink_rate = ShrinkRate::Fixed(0.05));
        let e = compact(
            &d,
            Some(edge_for(&d, 0.70)),
            1,
            &fixed,
            3.1,
            &mut Vec::new(),
        )
        .unwrap_err();
        assert!(e.to_string().contains("jammed at the target"), "{e}");
    }

    use crate::geometry::polyhedron::Polyhedron;
    use crate::methods::grains::tests::{ellipsoid, worst_overlaps};

    /// Compacts convex grains of `shapes` to φ and checks the export with parry over all pairs: no pair
    /// penetrating beyond max_overlap of the smaller equivalent radius, no vertex beyond it past a wall, the
    /// target box (hence φ) reached, finite unit poses.
    fn compact_grains_ok(
        d: &[f64],
        phi: f64,
        s: &CompactionParams,
        shapes: &[Polyhedron],
    ) -> DynamicRun {
        let mut rows = Vec::new();
        let edge = edge_for(d, phi);
        let run = compact_shaped(d, Some(edge), 3, s, 3.1, &mut rows, Some(shapes)).unwrap();
        let p = &run.packing;
        assert_eq!(p.spheres.len(), d.len());
        let (pair, wall) = worst_overlaps(p);
        // The run's own check is in the frame of one grain of each pair; this one in world coordinates.
        let tolerance = s.dynamics.max_overlap + 1e-4;
        assert!(pair <= tolerance && wall <= tolerance, "{pair} {wall}");
        assert!((0..3).all(|k| (p.box_max[k] - p.box_min[k] - edge).abs() < 1e-9 * edge));
        assert!((p.volume_fraction() - phi).abs() < 1e-9);
        assert!(
            !run.manifest["switched_off"]
                .to_string()
                .contains("rotations")
        );
        assert!(!rows.is_empty());
        run
    }

    #[test]
    fn ellipsoid_grains_compact_to_the_target_the_same_for_any_thread_count() {
        let shapes = vec![ellipsoid([1.25, 1.0, 0.8], 32)];
        let d = mild(300);
        let s = CompactionParams::defaults();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| compact_grains_ok(&d, 0.55, &s, &shapes))
        };
        let one = run(1);
        let two = run(2);
        assert_eq!(one.packing, two.packing);
        let g = one.packing.grains.as_ref().unwrap();
        assert_eq!(g.shapes, shapes);
    }

    #[test]
    fn extreme_grains_compact_stably() {
        // Needles (L/T 5), plates (W/T 5), hulls of 8 and of 128 vertices.
        let d = mild(120);
        let s = CompactionParams::defaults();
        for shape in [
            ellipsoid([5.0, 1.0, 1.0], 32),
            ellipsoid([5.0, 5.0, 1.0], 32),
            ellipsoid([1.25, 1.0, 0.8], 8),
            ellipsoid([1.25, 1.0, 0.8], 128),
        ] {
            compact_grains_ok(&d, 0.4, &s, &[shape]);
        }
    }

    #[test]
    fn grains_of_size_ratio_26_compact_stably() {
        let mut d = vec![26.0];
        d.extend(std::iter::repeat_n(1.0, 600));
        compact_grains_ok(
            &d,
            0.25,
            &CompactionParams::defaults(),
            &[ellipsoid([1.1, 1.0, 0.9], 32)],
        );
    }

    #[test]
    fn ellipsoid_grains_jam_on_demand() {
        let shapes = vec![ellipsoid([1.25, 1.0, 0.8], 32)];
        let d = vec![10.0; 150];
        let s = CompactionParams::defaults();
        let mut rows = Vec::new();
        let run = compact_shaped(&d, None, 5, &s, 3.1, &mut rows, Some(&shapes)).unwrap();
        let (pair, wall) = worst_overlaps(&run.packing);
        assert!(pair <= 0.0101 && wall <= 0.0101, "{pair} {wall}");
        let j = jamming(&run.packing, 3.1, false).unwrap();
        // Walls loosen a box of a few grains; the bulk of such ellipsoids jams near 0.7 (Donev et al. 2004).
        assert!((0.55..0.78).contains(&j.phi_j), "{j:?}");
        assert!(j.coordination > 4.0, "{j:?}");
    }

    #[test]
    fn a_hold_from_rest_is_a_tenth_as_long_after_the_same_compression() {
        let d = mild(200);
        let (damped, _) = compact_ok(&d, 0.5, &tuned());
        let s = with(|p| p.hold_from_rest = true);
        let (rest, _) = compact_ok(&d, 0.5, &s);
        let m = |r: &DynamicRun, k: &str| r.manifest[k].as_u64().unwrap();
        assert_eq!(
            m(&rest, "steps_compression"),
            m(&damped, "steps_compression")
        );
        assert!(
            10 * m(&rest, "steps_hold") < m(&damped, "steps_hold"),
            "{} {}",
            rest.manifest,
            damped.manifest
        );
        assert_eq!(rest.manifest["settings"]["hold_from_rest"], true);
    }

    #[test]
    fn ten_times_the_default_dt_still_gives_a_valid_packing() {
        let s = with(|p| p.dynamics.dt = Some(10.0 * DEFAULT_DT));
        let (run, _) = compact_ok(&mild(200), 0.5, &s);
        assert_eq!(run.manifest["settings"]["dt"], 10.0 * DEFAULT_DT);
        // A thousand times the default: the speed rule halves dt until steps are short enough.
        let s = with(|p| p.dynamics.dt = Some(1e3 * DEFAULT_DT));
        let (run, _) = compact_ok(&mild(100), 0.4, &s);
        assert!(
            run.manifest["dt_halvings"].as_u64().unwrap() > 0,
            "{}",
            run.manifest
        );
    }
}
