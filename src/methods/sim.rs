//! The rapier3d simulation shared by the dynamic packing methods ([`super::compaction`] and
//! [`super::settle`]): spheres as rigid balls, cuboid walls, the time-step rule, the checks after each
//! step, and the keys both methods read ([`Dynamics`]).
//!
//! **Units.** Lengths in µm, rapier's `length_unit` = r_min, so its tolerances (allowed error, prediction
//! and recycling distances, velocity caps) are fractions of the smallest sphere for any size range (1.9–50
//! µm cement, mm aggregate). Rapier is single precision. Time is in seconds (fictitious for compaction);
//! rapier's contact springs (30 Hz, 60 Hz against fixed bodies), its corrective-velocity cap and its
//! per-substep speed cap are scaled by (1/60)/dt so that each step has the contact response of rapier's
//! default 60 Hz step whatever `dt` is. Contacts are predicted [`PREDICTION_DISTANCE`]·r_min ahead (rapier:
//! 0.02), more than a wall's travel per step, so a moving wall meets a sphere before entering it. Masses:
//! "uniform" gives each sphere mass 1, "physical" density 1 (mass = volume in µm³). Forces and energies
//! are in those mass units.
//!
//! **Kinetic criterion.** K = ½ Σ m v² / Σ m (µm²/s², translational, per unit mass); the relaxation is
//! done when K·dt²/r_min² ≤ `relax_kinetic_energy`, i.e. the rms displacement per step is below
//! √(2·tolerance) r_min (1.4e-3 r_min for the default 1e-6).
//!
//! **Time step.** Before each step the largest displacement max|v|·dt, of the spheres and of the moving
//! walls, is compared with r_min/2: dt is halved while it is larger and doubled back towards the scene's dt
//! while it is below r_min/5 (the halvings and the shortest dt go to the manifest), so no sphere can pass
//! through another and CCD stays off. The wall travel per step scales with dt, so the wall speed is kept.
//!
//! **Order and checks.** The bodies are inserted in Z-order of their centres ([`z_order`]), so that
//! neighbours lie near each other in rapier's storage; packings come back in the order given. The overlap
//! checks during a run take their candidate pairs from rapier's narrow phase ([`Sim::diagnose`]); an
//! export is checked over all pairs ([`crate::geometry::contacts::diagnose`]). [`StepProfile`] times the
//! parts of a step (`results.pack.dynamics.step_profile` in the manifest).
//!
//! **Attraction** (`[pack.attraction]`, [`super::attraction`]): when on, the pair forces of the spheres within
//! the cut-off are set on the bodies before each step (f64 sums in a fixed order, then rapier integrates them in
//! its substeps); off, no body is touched, so a scene without the table steps exactly as before. An overlap
//! beyond [`ATTRACTION_OVERLAP_LIMIT`] with the walls held is an error: it names the attraction's keys when
//! the attraction pulls the worst contact at least as hard as the weight above it loads it, and gravity's and
//! the solver's keys otherwise ([`Sim::overlap_forces`]); any other failure while it is on says it was on.
//!
//! **Failures** (exit code 1, `Error::Run` tagged with the method, with the step): a sphere centre outside
//! the walls, a non-finite position or velocity, a time step [`MAX_DT_HALVINGS`] halvings below the scene's dt
//! that is still too long (the halvings since the last return to the scene's dt count, not those of the whole
//! run, which go to the manifest as `dt_halvings`: a long run with many brief speed-ups is not unstable). Rapier runs
//! serially, so the result is the same for any `--threads`; a build with the `parallel` feature runs its
//! pipeline on the `--threads` pool and ends with the same bytes (the manifest's `switched_off` then leaves
//! the parallel solver out).
//!
//! **Convex grains** ([`Sim::with_grains`], a packing whose [`Packing::grains`] is set): each particle is a
//! rapier convex-hull collider of its body-frame vertices scaled by 2r (single precision), on a body placed
//! at its centroid with its pose's rotation; rotations are always integrated (a frictionless grain turns
//! under normal forces that miss its centroid). Its mass properties are set explicitly from the exact
//! polyhedron ([`crate::geometry::polyhedron::Polyhedron::mass_properties`]): the centre of mass at the body
//! origin (the centroid), mass 1 ("uniform") or its volume (π/6)(2r)³ ("physical", density 1), and the
//! principal inertia of the body frame (which is principal by construction), I = I₁·(2r)⁵·ρ with I₁ the
//! inertia of the unit shape at density 1 and ρ = 1/V for uniform masses. The hulls are sharp, not rounded
//! (rapier's round shapes leave the border out of their mass properties; none was needed here). The time-step
//! rule bounds the fastest vertex, |v| + |ω|·R with R = 2r·max|v| the bounding radius. In a compaction
//! ([`Sim::spin_cap`], the fictitious dynamics of a quasi-static compression) each grain's spin is capped
//! before the rule at |ω| ≤ [`SPIN_CAP_PER_STEP`]·r_min/(R·dt), dt the scene's: a vertex turns at most 0.2
//! r_min per step, so the rotation alone never halves dt. Without the cap a few grains of R ≈ 10–20 r_min
//! spun at 0.4–0.7 r_min per step under the compression's contacts and held dt at half the scene's for 40 %
//! of the steps (10,000 PCA grains to w/c 0.4: 313 + 87 steps, 231 + 89 with the cap, as spheres take;
//! the largest transient overlap 0.040 and 0.056 of the smaller equivalent radius, against the schedule's
//! limit of 0.1). Only a grain that spins faster loses the excess, as rapier's own velocity caps act; the
//! count of capped grain-steps goes to the manifest (`spin_capped`). The overlap checks
//! during a run take rapier's tracked pairs and the contact depths its narrow phase computed for the step
//! (the deepest point `dist` of each pair's contact manifolds); a pair whose manifold comes within the
//! contact tolerance is measured exactly with parry's contact query at the positions of now (a manifold
//! point of two polyhedra lies along the manifold's normal between clipped features and can lie far deeper
//! than the penetration: 0.016 r against 0.0003 r in a settled bed of ellipsoids). The overlap is relative
//! to the smaller equivalent radius; the walls' is the vertices' reach past them
//! ([`super::grains::diagnose_pairs`]). An export is checked exactly over all pairs
//! ([`crate::geometry::contacts::diagnose`]). The packing comes back with each particle's pose: rapier's final rotation,
//! renormalised, as [w, x, y, z] with w ≥ 0.

use std::io::Write;
use std::path::Path;

use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::attraction::{Attraction, Law};
use crate::base::error::{Error, Result};
use crate::base::io::write_atomic;
use crate::geometry::contacts::{Diagnostics, diagnose_pairs};
use crate::geometry::packing::{Grains, Packing, Sphere};
use crate::geometry::polyhedron::Polyhedron;
use crate::scene::LoadedScene;
use crate::scene::quality::{Knob, V, knob};

/// rapier's default step, s; `dt` default for compaction.
pub const DEFAULT_DT: f64 = 1.0 / 60.0;
/// Contact prediction distance in units of r_min (rapier's `normalized_prediction_distance`).
pub const PREDICTION_DISTANCE: f64 = 0.3;
/// Steps between two overlap checks (and rows of compaction.csv).
pub const CHECK_EVERY: u64 = 10;
/// Longest final relaxation, steps.
pub const MAX_HOLD_STEPS: u64 = 5000;
/// The spin cap of a compacted grain: its vertices turn at most this many r_min per step of the scene's dt
/// (see the module doc, "Convex grains").
pub const SPIN_CAP_PER_STEP: f64 = 0.2;
/// Largest number of time-step halvings below the scene's dt (dt ≥ dt_max / 2⁴⁰).
pub const MAX_DT_HALVINGS: u32 = 40;

/// The quality knobs both dynamic methods read (see [`crate::scene::quality`]).
pub const DYNAMIC_KNOBS: [Knob; 3] = [
    knob("solver_iterations", [V::I(2), V::I(8), V::I(16)]),
    knob("max_overlap", [V::F(0.02), V::F(0.005), V::F(0.002)]),
    knob("relax_kinetic_energy", [V::F(1e-5), V::F(1e-7), V::F(1e-8)]),
];

/// `pack.mass_model`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum MassModel {
    /// Every sphere has mass 1.
    Uniform,
    /// Density 1: mass ∝ r³.
    Physical,
}

/// The `[pack]` keys of both dynamic methods. The three whose defaults differ between them (gravity, dt,
/// masses) are filled in by the method ([`Dynamics::resolve`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
pub struct Dynamics {
    /// Coefficient of restitution of every contact (default 0).
    #[serde(default)]
    pub restitution: f64,
    /// Coulomb friction coefficient (default 0).
    #[serde(default)]
    pub friction: f64,
    /// Linear velocity damping, 1/s (default 2).
    #[serde(default = "default_linear_damping")]
    pub linear_damping: f64,
    /// Angular velocity damping, 1/s (default 0.5).
    #[serde(default = "default_angular_damping")]
    pub angular_damping: f64,
    /// Gravity, µm/s² (default [0, 0, 0] for compaction, [0, 0, -9.81e6] for settle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity_um_s2: Option<[f64; 3]>,
    /// Time step, s, in [1e-5, 1] (default 1/60 for compaction; 0.05·√(r_min/|g|) for settle, which needs
    /// the radii).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// rapier solver iterations per step (default 4).
    #[serde(default = "default_solver_iterations")]
    pub solver_iterations: usize,
    /// Allowed overlap relative to the smaller radius at export (default 0.01).
    #[serde(default = "default_max_overlap")]
    pub max_overlap: f64,
    /// Kinetic-energy tolerance of the final relaxation (default 1e-6; see the module documentation).
    #[serde(default = "default_relax")]
    pub relax_kinetic_energy: f64,
    /// "uniform" (equal masses, default for compaction) or "physical" (∝ r³, default for settle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_model: Option<MassModel>,
    /// `[pack.attraction]`: attraction between the spheres (default: none; see [`super::attraction`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attraction: Option<Attraction>,
}

fn default_linear_damping() -> f64 {
    2.0
}
fn default_angular_damping() -> f64 {
    0.5
}
fn default_solver_iterations() -> usize {
    4
}
fn default_max_overlap() -> f64 {
    0.01
}
fn default_relax() -> f64 {
    1e-6
}

/// The keys of [`Dynamics`], for the list of allowed keys in errors.
pub const DYNAMIC_KEYS: [&str; 11] = [
    "restitution",
    "friction",
    "linear_damping",
    "angular_damping",
    "gravity_um_s2",
    "dt",
    "solver_iterations",
    "max_overlap",
    "relax_kinetic_energy",
    "mass_model",
    "attraction",
];

impl Dynamics {
    /// Fills in the method's defaults of gravity, dt and the mass model (dt may stay open: settle
    /// derives it from the radii).
    pub fn resolve(&mut self, gravity: [f64; 3], dt: Option<f64>, mass: MassModel) {
        self.gravity_um_s2.get_or_insert(gravity);
        if self.dt.is_none() {
            self.dt = dt;
        }
        self.mass_model.get_or_insert(mass);
        if let Some(a) = &mut self.attraction {
            a.resolve();
        }
    }

    /// Gravity, µm/s² (resolved).
    pub fn gravity(&self) -> [f64; 3] {
        self.gravity_um_s2.expect("resolved by the method")
    }

    /// Checks the values; errors name `pack.<key>`.
    pub fn check(&self, l: &LoadedScene) -> Result<()> {
        let key = |k: &str| format!("pack.{k}");
        let range = |k: &str, v: Option<f64>, lo: f64, hi: f64, what: &str| -> Result<()> {
            match v {
                Some(x) if !(x.is_finite() && x >= lo && x <= hi) => {
                    Err(l.value_error(&key(k), format!("must be {what}, got {x}")))
                }
                _ => Ok(()),
            }
        };
        range("restitution", Some(self.restitution), 0.0, 1.0, "in [0, 1]")?;
        range("friction", Some(self.friction), 0.0, 10.0, "in [0, 10]")?;
        range("linear_damping", Some(self.linear_damping), 0.0, 1e6, "≥ 0")?;
        range(
            "angular_damping",
            Some(self.angular_damping),
            0.0,
            1e6,
            "≥ 0",
        )?;
        range(
            "max_overlap",
            Some(self.max_overlap),
            1e-6,
            0.5,
            "in [1e-6, 0.5] (relative to the smaller radius)",
        )?;
        range(
            "relax_kinetic_energy",
            Some(self.relax_kinetic_energy),
            1e-16,
            1.0,
            "in [1e-16, 1]",
        )?;
        range("dt", self.dt, 1e-5, 1.0, "in [1e-5, 1] s")?;
        if !(1..=64).contains(&self.solver_iterations) {
            return Err(l.value_error(
                "pack.solver_iterations",
                format!("must be in 1..=64, got {}", self.solver_iterations),
            ));
        }
        if let Some(g) = self.gravity_um_s2
            && g.iter().any(|x| !x.is_finite())
        {
            return Err(l.value_error("pack.gravity_um_s2", "must be three finite numbers"));
        }
        if let Some(a) = &self.attraction {
            a.check(l)?;
        }
        Ok(())
    }
}

/// The outcome of a dynamic run.
#[derive(Debug)]
pub struct DynamicRun {
    pub packing: Packing,
    /// What went into the manifest under `pack.dynamics`.
    pub manifest: Value,
}

/// One row of `compaction.csv`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct StepRow {
    pub step: u64,
    pub box_edge_um: f64,
    pub diagnostics: Diagnostics,
    pub kinetic_energy: f64,
    pub wall_force: f64,
}

/// Writes `compaction.csv`.
pub fn write_rows(path: &Path, rows: &[StepRow]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "step,box_edge_um,phi,phi_corrected,mean_overlap,max_overlap,kinetic_energy,contacts,coordination,wall_force"
        )?;
        for r in rows {
            let d = &r.diagnostics;
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{}",
                r.step,
                r.box_edge_um,
                d.volume_fraction,
                d.volume_fraction_corrected,
                d.mean_overlap_rel,
                d.max_overlap_rel,
                r.kinetic_energy,
                d.contacts,
                d.coordination,
                r.wall_force
            )?;
        }
        Ok(())
    })
}

pub(super) fn fail(stage: &'static str, step: u64, message: impl std::fmt::Display) -> Error {
    Error::Run {
        stage,
        message: format!("step {step}: {message}"),
    }
}

#[derive(Serialize, Deserialize)]
pub(super) struct Wall {
    pub(super) body: RigidBodyHandle,
    pub(super) collider: ColliderHandle,
    pub(super) axis: usize,
    /// -1 for the low face, +1 for the high face.
    pub(super) sign: f64,
}

/// The forces on the worst overlap of a packing ([`Sim::overlap_forces`]), mass units · µm/s².
#[derive(Debug, Clone, PartialEq)]
pub(super) struct OverlapForces {
    /// Which contact it is, for the error.
    pub(super) contact: String,
    /// The attraction's pull on it.
    pub(super) attraction: f64,
    /// The weight gravity puts on it.
    pub(super) load: f64,
}

/// A rapier world of spheres and walls. It serialises whole, rapier's world included, for the checkpoints
/// ([`super::checkpoint`]); the method and a scratch buffer are set again after a restore.
#[derive(Serialize, Deserialize)]
pub(super) struct Sim {
    /// The method, for the errors.
    #[serde(skip)]
    pub(super) method: &'static str,
    pub(super) world: PhysicsWorld,
    pub(super) balls: Vec<RigidBodyHandle>,
    pub(super) colliders: Vec<ColliderHandle>,
    pub(super) radii: Vec<f64>,
    pub(super) ids: Vec<u64>,
    pub(super) walls: Vec<Wall>,
    pub(super) r_min: f64,
    pub(super) wall_thickness: f64,
    pub(super) dt: f64,
    pub(super) dt_halvings: u32,
    /// How many halvings dt is below the scene's dt now (halvings less doublings; 0 at the scene's dt).
    pub(super) dt_depth: u32,
    /// The shortest dt used, s.
    pub(super) dt_min: f64,
    pub(super) masses: Vec<f64>,
    /// Restitution of the walls (the spheres carry their own).
    pub(super) restitution: f64,
    /// Whether the walls stay frictionless whatever the spheres' friction.
    pub(super) frictionless_walls: bool,
    /// The attraction between the spheres, its settings and the real mass of a mass unit (kg), when on
    /// ([`Sim::set_attraction`]).
    pub(super) attraction: Option<(Law, Attraction, f64)>,
    /// Pairs within the attraction's cut-off at the last step.
    pub(super) attracting_pairs: usize,
    /// Where the steps' wall time went.
    pub(super) profile: StepProfile,
    /// The speed of the fastest moving wall, µm/s, which the time-step rule treats like a sphere's.
    pub(super) wall_speed: f64,
    /// The contact springs' natural frequency over rapier's default (1; [`Sim::stiffen_contacts`]).
    pub(super) contact_stiffening: f64,
    /// The spheres' order in the world: body i is sphere `order[i]` of the input (Z-order, [`z_order`]).
    pub(super) order: Vec<usize>,
    /// The affine velocity field of the current step, one entry per sphere (empty without a strain).
    #[serde(skip)]
    affine_field: Vec<Vector>,
    /// The shape library of a packing of convex grains (empty: spheres).
    pub(super) shapes: Vec<Polyhedron>,
    /// Body i's shape, an index into `shapes` (empty: spheres).
    pub(super) shape_of: Vec<u32>,
    /// Body i's bounding radius 2r·max|v|, µm (empty: spheres).
    pub(super) reach: Vec<f64>,
    /// Whether grains' spins are capped at [`SPIN_CAP_PER_STEP`] (a compaction of grains).
    #[serde(default)]
    pub(super) spin_cap: bool,
    /// How many times a grain's spin was capped (grain-steps).
    #[serde(default)]
    pub(super) spin_capped: u64,
}

/// The indices of `spheres` in Z-order (Morton order) of their centres, 21 bits per axis over the centres'
/// bounding box, ties by index. Bodies inserted in this order lie near their neighbours in rapier's
/// storage: measured on the packer (10,000 PCA spheres to w/c 0.3, two runs each), rapier's step took
/// 17.0–18.2 ms against 18.5–21.2 ms with the bodies inserted by size (docs/src/rapier-notes.md, "Where the
/// time goes", has a probe with the same trend).
pub(super) fn z_order(spheres: &[Sphere]) -> Vec<usize> {
    let lo: [f64; 3] = std::array::from_fn(|k| {
        spheres
            .iter()
            .map(|s| s.center[k])
            .fold(f64::INFINITY, f64::min)
    });
    let hi: [f64; 3] = std::array::from_fn(|k| {
        spheres
            .iter()
            .map(|s| s.center[k])
            .fold(f64::NEG_INFINITY, f64::max)
    });
    let spread = |x: u64| {
        // The 21 low bits of x, two zero bits between each.
        let mut x = x & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    let code = |s: &Sphere| {
        (0..3).fold(0u64, |c, k| {
            let span = (hi[k] - lo[k]).max(f64::MIN_POSITIVE);
            let q = ((s.center[k] - lo[k]) / span * 2_097_151.0).clamp(0.0, 2_097_151.0) as u64;
            c | spread(q) << k
        })
    };
    let mut order: Vec<usize> = (0..spheres.len()).collect();
    order.sort_by_key(|&i| (code(&spheres[i]), i));
    order
}

/// Where the wall time of a dynamic run's steps went, s summed over the steps. The method adds its own
/// parts (`schedule`, `checks`); [`Sim::step`] the rest. rapier's own stages are timed only in a build
/// with the `profile` feature (`cargo build --release --features profile`, which switches on rapier's
/// `profiler`); otherwise they read 0 and [`StepProfile::to_json`] leaves them out.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub(super) struct StepProfile {
    /// Steps timed.
    pub(super) steps: u64,
    /// The method's work before a step: the wall schedule, a position remap, agitation.
    pub(super) schedule: f64,
    /// The step's bookkeeping around rapier: the time-step rule, the affine velocity field, the attraction
    /// forces, then the finiteness and inside-the-box checks.
    pub(super) around_rapier: f64,
    /// rapier's `PhysicsWorld::step`.
    pub(super) rapier: f64,
    /// rapier's stages (with the `profile` feature): broad phase, narrow phase, islands (construction and
    /// constraint collection), solver, body updates, user changes.
    pub(super) broad_phase: f64,
    pub(super) narrow_phase: f64,
    pub(super) islands: f64,
    pub(super) solver: f64,
    pub(super) update: f64,
    pub(super) user_changes: f64,
    /// The method's overlap check every [`CHECK_EVERY`] steps (copy of the state, contact diagnosis, the
    /// row of the step table).
    pub(super) checks: f64,
}

impl StepProfile {
    /// Milliseconds per step of each part (and `steps`); rapier's stages only when they were timed.
    pub(super) fn to_json(&self) -> Value {
        let per = |t: f64| 1e3 * t / self.steps.max(1) as f64;
        let mut m = serde_json::json!({
            "steps": self.steps,
            "schedule_ms": per(self.schedule),
            "around_rapier_ms": per(self.around_rapier),
            "rapier_ms": per(self.rapier),
            "checks_ms": per(self.checks),
            "total_ms": per(self.schedule + self.around_rapier + self.rapier + self.checks),
        });
        if cfg!(feature = "profile") {
            m["rapier_stages_ms"] = serde_json::json!({
                "broad_phase": per(self.broad_phase),
                "narrow_phase": per(self.narrow_phase),
                "islands": per(self.islands),
                "solver": per(self.solver),
                "update": per(self.update),
                "user_changes": per(self.user_changes),
            });
        }
        m
    }
}

/// Runs `f`, adding its wall time (s) to `acc`.
pub(super) fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = std::time::Instant::now();
    let r = f();
    *acc += t.elapsed().as_secs_f64();
    r
}

/// What one step left behind.
pub(super) struct StepState {
    /// K = ½ Σ m v² / Σ m, µm²/s².
    pub(super) kinetic_energy: f64,
}

impl Sim {
    /// A world of spheres (the tests' shorthand for [`Sim::with_grains`] without grains).
    #[cfg(test)]
    pub(super) fn new(
        method: &'static str,
        spheres: &[Sphere],
        settings: &Dynamics,
        dt: f64,
        lock_rotations: bool,
    ) -> Sim {
        Sim::with_grains(method, spheres, None, settings, dt, lock_rotations)
            .expect("a world of spheres always builds")
    }

    /// A world of the particles `spheres`, convex grains when `grains` gives their shapes and poses (in the
    /// order of `spheres`; see the module doc), rotations locked only for spheres with `lock_rotations`.
    /// An error when a grain's hull degenerates in single precision.
    pub(super) fn with_grains(
        method: &'static str,
        spheres: &[Sphere],
        grains: Option<&Grains>,
        settings: &Dynamics,
        dt: f64,
        lock_rotations: bool,
    ) -> Result<Sim> {
        let r_min = spheres
            .iter()
            .map(|s| s.radius)
            .fold(f64::INFINITY, f64::min);
        let r_max = spheres.iter().map(|s| s.radius).fold(0.0, f64::max);
        let mut world = PhysicsWorld::new();
        let g = settings.gravity();
        world.gravity = Vector::new(g[0] as f32, g[1] as f32, g[2] as f32);
        let p = &mut world.integration_parameters;
        p.length_unit = r_min as f32;
        p.num_solver_iterations = settings.solver_iterations;
        p.num_internal_pgs_iterations = 1;
        // Contacts are predicted 0.3 r_min ahead (rapier: 0.02), more than a wall's travel per step, so a
        // moving wall meets a sphere before it penetrates it.
        p.normalized_prediction_distance = PREDICTION_DISTANCE as f32;
        let mut sim = Sim {
            method,
            world,
            balls: Vec::with_capacity(spheres.len()),
            colliders: Vec::with_capacity(spheres.len()),
            radii: Vec::with_capacity(spheres.len()),
            ids: Vec::with_capacity(spheres.len()),
            walls: Vec::new(),
            r_min,
            wall_thickness: 2.0 * r_max,
            dt,
            dt_halvings: 0,
            dt_depth: 0,
            dt_min: dt,
            masses: Vec::with_capacity(spheres.len()),
            restitution: settings.restitution,
            frictionless_walls: false,
            attraction: None,
            attracting_pairs: 0,
            profile: StepProfile::default(),
            wall_speed: 0.0,
            contact_stiffening: 1.0,
            order: Vec::new(),
            affine_field: Vec::new(),
            shapes: grains.map_or(Vec::new(), |g| g.shapes.clone()),
            shape_of: Vec::new(),
            reach: Vec::new(),
            spin_cap: false,
            spin_capped: 0,
        };
        if cfg!(feature = "profile") {
            sim.world.physics_pipeline.counters.enable();
        }
        sim.set_dt(dt);
        sim.order = z_order(spheres);
        for &index in &sim.order {
            let s = &spheres[index];
            let c = s.center;
            let translation = Vector::new(c[0] as f32, c[1] as f32, c[2] as f32);
            let mut b = RigidBodyBuilder::dynamic()
                .translation(translation)
                .linear_damping(settings.linear_damping as f32)
                .angular_damping(settings.angular_damping as f32)
                .can_sleep(false)
                .ccd_enabled(false);
            let model = settings.mass_model.expect("resolved by the method");
            let collider = match grains {
                None => {
                    if lock_rotations {
                        b = b.lock_rotations();
                    }
                    let collider = ColliderBuilder::ball(s.radius as f32);
                    match model {
                        MassModel::Uniform => collider.mass(1.0),
                        MassModel::Physical => collider.density(1.0),
                    }
                }
                Some(g) => {
                    let pose = g.poses[index];
                    let shape = &g.shapes[pose.shape as usize];
                    b = b.pose(rapier3d::math::Pose::from_parts(
                        translation,
                        super::grains::rotation(pose.q),
                    ));
                    sim.shape_of.push(pose.shape);
                    sim.reach
                        .push(2.0 * s.radius * super::grains::bounding_radius(shape));
                    ColliderBuilder::convex_hull(&super::grains::scaled_points(shape, s.radius))
                        .ok_or_else(|| {
                            fail(
                                method,
                                0,
                                format!(
                                    "grain {} (d = {:.4} µm) has a degenerate hull in single precision",
                                    s.id,
                                    2.0 * s.radius
                                ),
                            )
                        })?
                        .mass_properties(grain_mass(shape, s.radius, model))
                }
            };
            let h = sim.world.bodies.insert(b);
            // user_data: the sphere's input index + 1 (walls and a grain keep 0), for [`Sim::diagnose`].
            let collider = collider
                .user_data(index as u128 + 1)
                .friction(0.0)
                .restitution(settings.restitution as f32);
            let ch = sim
                .world
                .colliders
                .insert_with_parent(collider, h, &mut sim.world.bodies);
            sim.masses.push(sim.world.bodies[h].mass() as f64);
            sim.balls.push(h);
            sim.colliders.push(ch);
            sim.radii.push(s.radius);
            sim.ids.push(s.id);
        }
        Ok(sim)
    }

    /// Whether the particles are convex grains.
    pub(super) fn shaped(&self) -> bool {
        !self.shape_of.is_empty()
    }

    /// Makes a simulation read back from a checkpoint ([`super::checkpoint`]) ready to step, for `method`.
    pub(super) fn restored(&mut self, method: &'static str) {
        self.method = method;
        if cfg!(feature = "profile") {
            self.world.physics_pipeline.counters.enable();
        }
    }

    /// Switches on the attraction of `settings` (nothing when it has none or its force is zero) for cement
    /// of density `density_g_cm3`; returns its law. The mass unit is the real mass of 1 µm³ of cement with
    /// physical masses (density 1), of the smallest sphere with uniform ones (see [`super::attraction`]).
    pub(super) fn set_attraction(
        &mut self,
        settings: &Dynamics,
        density_g_cm3: f64,
    ) -> Option<Law> {
        let a = settings.attraction.as_ref()?;
        // g/cm³ → kg/m³ (×10³), µm³ → m³ (×10⁻¹⁸).
        let per_um3 = density_g_cm3 * 1e-15;
        let unit = match settings.mass_model.expect("resolved by the method") {
            MassModel::Physical => per_um3,
            MassModel::Uniform => per_um3 * 4.0 / 3.0 * std::f64::consts::PI * self.r_min.powi(3),
        };
        let law = Law::new(a, unit)?;
        self.attraction = Some((law, a.clone(), unit));
        Some(law)
    }

    /// Sets on every sphere the attraction of its neighbours within the cut-off (positions of now, box
    /// [lo, hi] for the grid).
    fn apply_attraction(&mut self, lo: [f64; 3], hi: [f64; 3]) {
        let Some((law, _, _)) = &self.attraction else {
            return;
        };
        let spheres: Vec<Sphere> = self
            .balls
            .iter()
            .enumerate()
            .map(|(i, &h)| {
                let x = self.world.bodies[h].translation();
                Sphere {
                    id: self.ids[i],
                    center: [0, 1, 2].map(|k| x[k] as f64),
                    radius: self.radii[i],
                }
            })
            .collect();
        let (f, pairs) = super::attraction::forces(law, &spheres, lo, hi);
        self.attracting_pairs = pairs;
        for (&h, f) in self.balls.iter().zip(&f) {
            let b = &mut self.world.bodies[h];
            b.reset_forces(false);
            b.add_force(Vector::from_array(f.map(|x| x as f32)), false);
        }
    }

    /// With the attraction on, an overlap beyond [`ATTRACTION_OVERLAP_LIMIT`] of the smaller radius (pair or
    /// wall, `worst`) is an error: the contact solver has given way. It blames the attraction, naming its
    /// keys, only when the attraction pulls the worst contact of `packing` (the spheres in input order) at
    /// least as hard as gravity loads it ([`Sim::overlap_forces`]); otherwise the bed's weight (or its fall)
    /// is what pressed the spheres together, and the error names gravity's and the solver's keys.
    pub(super) fn check_attraction(&self, step: u64, worst: f64, packing: &Packing) -> Result<()> {
        let Some((_, a, _)) = &self.attraction else {
            return Ok(());
        };
        if worst <= ATTRACTION_OVERLAP_LIMIT {
            return Ok(());
        }
        let forces = self.overlap_forces(packing);
        let message = match forces {
            Some(f) if f.attraction < f.load => format!(
                "spheres overlap by {worst:.3} of the smaller radius ({}): gravity loads that contact with {:.3e} (the weight above it), {:.3e} × the pull of pack.attraction there ({:.3e}; {}), so the bed's weight or its fall pressed them together, not the attraction: lower pack.gravity_um_s2, pack.restitution or pack.dt, or raise pack.solver_iterations",
                f.contact,
                f.load,
                f.load / f.attraction.max(f64::MIN_POSITIVE),
                f.attraction,
                describe(a)
            ),
            _ => format!(
                "the attraction pressed spheres {worst:.3} of the smaller radius into each other{}: the contact solver cannot hold pack.attraction ({}): lower pack.attraction.{} or raise pack.attraction.time_scale",
                forces.map_or(String::new(), |f| format!(
                    " ({}: its pull there, {:.3e}, is at least the load of gravity, {:.3e})",
                    f.contact, f.attraction, f.load
                )),
                describe(a),
                strength_key(a)
            ),
        };
        Err(fail(self.method, step, message))
    }

    /// The forces on the worst overlap of `packing` (the spheres in input order, this simulation's): the
    /// pair of largest δ/min(r_i, r_j), or the sphere reaching deepest past a wall (relative to its radius)
    /// if that is worse. `attraction` is the attraction's pull on the pair (its law at the pair's gap), or
    /// the magnitude of the summed attraction on the sphere at the wall; `load` the weight gravity puts on
    /// the contact, |g| M_above π r² / A: the mass of the spheres whose centres lie above the contact
    /// (against gravity) spread over the box's cross-section A normal to gravity's main axis, carried over
    /// the contact's cross-section π r², r the smaller radius (hydrostatic, no Janssen screening by the
    /// walls, so an upper estimate), and at least the weight m g of the lighter sphere. None without the
    /// attraction or without an overlap.
    pub(super) fn overlap_forces(&self, packing: &Packing) -> Option<OverlapForces> {
        let (law, _, _) = self.attraction.as_ref()?;
        let spheres = &packing.spheres;
        let mut mass = vec![0.0; spheres.len()];
        for (body, &input) in self.order.iter().enumerate() {
            mass[input] = self.masses[body];
        }
        // The worst pair, then the worst wall.
        let r_min = self.r_min;
        let mut pair: Option<(f64, usize, usize, f64)> = None;
        crate::geometry::contacts::pairs_within_gap(
            spheres,
            packing.box_min,
            packing.box_max,
            0.0,
            2.0 * r_min,
            |i, j, d| {
                let (a, b) = (&spheres[i], &spheres[j]);
                let rel = (a.radius + b.radius - d) / a.radius.min(b.radius);
                if rel > 0.0 && pair.is_none_or(|p| rel > p.0) {
                    pair = Some((rel, i, j, d));
                }
            },
        );
        let mut wall: Option<(f64, usize, usize, f64)> = None;
        for (i, s) in spheres.iter().enumerate() {
            for k in 0..3 {
                for (sign, depth) in [
                    (-1.0, packing.box_min[k] - (s.center[k] - s.radius)),
                    (1.0, (s.center[k] + s.radius) - packing.box_max[k]),
                ] {
                    let rel = depth / s.radius;
                    if rel > 0.0 && wall.is_none_or(|w| rel > w.0) {
                        wall = Some((rel, i, k, sign));
                    }
                }
            }
        }
        let g = self.world.gravity;
        let g = [g.x as f64, g.y as f64, g.z as f64];
        let g_abs = g.iter().map(|x| x * x).sum::<f64>().sqrt();
        // Height against gravity; the cross-section normal to its main axis.
        let up =
            |x: [f64; 3]| -(0..3).map(|k| x[k] * g[k]).sum::<f64>() / g_abs.max(f64::MIN_POSITIVE);
        let main = (0..3)
            .max_by(|&a, &b| g[a].abs().total_cmp(&g[b].abs()))
            .expect("three axes");
        let area: f64 = (0..3)
            .filter(|&k| k != main)
            .map(|k| packing.box_max[k] - packing.box_min[k])
            .product();
        let load = |at: [f64; 3], r: f64, m: f64| {
            if g_abs == 0.0 {
                return 0.0;
            }
            let h = up(at);
            let above: f64 = spheres
                .iter()
                .zip(&mass)
                .filter(|(s, _)| up(s.center) > h)
                .map(|(_, m)| m)
                .sum();
            g_abs * (above * std::f64::consts::PI * r * r / area).max(m)
        };
        let wall_worse = match (pair, wall) {
            (Some(p), Some(w)) => w.0 > p.0,
            (None, Some(_)) => true,
            _ => false,
        };
        if wall_worse {
            let (rel, i, k, sign) = wall?;
            let s = &spheres[i];
            let mut at = s.center;
            at[k] += sign * s.radius;
            let (f, _) = super::attraction::forces(law, spheres, packing.box_min, packing.box_max);
            Some(OverlapForces {
                contact: format!(
                    "sphere {} {rel:.3} of its radius past the {} {} wall",
                    s.id,
                    if sign < 0.0 { "low" } else { "high" },
                    ["x", "y", "z"][k]
                ),
                attraction: f[i].iter().map(|x| x * x).sum::<f64>().sqrt(),
                load: load(at, s.radius, mass[i]),
            })
        } else {
            let (rel, i, j, d) = pair?;
            let (a, b) = (&spheres[i], &spheres[j]);
            // The contact point: on the line of centres, in the middle of the lens.
            let t = (a.radius + 0.5 * (d - a.radius - b.radius)) / d;
            let at = [0, 1, 2].map(|k| a.center[k] + t * (b.center[k] - a.center[k]));
            Some(OverlapForces {
                contact: format!("spheres {} and {} by {rel:.3}", a.id, b.id),
                attraction: law.force(
                    super::attraction::effective_radius(a.radius, b.radius),
                    d - a.radius - b.radius,
                ),
                load: load(at, a.radius.min(b.radius), mass[i].min(mass[j])),
            })
        }
    }

    /// With the attraction on, a hold whose overlap stays at `worst` above the tolerance `max_overlap` with
    /// the walls still is the attraction pressing the contacts beyond what the solver corrects: the error
    /// naming its keys (None when the attraction is off).
    pub(super) fn attraction_holds_overlap(
        &self,
        step: u64,
        worst: f64,
        max_overlap: f64,
        steps: u64,
    ) -> Option<Error> {
        let (_, a, _) = self.attraction.as_ref()?;
        Some(fail(
            self.method,
            step,
            format!(
                "the attraction holds the overlap at {worst:.4} of the smaller radius (tolerance pack.max_overlap = {max_overlap}) for {steps} steps with the walls still: rapier's soft contacts give way under it; lower pack.attraction.{} or raise pack.attraction.time_scale ({})",
                strength_key(a),
                describe(a)
            ),
        ))
    }

    /// What the attraction amounts to for two smallest spheres, for the manifest (null when it is off):
    /// the force at contact F_0 (N and packer units), the pull a·dt²/r_min it gives a smallest sphere in a
    /// step of `dt`, the well depth U_0 per unit mass of a smallest sphere (µm²/s²), the attraction number
    /// Π = U_0/(½ m v_ref²) for `reference_speed` v_ref (µm/s; null when 0) and the granular Bond number
    /// F_0/(m g) for gravity `g` (µm/s²; null when 0).
    pub(super) fn attraction_summary(&self, reference_speed: f64, g: f64, dt: f64) -> Value {
        let Some((law, _, unit)) = &self.attraction else {
            return Value::Null;
        };
        let i = (0..self.radii.len())
            .min_by(|&a, &b| self.radii[a].total_cmp(&self.radii[b]))
            .expect("a sphere");
        let m = self.masses[i];
        let r_eff = super::attraction::effective_radius(self.r_min, self.r_min);
        let f0 = law.force(r_eff, 0.0);
        let u0 = law.well_depth(r_eff) / m;
        let tau = self
            .attraction
            .as_ref()
            .and_then(|a| a.1.time_scale)
            .unwrap_or(1.0);
        serde_json::json!({
            "mass_unit_kg": unit,
            "contact_force_n": f0 * unit * tau * tau * 1e-6,
            "contact_force": f0,
            "pull_per_step_r_min": f0 / m * dt * dt / self.r_min,
            "well_depth_um2_s2": u0,
            "reference_speed_um_s": reference_speed,
            "attraction_number": (reference_speed > 0.0).then(|| u0 / (0.5 * reference_speed * reference_speed)),
            "bond_number": (g > 0.0).then(|| f0 / (m * g)),
            "attracting_pairs_final": self.attracting_pairs,
        })
    }

    /// Sets dt and rescales rapier's time-dependent contact parameters to its 60 Hz defaults.
    pub(super) fn set_dt(&mut self, dt: f64) {
        self.dt = dt;
        let tau = (DEFAULT_DT / dt) as f32;
        let p = &mut self.world.integration_parameters;
        p.dt = dt as f32;
        let k = self.contact_stiffening as f32;
        p.contact_softness = SpringCoefficients::new(30.0 * tau * k, 10.0);
        p.static_contact_softness = SpringCoefficients::new(60.0 * tau * k, 10.0);
        p.normalized_max_corrective_velocity = 3.0 * tau;
        p.normalized_max_linear_velocity = 400.0 * tau;
    }

    /// Multiplies the natural frequency of rapier's contact springs by `factor` (for every dt). A soft
    /// contact carries a load by overlapping, and the overlap under a given load falls as 1/factor²
    /// (measured on a settled bed of 2,560 equal spheres: a largest overlap of 0.047, 0.012 and 0.005 of
    /// the radius at factors 1, 2 and 4).
    pub(super) fn stiffen_contacts(&mut self, factor: f64) {
        self.contact_stiffening = factor;
        self.set_dt(self.dt);
    }

    /// Adds a wall on face (axis, sign) with its inner face at `face`; `span` is the half extent of the
    /// other two axes around `middle`.
    pub(super) fn add_wall(
        &mut self,
        axis: usize,
        sign: f64,
        face: f64,
        middle: [f64; 3],
        span: [f64; 3],
        kinematic: bool,
    ) {
        let t = self.wall_thickness;
        let mut pos = middle;
        pos[axis] = face + sign * 0.5 * t;
        let mut half = span.map(|s| s + t);
        half[axis] = 0.5 * t;
        let builder = if kinematic {
            RigidBodyBuilder::kinematic_position_based()
        } else {
            RigidBodyBuilder::fixed()
        };
        let body = self.world.bodies.insert(builder.translation(Vector::new(
            pos[0] as f32,
            pos[1] as f32,
            pos[2] as f32,
        )));
        let collider = self.world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(half[0] as f32, half[1] as f32, half[2] as f32)
                .friction(0.0)
                .restitution(self.restitution as f32),
            body,
            &mut self.world.bodies,
        );
        self.walls.push(Wall {
            body,
            collider,
            axis,
            sign,
        });
    }

    /// Scales every sphere centre about the origin (the box centre) by `factor`: the affine remap of a
    /// deforming box, so the compression reaches the whole packing at once instead of travelling in from
    /// the walls (which would sweep the spheres into dense layers against them).
    pub(super) fn scale_centres(&mut self, factor: f64) {
        for &b in &self.balls {
            let body = &mut self.world.bodies[b];
            let t = body.translation();
            body.set_translation(t * factor as f32, false);
        }
    }

    /// Moves the kinematic walls of a cube centred on the origin to half-edge h.
    pub(super) fn move_walls(&mut self, h: f64) {
        let t = self.wall_thickness;
        for w in &self.walls {
            let mut v = Vector::ZERO;
            v[w.axis] = (w.sign * (h + 0.5 * t)) as f32;
            self.world.bodies[w.body].set_next_kinematic_translation(v);
        }
    }

    /// Sets the friction coefficient of every sphere, and of the walls unless they were made frictionless.
    pub(super) fn set_friction(&mut self, mu: f64) {
        for &c in &self.colliders {
            self.world.colliders[c].set_friction(mu as f32);
        }
        if !self.frictionless_walls {
            for w in &self.walls {
                self.world.colliders[w.collider].set_friction(mu as f32);
            }
        }
    }

    /// Makes the walls frictionless for every contact (friction 0 with rapier's `Min` combine rule, which
    /// wins over the spheres' `Average`), as the walls of DEM compaction cells are: a compression then
    /// cannot wedge a sphere in a corner of two converging walls.
    pub(super) fn make_walls_frictionless(&mut self) {
        self.frictionless_walls = true;
        for w in &self.walls {
            let c = &mut self.world.colliders[w.collider];
            c.set_friction(0.0);
            c.set_friction_combine_rule(CoefficientCombineRule::Min);
        }
    }

    /// The time-step rule of [`Sim::step`] (the module documentation): dt halved while the fastest
    /// sphere, or the walls at [`Sim::wall_speed`], would move more than r_min/2 in a step, doubled back
    /// towards `dt_max` while they move less than r_min/5. A method that moves its walls by a travel per
    /// step of dt calls it first, with the walls' speed set, so that the walls' travel follows the rule.
    pub(super) fn time_step_rule(&mut self, step: u64, dt_max: f64) -> Result<()> {
        if self.spin_cap {
            self.cap_spin(dt_max);
        }
        let vmax = if self.shaped() {
            // The fastest vertex: |v| + |ω|·R.
            self.balls
                .iter()
                .zip(&self.reach)
                .map(|(&h, &reach)| {
                    let b = &self.world.bodies[h];
                    b.linvel().length() as f64 + b.angvel().length() as f64 * reach
                })
                .fold(self.wall_speed, f64::max)
        } else {
            self.balls
                .iter()
                .map(|&h| self.world.bodies[h].linvel().length() as f64)
                .fold(self.wall_speed, f64::max)
        };
        while vmax * self.dt > 0.5 * self.r_min {
            if self.dt_depth == MAX_DT_HALVINGS {
                return Err(fail(self.method, step, self.unstable(vmax, dt_max)));
            }
            self.set_dt(0.5 * self.dt);
            self.dt_halvings += 1;
            self.dt_depth += 1;
            tracing::debug!("step {step}: dt halved to {:.3e} s", self.dt);
        }
        if self.dt < dt_max && vmax * 2.0 * self.dt < 0.4 * self.r_min {
            let doubled = 2.0 * self.dt;
            self.dt_depth = if doubled >= dt_max {
                0
            } else {
                self.dt_depth.saturating_sub(1)
            };
            self.set_dt(doubled.min(dt_max));
        }
        self.dt_min = self.dt_min.min(self.dt);
        Ok(())
    }

    /// Caps each grain's angular speed at [`SPIN_CAP_PER_STEP`]·r_min/(R·`dt_max`), R its bounding
    /// radius, keeping the axis (see the module doc, "Convex grains"); counts the capped grains.
    pub(super) fn cap_spin(&mut self, dt_max: f64) {
        for (&h, &reach) in self.balls.iter().zip(&self.reach) {
            let b = &mut self.world.bodies[h];
            let w = b.angvel();
            let cap = SPIN_CAP_PER_STEP * self.r_min / (reach * dt_max);
            let speed = w.length() as f64;
            // (A spin already at the cap, up to single precision, is not counted again.)
            if speed > cap * (1.0 + 1e-6) {
                b.set_angvel(w * (cap / speed) as f32, true);
                self.spin_capped += 1;
            }
        }
    }

    /// What the time-step rule says when dt is [`MAX_DT_HALVINGS`] halvings below `dt_max` and the fastest
    /// speed `vmax` (µm/s) still moves more than r_min/2 in a step: the speed, the dt of now, the scene's.
    fn unstable(&self, vmax: f64, dt_max: f64) -> String {
        format!(
            "a sphere moves {:.3} r_min per step (max|v| = {vmax:.3e} µm/s) even at dt = {:.3e} s, {} halvings below the scene's dt = {dt_max:.3e} s: the motion is unstable",
            vmax * self.dt / self.r_min,
            self.dt,
            self.dt_depth
        )
    }

    /// The time-step rule, then one step, then the checks (finite state, every centre inside [lo, hi]).
    /// dt is halved while max|v|·dt > r_min/2 and doubled back (never above `dt_max`, the scene's dt)
    /// while max|v|·dt < r_min/5.
    ///
    /// `strain` ≠ 0 imposes the affine velocity field of a box deforming by the factor 1 + strain about its
    /// centre (the origin) during this step: every sphere gets v_aff = x·strain/dt on top of its own
    /// (peculiar) velocity for the step and loses it again after, so the solver sees the relative motion
    /// the compression imposes on neighbours, and friction and restitution act on it. The linear damping
    /// acts on the peculiar velocity only (the spheres' motion relative to the deforming box), as the
    /// background damping of a sheared DEM box acts relative to its streaming velocity.
    pub(super) fn step(
        &mut self,
        step: u64,
        lo: [f64; 3],
        hi: [f64; 3],
        dt_max: f64,
        strain: f64,
    ) -> Result<StepState> {
        let started = std::time::Instant::now();
        self.time_step_rule(step, dt_max)?;
        // The field each sphere gets, kept in a buffer reused every step (no allocation on the hot path).
        let mut affine = std::mem::take(&mut self.affine_field);
        affine.clear();
        if strain != 0.0 {
            let rate = (strain / self.dt) as f32;
            for &h in &self.balls {
                let b = &mut self.world.bodies[h];
                let va = b.translation() * rate;
                b.set_linvel(b.linvel() + va, true);
                affine.push(va);
            }
        }
        self.apply_attraction(lo, hi);
        let before = started.elapsed().as_secs_f64();
        timed(&mut self.profile.rapier, || self.world.step());
        let after = std::time::Instant::now();
        if cfg!(feature = "profile") {
            let c = &self.world.physics_pipeline.counters;
            let p = &mut self.profile;
            p.broad_phase +=
                1e-3 * (c.cd.broad_phase_time.time_ms() + c.cd.final_broad_phase_time.time_ms());
            p.narrow_phase += 1e-3 * c.cd.narrow_phase_time.time_ms();
            p.islands += 1e-3
                * (c.stages.island_construction_time.time_ms()
                    + c.stages.island_constraints_collection_time.time_ms());
            p.solver += 1e-3 * c.stages.solver_time.time_ms();
            p.update += 1e-3 * c.stages.update_time.time_ms();
            p.user_changes += 1e-3 * c.stages.user_changes.time_ms();
        }
        // rapier damps the whole velocity at the end of the step, v ← v/(1 + c·dt): removing the damped
        // field k·v_aff leaves the damping on the peculiar velocity alone. (Removing v_aff itself would
        // leave −(1 − k)·v_aff each step, a drift that grows until it cancels the field: the spheres would
        // stop following the box and the walls would sweep them.)
        let dt = self.world.integration_parameters.dt;
        for (&h, va) in self.balls.iter().zip(&affine) {
            let b = &mut self.world.bodies[h];
            let k = 1.0 / (1.0 + dt * b.linear_damping());
            b.set_linvel(b.linvel() - *va * k, false);
        }
        self.affine_field = affine;
        let (mut e, mut m) = (0.0, 0.0);
        for (i, &h) in self.balls.iter().enumerate() {
            let b = &self.world.bodies[h];
            let x = b.translation();
            let v = b.linvel();
            if !(x.is_finite() && v.is_finite() && b.angvel().is_finite()) {
                return Err(fail(
                    self.method,
                    step,
                    format!(
                        "sphere {} has a non-finite state (position {x:?}, velocity {v:?}); lower dt or shrink_rate",
                        self.ids[i]
                    ),
                ));
            }
            for k in 0..3 {
                let c = x[k] as f64;
                if c < lo[k] || c > hi[k] {
                    return Err(fail(
                        self.method,
                        step,
                        format!(
                            "sphere {} (d = {:.3} µm) left the box: its centre is at {c:.3} µm on axis {k}, outside [{:.3}, {:.3}]; lower shrink_rate or dt",
                            self.ids[i],
                            2.0 * self.radii[i],
                            lo[k],
                            hi[k]
                        ),
                    ));
                }
            }
            e += 0.5 * self.masses[i] * v.length_squared() as f64;
            m += self.masses[i];
        }
        self.profile.steps += 1;
        self.profile.around_rapier += before + after.elapsed().as_secs_f64();
        Ok(StepState {
            kinetic_energy: if m > 0.0 { e / m } else { 0.0 },
        })
    }

    /// Sets every sphere at rest (the relaxation of a settled bed moves spheres only by overlap correction).
    pub(super) fn quench(&mut self) {
        for &h in &self.balls {
            let b = &mut self.world.bodies[h];
            b.set_linvel(Vector::ZERO, false);
            b.set_angvel(Vector::ZERO, false);
        }
    }

    /// Tops the rms speed of the spheres up to `target` (µm/s) with isotropic random velocity kicks, each
    /// component normal with variance (target² − v_rms²)/3, drawn from `rng` in sphere order; returns the
    /// kinetic energy added per unit mass (µm²/s²), 0 when the spheres already move fast enough.
    pub(super) fn agitate(&mut self, target: f64, rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
        use rand_distr::{Distribution, StandardNormal};
        let n = self.balls.len().max(1) as f64;
        let v2: f64 = self
            .balls
            .iter()
            .map(|&h| self.world.bodies[h].linvel().length_squared() as f64)
            .sum::<f64>()
            / n;
        let deficit = target * target - v2;
        if deficit <= 0.0 {
            return 0.0;
        }
        let sigma = (deficit / 3.0).sqrt();
        let (mut e, mut m) = (0.0, 0.0);
        for (i, &h) in self.balls.iter().enumerate() {
            let kick: [f64; 3] = std::array::from_fn(|_| {
                let z: f64 = StandardNormal.sample(rng);
                sigma * z
            });
            let b = &mut self.world.bodies[h];
            let v0 = b.linvel();
            let v1 = v0 + Vector::from_array(kick.map(|x| x as f32));
            b.set_linvel(v1, true);
            e += 0.5 * self.masses[i] * (v1.length_squared() - v0.length_squared()) as f64;
            m += self.masses[i];
        }
        if m > 0.0 { e / m } else { 0.0 }
    }

    /// K·dt²/r_min², the quantity `relax_kinetic_energy` bounds.
    pub(super) fn kinetic_rel(&self, k: f64) -> f64 {
        k * self.dt * self.dt / (self.r_min * self.r_min)
    }

    /// Mean normal contact force on the walls (impulse / dt).
    pub(super) fn wall_force(&self) -> f64 {
        let total: f64 = self
            .walls
            .iter()
            .map(|w| {
                self.world
                    .narrow_phase
                    .contact_pairs_with(w.collider)
                    .map(|p| p.total_impulse_magnitude() as f64)
                    .sum::<f64>()
            })
            .sum();
        total / self.dt / self.walls.len().max(1) as f64
    }

    /// The diagnostics of `packing`, this simulation's spheres in order ([`Sim::packing`]), with the pairs
    /// rapier tracks as the candidates: every pair whose bounding boxes, inflated by the prediction
    /// distance, overlapped at the last step, which holds every pair that overlaps or touches within
    /// 0.3 r_min (a pair closing faster than that in one step is found a step later). Linear in the
    /// tracked pairs, without the cell grid of [`diagnose`]; the distances are the positions'. An export
    /// is checked with [`diagnose`] over all pairs.
    ///
    /// With convex grains the pairs' overlaps are the contact depths rapier computed in the step's narrow
    /// phase (the deepest point of each pair's manifolds), and the walls' the vertices' reach past them.
    pub(super) fn diagnose(&self, packing: &Packing, tolerance_rel: f64) -> Diagnostics {
        if self.shaped() {
            return super::grains::diagnose_pairs(packing, tolerance_rel, |visit| {
                for pair in self.world.narrow_phase.contact_pairs() {
                    let a = self.world.colliders[pair.collider1].user_data;
                    let b = self.world.colliders[pair.collider2].user_data;
                    if a == 0 || b == 0 {
                        continue;
                    }
                    let dist = pair
                        .manifolds()
                        .iter()
                        .flat_map(|m| m.points.iter())
                        .map(|p| p.dist)
                        .fold(f32::INFINITY, f32::min);
                    if !dist.is_finite() {
                        continue;
                    }
                    let (i, j) = ((a - 1) as usize, (b - 1) as usize);
                    let (i, j) = (i.min(j), i.max(j));
                    let small = packing.spheres[i].radius.min(packing.spheres[j].radius);
                    let within = tolerance_rel.max(0.0) * small;
                    if dist as f64 > within {
                        visit(i, j, dist as f64);
                        continue;
                    }
                    // A manifold point of two polyhedra can lie deeper than their penetration (its
                    // distance is along the manifold's normal between clipped features): measure exactly.
                    let (c1, c2) = if (a - 1) as usize == i {
                        (pair.collider1, pair.collider2)
                    } else {
                        (pair.collider2, pair.collider1)
                    };
                    let (c1, c2) = (&self.world.colliders[c1], &self.world.colliders[c2]);
                    if let Some(d) = super::grains::signed_distance(
                        packing.spheres[i].center,
                        c1.position().rotation,
                        c1.shape(),
                        packing.spheres[j].center,
                        c2.position().rotation,
                        c2.shape(),
                        within,
                    ) {
                        visit(i, j, d);
                    }
                }
            });
        }
        diagnose_pairs(packing, tolerance_rel, |visit| {
            let spheres = &packing.spheres;
            for pair in self.world.narrow_phase.contact_pairs() {
                let a = self.world.colliders[pair.collider1].user_data;
                let b = self.world.colliders[pair.collider2].user_data;
                if a == 0 || b == 0 {
                    continue;
                }
                let (i, j) = ((a - 1) as usize, (b - 1) as usize);
                let (i, j) = (i.min(j), i.max(j));
                let d = std::array::from_fn::<f64, 3, _>(|k| {
                    spheres[i].center[k] - spheres[j].center[k]
                });
                visit(i, j, (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
            }
        })
    }

    /// The deepest reach of a grain of `packing` (this simulation's, in input order) into the ball of
    /// `radius` at `centre` (µm, the packing's frame), relative to the grain's equivalent radius (parry's
    /// exact contact; 0 when none touches it).
    pub(super) fn grain_reach_into_ball(
        &self,
        packing: &Packing,
        centre: [f64; 3],
        radius: f64,
    ) -> f64 {
        let ball = parry3d::shape::Ball::new(radius as f32);
        let mut worst = 0.0f64;
        for (i, &h) in self.balls.iter().enumerate() {
            let s = &packing.spheres[self.order[i]];
            let d = (0..3)
                .map(|k| (s.center[k] - centre[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d >= radius + self.reach[i] {
                continue;
            }
            let collider = &self.world.colliders[self.colliders[i]];
            if let Some(dist) = super::grains::signed_distance(
                centre,
                rapier3d::math::Rotation::IDENTITY,
                &ball,
                s.center,
                *self.world.bodies[h].rotation(),
                collider.shape(),
                0.0,
            ) {
                worst = worst.max(-dist / s.radius);
            }
        }
        worst
    }

    /// The spheres as a packing in the box [lo, hi] shifted by `offset`, in the order they were given (with
    /// convex grains, each with its pose as rapier has turned it).
    pub(super) fn packing(&self, lo: [f64; 3], hi: [f64; 3], offset: [f64; 3]) -> Packing {
        let mut spheres = vec![
            Sphere {
                id: 0,
                center: [0.0; 3],
                radius: 0.0
            };
            self.balls.len()
        ];
        for (i, &h) in self.balls.iter().enumerate() {
            let x = self.world.bodies[h].translation();
            spheres[self.order[i]] = Sphere {
                id: self.ids[i],
                center: [0, 1, 2].map(|k| x[k] as f64 + offset[k]),
                radius: self.radii[i],
            };
        }
        let grains = self.shaped().then(|| {
            let mut poses = vec![
                crate::geometry::packing::Pose {
                    shape: 0,
                    q: [1.0, 0.0, 0.0, 0.0]
                };
                self.balls.len()
            ];
            for (i, &h) in self.balls.iter().enumerate() {
                poses[self.order[i]] = crate::geometry::packing::Pose {
                    shape: self.shape_of[i],
                    q: super::grains::quaternion(*self.world.bodies[h].rotation()),
                };
            }
            Grains {
                shapes: self.shapes.clone(),
                poses,
            }
        });
        Packing {
            box_min: [0, 1, 2].map(|k| lo[k] + offset[k]),
            box_max: [0, 1, 2].map(|k| hi[k] + offset[k]),
            spheres,
            grains,
        }
    }
}

/// rapier's mass properties of the body-frame `shape` at equivalent-volume radius `r` (µm) under `model`
/// (see the module doc): centre of mass at the body origin, mass 1 or the volume, principal inertia
/// I₁·(2r)⁵·ρ.
pub(super) fn grain_mass(shape: &Polyhedron, r: f64, model: MassModel) -> MassProperties {
    let m = shape.mass_properties();
    let i = m.inertia();
    let scale = 2.0 * r;
    let volume = m.volume * scale.powi(3);
    let (mass, density) = match model {
        MassModel::Uniform => (1.0, 1.0 / volume),
        MassModel::Physical => (volume, 1.0),
    };
    let k = scale.powi(5) * density;
    MassProperties::new(
        Vector::ZERO,
        mass as f32,
        Vector::new(
            (i[0][0] * k) as f32,
            (i[1][1] * k) as f32,
            (i[2][2] * k) as f32,
        ),
    )
}

/// The overlap (relative to the smaller radius) beyond which an attraction overpowers the contact solver.
pub const ATTRACTION_OVERLAP_LIMIT: f64 = 0.5;

/// The key that sets the strength of the attraction's model.
fn strength_key(a: &Attraction) -> &'static str {
    match a.model {
        super::attraction::Model::Vdw => "hamaker_j",
        super::attraction::Model::Cohesion => "work_of_adhesion_j_m2",
    }
}

/// The attraction's model, strength and time scale, for the errors.
fn describe(a: &Attraction) -> String {
    let strength = a.hamaker_j.or(a.work_of_adhesion_j_m2).unwrap_or(0.0);
    format!(
        "model = {}, {} = {strength:e}, time_scale = {:e}",
        serde_json::to_value(a.model).unwrap_or_default(),
        strength_key(a),
        a.time_scale.unwrap_or(0.0)
    )
}

/// A run failure with the attraction on says so, naming its keys (the attraction may be what made the
/// solver fail); any other error is returned as it is.
pub(super) fn note_attraction(settings: &Dynamics, e: Error) -> Error {
    match (e, &settings.attraction) {
        (Error::Run { stage, message }, Some(a)) if !message.contains("pack.attraction") => {
            Error::Run {
                stage,
                message: format!(
                    "{message} (pack.attraction is on: {}; if the attraction is what the solver cannot hold, lower pack.attraction.{} or raise pack.attraction.time_scale)",
                    describe(a),
                    strength_key(a)
                ),
            }
        }
        (e, _) => e,
    }
}

/// What was not modelled, for the manifest.
pub(super) fn switched_off(settings: &Dynamics, lock: bool) -> Vec<String> {
    let mut off = vec![
        "CCD (max|v|·dt ≤ r_min/2 is kept by halving dt)".to_string(),
        "sleeping".to_string(),
    ];
    if !cfg!(feature = "parallel") {
        off.push("rapier's parallel solver (serial: same result for any --threads)".to_string());
    }
    if lock {
        off.push("rotations (friction 0: locked, no angular velocity)".into());
    }
    if settings.gravity() == [0.0; 3] {
        off.push("gravity".into());
    }
    if settings.friction == 0.0 {
        off.push("friction".into());
    }
    off
}

#[cfg(test)]
mod tests {
    use super::super::attraction::{Attraction, Model, Theory, effective_radius};
    use super::*;

    /// Frictionless, undamped settings with equal masses and the given attraction.
    fn settings(attraction: Option<Attraction>) -> Dynamics {
        let mut s: Dynamics = toml::Value::Table(toml::Table::new()).try_into().unwrap();
        s.linear_damping = 0.0;
        s.attraction = attraction;
        s.resolve([0.0; 3], Some(DEFAULT_DT), MassModel::Uniform);
        s
    }

    #[test]
    fn z_order_interleaves_the_axes_and_packings_come_back_in_input_order() {
        // The eight corners of a cube, given in reverse Morton order: Z-order is x fastest, then y, then z.
        let corners: Vec<Sphere> = (0..8u64)
            .rev()
            .map(|c| Sphere {
                id: 100 + c,
                center: [(c & 1) as f64, (c >> 1 & 1) as f64, (c >> 2 & 1) as f64]
                    .map(|x| 10.0 * x),
                radius: 1.0,
            })
            .collect();
        assert_eq!(z_order(&corners), vec![7, 6, 5, 4, 3, 2, 1, 0]);
        let sim = Sim::new("test", &corners, &settings(None), DEFAULT_DT, true);
        assert_eq!(sim.ids, (100..108).collect::<Vec<u64>>());
        let p = sim.packing([-1.0; 3], [11.0; 3], [0.0; 3]);
        for (a, b) in p.spheres.iter().zip(&corners) {
            assert_eq!((a.id, a.center, a.radius), (b.id, b.center, b.radius));
        }
        // The step checks see the pairs by their input indices: corners 7 and 6 (x 10 and 0) overlap.
        let mut touching = corners.clone();
        touching[1].center[0] = touching[0].center[0] - 1.5;
        let mut sim = Sim::new("test", &touching, &settings(None), DEFAULT_DT, true);
        sim.world.step();
        let p = sim.packing([-1.0; 3], [11.0; 3], [0.0; 3]);
        let d = sim.diagnose(&p, 0.0);
        assert_eq!(d.overlapping_pairs, 1);
        assert!((d.max_overlap_rel - diagnose_exact(&p).max_overlap_rel).abs() < 1e-12);
    }

    #[test]
    fn a_simulation_read_back_from_its_bytes_steps_on_bit_for_bit() {
        // 64 spheres of two sizes on a jittered lattice, squeezed by the affine field into contact, with
        // friction: contacts, warm starts and the broad phase's tree all carry state from step to step.
        let spheres: Vec<Sphere> = (0..64u64)
            .map(|i| Sphere {
                id: i,
                center: [i % 4, i / 4 % 4, i / 16]
                    .map(|k| 2.1 * k as f64 - 3.15 + 0.01 * (i % 7) as f64),
                radius: if i % 3 == 0 { 1.0 } else { 0.8 },
            })
            .collect();
        let mut s = settings(None);
        s.friction = 0.3;
        let mut a = Sim::new("test", &spheres, &s, DEFAULT_DT, false);
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                a.add_wall(axis, sign, sign * 5.0, [0.0; 3], [5.0; 3], true);
            }
        }
        a.set_friction(0.3);
        let run = |sim: &mut Sim, steps: u64| {
            for k in 0..steps {
                sim.step(k, [-5.0; 3], [5.0; 3], DEFAULT_DT, -0.004)
                    .unwrap();
            }
        };
        run(&mut a, 30);
        let bytes = postcard::to_stdvec(&a).unwrap();
        let mut b: Sim = postcard::from_bytes(&bytes).unwrap();
        b.restored("test");
        run(&mut a, 40);
        run(&mut b, 40);
        let state = |sim: &Sim| -> Vec<u32> {
            sim.balls
                .iter()
                .flat_map(|&h| {
                    let body = &sim.world.bodies[h];
                    let (x, v, w) = (body.translation(), body.linvel(), body.angvel());
                    [x.x, x.y, x.z, v.x, v.y, v.z, w.x, w.y, w.z].map(f32::to_bits)
                })
                .collect()
        };
        assert!(a.world.narrow_phase.contact_pairs().count() > 20);
        assert_eq!(state(&a), state(&b));
    }

    #[test]
    fn a_grain_gets_the_mass_and_inertia_of_its_shape_and_keeps_its_pose() {
        // A cube of equivalent radius r: edge a = 2r (π/6)^(1/3), principal inertia m a²/6 about its axes.
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|c| [c & 1, c >> 1 & 1, c >> 2 & 1].map(|x| x as f64))
            .collect();
        let cube = Polyhedron::hull(&corners).unwrap().normalised();
        let r = 3.0;
        let a = 2.0 * r * (std::f64::consts::PI / 6.0).cbrt();
        let q = crate::methods::grains::shoemake(0.3, 0.6, 0.9);
        let grains = Grains {
            shapes: vec![cube],
            poses: vec![crate::geometry::packing::Pose { shape: 0, q }],
        };
        let one = [Sphere {
            id: 7,
            center: [1.0, 2.0, 3.0],
            radius: r,
        }];
        for (model, mass) in [(MassModel::Uniform, 1.0), (MassModel::Physical, a * a * a)] {
            let mut s = settings(None);
            s.mass_model = Some(model);
            let sim = Sim::with_grains("test", &one, Some(&grains), &s, DEFAULT_DT, true).unwrap();
            let b = &sim.world.bodies[sim.balls[0]];
            assert!((b.mass() as f64 / mass - 1.0).abs() < 1e-6, "{}", b.mass());
            let i = b.mass_properties().local_mprops.principal_inertia();
            for k in 0..3 {
                assert!(
                    (i[k] as f64 / (mass * a * a / 6.0) - 1.0).abs() < 1e-5,
                    "{i:?}"
                );
            }
            assert_eq!(b.mass_properties().local_mprops.local_com, Vector::ZERO);
            // Rotations are free even though `lock_rotations` was asked (for spheres).
            assert!(!b.is_rotation_locked().iter().any(|&l| l));
            // The packing gives back the pose (w ≥ 0) and the centroid.
            let p = sim.packing([-10.0; 3], [10.0; 3], [0.0; 3]);
            let back = p.grains.unwrap().poses[0];
            let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
            for k in 0..4 {
                assert!((back.q[k] - sign * q[k]).abs() < 1e-6, "{back:?} {q:?}");
            }
            assert!((0..3).all(|k| (p.spheres[0].center[k] - one[0].center[k]).abs() < 1e-6));
        }
    }

    #[test]
    fn a_grain_spinning_past_the_cap_keeps_its_axis_and_turns_its_vertices_the_cap_per_step() {
        // A cube of R = 2r·(√3/2)(π/6)^(1/3) spinning about (1, 2, 2)/3 with its vertices at 1 r_min per
        // step: capped to 0.2 r_min per step of the scene's dt, once; a slower spin is left alone.
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|c| [c & 1, c >> 1 & 1, c >> 2 & 1].map(|x| x as f64))
            .collect();
        let cube = Polyhedron::hull(&corners).unwrap().normalised();
        let grains = Grains {
            shapes: vec![cube.clone()],
            poses: vec![crate::geometry::packing::Pose {
                shape: 0,
                q: [1.0, 0.0, 0.0, 0.0],
            }],
        };
        let one = [Sphere {
            id: 0,
            center: [0.0; 3],
            radius: 3.0,
        }];
        let mut sim = Sim::with_grains(
            "test",
            &one,
            Some(&grains),
            &settings(None),
            DEFAULT_DT,
            true,
        )
        .unwrap();
        let reach = 6.0 * crate::methods::grains::bounding_radius(&cube);
        assert!((sim.reach[0] - reach).abs() < 1e-12);
        let axis = Vector::new(1.0, 2.0, 2.0) / 3.0;
        let h = sim.balls[0];
        let turn_per_step = |sim: &Sim| {
            sim.world.bodies[h].angvel().length() as f64 * reach * DEFAULT_DT / sim.r_min
        };
        let w = (sim.r_min / (reach * DEFAULT_DT)) as f32;
        sim.world.bodies[h].set_angvel(axis * w, true);
        sim.cap_spin(DEFAULT_DT);
        assert!((turn_per_step(&sim) - SPIN_CAP_PER_STEP).abs() < 1e-6);
        let now = sim.world.bodies[h].angvel().normalize();
        assert!((now - axis).length() < 1e-6, "{now:?}");
        sim.cap_spin(DEFAULT_DT);
        assert_eq!(sim.spin_capped, 1);
        sim.world.bodies[h].set_angvel(axis * (0.1 * w), true);
        sim.cap_spin(DEFAULT_DT);
        assert!((turn_per_step(&sim) - 0.1).abs() < 1e-6);
        assert_eq!(sim.spin_capped, 1);
    }

    #[test]
    fn the_halving_limit_counts_the_halvings_below_the_scenes_dt_and_the_error_gives_the_dt_of_now()
    {
        let ball = [Sphere {
            id: 0,
            center: [0.0; 3],
            radius: 1.0,
        }];
        let set_speed = |sim: &mut Sim, v: f32| {
            let h = sim.balls[0];
            sim.world.bodies[h].set_linvel(Vector::new(v, 0.0, 0.0), true);
        };
        // A run that has halved dt the limit's number of times over its course, doubling back after each
        // brief speed-up, is at the scene's dt again: a speed-up needs one halving, not an error.
        let mut sim = Sim::new("test", &ball, &settings(None), DEFAULT_DT, true);
        sim.dt_halvings = MAX_DT_HALVINGS;
        set_speed(&mut sim, 40.0); // 0.67 r_min per step of 1/60 s
        sim.time_step_rule(1, DEFAULT_DT).unwrap();
        assert_eq!(
            (sim.dt, sim.dt_halvings, sim.dt_depth),
            (DEFAULT_DT / 2.0, MAX_DT_HALVINGS + 1, 1)
        );
        // Slow again: back to the scene's dt, at depth 0.
        set_speed(&mut sim, 1.0);
        sim.time_step_rule(2, DEFAULT_DT).unwrap();
        assert_eq!((sim.dt, sim.dt_depth), (DEFAULT_DT, 0));
        // Too fast for any dt: the error comes at dt_max / 2⁴⁰ and says so.
        set_speed(&mut sim, 1e15);
        let e = sim.time_step_rule(3, DEFAULT_DT).unwrap_err().to_string();
        let now = DEFAULT_DT / 2f64.powi(MAX_DT_HALVINGS as i32);
        assert_eq!(sim.dt, now);
        assert!(
            e.contains(&format!(
                "even at dt = {now:.3e} s, 40 halvings below the scene's dt = {DEFAULT_DT:.3e} s"
            )),
            "{e}"
        );
        assert!(e.contains("r_min per step (max|v| = 1.000e15 µm/s)"), "{e}");
    }

    fn diagnose_exact(p: &Packing) -> Diagnostics {
        crate::geometry::contacts::diagnose(p, 0.0)
    }

    fn attraction(model: Model) -> Attraction {
        Attraction {
            model,
            hamaker_j: None,
            min_separation_um: None,
            cutoff_um: None,
            work_of_adhesion_j_m2: None,
            theory: None,
            time_scale: None,
        }
    }

    /// Two spheres of radius r on the x axis at surface gap `gap`, in fixed walls 20 µm away.
    fn two(r: f64, gap: f64, s: &Dynamics) -> Sim {
        let x = r + 0.5 * gap;
        let sphere = |id: u64, c: f64| Sphere {
            id,
            center: [c, 0.0, 0.0],
            radius: r,
        };
        let mut sim = Sim::new(
            "compaction",
            &[sphere(0, -x), sphere(1, x)],
            s,
            DEFAULT_DT,
            true,
        );
        for axis in 0..3 {
            for sign in [-1.0, 1.0] {
                sim.add_wall(axis, sign, sign * 20.0, [0.0; 3], [20.0; 3], false);
            }
        }
        sim.set_attraction(s, 3.1);
        sim
    }

    /// Surface gap and closing speed of the pair.
    fn gap_and_speed(sim: &Sim) -> (f64, f64) {
        let b0 = &sim.world.bodies[sim.balls[0]];
        let b1 = &sim.world.bodies[sim.balls[1]];
        let d = (b1.translation() - b0.translation()).length() as f64;
        (
            d - sim.radii[0] - sim.radii[1],
            (b0.linvel().x - b1.linvel().x) as f64,
        )
    }

    const BOX: ([f64; 3], [f64; 3]) = ([-20.0; 3], [20.0; 3]);

    #[test]
    fn a_constant_pull_closes_the_gap_as_half_a_t_squared_and_the_pair_stays_at_contact() {
        // Cohesion (DMT) over a range of 0.5 µm; τ such that each unit-mass sphere accelerates at 0.4 µm/s²:
        // the gap of 0.4 µm closes as g(t) = g0 − a_rel t²/2, a_rel = 2a, in t = 1 s = 60 steps.
        let mut a = attraction(Model::Cohesion);
        a.cutoff_um = Some(0.5);
        a.theory = Some(Theory::Dmt);
        a.time_scale = Some(1.0);
        let unscaled = settings(Some(a.clone()));
        let f1 = two(1.0, 0.4, &unscaled)
            .attraction
            .unwrap()
            .0
            .force(effective_radius(1.0, 1.0), 0.3);
        let acc = 0.4;
        a.time_scale = Some((f1 / acc).sqrt());
        let s = settings(Some(a));
        let mut sim = two(1.0, 0.4, &s);
        let (lo, hi) = BOX;
        let mut t = 0.0;
        let mut contact = None;
        for step in 1..=400u64 {
            sim.step(step, lo, hi, DEFAULT_DT, 0.0).unwrap();
            t += sim.dt;
            let (g, v) = gap_and_speed(&sim);
            if contact.is_none() {
                if g > 1e-4 {
                    // rapier integrates the force in 4 substeps of δ = dt/4 (symplectic Euler): the
                    // discrete path lags the exact one by a_rel·δ·t/2 at most.
                    let exact = 0.4 - acc * t * t;
                    let lag = acc * (DEFAULT_DT / 4.0) * t;
                    assert!(
                        (g - exact).abs() <= lag + 1e-5,
                        "step {step}: {g} vs {exact}"
                    );
                    assert!(
                        (v - 2.0 * acc * t).abs() <= 2e-5 + 1e-6 * v,
                        "step {step}: {v}"
                    );
                } else {
                    contact = Some(step);
                }
            } else {
                // At contact to stay: no tunnelling, no overlap beyond max_overlap (r = 1), at rest.
                assert!(g >= -s.max_overlap && g <= 1e-3, "step {step}: gap {g}");
            }
        }
        let c = contact.expect("the pair came together");
        assert!((59..=62).contains(&c), "contact at step {c}");
        let (_, v) = gap_and_speed(&sim);
        assert!(v.abs() < 1e-3, "{v}");
        assert_eq!(sim.dt_halvings, 0);
    }

    #[test]
    fn the_default_vdw_pulls_two_smallest_cement_spheres_together_and_holds_them_at_contact() {
        // Two 1.9 µm spheres 0.05 µm apart, the cement defaults (A = 1e-20 J, h0 = 0.002 µm, cut-off
        // 0.1 µm, τ = 5e4), the default damping: energy is conserved up to the contact, where they stay
        // without tunnelling and with an overlap within max_overlap, and dt is never halved (the force is
        // capped by h0).
        let mut s = settings(Some(attraction(Model::Vdw)));
        s.linear_damping = 2.0;
        let mut sim = two(0.95, 0.05, &s);
        let (lo, hi) = BOX;
        let mut worst = 0.0f64;
        let mut touched = None;
        for step in 1..=3000u64 {
            sim.step(step, lo, hi, DEFAULT_DT, 0.0).unwrap();
            let (g, _) = gap_and_speed(&sim);
            if g < 1e-3 && touched.is_none() {
                touched = Some(step);
            }
            if touched.is_some() {
                worst = worst.max(-g / 0.95);
                assert!(g < 0.002, "step {step}: parted again, gap {g}");
            }
        }
        assert!(touched.is_some(), "never came together");
        assert!(worst <= s.max_overlap, "overlap {worst}");
        assert_eq!(sim.dt_halvings, 0);
        let summary = sim.attraction_summary(1.0, 0.0, DEFAULT_DT);
        let pull = summary["pull_per_step_r_min"].as_f64().unwrap();
        assert!(
            (pull / super::super::attraction::DEFAULT_PULL_PER_STEP - 1.0).abs() < 0.1,
            "{pull}"
        );
    }

    #[test]
    fn the_vdw_approach_conserves_energy() {
        // Undamped, A = 1e-20 J, τ = 3e4: the closing speed at gap h obeys ½ μ v² = U(h1) − U(h) with
        // U(h) = −c R_eff/h, μ = m/2 = 1/2 (uniform masses), until the cap at h0.
        let mut a = attraction(Model::Vdw);
        a.time_scale = Some(3e4);
        let s = settings(Some(a));
        let mut sim = two(0.95, 0.08, &s);
        let law = sim.attraction.as_ref().unwrap().0;
        let r_eff = effective_radius(0.95, 0.95);
        let c = law.force(r_eff, 0.05) * 0.05 * 0.05;
        let (lo, hi) = BOX;
        let (g0, _) = gap_and_speed(&sim);
        let mut checked = 0;
        // The force is set once per step: the error is of the order of the step's travel over the gap.
        for step in 1..=5000u64 {
            sim.step(step, lo, hi, DEFAULT_DT, 0.0).unwrap();
            let (g, v) = gap_and_speed(&sim);
            if g < 0.01 {
                break;
            }
            if g > g0 - 0.01 {
                // Symplectic Euler starts behind the exact speed (k/√(k(k+1)) after k substeps): judge it
                // once the pair has closed by 0.01 µm.
                continue;
            }
            let expected = (2.0 * (c / g - c / g0) / 0.5).sqrt();
            // First order in the travel per step over the gap (measured: 0.5 % at 1 %, 2 % at 7.5 %).
            let tolerance = 0.005 + 0.5 * v * DEFAULT_DT / g;
            assert!(
                (v - expected).abs() <= tolerance * expected,
                "gap {g}: {v} vs {expected}"
            );
            checked += 1;
        }
        assert!(checked > 20, "{checked}");
    }

    #[test]
    fn a_zero_attraction_does_no_work() {
        let mut a = attraction(Model::Vdw);
        a.hamaker_j = Some(0.0);
        let s = settings(Some(a));
        let sim = two(0.95, 0.01, &s);
        assert!(sim.attraction.is_none());
    }

    /// A column of 12 spheres of radius 0.95 standing on z = 0 in a box of cross-section 2 × 2 µm: the two
    /// lowest overlap by 0.6 of their radius, the others touch; gravity `g` along −z, equal masses.
    fn column(g: f64, a: Attraction) -> (Sim, Packing) {
        let r = 0.95;
        let mut z = vec![r, r + 2.0 * r - 0.6 * r];
        for k in 1..=10 {
            z.push(z[1] + 2.0 * r * k as f64);
        }
        let spheres: Vec<Sphere> = z
            .iter()
            .enumerate()
            .map(|(i, &z)| Sphere {
                id: i as u64,
                center: [0.0, 0.0, z],
                radius: r,
            })
            .collect();
        let mut s = settings(Some(a));
        s.gravity_um_s2 = Some([0.0, 0.0, -g]);
        let mut sim = Sim::new("settle", &spheres, &s, DEFAULT_DT, true);
        sim.set_attraction(&s, 3.1);
        let packing = Packing {
            box_min: [-1.0, -1.0, 0.0],
            box_max: [1.0, 1.0, 25.0],
            spheres,
            grains: None,
        };
        (sim, packing)
    }

    #[test]
    fn an_overlap_under_the_weight_of_a_column_blames_gravity_not_the_attraction() {
        let (sim, packing) = column(9.81e6, attraction(Model::Vdw));
        let f = sim.overlap_forces(&packing).unwrap();
        assert_eq!(f.contact, "spheres 0 and 1 by 0.600");
        // 11 unit masses above the contact (z = 1.615), spread over 4 µm², carried over π r².
        let load = 9.81e6 * 11.0 * std::f64::consts::PI * 0.95 * 0.95 / 4.0;
        assert!((f.load / load - 1.0).abs() < 1e-12, "{} {load}", f.load);
        let (law, _, _) = sim.attraction.as_ref().unwrap();
        assert!((f.attraction / law.force(0.475, -0.57) - 1.0).abs() < 1e-12);
        assert!(f.attraction < 1e-3 * f.load);
        let e = sim
            .check_attraction(7, 0.6, &packing)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("step 7")
                && e.contains("not the attraction")
                && e.contains("pack.gravity_um_s2")
                && e.contains("pack.solver_iterations")
                && !e.contains("the attraction pressed"),
            "{e}"
        );
        sim.check_attraction(7, 0.4, &packing).unwrap();
        // Without gravity the same overlap is the attraction's.
        let (sim, packing) = column(0.0, attraction(Model::Vdw));
        assert_eq!(sim.overlap_forces(&packing).unwrap().load, 0.0);
        let e = sim
            .check_attraction(7, 0.6, &packing)
            .unwrap_err()
            .to_string();
        assert!(e.contains("the attraction pressed spheres 0.600"), "{e}");
    }

    #[test]
    fn an_overpowering_attraction_fails_naming_its_keys() {
        // A Hamaker constant 10⁸ × the default: its pull at the overlap outweighs the column above it.
        let mut a = attraction(Model::Vdw);
        a.hamaker_j = Some(1e-12);
        let (sim, packing) = column(9.81e6, a);
        let f = sim.overlap_forces(&packing).unwrap();
        assert!(f.attraction > f.load, "{f:?}");
        let e = sim
            .check_attraction(7, 0.6, &packing)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("step 7")
                && e.contains("the attraction pressed")
                && e.contains("pack.attraction.hamaker_j")
                && e.contains("time_scale"),
            "{e}"
        );
        sim.check_attraction(7, 0.4, &packing).unwrap();
        // Without the attraction there is nothing to blame here.
        let mut s = settings(None);
        s.gravity_um_s2 = Some([0.0, 0.0, -9.81e6]);
        let plain = Sim::new("settle", &packing.spheres, &s, DEFAULT_DT, true);
        plain.check_attraction(7, 0.6, &packing).unwrap();
        assert!(plain.overlap_forces(&packing).is_none());
    }
}
