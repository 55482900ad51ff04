//! Stereology on serial sections parallel to the interface: the ITZ profiles of a packing.
//!
//! The interfaces are the two box walls normal to the section axis. Planes parallel to them are placed at
//! folded distances d_j = offset + j·h from each wall (h the spacing), j = 0, 1, … while d_j ≤ L/2 (L the
//! box length along the axis); the two planes at the same folded distance (one from each wall, one plane
//! when d_j = L/2) make one profile row. Each plane is measured in a window that keeps `side_margin` away
//! from the four other walls. Everything is computed exactly from the spheres, never from pixels (seed
//! paper, section 3.4):
//!
//! * A plane at distance δ from a sphere's centre cuts it in a circle of radius ρ = √(r² − δ²).
//! * The particle phase on a plane is the union of its circles clipped to the window. Its area and
//!   perimeter are exact: the perimeter is the sum of the circle arcs that lie inside the window and inside
//!   no other circle; the area follows from Green's theorem, A = ½∮(u dv − v du), over those arcs and the
//!   window edges covered by circles. Overlapping spheres (hydration shells, Boolean models) are therefore
//!   measured as a union, not counted twice.
//! * A_A (area fraction) is the unbiased estimator of V_V; L_A is the perimeter per unit area (µm/µm²);
//!   S_V = (4/π)·L_A (1/µm); the mean free path λ = 4(1 − V_V)/S_V (µm), estimated with A_A for V_V; the
//!   paper's "global bond capacity" is λ⁻³ (µm⁻³), written as (S_V / (4(1 − V_V)))³, which is 0 on an empty
//!   section (λ = ∞) and undefined only on a section that particles cover entirely.
//!
//! Exactly in 3-D, each row also has the slab of thickness h centred on its planes, [d − h/2, d + h/2]
//! clipped to [0, L/2], on both sides of the box (within the same window): the solid volume inside it, by
//! the sphere–slab integral V = π[r²t − t³/3] between the clipped offsets t of the slab faces from the
//! centre, and the sphere surface inside it, 2πr·Δt (a sphere's surface between two parallel planes is
//! proportional to their distance, Archimedes). A sphere that crosses the window's lateral boundary is
//! integrated over its clipped sections instead (Gauss–Legendre on pieces split where the clipping changes,
//! accurate to rounding). The slab sums count each sphere whole, so they are exact for non-overlapping
//! spheres (the packer's output) and count overlapped volume and covered surface twice where spheres
//! overlap; the section columns are exact in both cases.
//!
//! **Convex grains** (a packing with [`Packing::grains`]; grain i's world vertices are c + 2r·R(q)·v,
//! [`crate::geometry::polyhedron`]) are measured as exactly, through the same pipeline (the `Bodies` of
//! a packing: what a plane cuts out of particle i and what a slab holds of it):
//!
//! * the plane cuts a grain in a convex polygon ([`plane_section`]); its area inside the window is the
//!   polygon clipped to the window (Sutherland–Hodgman), its perimeter inside the window the sum of its
//!   edges' parts inside it (Liang–Barsky), the window's own edges not counted
//!   ([`crate::geometry::polygon`]);
//! * the slab's solid volume and surface are each grain's volume and surface inside the box slab ×
//!   window ([`box_volume_surface`]: the faces clipped to it, the volume by the divergence theorem), exact
//!   also for a grain that crosses the window's lateral boundary (no quadrature is needed: the clipped
//!   solid is again a convex polyhedron);
//! * size fractions go by the equivalent-volume diameter 2r;
//! * the point and line sampling test points against the polygons and cut the test lines at their edges
//!   (a line meets a convex polygon in one chord).
//!
//! Overlap: the grains' measures are summed, not united. The packers let two grains penetrate by at most
//! `max_overlap` times the smaller equivalent radius, so they share at most a thin lens: its section area
//! counts twice in A_A (and in the per-fraction areas), its volume twice in the slab V_V, and the parts
//! of each boundary inside the other grain count in L_A and the slab S_V. The point and line sampling
//! see the union (a point inside two grains is one hit; chords are merged). Spheres are measured as a
//! union on the sections (above), as a sum in the slabs.
//!
//! The parallel-section estimate S_V = (4/π)L_A assumes isotropy. Within about one particle radius of a
//! wall sections parallel to it are not isotropic samples (no sphere centre lies closer to the wall than
//! its radius, so a plane there cuts spheres only below their equators, never at uniformly distributed
//! heights), so (4/π)L_A differs from the true slab surface density there: for a Boolean
//! model next to a wall it is 37 % of the truth at z = 0.1 R, 63 % at 0.3 R and 100 % only from z ≈ R on
//! (docs/src/validation.md, "Boolean model next to a wall"). The ratio is reported (`surface_density_ratio`).
//! Grains near a wall are not isotropic either: they cannot pass through it, and their flat faces and
//! long axes lie along it; the guide measures the ratio on compacted cement grains
//! (docs/src/packing/shapes.md, "Sections of grains").
//!
//! Experimental sampling is simulated on the same planes: a square grid of points (point fraction P_P) and
//! test lines along both in-plane axes (intercept density P_L, boundary crossings per µm of line; lineal
//! fraction L_L), each placed with a uniformly random offset per plane drawn from the seed (so the
//! estimators are unbiased); S_V = 2·P_L and λ = 2(1 − P_P)/P_L.
//!
//! The bulk is the rows at distances ≥ `bulk_from` (default L/4: the central half of the box along the
//! axis); bulk values pool those rows (sums of areas, perimeters, volumes, then the same formulas), and the
//! `*_norm` quantities are row value / bulk value. The ITZ thickness of a quantity is the smallest row
//! distance from which on the normalised profile (pooled over a moving window of `itz_smoothing` µm) stays
//! within ±tolerance of 1 all the way to the bulk region.
//!
//! Work is O(N + number of particle–plane cuts): particles are bucketed by the slabs that their extent
//! along the axis crosses (a sphere's diameter, a grain's vertices' span); rows run in parallel and each
//! sums in particle order, so results do not depend on the thread count. Lengths in µm.

use std::f64::consts::PI;
use std::sync::OnceLock;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use serde::Serialize;

use crate::base::error::{Error, Result};
use crate::geometry::grid::CellGrid;
use crate::geometry::interface::Walls;
use crate::geometry::packing::{Grains, Packing};
use crate::geometry::polygon;
use crate::geometry::polyhedron::{box_volume_surface, plane_section};

/// Resolved settings of a sectioning (every default filled in).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// The axis normal to the interfaces: 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// Distance between successive sections, h (µm).
    pub spacing_um: f64,
    /// Folded distance of the first section from the walls, in [0, h) (µm).
    pub offset_um: f64,
    /// Distance kept from the four walls parallel to the axis (µm).
    pub side_margin_um: f64,
    /// Rows at folded distances ≥ this are the bulk (µm).
    pub bulk_from_um: f64,
    /// Size-fraction edges (diameters, µm, increasing); fraction k holds d_k ≤ d < d_{k+1}, the last one
    /// including its upper edge.
    pub fractions_um: Vec<f64>,
    /// Points per side of the square point-counting grid on each plane.
    pub points_per_side: usize,
    /// Test lines per in-plane direction on each plane.
    pub lines_per_direction: usize,
    /// Seed of the random grid offsets.
    pub seed: u64,
}

impl Settings {
    /// Checks the settings against the packing; on failure returns the scene key at fault and why.
    pub fn check(&self, packing: &Packing) -> std::result::Result<(), (&'static str, String)> {
        if self.axis > 2 {
            return Err(("sections.axis", "must be x, y or z".into()));
        }
        let frame = Frame::new(packing, self.axis, self.side_margin_um);
        if !(self.spacing_um.is_finite() && self.spacing_um > 0.0) {
            return Err(("sections.spacing_um", "must be a finite number > 0".into()));
        }
        if !(self.offset_um >= 0.0 && self.offset_um < self.spacing_um) {
            return Err((
                "sections.offset_um",
                format!(
                    "must lie in [0, spacing_um = {}), got {}",
                    self.spacing_um, self.offset_um
                ),
            ));
        }
        if self.offset_um > frame.walls.half {
            return Err((
                "sections.offset_um",
                format!(
                    "the first section must lie within half the box length ({} µm)",
                    frame.walls.half
                ),
            ));
        }
        if !(self.side_margin_um >= 0.0 && frame.width > 0.0 && frame.height > 0.0) {
            return Err((
                "sections.side_margin_um",
                format!(
                    "must be ≥ 0 and leave a window: the box is {:.3} × {:.3} µm across the axis, got {}",
                    frame.width + 2.0 * self.side_margin_um,
                    frame.height + 2.0 * self.side_margin_um,
                    self.side_margin_um
                ),
            ));
        }
        let last = self.offset_um + (frame.rows(self) - 1) as f64 * self.spacing_um;
        if !(self.bulk_from_um >= 0.0 && self.bulk_from_um <= last) {
            return Err((
                "sections.bulk_from_um",
                format!(
                    "must lie in [0, {last}] (the last section's distance), got {}",
                    self.bulk_from_um
                ),
            ));
        }
        let e = &self.fractions_um;
        if e.len() < 2
            || e.iter().any(|d| !(d.is_finite() && *d > 0.0))
            || e.windows(2).any(|w| w[1] < w[0])
        {
            return Err((
                "sections.fractions_um",
                "needs at least two finite diameters > 0, in increasing order".into(),
            ));
        }
        if self.points_per_side == 0 {
            return Err(("sections.points_per_side", "must be at least 1".into()));
        }
        if self.lines_per_direction == 0 {
            return Err(("sections.lines_per_direction", "must be at least 1".into()));
        }
        Ok(())
    }

    /// Size-fraction bounds (d_lo, d_hi), µm.
    pub fn fraction_bounds(&self) -> Vec<(f64, f64)> {
        self.fractions_um.windows(2).map(|w| (w[0], w[1])).collect()
    }
}

/// Doubling size-fraction edges d_min·2^k up to d_max (the seed's Fig. 3 steps the size by a factor 2).
pub fn doubling_fractions(d_min: f64, d_max: f64) -> Vec<f64> {
    let mut edges = vec![d_min];
    let mut d = d_min * 2.0;
    while d < d_max * (1.0 - 1e-9) {
        edges.push(d);
        d *= 2.0;
    }
    edges.push(d_max);
    edges
}

/// Where the sections are: the axis, the walls and the measuring window (µm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub axis: usize,
    /// The in-plane axes (u, v), in cyclic order after the axis.
    pub p: usize,
    pub q: usize,
    /// The interface: the two walls along the axis.
    pub walls: Walls,
    /// The window's lower corner (u0, v0) and size.
    pub u0: f64,
    pub v0: f64,
    pub width: f64,
    pub height: f64,
}

impl Frame {
    pub fn new(packing: &Packing, axis: usize, margin: f64) -> Frame {
        let (p, q) = ((axis + 1) % 3, (axis + 2) % 3);
        Frame {
            axis,
            p,
            q,
            walls: Walls::of(packing, axis),
            u0: packing.box_min[p] + margin,
            v0: packing.box_min[q] + margin,
            width: packing.box_max[p] - packing.box_min[p] - 2.0 * margin,
            height: packing.box_max[q] - packing.box_min[q] - 2.0 * margin,
        }
    }

    /// Number of rows: d_j = offset + j·h ≤ L/2.
    fn rows(&self, s: &Settings) -> usize {
        ((self.walls.half - s.offset_um) / s.spacing_um * (1.0 + 1e-12) + 1e-9)
            .floor()
            .max(-1.0) as usize
            + 1
    }

    /// The window area (µm²).
    pub fn window_area(&self) -> f64 {
        self.width * self.height
    }
}

/// Additive measurements of one row (or of several pooled rows). Areas µm², lengths µm, volumes µm³.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SectionRow {
    /// Folded distance to the nearest interface (µm).
    pub distance_um: f64,
    /// Planes measured (1 or 2 for a row).
    pub planes: u32,
    /// Circles (particle sections) meeting the window.
    pub particle_sections: u64,
    pub window_area_um2: f64,
    /// Area of the union of the circles inside the window.
    pub area_um2: f64,
    /// Perimeter of that union inside the window.
    pub perimeter_um: f64,
    /// The slab (folded distances) around the row.
    pub slab_from_um: f64,
    pub slab_to_um: f64,
    /// Volume of the slab (both sides of the box) inside the window.
    pub slab_volume_um3: f64,
    /// Sphere volume inside it.
    pub slab_solid_um3: f64,
    /// Sphere surface inside it.
    pub slab_surface_um2: f64,
    /// Point counting: points and hits.
    pub points: u64,
    pub point_hits: u64,
    /// Line intercepts: total test line length, boundary crossings, covered length.
    pub line_length_um: f64,
    pub intercepts: u64,
    pub line_covered_um: f64,
    /// Per size fraction: (particle sections, union area of that fraction alone, slab solid volume).
    pub fractions: Vec<FractionRow>,
}

/// One size fraction's share of a row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FractionRow {
    pub particle_sections: u64,
    pub area_um2: f64,
    pub slab_solid_um3: f64,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (b > 0.0).then(|| a / b)
}

/// λ = 4(1 − V_V)/S_V; None when S_V = 0 (an empty section, λ = ∞, or a fully covered one).
pub fn mean_free_path(vv: f64, sv: f64) -> Option<f64> {
    (sv > 0.0).then(|| 4.0 * (1.0 - vv).max(0.0) / sv)
}

/// Bond capacity λ⁻³ = (S_V / (4(1 − V_V)))³ (µm⁻³): 0 when nothing is cut; None when V_V = 1.
pub fn bond_capacity(vv: f64, sv: f64) -> Option<f64> {
    (vv < 1.0).then(|| (sv / (4.0 * (1.0 - vv))).powi(3))
}

impl SectionRow {
    /// A_A.
    pub fn area_fraction(&self) -> Option<f64> {
        ratio(self.area_um2, self.window_area_um2)
    }
    /// L_A (µm/µm²).
    pub fn perimeter_density(&self) -> Option<f64> {
        ratio(self.perimeter_um, self.window_area_um2)
    }
    /// S_V = (4/π) L_A (1/µm).
    pub fn surface_density(&self) -> Option<f64> {
        self.perimeter_density().map(|l| 4.0 / PI * l)
    }
    /// λ from A_A and (4/π) L_A (µm).
    pub fn mean_free_path(&self) -> Option<f64> {
        mean_free_path(self.area_fraction()?, self.surface_density()?)
    }
    /// λ⁻³ from the section (µm⁻³).
    pub fn bond_capacity(&self) -> Option<f64> {
        bond_capacity(self.area_fraction()?, self.surface_density()?)
    }
    pub fn slab_volume_fraction(&self) -> Option<f64> {
        ratio(self.slab_solid_um3, self.slab_volume_um3)
    }
    /// True S_V of the slab (1/µm).
    pub fn slab_surface_density(&self) -> Option<f64> {
        ratio(self.slab_surface_um2, self.slab_volume_um3)
    }
    pub fn slab_mean_free_path(&self) -> Option<f64> {
        mean_free_path(self.slab_volume_fraction()?, self.slab_surface_density()?)
    }
    /// (4/π) L_A over the slab's true S_V: 1 where parallel sections are unbiased.
    pub fn surface_density_ratio(&self) -> Option<f64> {
        ratio(self.surface_density()?, self.slab_surface_density()?)
    }
    pub fn point_fraction(&self) -> Option<f64> {
        ratio(self.point_hits as f64, self.points as f64)
    }
    /// P_L, boundary crossings per µm of test line.
    pub fn intercept_density(&self) -> Option<f64> {
        ratio(self.intercepts as f64, self.line_length_um)
    }
    pub fn lineal_fraction(&self) -> Option<f64> {
        ratio(self.line_covered_um, self.line_length_um)
    }
    /// λ = 2(1 − P_P)/P_L from the sampled estimates.
    pub fn mean_free_path_sampled(&self) -> Option<f64> {
        mean_free_path(self.point_fraction()?, 2.0 * self.intercept_density()?)
    }
    /// Area fraction of size fraction k alone.
    pub fn fraction_area(&self, k: usize) -> Option<f64> {
        ratio(self.fractions.get(k)?.area_um2, self.window_area_um2)
    }
    pub fn fraction_slab_volume(&self, k: usize) -> Option<f64> {
        ratio(self.fractions.get(k)?.slab_solid_um3, self.slab_volume_um3)
    }

    /// Adds another row's measurements (pooling; the distance and slab bounds are kept).
    pub fn add(&mut self, o: &SectionRow) {
        self.planes += o.planes;
        self.particle_sections += o.particle_sections;
        self.window_area_um2 += o.window_area_um2;
        self.area_um2 += o.area_um2;
        self.perimeter_um += o.perimeter_um;
        self.slab_volume_um3 += o.slab_volume_um3;
        self.slab_solid_um3 += o.slab_solid_um3;
        self.slab_surface_um2 += o.slab_surface_um2;
        self.points += o.points;
        self.point_hits += o.point_hits;
        self.line_length_um += o.line_length_um;
        self.intercepts += o.intercepts;
        self.line_covered_um += o.line_covered_um;
        if self.fractions.len() < o.fractions.len() {
            self.fractions
                .resize(o.fractions.len(), FractionRow::default());
        }
        for (a, b) in self.fractions.iter_mut().zip(&o.fractions) {
            a.particle_sections += b.particle_sections;
            a.area_um2 += b.area_um2;
            a.slab_solid_um3 += b.slab_solid_um3;
        }
    }
}

/// A profile quantity: how it is named in the output files and computed from a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    AreaFraction,
    PerimeterDensity,
    SurfaceDensity,
    MeanFreePath,
    BondCapacity,
    SlabVolumeFraction,
    SlabSurfaceDensity,
    SlabMeanFreePath,
    /// Area fraction of size fraction k alone.
    Fraction(usize),
}

impl Quantity {
    /// The section and slab quantities (not the per-fraction ones).
    pub const MAIN: [Quantity; 8] = [
        Quantity::AreaFraction,
        Quantity::PerimeterDensity,
        Quantity::SurfaceDensity,
        Quantity::MeanFreePath,
        Quantity::BondCapacity,
        Quantity::SlabVolumeFraction,
        Quantity::SlabSurfaceDensity,
        Quantity::SlabMeanFreePath,
    ];

    /// Column name in profile.csv (for a fraction: `fraction_<lo>-<hi>um`).
    pub fn name(self, fractions: &[(f64, f64)]) -> String {
        match self {
            Quantity::AreaFraction => "area_fraction".into(),
            Quantity::PerimeterDensity => "perimeter_density".into(),
            Quantity::SurfaceDensity => "surface_density".into(),
            Quantity::MeanFreePath => "mean_free_path_um".into(),
            Quantity::BondCapacity => "bond_capacity".into(),
            Quantity::SlabVolumeFraction => "slab_volume_fraction".into(),
            Quantity::SlabSurfaceDensity => "slab_surface_density".into(),
            Quantity::SlabMeanFreePath => "slab_mean_free_path_um".into(),
            Quantity::Fraction(k) => {
                let (a, b) = fractions.get(k).copied().unwrap_or((f64::NAN, f64::NAN));
                format!("fraction_{a}-{b}um")
            }
        }
    }

    /// Name of the normalised column: the column's name with `_norm` appended (the ratio itself is
    /// dimensionless: `mean_free_path_um_norm` is λ / bulk λ).
    pub fn norm_name(self, fractions: &[(f64, f64)]) -> String {
        format!("{}_norm", self.name(fractions))
    }

    pub fn of(self, row: &SectionRow) -> Option<f64> {
        match self {
            Quantity::AreaFraction => row.area_fraction(),
            Quantity::PerimeterDensity => row.perimeter_density(),
            Quantity::SurfaceDensity => row.surface_density(),
            Quantity::MeanFreePath => row.mean_free_path(),
            Quantity::BondCapacity => row.bond_capacity(),
            Quantity::SlabVolumeFraction => row.slab_volume_fraction(),
            Quantity::SlabSurfaceDensity => row.slab_surface_density(),
            Quantity::SlabMeanFreePath => row.slab_mean_free_path(),
            Quantity::Fraction(k) => row.fraction_area(k),
        }
    }
}

/// The result of sectioning a packing.
#[derive(Debug, Clone)]
pub struct Profile {
    pub settings: Settings,
    pub frame: Frame,
    /// Size-fraction bounds (d_lo, d_hi), µm.
    pub fractions: Vec<(f64, f64)>,
    pub rows: Vec<SectionRow>,
    /// The bulk rows pooled.
    pub bulk: SectionRow,
    /// How many rows the bulk pools.
    pub bulk_rows: usize,
}

/// One quantity of [`BulkHomogeneity`]: its mean over the outer and the inner half of the bulk region.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BulkHalves {
    pub quantity: &'static str,
    /// Mean over the rows nearer the interface (bulk_from ≤ d < split).
    pub outer: f64,
    /// Mean over the rows nearer the box centre (split ≤ d ≤ L/2).
    pub inner: f64,
    /// (inner − outer) / mean of both.
    pub relative_difference: f64,
    /// Standard error of inner − outer under a homogeneous bulk ([`difference_of_means`]): each half's
    /// rows are a correlated series, worth n_eff = width / ℓ independent samples, its variance corrected
    /// for the bias of a short correlated series. None when a half is no wider than ℓ (n_eff ≤ 1: its
    /// own rows cannot tell its noise).
    pub standard_error: Option<f64>,
    /// The correlation length ℓ used, µm ([`bulk_correlation_lengths`]).
    pub correlation_length_um: f64,
    /// n_eff of the narrower half, width / ℓ.
    pub independent_samples: f64,
    /// |inner − outer| exceeds both `tolerance` × the mean and twice the standard error.
    pub differs: bool,
}

/// Whether the bulk region of a profile is a bulk: its rows split at the middle of [bulk_from, L/2], and
/// the slab volume fraction V_V and the surface density S_V of the two halves compared.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BulkHomogeneity {
    /// Where the halves meet, µm from the interface.
    pub split_um: f64,
    pub quantities: Vec<BulkHalves>,
    /// "homogeneous" or "not homogeneous" (some quantity differs), "too few rows" (fewer than two rows
    /// in a half), or "too narrow" (no half wider than the correlation length: no standard error).
    pub verdict: &'static str,
}

/// The quantities [`bulk_homogeneity`] compares, in order.
pub const BULK_QUANTITIES: [&str; 2] = ["slab_volume_fraction", "surface_density"];

/// The correlation lengths ℓ of the bulk rows' V_V and S_V, µm: the mean diameter weighted as each
/// quantity weighs the particles, by volume for V_V (Σd⁴/Σd³) and by surface for S_V (the Sauter diameter
/// Σd³/Σd²), over which neighbouring sections see the same particles ([0, 0] when there are none). For
/// spheres placed independently (a Boolean model) the integrated autocorrelation of thin-slab V_V along
/// the axis is (5/6)·Σd⁶/Σd⁵ and that of section S_V (3π²/32)·Σd⁴/Σd³ (each sphere's profile squared and
/// integrated); a dense packing's exclusion makes the covariance negative beyond about a mean diameter
/// and shortens both. Measured on PCA packings compacted to w/c 0.30 at 10⁵ particles (the guide, "Is the
/// bulk a bulk?"): 14.0 and 9.6 µm from the autocorrelation of central-cube slabs (Geyer's initial
/// positive sequence, biased low by the series' own mean), against Σd⁴/Σd³ = 18.9 and Σd³/Σd² = 10.8 µm;
/// with these the standard errors match the scatter over replicates.
pub fn bulk_correlation_lengths(diameters: impl Iterator<Item = f64>) -> [f64; 2] {
    let (m2, m3, m4) = diameters.fold((0.0, 0.0, 0.0), |(a, b, c), d| {
        (a + d * d, b + d.powi(3), c + d.powi(4))
    });
    if m2 > 0.0 {
        [m4 / m3, m3 / m2]
    } else {
        [0.0; 2]
    }
}

/// The variance of the mean of `v`, a stationary series worth `n_eff` independent samples (n_eff =
/// width / ℓ, ℓ the integrated correlation length, at most the number of rows n): σ²/n_eff, with σ²
/// estimated from the sample variance s² corrected for its bias, E[s²] = σ²·(n − n/n_eff)/(n − 1)
/// (Bayley & Hammersley 1946, J. R. Stat. Soc. Suppl. 8, 184): s²·(n − 1)/(n·(n_eff − 1)). None when
/// n_eff ≤ 1 (the series is no longer than its correlation: its scatter says nothing of its mean's).
pub fn variance_of_mean(v: &[f64], n_eff: f64) -> Option<f64> {
    let n = v.len() as f64;
    let n_eff = n_eff.min(n);
    if v.len() < 2 || n_eff <= 1.0 {
        return None;
    }
    let mean = v.iter().sum::<f64>() / n;
    let s2 = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    Some(s2 * (n - 1.0) / (n * (n_eff - 1.0)))
}

/// inner − outer of the means of two series and its standard error ([`variance_of_mean`] of each, the
/// halves taken as independent), with `n_eff` the independent samples of each half.
pub fn difference_of_means(outer: &[f64], inner: &[f64], n_eff: [f64; 2]) -> (f64, Option<f64>) {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let se = variance_of_mean(outer, n_eff[0])
        .zip(variance_of_mean(inner, n_eff[1]))
        .map(|(a, b)| (a + b).sqrt());
    (mean(inner) - mean(outer), se)
}

/// [`BulkHomogeneity`] of `profile`, with `tolerance` the relative difference that counts (the ITZ
/// tolerance) and `ell` the correlation lengths of the rows for V_V and S_V, µm
/// ([`bulk_correlation_lengths`]).
pub fn bulk_homogeneity(profile: &Profile, tolerance: f64, ell: [f64; 2]) -> BulkHomogeneity {
    let from = profile.settings.bulk_from_um;
    let half = profile.frame.walls.half;
    let split = 0.5 * (from + half);
    let rows: Vec<&SectionRow> = profile
        .rows
        .iter()
        .filter(|r| r.distance_um >= from * (1.0 - 1e-12))
        .collect();
    let (outer, inner): (Vec<&SectionRow>, Vec<&SectionRow>) =
        rows.iter().partition(|r| r.distance_um < split);
    let mut quantities = Vec::new();
    let enough = outer.len() >= 2 && inner.len() >= 2;
    if enough {
        type Measure = fn(&SectionRow) -> Option<f64>;
        let measures: [Measure; 2] = [
            SectionRow::slab_volume_fraction,
            SectionRow::surface_density,
        ];
        let widths = [split - from, half - split];
        let mean_of = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        for ((name, f), ell) in BULK_QUANTITIES.into_iter().zip(measures).zip(ell) {
            let n_eff = |w: f64| w / ell.max(f64::MIN_POSITIVE);
            let o: Vec<f64> = outer.iter().filter_map(|r| f(r)).collect();
            let i: Vec<f64> = inner.iter().filter_map(|r| f(r)).collect();
            if o.len() < 2 || i.len() < 2 {
                continue;
            }
            let (diff, se) = difference_of_means(&o, &i, widths.map(n_eff));
            let (mo, mi) = (mean_of(&o), mean_of(&i));
            let mean = 0.5 * (mo + mi);
            quantities.push(BulkHalves {
                quantity: name,
                outer: mo,
                inner: mi,
                relative_difference: if mean != 0.0 { diff / mean } else { 0.0 },
                standard_error: se,
                correlation_length_um: ell,
                independent_samples: n_eff(widths[0].min(widths[1])),
                differs: se
                    .is_some_and(|se| diff.abs() > tolerance * mean.abs() && diff.abs() > 2.0 * se),
            });
        }
    }
    let verdict = if !enough || quantities.is_empty() {
        "too few rows"
    } else if quantities.iter().any(|q| q.differs) {
        "not homogeneous"
    } else if quantities.iter().all(|q| q.standard_error.is_none()) {
        "too narrow"
    } else {
        "homogeneous"
    };
    BulkHomogeneity {
        split_um: split,
        quantities,
        verdict,
    }
}

/// The ITZ thickness of one quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct ItzThickness {
    pub quantity: String,
    /// None when the normalised profile does not settle within the box.
    pub thickness_um: Option<f64>,
    pub bulk_value: Option<f64>,
}

impl Profile {
    /// Value / bulk value of `q` in `row`.
    pub fn normalised(&self, q: Quantity, row: &SectionRow) -> Option<f64> {
        let b = q.of(&self.bulk)?;
        (b != 0.0).then_some(q.of(row)? / b)
    }

    /// Rows pooled over a moving window centred on each row, |d_k − d_j| ≤ min(width/2, d_j, L/2 − d_j)
    /// (narrowed near the wall and the box centre so that it stays symmetric, hence unbiased for a linear
    /// profile), keeping each row's distance.
    pub fn smoothed(&self, width: f64) -> Vec<SectionRow> {
        let rows = &self.rows;
        let distances: Vec<f64> = rows.iter().map(|r| r.distance_um).collect();
        pooling_windows(&distances, width, self.frame.walls.half)
            .into_iter()
            .zip(rows)
            .map(|(window, r)| {
                let mut s = SectionRow {
                    distance_um: r.distance_um,
                    slab_from_um: r.slab_from_um,
                    slab_to_um: r.slab_to_um,
                    ..SectionRow::default()
                };
                for o in window {
                    s.add(&rows[o]);
                }
                s
            })
            .collect()
    }

    /// The quantities whose ITZ thickness is reported: the main ones but perimeter density (its
    /// normalised profile equals that of the surface density), then each size fraction.
    pub fn itz_quantities(&self) -> Vec<Quantity> {
        Quantity::MAIN
            .into_iter()
            .filter(|q| *q != Quantity::PerimeterDensity)
            .chain((0..self.fractions.len()).map(Quantity::Fraction))
            .collect()
    }

    /// ITZ thickness of each of [`Profile::itz_quantities`]: the smallest row distance from which on the
    /// normalised profile, pooled over `smoothing_um` ([`Profile::smoothed`]), stays within ±`tolerance`
    /// of 1 up to the bulk region (None: it does not, the ITZ reaches into the bulk region); last a
    /// `size_grading` row, the largest of the size fractions' thicknesses (None if any is None).
    pub fn itz(&self, tolerance: f64, smoothing_um: f64) -> Vec<ItzThickness> {
        let mut rows = self.smoothed(smoothing_um);
        // Only the rows short of the bulk region decide (the bulk is the reference, its scatter is noise).
        let near = rows
            .iter()
            .filter(|r| r.distance_um < self.settings.bulk_from_um)
            .count();
        rows.truncate(near.max(1));
        let distances: Vec<f64> = rows.iter().map(|r| r.distance_um).collect();
        let mut out: Vec<ItzThickness> = self
            .itz_quantities()
            .into_iter()
            .map(|q| {
                let norm: Vec<Option<f64>> = rows.iter().map(|r| self.normalised(q, r)).collect();
                ItzThickness {
                    quantity: q.name(&self.fractions),
                    thickness_um: settling_distance(&distances, &norm, tolerance),
                    bulk_value: q.of(&self.bulk),
                }
            })
            .collect();
        let fractions: Vec<Option<f64>> = out
            .iter()
            .filter(|t| t.quantity.starts_with("fraction_"))
            .map(|t| t.thickness_um)
            .collect();
        if !fractions.is_empty() {
            out.push(ItzThickness {
                quantity: "size_grading".into(),
                thickness_um: fractions
                    .iter()
                    .try_fold(0.0f64, |m, t| t.map(|t| m.max(t))),
                bulk_value: None,
            });
        }
        out
    }
}

/// The quantities whose peak over the bulk [`Profile::peaks`] reports: those the seed plots against the
/// distance (V_V, S_V and λ⁻³, Figs. 4–9; the slab V_V and S_V as their exact 3-D counterparts), not the
/// mean free path, which only grows towards the wall.
const PEAK_QUANTITIES: [Quantity; 5] = [
    Quantity::AreaFraction,
    Quantity::SurfaceDensity,
    Quantity::BondCapacity,
    Quantity::SlabVolumeFraction,
    Quantity::SlabSurfaceDensity,
];

/// The largest normalised value of a quantity short of the bulk region, and where it is.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ItzPeak {
    pub quantity: String,
    /// Distance of the peak from the interface, µm (None: no row short of the bulk has a value).
    pub distance_um: Option<f64>,
    /// The pooled value there over the bulk value.
    pub value_norm: Option<f64>,
    /// The largest |v − 1| of the same pooled, normalised profile among the bulk region's rows: how far
    /// the bulk itself strays from its own mean at this smoothing (None: no bulk row has a value).
    pub bulk_excursion: Option<f64>,
    /// Whether the peak rises above 1 by more than [`ItzPeak::bulk_excursion`]: a peak no higher than the
    /// bulk's own scatter cannot be told from noise (None when either is missing).
    pub above_bulk_noise: Option<bool>,
}

impl Profile {
    /// The peak of each of [`PEAK_QUANTITIES`] and of each size fraction's area fraction (the seed's
    /// Fig. 3: the finer the fraction, the nearer the interface its peak): the largest normalised value
    /// of the profile pooled over `smoothing_um` ([`Profile::smoothed`]) among the rows short of the bulk
    /// region, the nearest such row on a tie. The seed reads its overshoot this way: λ⁻³ of PCC at
    /// w/c 0.2 peaks at 2.25 × bulk near 2.5 µm (Fig. 9). A profile that only rises towards the bulk
    /// peaks at its last row short of it: the peak is then no overshoot but the row next to the bulk.
    /// Each peak is set beside the bulk's own scatter, the largest |v − 1| of the same pooled profile in
    /// the bulk region: a peak that does not rise above it is noise of the box, not an ITZ overshoot.
    pub fn peaks(&self, smoothing_um: f64) -> Vec<ItzPeak> {
        let rows = self.smoothed(smoothing_um);
        let (near, bulk): (Vec<&SectionRow>, Vec<&SectionRow>) = rows
            .iter()
            .partition(|r| r.distance_um < self.settings.bulk_from_um);
        PEAK_QUANTITIES
            .into_iter()
            .chain((0..self.fractions.len()).map(Quantity::Fraction))
            .map(|q| {
                let best = near
                    .iter()
                    .filter_map(|r| Some((r.distance_um, self.normalised(q, r)?)))
                    .filter(|(_, v)| v.is_finite())
                    .fold(None, |best: Option<(f64, f64)>, (d, v)| match best {
                        Some((_, b)) if b >= v => best,
                        _ => Some((d, v)),
                    });
                let bulk_excursion = bulk
                    .iter()
                    .filter_map(|r| self.normalised(q, r))
                    .filter(|v| v.is_finite())
                    .map(|v| (v - 1.0).abs())
                    .reduce(f64::max);
                let value_norm = best.map(|b| b.1);
                ItzPeak {
                    quantity: q.name(&self.fractions),
                    distance_um: best.map(|b| b.0),
                    value_norm,
                    bulk_excursion,
                    above_bulk_noise: value_norm.zip(bulk_excursion).map(|(v, e)| v - 1.0 > e),
                }
            })
            .collect()
    }
}

/// The smallest distance d_j from which on every normalised value is defined and within ±tolerance of 1;
/// None when the last one is not.
pub fn settling_distance(
    distances: &[f64],
    normalised: &[Option<f64>],
    tolerance: f64,
) -> Option<f64> {
    let mut first = None;
    for (d, v) in distances.iter().zip(normalised).rev() {
        match v {
            Some(v) if (v - 1.0).abs() <= tolerance => first = Some(*d),
            _ => break,
        }
    }
    first
}

/// Sections a packing: every row's exact section, slab and sampled measurements, and the bulk.
/// The moving window of [`Profile::smoothed`]: for each distance d_j (increasing, folded, at most `half`),
/// the indices k of the distances with |d_k − d_j| ≤ min(width/2, d_j, half − d_j), so the window stays
/// symmetric and never reaches past the interface or the box centre.
pub fn pooling_windows(distances: &[f64], width: f64, half: f64) -> Vec<Vec<usize>> {
    distances
        .iter()
        .map(|&d| {
            let reach = (0.5 * width.max(0.0)).min(d).min(half - d).max(0.0) * (1.0 + 1e-12);
            (0..distances.len())
                .filter(|&k| (distances[k] - d).abs() <= reach)
                .collect()
        })
        .collect()
}

pub fn analyse(packing: &Packing, settings: &Settings) -> Result<Profile> {
    settings
        .check(packing)
        .map_err(|(key, message)| Error::Run {
            stage: "sections",
            message: format!("{key}: {message}"),
        })?;
    let frame = Frame::new(packing, settings.axis, settings.side_margin_um);
    Ok(match &packing.grains {
        None => profile(&Spheres::new(packing, &frame, settings), frame, settings),
        Some(grains) => profile(
            &GrainBodies::new(packing, grains, &frame, settings),
            frame,
            settings,
        ),
    })
}

/// The profile of the particles `data` (spheres or grains) on the planes and slabs of `settings`.
fn profile<B: Bodies>(data: &B, frame: Frame, settings: &Settings) -> Profile {
    let n_rows = frame.rows(settings);
    let h = settings.spacing_um;
    // Bucket the spheres by the slabs they meet: unit 2j + side (side 0: first wall, 1: second wall).
    let slab = |j: usize| {
        let d = settings.offset_um + j as f64 * h;
        (
            d,
            (d - 0.5 * h).max(0.0),
            (d + 0.5 * h).min(frame.walls.half),
        )
    };
    let span = |z1: f64, z2: f64| -> Option<(usize, usize)> {
        // Rows whose slab [d − h/2, d + h/2] meets the folded interval [z1, z2].
        let z2 = z2.min(frame.walls.half);
        if z2 < 0.0 || z1 > z2 {
            return None;
        }
        let a = ((z1 - settings.offset_um - 0.5 * h) / h).floor().max(0.0) as usize;
        let b =
            (((z2 - settings.offset_um + 0.5 * h) / h).ceil().max(0.0) as usize).min(n_rows - 1);
        (a <= b).then_some((a, b))
    };
    let mut counts = vec![0u32; 2 * n_rows + 1];
    let mut spans = Vec::with_capacity(data.count());
    for i in 0..data.count() {
        let (x, r) = data.reach(i);
        let s = frame.walls.spans(x, r).map(|(z1, z2)| span(z1, z2));
        for (side, sp) in s.iter().enumerate() {
            if let Some((a, b)) = sp {
                for j in *a..=*b {
                    counts[2 * j + side + 1] += 1;
                }
            }
        }
        spans.push(s);
    }
    for k in 1..counts.len() {
        counts[k] += counts[k - 1];
    }
    let mut members = vec![0u32; counts[2 * n_rows] as usize];
    let mut fill = counts.clone();
    for (i, s) in spans.iter().enumerate() {
        for (side, sp) in s.iter().enumerate() {
            if let Some((a, b)) = sp {
                for j in *a..=*b {
                    members[fill[2 * j + side] as usize] = i as u32;
                    fill[2 * j + side] += 1;
                }
            }
        }
    }
    let fractions = settings.fraction_bounds();
    let rows: Vec<SectionRow> = (0..n_rows)
        .into_par_iter()
        .map(|j| {
            let (d, a, b) = slab(j);
            let mut row = SectionRow {
                distance_um: d,
                slab_from_um: a,
                slab_to_um: b,
                fractions: vec![FractionRow::default(); fractions.len()],
                ..SectionRow::default()
            };
            for side in 0..2 {
                let unit =
                    &members[counts[2 * j + side] as usize..counts[2 * j + side + 1] as usize];
                let plane = frame.walls.plane(side, d);
                let (za, zb) = frame.walls.slab(side, a, b);
                row.slab_volume_um3 += frame.window_area() * (zb - za).max(0.0);
                data.slab(unit, za, zb, &frame, &mut row);
                if side == 0 || !frame.walls.single_plane(d) {
                    let plane_index = (2 * j + side) as u64;
                    row.planes += 1;
                    row.window_area_um2 += frame.window_area();
                    let cuts = data.plane(unit, plane, &frame, &mut row);
                    sample(&cuts, plane_index, &frame, settings, &mut row);
                }
            }
            row
        })
        .collect();
    let mut bulk = SectionRow {
        fractions: vec![FractionRow::default(); fractions.len()],
        ..SectionRow::default()
    };
    let mut bulk_rows = 0;
    for r in rows
        .iter()
        .filter(|r| r.distance_um >= settings.bulk_from_um * (1.0 - 1e-12))
    {
        bulk.add(r);
        bulk_rows += 1;
    }
    bulk.distance_um = settings.bulk_from_um;
    Profile {
        settings: settings.clone(),
        frame,
        fractions,
        rows,
        bulk,
        bulk_rows,
    }
}

/// The particles of a packing as the sections see them, one impl for spheres and one for convex grains,
/// so that the bucketing, the rows, the slabs' window volume and the sampling are one pipeline.
trait Bodies: Sync {
    /// What a plane cuts out of one particle (a circle, a polygon).
    type Cut: Chords;
    fn count(&self) -> usize;
    /// The centre and half-extent of particle i along the axis (which slabs it can meet).
    fn reach(&self, i: usize) -> (f64, f64);
    /// Adds the solid volume and surface of the particles in `unit` inside the slab [za, zb] (along the
    /// axis) and the window to `row` (total and per fraction).
    fn slab(&self, unit: &[u32], za: f64, zb: f64, f: &Frame, row: &mut SectionRow);
    /// Adds the exact section measurements of the particles in `unit` on the plane at `pos` (sections,
    /// area and perimeter inside the window, total and per fraction) to `row`; returns the cuts that meet
    /// the window, for the point and line sampling.
    fn plane(&self, unit: &[u32], pos: f64, f: &Frame, row: &mut SectionRow) -> Vec<Self::Cut>;
}

/// A particle's section on a plane, for the point and line sampling, in window coordinates (u, v).
/// Direction 0 is the test lines of constant v (running along u), direction 1 those of constant u.
trait Chords {
    /// The centre and half-width of the section's extent across the lines of direction `dir` (in v for
    /// dir 0, in u for dir 1).
    fn extent(&self, dir: usize) -> (f64, f64);
    /// The section's chord on the line of direction `dir` at coordinate `t` (v = t for dir 0, u = t for
    /// dir 1): its centre and half-length along the line, None when the line misses it.
    fn chord(&self, dir: usize, t: f64) -> Option<(f64, f64)>;
}

impl Chords for Circle {
    fn extent(&self, dir: usize) -> (f64, f64) {
        if dir == 0 {
            (self.v, self.rho)
        } else {
            (self.u, self.rho)
        }
    }
    fn chord(&self, dir: usize, t: f64) -> Option<(f64, f64)> {
        let (across, along) = if dir == 0 {
            (self.v, self.u)
        } else {
            (self.u, self.v)
        };
        let d = t - across;
        let hc2 = self.rho * self.rho - d * d;
        (hc2 > 0.0).then(|| (along, hc2.sqrt()))
    }
}

/// A convex polygon (a grain's section) in window coordinates, with its bounding box.
#[derive(Debug, Clone)]
struct Polygon {
    corners: Vec<[f64; 2]>,
    lo: [f64; 2],
    hi: [f64; 2],
}

impl Polygon {
    fn new(corners: Vec<[f64; 2]>) -> Polygon {
        let (lo, hi) = polygon::bounds(&corners);
        Polygon { corners, lo, hi }
    }
}

impl Chords for Polygon {
    fn extent(&self, dir: usize) -> (f64, f64) {
        let k = 1 - dir;
        (
            0.5 * (self.lo[k] + self.hi[k]),
            0.5 * (self.hi[k] - self.lo[k]),
        )
    }
    fn chord(&self, dir: usize, t: f64) -> Option<(f64, f64)> {
        polygon::chord(&self.corners, dir, t).map(|(a, b)| (0.5 * (a + b), 0.5 * (b - a)))
    }
}

/// Size fraction of each particle by its (equivalent-volume) diameter 2r: k with d_k ≤ d < d_{k+1}, the
/// last one including its upper edge; [`NO_FRACTION`] outside the edges.
fn fractions_of(packing: &Packing, s: &Settings) -> Vec<u32> {
    let edges = &s.fractions_um;
    packing
        .spheres
        .iter()
        .map(|b| {
            let d = 2.0 * b.radius;
            let last = edges.len() - 1;
            if d < edges[0] || d > edges[last] {
                NO_FRACTION
            } else {
                (edges.partition_point(|e| *e <= d).clamp(1, last) - 1) as u32
            }
        })
        .collect()
}

/// The spheres in section coordinates: position along the axis, in-plane position relative to the
/// window corner, radius, size fraction, and the spheres each one overlaps (CSR).
struct Spheres {
    x: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    r: Vec<f64>,
    fraction: Vec<u32>,
    overlap_start: Vec<u32>,
    overlaps: Vec<u32>,
}

const NO_FRACTION: u32 = u32::MAX;

impl Spheres {
    fn new(packing: &Packing, f: &Frame, s: &Settings) -> Spheres {
        let sp = &packing.spheres;
        let fraction = fractions_of(packing, s);
        let mut overlap_start = vec![0u32];
        let mut overlaps = Vec::new();
        if !sp.is_empty() {
            let r_min = sp.iter().map(|b| b.radius).fold(f64::INFINITY, f64::min);
            let mut grid = CellGrid::new(packing.box_min, packing.box_max, 2.0 * r_min);
            for (i, b) in sp.iter().enumerate() {
                grid.insert(i as u32, b.center, b.radius);
            }
            let mut stamp = vec![u32::MAX; sp.len()];
            let mut found = Vec::new();
            for (i, a) in sp.iter().enumerate() {
                found.clear();
                grid.neighbours(a.center, a.radius, i as u32, &mut stamp, |j| {
                    let b = &sp[j as usize];
                    let d2: f64 = (0..3).map(|k| (a.center[k] - b.center[k]).powi(2)).sum();
                    if j as usize != i && d2 < (a.radius + b.radius).powi(2) {
                        found.push(j);
                    }
                });
                found.sort_unstable();
                overlaps.extend_from_slice(&found);
                overlap_start.push(overlaps.len() as u32);
            }
        }
        Spheres {
            x: sp.iter().map(|b| b.center[f.axis]).collect(),
            u: sp.iter().map(|b| b.center[f.p] - f.u0).collect(),
            v: sp.iter().map(|b| b.center[f.q] - f.v0).collect(),
            r: sp.iter().map(|b| b.radius).collect(),
            fraction,
            overlap_start,
            overlaps,
        }
    }

    fn neighbours(&self, i: usize) -> &[u32] {
        &self.overlaps[self.overlap_start[i] as usize..self.overlap_start[i + 1] as usize]
    }

    /// The circle of sphere i on the plane at `pos`, if it has a positive radius.
    fn circle(&self, i: usize, pos: f64) -> Option<Circle> {
        let rho2 = self.r[i] * self.r[i] - (pos - self.x[i]).powi(2);
        (rho2 > 0.0).then(|| Circle {
            u: self.u[i],
            v: self.v[i],
            rho: rho2.sqrt(),
            index: i as u32,
        })
    }
}

impl Bodies for Spheres {
    type Cut = Circle;

    fn count(&self) -> usize {
        self.x.len()
    }

    fn reach(&self, i: usize) -> (f64, f64) {
        (self.x[i], self.r[i])
    }

    fn slab(&self, unit: &[u32], za: f64, zb: f64, f: &Frame, row: &mut SectionRow) {
        for &i in unit {
            let i = i as usize;
            let (volume, surface) = sphere_in_slab(
                self.u[i],
                self.v[i],
                self.r[i],
                za - self.x[i],
                zb - self.x[i],
                f,
            );
            row.slab_solid_um3 += volume;
            row.slab_surface_um2 += surface;
            if let Some(fr) = row.fractions.get_mut(self.fraction[i] as usize) {
                fr.slab_solid_um3 += volume;
            }
        }
    }

    fn plane(&self, unit: &[u32], pos: f64, f: &Frame, row: &mut SectionRow) -> Vec<Circle> {
        let (w, h) = (f.width, f.height);
        let circles: Vec<Circle> = unit
            .iter()
            .filter_map(|&i| self.circle(i as usize, pos))
            .filter(|c| {
                c.u + c.rho > 0.0 && c.u - c.rho < w && c.v + c.rho > 0.0 && c.v - c.rho < h
            })
            .collect();
        row.particle_sections += circles.len() as u64;
        let groups = 1 + row.fractions.len();
        let mut right = vec![Vec::new(); groups];
        let mut top = vec![Vec::new(); groups];
        let mut covers = Vec::new();
        let mut green = vec![0.0; groups];
        for c in &circles {
            let i = c.index as usize;
            let fr = self.fraction[i];
            let neighbours = self.neighbours(i);
            let all = exposed(
                c,
                w,
                h,
                neighbours
                    .iter()
                    .filter_map(|&j| self.circle(j as usize, pos)),
                &mut covers,
            );
            row.perimeter_um += c.rho * all.0;
            green[0] += all.1;
            let hw = |t: f64| (c.rho * c.rho - t * t).max(0.0).sqrt();
            if (w - c.u).abs() < c.rho {
                right[0].push((c.v - hw(w - c.u), c.v + hw(w - c.u)));
            }
            if (h - c.v).abs() < c.rho {
                top[0].push((c.u - hw(h - c.v), c.u + hw(h - c.v)));
            }
            if fr != NO_FRACTION {
                let g = fr as usize + 1;
                let mine = if neighbours.is_empty() {
                    all
                } else {
                    let same = neighbours
                        .iter()
                        .filter(|&&j| self.fraction[j as usize] == fr)
                        .filter_map(|&j| self.circle(j as usize, pos));
                    exposed(c, w, h, same, &mut covers)
                };
                green[g] += mine.1;
                row.fractions[g - 1].particle_sections += 1;
                if (w - c.u).abs() < c.rho {
                    right[g].push((c.v - hw(w - c.u), c.v + hw(w - c.u)));
                }
                if (h - c.v).abs() < c.rho {
                    top[g].push((c.u - hw(h - c.v), c.u + hw(h - c.v)));
                }
            }
        }
        for g in 0..groups {
            let area = green[g]
                + 0.5 * w * merged(&mut right[g], 0.0, h).0
                + 0.5 * h * merged(&mut top[g], 0.0, w).0;
            if g == 0 {
                row.area_um2 += area;
            } else {
                row.fractions[g - 1].area_um2 += area;
            }
        }
        circles
    }
}

/// Point counting and line intercepts on one plane (the sections `cuts` of the particles that meet the
/// window), with random grid offsets from the seed: a point hits when it lies in some section, a line's
/// covered length and crossings are those of the union of its chords.
fn sample<C: Chords>(cuts: &[C], plane_index: u64, f: &Frame, s: &Settings, row: &mut SectionRow) {
    let (w, h) = (f.width, f.height);
    let mut rng = ChaCha8Rng::seed_from_u64(
        s.seed ^ 0x5EC7_105E_C710_5EC7 ^ plane_index.wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    let n = s.points_per_side;
    let (su, sv) = (w / n as f64, h / n as f64);
    let (ou, ov): (f64, f64) = (rng.random::<f64>() * su, rng.random::<f64>() * sv);
    let mut hit = vec![false; n * n];
    let index_range = |c: f64, reach: f64, origin: f64, step: f64, count: usize| {
        let a = ((c - reach - origin) / step).ceil().max(0.0) as usize;
        let b = ((c + reach - origin) / step).floor();
        (
            a,
            if b < 0.0 {
                None
            } else {
                Some((b as usize).min(count - 1))
            },
        )
    };
    for c in cuts {
        let (cv, reach) = c.extent(0);
        let (b0, b1) = index_range(cv, reach, ov, sv, n);
        let Some(b1) = b1 else { continue };
        for b in b0..=b1 {
            let Some((cu, hc)) = c.chord(0, ov + b as f64 * sv) else {
                continue;
            };
            let (a0, a1) = index_range(cu, hc, ou, su, n);
            let Some(a1) = a1 else { continue };
            for a in a0..=a1 {
                if (ou + a as f64 * su - cu).abs() < hc {
                    hit[b * n + a] = true;
                }
            }
        }
    }
    row.points += (n * n) as u64;
    row.point_hits += hit.iter().filter(|x| **x).count() as u64;
    let m = s.lines_per_direction;
    let (lu, lv) = (w / m as f64, h / m as f64);
    let (ou, ov): (f64, f64) = (rng.random::<f64>() * lu, rng.random::<f64>() * lv);
    // Lines of constant v (running along u) and of constant u (running along v).
    let mut along_u = vec![Vec::new(); m];
    let mut along_v = vec![Vec::new(); m];
    for c in cuts {
        for (dir, lines, origin, step) in [(0, &mut along_u, ov, lv), (1, &mut along_v, ou, lu)] {
            let (centre_across, reach) = c.extent(dir);
            let (k0, k1) = index_range(centre_across, reach, origin, step, m);
            let Some(k1) = k1 else { continue };
            for (k, line) in lines.iter_mut().enumerate().take(k1 + 1).skip(k0) {
                if let Some((centre_along, hc)) = c.chord(dir, origin + k as f64 * step) {
                    line.push((centre_along - hc, centre_along + hc));
                }
            }
        }
    }
    for (lines, length) in [(&mut along_u, w), (&mut along_v, h)] {
        for line in lines.iter_mut() {
            let (covered, crossings) = merged(line, 0.0, length);
            row.line_covered_um += covered;
            row.intercepts += crossings;
        }
        row.line_length_um += m as f64 * length;
    }
}

/// The convex grains of a packing in section coordinates: each grain's world vertices as (position along
/// the axis, u, v), u and v relative to the window corner (a cyclic permutation of x, y, z, so the faces
/// stay counter-clockwise seen from outside), its extent along the axis, its faces and its size fraction.
struct GrainBodies<'a> {
    vertices: Vec<[f64; 3]>,
    /// Grain i's vertices are vertices[start[i]..start[i + 1]].
    start: Vec<usize>,
    faces: Vec<&'a [Vec<u32>]>,
    /// Centre and half-extent along the axis.
    x: Vec<f64>,
    r: Vec<f64>,
    fraction: Vec<u32>,
}

impl<'a> GrainBodies<'a> {
    fn new(packing: &Packing, grains: &'a Grains, f: &Frame, s: &Settings) -> GrainBodies<'a> {
        let mut vertices = Vec::new();
        let mut start = vec![0];
        let (mut x, mut r) = (Vec::new(), Vec::new());
        for (sp, pose) in packing.spheres.iter().zip(&grains.poses) {
            let shape = &grains.shapes[pose.shape as usize];
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for w in shape.world_vertices(sp.center, sp.radius, pose.q) {
                lo = lo.min(w[f.axis]);
                hi = hi.max(w[f.axis]);
                vertices.push([w[f.axis], w[f.p] - f.u0, w[f.q] - f.v0]);
            }
            start.push(vertices.len());
            x.push(0.5 * (lo + hi));
            r.push(0.5 * (hi - lo));
        }
        GrainBodies {
            vertices,
            start,
            faces: grains
                .poses
                .iter()
                .map(|pose| grains.shapes[pose.shape as usize].faces.as_slice())
                .collect(),
            x,
            r,
            fraction: fractions_of(packing, s),
        }
    }

    fn vertices(&self, i: usize) -> &[[f64; 3]] {
        &self.vertices[self.start[i]..self.start[i + 1]]
    }

    /// The polygon in which the plane at `pos` along the axis cuts grain i, in window coordinates.
    fn section(&self, i: usize, pos: f64) -> Option<Polygon> {
        if (pos - self.x[i]).abs() >= self.r[i] {
            return None;
        }
        let s = plane_section(self.vertices(i), self.faces[i], [1.0, 0.0, 0.0], pos)?;
        Some(Polygon::new(
            s.vertices.iter().map(|p| [p[1], p[2]]).collect(),
        ))
    }
}

impl Bodies for GrainBodies<'_> {
    type Cut = Polygon;

    fn count(&self) -> usize {
        self.x.len()
    }

    fn reach(&self, i: usize) -> (f64, f64) {
        (self.x[i], self.r[i])
    }

    fn slab(&self, unit: &[u32], za: f64, zb: f64, f: &Frame, row: &mut SectionRow) {
        for &i in unit {
            let i = i as usize;
            let (volume, surface) = box_volume_surface(
                self.vertices(i),
                self.faces[i],
                [za, 0.0, 0.0],
                [zb, f.width, f.height],
                0,
            );
            row.slab_solid_um3 += volume;
            row.slab_surface_um2 += surface;
            if let Some(fr) = row.fractions.get_mut(self.fraction[i] as usize) {
                fr.slab_solid_um3 += volume;
            }
        }
    }

    fn plane(&self, unit: &[u32], pos: f64, f: &Frame, row: &mut SectionRow) -> Vec<Polygon> {
        let (w, h) = (f.width, f.height);
        let mut cuts = Vec::new();
        for &i in unit {
            let Some(poly) = self.section(i as usize, pos) else {
                continue;
            };
            if poly.hi[0] <= 0.0 || poly.lo[0] >= w || poly.hi[1] <= 0.0 || poly.lo[1] >= h {
                continue;
            }
            let area = polygon::area(&polygon::clip_to_rect(&poly.corners, w, h));
            if area <= 0.0 {
                continue;
            }
            row.particle_sections += 1;
            row.area_um2 += area;
            row.perimeter_um += polygon::perimeter_in_rect(&poly.corners, w, h);
            if let Some(fr) = row.fractions.get_mut(self.fraction[i as usize] as usize) {
                fr.particle_sections += 1;
                fr.area_um2 += area;
            }
            cuts.push(poly);
        }
        cuts
    }
}

/// A circle on a plane: centre (u, v) relative to the window corner, radius, sphere index.
#[derive(Debug, Clone, Copy)]
struct Circle {
    u: f64,
    v: f64,
    rho: f64,
    index: u32,
}

/// Adds the arc of angular half-width `half` around direction `centre` to the covered arcs (in [0, 2π)).
fn cover(covers: &mut Vec<(f64, f64)>, centre: f64, half: f64) {
    if half >= PI {
        covers.push((0.0, 2.0 * PI));
        return;
    }
    if half <= 0.0 {
        return;
    }
    let s = (centre - half).rem_euclid(2.0 * PI);
    let e = s + 2.0 * half;
    if e > 2.0 * PI {
        covers.push((s, 2.0 * PI));
        covers.push((0.0, e - 2.0 * PI));
    } else {
        covers.push((s, e));
    }
}

/// The arcs of circle `c` inside the window [0, w] × [0, h] and inside none of `others`: returns (their
/// total angle, their Green's-theorem term ½∫(u dv − v du)).
fn exposed(
    c: &Circle,
    w: f64,
    h: f64,
    others: impl Iterator<Item = Circle>,
    covers: &mut Vec<(f64, f64)>,
) -> (f64, f64) {
    covers.clear();
    // Outside the window: beyond each edge line at signed distance t in direction φ.
    for (phi, t) in [
        (PI, c.u),
        (0.0, w - c.u),
        (-0.5 * PI, c.v),
        (0.5 * PI, h - c.v),
    ] {
        if t < c.rho {
            cover(covers, phi, (t / c.rho).clamp(-1.0, 1.0).acos());
        }
    }
    for o in others {
        let (du, dv) = (o.u - c.u, o.v - c.v);
        let d = du.hypot(dv);
        if d >= c.rho + o.rho || d + o.rho <= c.rho && !(d == 0.0 && o.rho == c.rho) {
            continue;
        }
        if d + c.rho <= o.rho {
            // Inside the other circle; identical circles: the lower index one stays.
            if d == 0.0 && o.rho == c.rho && o.index > c.index {
                continue;
            }
            return (0.0, 0.0);
        }
        let cos = (d * d + c.rho * c.rho - o.rho * o.rho) / (2.0 * d * c.rho);
        cover(covers, dv.atan2(du), cos.clamp(-1.0, 1.0).acos());
    }
    if covers.is_empty() {
        return (2.0 * PI, PI * c.rho * c.rho);
    }
    covers.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let (mut angle, mut green, mut cur) = (0.0, 0.0, 0.0);
    let mut arc = |t1: f64, t2: f64| {
        angle += t2 - t1;
        green += 0.5
            * (c.rho * c.rho * (t2 - t1)
                + c.rho * (c.u * (t2.sin() - t1.sin()) - c.v * (t2.cos() - t1.cos())));
    };
    for &(s, e) in covers.iter() {
        if s > cur {
            arc(cur, s);
        }
        cur = cur.max(e);
    }
    if cur < 2.0 * PI {
        arc(cur, 2.0 * PI);
    }
    (angle, green)
}

/// Merges intervals clipped to [lo, hi]: (covered length, merged endpoints strictly inside (lo, hi)).
fn merged(intervals: &mut [(f64, f64)], lo: f64, hi: f64) -> (f64, u64) {
    intervals.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let (mut covered, mut crossings) = (0.0, 0);
    let mut current: Option<(f64, f64)> = None;
    let close = |(a, b): (f64, f64), covered: &mut f64, crossings: &mut u64| {
        let (a, b) = (a.max(lo), b.min(hi));
        if b > a {
            *covered += b - a;
            *crossings += u64::from(a > lo) + u64::from(b < hi);
        }
    };
    for &(a, b) in intervals.iter() {
        current = match current {
            Some((ca, cb)) if a <= cb => Some((ca, cb.max(b))),
            Some(done) => {
                close(done, &mut covered, &mut crossings);
                Some((a, b))
            }
            None => Some((a, b)),
        };
    }
    if let Some(done) = current {
        close(done, &mut covered, &mut crossings);
    }
    (covered, crossings)
}

/// Area and angle of a lone circle (centre (u, v), radius ρ) inside the window [0, w] × [0, h].
fn clipped_circle(u: f64, v: f64, rho: f64, w: f64, h: f64) -> (f64, f64) {
    if rho <= 0.0 {
        return (0.0, 0.0);
    }
    let c = Circle {
        u,
        v,
        rho,
        index: 0,
    };
    let mut covers = Vec::new();
    let (angle, green) = exposed(&c, w, h, std::iter::empty(), &mut covers);
    let chord = |t: f64, centre: f64, len: f64| {
        if t.abs() < rho {
            let hc = (rho * rho - t * t).sqrt();
            ((centre + hc).min(len) - (centre - hc).max(0.0)).max(0.0)
        } else {
            0.0
        }
    };
    (
        green + 0.5 * w * chord(w - u, v, h) + 0.5 * h * chord(h - v, u, w),
        angle,
    )
}

/// Volume and surface of a sphere (in-plane centre (u, v) relative to the window corner, radius r) inside
/// the slab t ∈ [t1, t2] (offsets along the axis from its centre) and the window.
fn sphere_in_slab(u: f64, v: f64, r: f64, t1: f64, t2: f64, f: &Frame) -> (f64, f64) {
    let (t1, t2) = (t1.clamp(-r, r), t2.clamp(-r, r));
    let (w, h) = (f.width, f.height);
    if t2 <= t1 || u + r <= 0.0 || u - r >= w || v + r <= 0.0 || v - r >= h {
        return (0.0, 0.0);
    }
    if u - r >= 0.0 && u + r <= w && v - r >= 0.0 && v + r <= h {
        let volume = PI * (r * r * (t2 - t1) - (t2.powi(3) - t1.powi(3)) / 3.0);
        return (volume, 2.0 * PI * r * (t2 - t1));
    }
    // Break where the clipped circle changes shape: tangent to an edge line or through a corner.
    let mut breaks = vec![t1, t2];
    let edges = [u, w - u, v, h - v];
    let corners = [(u, v), (w - u, v), (u, h - v), (w - u, h - v)].map(|(a, b)| a.hypot(b));
    for e in edges.iter().map(|e| e.abs()).chain(corners) {
        if e < r {
            let t = (r * r - e * e).sqrt();
            breaks.extend([-t, t].into_iter().filter(|x| *x > t1 && *x < t2));
        }
    }
    breaks.sort_unstable_by(f64::total_cmp);
    let (nodes, weights) = gauss_legendre();
    let (mut volume, mut angle) = (0.0, 0.0);
    for piece in breaks.windows(2) {
        let (a, len) = (piece[0], piece[1] - piece[0]);
        if len <= 0.0 {
            continue;
        }
        for (x, wt) in nodes.iter().zip(weights) {
            // t = a + len·s²(3 − 2s): square-root behaviour at both ends becomes smooth.
            let s = 0.5 * (x + 1.0);
            let t = a + len * s * s * (3.0 - 2.0 * s);
            let jac = len * 6.0 * s * (1.0 - s) * 0.5;
            let (area, ang) = clipped_circle(u, v, (r * r - t * t).max(0.0).sqrt(), w, h);
            volume += wt * jac * area;
            angle += wt * jac * ang;
        }
    }
    (volume, r * angle)
}

/// 16-point Gauss–Legendre nodes and weights on [−1, 1].
fn gauss_legendre() -> &'static (Vec<f64>, Vec<f64>) {
    static GL: OnceLock<(Vec<f64>, Vec<f64>)> = OnceLock::new();
    GL.get_or_init(|| crate::base::quadrature::gauss_legendre(16))
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;

    use super::*;
    use crate::geometry::packing::Sphere;

    fn packing(edge: f64, spheres: &[([f64; 3], f64)]) -> Packing {
        Packing {
            box_min: [0.0; 3],
            box_max: [edge; 3],
            spheres: spheres
                .iter()
                .enumerate()
                .map(|(i, (c, r))| Sphere {
                    id: i as u64,
                    center: *c,
                    radius: *r,
                })
                .collect(),
            grains: None,
        }
    }

    fn settings(spacing: f64, offset: f64) -> Settings {
        Settings {
            axis: 0,
            spacing_um: spacing,
            offset_um: offset,
            side_margin_um: 0.0,
            bulk_from_um: 0.0,
            fractions_um: vec![1.0, 3.0],
            points_per_side: 20,
            lines_per_direction: 10,
            seed: 1,
        }
    }

    /// Unit spheres at uniformly random centres (overlaps allowed: a Boolean model) in a box of edge 50,
    /// `count(d)` of them per unit of x at distance d from the nearer wall.
    fn boolean(count: impl Fn(f64) -> usize) -> Packing {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut spheres = Vec::new();
        for i in 0..50 {
            let x0 = i as f64;
            for _ in 0..count(x0.min(49.0 - x0) + 0.5) {
                let c = [
                    x0 + rng.random_range(0.0..1.0),
                    rng.random_range(1.0..49.0),
                    rng.random_range(1.0..49.0),
                ];
                spheres.push((c, 1.0));
            }
        }
        packing(50.0, &spheres)
    }

    #[test]
    fn a_uniform_bulk_is_homogeneous_and_a_graded_one_is_not() {
        let s = Settings {
            bulk_from_um: 12.5,
            ..settings(0.25, 0.125)
        };
        let uniform = analyse(&boolean(|_| 100), &s).unwrap();
        let h = bulk_homogeneity(&uniform, 0.05, [2.0; 2]);
        assert_eq!(h.verdict, "homogeneous", "{h:?}");
        assert!((h.split_um - 18.75).abs() < 1e-12);
        // Half the spheres in the outer half of the bulk (12.5 ≤ d < 18.75).
        let graded = boolean(|d| if (12.5..18.75).contains(&d) { 50 } else { 100 });
        let graded = analyse(&graded, &s).unwrap();
        let h = bulk_homogeneity(&graded, 0.05, [2.0; 2]);
        assert_eq!(h.verdict, "not homogeneous", "{h:?}");
        let vv = &h.quantities[0];
        assert_eq!(vv.quantity, "slab_volume_fraction");
        assert!(vv.differs && vv.relative_difference > 0.3, "{vv:?}");
        // A bulk of one row per half cannot be judged.
        let thin = Settings {
            bulk_from_um: 24.7,
            ..settings(0.25, 0.125)
        };
        let p = analyse(&boolean(|_| 100), &thin).unwrap();
        assert_eq!(bulk_homogeneity(&p, 0.05, [2.0; 2]).verdict, "too few rows");
    }

    /// An AR(1) series x_k = a·x_{k−1} + e_k (unit innovations, stationary start) and the exact
    /// variance of its n-point mean: Var(x̄) = σ²/n·[1 + 2Σ_{k<n}(1 − k/n)·a^k], σ² = 1/(1 − a²).
    fn ar1(rng: &mut ChaCha8Rng, a: f64, n: usize, slope: f64) -> Vec<f64> {
        let mut x: f64 = rng.sample::<f64, _>(rand_distr::StandardNormal) / (1.0 - a * a).sqrt();
        (0..n)
            .map(|k| {
                if k > 0 {
                    x = a * x + rng.sample::<f64, _>(rand_distr::StandardNormal);
                }
                x + slope * k as f64
            })
            .collect()
    }

    fn ar1_variance_of_mean(a: f64, n: usize) -> f64 {
        let nf = n as f64;
        let sum: f64 = (1..n)
            .map(|k| (1.0 - k as f64 / nf) * a.powi(k as i32))
            .sum();
        (1.0 + 2.0 * sum) / (nf * (1.0 - a * a))
    }

    #[test]
    fn the_variance_of_a_correlated_mean_is_unbiased_for_ar1() {
        // a = 0.8: an integrated correlation time (1 + a)/(1 − a) = 9 rows; 90 rows are worth ~10.
        let (a, n) = (0.8, 90);
        let exact = ar1_variance_of_mean(a, n);
        let n_eff = 1.0 / ((1.0 - a * a) * exact);
        assert!((n_eff - 10.5).abs() < 0.5, "{n_eff}");
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let seeds = 4000;
        let (mut est, mut naive) = (0.0, 0.0);
        for _ in 0..seeds {
            let v = ar1(&mut rng, a, n, 0.0);
            est += variance_of_mean(&v, n_eff).unwrap() / seeds as f64;
            let m = v.iter().sum::<f64>() / n as f64;
            let s2 = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
            naive += s2 / n_eff / seeds as f64;
        }
        // E[s²] = σ²(n − n/n_eff)/(n − 1) exactly, so the corrected estimate is unbiased (4000 draws:
        // ±2 %); the plain s²/n_eff is low by (n − n/n_eff)/(n − 1), 10 % here.
        assert!(close(est, exact, 0.03), "{est} against {exact}");
        assert!(naive < 0.93 * exact, "{naive} against {exact}");
        // No variance from a half no longer than its correlation.
        assert_eq!(variance_of_mean(&[1.0, 2.0, 3.0], 1.0), None);
        // Independent rows: the plain s²/n.
        let v = [1.0, 2.0, 4.0, 7.0];
        assert!(close(variance_of_mean(&v, 4.0).unwrap(), 7.0 / 4.0, 1e-12));
    }

    #[test]
    fn a_stationary_bulk_rarely_differs_and_a_graded_one_does() {
        let (a, n) = (0.8, 60);
        let exact = ar1_variance_of_mean(a, n);
        let n_eff = 1.0 / ((1.0 - a * a) * exact);
        let se_true = (2.0 * exact).sqrt();
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let seeds = 2000;
        let flagged = |rng: &mut ChaCha8Rng, slope: f64| {
            (0..seeds)
                .filter(|_| {
                    let v = ar1(rng, a, 2 * n, slope);
                    let (d, se) = difference_of_means(&v[..n], &v[n..], [n_eff; 2]);
                    d.abs() > 2.0 * se.unwrap()
                })
                .count() as f64
                / seeds as f64
        };
        // Stationary: |inner − outer| > 2 SE about 5 % of the time (a normal 4.6 %, a little more for a
        // variance estimated from ~6 independent samples per half): at most 9 %.
        let stationary = flagged(&mut rng, 0.0);
        assert!((0.02..0.09).contains(&stationary), "{stationary}");
        // A linear gradient whose inner − outer is 5 true standard errors: flagged almost always.
        let slope = 5.0 * se_true / n as f64;
        let graded = flagged(&mut rng, slope);
        assert!(graded > 0.95, "{graded}");
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300)
    }

    #[test]
    fn one_sphere_serial_sections_have_exact_areas_perimeters_and_slabs() {
        let p = packing(10.0, &[([2.0, 5.0, 5.0], 1.0)]);
        for (offset, cavalieri) in [(0.0, 3.92699), (0.25, 4.31969)] {
            let prof = analyse(&p, &settings(0.5, offset)).unwrap();
            let mut sum = 0.0;
            for r in &prof.rows {
                let delta: f64 = r.distance_um - 2.0;
                let rho2 = (1.0 - delta * delta).max(0.0);
                assert!((r.area_um2 - PI * rho2).abs() < 1e-12, "{r:?}");
                assert!((r.perimeter_um - 2.0 * PI * rho2.sqrt()).abs() < 1e-12);
                assert_eq!(r.particle_sections, u64::from(rho2 > 0.0));
                sum += r.area_um2;
            }
            assert!(
                (0.5 * sum - cavalieri).abs() < 5e-6,
                "offset {offset}: {}",
                0.5 * sum
            );
            // The slabs tile the half box: the sphere's whole volume and surface, exactly.
            let solid: f64 = prof.rows.iter().map(|r| r.slab_solid_um3).sum();
            let surface: f64 = prof.rows.iter().map(|r| r.slab_surface_um2).sum();
            assert!(close(solid, 4.0 * PI / 3.0, 1e-12) && close(surface, 4.0 * PI, 1e-12));
        }
        // Cavalieri's estimate is unbiased over uniform offsets: its mean is 4π/3.
        let n = 100;
        let mean: f64 = (0..n)
            .map(|k| {
                let prof = analyse(&p, &settings(0.5, 0.5 * (k as f64 + 0.5) / n as f64)).unwrap();
                0.5 * prof.rows.iter().map(|r| r.area_um2).sum::<f64>()
            })
            .sum::<f64>()
            / n as f64;
        assert!((mean - 4.0 * PI / 3.0).abs() < 1e-4, "{mean}");
    }

    #[test]
    fn a_simple_cubic_lattice_gives_the_exact_densities() {
        // R = 1 on a lattice of spacing 3, four cells a side.
        let mut s = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..4 {
                    s.push((
                        [
                            1.5 + 3.0 * i as f64,
                            1.5 + 3.0 * j as f64,
                            1.5 + 3.0 * k as f64,
                        ],
                        1.0,
                    ));
                }
            }
        }
        let p = packing(12.0, &s);
        let prof = analyse(&p, &settings(0.05, 0.025)).unwrap();
        let b = &prof.bulk;
        assert_eq!(prof.bulk_rows, prof.rows.len());
        assert!(close(
            b.slab_volume_fraction().unwrap(),
            4.0 * PI / 81.0,
            1e-12
        ));
        assert!(close(
            b.slab_surface_density().unwrap(),
            4.0 * PI / 27.0,
            1e-12
        ));
        assert!((b.slab_mean_free_path().unwrap() - 7.26103).abs() < 1e-5);
        assert!((4.0 * PI / 81.0 - 0.155140).abs() < 1e-6);
        // Sections at the midpoints of h = 0.05: Σ h·π(1 − δ²) = 4π/3 + πh²/6 per sphere, exactly (the
        // midpoint rule on a parabola), over 27 µm³ a sphere.
        let h = 0.05;
        let midpoint = (4.0 * PI / 3.0 + PI * h * h / 6.0) / 27.0;
        assert!(
            close(b.area_fraction().unwrap(), midpoint, 1e-12),
            "{:?}",
            b.area_fraction()
        );
        assert!(
            close(b.surface_density().unwrap(), 4.0 * PI / 27.0, 2e-3),
            "{:?}",
            b.surface_density()
        );
        assert!(close(b.mean_free_path().unwrap(), 7.26103, 2e-3));
        // Sampled estimators: unbiased, with scatter.
        assert!(
            (b.point_fraction().unwrap() - 4.0 * PI / 81.0).abs() < 0.01,
            "{:?}",
            b.point_fraction()
        );
        // L_A = π²/27 (mean perimeter π² a sphere over a 3 × 3 × 3 cell); (π/2)·P_L estimates it.
        let la = FRAC_PI_2 * b.intercept_density().unwrap();
        assert!(close(la, PI * PI / 27.0, 0.03), "{la}");
        assert!(close(b.lineal_fraction().unwrap(), 4.0 * PI / 81.0, 0.05));
    }

    #[test]
    fn overlapping_circles_are_measured_as_their_union() {
        // Unit spheres at distance 1 in the plane x = 5, and a duplicate of the first.
        let p = packing(
            10.0,
            &[
                ([5.0, 5.0, 5.0], 1.0),
                ([5.0, 6.0, 5.0], 1.0),
                ([5.0, 5.0, 5.0], 1.0),
            ],
        );
        let prof = analyse(&p, &settings(0.5, 0.0)).unwrap();
        let r = prof.rows.iter().find(|r| r.distance_um == 5.0).unwrap();
        assert_eq!(r.planes, 1);
        assert!(
            (r.area_um2 - (4.0 * PI / 3.0 + 3f64.sqrt() / 2.0)).abs() < 1e-12,
            "{}",
            r.area_um2
        );
        assert!((r.perimeter_um - 8.0 * PI / 3.0).abs() < 1e-12);
        assert!((r.fractions[0].area_um2 - r.area_um2).abs() < 1e-12);
        // A circle inside another adds nothing.
        let p = packing(10.0, &[([5.0, 5.0, 5.0], 1.0), ([5.0, 5.2, 5.0], 0.5)]);
        let prof = analyse(&p, &settings(0.5, 0.0)).unwrap();
        let r = prof.rows.iter().find(|r| r.distance_um == 5.0).unwrap();
        assert!((r.area_um2 - PI).abs() < 1e-12 && (r.perimeter_um - 2.0 * PI).abs() < 1e-12);
    }

    #[test]
    fn the_window_clips_circles_and_slabs_exactly() {
        // A sphere centred on the window's corner: a quarter of everything.
        let p = packing(10.0, &[([5.0, 0.0, 0.0], 1.0)]);
        let prof = analyse(&p, &settings(0.5, 0.0)).unwrap();
        let r = prof.rows.iter().find(|r| r.distance_um == 5.0).unwrap();
        assert!((r.area_um2 - PI / 4.0).abs() < 1e-12 && (r.perimeter_um - PI / 2.0).abs() < 1e-12);
        let solid: f64 = prof.rows.iter().map(|r| r.slab_solid_um3).sum();
        let surface: f64 = prof.rows.iter().map(|r| r.slab_surface_um2).sum();
        assert!(
            close(solid, PI / 3.0, 1e-10) && close(surface, PI, 1e-10),
            "{solid} {surface}"
        );
        // A sphere 0.5 from an edge: the sphere less a cap of height 0.5 (surface 4π − 2π·0.5).
        let p = packing(10.0, &[([2.0, 0.5, 5.0], 1.0)]);
        let prof = analyse(&p, &settings(0.5, 0.25)).unwrap();
        let solid: f64 = prof.rows.iter().map(|r| r.slab_solid_um3).sum();
        let surface: f64 = prof.rows.iter().map(|r| r.slab_surface_um2).sum();
        let cap = PI * 0.25 * (3.0 - 0.5) / 3.0;
        assert!(close(solid, 4.0 * PI / 3.0 - cap, 1e-10), "{solid}");
        assert!(close(surface, 3.0 * PI, 1e-10), "{surface}");
        // A section clipped by one edge: circle less a segment.
        let r = prof.rows.iter().find(|r| r.distance_um == 2.25).unwrap();
        let rho: f64 = (1.0f64 - 0.0625).sqrt();
        let segment = rho * rho * (0.5 / rho).acos() - 0.5 * (rho * rho - 0.25).sqrt();
        assert!((r.area_um2 - (PI * rho * rho - segment)).abs() < 1e-12);
        assert!((r.perimeter_um - rho * (2.0 * PI - 2.0 * (0.5 / rho).acos())).abs() < 1e-12);
    }

    #[test]
    fn tangent_sections_wall_contact_and_empty_sections_stay_finite() {
        // Touching the wall at x = 0: the plane at d = 0 is tangent to it; d = 2 is tangent on the far side.
        let p = packing(10.0, &[([1.0, 5.0, 5.0], 1.0)]);
        let prof = analyse(&p, &settings(0.5, 0.0)).unwrap();
        for d in [0.0, 2.0, 4.0] {
            let r = prof.rows.iter().find(|r| r.distance_um == d).unwrap();
            assert_eq!(
                (r.particle_sections, r.area_um2, r.perimeter_um),
                (0, 0.0, 0.0)
            );
            assert_eq!(r.area_fraction(), Some(0.0));
            assert_eq!(
                r.mean_free_path(),
                None,
                "λ of an empty section is infinite: reported as None"
            );
            assert_eq!(r.bond_capacity(), Some(0.0));
            assert_eq!(r.mean_free_path_sampled(), None);
        }
        // The slab [0, 0.25] holds the cap of height 0.25 exactly.
        let cap = PI * 0.0625 * (3.0 - 0.25) / 3.0;
        assert!(close(prof.rows[0].slab_solid_um3, cap, 1e-12));
        // An empty packing: every row defined or None, never NaN.
        let prof = analyse(&packing(10.0, &[]), &settings(0.5, 0.25)).unwrap();
        for r in prof.rows.iter().chain([&prof.bulk]) {
            for q in Quantity::MAIN {
                assert!(q.of(r).is_none_or(f64::is_finite), "{q:?}");
                assert!(prof.normalised(q, r).is_none_or(f64::is_finite));
            }
        }
        // A plane inside one huge sphere: everything covered, no boundary.
        let p = packing(10.0, &[([5.0, 5.0, 5.0], 50.0)]);
        let prof = analyse(&p, &settings(0.5, 0.25)).unwrap();
        let r = &prof.rows[3];
        assert!(close(r.area_fraction().unwrap(), 1.0, 1e-12) && r.perimeter_um == 0.0);
        assert_eq!(
            (r.mean_free_path(), r.bond_capacity(), r.point_fraction()),
            (None, None, Some(1.0))
        );
    }

    #[test]
    fn a_boolean_model_matches_its_closed_forms() {
        // Poisson centres (intensity n) of unit spheres, nv = 0.8, in a box extended by R so the inside
        // is stationary: V_V = 1 − e^(−nv), S_V = 4πR² n e^(−nv).
        let (edge, nv) = (30.0, 0.8);
        let n = nv / (4.0 * PI / 3.0);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let count = (n * (edge + 2.0f64).powi(3)).round() as usize;
        let s: Vec<([f64; 3], f64)> = (0..count)
            .map(|_| {
                (
                    [0; 3].map(|_| rng.random::<f64>() * (edge + 2.0) - 1.0),
                    1.0,
                )
            })
            .collect();
        let prof = analyse(&packing(edge, &s), &settings(0.25, 0.125)).unwrap();
        let b = &prof.bulk;
        let vv = 1.0 - (-nv).exp();
        let sv = n * 4.0 * PI * (-nv).exp();
        assert!(
            (b.area_fraction().unwrap() - vv).abs() < 0.01,
            "{:?} vs {vv}",
            b.area_fraction()
        );
        assert!(
            close(b.surface_density().unwrap(), sv, 0.015),
            "{:?} vs {sv}",
            b.surface_density()
        );
        // The exact matrix mean free path 4(1 − V_V)/S_V = 1/(nπR²)·... follows.
        let lambda = 4.0 * (1.0 - vv) / sv;
        assert!(
            close(b.mean_free_path().unwrap(), lambda, 0.03),
            "{:?} vs {lambda}",
            b.mean_free_path()
        );
    }

    #[test]
    fn near_a_wall_parallel_sections_underestimate_the_surface_density() {
        // Boolean unit spheres with centres kept ≥ R from the walls x = 0 and x = L (docs/src/validation.md):
        // V_V(z) = 1 − exp(−n v(z)), v(z) = πz²(3R − z)/3; S_V(z) = 2πRn·min(z, 2R)·exp(−n v(z));
        // L_A(z)/S_V(z) = 0.493 at z = 0.3 R, 0.785 = π/4 at z = R.
        let (edge, nv) = (30.0, 0.8);
        let n = nv / (4.0 * PI / 3.0);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let count = (n * (edge - 2.0) * (edge + 2.0f64).powi(2)).round() as usize;
        let s: Vec<([f64; 3], f64)> = (0..count)
            .map(|_| {
                let c = [0; 3].map(|_| rng.random::<f64>() * (edge + 2.0) - 1.0);
                ([1.0 + rng.random::<f64>() * (edge - 2.0), c[1], c[2]], 1.0)
            })
            .collect();
        let prof = analyse(&packing(edge, &s), &settings(0.1, 0.05)).unwrap();
        for (z, aa, ratio) in [(0.3, 0.0474, 0.493), (1.0, 0.3297, 0.785)] {
            // Pool the rows within ±0.05 of z.
            let mut r = SectionRow::default();
            for row in prof
                .rows
                .iter()
                .filter(|r| (r.distance_um - z).abs() < 0.051)
            {
                r.add(row);
            }
            let v = PI * z * z * (3.0 - z) / 3.0;
            let sv = 2.0 * PI * n * z * (-n * v).exp();
            let la_over_sv = r.perimeter_density().unwrap() / sv;
            assert!(
                close(r.area_fraction().unwrap(), aa, 0.1),
                "{z}: {:?}",
                r.area_fraction()
            );
            assert!(close(la_over_sv, ratio, 0.1), "{z}: {la_over_sv}");
        }
    }

    #[test]
    fn the_itz_thickness_is_where_the_profile_settles() {
        let d = [0.5, 1.5, 2.5, 3.5, 4.5];
        let v = [Some(0.2), Some(1.2), Some(0.97), Some(1.04), Some(1.0)];
        assert_eq!(settling_distance(&d, &v, 0.05), Some(2.5));
        assert_eq!(settling_distance(&d, &v, 0.01), Some(4.5));
        assert_eq!(settling_distance(&d, &v, 0.25), Some(1.5));
        let never = [Some(1.0), Some(1.0), None, Some(1.0), Some(1.1)];
        assert_eq!(settling_distance(&d, &never, 0.05), None);
        assert_eq!(
            settling_distance(
                &d,
                &[Some(1.0), Some(1.0), None, Some(1.0), Some(1.0)],
                0.05
            ),
            Some(3.5)
        );
    }

    /// A profile of area fractions only, in a 20 µm box: `area_fractions` at rows 0.5, 1.5, … µm, the bulk
    /// (from 6 µm on) at `bulk`.
    fn area_profile(area_fractions: &[f64], bulk: f64, bulk_rows: usize) -> Profile {
        let p = packing(20.0, &[]);
        let mut st = settings(1.0, 0.5);
        st.bulk_from_um = 6.0;
        let row = |distance_um: f64, area_um2: f64| SectionRow {
            distance_um,
            window_area_um2: 1.0,
            area_um2,
            ..SectionRow::default()
        };
        Profile {
            settings: st,
            frame: Frame::new(&p, 0, 0.0),
            fractions: vec![],
            rows: area_fractions
                .iter()
                .enumerate()
                .map(|(j, v)| row(0.5 + j as f64, *v))
                .collect(),
            bulk: row(0.0, bulk),
            bulk_rows,
        }
    }

    #[test]
    fn the_itz_thickness_ignores_the_bulk_region_and_smoothing_stays_symmetric() {
        let prof = area_profile(
            &[0.2, 0.5, 0.8, 0.97, 1.03, 0.99, 1.0, 0.8, 1.0, 1.0],
            1.0,
            4,
        );
        let itz = prof.itz(0.05, 0.0);
        assert_eq!(itz[0].quantity, "area_fraction");
        // Rows short of 6 µm decide: within ±5 % from 3.5 µm on (the 0.8 at 7.5 µm is bulk scatter).
        assert_eq!(itz[0].thickness_um, Some(3.5));
        assert_eq!(prof.itz(0.01, 0.0)[0].thickness_um, None);
        // Pooled over 2 µm: row 1.5 pools 0.5–2.5 (symmetric); row 0.5 only itself.
        let sm = prof.smoothed(2.0);
        assert!((sm[1].area_fraction().unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(sm[0].area_um2, 0.2);
        assert!((sm[4].area_fraction().unwrap() - (0.97 + 1.03 + 0.99) / 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_peak_is_the_largest_pooled_value_short_of_the_bulk() {
        // An overshoot at 2.5 µm (1.8 with 1.4 and 1.2 beside it), a larger value in the bulk region; all
        // over a bulk of 0.5.
        let values = [0.2, 1.4, 1.8, 1.2, 1.8, 1.0, 1.0, 3.0].map(|v| 0.5 * v);
        let prof = area_profile(&values, 0.5, 2);
        let single = prof.peaks(0.0);
        assert_eq!(single[0].quantity, "area_fraction");
        // A tie (1.8 at 2.5 and 4.5 µm) goes to the nearer row; the 3.0 at 7.5 µm is bulk.
        assert_eq!(single[0].distance_um, Some(2.5));
        assert!((single[0].value_norm.unwrap() - 1.8).abs() < 1e-12);
        // Pooled over 2 µm (±1 row): 2.5 µm pools (1.4 + 1.8 + 1.2)/3 = 1.4667, 3.5 µm (1.8 + 1.2 + 1.8)/3
        // = 1.6, 4.5 µm (1.2 + 1.8 + 1.0)/3 = 1.3333, 5.5 µm (1.8 + 1.0 + 1.0)/3 = 1.2667.
        let pooled = prof.peaks(2.0);
        assert_eq!(pooled[0].distance_um, Some(3.5));
        assert!((pooled[0].value_norm.unwrap() - 1.6).abs() < 1e-12);
        // The bulk rows (6.5 and 7.5 µm: 1.0 and 3.0) stray up to 2.0 from their mean: the 1.8 is no
        // higher than the bulk's own scatter.
        assert_eq!(single[0].bulk_excursion, Some(2.0));
        assert_eq!(single[0].above_bulk_noise, Some(false));
        let calm = area_profile(
            &[0.2, 1.4, 1.8, 1.2, 1.1, 1.0, 1.05, 0.97].map(|v| 0.5 * v),
            0.5,
            2,
        );
        let p = &calm.peaks(0.0)[0];
        assert!((p.bulk_excursion.unwrap() - 0.05).abs() < 1e-12);
        assert_eq!((p.distance_um, p.above_bulk_noise), (Some(2.5), Some(true)));
        // No surface in any row: the surface density has no bulk value to normalise by, so no peak.
        assert_eq!(single[1].quantity, "surface_density");
        assert_eq!((single[1].distance_um, single[1].value_norm), (None, None));
        assert_eq!(single[1].above_bulk_noise, None);
    }

    #[test]
    fn doubling_fractions_step_by_two_and_end_at_the_largest() {
        let e = doubling_fractions(2.0, 50.0);
        assert_eq!(e, vec![2.0, 4.0, 8.0, 16.0, 32.0, 50.0]);
        assert_eq!(doubling_fractions(10.0, 10.0), vec![10.0, 10.0]);
        // Membership: d_k ≤ d < d_(k+1), the last including its upper edge.
        let p = packing(
            100.0,
            &[([50.0; 3], 2.0), ([50.0; 3], 25.0), ([50.0; 3], 0.5)],
        );
        let mut s = settings(1.0, 0.5);
        s.fractions_um = e;
        let sp = Spheres::new(&p, &Frame::new(&p, 0, 0.0), &s);
        assert_eq!(sp.fraction, vec![1, 4, NO_FRACTION]);
    }

    /// A packing of cubes of edge `edge` (µm) at `centre`s, turned by `q`, in a box of edge 10: the body
    /// is the cube of volume π/6 (edge a = (π/6)^⅓), so r = edge / (2a).
    fn cubes(items: &[([f64; 3], f64, [f64; 4])]) -> Packing {
        use crate::geometry::packing::Pose;
        use crate::geometry::polyhedron::Polyhedron;
        let a = (PI / 6.0).cbrt();
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|i| [0, 1, 2].map(|k| if i >> k & 1 == 1 { 0.5 * a } else { -0.5 * a }))
            .collect();
        let shape = Polyhedron::hull(&corners).unwrap();
        let mut p = packing(
            10.0,
            &items
                .iter()
                .map(|(c, e, _)| (*c, e / (2.0 * a)))
                .collect::<Vec<_>>(),
        );
        p.grains = Some(Grains {
            shapes: vec![shape],
            poses: items
                .iter()
                .map(|(_, _, q)| Pose { shape: 0, q: *q })
                .collect(),
        });
        p
    }

    const UPRIGHT: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

    #[test]
    fn a_cube_grain_has_exact_sections_and_slabs() {
        // The unit cube x ∈ [1.6, 2.6] (y, z ∈ [4.5, 5.5]); planes at 0.25 + 0.5 j, slabs 0.5 wide.
        let p = cubes(&[([2.1, 5.0, 5.0], 1.0, UPRIGHT)]);
        let prof = analyse(&p, &settings(0.5, 0.25)).unwrap();
        for r in &prof.rows {
            let inside = (1.6..2.6).contains(&r.distance_um);
            assert_eq!(r.particle_sections, u64::from(inside), "{r:?}");
            let (area, perimeter) = if inside { (1.0, 4.0) } else { (0.0, 0.0) };
            assert!(
                (r.area_um2 - area).abs() < 1e-12 && (r.perimeter_um - perimeter).abs() < 1e-12
            );
            assert!((r.area_fraction().unwrap() - area / 200.0).abs() < 1e-14);
        }
        // Slab [1.5, 2.0]: 0.4 of the cube, its face x = 1.6 and four side strips 0.4 high; [2.0, 2.5]:
        // half the cube and four strips; [2.5, 3.0]: 0.1, the face x = 2.6 and strips 0.1 high.
        for (d, solid, surface) in [(1.75, 0.4, 2.6), (2.25, 0.5, 2.0), (2.75, 0.1, 1.4)] {
            let r = prof.rows.iter().find(|r| r.distance_um == d).unwrap();
            assert!(
                (r.slab_solid_um3 - solid).abs() < 1e-12,
                "{d}: {}",
                r.slab_solid_um3
            );
            assert!(
                (r.slab_surface_um2 - surface).abs() < 1e-12,
                "{d}: {}",
                r.slab_surface_um2
            );
            assert!((r.slab_volume_um3 - 100.0).abs() < 1e-12);
            assert!((r.fractions[0].slab_solid_um3 - solid).abs() < 1e-12);
        }
        // Cavalieri: the slabs hold the whole cube, volume 1 and surface 6.
        let solid: f64 = prof.rows.iter().map(|r| r.slab_solid_um3).sum();
        let surface: f64 = prof.rows.iter().map(|r| r.slab_surface_um2).sum();
        assert!(
            (solid - 1.0).abs() < 1e-12 && (surface - 6.0).abs() < 1e-12,
            "{solid} {surface}"
        );
        // Equivalent diameter (6/π)^⅓ = 1.24 µm: fraction 0 of [1, 3].
        let r = prof.rows.iter().find(|r| r.distance_um == 2.25).unwrap();
        assert_eq!(r.fractions[0].particle_sections, 1);
        assert!((r.fractions[0].area_um2 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_cube_on_its_body_diagonal_is_cut_in_the_regular_hexagon() {
        // The body diagonal (1, 1, 1) turned onto x; the plane through the centre (x = 5, the box's middle
        // plane) cuts the regular hexagon of side √2/2: area 3√3/4, perimeter 3√2.
        let from = glamx::DVec3::ONE.normalize();
        let q = glamx::DQuat::from_rotation_arc(from, glamx::DVec3::X);
        let p = cubes(&[([5.0, 5.0, 5.0], 1.0, [q.w, q.x, q.y, q.z])]);
        let prof = analyse(&p, &settings(0.5, 0.0)).unwrap();
        let r = prof.rows.last().unwrap();
        assert_eq!((r.distance_um, r.planes), (5.0, 1));
        assert!(
            (r.area_um2 - 0.75 * 3f64.sqrt()).abs() < 1e-12,
            "{}",
            r.area_um2
        );
        assert!((r.perimeter_um - 3.0 * 2f64.sqrt()).abs() < 1e-12);
        // Off the centre by t/√3 along the diagonal, t < 1 from a corner: the triangle of side t√2.
        let p = cubes(&[(
            [5.0 + 0.4 * 3f64.sqrt(), 5.0, 5.0],
            1.0,
            [q.w, q.x, q.y, q.z],
        )]);
        let prof = analyse(&p, &settings(0.5, 0.0)).unwrap();
        let r = prof.rows.last().unwrap();
        let t = 1.5 - 1.2;
        assert!(
            (r.area_um2 - 3f64.sqrt() / 2.0 * t * t).abs() < 1e-12,
            "{}",
            r.area_um2
        );
        assert!((r.perimeter_um - 3.0 * 2f64.sqrt() * t).abs() < 1e-12);
        // The slabs tile the cube: volume 1, surface 6 (the slabs are folded: both halves of the box).
        let solid: f64 = prof.rows.iter().map(|r| r.slab_solid_um3).sum();
        let surface: f64 = prof.rows.iter().map(|r| r.slab_surface_um2).sum();
        assert!(
            (solid - 1.0).abs() < 1e-12 && (surface - 6.0).abs() < 1e-12,
            "{solid} {surface}"
        );
    }

    #[test]
    fn grains_crossing_the_window_edge_are_clipped_exactly() {
        // Window y, z ∈ [1, 9] (side margin 1). The unit cube y ∈ [0.75, 1.75]: 0.75 of each section inside,
        // its boundary there 0.75 + 1 + 0.75; of the cube, 0.75 of the volume and 4 of the surface (the
        // faces x = 1.6, 2.6 and z = 4.5, 5.5 at 0.75 each, y = 1.75 whole, y = 0.75 outside).
        let mut s = settings(0.5, 0.25);
        s.side_margin_um = 1.0;
        let p = cubes(&[([2.1, 1.25, 5.0], 1.0, UPRIGHT)]);
        let prof = analyse(&p, &s).unwrap();
        let r = prof.rows.iter().find(|r| r.distance_um == 2.25).unwrap();
        assert!((r.window_area_um2 - 128.0).abs() < 1e-12);
        assert!((r.area_um2 - 0.75).abs() < 1e-12 && (r.perimeter_um - 2.5).abs() < 1e-12);
        assert!((r.slab_volume_um3 - 64.0).abs() < 1e-12);
        let solid: f64 = prof.rows.iter().map(|r| r.slab_solid_um3).sum();
        let surface: f64 = prof.rows.iter().map(|r| r.slab_surface_um2).sum();
        assert!(
            (solid - 0.75).abs() < 1e-12 && (surface - 4.0).abs() < 1e-12,
            "{solid} {surface}"
        );
        // Turned 45° about x and centred on the window's edge y = 1: the diamond section is halved
        // (area 1/2, the two unit edges inside), and so are the volume and the surface.
        let q = [(PI / 8.0).cos(), (PI / 8.0).sin(), 0.0, 0.0];
        let p = cubes(&[([2.1, 1.0, 5.0], 1.0, q)]);
        let prof = analyse(&p, &s).unwrap();
        let r = prof.rows.iter().find(|r| r.distance_um == 2.25).unwrap();
        assert!((r.area_um2 - 0.5).abs() < 1e-12, "{}", r.area_um2);
        assert!((r.perimeter_um - 2.0).abs() < 1e-12, "{}", r.perimeter_um);
        let solid: f64 = prof.rows.iter().map(|r| r.slab_solid_um3).sum();
        let surface: f64 = prof.rows.iter().map(|r| r.slab_surface_um2).sum();
        assert!(
            (solid - 0.5).abs() < 1e-12 && (surface - 3.0).abs() < 1e-12,
            "{solid} {surface}"
        );
    }

    #[test]
    fn grain_fractions_and_sampling_are_exact() {
        // Cubes of edge 1 (equivalent diameter 1.24 µm) and 2 (2.48 µm) in fractions [1, 2) and [2, 4].
        let mut s = settings(0.5, 0.25);
        s.fractions_um = vec![1.0, 2.0, 4.0];
        s.points_per_side = 10;
        s.lines_per_direction = 10;
        let p = cubes(&[
            ([2.1, 2.0, 2.0], 1.0, UPRIGHT),
            ([2.1, 6.0, 6.0], 2.0, UPRIGHT),
        ]);
        let prof = analyse(&p, &s).unwrap();
        let r = prof.rows.iter().find(|r| r.distance_um == 2.25).unwrap();
        assert_eq!(
            (
                r.fractions[0].particle_sections,
                r.fractions[1].particle_sections
            ),
            (1, 1)
        );
        assert!((r.fractions[0].area_um2 - 1.0).abs() < 1e-12);
        assert!((r.fractions[1].area_um2 - 4.0).abs() < 1e-12);
        assert!((r.fraction_slab_volume(1).unwrap() - 2.0 / 100.0).abs() < 1e-12);
        assert!((r.area_um2 - 5.0).abs() < 1e-12 && (r.perimeter_um - 12.0).abs() < 1e-12);
        // Points and lines 1 µm apart over a 10 × 10 window: the unit square holds one point and the square
        // of edge 2 four; one line of each direction crosses the first (covering 1, 2 crossings), two the
        // second (covering 2 each).
        assert_eq!((r.points, r.point_hits), (200, 5));
        assert_eq!(r.intercepts, 2 * (2 + 2 * 2));
        assert!((r.line_length_um - 400.0).abs() < 1e-12);
        assert!(
            (r.line_covered_um - 2.0 * (1.0 + 2.0 * 2.0)).abs() < 1e-9,
            "{}",
            r.line_covered_um
        );
        // The row pools the planes 2.25 µm from both walls (the second, at x = 7.75, cuts nothing).
        assert_eq!(r.planes, 2);
    }

    #[test]
    fn settings_that_leave_no_window_or_no_bulk_name_their_key() {
        let p = packing(10.0, &[]);
        let mut s = settings(0.5, 0.25);
        s.side_margin_um = 5.0;
        assert_eq!(s.check(&p).unwrap_err().0, "sections.side_margin_um");
        let mut s = settings(0.5, 0.25);
        s.bulk_from_um = 6.0;
        assert_eq!(s.check(&p).unwrap_err().0, "sections.bulk_from_um");
        let mut s = settings(0.5, 0.25);
        s.offset_um = 0.5;
        assert_eq!(s.check(&p).unwrap_err().0, "sections.offset_um");
    }
}
