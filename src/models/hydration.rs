//! Hydration of a packing: the concentric-sphere model of the seed paper (sections 2.3–2.6, after van
//! Breugel's HYMOSTRUC) with free-surface fractions from tessellated spheres.
//!
//! Each cement particle carries three concentric radii r_in ≤ r_out ≤ r_fw (µm): the unhydrated core, the
//! outer surface of its gel, and its air–water interface, all equal to the packed radius r0 at t = 0.
//!
//! * Kinetics, Eq. (1): Δr_in = Δt·K0·((δtr/d)^β)^γ, d = r_out − r_in, γ = 0 while d < δtr and 1 after
//!   (phase-boundary control, then diffusion control). Explicit Euler: d is taken at the start of a step.
//! * Step 1: a fraction ω1 of the core reacts, ΔV_in = ω1·(4π/3)(r_in³ − (r_in − Δr_in)³), and the core
//!   shrinks concentrically: r_in'³ = r_in³ − 3ΔV_in/(4π).
//! * Step 2, Eq. (2): ΔV_out = ν·ΔV_in of gel; ΔV_in of it refills the reacted core and (ν − 1)·ΔV_in is
//!   deposited on the free gel surface ω2·A_out: r_out'³ = r_out³ + 3(ν − 1)ΔV_in/(4π ω2) (the shell of
//!   that volume over a solid-angle fraction ω2, exact for ω2 = 1).
//! * Step 3, Eq. (3): the reaction binds ΔV_fw = w_b·ρc·ΔV_in of water (w_b = 0.4 g/g: 0.25 chemically,
//!   0.15 physically bound; ρc in g/cm³, water at 1 g/cm³), taken at the free air–water surface ω3·A_fw:
//!   r_fw'³ = r_fw³ + 3ΔV_fw/(4π ω3), kept ≥ r_out. Reacted cement plus bound water exceed the gel by
//!   (1 + w_b ρc − ν)·ΔV_in: that is the air (chemical shrinkage) of sealed curing.
//!
//! Free water is finite: the box volume minus the cement volume (the packing's w/c), less the grain's
//! volume around an aggregate grain ([`Model::set_grain`]: its surface also covers patches as a
//! neighbour's would, and the phase fractions of `hydration.csv` are then of the paste, box − grain). A step that would use
//! more than is left is scaled down for every particle alike so the water ends at exactly zero, and then
//! hydration stops. Sealed curing (default, the seed's) consumes w_b ρc per volume of reacted cement, so
//! α_max = min(1, (w/c)/w_b). Saturated curing refills the air with external water: the net use is
//! (ν − 1) per volume, α_max = min(1, (w/c)/((ν − 1)/ρc)) = (w/c)/0.387 with the seed's numbers, no air
//! phase forms and r_fw = r_out.
//!
//! Free-surface fractions (section 2.6, Eq. 4, ω = n/N, patches of [`crate::geometry::tessellation`], each particle
//! with its own random orientation): ω3 is the fraction of patch centres at radius r_fw not inside any
//! other particle's r_fw sphere and not outside the box; ω2 the same at r_out against other r_out spheres.
//! ω1 starts from the patches free at r_fw (the water-covered loss) and drops every patch whose gel-surface
//! counterpart (same direction, at r_out) has been covered at any time so far, this one included — a
//! per-patch memory that imitates shielding by particles embedded in the gel. So ω1 ≤ min(ω2, ω3) patch by
//! patch and no gel is ever deposited on a fully covered surface.
//!
//! Neighbours come from a parry3d bounding-volume hierarchy ([`parry3d::partitioning::Bvh`]) over the r_fw
//! spheres inflated by [`NEIGHBOUR_MARGIN_UM`]; containment of patch centres is then tested only against
//! those candidates. The hierarchy and the candidate lists are rebuilt only when some r_fw has grown by
//! 90% of the margin since the last build (r_out ≤ r_fw, so the lists serve both radii). Parry is used rather
//! than [`crate::geometry::grid::CellGrid`] because the lists are rebuilt a few dozen times per run, so the query
//! cost does not matter, and the hierarchy has no cell size to tune as the radii grow.
//!
//! The per-particle work runs in parallel; sums are taken in particle order, so results do not depend on
//! the number of threads. Volumes are µm³, times hours.

use std::f64::consts::PI;

use parry3d::bounding_volume::Aabb;
use parry3d::math::Vector;
use parry3d::partitioning::{Bvh, BvhBuildStrategy};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::base::error::{Error, Result};
use crate::geometry::interface::Grain;
use crate::geometry::packing::Packing;
use crate::geometry::tessellation::{self, Tessellation};

/// The ChaCha stream the particles' tessellation orientations are drawn from (RSA uses stream 1).
pub const ORIENTATION_STREAM: u64 = 5;

/// Slack added to every r_fw sphere's bounding box for the neighbour candidate lists (µm).
pub const NEIGHBOUR_MARGIN_UM: f64 = 1.0;

/// Curing condition.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Curing {
    /// No water from outside: the air of chemical shrinkage stays (the seed's).
    Sealed,
    /// The air is refilled by external water as it forms.
    Saturated,
}

/// Time stepping.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// Every step `dt_h`.
    Fixed,
    /// Steps of max(dt_h, t·(10^(1/steps_per_decade) − 1)): fixed at first, then logarithmic.
    Log,
}

/// `[hydration]`: the model's constants, the time stepping and the outputs. Defaults are the seed's where
/// it gives a value; K0, δtr and β are not in the seed and their defaults are assumed, not calibrated (with
/// them one free 20 µm particle is half hydrated after 123.7 h, the exact case the tests check).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Hydration {
    /// Rate constant K0 of Eq. (1), µm/h (default 0.05, assumed).
    #[serde(default = "default_k0")]
    pub k0_um_per_h: f64,
    /// Transition thickness δtr of Eq. (1), µm (default 3, assumed).
    #[serde(default = "default_delta_tr")]
    pub delta_tr_um: f64,
    /// Diffusion exponent β of Eq. (1) (default 1, assumed).
    #[serde(default = "default_beta")]
    pub beta: f64,
    /// Gel volume per volume of reacted cement ν, Eq. (2) (default 2.2, the seed's).
    #[serde(default = "default_nu")]
    pub nu: f64,
    /// Water bound per mass of reacted cement, g/g, Eq. (3), in (0, 1] (default 0.4 = 0.25 + 0.15, the
    /// seed's).
    #[serde(default = "default_water_bound")]
    pub water_bound: f64,
    /// Order k of the tessellation: 60·k² patches per sphere (default 3: 540).
    #[serde(default = "default_order")]
    pub tessellation_order: usize,
    /// "log" (default) or "fixed".
    #[serde(default = "default_schedule")]
    pub schedule: Schedule,
    /// The fixed step, or the first (and smallest) step of the log schedule, h, at least 0.001 (default
    /// 0.5; a fixed schedule takes at most 10⁶ steps).
    #[serde(default = "default_dt")]
    pub dt_h: f64,
    /// log: steps per factor of ten in time, at most 10⁴ (default 50).
    #[serde(default = "default_steps_per_decade")]
    pub steps_per_decade: f64,
    /// End of the run, h, 0.001 to 10⁶ (default 87,600 = 10 years, the paper's).
    #[serde(default = "default_end")]
    pub end_h: f64,
    /// Times of the snapshot files, images and pore connectivity, h (default 0, 77 ≈ 3.2 d, 87,600 —
    /// the paper's Fig. 10). Steps are shortened to land on them exactly.
    #[serde(default = "default_snapshots")]
    pub snapshots_h: Vec<f64>,
    /// "sealed" (default, the seed's) or "saturated".
    #[serde(default = "default_curing")]
    pub curing: Curing,
    /// Section images: width of the section in pixels (default 800).
    #[serde(default = "default_section_px")]
    pub section_px: u32,
    /// Section images: height of the section plane as a fraction of the box's z extent (default 0.5).
    #[serde(default = "default_section_z")]
    pub section_z: f64,
    /// Pore connectivity: voxel edge, µm, at least 0.01 (default 1).
    #[serde(default = "default_voxel")]
    pub voxel_um: f64,
    /// Phase profiles against the interface (`hydration_profile.csv`): the layer width, µm (default 1;
    /// each layer is sampled on voxels of half its width; at most the distance the profile reaches).
    #[serde(default = "default_profile_spacing")]
    pub profile_spacing_um: f64,
    /// Pores by region (`pore_regions.csv`): the voxel edges, µm, each at least 0.01 (default
    /// `voxel_um` and `voxel_um` / 2: a verdict that holds at both is not an artefact of the voxel).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pore_voxels_um: Option<Vec<f64>>,
}

fn default_k0() -> f64 {
    0.05
}
fn default_delta_tr() -> f64 {
    3.0
}
fn default_beta() -> f64 {
    1.0
}
fn default_nu() -> f64 {
    2.2
}
fn default_water_bound() -> f64 {
    0.4
}
fn default_order() -> usize {
    3
}
fn default_schedule() -> Schedule {
    Schedule::Log
}
fn default_dt() -> f64 {
    0.5
}
fn default_steps_per_decade() -> f64 {
    50.0
}
fn default_end() -> f64 {
    87_600.0
}
fn default_snapshots() -> Vec<f64> {
    vec![0.0, 77.0, 87_600.0]
}
fn default_curing() -> Curing {
    Curing::Sealed
}
fn default_section_px() -> u32 {
    800
}
fn default_section_z() -> f64 {
    0.5
}
fn default_voxel() -> f64 {
    1.0
}
fn default_profile_spacing() -> f64 {
    1.0
}

/// The shortest step and the earliest end of a run, h (3.6 s).
pub const MIN_STEP_H: f64 = 1e-3;
/// The latest end of a run, h (114 years; the seed's runs end at 10 years).
pub const MAX_END_H: f64 = 1e6;
/// The most steps per decade of the log schedule.
pub const MAX_STEPS_PER_DECADE: f64 = 1e4;
/// The finest pore voxel, µm (the budget check then weighs the memory of the grid).
pub const MIN_VOXEL_UM: f64 = 0.01;
/// The most steps of the fixed schedule.
pub const MAX_FIXED_STEPS: f64 = 1e6;

/// Largest tessellation order accepted (60·16² = 15,360 patches a sphere).
pub const MAX_ORDER: usize = 16;

impl Hydration {
    /// The voxel edges of the pores by region, defaults resolved (µm).
    pub fn pore_voxels(&self) -> Vec<f64> {
        self.pore_voxels_um
            .clone()
            .unwrap_or_else(|| vec![self.voxel_um, 0.5 * self.voxel_um])
    }

    /// The voxel edge the phase profiles are sampled on: half the layer width (µm).
    pub fn profile_voxel(&self) -> f64 {
        0.5 * self.profile_spacing_um
    }

    /// The finest voxel edge of the stage's grids (µm): what its memory follows.
    pub fn finest_voxel(&self) -> f64 {
        self.pore_voxels()
            .into_iter()
            .fold(self.voxel_um.min(self.profile_voxel()), f64::min)
    }

    /// Checks the values for cement of density `rho` g/cm³; an error names the key (within `[hydration]`)
    /// and what is allowed.
    pub fn check(&self, rho: f64) -> std::result::Result<(), (String, String)> {
        let h = self;
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((
                    key.to_string(),
                    format!("must be a finite number > 0, got {v}"),
                ))
            }
        };
        positive("k0_um_per_h", h.k0_um_per_h)?;
        positive("delta_tr_um", h.delta_tr_um)?;
        positive("beta", h.beta)?;
        positive("water_bound", h.water_bound)?;
        positive("dt_h", h.dt_h)?;
        positive("steps_per_decade", h.steps_per_decade)?;
        positive("end_h", h.end_h)?;
        positive("voxel_um", h.voxel_um)?;
        positive("profile_spacing_um", h.profile_spacing_um)?;
        let within = |key: &str, v: f64, lo: f64, hi: f64, what: &str| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err((
                    key.to_string(),
                    format!("must lie in [{lo}, {hi}]{what}, got {v}"),
                ))
            }
        };
        within(
            "end_h",
            h.end_h,
            MIN_STEP_H,
            MAX_END_H,
            " h (over a century at most)",
        )?;
        within("dt_h", h.dt_h, MIN_STEP_H, f64::MAX, " h")?;
        within(
            "steps_per_decade",
            h.steps_per_decade,
            1e-3,
            MAX_STEPS_PER_DECADE,
            "",
        )?;
        within("water_bound", h.water_bound, 0.0, 1.0, " g/g")?;
        within("voxel_um", h.voxel_um, MIN_VOXEL_UM, f64::MAX, " µm")?;
        within(
            "profile_spacing_um",
            h.profile_spacing_um,
            2.0 * MIN_VOXEL_UM,
            f64::MAX,
            " µm (its voxels are half as wide)",
        )?;
        if let Some(v) = &h.pore_voxels_um {
            if v.is_empty() {
                return Err((
                    "pore_voxels_um".into(),
                    "must list at least one voxel edge (leave it out for voxel_um and voxel_um / 2)"
                        .into(),
                ));
            }
            for (i, &e) in v.iter().enumerate() {
                let key = format!("pore_voxels_um[{i}]");
                positive(&key, e)?;
                within(&key, e, MIN_VOXEL_UM, f64::MAX, " µm")?;
            }
        }
        if h.schedule == Schedule::Fixed && h.end_h / h.dt_h > MAX_FIXED_STEPS {
            return Err((
                "dt_h".into(),
                format!(
                    "{} h takes {:.0} fixed steps to hydration.end_h = {} h: at most {MAX_FIXED_STEPS} (use a longer step or schedule = \"log\")",
                    h.dt_h,
                    h.end_h / h.dt_h,
                    h.end_h
                ),
            ));
        }
        if !(h.nu.is_finite() && h.nu >= 1.0 && h.nu <= 1.0 + h.water_bound * rho) {
            return Err((
                "nu".into(),
                format!(
                    "must lie in [1, 1 + hydration.water_bound · cement.density_g_cm3] = [1, {}] (the gel must fill \
                 the reacted core and fit in the reacted cement plus the bound water), got {}",
                    1.0 + h.water_bound * rho,
                    h.nu
                ),
            ));
        }
        if !(1..=MAX_ORDER).contains(&h.tessellation_order) {
            return Err((
                "tessellation_order".into(),
                format!(
                    "must lie in 1..={MAX_ORDER} (60·k² patches), got {}",
                    h.tessellation_order
                ),
            ));
        }
        for (i, &t) in h.snapshots_h.iter().enumerate() {
            if !(t.is_finite() && t >= 0.0 && t <= h.end_h) {
                return Err((
                    format!("snapshots_h[{i}]"),
                    format!("must lie in [0, hydration.end_h = {}], got {t}", h.end_h),
                ));
            }
        }
        if !(16..=8192).contains(&h.section_px) {
            return Err((
                "section_px".into(),
                format!("must lie in 16..=8192, got {}", h.section_px),
            ));
        }
        if !(0.0..=1.0).contains(&h.section_z) {
            return Err((
                "section_z".into(),
                format!(
                    "must lie in [0, 1] (a fraction of the box height), got {}",
                    h.section_z
                ),
            ));
        }
        Ok(())
    }
}

/// The constants of the model.
#[derive(Debug, Clone, Copy)]
pub struct Params {
    pub k0: f64,
    pub delta_tr: f64,
    pub beta: f64,
    pub nu: f64,
    /// Bound water per volume of reacted cement, w_b·ρc (cm³/cm³).
    pub bound: f64,
    pub curing: Curing,
    pub order: usize,
}

impl Params {
    /// The constants of a `[hydration]` table for cement of density `density_g_cm3`.
    pub fn new(h: &Hydration, density_g_cm3: f64) -> Self {
        Params {
            k0: h.k0_um_per_h,
            delta_tr: h.delta_tr_um,
            beta: h.beta,
            nu: h.nu,
            bound: h.water_bound * density_g_cm3,
            curing: h.curing,
            order: h.tessellation_order,
        }
    }

    /// Net free water used per volume of reacted cement.
    pub fn net_water(&self) -> f64 {
        match self.curing {
            Curing::Sealed => self.bound,
            Curing::Saturated => self.nu - 1.0,
        }
    }

    /// Air formed per volume of reacted cement (chemical shrinkage; zero when saturated).
    pub fn air_per_reacted(&self) -> f64 {
        match self.curing {
            Curing::Sealed => 1.0 + self.bound - self.nu,
            Curing::Saturated => 0.0,
        }
    }

    /// Δr_in per hour of Eq. (1) at product thickness `d`.
    pub fn rate(&self, d: f64) -> f64 {
        if d < self.delta_tr {
            self.k0
        } else {
            self.k0 * (self.delta_tr / d).powf(self.beta)
        }
    }
}

/// The water-limited ceiling of α: the initial water over the net use per volume of cement, capped at 1.
pub fn alpha_ceiling(water0: f64, cement0: f64, p: &Params) -> f64 {
    (water0 / (cement0 * p.net_water())).min(1.0)
}

/// Candidate neighbours of every particle (compressed rows) and the r_fw they were built at.
#[derive(Debug, Clone, Default)]
struct Neighbours {
    start: Vec<usize>,
    list: Vec<u32>,
    built_at: Vec<f64>,
}

/// One row of `hydration.csv`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct HydrationRow {
    pub time_h: f64,
    pub alpha: f64,
    pub cement: f64,
    pub gel: f64,
    pub water: f64,
    pub air: f64,
    pub free_water_left: f64,
    pub omega1_mean: f64,
    pub omega2_mean: f64,
    pub omega3_mean: f64,
    pub n_diffusion: usize,
    /// Area of the discs where neighbouring gel shells (r_out) meet, less what third shells cover, per
    /// box volume (µm²/µm³): the seed's strength proxy (section 3.3).
    pub gel_contact_area_density: f64,
}

/// Sample points on a contact disc that a third gel shell reaches.
pub const DISC_SAMPLES: usize = 64;

/// π (3 − √5): successive sunflower points turn by this angle.
const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;

/// Two unit vectors orthogonal to the unit vector u and to each other.
fn orthonormal_pair(u: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let helper = if u[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let e1 = cross(u, helper);
    let n = (e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]).sqrt();
    let e1 = e1.map(|v| v / n);
    (e1, cross(u, e1))
}

/// Area (µm²) of the disc where spheres i and j (centres `c`, radii `r`) meet, less the share inside any
/// of the `candidates` (which must include every sphere that reaches the disc); 0 when they do not meet.
fn contact_disc(c: &[[f64; 3]], r: &[f64], i: usize, j: usize, candidates: &[u32]) -> f64 {
    let u = [0, 1, 2].map(|k| c[j][k] - c[i][k]);
    let d = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    if d >= r[i] + r[j] || d <= (r[i] - r[j]).abs() {
        return 0.0;
    }
    let x = (d * d + r[i] * r[i] - r[j] * r[j]) / (2.0 * d);
    let a2 = r[i] * r[i] - x * x;
    if a2 <= 0.0 {
        return 0.0;
    }
    let a = a2.sqrt();
    let u = u.map(|v| v / d);
    let p = [0, 1, 2].map(|k| c[i][k] + x * u[k]);
    let thirds: Vec<usize> = candidates
        .iter()
        .map(|&k| k as usize)
        .filter(|&k| {
            k != i && k != j && {
                let e2: f64 = (0..3).map(|m| (c[k][m] - p[m]).powi(2)).sum();
                e2 < (r[k] + a) * (r[k] + a)
            }
        })
        .collect();
    let disc = std::f64::consts::PI * a2;
    if thirds.is_empty() {
        return disc;
    }
    let (e1, e2) = orthonormal_pair(u);
    let free = (0..DISC_SAMPLES)
        .filter(|&s| {
            let rho = a * ((s as f64 + 0.5) / DISC_SAMPLES as f64).sqrt();
            let (sn, cs) = (s as f64 * GOLDEN_ANGLE).sin_cos();
            let q = [0, 1, 2].map(|m| p[m] + rho * (cs * e1[m] + sn * e2[m]));
            thirds
                .iter()
                .all(|&k| (0..3).map(|m| (q[m] - c[k][m]).powi(2)).sum::<f64>() >= r[k] * r[k])
        })
        .count();
    disc * free as f64 / DISC_SAMPLES as f64
}

/// The state of a hydrating packing.
pub struct Model {
    pub params: Params,
    tess: Tessellation,
    pub box_min: [f64; 3],
    pub box_max: [f64; 3],
    pub ids: Vec<u64>,
    pub centres: Vec<[f64; 3]>,
    pub r_in: Vec<f64>,
    pub r_out: Vec<f64>,
    pub r_fw: Vec<f64>,
    rot: Vec<[[f64; 3]; 3]>,
    /// Per particle, one bit per patch: its gel-surface point has been covered at some time.
    shield: Vec<u64>,
    /// ω1, ω2, ω3 of each particle at the current state.
    pub omega: Vec<[f64; 3]>,
    neighbours: Neighbours,
    /// Times the neighbour lists were (re)built.
    pub rebuilds: usize,
    pub time_h: f64,
    pub box_volume: f64,
    pub cement0: f64,
    pub water0: f64,
    /// Free water left (µm³).
    pub water: f64,
    /// Gel (µm³), ν times the reacted cement.
    pub gel: f64,
    /// Air (µm³).
    pub air: f64,
    /// A fixed aggregate grain in the box (`[interface] shape = "sphere"`): no water, solid in the images.
    pub grain: Option<Grain>,
}

impl Model {
    /// Sets up a packing for hydration: radii at r0, orientations from `seed`, free water = box − cement.
    pub fn new(packing: &Packing, params: Params, seed: u64) -> Result<Self> {
        let n = packing.spheres.len();
        let tess = Tessellation::new(params.order);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(ORIENTATION_STREAM);
        let rot = (0..n)
            .map(|_| tessellation::random_rotation(rng.random(), rng.random(), rng.random()))
            .collect();
        let r0: Vec<f64> = packing.spheres.iter().map(|s| s.radius).collect();
        let box_volume = packing.box_volume();
        let cement0: f64 = r0.iter().map(|&r| ball(r)).sum();
        let water0 = box_volume - cement0;
        if water0 <= 0.0 || n == 0 {
            return Err(Error::Run {
                stage: "hydration",
                message: format!(
                    "the packing leaves no water: box {box_volume:.6e} µm³, {n} spheres of {cement0:.6e} µm³"
                ),
            });
        }
        let words = tess.words();
        let mut model = Model {
            params,
            box_min: packing.box_min,
            box_max: packing.box_max,
            ids: packing.spheres.iter().map(|s| s.id).collect(),
            centres: packing.spheres.iter().map(|s| s.center).collect(),
            r_in: r0.clone(),
            r_out: r0.clone(),
            r_fw: r0,
            rot,
            shield: vec![0; n * words],
            omega: vec![[1.0; 3]; n],
            neighbours: Neighbours::default(),
            rebuilds: 0,
            time_h: 0.0,
            box_volume,
            cement0,
            water0,
            water: water0,
            gel: 0.0,
            air: 0.0,
            grain: None,
            tess,
        };
        model.rebuild_neighbours();
        model.update_surfaces();
        Ok(model)
    }

    /// Puts a fixed aggregate grain into the box before hydration starts: it holds no water (free water =
    /// box − cement − grain), its surface covers the patches of the particles it touches as another
    /// particle's would, and the phase maps see it as a solid ([`crate::models::microstructure`]).
    pub fn set_grain(&mut self, grain: Grain) -> Result<()> {
        let water0 = self.box_volume - self.cement0 - grain.volume();
        if water0 <= 0.0 {
            return Err(Error::Run {
                stage: "hydration",
                message: format!(
                    "the packing and the grain leave no water: box {:.6e} µm³, cement {:.6e} µm³, grain {:.6e} µm³",
                    self.box_volume,
                    self.cement0,
                    grain.volume()
                ),
            });
        }
        self.water0 = water0;
        self.water = water0;
        self.grain = Some(grain);
        self.update_surfaces();
        Ok(())
    }

    /// The volume of the paste (µm³): the box less the grain.
    pub fn paste_volume(&self) -> f64 {
        self.box_volume - self.grain.map_or(0.0, |g| g.volume())
    }

    /// Patches per sphere.
    pub fn patches(&self) -> usize {
        self.tess.len()
    }

    /// Cement volume (µm³) from the core radii.
    pub fn cement(&self) -> f64 {
        self.r_in.iter().map(|&r| ball(r)).sum()
    }

    /// Degree of hydration by volume of cement.
    pub fn alpha(&self) -> f64 {
        1.0 - self.cement() / self.cement0
    }

    /// The water-limited ceiling of α for this packing.
    pub fn alpha_ceiling(&self) -> f64 {
        alpha_ceiling(self.water0, self.cement0, &self.params)
    }

    /// The current row of `hydration.csv`.
    pub fn row(&self) -> HydrationRow {
        let v = self.paste_volume();
        let cement = self.cement();
        let (mut sum, mut reacting) = ([0.0; 3], 0usize);
        let mut n_diffusion = 0;
        for i in 0..self.r_in.len() {
            if self.r_in[i] > 0.0 {
                reacting += 1;
                (0..3).for_each(|k| sum[k] += self.omega[i][k]);
                if self.r_out[i] - self.r_in[i] >= self.params.delta_tr {
                    n_diffusion += 1;
                }
            }
        }
        let mean = |k: usize| {
            if reacting > 0 {
                sum[k] / reacting as f64
            } else {
                0.0
            }
        };
        HydrationRow {
            time_h: self.time_h,
            alpha: 1.0 - cement / self.cement0,
            cement: cement / v,
            gel: self.gel / v,
            water: self.water / v,
            air: self.air / v,
            free_water_left: self.water / self.water0,
            omega1_mean: mean(0),
            omega2_mean: mean(1),
            omega3_mean: mean(2),
            n_diffusion,
            gel_contact_area_density: self.gel_contact_area() / v,
        }
    }

    /// Total area (µm²) of the contact discs between gel shells. Two shells r_i, r_j at centre distance D
    /// (|r_i − r_j| < D < r_i + r_j) meet in a circle of radius a, a² = r_i² − x², x = (D² + r_i² − r_j²)/(2D),
    /// at distance x from centre i: its disc, π a², is their contact. Where a third shell reaches the disc
    /// (its centre within r_k + a of the disc's centre) the disc is sampled at [`DISC_SAMPLES`] sunflower
    /// points and only the share outside every third shell counts (an approximation, exact as the samples
    /// grow); other discs count exactly. Third shells that reach a disc are among particle i's neighbours.
    pub fn gel_contact_area(&self) -> f64 {
        let nb = &self.neighbours;
        let per_particle: Vec<f64> = (0..self.centres.len())
            .into_par_iter()
            .map(|i| {
                let list = &nb.list[nb.start[i]..nb.start[i + 1]];
                list.iter()
                    .filter(|&&j| j as usize > i)
                    .map(|&j| contact_disc(&self.centres, &self.r_out, i, j as usize, list))
                    .sum::<f64>()
            })
            .collect();
        per_particle.iter().sum()
    }

    /// Advances by `dt` hours: the three-step update of section 2.6, then the new free-surface fractions.
    pub fn step(&mut self, dt: f64) {
        self.time_h += dt;
        if self.water <= 0.0 {
            return;
        }
        let p = self.params;
        let mut dv: Vec<f64> = (0..self.r_in.len())
            .into_par_iter()
            .map(|i| {
                let r = self.r_in[i];
                if r <= 0.0 {
                    return 0.0;
                }
                let dr = (dt * p.rate(self.r_out[i] - r)).min(r);
                self.omega[i][0] * (ball(r) - ball(r - dr))
            })
            .collect();
        let reacted: f64 = dv.iter().sum();
        let demand = reacted * p.net_water();
        let scale = if demand > self.water {
            self.water / demand
        } else {
            1.0
        };
        if scale < 1.0 {
            dv.iter_mut().for_each(|v| *v *= scale);
        }
        let reacted: f64 = dv.iter().sum();
        let k = 3.0 / (4.0 * PI);
        for (i, &v) in dv.iter().enumerate() {
            if v <= 0.0 {
                continue;
            }
            let [_, w2, w3] = self.omega[i];
            self.r_in[i] = (self.r_in[i].powi(3) - k * v).max(0.0).cbrt();
            self.r_out[i] = (self.r_out[i].powi(3) + k * (p.nu - 1.0) * v / w2).cbrt();
            self.r_fw[i] = match p.curing {
                Curing::Sealed => (self.r_fw[i].powi(3) + k * p.bound * v / w3)
                    .cbrt()
                    .max(self.r_out[i]),
                Curing::Saturated => self.r_out[i],
            };
        }
        self.gel += p.nu * reacted;
        self.air += p.air_per_reacted() * reacted;
        self.water = if scale < 1.0 {
            0.0
        } else {
            self.water - reacted * p.net_water()
        };
        let grown = (0..self.r_fw.len())
            .any(|i| self.r_fw[i] - self.neighbours.built_at[i] >= 0.9 * NEIGHBOUR_MARGIN_UM);
        if grown {
            self.rebuild_neighbours();
        }
        if self.water > 0.0 {
            self.update_surfaces();
        }
    }

    /// Rebuilds the candidate lists: a parry3d Bvh over the r_fw spheres' boxes, inflated by the margin.
    fn rebuild_neighbours(&mut self) {
        let reach = |i: usize| self.r_fw[i] + NEIGHBOUR_MARGIN_UM;
        let aabbs: Vec<Aabb> = (0..self.centres.len())
            .map(|i| {
                let (c, r) = (self.centres[i], reach(i));
                Aabb::new(
                    Vector::new((c[0] - r) as f32, (c[1] - r) as f32, (c[2] - r) as f32),
                    Vector::new((c[0] + r) as f32, (c[1] + r) as f32, (c[2] + r) as f32),
                )
            })
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs);
        let lists: Vec<Vec<u32>> = (0..aabbs.len())
            .into_par_iter()
            .map(|i| {
                let mut l: Vec<u32> = bvh
                    .intersect_aabb(&aabbs[i])
                    .filter(|&j| j as usize != i)
                    .collect();
                l.sort_unstable();
                l
            })
            .collect();
        let mut start = Vec::with_capacity(lists.len() + 1);
        start.push(0);
        let mut list = Vec::new();
        for l in lists {
            list.extend_from_slice(&l);
            start.push(list.len());
        }
        self.neighbours = Neighbours {
            start,
            list,
            built_at: self.r_fw.clone(),
        };
        self.rebuilds += 1;
    }

    /// The free-surface fractions ω1, ω2, ω3 of every particle with cement left; updates the shielding memory.
    fn update_surfaces(&mut self) {
        let words = self.tess.words();
        let n_patches = self.tess.len() as f64;
        let (tess, nb) = (&self.tess, &self.neighbours);
        let (centres, r_in, r_out, r_fw, rot) = (
            &self.centres,
            &self.r_in,
            &self.r_out,
            &self.r_fw,
            &self.rot,
        );
        let (box_min, box_max) = (self.box_min, self.box_max);
        let grain = self.grain;
        self.omega
            .par_iter_mut()
            .zip(self.shield.par_chunks_mut(words))
            .enumerate()
            .for_each(|(i, (omega, shield))| {
                if r_in[i] <= 0.0 {
                    return;
                }
                let (c, rt) = (centres[i], &rot[i]);
                let mut out = vec![0u64; words];
                let mut fw = vec![0u64; words];
                tessellation::cover_by_walls(tess, rt, c, r_out[i], box_min, box_max, &mut out);
                tessellation::cover_by_walls(tess, rt, c, r_fw[i], box_min, box_max, &mut fw);
                if let Some(g) = &grain {
                    tessellation::cover_by_sphere(
                        tess, rt, c, r_out[i], g.centre, g.radius, &mut out,
                    );
                    tessellation::cover_by_sphere(
                        tess, rt, c, r_fw[i], g.centre, g.radius, &mut fw,
                    );
                }
                for &j in &nb.list[nb.start[i]..nb.start[i + 1]] {
                    let j = j as usize;
                    let cj = centres[j];
                    tessellation::cover_by_sphere(tess, rt, c, r_out[i], cj, r_out[j], &mut out);
                    tessellation::cover_by_sphere(tess, rt, c, r_fw[i], cj, r_fw[j], &mut fw);
                }
                let mut active = 0usize;
                for w in 0..words {
                    shield[w] |= out[w];
                    active +=
                        (!(fw[w] | shield[w]) & full_word(tess.len(), w)).count_ones() as usize;
                }
                *omega = [
                    active as f64 / n_patches,
                    1.0 - tessellation::count(&out) as f64 / n_patches,
                    1.0 - tessellation::count(&fw) as f64 / n_patches,
                ];
            });
    }
}

/// The valid bits of word `w` of a bit set over `n` patches.
fn full_word(n: usize, w: usize) -> u64 {
    let bits = (n - w * 64).min(64);
    if bits == 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    }
}

/// Volume of a ball of radius r.
pub fn ball(r: f64) -> f64 {
    4.0 / 3.0 * PI * r * r * r
}

/// The time steps of a run: fixed, or fixed then logarithmic, shortened to land on every `stop`.
pub fn next_step(h: &Hydration, t: f64, next_stop: f64) -> f64 {
    let dt = match h.schedule {
        Schedule::Fixed => h.dt_h,
        Schedule::Log => h.dt_h.max(t * (10f64.powf(1.0 / h.steps_per_decade) - 1.0)),
    };
    if t + dt >= next_stop - 1e-9 * next_stop.max(1.0) {
        next_stop - t
    } else {
        dt
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::packing::Sphere;

    fn params(k0: f64, curing: Curing, order: usize) -> Params {
        Params {
            k0,
            delta_tr: 3.0,
            beta: 1.0,
            nu: 2.2,
            bound: 0.4 * 3.1,
            curing,
            order,
        }
    }

    /// One sphere of radius 20 µm in the middle of a 100 µm box: no neighbours, no wall within reach, ample water.
    fn free_particle() -> Packing {
        Packing {
            box_min: [0.0; 3],
            box_max: [100.0; 3],
            spheres: vec![Sphere {
                id: 0,
                center: [50.0; 3],
                radius: 20.0,
            }],
            grains: None,
        }
    }

    /// Hydrates with a fixed step until `end`, calling `each` after every step.
    fn run(model: &mut Model, dt: f64, end: f64, mut each: impl FnMut(&Model)) {
        let steps = (end / dt).round() as usize;
        for _ in 0..steps {
            model.step(dt);
            each(model);
        }
    }

    /// First time α reaches `target` (linear interpolation between steps).
    fn time_of(history: &[(f64, f64)], target: f64) -> f64 {
        let k = history.iter().position(|h| h.1 >= target).unwrap();
        let (a, b) = (history[k - 1], history[k]);
        a.0 + (target - a.1) / (b.1 - a.1) * (b.0 - a.0)
    }

    /// A model of the given spheres (centre, radius) in a 100 µm box with r_out set to `shell`.
    fn shells(spheres: &[([f64; 3], f64)], shell: &[f64]) -> Model {
        let packing = Packing {
            box_min: [0.0; 3],
            box_max: [100.0; 3],
            spheres: spheres
                .iter()
                .enumerate()
                .map(|(i, &(center, radius))| Sphere {
                    id: i as u64,
                    center,
                    radius,
                })
                .collect(),
            grains: None,
        };
        let mut m = Model::new(&packing, params(0.05, Curing::Sealed, 1), 1).unwrap();
        m.r_out = shell.to_vec();
        m.r_fw = shell.to_vec();
        m.rebuild_neighbours();
        m
    }

    #[test]
    fn two_gel_shells_meet_in_a_disc_of_exact_area() {
        // Shells of 6 and 5 µm at D = 8: x = (64 + 36 − 25)/16 = 4.6875, a² = 36 − x².
        let m = shells(
            &[([40.0, 50.0, 50.0], 4.0), ([48.0, 50.0, 50.0], 3.0)],
            &[6.0, 5.0],
        );
        let x: f64 = 75.0 / 16.0;
        let exact = std::f64::consts::PI * (36.0 - x * x);
        assert!((m.gel_contact_area() - exact).abs() < 1e-9);
        assert!((m.row().gel_contact_area_density - exact / 1.0e6).abs() < 1e-15);
        // Apart, or one shell inside the other: no contact disc.
        assert_eq!(
            shells(
                &[([40.0, 50.0, 50.0], 4.0), ([52.0, 50.0, 50.0], 3.0)],
                &[6.0, 5.0]
            )
            .gel_contact_area(),
            0.0
        );
        assert_eq!(
            shells(
                &[([40.0, 50.0, 50.0], 4.0), ([41.0, 50.0, 50.0], 1.0)],
                &[6.0, 2.0]
            )
            .gel_contact_area(),
            0.0
        );
    }

    #[test]
    fn a_third_shell_takes_its_share_of_a_contact_disc() {
        // Equal shells of 5 at D = 6 meet in a disc of radius 4 in the plane x = 43. A third shell of radius
        // 20 centred 20 µm beyond the disc's centre along y covers nearly the half y > 0 of it: the area of
        // the disc inside that circle, by the exact circle–circle lens of radii 4 and 20 at distance 20.
        let c = [[40.0, 50.0, 50.0], [46.0, 50.0, 50.0], [43.0, 70.0, 50.0]];
        let r = [5.0, 5.0, 20.0];
        let disc = std::f64::consts::PI * 16.0;
        assert!((contact_disc(&c, &r, 0, 1, &[]) - disc).abs() < 1e-9);
        let lens = |r1: f64, r2: f64, d: f64| {
            let a1 = ((d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1)).acos();
            let a2 = ((d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2)).acos();
            r1 * r1 * (a1 - a1.sin() * a1.cos()) + r2 * r2 * (a2 - a2.sin() * a2.cos())
        };
        let exact = disc - lens(4.0, 20.0, 20.0);
        let sampled = contact_disc(&c, &r, 0, 1, &[2]);
        assert!((sampled / exact - 1.0).abs() < 0.05, "{sampled} vs {exact}");
        // A shell that swallows the disc leaves nothing.
        let big = [5.0, 5.0, 30.0];
        assert_eq!(contact_disc(&c, &big, 0, 1, &[2]), 0.0);
    }

    #[test]
    fn one_free_particle_follows_the_closed_form() {
        // docs/src/validation.md, "Hydration of one free particle": r0 = 20, K0 = 0.05, δtr = 3, β = 1: transition 29.51 h at α 0.2054,
        // α = 0.25 at 37.35 h, 0.5 at 123.73 h, 0.75 at 340.1 h.
        let mut m = Model::new(&free_particle(), params(0.05, Curing::Sealed, 2), 1).unwrap();
        let mut history = vec![(0.0, 0.0)];
        let mut transition = None;
        run(&mut m, 0.01, 345.0, |m| {
            history.push((m.time_h, m.alpha()));
            assert_eq!(m.omega[0], [1.0; 3]);
            if transition.is_none() && m.r_out[0] - m.r_in[0] >= 3.0 {
                transition = Some((m.time_h, m.alpha()));
            }
        });
        let (t_tr, a_tr) = transition.unwrap();
        assert!((t_tr - 29.514).abs() < 0.02, "{t_tr}");
        assert!((a_tr - 0.20543).abs() < 2e-4, "{a_tr}");
        for (alpha, t) in [(0.25, 37.353), (0.5, 123.734), (0.75, 340.106)] {
            let got = time_of(&history, alpha);
            assert!(
                (got - t).abs() < 2e-4 * t + 0.02,
                "α {alpha}: {got} h, exact {t}"
            );
        }
        // The three spheres hold exactly the gel and the air of the balance.
        let (ri, ro, rf) = (m.r_in[0], m.r_out[0], m.r_fw[0]);
        let reacted = m.cement0 - m.cement();
        assert!(((ball(ro) - ball(ri)) / (2.2 * reacted) - 1.0).abs() < 1e-9);
        assert!(((ball(rf) - ball(ro)) / ((1.0 + 1.24 - 2.2) * reacted) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn explicit_euler_converges_as_the_step_shrinks() {
        // exact α(168 h) = 0.57318; Euler at Δt = 1 h: 0.57396 (docs/src/validation.md).
        let exact = 0.573_18;
        let mut errors = Vec::new();
        for dt in [1.0, 0.1, 0.01] {
            let mut m = Model::new(&free_particle(), params(0.05, Curing::Sealed, 1), 1).unwrap();
            run(&mut m, dt, 168.0, |_| {});
            errors.push((m.alpha() - exact).abs());
            if dt == 1.0 {
                assert!((m.alpha() - 0.573_96).abs() < 2e-5, "{}", m.alpha());
            }
        }
        assert!(errors[0] < 1e-3 && errors[2] < 3e-5, "{errors:?}");
        assert!(
            errors[1] < errors[0] / 5.0 && errors[2] < errors[1],
            "{errors:?}"
        );
    }

    /// 2×2×2 spheres of radius 10 µm on a cubic lattice at the φ of w/c `wc` (a 0.06 µm gap at w/c 0.3).
    fn lattice(wc: f64) -> Packing {
        let phi = 1.0 / (1.0 + 3.1 * wc);
        let a = (ball(10.0) / phi).cbrt();
        let mut spheres = Vec::new();
        for i in 0..8 {
            let c = [i & 1, (i >> 1) & 1, (i >> 2) & 1].map(|b| a * (0.5 + b as f64));
            spheres.push(Sphere {
                id: i as u64,
                center: c,
                radius: 10.0,
            });
        }
        Packing {
            box_min: [0.0; 3],
            box_max: [2.0 * a; 3],
            spheres,
            grains: None,
        }
    }

    #[test]
    fn phases_balance_the_box_at_every_step() {
        for curing in [Curing::Sealed, Curing::Saturated] {
            let mut m = Model::new(&lattice(0.3), params(0.5, curing, 2), 3).unwrap();
            let v = m.box_volume;
            run(&mut m, 1.0, 400.0, |m| {
                let r = m.row();
                let total = m.cement() + m.gel + m.water + m.air;
                assert!(
                    (total - v).abs() < 1e-9 * v,
                    "{curing:?} t {}: {total} vs {v}",
                    m.time_h
                );
                assert!((r.cement + r.gel + r.water + r.air - 1.0).abs() < 1e-12);
                assert!([r.cement, r.gel, r.water, r.air].iter().all(|&x| x >= 0.0));
                // ν times the reacted cement is gel; the seed's air is 0.04 of it when sealed.
                let reacted = m.cement0 - m.cement();
                assert!((m.gel - 2.2 * reacted).abs() < 1e-9 * v);
                let air = if curing == Curing::Sealed { 0.04 } else { 0.0 };
                assert!((m.air - air * reacted).abs() < 1e-9 * v);
                for i in 0..8 {
                    assert!(m.r_in[i] <= m.r_out[i] && m.r_out[i] <= m.r_fw[i]);
                    assert!(m.omega[i][0] <= m.omega[i][1].min(m.omega[i][2]) + 1e-12);
                }
            });
        }
    }

    #[test]
    fn sealed_wc_030_never_exceeds_three_quarters() {
        // α_max = (w/c)/0.40 = 0.75 sealed; saturated (w/c)/0.387 = 0.775 (docs/src/validation.md, "Water and volume balance").
        for (curing, ceiling) in [
            (Curing::Sealed, 0.75),
            (Curing::Saturated, 0.3 / (1.2 / 3.1)),
        ] {
            let mut m = Model::new(&lattice(0.3), params(1.0, curing, 2), 3).unwrap();
            assert!((m.alpha_ceiling() - ceiling).abs() < 1e-9);
            let mut top: f64 = 0.0;
            run(&mut m, 2.0, 20_000.0, |m| top = top.max(m.alpha()));
            assert!(top <= ceiling + 1e-12, "{curing:?}: {top}");
            // Water ran out, the limit was reached and hydration stopped.
            assert_eq!(m.water, 0.0);
            assert!(top > ceiling - 1e-9, "{curing:?}: {top}");
        }
    }

    #[test]
    fn contacts_and_walls_reduce_the_free_surface() {
        // Two equal spheres at D = R overlap at t = 0: each covers (R − R/2)/(2R) = 1/4 of the other.
        let packing = Packing {
            box_min: [0.0; 3],
            box_max: [100.0; 3],
            spheres: vec![
                Sphere {
                    id: 0,
                    center: [45.0, 50.0, 50.0],
                    radius: 10.0,
                },
                Sphere {
                    id: 1,
                    center: [55.0, 50.0, 50.0],
                    radius: 10.0,
                },
                // Touching the x = 0 wall at z = 5 from it: (R − z)/(2R) = 0.25 covered.
                Sphere {
                    id: 2,
                    center: [5.0, 20.0, 20.0],
                    radius: 10.0,
                },
            ],
            grains: None,
        };
        let m = Model::new(&packing, params(0.05, Curing::Sealed, 6), 11).unwrap();
        for i in 0..3 {
            for k in 0..3 {
                assert!(
                    (m.omega[i][k] - 0.75).abs() < 0.01,
                    "{i} {k}: {:?}",
                    m.omega[i]
                );
            }
        }
    }

    #[test]
    fn bvh_candidates_give_the_all_pairs_free_surfaces_after_growth() {
        // 120 RSA spheres at φ ≈ 0.35, hydrated fast so the radii grow well past the neighbour margin.
        let d: Vec<f64> = (0..120).map(|i| 4.0 + (i % 7) as f64).collect();
        let solid: f64 = d.iter().map(|d| ball(d / 2.0)).sum();
        let edge = (solid / 0.35).cbrt();
        let packing = crate::methods::rsa::pack(
            &d,
            [0.0; 3],
            [edge; 3],
            2,
            100_000,
            &crate::base::progress::Progress::hidden(),
        )
        .unwrap()
        .packing;
        let mut m = Model::new(&packing, params(0.5, Curing::Sealed, 2), 4).unwrap();
        run(&mut m, 0.5, 20.0, |_| {});
        assert!(m.rebuilds > 1, "the lists were rebuilt: {}", m.rebuilds);
        let contacts = m.omega.iter().filter(|o| o[1] < 0.9).count();
        assert!(contacts > 20, "gel shells are in contact: {contacts}");
        let n = m.r_in.len();
        let patches = m.patches() as f64;
        for i in (0..n).filter(|&i| m.r_in[i] > 0.0) {
            let mut free = [0.0; 2];
            for (k, r) in [&m.r_out, &m.r_fw].into_iter().enumerate() {
                let mut bits = vec![0; m.tess.words()];
                let (c, rot) = (m.centres[i], &m.rot[i]);
                tessellation::cover_by_walls(
                    &m.tess, rot, c, r[i], m.box_min, m.box_max, &mut bits,
                );
                for j in (0..n).filter(|&j| j != i) {
                    tessellation::cover_by_sphere(
                        &m.tess,
                        rot,
                        c,
                        r[i],
                        m.centres[j],
                        r[j],
                        &mut bits,
                    );
                }
                free[k] = 1.0 - tessellation::count(&bits) as f64 / patches;
            }
            assert_eq!([m.omega[i][1], m.omega[i][2]], free, "particle {i}");
        }
    }

    #[test]
    fn log_steps_land_on_the_stops() {
        let h: Hydration = toml::from_str("").unwrap();
        assert_eq!(next_step(&h, 0.0, 77.0), 0.5);
        let dt = next_step(&h, 1000.0, 87_600.0);
        assert!((dt - 1000.0 * (10f64.powf(0.02) - 1.0)).abs() < 1e-9);
        assert_eq!(next_step(&h, 76.8, 77.0), 77.0 - 76.8);
    }

    #[test]
    fn a_grain_holds_no_water_and_covers_the_surface_it_touches() {
        // A particle of r = 1 whose centre is 10.5 from the centre of a grain of R = 10: the grain
        // covers (r − x)/(2r) of its surface, x = (D² + r² − R²)/(2D) (the free-surface exact case).
        let packing = Packing {
            box_min: [0.0; 3],
            box_max: [40.0; 3],
            spheres: vec![Sphere {
                id: 0,
                center: [30.5, 20.0, 20.0],
                radius: 1.0,
            }],
            grains: None,
        };
        let mut m = Model::new(&packing, params(0.05, Curing::Sealed, 6), 1).unwrap();
        let water = m.water0;
        assert_eq!(m.omega[0][2], 1.0);
        let grain = Grain::centred([0.0; 3], [40.0; 3], 10.0);
        m.set_grain(grain).unwrap();
        assert!((water - m.water0 - 4000.0 / 3.0 * PI).abs() < 1e-9);
        assert_eq!(m.water, m.water0);
        let x = (10.5f64 * 10.5 + 1.0 - 100.0) / 21.0;
        let covered = (1.0 - x) / 2.0;
        // Tessellation order 6: RMS error of a covered fraction about 0.001 (exact-cases table).
        assert!(
            (1.0 - m.omega[0][2] - covered).abs() < 0.01,
            "{:?}",
            m.omega[0]
        );
        // The phase fractions are of the paste, box − grain.
        let row = m.row();
        assert!((row.cement + row.water - 1.0).abs() < 1e-12);
        // A grain that leaves no water is refused.
        let mut m = Model::new(&packing, params(0.05, Curing::Sealed, 1), 1).unwrap();
        assert!(
            m.set_grain(Grain::centred([0.0; 3], [40.0; 3], 24.9))
                .is_err()
        );
    }
}
