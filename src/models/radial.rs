//! The ITZ around a spherical aggregate grain: exact radial profiles in spherical shells, and the
//! apparent ITZ that isotropic uniform random (IUR) sections of the specimen show.
//!
//! **Radial profiles.** The paste around a grain of radius R (centre c) is divided into shells of
//! thickness h at distances δ ∈ [i h, (i + 1) h) from the grain's surface, i.e. R + i h ≤ |p − c| <
//! R + (i + 1) h, out to `reach` (every shell lies wholly in the box, `margin` clear of its walls). For each
//! shell, exactly from the spheres (closed forms of [`crate::geometry::interface`]):
//!
//! * the solid volume inside it, the difference of two ball–ball lens volumes (radius ρ ball about c
//!   against the particle), and the particle surface inside it, the difference of two spherical zones
//!   2πr²(1 + cos θ*);
//! * V_V = solid / shell volume, with shell volume 4π((R + b)³ − (R + a)³)/3; S_V = surface / shell
//!   volume (1/µm); the mean free path λ = 4(1 − V_V)/S_V (µm) and the bond capacity λ⁻³ (µm⁻³);
//! * V_V of each size fraction alone (fraction k: d_k ≤ d < d_{k+1}, the last one closed).
//!
//! The sums count each sphere whole: exact for non-overlapping spheres (the packer's output), overlapped
//! volume counted twice otherwise (as the slab columns of the planar sections).
//!
//! **Bulk, normalisation, ITZ** as for the planar profiles ([`crate::models::stereology`]): the bulk pools
//! the shells at δ ≥ `bulk_from` (sums of volumes and surfaces, then the formulas), `*_norm` = value /
//! bulk value, and the ITZ thickness of a quantity is the smallest shell distance from which on the
//! normalised profile, pooled over a moving window of `smoothing` µm (narrowed near δ = 0 and near the
//! reach so it stays symmetric), stays within 1 ± `tolerance` up to the bulk region (None: not settled).
//!
//! **Random sections.** An IUR plane hitting the box has a normal n uniform on the sphere and an offset p
//! uniform over the box's extent along n, [min n·x, max n·x] over its corners (Miles; Baddeley & Vedel
//! Jensen, *Stereology for Statisticians*, 2005, ch. 4). It cuts the grain when its signed offset from
//! the grain centre, h = p − n·c, has |h| < R: in a circle of apparent radius a = √(R² − h²). A particle
//! of radius r whose centre is at t = n·(s − c) − h from the plane is cut in a circle of radius √(r² − t²)
//! at in-plane distance √(|s − c|² − (n·(s − c))²) from the grain circle's centre. The plane is measured
//! in annuli of width h at distances s from the grain circle's edge, exactly (disc–disc lens areas and
//! arc lengths inside a disc): A_A, L_A, S_V = (4/π)L_A, λ, λ⁻³, out to the disc of radius √(ρ_max² − h²)
//! in which the ball of radius ρ_max = R + reach meets the plane (so the annuli stay clear of the box
//! walls as the shells do). The plane's apparent ITZ is the same definition on its own profile, normalised
//! by its own bulk (annuli at s ≥ `bulk_from`), as an experimentalist measures one section.
//!
//! A shell of thickness t around the grain is cut by a plane at offset h in an annulus of width
//! √((R + t)² − h²) − √(R² − h²) ≥ t; for h uniform on [0, R) (IUR planes hitting the grain) its mean is
//! [½(R√((R+t)² − R²) + (R+t)² asin(R/(R+t))) − πR²/4]/R, which tends to (π/2) t for t ≪ R: the
//! ≈ 1.5× overestimate of random sections that the seed paper quotes from Stroeven (section 3.3).
//!
//! Randomness: one ChaCha8 stream ([`SECTIONS_STREAM`]) draws the planes in order; the planes are then
//! measured in parallel and collected in order, so results do not depend on the thread count. Lengths in
//! µm.

use std::f64::consts::PI;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::geometry::interface::{
    Grain, ball_lens_volume, circle_length_inside_disc, disc_lens_area, sphere_area_inside_ball,
};
use crate::geometry::packing::Packing;
use crate::models::stereology::{
    bond_capacity, mean_free_path, pooling_windows, settling_distance,
};

/// The ChaCha stream the random section planes are drawn from (RSA uses 1, hydration 5).
pub const SECTIONS_STREAM: u64 = 7;

/// Resolved settings of the radial profiles (µm).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Shell (annulus) thickness h.
    pub spacing_um: f64,
    /// The outermost shell ends this far from the grain's surface.
    pub reach_um: f64,
    /// Shells at δ ≥ this are the bulk.
    pub bulk_from_um: f64,
    /// Size-fraction edges (diameters, increasing).
    pub fractions_um: Vec<f64>,
    /// ITZ: the normalised profile stays within 1 ± this.
    pub tolerance: f64,
    /// ITZ: moving window the profile is pooled over first.
    pub smoothing_um: f64,
}

impl Settings {
    /// Size-fraction bounds (d_lo, d_hi).
    pub fn fraction_bounds(&self) -> Vec<(f64, f64)> {
        self.fractions_um.windows(2).map(|w| (w[0], w[1])).collect()
    }
}

/// Whether a profile is of 3-D shells or of annuli in a plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dim {
    Shells,
    Annuli,
}

/// One shell (or annulus) and what the particles put in it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Shell {
    /// Distance of its middle from the grain's surface (or the grain circle's edge), µm.
    pub distance_um: f64,
    pub from_um: f64,
    pub to_um: f64,
    /// Its volume (µm³) or area (µm²).
    pub measure: f64,
    /// Particle volume (µm³) or area (µm²) inside it.
    pub solid: f64,
    /// Particle surface (µm²) or perimeter (µm) inside it.
    pub boundary: f64,
    /// Particles (or circles) with some volume (area) in it.
    pub particles: u64,
    /// Per size fraction: particles and solid.
    pub fractions: Vec<(u64, f64)>,
}

impl Shell {
    fn add(&mut self, o: &Shell) {
        self.measure += o.measure;
        self.solid += o.solid;
        self.boundary += o.boundary;
        self.particles += o.particles;
        for (a, b) in self.fractions.iter_mut().zip(&o.fractions) {
            a.0 += b.0;
            a.1 += b.1;
        }
    }
}

/// A profile quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    VolumeFraction,
    SurfaceDensity,
    MeanFreePath,
    BondCapacity,
    /// Volume fraction of size fraction k alone.
    Fraction(usize),
}

impl Quantity {
    /// The quantities of `radial_profile.csv`, in column order.
    pub const MAIN: [Quantity; 4] = [
        Quantity::VolumeFraction,
        Quantity::SurfaceDensity,
        Quantity::MeanFreePath,
        Quantity::BondCapacity,
    ];

    /// Column name (a fraction: `fraction_<lo>-<hi>um`, as in the planar ITZ table).
    pub fn name(self, fractions: &[(f64, f64)]) -> String {
        match self {
            Quantity::VolumeFraction => "volume_fraction".into(),
            Quantity::SurfaceDensity => "surface_density".into(),
            Quantity::MeanFreePath => "mean_free_path_um".into(),
            Quantity::BondCapacity => "bond_capacity".into(),
            Quantity::Fraction(k) => {
                let (a, b) = fractions[k];
                format!("fraction_{a}-{b}um")
            }
        }
    }
}

/// A radial profile: shells (or annuli) from the interface outwards, and their bulk.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    pub dim: Dim,
    pub rows: Vec<Shell>,
    pub bulk: Shell,
    pub bulk_rows: usize,
    /// The outer end of the last row (µm from the interface).
    pub reach_um: f64,
    pub bulk_from_um: f64,
    pub fractions: Vec<(f64, f64)>,
}

impl Profile {
    /// The value of `q` in `row`; None where undefined (an empty row's λ, a full row's λ⁻³).
    pub fn value(&self, q: Quantity, row: &Shell) -> Option<f64> {
        if row.measure <= 0.0 {
            return None;
        }
        let vv = row.solid / row.measure;
        let sv = match self.dim {
            Dim::Shells => row.boundary / row.measure,
            Dim::Annuli => 4.0 / PI * row.boundary / row.measure,
        };
        match q {
            Quantity::VolumeFraction => Some(vv),
            Quantity::SurfaceDensity => Some(sv),
            Quantity::MeanFreePath => mean_free_path(vv, sv),
            Quantity::BondCapacity => bond_capacity(vv, sv),
            Quantity::Fraction(k) => Some(row.fractions[k].1 / row.measure),
        }
    }

    /// Value / bulk value of `q` in `row`.
    pub fn normalised(&self, q: Quantity, row: &Shell) -> Option<f64> {
        let b = self.value(q, &self.bulk)?;
        (b != 0.0).then_some(self.value(q, row)? / b)
    }

    /// The rows pooled over a moving window of `width` µm (see [`pooling_windows`]).
    pub fn smoothed(&self, width: f64) -> Vec<Shell> {
        let distances: Vec<f64> = self.rows.iter().map(|r| r.distance_um).collect();
        pooling_windows(&distances, width, self.reach_um)
            .into_iter()
            .zip(&self.rows)
            .map(|(window, r)| {
                let mut s = Shell {
                    distance_um: r.distance_um,
                    from_um: r.from_um,
                    to_um: r.to_um,
                    fractions: vec![(0, 0.0); r.fractions.len()],
                    ..Shell::default()
                };
                for k in window {
                    s.add(&self.rows[k]);
                }
                s
            })
            .collect()
    }

    /// The quantities whose ITZ thickness is reported: the main ones, then each size fraction.
    pub fn itz_quantities(&self) -> Vec<Quantity> {
        Quantity::MAIN
            .into_iter()
            .chain((0..self.fractions.len()).map(Quantity::Fraction))
            .collect()
    }

    /// The ITZ thickness of `q`: the smallest distance from which on the pooled normalised profile stays
    /// within 1 ± `tolerance` up to the bulk region (None: it does not).
    pub fn itz(&self, q: Quantity, tolerance: f64, smoothing_um: f64) -> Option<f64> {
        let mut rows = self.smoothed(smoothing_um);
        let near = rows
            .iter()
            .filter(|r| r.distance_um < self.bulk_from_um)
            .count();
        rows.truncate(near.max(1));
        let distances: Vec<f64> = rows.iter().map(|r| r.distance_um).collect();
        let norm: Vec<Option<f64>> = rows.iter().map(|r| self.normalised(q, r)).collect();
        settling_distance(&distances, &norm, tolerance)
    }
}

/// Fraction index of diameter `d` for the edges `e` (the last fraction closed); None outside.
fn fraction_of(d: f64, e: &[f64]) -> Option<usize> {
    let n = e.len().checked_sub(1)?;
    if n == 0 || d < e[0] || d > e[n] {
        return None;
    }
    Some((0..n).find(|&k| d < e[k + 1]).unwrap_or(n - 1))
}

/// Accumulates bodies `(centre distance, radius, fraction)` into `n` rows of width `h` starting at radius
/// `inner` (the grain or the grain circle) by the exact cumulative measures of `dim`.
fn accumulate(
    dim: Dim,
    inner: f64,
    h: f64,
    n: usize,
    nfrac: usize,
    bodies: impl Iterator<Item = (f64, f64, Option<usize>)>,
) -> Vec<Shell> {
    let radius = |i: usize| inner + i as f64 * h;
    let mut rows: Vec<Shell> = (0..n)
        .map(|i| {
            let (a, b) = (radius(i), radius(i + 1));
            Shell {
                distance_um: (i as f64 + 0.5) * h,
                from_um: i as f64 * h,
                to_um: (i + 1) as f64 * h,
                measure: match dim {
                    Dim::Shells => 4.0 / 3.0 * PI * (b.powi(3) - a.powi(3)),
                    Dim::Annuli => PI * (b * b - a * a),
                },
                fractions: vec![(0, 0.0); nfrac],
                ..Shell::default()
            }
        })
        .collect();
    for (d, r, k) in bodies {
        let first = ((d - r - inner) / h).floor().max(0.0);
        let last = ((d + r - inner) / h).ceil().min(n as f64);
        if first >= last {
            continue;
        }
        let (first, last) = (first as usize, last as usize);
        let measures = |rho: f64| match dim {
            Dim::Shells => (
                ball_lens_volume(rho, r, d),
                sphere_area_inside_ball(r, d, rho),
            ),
            Dim::Annuli => (
                disc_lens_area(rho, r, d),
                circle_length_inside_disc(r, d, rho),
            ),
        };
        let mut below = measures(radius(first));
        for (i, row) in rows.iter_mut().enumerate().take(last).skip(first) {
            let above = measures(radius(i + 1));
            let (solid, boundary) = (above.0 - below.0, above.1 - below.1);
            below = above;
            // Rounding leaves ~1e-16 r³ in a shell the sphere only touches: not a particle of it.
            if solid > 1e-12 * r.powi(3) {
                row.solid += solid;
                row.boundary += boundary;
                row.particles += 1;
                if let Some(k) = k {
                    row.fractions[k].0 += 1;
                    row.fractions[k].1 += solid;
                }
            }
        }
    }
    rows
}

/// Pools the rows at distances ≥ `bulk_from` into the bulk and makes the profile.
fn profile(dim: Dim, rows: Vec<Shell>, reach: f64, s: &Settings) -> Profile {
    let fractions = s.fraction_bounds();
    let mut bulk = Shell {
        fractions: vec![(0, 0.0); fractions.len()],
        ..Shell::default()
    };
    let mut bulk_rows = 0;
    for r in rows
        .iter()
        .filter(|r| r.distance_um >= s.bulk_from_um * (1.0 - 1e-12))
    {
        bulk.add(r);
        bulk_rows += 1;
    }
    Profile {
        dim,
        rows,
        bulk,
        bulk_rows,
        reach_um: reach,
        bulk_from_um: s.bulk_from_um,
        fractions,
    }
}

/// The radial profile of `packing` around `grain` in shells of `s.spacing_um` out to `s.reach_um`.
pub fn shells(packing: &Packing, grain: &Grain, s: &Settings) -> Profile {
    let n = (s.reach_um / s.spacing_um + 1e-9).floor() as usize;
    let bodies = packing.spheres.iter().map(|p| {
        (
            grain.centre_distance(p.center),
            p.radius,
            fraction_of(2.0 * p.radius, &s.fractions_um),
        )
    });
    let nfrac = s.fraction_bounds().len();
    let rows = accumulate(Dim::Shells, grain.radius, s.spacing_um, n, nfrac, bodies);
    profile(Dim::Shells, rows, n as f64 * s.spacing_um, s)
}

/// One random plane: its unit normal and its offset from the grain centre along it, h (µm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: [f64; 3],
    pub offset_um: f64,
}

/// `count` IUR planes hitting the box of `packing`, as offsets from `grain`'s centre, drawn in order from
/// stream [`SECTIONS_STREAM`] of `seed`.
pub fn random_planes(packing: &Packing, grain: &Grain, count: usize, seed: u64) -> Vec<Plane> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(SECTIONS_STREAM);
    (0..count)
        .map(|_| {
            let z: f64 = rng.random_range(-1.0..1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let rho = (1.0 - z * z).sqrt();
            let n = [rho * phi.cos(), rho * phi.sin(), z];
            // The box's extent along n: its corners' projections.
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for corner in 0..8 {
                let x: f64 = (0..3)
                    .map(|k| {
                        let c = if corner >> k & 1 == 0 {
                            packing.box_min[k]
                        } else {
                            packing.box_max[k]
                        };
                        n[k] * c
                    })
                    .sum();
                lo = lo.min(x);
                hi = hi.max(x);
            }
            let p: f64 = rng.random_range(lo..hi);
            let c: f64 = (0..3).map(|k| n[k] * grain.centre[k]).sum();
            Plane {
                normal: n,
                offset_um: p - c,
            }
        })
        .collect()
}

/// What one plane that cuts the grain shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    /// Index of the plane among those drawn.
    pub plane: usize,
    pub offset_um: f64,
    /// The grain circle's radius √(R² − h²).
    pub grain_radius_um: f64,
    /// The annuli around the grain circle.
    pub profile: Profile,
}

/// The annulus profile of `plane` (which must cut the grain, |h| < R).
pub fn section(packing: &Packing, grain: &Grain, plane: &Plane, s: &Settings) -> Profile {
    let h = plane.offset_um;
    let a = (grain.radius.powi(2) - h * h).max(0.0).sqrt();
    let outer = ((grain.radius + s.reach_um).powi(2) - h * h).sqrt();
    let reach = outer - a;
    let n = (reach / s.spacing_um + 1e-9).floor() as usize;
    let nv = plane.normal;
    let bodies = packing.spheres.iter().filter_map(|p| {
        let v = [0, 1, 2].map(|k| p.center[k] - grain.centre[k]);
        let along: f64 = (0..3).map(|k| nv[k] * v[k]).sum();
        let t = along - h;
        if t.abs() >= p.radius {
            return None;
        }
        let d2: f64 = v.iter().map(|x| x * x).sum::<f64>() - along * along;
        Some((
            d2.max(0.0).sqrt(),
            (p.radius * p.radius - t * t).sqrt(),
            fraction_of(2.0 * p.radius, &s.fractions_um),
        ))
    });
    let nfrac = s.fraction_bounds().len();
    let rows = accumulate(Dim::Annuli, a, s.spacing_um, n, nfrac, bodies);
    profile(Dim::Annuli, rows, n as f64 * s.spacing_um, s)
}

/// The sections of the planes that cut the grain, in plane order (measured in parallel).
pub fn sections(packing: &Packing, grain: &Grain, planes: &[Plane], s: &Settings) -> Vec<Section> {
    planes
        .par_iter()
        .enumerate()
        .filter(|(_, p)| p.offset_um.abs() < grain.radius)
        .map(|(i, p)| Section {
            plane: i,
            offset_um: p.offset_um,
            grain_radius_um: (grain.radius.powi(2) - p.offset_um.powi(2)).sqrt(),
            profile: section(packing, grain, p, s),
        })
        .collect()
}

/// The apparent profile of a series of sections: their annuli at the same distance s from the grain
/// circle's edge summed (areas, perimeters) over the planes, out to the shortest plane's reach (that of
/// the plane through the grain centre, δ_max), bulk from `s.bulk_from_um`. None without sections.
pub fn pooled(sections: &[Section], s: &Settings) -> Option<Profile> {
    let n = sections.iter().map(|c| c.profile.rows.len()).min()?;
    let mut rows: Vec<Shell> = sections[0].profile.rows[..n].to_vec();
    for c in &sections[1..] {
        for (a, b) in rows.iter_mut().zip(&c.profile.rows) {
            a.add(b);
        }
    }
    Some(profile(Dim::Annuli, rows, n as f64 * s.spacing_um, s))
}

/// The apparent width of a shell of thickness `t` around a sphere of radius `r` on a plane at offset `h`
/// (|h| < r): √((r + t)² − h²) − √(r² − h²).
pub fn apparent_thickness(r: f64, t: f64, h: f64) -> f64 {
    ((r + t).powi(2) - h * h).sqrt() - (r * r - h * h).sqrt()
}

/// Its mean over offsets uniform on [0, r): (1/r) ∫₀^r [√((r+t)² − h²) − √(r² − h²)] dh.
pub fn mean_apparent_thickness(r: f64, t: f64) -> f64 {
    let a = r + t;
    let outer = 0.5 * (r * (a * a - r * r).sqrt() + a * a * (r / a).asin());
    (outer - PI * r * r / 4.0) / r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::packing::Sphere;

    fn settings(h: f64, reach: f64, bulk: f64) -> Settings {
        Settings {
            spacing_um: h,
            reach_um: reach,
            bulk_from_um: bulk,
            fractions_um: vec![1.0, 100.0],
            tolerance: 0.05,
            smoothing_um: 0.0,
        }
    }

    fn packing(spheres: Vec<(f64, f64, f64, f64)>) -> Packing {
        Packing {
            box_min: [0.0; 3],
            box_max: [100.0; 3],
            spheres: spheres
                .into_iter()
                .enumerate()
                .map(|(i, (x, y, z, r))| Sphere {
                    id: i as u64,
                    center: [x, y, z],
                    radius: r,
                })
                .collect(),
            grains: None,
        }
    }

    #[test]
    fn one_sphere_in_the_shells_keeps_its_volume_and_surface() {
        let grain = Grain::centred([0.0; 3], [100.0; 3], 20.0);
        // A sphere of r = 3 whose centre is 27 µm from the grain's centre spans δ ∈ [4, 10].
        let p = packing(vec![(50.0 + 27.0 * 0.6, 50.0 + 27.0 * 0.8, 50.0, 3.0)]);
        let s = settings(1.0, 20.0, 15.0);
        let prof = shells(&p, &grain, &s);
        let solid: f64 = prof.rows.iter().map(|r| r.solid).sum();
        let surface: f64 = prof.rows.iter().map(|r| r.boundary).sum();
        assert!((solid - 36.0 * PI).abs() < 1e-9, "{solid}");
        assert!((surface - 36.0 * PI).abs() < 1e-9, "{surface}");
        assert_eq!(prof.rows.iter().filter(|r| r.particles > 0).count(), 6);
        // The zone between ρ = 24 and 25 (δ 4–5): Archimedes, 2πr × height of the zone inside the
        // sphere, from its nearest point at ρ = 24 to the plane where |p − c| = 25 meets it,
        // x = (25² + 27² − 3²)/(2·27) from the grain centre.
        let x = (625.0 + 729.0 - 9.0) / 54.0;
        assert!((prof.rows[4].boundary - 2.0 * PI * 3.0 * (x - 24.0)).abs() < 1e-9);
        // Shell measure: 4π(25³ − 24³)/3.
        assert!((prof.rows[4].measure - 4.0 / 3.0 * PI * (15625.0 - 13824.0)).abs() < 1e-6);
        assert!(prof.rows[11].particles == 0 && prof.bulk_rows == 5);
    }

    #[test]
    fn a_simple_cubic_lattice_far_from_the_grain_gives_its_volume_fraction() {
        // Unit spheres on a cubic lattice of spacing 3 around a tiny grain: over thick shells V_V tends
        // to 4π/81 and S_V to 4π/27 (exact cases), λ to 7.26103.
        let mut spheres = Vec::new();
        for i in 0..33 {
            for j in 0..33 {
                for k in 0..33 {
                    let c = |n: i32| 1.5 + 3.0 * n as f64;
                    spheres.push((c(i), c(j), c(k), 1.0));
                }
            }
        }
        let mut p = packing(spheres);
        p.box_max = [99.0; 3];
        let grain = Grain::centred([0.0; 3], [99.0; 3], 0.01);
        let s = settings(40.0, 40.0, 0.0);
        let prof = shells(&p, &grain, &s);
        let vv = prof.value(Quantity::VolumeFraction, &prof.bulk).unwrap();
        let sv = prof.value(Quantity::SurfaceDensity, &prof.bulk).unwrap();
        assert!((vv / (4.0 * PI / 81.0) - 1.0).abs() < 0.01, "{vv}");
        assert!((sv / (4.0 * PI / 27.0) - 1.0).abs() < 0.01, "{sv}");
    }

    /// A concentric layer of thickness t (a sphere of radius R + t about the grain centre) inside a
    /// sphere that covers the whole measured region: the sums count both, so V_V = 2 in the layer and
    /// 1 beyond: an exact step at δ = t in 3-D, and at the apparent width on a plane.
    fn layered(r: f64, t: f64) -> (Packing, Grain) {
        let p = packing(vec![(50.0, 50.0, 50.0, r + t), (50.0, 50.0, 50.0, 49.0)]);
        (p, Grain::centred([0.0; 3], [100.0; 3], r))
    }

    #[test]
    fn the_itz_of_an_exact_step_is_its_thickness() {
        let (p, grain) = layered(10.0, 3.0);
        let s = settings(0.1, 20.0, 10.0);
        let prof = shells(&p, &grain, &s);
        // The first shell whose value is within the band lies at most 1.5 shells past the step.
        let itz = prof.itz(Quantity::VolumeFraction, 0.05, 0.0).unwrap();
        assert!(itz > 3.0 && itz <= 3.0 + 0.15 + 1e-9, "{itz}");
        // Pooling over a window w moves a step outwards by about w/2: here to where one of the 21
        // pooled shells (1/21 < the tolerance 0.05) still lies in the layer.
        let itz = prof.itz(Quantity::VolumeFraction, 0.05, 2.0).unwrap();
        assert!((itz - 3.95).abs() < 1e-9, "{itz}");
    }

    #[test]
    fn planes_at_known_offsets_show_the_closed_form_apparent_thickness() {
        let (r, t) = (10.0, 3.0);
        let (p, grain) = layered(r, t);
        let s = settings(0.02, 20.0, 12.0);
        for h in [0.0, 3.0, 6.0, 8.0, 9.5, 9.9] {
            for normal in [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]] {
                let plane = Plane {
                    normal,
                    offset_um: h,
                };
                let prof = section(&p, &grain, &plane, &s);
                let got = prof.itz(Quantity::VolumeFraction, 0.05, 0.0).unwrap();
                let exact = apparent_thickness(r, t, h);
                // Within 1.5 annuli past the step (see the 3-D case).
                assert!(
                    got > exact && got <= exact + 0.03 + 1e-9,
                    "h = {h}: {got} against {exact}"
                );
            }
        }
    }

    #[test]
    fn random_planes_give_the_mean_apparent_thickness_of_the_closed_form() {
        let (r, t) = (10.0, 3.0);
        let (p, grain) = layered(r, t);
        let s = settings(0.05, 20.0, 12.0);
        let planes = random_planes(&p, &grain, 3000, 4);
        // IUR planes through the box: offsets from the grain centre uniform, so about 2R / (mean box
        // extent) of them cut it, and |h| is uniform on [0, R) among those.
        let cut = sections(&p, &grain, &planes, &s);
        assert!(cut.len() > 200, "{}", cut.len());
        let got: Vec<f64> = cut
            .iter()
            .map(|c| c.profile.itz(Quantity::VolumeFraction, 0.05, 0.0).unwrap())
            .collect();
        let mean = got.iter().sum::<f64>() / got.len() as f64;
        let exact = mean_apparent_thickness(r, t);
        // Standard error of the mean of a variable within [t, √((R+t)² − R²)] over > 200 planes.
        assert!(
            (mean - exact).abs() < 0.05 * exact,
            "{mean} against {exact}"
        );
        // The closed-form mean against direct quadrature of the apparent thickness.
        let n = 100_000;
        let quad: f64 = (0..n)
            .map(|i| apparent_thickness(r, t, r * (i as f64 + 0.5) / n as f64))
            .sum::<f64>()
            / n as f64;
        assert!((quad - exact).abs() < 1e-3, "{quad} {exact}");
        // For a thin shell the bias tends to π/2 (Stroeven's "about 50 % too high").
        assert!((mean_apparent_thickness(1000.0, 1.0) - PI / 2.0).abs() < 0.05);
    }

    #[test]
    fn the_pooled_apparent_profile_weighs_each_plane_by_its_annulus_area() {
        // On the exact step, annulus i of plane p holds the layer when it lies inside s*(h_p): the pooled
        // V_V is 1 + (area of those annuli) / (area of all), each annulus π((a + s₂)² − (a + s₁)²).
        let (r, t) = (10.0, 3.0);
        let (p, grain) = layered(r, t);
        let s = settings(0.25, 20.0, 12.0);
        let planes: Vec<Plane> = [0.0, 4.0, 7.0, 9.0]
            .iter()
            .map(|&h| Plane {
                normal: [0.0, 0.0, 1.0],
                offset_um: h,
            })
            .collect();
        let cut = sections(&p, &grain, &planes, &s);
        let pool = pooled(&cut, &s).unwrap();
        assert_eq!(pool.rows.len(), 80);
        for (i, row) in pool.rows.iter().enumerate() {
            let (s1, s2) = (0.25 * i as f64, 0.25 * (i + 1) as f64);
            let (mut layer, mut all) = (0.0, 0.0);
            for h in [0.0f64, 4.0, 7.0, 9.0] {
                let a = (r * r - h * h).sqrt();
                let edge = apparent_thickness(r, t, h);
                let ring = |x: f64, y: f64| PI * ((a + y).powi(2) - (a + x).powi(2));
                all += ring(s1, s2);
                layer += ring(s1.min(edge), s2.min(edge));
            }
            let got = pool.value(Quantity::VolumeFraction, row).unwrap();
            assert!((got - (1.0 + layer / all)).abs() < 1e-9, "{i}: {got}");
        }
    }

    #[test]
    fn the_same_seed_draws_the_same_planes() {
        let (p, grain) = layered(10.0, 3.0);
        let a = random_planes(&p, &grain, 50, 9);
        assert_eq!(a, random_planes(&p, &grain, 50, 9));
        assert_ne!(a, random_planes(&p, &grain, 50, 10));
        assert!(
            a.iter()
                .all(|q| (q.normal.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-12)
        );
    }
}
