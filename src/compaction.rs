//! The dynamic packer (seed paper, section 2.2, the "dynamic stage" of SPACE): rapier3d rigid-body
//! dynamics of the spheres, compacted by shrinking walls (`pack.method = "compaction"`) or settled under
//! gravity into an open box (`pack.method = "settle"`).
//!
//! **Compaction.** The N spheres of `[mix]` start non-overlapping at φ0 = `initial_volume_fraction` (random
//! sequential addition, [`crate::rsa`], in a cube of edge L0 = L (φ/φ0)^(1/3), L the target edge of
//! [`crate::pack::sample_mix`]), with random velocities (ChaCha8 stream [`COMPACTION_STREAM`] of the seed;
//! uniform directions, speed [`INITIAL_SPEED_PER_STEP`]·r_min per default step, angular speed v0/r when
//! rotations are integrated). Six thick kinematic cuboid walls (thickness 2 r_max) move inward each step by
//! `shrink_rate`·r_min, or by the adaptive schedule a(φ) = f · (0.04 + 0.21 · clamp((φ_t − φ)/0.15, 0, 1))
//! r_min, where the feedback factor f ∈ {0} ∪ [1/64, 1] halves whenever the measured overlap exceeds
//! 10·`max_overlap` (at least 0.05) and doubles again once it falls below half of that. When the walls
//! reach L they stop and the packing relaxes until the kinetic energy and the overlaps meet the tolerances;
//! then it is exported with its lower corner at the origin. Compression is frictionless (friction is switched
//! on in the final hold, once the overlaps are within tolerance) and masses are equal by default: both are
//! what keeps dense polydisperse packings overlap-free with position-driven walls
//! (shared/reference/rapier.md, 2b–2c).
//!
//! **Affine remap** (`affine`, default true). Each step the sphere centres are scaled about the box centre
//! by h_{n+1}/h_n, the ratio of the new to the old half-edge, as DEM codes deform a periodic or walled box
//! (e.g. the Lubachevsky–Stillinger protocol): the compression then reaches the whole packing at once.
//! Without it only the walls push, the compression travels in from them, and at moderate densities
//! (φ ≲ 0.5, w/c ≳ 0.4) the walls sweep the spheres into dense layers against themselves that the
//! relaxation does not undo — measured on PCA at w/c 0.6 (10,000 spheres): V_V/bulk V_V of 1.9 over
//! 5–20 µm from the walls without the remap, against 0.72 (5–10 µm) rising to 1.0 beyond 20 µm with it,
//! the wall depletion the seed paper's Fig. 4 shows.
//!
//! **Settling.** The spheres start by RSA in the container `box_um` = [X, Y, Z] (lower corner at the
//! origin) at rest, and fall under `gravity_um_s2` onto a fixed floor between four fixed side walls; the
//! top is open. The bed is at rest when the kinetic criterion holds, after at least the free-fall time
//! √(2Z/|g|); if the load then still presses contacts beyond `max_overlap` (rapier's soft contacts carry
//! weight by overlapping), gravity is switched off and the structure relaxes, every sphere set at rest
//! after each step so that only rapier's overlap correction moves them, until the overlaps are within
//! `max_overlap` (the steps are in the manifest). The exported box is the container up to the bed height
//! H = max(z_i + r_i). The bulk volume fraction is that of the slab 2 d_max ≤ z ≤ H − 2 d_max, from the exact
//! volume of each sphere between two planes, [`slab_volume`].
//!
//! **Units.** Lengths in µm, rapier's `length_unit` = r_min, so its tolerances (allowed error, prediction
//! and recycling distances, velocity caps) are fractions of the smallest sphere for any size range (1.9–50
//! µm cement, mm aggregate). Rapier is single precision. Time is in seconds (fictitious for compaction);
//! rapier's contact springs (30 Hz, 60 Hz against fixed bodies), its corrective-velocity cap and its
//! per-substep speed cap are scaled by (1/60)/dt so that each step has the contact response of rapier's
//! default 60 Hz step whatever `dt` is. Contacts are predicted [`PREDICTION_DISTANCE`]·r_min ahead (rapier:
//! 0.02), more than a wall's travel per step, so a moving wall meets a sphere before entering it. Masses: "uniform" gives each sphere mass 1, "physical" density 1
//! (mass = volume in µm³). Forces and energies are in those mass units.
//!
//! **Kinetic criterion.** K = ½ Σ m v² / Σ m (µm²/s², translational, per unit mass); the relaxation is
//! done when K·dt²/r_min² ≤ `relax_kinetic_energy`, i.e. the rms displacement per step is below
//! √(2·tolerance) r_min (1.4e-3 r_min for the default 1e-6).
//!
//! **Time step.** Before each step the largest displacement max|v|·dt is compared with r_min/2: dt is halved
//! while it is larger and doubled back towards the scene's dt while it is below r_min/5 (the halvings and
//! the shortest dt go to the manifest), so no sphere can pass through another and CCD stays off. The wall
//! travel per step scales with dt/`dt`, so the wall speed is kept.
//!
//! **Failures** (exit code 1, `Error::Run{stage: "compaction"}`, with the step): a sphere centre outside
//! the walls, a non-finite position or velocity, a target above the jamming density (the walls held for
//! [`JAM_HOLD_STEPS`] steps and the overlap still above the transient limit, or, at the target, not falling
//! by 1 % in that many steps while above `max_overlap`), a fixed shrink rate that
//! drives the overlap past 0.5, and a relaxation that does not meet its tolerances within
//! [`MAX_HOLD_STEPS`] steps. `compaction.csv` is written in every case. Rapier runs serially, so the
//! result is the same for any `--threads`.

use std::io::Write;
use std::path::Path;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::contacts::{Diagnostics, diagnose};
use crate::error::{Error, Result};
use crate::io::write_atomic;
use crate::pack::CONTACT_TOLERANCE_REL;
use crate::packing::{Packing, Sphere};
use crate::progress::Progress;
use crate::scene::{LoadedScene, Method};

/// The ChaCha stream of the initial velocities (RSA uses stream 1).
pub const COMPACTION_STREAM: u64 = 2;
/// rapier's default step, s; `dt` default for compaction.
pub const DEFAULT_DT: f64 = 1.0 / 60.0;
/// Initial speed as a displacement per default step, in units of r_min.
pub const INITIAL_SPEED_PER_STEP: f64 = 0.02;
/// Contact prediction distance in units of r_min (rapier's `normalized_prediction_distance`).
pub const PREDICTION_DISTANCE: f64 = 0.3;
/// Steps between two overlap checks (and rows of compaction.csv).
pub const CHECK_EVERY: u64 = 10;
/// Steps with the walls held (adaptive schedule) before a compaction counts as jammed.
pub const JAM_HOLD_STEPS: u64 = 500;
/// Longest final relaxation, steps.
pub const MAX_HOLD_STEPS: u64 = 5000;
/// A fixed shrink rate fails when the overlap exceeds this (relative to the smaller radius).
pub const FIXED_RATE_OVERLAP_LIMIT: f64 = 0.5;
/// Largest number of time-step halvings.
pub const MAX_DT_HALVINGS: u32 = 40;

/// `pack.shrink_rate`: a fixed wall travel per step (fraction of r_min) or `"adaptive"`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum ShrinkRate {
    Fixed(f64),
    Schedule(Schedule),
}

/// Named shrink schedules.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    Adaptive,
}

/// `pack.mass_model`.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum MassModel {
    /// Every sphere has mass 1.
    Uniform,
    /// Density 1: mass ∝ r³.
    Physical,
}

/// The resolved dynamic settings of a scene (defaults filled in).
#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    pub restitution: f64,
    pub friction: f64,
    pub linear_damping: f64,
    pub angular_damping: f64,
    pub gravity_um_s2: [f64; 3],
    pub initial_volume_fraction: f64,
    /// None: the settle default, 0.05·√(r_min/|g|), which needs the radii.
    pub dt: Option<f64>,
    pub solver_iterations: usize,
    pub shrink_rate: ShrinkRate,
    pub max_overlap: f64,
    pub relax_kinetic_energy: f64,
    pub mass_model: MassModel,
    /// Compaction: scale every centre with the box each step (see the module documentation).
    pub affine: bool,
}

impl Settings {
    /// The scene's `[pack]` keys with their defaults.
    pub fn of(l: &LoadedScene) -> Settings {
        let p = &l.scene.pack;
        let settle = p.method == Method::Settle;
        Settings {
            restitution: p.restitution.unwrap_or(0.0),
            friction: p.friction.unwrap_or(0.0),
            linear_damping: p.linear_damping.unwrap_or(2.0),
            angular_damping: p.angular_damping.unwrap_or(0.5),
            gravity_um_s2: p.gravity_um_s2.unwrap_or(if settle {
                [0.0, 0.0, -9.81e6]
            } else {
                [0.0; 3]
            }),
            initial_volume_fraction: p.initial_volume_fraction.unwrap_or(0.1),
            dt: p.dt.or(if settle { None } else { Some(DEFAULT_DT) }),
            solver_iterations: p.solver_iterations.unwrap_or(4),
            shrink_rate: p
                .shrink_rate
                .unwrap_or(ShrinkRate::Schedule(Schedule::Adaptive)),
            max_overlap: p.max_overlap.unwrap_or(0.01),
            relax_kinetic_energy: p.relax_kinetic_energy.unwrap_or(1e-6),
            affine: p.affine.unwrap_or(true),
            mass_model: p.mass_model.unwrap_or(if settle {
                MassModel::Physical
            } else {
                MassModel::Uniform
            }),
        }
    }
}

/// Checks the dynamic keys of `[pack]`: only with the methods that use them, values in range.
pub fn validate_keys(l: &LoadedScene) -> Result<()> {
    let p = &l.scene.pack;
    let dynamic = [
        ("restitution", p.restitution.is_some()),
        ("friction", p.friction.is_some()),
        ("linear_damping", p.linear_damping.is_some()),
        ("angular_damping", p.angular_damping.is_some()),
        ("gravity_um_s2", p.gravity_um_s2.is_some()),
        ("dt", p.dt.is_some()),
        ("solver_iterations", p.solver_iterations.is_some()),
        ("max_overlap", p.max_overlap.is_some()),
        ("relax_kinetic_energy", p.relax_kinetic_energy.is_some()),
        ("mass_model", p.mass_model.is_some()),
    ];
    let compaction_only = [
        (
            "initial_volume_fraction",
            p.initial_volume_fraction.is_some(),
        ),
        ("shrink_rate", p.shrink_rate.is_some()),
        ("affine", p.affine.is_some()),
    ];
    let method = p.method.as_str();
    let key = |k: &str| format!("pack.{k}");
    match p.method {
        Method::Rsa | Method::File => {
            for (k, set) in dynamic.iter().chain(&compaction_only) {
                if *set {
                    return Err(l.value_error(
                        &key(k),
                        format!(
                            "is only used with pack.method = \"compaction\" or \"settle\", not \"{method}\""
                        ),
                    ));
                }
            }
        }
        Method::Settle => {
            for (k, set) in compaction_only {
                if set {
                    return Err(l.value_error(
                        &key(k),
                        "is only used with pack.method = \"compaction\" (settle pours from box_um)",
                    ));
                }
            }
        }
        Method::Compaction => {}
    }
    if p.method != Method::Settle && p.box_um.is_some() {
        return Err(l.value_error(
            "pack.box_um",
            "is only used with pack.method = \"settle\" (the container); compaction takes its box from [mix]",
        ));
    }
    let range = |k: &str, v: Option<f64>, lo: f64, hi: f64, what: &str| -> Result<()> {
        match v {
            Some(x) if !(x.is_finite() && x >= lo && x <= hi) => {
                Err(l.value_error(&key(k), format!("must be {what}, got {x}")))
            }
            _ => Ok(()),
        }
    };
    range("restitution", p.restitution, 0.0, 1.0, "in [0, 1]")?;
    range("friction", p.friction, 0.0, 10.0, "in [0, 10]")?;
    range("linear_damping", p.linear_damping, 0.0, 1e6, "≥ 0")?;
    range("angular_damping", p.angular_damping, 0.0, 1e6, "≥ 0")?;
    range(
        "max_overlap",
        p.max_overlap,
        1e-6,
        0.5,
        "in [1e-6, 0.5] (relative to the smaller radius)",
    )?;
    range(
        "relax_kinetic_energy",
        p.relax_kinetic_energy,
        1e-16,
        1.0,
        "in [1e-16, 1]",
    )?;
    range("dt", p.dt, 1e-12, 1.0, "in (0, 1] s")?;
    range(
        "initial_volume_fraction",
        p.initial_volume_fraction,
        1e-4,
        0.3,
        "in [1e-4, 0.3] (random sequential addition places the start)",
    )?;
    if let Some(ShrinkRate::Fixed(r)) = p.shrink_rate
        && !(r.is_finite() && r > 0.0 && r <= 1.0)
    {
        return Err(l.value_error(
            "pack.shrink_rate",
            format!(
                "must be \"adaptive\" or a wall travel per step in (0, 1] of the smallest radius, got {r}"
            ),
        ));
    }
    if let Some(n) = p.solver_iterations
        && !(1..=64).contains(&n)
    {
        return Err(l.value_error(
            "pack.solver_iterations",
            format!("must be in 1..=64, got {n}"),
        ));
    }
    if let Some(g) = p.gravity_um_s2
        && g.iter().any(|x| !x.is_finite())
    {
        return Err(l.value_error("pack.gravity_um_s2", "must be three finite numbers"));
    }
    if p.method == Method::Compaction
        && let (Some(phi0), Ok(phi)) = (p.initial_volume_fraction, l.target_fraction())
        && phi0 >= phi
    {
        return Err(l.value_error(
            "pack.initial_volume_fraction",
            format!("must be below the target φ = {phi:.4}, got {phi0}"),
        ));
    }
    Ok(())
}

/// Checks `[mix]` and `[pack]` for settle: particles only, and a container.
pub fn validate_settle_mix(l: &LoadedScene) -> Result<()> {
    let mix = l.mix()?;
    if mix.particles == 0 {
        return Err(l.value_error("mix.particles", "must be at least 1"));
    }
    if mix.water_cement.is_some() || mix.volume_fraction.is_some() {
        return Err(l.value_error(
            "mix",
            "pack.method = \"settle\" takes φ from the settled bed: give only particles",
        ));
    }
    let p = &l.scene.pack;
    for (k, set) in [
        ("file", p.file.is_some()),
        ("box_min_um", p.box_min_um.is_some()),
        ("box_max_um", p.box_max_um.is_some()),
    ] {
        if set {
            return Err(l.value_error(
                &format!("pack.{k}"),
                "is only used with pack.method = \"file\"",
            ));
        }
    }
    match p.box_um {
        None => Err(l.value_error(
            "pack.box_um",
            "pack.method = \"settle\" needs the container box_um = [x, y, z] (µm)",
        )),
        Some(b) if b.iter().any(|x| !(x.is_finite() && *x > 0.0)) => Err(l.value_error(
            "pack.box_um",
            format!("must be three finite lengths > 0, got {b:?}"),
        )),
        Some(_) => Ok(()),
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
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub step: u64,
    pub box_edge_um: f64,
    pub diagnostics: Diagnostics,
    pub kinetic_energy: f64,
    pub wall_force: f64,
}

/// Runs the scene's dynamic method, writing `compaction.csv` into `out`.
pub fn run(l: &LoadedScene, out: &Path) -> Result<DynamicRun> {
    let settings = Settings::of(l);
    let mix = l.mix()?;
    let mut rows = Vec::new();
    let result = match l.scene.pack.method {
        Method::Settle => {
            let diameters = l.psd()?.sample(mix.particles);
            let b = l.scene.pack.box_um.expect("validated: settle has box_um");
            settle(&diameters, b, l.seed(), &settings, &mut rows)
        }
        _ => {
            let sample = crate::pack::sample_mix(l)?;
            compact(
                &sample.diameters,
                sample.edge(),
                l.seed(),
                &settings,
                &mut rows,
            )
        }
    };
    write_rows(&out.join("compaction.csv"), &rows)?;
    result
}

/// Writes `compaction.csv`.
pub fn write_rows(path: &Path, rows: &[Row]) -> Result<()> {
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

fn fail(step: u64, message: impl std::fmt::Display) -> Error {
    Error::Run {
        stage: "compaction",
        message: format!("step {step}: {message}"),
    }
}

struct Wall {
    body: RigidBodyHandle,
    collider: ColliderHandle,
    axis: usize,
    /// -1 for the low face, +1 for the high face.
    sign: f64,
}

/// A rapier world of spheres and walls.
struct Sim {
    world: PhysicsWorld,
    balls: Vec<RigidBodyHandle>,
    colliders: Vec<ColliderHandle>,
    radii: Vec<f64>,
    ids: Vec<u64>,
    walls: Vec<Wall>,
    r_min: f64,
    wall_thickness: f64,
    dt: f64,
    dt_halvings: u32,
    /// The shortest dt used, s.
    dt_min: f64,
    masses: Vec<f64>,
    /// Restitution of the walls (the spheres carry their own).
    restitution: f64,
}

/// What one step left behind.
struct StepState {
    /// K = ½ Σ m v² / Σ m, µm²/s².
    kinetic_energy: f64,
}

impl Sim {
    fn new(spheres: &[Sphere], settings: &Settings, dt: f64, lock_rotations: bool) -> Sim {
        let r_min = spheres
            .iter()
            .map(|s| s.radius)
            .fold(f64::INFINITY, f64::min);
        let r_max = spheres.iter().map(|s| s.radius).fold(0.0, f64::max);
        let mut world = PhysicsWorld::new();
        let g = settings.gravity_um_s2;
        world.gravity = Vector::new(g[0] as f32, g[1] as f32, g[2] as f32);
        let p = &mut world.integration_parameters;
        p.length_unit = r_min as f32;
        p.num_solver_iterations = settings.solver_iterations;
        p.num_internal_pgs_iterations = 1;
        // Contacts are predicted 0.3 r_min ahead (rapier: 0.02), more than a wall's travel per step, so a
        // moving wall meets a sphere before it penetrates it.
        p.normalized_prediction_distance = PREDICTION_DISTANCE as f32;
        let mut sim = Sim {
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
            dt_min: dt,
            masses: Vec::with_capacity(spheres.len()),
            restitution: settings.restitution,
        };
        sim.set_dt(dt);
        for s in spheres {
            let c = s.center;
            let mut b = RigidBodyBuilder::dynamic()
                .translation(Vector::new(c[0] as f32, c[1] as f32, c[2] as f32))
                .linear_damping(settings.linear_damping as f32)
                .angular_damping(settings.angular_damping as f32)
                .can_sleep(false)
                .ccd_enabled(false);
            if lock_rotations {
                b = b.lock_rotations();
            }
            let h = sim.world.bodies.insert(b);
            let collider = ColliderBuilder::ball(s.radius as f32)
                .friction(0.0)
                .restitution(settings.restitution as f32);
            let collider = match settings.mass_model {
                MassModel::Uniform => collider.mass(1.0),
                MassModel::Physical => collider.density(1.0),
            };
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
        sim
    }

    /// Sets dt and rescales rapier's time-dependent contact parameters to its 60 Hz defaults.
    fn set_dt(&mut self, dt: f64) {
        self.dt = dt;
        let tau = (DEFAULT_DT / dt) as f32;
        let p = &mut self.world.integration_parameters;
        p.dt = dt as f32;
        p.contact_softness = SpringCoefficients::new(30.0 * tau, 10.0);
        p.static_contact_softness = SpringCoefficients::new(60.0 * tau, 10.0);
        p.normalized_max_corrective_velocity = 3.0 * tau;
        p.normalized_max_linear_velocity = 400.0 * tau;
    }

    /// Adds a wall on face (axis, sign) with its inner face at `face`; `span` is the half extent of the
    /// other two axes around `middle`.
    fn add_wall(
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
    fn scale_centres(&mut self, factor: f64) {
        for &b in &self.balls {
            let body = &mut self.world.bodies[b];
            let t = body.translation();
            body.set_translation(t * factor as f32, false);
        }
    }

    /// Moves the kinematic walls of a cube centred on the origin to half-edge h.
    fn move_walls(&mut self, h: f64) {
        let t = self.wall_thickness;
        for w in &self.walls {
            let mut v = Vector::ZERO;
            v[w.axis] = (w.sign * (h + 0.5 * t)) as f32;
            self.world.bodies[w.body].set_next_kinematic_translation(v);
        }
    }

    fn set_friction(&mut self, mu: f64) {
        for &c in self
            .colliders
            .iter()
            .chain(self.walls.iter().map(|w| &w.collider))
        {
            self.world.colliders[c].set_friction(mu as f32);
        }
    }

    /// The time-step rule, then one step, then the checks (finite state, every centre inside [lo, hi]).
    /// dt is halved while max|v|·dt > r_min/2 and doubled back (never above `dt_max`, the scene's dt)
    /// while max|v|·dt < r_min/5.
    fn step(&mut self, step: u64, lo: [f64; 3], hi: [f64; 3], dt_max: f64) -> Result<StepState> {
        let vmax = self
            .balls
            .iter()
            .map(|&h| self.world.bodies[h].linvel().length() as f64)
            .fold(0.0, f64::max);
        while vmax * self.dt > 0.5 * self.r_min {
            if self.dt_halvings == MAX_DT_HALVINGS {
                return Err(fail(
                    step,
                    format!(
                        "a sphere moves {:.3} r_min per step even after {MAX_DT_HALVINGS} halvings of dt (now {:.3e} s): the motion is unstable",
                        vmax * self.dt / self.r_min,
                        self.dt
                    ),
                ));
            }
            self.set_dt(0.5 * self.dt);
            self.dt_halvings += 1;
            tracing::debug!("step {step}: dt halved to {:.3e} s", self.dt);
        }
        if self.dt < dt_max && vmax * 2.0 * self.dt < 0.4 * self.r_min {
            self.set_dt((2.0 * self.dt).min(dt_max));
        }
        self.dt_min = self.dt_min.min(self.dt);
        self.world.step();
        let (mut e, mut m) = (0.0, 0.0);
        for (i, &h) in self.balls.iter().enumerate() {
            let b = &self.world.bodies[h];
            let x = b.translation();
            let v = b.linvel();
            if !(x.is_finite() && v.is_finite() && b.angvel().is_finite()) {
                return Err(fail(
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
        Ok(StepState {
            kinetic_energy: if m > 0.0 { e / m } else { 0.0 },
        })
    }

    /// Sets every sphere at rest (the relaxation of a settled bed moves spheres only by overlap correction).
    fn quench(&mut self) {
        for &h in &self.balls {
            let b = &mut self.world.bodies[h];
            b.set_linvel(Vector::ZERO, false);
            b.set_angvel(Vector::ZERO, false);
        }
    }

    /// K·dt²/r_min², the quantity `relax_kinetic_energy` bounds.
    fn kinetic_rel(&self, k: f64) -> f64 {
        k * self.dt * self.dt / (self.r_min * self.r_min)
    }

    /// Mean normal contact force on the walls (impulse / dt).
    fn wall_force(&self) -> f64 {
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

    /// The spheres as a packing in the box [lo, hi] shifted by `offset`.
    fn packing(&self, lo: [f64; 3], hi: [f64; 3], offset: [f64; 3]) -> Packing {
        let spheres = self
            .balls
            .iter()
            .enumerate()
            .map(|(i, &h)| {
                let x = self.world.bodies[h].translation();
                Sphere {
                    id: self.ids[i],
                    center: [0, 1, 2].map(|k| x[k] as f64 + offset[k]),
                    radius: self.radii[i],
                }
            })
            .collect();
        Packing {
            box_min: [0, 1, 2].map(|k| lo[k] + offset[k]),
            box_max: [0, 1, 2].map(|k| hi[k] + offset[k]),
            spheres,
        }
    }
}

/// What was not modelled, for the manifest.
fn switched_off(settings: &Settings, lock: bool) -> Vec<String> {
    let mut off = vec![
        "CCD (max|v|·dt ≤ r_min/2 is kept by halving dt)".to_string(),
        "sleeping".to_string(),
        "rapier's parallel solver (serial: same result for any --threads)".to_string(),
    ];
    if lock {
        off.push("rotations (friction 0: locked, no angular velocity)".into());
    }
    if settings.gravity_um_s2 == [0.0; 3] {
        off.push("gravity".into());
    }
    if settings.friction == 0.0 {
        off.push("friction".into());
    }
    off
}

/// Frictionless adaptive wall travel per step, in r_min, at φ for target φ_t (before the feedback factor).
pub fn adaptive_rate(phi: f64, target: f64) -> f64 {
    0.04 + 0.21 * ((target - phi) / 0.15).clamp(0.0, 1.0)
}

/// Compacts spheres of the given diameters (µm) to the cube of edge `edge` (µm).
pub fn compact(
    diameters: &[f64],
    edge: f64,
    seed: u64,
    settings: &Settings,
    rows: &mut Vec<Row>,
) -> Result<DynamicRun> {
    let started = std::time::Instant::now();
    let d_max = diameters.iter().cloned().fold(0.0, f64::max);
    if d_max >= edge {
        return Err(fail(
            0,
            format!(
                "the target box edge {edge:.3} µm is not larger than the largest particle (d = {d_max:.3} µm): more particles or a lower φ"
            ),
        ));
    }
    let solid: f64 = diameters
        .iter()
        .map(|d| std::f64::consts::PI / 6.0 * d.powi(3))
        .sum();
    let target = solid / edge.powi(3);
    let h_target = 0.5 * edge;
    let h0 = h_target * (target / settings.initial_volume_fraction).cbrt();
    let start = crate::rsa::pack(
        diameters,
        [-h0; 3],
        [h0; 3],
        seed,
        crate::rsa::DEFAULT_MAX_ATTEMPTS,
        &Progress::hidden(),
    )?
    .packing;
    let lock = settings.friction == 0.0;
    let dt = settings.dt.expect("compaction always has dt");
    let mut sim = Sim::new(&start.spheres, settings, dt, lock);
    let r_min = sim.r_min;
    // Initial velocities.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(COMPACTION_STREAM);
    let v0 = INITIAL_SPEED_PER_STEP * r_min / DEFAULT_DT;
    for (i, &h) in sim.balls.iter().enumerate() {
        let dir = random_direction(&mut rng);
        let wdir = random_direction(&mut rng);
        let b = &mut sim.world.bodies[h];
        b.set_linvel(Vector::from_array(dir.map(|x| (x * v0) as f32)), true);
        if !lock {
            let w = v0 / sim.radii[i];
            b.set_angvel(Vector::from_array(wdir.map(|x| (x * w) as f32)), true);
        }
    }
    let span = [h0; 3];
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            sim.add_wall(axis, sign, sign * h0, [0.0; 3], span, true);
        }
    }
    let limit = (10.0 * settings.max_overlap).max(0.05);
    let nominal = ((h0 - h_target) / (0.02 * r_min)).ceil() as u64;
    let max_compress_steps = 20 * nominal + 10_000;
    let progress = Progress::new("compaction", nominal + 500);
    let (mut h, mut f, mut held) = (h0, 1.0f64, 0u64);
    let mut step = 0u64;
    let mut hold_start: Option<u64> = None;
    let mut friction_on = false;
    // The smallest overlap of the hold and its step: a hold that stops improving is jammed.
    let mut best = (f64::INFINITY, 0u64);
    // The largest overlap (pair or wall, relative) seen during the compression.
    let mut peak = 0.0f64;
    let mut compress_time = 0.0;
    let offset = [h_target; 3];
    let final_diag = loop {
        step += 1;
        if hold_start.is_none() {
            let phi = solid / (2.0 * h).powi(3);
            let rate = match settings.shrink_rate {
                ShrinkRate::Fixed(r) => r,
                ShrinkRate::Schedule(Schedule::Adaptive) => f * adaptive_rate(phi, target),
            };
            // Per step at the scene's dt: a halved dt halves the travel, keeping the wall speed.
            let h_next = (h - rate * r_min * sim.dt / dt).max(h_target);
            if settings.affine {
                sim.scale_centres(h_next / h);
            }
            h = h_next;
            sim.move_walls(h);
        }
        let state = sim.step(step, [-h; 3], [h; 3], dt)?;
        progress.set(step);
        let reached = hold_start.is_none() && h <= h_target;
        if !step.is_multiple_of(CHECK_EVERY) && !reached {
            continue;
        }
        let packing = sim.packing([-h; 3], [h; 3], offset);
        let diag = diagnose(&packing, CONTACT_TOLERANCE_REL);
        rows.push(Row {
            step,
            box_edge_um: 2.0 * h,
            diagnostics: diag,
            kinetic_energy: state.kinetic_energy,
            wall_force: sim.wall_force(),
        });
        let worst = diag.max_overlap_rel.max(diag.max_wall_penetration_rel);
        match hold_start {
            None => {
                peak = peak.max(worst);
                match settings.shrink_rate {
                    ShrinkRate::Fixed(r) => {
                        if worst > FIXED_RATE_OVERLAP_LIMIT {
                            return Err(fail(
                                step,
                                format!(
                                    "the overlap grew to {worst:.3} of the smaller radius at φ = {:.4} (target {target:.4}) with shrink_rate = {r}: lower shrink_rate or use \"adaptive\"; if it persists the target is above the jamming density",
                                    diag.volume_fraction
                                ),
                            ));
                        }
                    }
                    ShrinkRate::Schedule(Schedule::Adaptive) => {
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
                            held += CHECK_EVERY;
                            if held >= JAM_HOLD_STEPS {
                                return Err(fail(
                                    step,
                                    format!(
                                        "jammed at φ = {:.4} before the target φ = {target:.4}: with the walls held for {held} steps the overlap stays at {worst:.3} of the smaller radius (limit {limit:.3}, coordination {:.2}). The target is above the jamming density of this mix (random close packing of equal spheres is ≈ 0.64): lower it",
                                        diag.volume_fraction, diag.coordination
                                    ),
                                ));
                            }
                        } else {
                            held = 0;
                        }
                    }
                }
                if reached {
                    hold_start = Some(step);
                    compress_time = started.elapsed().as_secs_f64();
                } else if step > max_compress_steps {
                    return Err(fail(
                        step,
                        format!(
                            "stalled: the walls did not reach the target within {max_compress_steps} steps (φ = {:.4} of {target:.4})",
                            diag.volume_fraction
                        ),
                    ));
                }
            }
            Some(s0) => {
                // Friction is switched on once the frictionless hold has brought the overlaps within
                // tolerance: a frictional hold cannot undo overlaps left by the compression.
                if settings.friction > 0.0 && !friction_on && worst <= settings.max_overlap {
                    sim.set_friction(settings.friction);
                    friction_on = true;
                    best = (worst, step);
                }
                let ke = sim.kinetic_rel(state.kinetic_energy);
                let frictional = friction_on || settings.friction == 0.0;
                if frictional
                    && ke <= settings.relax_kinetic_energy
                    && worst <= settings.max_overlap
                {
                    break diag;
                }
                if worst < 0.99 * best.0 {
                    best = (worst, step);
                }
                if worst > settings.max_overlap && step - best.1 >= JAM_HOLD_STEPS {
                    return Err(fail(
                        step,
                        format!(
                            "jammed at the target φ = {target:.4}: with the walls held the overlap has stayed at {worst:.4} of the smaller radius for {JAM_HOLD_STEPS} steps (tolerance {}, coordination {:.2}). The target is above the jamming density of this mix in this box (random close packing of equal spheres is ≈ 0.64; walls lower it in small boxes): lower it or use more particles",
                            settings.max_overlap, diag.coordination
                        ),
                    ));
                }
                if step - s0 >= MAX_HOLD_STEPS {
                    return Err(fail(
                        step,
                        format!(
                            "stalled: the relaxation at φ = {target:.4} did not converge in {MAX_HOLD_STEPS} steps: kinetic energy {ke:.2e} (tolerance {:.1e}), max overlap {worst:.4} (tolerance {}). Raise linear_damping, lower restitution or the target",
                            settings.relax_kinetic_energy, settings.max_overlap
                        ),
                    ));
                }
            }
        }
    };
    progress.finish();
    let hold_steps = step - hold_start.expect("broke out of the hold");
    let wall = started.elapsed().as_secs_f64();
    let manifest = json!({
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
        "friction_during_compression": 0.0,
        "switched_off": switched_off(settings, lock),
        "wall_time_compression_s": compress_time,
        "wall_time_s": wall,
        "ms_per_step": 1e3 * wall / step as f64,
        "final": final_diag,
    });
    Ok(DynamicRun {
        packing: sim.packing([-h_target; 3], [h_target; 3], offset),
        manifest,
    })
}

/// Settles spheres of the given diameters (µm) under gravity into the open box [0, b].
pub fn settle(
    diameters: &[f64],
    b: [f64; 3],
    seed: u64,
    settings: &Settings,
    rows: &mut Vec<Row>,
) -> Result<DynamicRun> {
    let started = std::time::Instant::now();
    let solid: f64 = diameters
        .iter()
        .map(|d| std::f64::consts::PI / 6.0 * d.powi(3))
        .sum();
    let phi0 = solid / (b[0] * b[1] * b[2]);
    if phi0 > 0.3 {
        return Err(Error::Run {
            stage: "compaction",
            message: format!(
                "the pour fills {phi0:.3} of box_um {b:?}: make the box taller so the dilute start is below φ = 0.3"
            ),
        });
    }
    let start = crate::rsa::pack(
        diameters,
        [0.0; 3],
        b,
        seed,
        crate::rsa::DEFAULT_MAX_ATTEMPTS,
        &Progress::hidden(),
    )?
    .packing;
    let lock = settings.friction == 0.0;
    let r_min = diameters.iter().cloned().fold(f64::INFINITY, f64::min) / 2.0;
    let d_max = diameters.iter().cloned().fold(0.0, f64::max);
    let g: f64 = settings
        .gravity_um_s2
        .iter()
        .map(|x| x * x)
        .sum::<f64>()
        .sqrt();
    let dt = settings.dt.unwrap_or_else(|| {
        if g > 0.0 {
            0.05 * (r_min / g).sqrt()
        } else {
            DEFAULT_DT
        }
    });
    let mut sim = Sim::new(&start.spheres, settings, dt, lock);
    sim.set_friction(settings.friction);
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
    let fall_time = if g > 0.0 {
        (2.0 * b[2] / g).sqrt()
    } else {
        0.0
    };
    let max_time = 20.0 * fall_time.max(1e3 * dt);
    let (mut step, mut time) = (0u64, 0.0);
    // The step at which the bed came to rest and gravity was switched off for the final relaxation.
    let mut rest: Option<u64> = None;
    let final_diag = loop {
        step += 1;
        time += sim.dt;
        let state = sim.step(step, [0.0; 3], b, dt)?;
        if rest.is_some() {
            sim.quench();
        }
        if !step.is_multiple_of(CHECK_EVERY) {
            continue;
        }
        let packing = sim.packing([0.0; 3], b, [0.0; 3]);
        let top = bed_height(&packing);
        let diag = diagnose(&packing, CONTACT_TOLERANCE_REL);
        rows.push(Row {
            step,
            box_edge_um: top,
            diagnostics: diag,
            kinetic_energy: state.kinetic_energy,
            wall_force: sim.wall_force(),
        });
        let worst = diag.max_overlap_rel.max(diag.max_wall_penetration_rel);
        let ke = sim.kinetic_rel(state.kinetic_energy);
        let still = ke <= settings.relax_kinetic_energy;
        match rest {
            None if time >= fall_time && still => {
                if worst <= settings.max_overlap {
                    break diag;
                }
                // The load of the bed keeps contacts pressed (soft contacts carry it by overlapping):
                // relax the overlaps of the settled structure with gravity off, every sphere set at rest
                // after each step, so that the spheres move only by the overlap correction.
                rest = Some(step);
                sim.world.gravity = Vector::ZERO;
            }
            None => {}
            Some(_) if worst <= settings.max_overlap => break diag,
            Some(s0) if step - s0 > MAX_HOLD_STEPS => {
                return Err(fail(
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
                step,
                format!(
                    "stalled: the pour did not come to rest in {max_time:.3e} s (20 free-fall times): kinetic energy {ke:.2e} (tolerance {:.1e}), max overlap {worst:.4}",
                    settings.relax_kinetic_energy
                ),
            ));
        }
    };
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
    let manifest = json!({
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
        "final": final_diag,
    });
    Ok(DynamicRun { packing, manifest })
}

/// Height of the bed: the highest sphere top, µm.
fn bed_height(p: &Packing) -> f64 {
    p.spheres
        .iter()
        .map(|s| s.center[2] + s.radius)
        .fold(0.0, f64::max)
}

fn random_direction(rng: &mut ChaCha8Rng) -> [f64; 3] {
    let z: f64 = rng.random_range(-1.0..1.0);
    let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let s = (1.0 - z * z).sqrt();
    [s * a.cos(), s * a.sin(), z]
}

/// Volume of the part of a sphere (centre coordinate c, radius r) between the planes x = a and x = b
/// (a ≤ b): π ∫ (r² − (x − c)²) dx over [a, b] ∩ [c − r, c + r], i.e. π [r² t − t³/3] between the clipped
/// limits t = x − c.
pub fn slab_volume(c: f64, r: f64, a: f64, b: f64) -> f64 {
    let lo = (a - c).max(-r);
    let hi = (b - c).min(r);
    if hi <= lo {
        return 0.0;
    }
    let f = |t: f64| r * r * t - t * t * t / 3.0;
    std::f64::consts::PI * (f(hi) - f(lo))
}

/// Volume fraction against the distance from the walls: bin i covers distances [i·bin, (i+1)·bin) from a
/// face; the value is the sphere volume in that slab (exact, [`slab_volume`]) over the slab volume,
/// averaged over the six faces.
pub fn wall_profile(p: &Packing, bin: f64, bins: usize) -> Vec<f64> {
    let e: [f64; 3] = [0, 1, 2].map(|k| p.box_max[k] - p.box_min[k]);
    let mut phi = vec![0.0; bins];
    for k in 0..3 {
        let area = e[(k + 1) % 3] * e[(k + 2) % 3];
        for s in &p.spheres {
            for dist in [s.center[k] - p.box_min[k], p.box_max[k] - s.center[k]] {
                let first = ((dist - s.radius) / bin).floor().max(0.0) as usize;
                let last = (((dist + s.radius) / bin).ceil() as usize).min(bins);
                for (i, v) in phi.iter_mut().enumerate().take(last).skip(first) {
                    let a = i as f64 * bin;
                    *v += slab_volume(dist, s.radius, a, a + bin) / (area * bin * 6.0);
                }
            }
        }
    }
    phi
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slab_volumes_are_exact() {
        let pi = std::f64::consts::PI;
        assert!((slab_volume(0.0, 2.0, -5.0, 5.0) - 32.0 / 3.0 * pi).abs() < 1e-12);
        assert!((slab_volume(0.0, 2.0, 0.0, 5.0) - 16.0 / 3.0 * pi).abs() < 1e-12);
        // A cap of height 1 of a unit sphere: π h² (3r − h)/3 = 2π/3.
        assert!((slab_volume(0.0, 1.0, 0.0, 3.0) - 2.0 * pi / 3.0).abs() < 1e-12);
        assert_eq!(slab_volume(0.0, 1.0, 1.5, 3.0), 0.0);
    }

    #[test]
    fn the_wall_profile_of_a_simple_cubic_lattice_is_its_slab_fraction() {
        // Unit spheres on a cubic lattice of spacing 2 touching the walls: φ(x) is the cross-section
        // π(1 − (x − 1)²)/4 averaged over the bin.
        let mut spheres = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..4 {
                    spheres.push(Sphere {
                        id: spheres.len() as u64,
                        center: [
                            1.0 + 2.0 * i as f64,
                            1.0 + 2.0 * j as f64,
                            1.0 + 2.0 * k as f64,
                        ],
                        radius: 1.0,
                    });
                }
            }
        }
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [8.0; 3],
            spheres,
        };
        let prof = wall_profile(&p, 0.5, 4);
        let exact = |a: f64, b: f64| {
            let f = |x: f64| x * x - x * x * x / 3.0; // ∫ (1 − (x−1)²) dx = x² − x³/3
            std::f64::consts::PI / 4.0 * (f(b) - f(a)) / (b - a)
        };
        for (i, v) in prof.iter().enumerate() {
            let a = 0.5 * i as f64;
            assert!((v - exact(a, a + 0.5)).abs() < 1e-12, "{i}: {v}");
        }
    }

    #[test]
    fn the_adaptive_rate_slows_to_its_floor_at_the_target() {
        assert!((adaptive_rate(0.1, 0.5) - 0.25).abs() < 1e-15);
        assert!((adaptive_rate(0.5, 0.5) - 0.04).abs() < 1e-15);
        assert!((adaptive_rate(0.425, 0.5) - 0.145).abs() < 1e-15);
    }

    fn defaults() -> Settings {
        Settings {
            restitution: 0.0,
            friction: 0.0,
            linear_damping: 0.5,
            angular_damping: 0.5,
            gravity_um_s2: [0.0; 3],
            initial_volume_fraction: 0.1,
            dt: Some(DEFAULT_DT),
            solver_iterations: 4,
            shrink_rate: ShrinkRate::Schedule(Schedule::Adaptive),
            max_overlap: 0.01,
            relax_kinetic_energy: 1e-8,
            mass_model: MassModel::Uniform,
            affine: true,
        }
    }

    fn edge_for(d: &[f64], phi: f64) -> f64 {
        let v: f64 = d
            .iter()
            .map(|d| std::f64::consts::PI / 6.0 * d.powi(3))
            .sum();
        (v / phi).cbrt()
    }

    /// Compacts to φ and checks the export: every sphere inside the box (centre inside, wall penetration
    /// and pair overlap within tolerance), the requested φ within 0.5 %.
    fn compact_ok(d: &[f64], phi: f64, s: &Settings) -> (DynamicRun, Vec<Row>) {
        let mut rows = Vec::new();
        let run = compact(d, edge_for(d, phi), 3, s, &mut rows).unwrap();
        let p = &run.packing;
        assert_eq!(p.spheres.len(), d.len());
        let diag = diagnose(p, 0.0);
        assert!(diag.max_overlap_rel <= s.max_overlap, "{diag:?}");
        assert!(diag.max_wall_penetration_rel <= s.max_overlap, "{diag:?}");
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
        crate::psd::Psd::RosinRammler {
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
            let s = Settings {
                restitution: e,
                ..defaults()
            };
            compact_ok(&d, 0.5, &s);
        }
    }

    #[test]
    fn friction_zero_and_two() {
        let d = mild(200);
        for mu in [0.0, 2.0] {
            let s = Settings {
                friction: mu,
                ..defaults()
            };
            let (run, _) = compact_ok(&d, 0.5, &s);
            let off = run.manifest["switched_off"].to_string();
            assert_eq!(off.contains("rotations"), mu == 0.0, "{off}");
        }
    }

    #[test]
    fn one_and_two_particles() {
        compact_ok(&[10.0], 0.1, &defaults());
        compact_ok(&[10.0, 4.0], 0.1, &defaults());
        // A box smaller than the particle is refused up front.
        let e = compact(&[10.0], 9.0, 1, &defaults(), &mut Vec::new()).unwrap_err();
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
            compact_ok(&d, phi, &defaults());
        }
    }

    #[test]
    fn pca_size_law_at_wc_020() {
        // The PCA Rosin–Rammler law cut at 16 µm: 300 spheres of the full 1.9–50 µm law hold a sphere of
        // some 27 µm in a 38 µm box, which jams geometrically (the full law is the ignored test below).
        let phi = crate::scene::volume_fraction_from_wc(0.2, 3.1);
        assert!((phi - 0.617).abs() < 1e-3);
        let d = crate::psd::Psd::RosinRammler {
            n: 1.3,
            b: 0.0175,
            d_min: 1.9,
            d_max: 16.0,
        }
        .sample(800);
        compact_ok(&d, phi, &defaults());
    }

    /// Heavy for the debug profile (2000 spheres): `cargo test --release -- --ignored`.
    #[test]
    #[ignore]
    fn pca_at_wc_020() {
        let phi = crate::scene::volume_fraction_from_wc(0.2, 3.1);
        compact_ok(&pca(2000), phi, &defaults());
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
        let (run, _) = compact_ok(&d, 0.55, &defaults());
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
        let (run, _) = compact_ok(&d, 0.59, &defaults());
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
        let e = compact(&d, edge_for(&d, 0.70), 1, &defaults(), &mut Vec::new()).unwrap_err();
        let text = e.to_string();
        assert_eq!(e.exit_code(), 1);
        assert!(
            text.starts_with("compaction: step ") && text.contains("jammed"),
            "{text}"
        );
        let fixed = Settings {
            shrink_rate: ShrinkRate::Fixed(0.05),
            ..defaults()
        };
        let e = compact(&d, edge_for(&d, 0.70), 1, &fixed, &mut Vec::new()).unwrap_err();
        assert!(e.to_string().contains("jammed at the target"), "{e}");
    }

    #[test]
    fn ten_times_the_default_dt_still_gives_a_valid_packing() {
        let s = Settings {
            dt: Some(10.0 * DEFAULT_DT),
            ..defaults()
        };
        let (run, _) = compact_ok(&mild(200), 0.5, &s);
        assert_eq!(run.manifest["settings"]["dt"], 10.0 * DEFAULT_DT);
        // A thousand times the default: the speed rule halves dt until steps are short enough.
        let s = Settings {
            dt: Some(1e3 * DEFAULT_DT),
            ..defaults()
        };
        let (run, _) = compact_ok(&mild(100), 0.4, &s);
        assert!(
            run.manifest["dt_halvings"].as_u64().unwrap() > 0,
            "{}",
            run.manifest
        );
    }

    #[test]
    fn settling_under_gravity_fills_the_floor() {
        let d = vec![2000.0; 60];
        let s = Settings {
            gravity_um_s2: [0.0, 0.0, -9.81e6],
            dt: None,
            mass_model: MassModel::Physical,
            ..defaults()
        };
        let mut rows = Vec::new();
        let run = settle(&d, [10_000.0, 10_000.0, 20_000.0], 2, &s, &mut rows).unwrap();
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
}
