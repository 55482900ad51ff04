//! Configuration measures of a packing: nearest-neighbour gaps, pair correlation and contacts, overall,
//! per size fraction and against distance from the interface — the seed paper's case against RSA
//! (sections 1, 2.1, 3: rejection-based static methods bias nearest-neighbour distances and clustering,
//! more and more as density rises).
//!
//! **Nearest-neighbour gap** of sphere i: g_i = min_j (|x_i − x_j| − r_i − r_j), the surface-to-surface
//! distance to the closest other sphere (µm; negative when they overlap). Found with the cell grid by a
//! search radius doubled until a neighbour lies within it, so the cost is linear in N.
//!
//! **Pair correlation** with the container's edge handled exactly by the translation estimator (Ohser &
//! Mücklich, Statistical Analysis of Microstructures in Materials Science, 2000, ch. 4; Stoyan & Stoyan,
//! 1994): the centre of sphere i can only lie in its window W_i, the box shrunk by r_i on every side, so a
//! pair at separation vector h can only be seen with probability ∝ the set covariance
//! γ_ij(h) = |W_i ∩ (W_j − h)| = Π_k max(0, min(hi_i, hi_j − h_k) − max(lo_i, lo_j − h_k)). Each ordered pair
//! is weighted 1/γ_ij(h_ij) and the sum is divided by what independently placed spheres of the same radii
//! give, Σ_{i≠j} |shell| / (|W_i| |W_j|), |shell| = ∫_bin 4π s² ds; that sum is evaluated in O(N) from
//! Σ w_i r_i^p, w_i = 1/|W_i|. Two curves are written: `centres` bins the centre distance r (the classical
//! g(r); for equal spheres exactly the translation estimator of g), `gaps` bins the surface gap
//! h = r − r_i − r_j (|shell| = ∫_bin 4π (h + r_i + r_j)² dh), the form that is meaningful for polydisperse
//! packings. An ideal gas gives 1 for both; without the correction (every γ taken as the box volume) the
//! estimate falls below 1 with distance because the pairs reaching past the walls are missing. The
//! estimator assumes the centres are spread uniformly over their windows; the layering of a dense packing
//! against the walls (the ITZ itself) breaks that assumption within a few diameters of the walls, which
//! pulls the far tail of ĝ a few per cent below 1 in small boxes. Compare methods on equal boxes.
//! Around a grain (`[interface] shape = "sphere"`, centre c, radius R) a centre can lie neither in the grain
//! nor closer than r_i to it: W_i is the shrunk box B_i less the ball S_i = B(c, R + r_i), so
//! |W_i| = |B_i| − |S_i ∩ B_i| and, with A = B_i ∩ (B_j − h) and S_i, S_j inside their shrunk boxes (the
//! grain's clearance to the walls, which the scene checks),
//! γ_ij(h) = |A| − |S_i ∩ (B_j − h)| − |(S_j − h) ∩ B_i| + |S_i ∩ (S_j − h)|, the last term the lens of two
//! balls at distance |h| ([`crate::geometry::contacts::lens`]). The volume of a ball cut by a box is exact
//! (caps) while the ball reaches no edge of the box, else integrated over the height in the angle
//! z = R sin θ with the exact area of a disc cut by a rectangle (Gauss–Legendre, 4 × 8 nodes).
//! **Contacts**: a pair is in contact when its gap is at most `contact_tolerance · min(r_i, r_j)`; the
//! coordination number z_i counts a sphere's contacts; a **rattler** has z_i < 4, fewer than the d + 1
//! contacts a frictionless sphere needs to be held in place in 3-D.
//!
//! **Flocs** (clusters): the spheres connected through contacts, found by union–find over the contact
//! pairs (Tarjan, J. ACM 22 (1975) 215; path halving, union by size), so a lone sphere is a floc of size 1.
//! `clusters.csv` gives, for every size s = 1 … N (the number of spheres of a floc), the number of flocs of
//! that size and the share of the spheres' volume they hold (Σ over those flocs of Σ V_i, over Σ V_i of
//! the packing: the floc size distribution by volume, summing to 1); the manifest gives the fraction of the
//! spheres in the largest floc, the number of flocs and the weight-average floc size Σ s²/N (the size of the
//! floc a randomly picked sphere belongs to). One row per size, so the replicates of a case line up for
//! `sweep collect`. Attraction in the dynamic packer (`[pack.attraction]`) is what builds large flocs.
//!
//! **Against distance**: a sphere's distance to the interface is its centre's distance to the nearer of the
//! two box walls normal to `axis` (the folding of the stereology stage); spheres are binned by it. Around a
//! grain (`[interface] shape = "sphere"`) it is the distance of its centre to the grain's surface, out to
//! the box's farthest corner (the bins beyond the grain's clearance to the walls also hold spheres near
//! the box walls); `axis` is then not used.
//!
//! **Convex grains** (a packing with [`crate::geometry::packing::Grains`]) go through the same code, with
//! the grain's true surface in place of the sphere's:
//! * the **gap** of two grains is their surface-to-surface distance, negative the penetration depth (the
//!   length of the shortest translation that separates them), from parry's GJK/EPA
//!   ([`crate::geometry::contacts::GrainBodies`], single precision about the pair's first centroid: an
//!   error ~10⁻⁷ of the grain size). Candidates come from the same cell grid with each grain registered by
//!   its bounding sphere (radius 2r·max|v|): a pair whose bounding spheres are farther apart than the
//!   search distance cannot be nearer, so the doubling search and the cost linear in N are the spheres'.
//!   Contacts, coordination, rattlers and flocs follow from these gaps, with r the equivalent-volume
//!   radius in the tolerance `contact_tolerance · min(r_i, r_j)`; fractions are by the equivalent-volume
//!   diameter, distances from the interface those of the centroid.
//! * the **centres' g(r)** bins centroid distances. A grain's centroid can come as near a wall as its
//!   centroid depth ρ_i = the least distance from the centroid to a face plane (the minimum over
//!   directions of the support function about the centroid, reached when that face lies on the wall), so
//!   the window W_i is the box shrunk by ρ_i (around an aggregate grain, less the ball of radius R + ρ_i).
//!   The estimator assumes the centroids uniform over these windows, which a grain's centroid is not: it
//!   reaches depths between ρ_i and its bounding radius only in some orientations. Away from the walls
//!   (beyond a bounding radius) the windows do not matter; near them, read the tail as for spheres, with
//!   that extra caveat.
//! * the **`gaps` curve** bins the true surface gap h, normalised by what independently placed,
//!   isotropically oriented grains give: the pairs at gap ≤ h of grains i and j are those whose centroid
//!   offset lies in the parallel body (K_i ⊕ −K_j) ⊕ hB, whose volume averaged over isotropic relative
//!   orientations is Kihara's excluded volume (T. Kihara, Rev. Mod. Phys. 25 (1953) 831; the rotation sum
//!   formula, Schneider & Weil, Stochastic and Integral Geometry, 2008, Thm 6.1.1)
//!   V_ij(h) = V_i + V'_j + ½(S_i b̄'_j + S'_j b̄_i), with K_j grown by h (Steiner):
//!   V'_j = V_j + S_j h + 2π b̄_j h² + 4π h³/3, S'_j = S_j + 4π b̄_j h + 4π h², b̄'_j = b̄_j + 2h (S the
//!   surface area, b̄ the mean caliper diameter,
//!   [`crate::geometry::polyhedron::Polyhedron::mean_caliper_diameter`]). Its
//!   shell dV_ij/dh = S_i + S_j + 2π b̄_i b̄_j + 4π (b̄_i + b̄_j) h + 4π h² takes the place of the spheres'
//!   4π (h + r_i + r_j)² (which it is for balls: S = 4πr², b̄ = 2r), again from single sums. An ideal gas
//!   of randomly turned grains gives 1 (tested). Near a wall the grains turn (the orientation profile
//!   below), so the isotropic shell there is an approximation, as the uniform windows are.
//!
//! **Orientation** (grains only): `orientation_profile.csv` gives, per distance bin of
//! `configuration_profile.csv` (`distance_um` the bin centre), the mean of the second Legendre polynomial
//! P2(cos θ) = (3 cos² θ − 1)/2 over the grains whose centroids lie in it (`count`), θ the angle between
//! the grain's shortest body axis (body z, [`crate::geometry::polyhedron`]'s frame, turned into the world
//! by its quaternion) and the interface normal: the wall axis, or around an aggregate grain the radial
//! direction at the centroid. P2 is 1 when every shortest axis is along the normal (grains lying flat on
//! the wall), −½ when every one lies in the plane (grains standing on edge), and 0 on average for
//! isotropic orientations, with the standard error 1/√(5n) of n grains (the variance of P2 of a uniform
//! cos θ is 1/5). The manifest (`orientation_p2`) gives the mean, its standard error and the count in the
//! first bin, in the bulk (from half the largest distance) and over all grains. Spheres have no such file.

use std::io::Write;
use std::path::Path;

use glamx::DVec3;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use super::{PlotSpec, RunContext, Stage, to_table};
use crate::base::error::Result;
use crate::base::io::{cell, write_atomic, write_csv_rows};
use crate::geometry::contacts::{GrainBodies, RATTLER_BELOW};
use crate::geometry::grid::CellGrid;
use crate::geometry::interface::{Axis, Grain, Interface, Walls};
use crate::geometry::packing::Packing;
use crate::geometry::polyhedron::quat;
use crate::models::psd::check_edges;
use crate::scene::LoadedScene;

/// `[configuration]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConfigurationSettings {
    /// The axis normal to the two interface walls: "x", "y" or "z" (default "x").
    #[serde(default)]
    pub axis: Axis,
    /// Contact gap relative to the smaller radius (default 0.01).
    #[serde(default = "default_tolerance")]
    pub contact_tolerance: f64,
    /// Size-fraction edges in µm (default: edges a factor 2 apart from d_min up to d_max).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fractions_um: Option<Vec<f64>>,
    /// Histogram of nearest-neighbour gaps and of pair gaps: upper end (µm, default 10) and bins (100).
    #[serde(default = "default_gap_max")]
    pub gap_max_um: f64,
    /// Bins of the gap histograms (default 100).
    #[serde(default = "default_bins")]
    pub gap_bins: usize,
    /// Pair correlation of centres: largest distance (µm, default half the smallest box edge) and bins (200).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_max_um: Option<f64>,
    /// Bins of the pair correlation (default 200).
    #[serde(default = "default_r_bins")]
    pub r_bins: usize,
    /// Width of the distance bins of `configuration_profile.csv` (µm, default 2; at least 0.01).
    #[serde(default = "default_profile_bin")]
    pub profile_bin_um: f64,
}

fn default_tolerance() -> f64 {
    0.01
}
fn default_gap_max() -> f64 {
    10.0
}
fn default_bins() -> usize {
    100
}
fn default_r_bins() -> usize {
    200
}
fn default_profile_bin() -> f64 {
    2.0
}

/// The narrowest distance bin of `configuration_profile.csv`, µm (finer than any cement particle).
pub const MIN_PROFILE_BIN_UM: f64 = 0.01;

impl ConfigurationSettings {
    /// Checks the values, naming the key.
    pub fn validate(&self, scene: &LoadedScene) -> Result<()> {
        let key = |k: &str| format!("configuration.{k}");
        if self.profile_bin_um.is_finite() && self.profile_bin_um < MIN_PROFILE_BIN_UM {
            return Err(scene.value_error(
                &key("profile_bin_um"),
                format!(
                    "must be at least {MIN_PROFILE_BIN_UM} µm, got {}",
                    self.profile_bin_um
                ),
            ));
        }
        for (k, v) in [
            ("contact_tolerance", self.contact_tolerance),
            ("gap_max_um", self.gap_max_um),
            ("profile_bin_um", self.profile_bin_um),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(
                    scene.value_error(&key(k), format!("must be a finite number > 0, got {v}"))
                );
            }
        }
        if let Some(r) = self.r_max_um
            && !(r.is_finite() && r > 0.0)
        {
            return Err(scene.value_error(
                &key("r_max_um"),
                format!("must be a finite number > 0, got {r}"),
            ));
        }
        for (k, n) in [("gap_bins", self.gap_bins), ("r_bins", self.r_bins)] {
            if n == 0 || n > 100_000 {
                return Err(scene.value_error(&key(k), format!("must lie in 1–100000, got {n}")));
            }
        }
        if let Some(f) = &self.fractions_um {
            check_edges(f, 2).map_err(|m| scene.value_error(&key("fractions_um"), m))?;
        }
        Ok(())
    }
}

/// Size-fraction edges: given, or a factor 2 apart from the smallest to the largest diameter (the
/// stereology stage's rule, [`crate::models::stereology::doubling_fractions`]).
pub fn fraction_edges(given: Option<&[f64]>, packing: &Packing) -> Vec<f64> {
    if let Some(f) = given {
        return f.to_vec();
    }
    let d_min = packing
        .spheres
        .iter()
        .map(|s| 2.0 * s.radius)
        .fold(f64::INFINITY, f64::min);
    let d_max = packing
        .spheres
        .iter()
        .map(|s| 2.0 * s.radius)
        .fold(0.0, f64::max);
    crate::models::stereology::doubling_fractions(d_min, d_max)
}

/// Index of the fraction holding diameter d (the last fraction includes its upper edge).
fn fraction_of(edges: &[f64], d: f64) -> Option<usize> {
    let n = edges.len() - 1;
    if d < edges[0] * (1.0 - 1e-12) || d > edges[n] * (1.0 + 1e-12) {
        return None;
    }
    Some(
        edges
            .partition_point(|&e| e <= d)
            .saturating_sub(1)
            .min(n - 1),
    )
}

/// Per-sphere results.
#[derive(Debug, Clone)]
pub struct PerSphere {
    /// Nearest-neighbour gap (µm); +∞ for a lone sphere.
    pub nn_gap: Vec<f64>,
    /// Number of contacts.
    pub contacts: Vec<usize>,
    /// The floc of each sphere: the index of one sphere of its floc, the same for all of them.
    pub floc: Vec<usize>,
}

/// Disjoint sets of 0..n (union–find with path halving and union by size).
struct UnionFind {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a;
        self.size[a] += self.size[b];
    }
}

/// The floc size distribution of a packing.
#[derive(Debug, Clone, PartialEq)]
pub struct Flocs {
    /// `count[s]`: flocs of s spheres (index 0 unused).
    pub count: Vec<usize>,
    /// `volume[s]`: the share of the spheres' volume in flocs of s spheres.
    pub volume: Vec<f64>,
    /// Spheres in the largest floc.
    pub largest: usize,
}

/// The flocs of `packing` from the labels of [`per_sphere`].
pub fn flocs(packing: &Packing, floc: &[usize]) -> Flocs {
    let n = floc.len();
    let mut size = vec![0usize; n];
    let mut vol = vec![0.0; n];
    for (i, &f) in floc.iter().enumerate() {
        size[f] += 1;
        vol[f] += packing.spheres[i].volume();
    }
    let total: f64 = vol.iter().sum();
    let mut count = vec![0usize; n + 1];
    let mut volume = vec![0.0; n + 1];
    for (&s, &v) in size.iter().zip(&vol) {
        if s > 0 {
            count[s] += 1;
            volume[s] += v / total;
        }
    }
    Flocs {
        count,
        volume,
        largest: size.iter().copied().max().unwrap_or(0),
    }
}

/// Nearest-neighbour gaps and contact counts of every sphere, or of every grain (their surface gaps
/// parry's, see the module documentation).
pub fn per_sphere(packing: &Packing, tolerance: f64) -> PerSphere {
    let s = &packing.spheres;
    let n = s.len();
    let grains = GrainBodies::of(packing);
    // What each particle reaches from its centre: its radius, or its bounding sphere for a grain.
    let reach: Vec<f64> = match &grains {
        None => s.iter().map(|x| x.radius).collect(),
        Some(g) => g.bounds.iter().map(|b| b.radius).collect(),
    };
    // The surface gap of i and j, or None when it is beyond `limit` (a sphere pair's always).
    let gap_within = |i: usize, j: usize, limit: f64| -> Option<f64> {
        match &grains {
            None => Some(gap(&s[i], &s[j])),
            Some(g) => {
                // Ordered, so that the pair's distance is one number whichever grain asks.
                let (a, b) = (i.min(j), i.max(j));
                (gap(&g.bounds[a], &g.bounds[b]) <= limit)
                    .then(|| g.distance(a, b, limit))
                    .flatten()
            }
        }
    };
    let r_min = s.iter().map(|x| x.radius).fold(f64::INFINITY, f64::min);
    let mut grid = CellGrid::new(packing.box_min, packing.box_max, 2.0 * r_min);
    for (i, x) in s.iter().enumerate() {
        grid.insert(i as u32, x.center, reach[i]);
    }
    let box_diagonal = packing.box_size().iter().map(|l| l * l).sum::<f64>().sqrt();
    let mut stamp = vec![u32::MAX; n];
    let mut query = 0u32;
    let mut nn_gap = vec![f64::INFINITY; n];
    let mut contacts = vec![0usize; n];
    let mut sets = UnionFind::new(n);
    for (i, a) in s.iter().enumerate() {
        let mut search = r_min;
        loop {
            let mut best = f64::INFINITY;
            grid.neighbours(a.center, reach[i] + search, query, &mut stamp, |j| {
                let j = j as usize;
                if j != i
                    && let Some(g) = gap_within(i, j, search)
                {
                    best = best.min(g);
                }
            });
            query = query.wrapping_add(1);
            if best <= search || search > box_diagonal {
                nn_gap[i] = best;
                break;
            }
            search *= 2.0;
        }
        grid.neighbours(
            a.center,
            reach[i] + tolerance * a.radius,
            query,
            &mut stamp,
            |j| {
                let j = j as usize;
                let limit = tolerance * a.radius.min(s[j].radius);
                if j != i && gap_within(i, j, limit).is_some_and(|g| g <= limit) {
                    contacts[i] += 1;
                    sets.union(i, j);
                }
            },
        );
        query = query.wrapping_add(1);
    }
    let floc = (0..n).map(|i| sets.find(i)).collect();
    PerSphere {
        nn_gap,
        contacts,
        floc,
    }
}

fn gap(a: &crate::geometry::packing::Sphere, b: &crate::geometry::packing::Sphere) -> f64 {
    let d2: f64 = (0..3).map(|k| (a.center[k] - b.center[k]).powi(2)).sum();
    d2.sqrt() - a.radius - b.radius
}

/// The window of a sphere's centre: the box shrunk by its radius (per axis: lo, hi).
fn window(packing: &Packing, r: f64) -> [(f64, f64); 3] {
    [0, 1, 2].map(|k| (packing.box_min[k] + r, packing.box_max[k] - r))
}

/// Set covariance γ_ij(h) = |W_i ∩ (W_j − h)| of two box windows at separation h = x_j − x_i.
pub fn translation_covariance(wi: &[(f64, f64); 3], wj: &[(f64, f64); 3], h: [f64; 3]) -> f64 {
    (0..3)
        .map(|k| (wi[k].1.min(wj[k].1 - h[k]) - wi[k].0.max(wj[k].0 - h[k])).max(0.0))
        .product()
}

/// Set covariance γ_ij(h) of two windows that are boxes less a ball each: `wi` less the ball of radius
/// `ri` about `c`, `wj` less the ball of radius `rj` about `c` (each ball inside its box; see the module
/// documentation).
pub fn translation_covariance_outside_ball(
    wi: &[(f64, f64); 3],
    wj: &[(f64, f64); 3],
    c: [f64; 3],
    ri: f64,
    rj: f64,
    h: [f64; 3],
) -> f64 {
    let box_part = translation_covariance(wi, wj, h);
    if box_part <= 0.0 {
        return 0.0;
    }
    let shifted = |w: &[(f64, f64); 3]| -> [(f64, f64); 3] {
        [0, 1, 2].map(|k| (w[k].0 - h[k], w[k].1 - h[k]))
    };
    let cj = [0, 1, 2].map(|k| c[k] - h[k]);
    let d = h.iter().map(|x| x * x).sum::<f64>().sqrt();
    (box_part - ball_box_volume(c, ri, &shifted(wj)) - ball_box_volume(cj, rj, wi)
        + crate::geometry::contacts::lens(ri, rj, d))
    .max(0.0)
}

/// Volume of the ball of radius `r` about `c` inside the box `b` (per axis: lo, hi).
pub fn ball_box_volume(c: [f64; 3], r: f64, b: &[(f64, f64); 3]) -> f64 {
    use std::f64::consts::PI;
    // Signed distances from the centre to the faces, positive inside.
    let inside: [[f64; 2]; 3] = [0, 1, 2].map(|k| [c[k] - b[k].0, b[k].1 - c[k]]);
    if inside.iter().flatten().any(|&t| t <= -r) {
        return 0.0;
    }
    let cut: Vec<(usize, f64)> = (0..3)
        .flat_map(|k| (0..2).map(move |s| (k, s)))
        .map(|(k, s)| (k, inside[k][s]))
        .filter(|&(_, t)| t < r)
        .collect();
    let ball = 4.0 / 3.0 * PI * r.powi(3);
    // Caps beyond the faces: exact while no two of them meet inside the ball. Two faces of one axis never
    // do; of two axes, they meet when the ball reaches the region beyond both, at distance
    // √(max(t_a, 0)² + max(t_b, 0)²) from the centre.
    let meet = cut.iter().enumerate().any(|(a, &(ka, ta))| {
        cut[a + 1..]
            .iter()
            .any(|&(kb, tb)| ka != kb && ta.max(0.0).powi(2) + tb.max(0.0).powi(2) < r * r)
    });
    if !meet {
        let cap = |t: f64| {
            let height = r - t; // the cap beyond a face at distance t (t < 0: the centre is beyond it)
            PI * height * height * (3.0 * r - height) / 3.0
        };
        return ball - cut.iter().map(|&(_, t)| cap(t)).sum::<f64>();
    }
    ball_box_volume_integrated(c, r, b)
}

/// [`ball_box_volume`] by quadrature over the height: z = c_z + r sin θ, the exact area of the disc cut by
/// the box's rectangle at each node.
fn ball_box_volume_integrated(c: [f64; 3], r: f64, b: &[(f64, f64); 3]) -> f64 {
    // z = c_z + r sin θ over the part of the ball inside the box's z range.
    let z0 = (b[2].0 - c[2]).max(-r) / r;
    let z1 = (b[2].1 - c[2]).min(r) / r;
    if z1 <= z0 {
        return 0.0;
    }
    let (t0, t1) = (z0.clamp(-1.0, 1.0).asin(), z1.clamp(-1.0, 1.0).asin());
    let rect = [
        (b[0].0 - c[0], b[0].1 - c[0]),
        (b[1].0 - c[1], b[1].1 - c[1]),
    ];
    const PANELS: usize = 4;
    let width = (t1 - t0) / PANELS as f64;
    let mut v = 0.0;
    for p in 0..PANELS {
        let mid = t0 + (p as f64 + 0.5) * width;
        for (x, w) in GAUSS_LEGENDRE_8 {
            let theta = mid + 0.5 * width * x;
            let rho = r * theta.cos();
            v += w * 0.5 * width * disc_rectangle_area(rho, rect) * r * theta.cos();
        }
    }
    v
}

/// Nodes and weights of 8-point Gauss–Legendre quadrature on [−1, 1].
const GAUSS_LEGENDRE_8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

/// Area of the disc of radius `rho` about the origin inside the rectangle [x0, x1] × [y0, y1].
fn disc_rectangle_area(rho: f64, rect: [(f64, f64); 2]) -> f64 {
    if rho <= 0.0 {
        return 0.0;
    }
    // Area of the disc in [0, x] × [0, y] for x, y ≥ 0, extended as odd in x and in y.
    let quadrant = |x: f64, y: f64| -> f64 {
        let (ax, ay) = (x.abs().min(rho), y.abs().min(rho));
        let a = if ax * ax + ay * ay <= rho * rho {
            ax * ay
        } else {
            let h = |t: f64| {
                0.5 * (t * (rho * rho - t * t).max(0.0).sqrt() + rho * rho * (t / rho).asin())
            };
            let xs = (rho * rho - ay * ay).max(0.0).sqrt();
            ay * xs + h(ax) - h(xs)
        };
        a * x.signum() * y.signum()
    };
    let [(x0, x1), (y0, y1)] = rect;
    if x1 <= x0 || y1 <= y0 {
        return 0.0;
    }
    quadrant(x1, y1) - quadrant(x0, y1) - quadrant(x1, y0) + quadrant(x0, y0)
}

/// A histogram bin of a pair correlation: its range, the ordered pairs in it and the estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct PairBin {
    pub lo: f64,
    pub hi: f64,
    pub pairs: u64,
    pub g: f64,
}

/// What the pair correlations bin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairDistance {
    /// The centre distance r.
    Centres,
    /// The surface gap r − r_i − r_j.
    Gaps,
}

/// Pair correlation on `bins` bins over [0, max) (see the module documentation); `edge_corrected = false`
/// weights every pair by 1/|box| instead of 1/γ_ij, to show what the correction does. With a `grain` the
/// windows exclude it (and the box volume of the uncorrected estimate is less the grain's).
pub fn pair_correlation(
    packing: &Packing,
    kind: PairDistance,
    max: f64,
    bins: usize,
    edge_corrected: bool,
    grain: Option<&Grain>,
) -> Vec<PairBin> {
    let s = &packing.spheres;
    let grains = GrainBodies::of(packing);
    // How near a wall each centre can come: its radius, or a grain's centroid depth.
    let depth: Vec<f64> = match &grains {
        None => s.iter().map(|x| x.radius).collect(),
        Some(g) => (0..s.len()).map(|i| g.centroid_depth(i)).collect(),
    };
    // What a particle reaches from its centre: its radius, or its bounding sphere for a grain.
    let reach_of = |i: usize| grains.as_ref().map_or(s[i].radius, |g| g.bounds[i].radius);
    let r_big = (0..s.len()).map(reach_of).fold(0.0, f64::max);
    let reach = match kind {
        PairDistance::Centres => max,
        PairDistance::Gaps => max + 2.0 * r_big,
    };
    let windows: Vec<[(f64, f64); 3]> = depth.iter().map(|&r| window(packing, r)).collect();
    // The ball about the grain's centre that a centre of depth r cannot enter: R + r.
    let excluded = |r: f64| grain.map(|g| (g.centre, g.radius + r));
    let volume = |w: &[(f64, f64); 3], r: f64| {
        let full = w.iter().map(|(a, b)| (b - a).max(0.0)).product::<f64>();
        full - excluded(r).map_or(0.0, |(c, e)| ball_box_volume(c, e, w))
    };
    let covariance = |i: usize, j: usize, h: [f64; 3]| match grain {
        None => translation_covariance(&windows[i], &windows[j], h),
        Some(g) => translation_covariance_outside_ball(
            &windows[i],
            &windows[j],
            g.centre,
            g.radius + depth[i],
            g.radius + depth[j],
            h,
        ),
    };
    let width = max / bins as f64;
    let mut weight = vec![0.0; bins];
    let mut pairs = vec![0u64; bins];
    let box_volume = packing.box_volume() - grain.map_or(0.0, |g| g.volume());
    for_pairs_within(packing, reach, |i, j, d| {
        let x = match (kind, &grains) {
            (PairDistance::Centres, _) => d,
            (PairDistance::Gaps, None) => d - s[i].radius - s[j].radius,
            (PairDistance::Gaps, Some(g)) => {
                if d - reach_of(i) - reach_of(j) >= max {
                    return;
                }
                match g.distance(i, j, max) {
                    Some(x) => x,
                    None => return,
                }
            }
        };
        if !(0.0..max).contains(&x) {
            return;
        }
        let k = ((x / width) as usize).min(bins - 1);
        let h = [0, 1, 2].map(|a| s[j].center[a] - s[i].center[a]);
        let g_ij = if edge_corrected {
            covariance(i, j, h)
        } else {
            box_volume
        };
        let g_ji = if edge_corrected {
            covariance(j, i, h.map(|v| -v))
        } else {
            box_volume
        };
        if g_ij > 0.0 && g_ji > 0.0 {
            weight[k] += 1.0 / g_ij + 1.0 / g_ji;
            pairs[k] += 2;
        }
    });
    // Σ_{i≠j} w_i w_j (r_i + r_j)^p for p = 0, 1, 2 from single sums, w_i = 1/|W_i| (or 1/|box|).
    let w: Vec<f64> = windows
        .iter()
        .zip(&depth)
        .map(|(win, &r)| {
            if edge_corrected {
                1.0 / volume(win, r)
            } else {
                1.0 / box_volume
            }
        })
        .collect();
    let sum = |f: &dyn Fn(usize) -> f64| (0..s.len()).map(f).sum::<f64>();
    let r = |i: usize| s[i].radius;
    let (w0, w1, w2) = (
        sum(&|i| w[i]),
        sum(&|i| w[i] * r(i)),
        sum(&|i| w[i] * r(i) * r(i)),
    );
    let (q0, q1, q2) = (
        sum(&|i| w[i] * w[i]),
        sum(&|i| w[i] * w[i] * r(i)),
        sum(&|i| w[i] * w[i] * r(i) * r(i)),
    );
    let c0 = w0 * w0 - q0;
    let c1 = 2.0 * (w1 * w0 - q1);
    let c2 = 2.0 * (w2 * w0 - q2) + 2.0 * (w1 * w1 - q2);
    let pi = std::f64::consts::PI;
    let four_pi = 4.0 * pi;
    // Grains: the surface area S_i and mean caliper diameter b̄_i of each, for Kihara's shell
    // a_ij(h) = S_i + S_j + 2π b̄_i b̄_j + 4π (b̄_i + b̄_j) h + 4π h² (see the module documentation).
    let kihara = packing.grains.as_ref().map(|g| {
        let per_shape: Vec<(f64, f64)> = g
            .shapes
            .iter()
            .map(|p| (p.surface_area(), p.mean_caliper_diameter()))
            .collect();
        let (area, caliper): (Vec<f64>, Vec<f64>) = s
            .iter()
            .zip(&g.poses)
            .map(|(x, pose)| {
                let (a, b) = per_shape[pose.shape as usize];
                let d = 2.0 * x.radius;
                (a * d * d, b * d)
            })
            .unzip();
        let (ws, wb) = (sum(&|i| w[i] * area[i]), sum(&|i| w[i] * caliper[i]));
        let (qs, qb, qbb) = (
            sum(&|i| w[i] * w[i] * area[i]),
            sum(&|i| w[i] * w[i] * caliper[i]),
            sum(&|i| w[i] * w[i] * caliper[i] * caliper[i]),
        );
        // Σ w_i w_j (S_i + S_j + 2π b̄_i b̄_j), Σ w_i w_j (b̄_i + b̄_j).
        (
            2.0 * (ws * w0 - qs) + 2.0 * pi * (wb * wb - qbb),
            2.0 * (wb * w0 - qb),
        )
    });
    // Expected weight in [lo, hi): ∫ 4π Σ w_i w_j (x + s_ij)² dx for gaps, ∫ 4π x² dx Σ w_i w_j for centres.
    let expected = |lo: f64, hi: f64| match (kind, kihara) {
        (PairDistance::Centres, _) => four_pi * c0 * (hi.powi(3) - lo.powi(3)) / 3.0,
        (PairDistance::Gaps, None) => {
            let f = |x: f64| c0 * x.powi(3) / 3.0 + c1 * x * x + c2 * x;
            four_pi * (f(hi) - f(lo))
        }
        (PairDistance::Gaps, Some((a0, a1))) => {
            let f = |x: f64| a0 * x + 2.0 * pi * a1 * x * x + four_pi * c0 * x.powi(3) / 3.0;
            f(hi) - f(lo)
        }
    };
    (0..bins)
        .map(|k| {
            let (lo, hi) = (k as f64 * width, (k + 1) as f64 * width);
            PairBin {
                lo,
                hi,
                pairs: pairs[k],
                g: weight[k] / expected(lo, hi),
            }
        })
        .collect()
}

/// Calls `f(i, j, centre distance)` once for every pair i < j with centre distance < `reach`.
fn for_pairs_within(packing: &Packing, reach: f64, mut f: impl FnMut(usize, usize, f64)) {
    let s = &packing.spheres;
    let r_min = s.iter().map(|x| x.radius).fold(f64::INFINITY, f64::min);
    let cell = (0.5 * reach).max(2.0 * r_min);
    let mut grid = CellGrid::new(packing.box_min, packing.box_max, cell);
    for (i, x) in s.iter().enumerate() {
        grid.insert(i as u32, x.center, 0.0);
    }
    let mut stamp = vec![u32::MAX; s.len()];
    for (i, a) in s.iter().enumerate() {
        grid.neighbours(a.center, reach, i as u32, &mut stamp, |j| {
            let j = j as usize;
            if j > i {
                let d = (0..3)
                    .map(|k| (a.center[k] - s[j].center[k]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d < reach {
                    f(i, j, d);
                }
            }
        });
    }
}

/// The charts `sweep collect` draws.
const PLOTS: [PlotSpec; 5] = [
    PlotSpec {
        table: "nearest_neighbour.csv",
        x: "gap_max_um",
        x_label: "nearest-neighbour gap (µm)",
        quantity: "cumulative",
        y_label: "fraction of particles with a smaller gap",
        filter: Some(("group", "all")),
        cut_outliers: false,
    },
    PlotSpec {
        table: "pair_correlation.csv",
        x: "distance_um",
        x_label: "centre distance r (µm)",
        quantity: "g",
        y_label: "pair correlation g(r)",
        filter: Some(("kind", "centres")),
        cut_outliers: false,
    },
    PlotSpec {
        table: "pair_correlation.csv",
        x: "distance_um",
        x_label: "surface gap h (µm)",
        quantity: "g",
        y_label: "surface-gap pair correlation",
        filter: Some(("kind", "gaps")),
        cut_outliers: false,
    },
    PlotSpec {
        table: "configuration_profile.csv",
        x: "distance_um",
        x_label: "distance to the interface (µm)",
        quantity: "mean_nn_gap_um",
        y_label: "mean nearest-neighbour gap (µm)",
        filter: None,
        cut_outliers: true,
    },
    // Grains only (spheres have no orientation, and no such table).
    PlotSpec {
        table: "orientation_profile.csv",
        x: "distance_um",
        x_label: "distance to the interface (µm)",
        quantity: "p2",
        y_label: "P2 of the shortest axis against the interface normal",
        filter: None,
        cut_outliers: false,
    },
];

/// The configuration stage.
pub struct ConfigurationStage;

impl Stage for ConfigurationStage {
    fn name(&self) -> &'static str {
        "configuration"
    }

    fn outputs(&self) -> &'static [&'static str] {
        &[
            "nearest_neighbour.csv",
            "pair_correlation.csv",
            "contacts.csv",
            "configuration_profile.csv",
            "clusters.csv",
            "orientation_profile.csv",
        ]
    }

    fn schema(&self, g: &mut schemars::SchemaGenerator) -> schemars::Schema {
        g.subschema_for::<ConfigurationSettings>()
    }

    fn check(&self, table: &toml::Table, l: &LoadedScene) -> Result<toml::Table> {
        let c: ConfigurationSettings = l.parse_as("configuration", table)?;
        c.validate(l)?;
        Ok(to_table(&c))
    }

    fn collected(&self) -> &'static [&'static str] {
        &[
            "nearest_neighbour.csv",
            "pair_correlation.csv",
            "contacts.csv",
            "configuration_profile.csv",
            "clusters.csv",
            "orientation_profile.csv",
        ]
    }

    fn plots(&self) -> &'static [PlotSpec] {
        &PLOTS
    }

    fn run(&self, ctx: &mut RunContext) -> Result<Value> {
        let settings: ConfigurationSettings = ctx
            .scene
            .typed("configuration")?
            .expect("runs only with the table");
        let packing = ctx.packing();
        let axis = settings.axis.index();
        let edges = fraction_edges(settings.fractions_um.as_deref(), packing);
        let per = per_sphere(packing, settings.contact_tolerance);
        let diameters: Vec<f64> = packing.spheres.iter().map(|s| 2.0 * s.radius).collect();
        let fraction: Vec<Option<usize>> =
            diameters.iter().map(|&d| fraction_of(&edges, d)).collect();

        write_nearest_neighbour(
            &ctx.out.join("nearest_neighbour.csv"),
            &settings,
            &edges,
            &fraction,
            &per,
        )?;
        let r_max = settings.r_max_um.unwrap_or_else(|| {
            0.5 * packing
                .box_size()
                .iter()
                .cloned()
                .fold(f64::INFINITY, f64::min)
        });
        // Around a grain its volume is no window of a centre.
        let grain = ctx.scene.grain_radius().map(|r| Grain::of(packing, r));
        let centres = pair_correlation(
            packing,
            PairDistance::Centres,
            r_max,
            settings.r_bins,
            true,
            grain.as_ref(),
        );
        let gaps = pair_correlation(
            packing,
            PairDistance::Gaps,
            settings.gap_max_um,
            settings.gap_bins,
            true,
            grain.as_ref(),
        );
        write_pair_correlation(&ctx.out.join("pair_correlation.csv"), &centres, &gaps)?;
        write_contacts(&ctx.out.join("contacts.csv"), &edges, &fraction, &per)?;
        // The distances are from the grain's surface when the scene has one, else from the walls.
        let walls = Walls::of(packing, axis);
        let interface: &dyn Interface = match &grain {
            Some(g) => g,
            None => &walls,
        };
        write_profile(
            &ctx.out.join("configuration_profile.csv"),
            packing,
            interface,
            settings.profile_bin_um,
            &per,
        )?;
        let floc = flocs(packing, &per.floc);
        write_clusters(&ctx.out.join("clusters.csv"), &floc)?;
        let orientation = orientation_p2(packing, interface)
            .map(|p2| {
                write_orientation_profile(
                    &ctx.out.join("orientation_profile.csv"),
                    packing,
                    interface,
                    settings.profile_bin_um,
                    &p2,
                )
            })
            .transpose()?;

        let mut finite: Vec<f64> = per
            .nn_gap
            .iter()
            .cloned()
            .filter(|g| g.is_finite())
            .collect();
        finite.sort_by(f64::total_cmp);
        let quantile = |p: f64| -> Option<f64> {
            (!finite.is_empty()).then(|| finite[((p * (finite.len() - 1) as f64).round()) as usize])
        };
        let total_contacts: usize = per.contacts.iter().sum::<usize>() / 2;
        let n = packing.spheres.len();
        let mut results = json!({
            "nearest_neighbour_gap_um": {
                "mean": (!finite.is_empty()).then(|| finite.iter().sum::<f64>() / finite.len() as f64),
                "q10": quantile(0.1), "q25": quantile(0.25), "median": quantile(0.5),
                "q75": quantile(0.75), "q90": quantile(0.9),
            },
            "contacts": total_contacts,
            "coordination": 2.0 * total_contacts as f64 / n as f64,
            "rattlers": per.contacts.iter().filter(|&&z| z < RATTLER_BELOW).count(),
            "fractions_um": edges,
            "largest_floc_fraction": floc.largest as f64 / n.max(1) as f64,
            "flocs": {
                "count": floc.count.iter().sum::<usize>(),
                "largest": floc.largest,
                "single_spheres": floc.count.get(1).copied().unwrap_or(0),
                "weight_average_size": floc
                    .count
                    .iter()
                    .enumerate()
                    .map(|(s, &c)| (s * s * c) as f64)
                    .sum::<f64>()
                    / n.max(1) as f64,
            },
        });
        if let Some(o) = orientation {
            results["orientation_p2"] = o;
        }
        Ok(results)
    }
}

fn fraction_label(edges: &[f64], k: usize) -> (f64, f64) {
    (edges[k], edges[k + 1])
}

fn write_nearest_neighbour(
    path: &Path,
    settings: &ConfigurationSettings,
    edges: &[f64],
    fraction: &[Option<usize>],
    per: &PerSphere,
) -> Result<()> {
    let nf = edges.len() - 1;
    let bins = settings.gap_bins;
    let width = settings.gap_max_um / bins as f64;
    // Row 0 of each group counts overlaps (gap < 0); rows 1..=bins the histogram; beyond gap_max is counted
    // only in the totals (the cumulative column then ends below 1).
    let groups = nf + 1;
    let mut counts = vec![vec![0u64; bins + 1]; groups];
    let mut totals = vec![0u64; groups];
    for (i, &g) in per.nn_gap.iter().enumerate() {
        if !g.is_finite() {
            continue;
        }
        let targets = [Some(nf), fraction[i]];
        for t in targets.into_iter().flatten() {
            totals[t] += 1;
            if g < 0.0 {
                counts[t][0] += 1;
            } else if g < settings.gap_max_um {
                counts[t][1 + ((g / width) as usize).min(bins - 1)] += 1;
            }
        }
    }
    write_atomic(path, |w| {
        writeln!(
            w,
            "group,fraction_min_um,fraction_max_um,gap_min_um,gap_max_um,count,probability_density_per_um,cumulative"
        )?;
        for t in 0..groups {
            let (lo, hi) = if t == nf {
                (edges[0], edges[nf])
            } else {
                fraction_label(edges, t)
            };
            let group = if t == nf { "all" } else { "fraction" };
            let total = totals[t].max(1) as f64;
            let mut cumulative = 0u64;
            for (b, &count) in counts[t].iter().enumerate() {
                cumulative += count;
                let (g0, g1, wdt) = if b == 0 {
                    (f64::NEG_INFINITY, 0.0, f64::NAN)
                } else {
                    ((b - 1) as f64 * width, b as f64 * width, width)
                };
                let density = if b == 0 {
                    String::new()
                } else {
                    (count as f64 / total / wdt).to_string()
                };
                writeln!(
                    w,
                    "{group},{lo},{hi},{},{g1},{count},{density},{}",
                    cell(g0),
                    cumulative as f64 / total
                )?;
            }
        }
        Ok(())
    })
}

fn write_pair_correlation(path: &Path, centres: &[PairBin], gaps: &[PairBin]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "kind,distance_um,distance_min_um,distance_max_um,pairs,g"
        )?;
        for (kind, bins) in [("centres", centres), ("gaps", gaps)] {
            for b in bins {
                writeln!(
                    w,
                    "{kind},{},{},{},{},{}",
                    0.5 * (b.lo + b.hi),
                    b.lo,
                    b.hi,
                    b.pairs,
                    cell(b.g)
                )?;
            }
        }
        Ok(())
    })
}

fn write_contacts(
    path: &Path,
    edges: &[f64],
    fraction: &[Option<usize>],
    per: &PerSphere,
) -> Result<()> {
    let nf = edges.len() - 1;
    let mut n = vec![0usize; nf + 1];
    let mut z = vec![0usize; nf + 1];
    let mut rattlers = vec![0usize; nf + 1];
    for (i, &c) in per.contacts.iter().enumerate() {
        for t in [Some(nf), fraction[i]].into_iter().flatten() {
            n[t] += 1;
            z[t] += c;
            rattlers[t] += usize::from(c < RATTLER_BELOW);
        }
    }
    write_atomic(path, |w| {
        writeln!(
            w,
            "group,fraction_min_um,fraction_max_um,particles,contacts_per_particle,rattlers,rattler_fraction"
        )?;
        for t in 0..=nf {
            let (lo, hi) = if t == nf {
                (edges[0], edges[nf])
            } else {
                fraction_label(edges, t)
            };
            let group = if t == nf { "all" } else { "fraction" };
            let m = n[t].max(1) as f64;
            writeln!(
                w,
                "{group},{lo},{hi},{},{},{},{}",
                n[t],
                z[t] as f64 / m,
                rattlers[t],
                rattlers[t] as f64 / m
            )?;
        }
        Ok(())
    })
}

fn write_clusters(path: &Path, flocs: &Flocs) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "size,count,volume_fraction")?;
        for s in 1..flocs.count.len() {
            writeln!(w, "{s},{},{}", flocs.count[s], flocs.volume[s])?;
        }
        Ok(())
    })
}

/// The distance bins of the profiles against the interface: width `bin` from 0 out to the largest
/// distance, the last bin cut there.
struct DistanceBins {
    bin: f64,
    half: f64,
    count: usize,
}

impl DistanceBins {
    fn of(walls: &dyn Interface, bin: f64) -> DistanceBins {
        let half = walls.max_distance();
        DistanceBins {
            bin,
            half,
            count: ((half / bin).ceil() as usize).max(1),
        }
    }

    /// The bin of distance `dist`.
    fn index(&self, dist: f64) -> usize {
        ((dist / self.bin) as usize).min(self.count - 1)
    }

    /// The distances [a, b] of bin `k`.
    fn bounds(&self, k: usize) -> (f64, f64) {
        (
            k as f64 * self.bin,
            ((k + 1) as f64 * self.bin).min(self.half),
        )
    }
}

fn write_profile(
    path: &Path,
    packing: &Packing,
    walls: &dyn Interface,
    bin: f64,
    per: &PerSphere,
) -> Result<()> {
    let layers = DistanceBins::of(walls, bin);
    let bins = layers.count;
    let mut count = vec![0usize; bins];
    let mut gap_sum = vec![0.0; bins];
    let mut gap_n = vec![0usize; bins];
    let mut z = vec![0usize; bins];
    let mut rattlers = vec![0usize; bins];
    for (i, s) in packing.spheres.iter().enumerate() {
        let k = layers.index(walls.distance(s.center));
        count[k] += 1;
        if per.nn_gap[i].is_finite() {
            gap_sum[k] += per.nn_gap[i];
            gap_n[k] += 1;
        }
        z[k] += per.contacts[i];
        rattlers[k] += usize::from(per.contacts[i] < RATTLER_BELOW);
    }
    write_atomic(path, |w| {
        writeln!(
            w,
            "distance_um,distance_min_um,distance_max_um,particles,mean_nn_gap_um,coordination,rattler_fraction"
        )?;
        for k in 0..bins {
            let (a, b) = layers.bounds(k);
            let m = count[k].max(1) as f64;
            let gap = if gap_n[k] > 0 {
                (gap_sum[k] / gap_n[k] as f64).to_string()
            } else {
                String::new()
            };
            let zz = if count[k] > 0 {
                (z[k] as f64 / m).to_string()
            } else {
                String::new()
            };
            let rf = if count[k] > 0 {
                (rattlers[k] as f64 / m).to_string()
            } else {
                String::new()
            };
            writeln!(w, "{},{a},{b},{},{gap},{zz},{rf}", 0.5 * (a + b), count[k])?;
        }
        Ok(())
    })
}

/// P2(cos θ) = (3 cos² θ − 1)/2 of every grain, θ the angle between its shortest body axis (body z,
/// rotated into the world by its quaternion) and the interface normal at its centroid; None for spheres.
pub fn orientation_p2(packing: &Packing, interface: &dyn Interface) -> Option<Vec<f64>> {
    let grains = packing.grains.as_ref()?;
    Some(
        packing
            .spheres
            .iter()
            .zip(&grains.poses)
            .map(|(s, pose)| {
                let axis = quat(pose.q) * DVec3::Z;
                let c = axis.dot(DVec3::from_array(interface.normal(s.center)));
                1.5 * c * c - 0.5
            })
            .collect(),
    )
}

/// A row of `orientation_profile.csv`.
#[derive(Debug, Clone, Serialize)]
struct OrientationRow {
    distance_um: f64,
    /// Empty when the layer holds no grain.
    p2: Option<f64>,
    count: usize,
}

/// The mean, its standard error (empty below two values) and the count of `values`.
fn mean_and_error(values: impl Iterator<Item = f64>) -> Value {
    let v: Vec<f64> = values.collect();
    let n = v.len();
    let mean = (n > 0).then(|| v.iter().sum::<f64>() / n as f64);
    let error = mean.filter(|_| n > 1).map(|m| {
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64;
        (var / n as f64).sqrt()
    });
    json!({ "p2": mean, "standard_error": error, "count": n })
}

/// Writes `orientation_profile.csv` (the mean P2 of the grains whose centroids lie in each distance bin)
/// and returns the manifest's summary: the first layer, the bulk (from half the largest distance) and all.
fn write_orientation_profile(
    path: &Path,
    packing: &Packing,
    walls: &dyn Interface,
    bin: f64,
    p2: &[f64],
) -> Result<Value> {
    let layers = DistanceBins::of(walls, bin);
    let dist: Vec<f64> = packing
        .spheres
        .iter()
        .map(|s| walls.distance(s.center))
        .collect();
    let mut sum = vec![0.0; layers.count];
    let mut count = vec![0usize; layers.count];
    for (&d, &p) in dist.iter().zip(p2) {
        let k = layers.index(d);
        sum[k] += p;
        count[k] += 1;
    }
    let rows: Vec<OrientationRow> = (0..layers.count)
        .map(|k| {
            let (a, b) = layers.bounds(k);
            OrientationRow {
                distance_um: 0.5 * (a + b),
                p2: (count[k] > 0).then(|| sum[k] / count[k] as f64),
                count: count[k],
            }
        })
        .collect();
    write_csv_rows(path, &rows)?;
    let (a, b) = layers.bounds(0);
    let bulk_from = walls.default_bulk_from();
    let pick = |keep: &dyn Fn(f64) -> bool| {
        mean_and_error(
            dist.iter()
                .zip(p2)
                .filter(|(d, _)| keep(**d))
                .map(|(_, &p)| p),
        )
    };
    let mut first = pick(&|d| layers.index(d) == 0);
    first["distance_min_um"] = json!(a);
    first["distance_max_um"] = json!(b);
    let mut bulk = pick(&|d| d >= bulk_from);
    bulk["distance_min_um"] = json!(bulk_from);
    Ok(json!({
        "first_layer": first,
        "bulk": bulk,
        "all": pick(&|_| true),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::packing::Sphere;
    use crate::geometry::polyhedron::normalised_cube;
    use rand::{RngExt, SeedableRng};

    fn lattice(cells: usize, a: f64, r: f64) -> Packing {
        let mut spheres = Vec::new();
        for i in 0..cells {
            for j in 0..cells {
                for k in 0..cells {
                    spheres.push(Sphere {
                        id: spheres.len() as u64,
                        center: [
                            (i as f64 + 0.5) * a,
                            (j as f64 + 0.5) * a,
                            (k as f64 + 0.5) * a,
                        ],
                        radius: r,
                    });
                }
            }
        }
        Packing {
            box_min: [0.0; 3],
            box_max: [cells as f64 * a; 3],
            spheres,
            grains: None,
        }
    }

    #[test]
    fn simple_cubic_lattice_gaps_and_pair_peaks() {
        let p = lattice(8, 3.0, 1.0);
        let per = per_sphere(&p, 0.01);
        assert!(per.nn_gap.iter().all(|&g| (g - 1.0).abs() < 1e-12)); // a − 2R
        assert!(per.contacts.iter().all(|&c| c == 0));
        let g = pair_correlation(&p, PairDistance::Centres, 6.0, 120, true, None);
        let peak_bins: Vec<usize> = g
            .iter()
            .enumerate()
            .filter(|(_, b)| b.pairs > 0)
            .map(|(k, _)| k)
            .collect();
        let at = |r: f64| (r / (6.0 / 120.0)) as usize;
        assert_eq!(peak_bins, vec![at(3.0), at(18f64.sqrt()), at(27f64.sqrt())]);
    }

    #[test]
    fn an_ideal_gas_has_g_one_only_with_the_edge_correction() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let spheres = (0..4000)
            .map(|i| Sphere {
                id: i,
                center: [
                    rng.random_range(0.0..20.0),
                    rng.random_range(0.0..20.0),
                    rng.random_range(0.0..20.0),
                ],
                radius: 0.01,
            })
            .collect();
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [20.0; 3],
            spheres,
            grains: None,
        };
        let corrected = pair_correlation(&p, PairDistance::Centres, 8.0, 8, true, None);
        let naive = pair_correlation(&p, PairDistance::Centres, 8.0, 8, false, None);
        for b in &corrected[1..] {
            assert!((b.g - 1.0).abs() < 0.05, "{b:?}");
        }
        // Without the correction the far bins miss the pairs beyond the walls: visibly below 1.
        assert!(naive[7].g < 0.75, "{:?}", naive[7]);
    }

    #[test]
    fn translation_covariance_of_two_windows() {
        let w = [(0.0, 2.0), (0.0, 3.0), (0.0, 4.0)];
        assert_eq!(translation_covariance(&w, &w, [0.0; 3]), 24.0);
        assert_eq!(
            translation_covariance(&w, &w, [0.5, -1.0, 0.0]),
            1.5 * 2.0 * 4.0
        );
        assert_eq!(translation_covariance(&w, &w, [2.5, 0.0, 0.0]), 0.0);
        let small = [(1.0, 1.5), (0.0, 3.0), (0.0, 4.0)];
        // W_i ∩ (W_j − h) along x: [0, 2] ∩ [1 − 0.25, 1.5 − 0.25] = [0.75, 1.25].
        assert_eq!(
            translation_covariance(&w, &small, [0.25, 0.0, 0.0]),
            0.5 * 3.0 * 4.0
        );
    }

    #[test]
    fn an_ideal_gas_of_two_sizes_has_gap_correlation_one() {
        // Overlapping spheres placed independently, each centre uniform in its own window.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let l = 30.0;
        let spheres = (0..3000)
            .map(|i| {
                let r = if i % 3 == 0 { 2.0 } else { 0.5 };
                Sphere {
                    id: i,
                    center: [0, 1, 2].map(|_| rng.random_range(r..l - r)),
                    radius: r,
                }
            })
            .collect();
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [l; 3],
            spheres,
            grains: None,
        };
        let gaps = pair_correlation(&p, PairDistance::Gaps, 6.0, 6, true, None);
        for b in &gaps {
            assert!((b.g - 1.0).abs() < 0.05, "{b:?}");
        }
    }

    #[test]
    fn a_ball_cut_by_a_box_has_the_volume_of_its_caps_or_its_octants() {
        use std::f64::consts::PI;
        let ball = 4.0 / 3.0 * PI * 8.0; // r = 2
        let b = [(0.0, 10.0); 3];
        assert_eq!(ball_box_volume([5.0; 3], 2.0, &b), ball);
        assert_eq!(ball_box_volume([-2.5, 5.0, 5.0], 2.0, &b), 0.0);
        // One face 1 from the centre: a cap of height 1 is cut, π h² (3r − h)/3 = 5π/3.
        let one = ball - 5.0 * PI / 3.0;
        assert!((ball_box_volume([1.0, 5.0, 5.0], 2.0, &b) - one).abs() < 1e-12);
        assert!((ball_box_volume_integrated([1.0, 5.0, 5.0], 2.0, &b) - one).abs() < 1e-4 * one);
        // Centred on an edge, a corner, a corner from the far side: a quarter, an eighth, seven eighths.
        for (c, box_, share) in [
            ([0.0, 0.0, 5.0], b, 0.25),
            ([0.0; 3], b, 0.125),
            ([0.0; 3], [(-10.0, 0.0); 3], 0.125),
        ] {
            let v = ball_box_volume(c, 2.0, &box_);
            assert!((v / (share * ball) - 1.0).abs() < 1e-4, "{c:?}: {v}");
        }
        // The disc in a rectangle: a half, a quarter, all of it.
        assert!((disc_rectangle_area(1.0, [(0.0, 5.0), (-5.0, 5.0)]) - PI / 2.0).abs() < 1e-12);
        assert!((disc_rectangle_area(1.0, [(-5.0, 0.0), (0.0, 5.0)]) - PI / 4.0).abs() < 1e-12);
        assert!((disc_rectangle_area(1.0, [(-1.0, 1.0), (-1.0, 1.0)]) - PI).abs() < 1e-12);
    }

    #[test]
    fn an_ideal_gas_outside_a_grain_has_g_one_only_with_the_grain_excluded() {
        // Points (radius 0.01) placed independently in a 20 µm box outside a grain of radius 6 at its
        // centre. The grain takes 0.113 of the box: windows that ignore it put the density too low, so ĝ
        // comes out ≈ 1/0.887 at short range, and too low at long range, where the pairs straddling the
        // grain are missing (measured: 1.12 in the first bin, 0.82 in the last).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let (l, r, n) = (20.0, 0.01, 4000);
        let grain = Grain::centred([0.0; 3], [l; 3], 6.0);
        let mut spheres = Vec::with_capacity(n);
        while spheres.len() < n {
            let c = [0, 1, 2].map(|_| rng.random_range(r..l - r));
            if grain.centre_distance(c) >= grain.radius + r {
                spheres.push(Sphere {
                    id: spheres.len() as u64,
                    center: c,
                    radius: r,
                });
            }
        }
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [l; 3],
            spheres,
            grains: None,
        };
        let with = pair_correlation(&p, PairDistance::Centres, 8.0, 8, true, Some(&grain));
        let without = pair_correlation(&p, PairDistance::Centres, 8.0, 8, true, None);
        for b in &with {
            // Count statistics: the first bin holds 4,428 pairs (1.5 %), the others 28,000 to 306,000.
            assert!((b.g - 1.0).abs() < 0.05, "{b:?}");
        }
        assert!(without[0].g > 1.08, "{:?}", without[0]);
        assert!(without[7].g < 0.9, "{:?}", without[7]);
    }

    #[test]
    fn two_spheres_at_a_known_distance() {
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [30.0; 3],
            spheres: vec![
                Sphere {
                    id: 0,
                    center: [10.0, 10.0, 10.0],
                    radius: 2.0,
                },
                Sphere {
                    id: 1,
                    center: [13.01, 10.0, 10.0],
                    radius: 1.0,
                },
            ],
            grains: None,
        };
        let per = per_sphere(&p, 0.01);
        assert!((per.nn_gap[0] - 0.01).abs() < 1e-12 && (per.nn_gap[1] - 0.01).abs() < 1e-12);
        assert_eq!(per.contacts, vec![1, 1]);
        let per = per_sphere(&p, 0.005);
        assert_eq!(per.contacts, vec![0, 0]);
    }

    #[test]
    fn flocs_of_a_hand_built_chain_a_pair_and_a_single() {
        // A chain of four spheres of radius 1 in contact (centres 2 apart, one pair 0.005 apart, within the
        // tolerance 0.01), a touching pair of radii 2 and 1, and a lone sphere of radius 1.
        let s = |id: u64, c: [f64; 3], radius: f64| Sphere {
            id,
            center: c,
            radius,
        };
        let spheres = vec![
            s(0, [2.0, 2.0, 2.0], 1.0),
            s(1, [4.0, 2.0, 2.0], 1.0),
            s(2, [6.005, 2.0, 2.0], 1.0),
            s(3, [6.005, 4.0, 2.0], 1.0),
            s(4, [3.0, 10.0, 10.0], 2.0),
            s(5, [6.0, 10.0, 10.0], 1.0),
            s(6, [15.0, 15.0, 15.0], 1.0),
        ];
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [20.0; 3],
            spheres,
            grains: None,
        };
        let per = per_sphere(&p, 0.01);
        assert_eq!(per.contacts, vec![1, 2, 2, 1, 1, 1, 0]);
        let f = flocs(&p, &per.floc);
        let mut count = vec![0; 8];
        (count[1], count[2], count[4]) = (1, 1, 1);
        assert_eq!(f.count, count);
        assert_eq!(f.largest, 4);
        // Volumes in units of a radius-1 sphere: chain 4, pair 8 + 1, single 1, of 14.
        for (size, share) in [(1, 1.0 / 14.0), (2, 9.0 / 14.0), (4, 4.0 / 14.0)] {
            assert!(
                (f.volume[size] - share).abs() < 1e-12,
                "{size}: {}",
                f.volume[size]
            );
        }
        assert!((f.volume.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // A tighter tolerance breaks the chain at its 0.005 gap: 2 + 2 + 2 + 1.
        let f = flocs(&p, &per_sphere(&p, 0.004).floc);
        assert_eq!((f.count[2], f.count[1], f.largest), (3, 1, 2));
    }

    #[test]
    fn a_touching_lattice_is_one_floc_and_an_open_one_all_singles() {
        let touching = lattice(5, 2.0, 1.0);
        let f = flocs(&touching, &per_sphere(&touching, 0.01).floc);
        assert_eq!(
            (f.largest, f.count[125], f.count.iter().sum::<usize>()),
            (125, 1, 1)
        );
        let open = lattice(5, 2.1, 1.0);
        let f = flocs(&open, &per_sphere(&open, 0.01).floc);
        assert_eq!((f.largest, f.count[1]), (1, 125));
        assert!((f.volume[1] - 1.0).abs() < 1e-12);
    }

    /// Grains of the shapes `shapes` in the box 0–`l` µm: (centre, radius, shape, quaternion) each.
    fn grains(
        l: f64,
        shapes: Vec<crate::geometry::polyhedron::Polyhedron>,
        g: &[([f64; 3], f64, u32, [f64; 4])],
    ) -> Packing {
        use crate::geometry::packing::{Grains, Pose};
        Packing {
            box_min: [0.0; 3],
            box_max: [l; 3],
            spheres: g
                .iter()
                .enumerate()
                .map(|(i, &(center, radius, _, _))| Sphere {
                    id: i as u64,
                    center,
                    radius,
                })
                .collect(),
            grains: Some(Grains {
                shapes,
                poses: g
                    .iter()
                    .map(|&(_, _, shape, q)| Pose { shape, q })
                    .collect(),
            }),
        }
    }

    const IDENTITY: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

    /// The quaternion [w, x, y, z] that turns `from` onto `to`.
    fn turning(from: [f64; 3], to: [f64; 3]) -> [f64; 4] {
        let q = glamx::DQuat::from_rotation_arc(
            DVec3::from_array(from).normalize(),
            DVec3::from_array(to).normalize(),
        );
        [q.w, q.x, q.y, q.z]
    }

    #[test]
    fn two_cubes_face_to_face_have_their_face_gap() {
        // Cube A (r = 1: half-edge e) and cube B (r = 0.5: half-edge e/2), faces parallel, centres
        // 1.5 e + g apart along x, B offset sideways within A's face: the gap is g exactly. Their
        // equivalent spheres (radii 1 and 0.5) would overlap by 1.5 (1 − e) − g.
        let (cube, e) = normalised_cube();
        for g in [0.0, 0.01, 0.3, 2.0] {
            let p = grains(
                20.0,
                vec![cube.clone()],
                &[
                    ([10.0, 10.0, 10.0], 1.0, 0, IDENTITY),
                    ([10.0 + 1.5 * e + g, 10.2, 9.9], 0.5, 0, IDENTITY),
                ],
            );
            let per = per_sphere(&p, 0.01);
            for k in 0..2 {
                assert!(
                    (per.nn_gap[k] - g).abs() < 1e-5,
                    "g = {g}: {:?}",
                    per.nn_gap
                );
            }
        }
    }

    #[test]
    fn a_cube_vertex_towards_a_face_has_the_vertex_gap_or_depth() {
        // Cube B (r = 1) turned so that its body diagonal points at cube A's face x = 10 + e: its vertex,
        // √3 e from its centre, is the nearest point, so the gap is D − e − √3 e; pressed in by δ it is −δ.
        let (cube, e) = normalised_cube();
        let q = turning([-1.0, -1.0, -1.0], [-1.0, 0.0, 0.0]);
        for g in [0.2, 0.004, -0.01] {
            let d = e + 3f64.sqrt() * e + g;
            let p = grains(
                20.0,
                vec![cube.clone()],
                &[
                    ([10.0, 10.0, 10.0], 1.0, 0, IDENTITY),
                    ([10.0 + d, 10.0, 10.0], 1.0, 0, q),
                ],
            );
            let per = per_sphere(&p, 0.01);
            for k in 0..2 {
                assert!(
                    (per.nn_gap[k] - g).abs() < 1e-5,
                    "g = {g}: {:?}",
                    per.nn_gap
                );
            }
            // A contact at g ≤ 0.01 r.
            assert_eq!(per.contacts, vec![usize::from(g <= 0.01); 2], "g = {g}");
        }
    }

    #[test]
    fn the_nearest_grain_by_surface_is_found_beyond_a_nearer_centre() {
        // A at the centre; B beside it along +x, face to face with a gap of 0.3; C along −x turned 45°
        // about z, its edge (√2 e from its centre) 0.1 from A's face. C's centre is farther than B's
        // (2.05 against 1.91 µm), its surface nearer.
        let (cube, e) = normalised_cube();
        let h = (
            std::f64::consts::FRAC_PI_8.cos(),
            std::f64::consts::FRAC_PI_8.sin(),
        );
        let p = grains(
            20.0,
            vec![cube],
            &[
                ([10.0, 10.0, 10.0], 1.0, 0, IDENTITY),
                ([10.0 + 2.0 * e + 0.3, 10.0, 10.0], 1.0, 0, IDENTITY),
                (
                    [10.0 - e - 2f64.sqrt() * e - 0.1, 10.0, 10.0],
                    1.0,
                    0,
                    [h.0, 0.0, 0.0, h.1],
                ),
            ],
        );
        assert!(2.0 * e + 0.3 < e + 2f64.sqrt() * e + 0.1);
        let per = per_sphere(&p, 0.01);
        for (k, want) in [0.1, 0.3, 0.1].into_iter().enumerate() {
            assert!((per.nn_gap[k] - want).abs() < 1e-5, "{k}: {:?}", per.nn_gap);
        }
    }

    #[test]
    fn touching_grains_are_contacts_up_to_the_tolerance_edge() {
        // Cubes of r = 1 and 0.5 face to face: a contact while the gap is within 0.01 · 0.5 = 0.005 µm
        // (face on face included), none just beyond; B, C, A in a chain form one floc.
        let (cube, e) = normalised_cube();
        for (g, touching) in [
            (0.0, true),
            (0.004995, true),
            (0.005005, false),
            (0.05, false),
        ] {
            let p = grains(
                20.0,
                vec![cube.clone()],
                &[
                    ([10.0, 10.0, 10.0], 1.0, 0, IDENTITY),
                    ([10.0 + 1.5 * e + g, 10.0, 10.0], 0.5, 0, IDENTITY),
                ],
            );
            let per = per_sphere(&p, 0.01);
            assert_eq!(per.contacts, vec![usize::from(touching); 2], "g = {g}");
            let f = flocs(&p, &per.floc);
            assert_eq!(f.largest, if touching { 2 } else { 1 }, "g = {g}");
        }
    }

    #[test]
    fn an_ideal_gas_of_turned_grains_has_pair_correlations_one() {
        // Overlapping grains of two shapes (a cube and a 2 : 1.5 : 1 box) and two sizes, each centroid
        // uniform in its window (the box shrunk by its centroid depth), each orientation uniform
        // (Shoemake): both curves are 1 within their count statistics, the gaps' through Kihara's shell
        // (the spheres' shell 4π (h + r_i + r_j)² would put it ~20 % off: a cube of unit equivalent
        // diameter has 1.24 times the sphere's surface).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (cube, _) = normalised_cube();
        let mut points = Vec::new();
        for x in [-2.0, 2.0] {
            for y in [-1.5, 1.5] {
                for z in [-1.0, 1.0] {
                    points.push([x, y, z]);
                }
            }
        }
        let slab = crate::geometry::polyhedron::Polyhedron::hull(&points)
            .unwrap()
            .normalised();
        let depth = |p: &crate::geometry::polyhedron::Polyhedron| {
            p.face_planes()
                .iter()
                .map(|&(_, d)| d)
                .fold(f64::INFINITY, f64::min)
        };
        let depths = [depth(&cube), depth(&slab)];
        let l = 30.0;
        let list: Vec<([f64; 3], f64, u32, [f64; 4])> = (0..3000)
            .map(|i| {
                let r = if i % 3 == 0 { 2.0 } else { 0.5 };
                let shape = (i % 2) as u32;
                let rho = 2.0 * r * depths[shape as usize];
                let c = [0, 1, 2].map(|_| rng.random_range(rho..l - rho));
                let q = crate::methods::grains::shoemake(
                    rng.random_range(0.0..1.0),
                    rng.random_range(0.0..1.0),
                    rng.random_range(0.0..1.0),
                );
                (c, r, shape, q)
            })
            .collect();
        let p = grains(l, vec![cube, slab], &list);
        // 40,000 to 194,000 ordered pairs a bin (measured: within 0.9 % of 1).
        let gaps = pair_correlation(&p, PairDistance::Gaps, 6.0, 6, true, None);
        for b in &gaps {
            assert!((b.g - 1.0).abs() < 0.02, "{b:?}");
        }
        // The first bin holds 1,530 pairs (2.6 % statistics): left out, as for spheres.
        let centres = pair_correlation(&p, PairDistance::Centres, 8.0, 8, true, None);
        for b in &centres[1..] {
            assert!((b.g - 1.0).abs() < 0.05, "{b:?}");
        }
    }

    #[test]
    fn the_orientation_profile_of_known_orientations() {
        let (cube, e) = normalised_cube();
        let walls_x = |p: &Packing| Walls::of(p, 0);
        // Shortest axes (body z) along x, the wall normal: P2 = 1; in the y–z plane: −1/2.
        let along = turning([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]);
        let tilted = turning([0.0, 0.0, 1.0], [0.0, 0.6, 0.8]);
        let layer = |q: [f64; 4]| -> Vec<([f64; 3], f64, u32, [f64; 4])> {
            (0..4)
                .map(|k| {
                    (
                        [e + 0.01 + 9.0 * (k % 2) as f64, 2.0 + 4.0 * k as f64, 10.0],
                        1.0,
                        0,
                        q,
                    )
                })
                .collect()
        };
        for (q, want) in [(along, 1.0), (tilted, -0.5), (IDENTITY, -0.5)] {
            let p = grains(20.0, vec![cube.clone()], &layer(q));
            let p2 = orientation_p2(&p, &walls_x(&p)).unwrap();
            for v in &p2 {
                assert!((v - want).abs() < 1e-12, "{q:?}: {p2:?}");
            }
        }
        // Around an aggregate grain, radial shortest axes give 1 whatever the direction.
        let grain = Grain::centred([0.0; 3], [40.0; 3], 5.0);
        let list: Vec<_> = [
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
            [1.0, 1.0, 1.0],
            [-0.3, 0.2, 0.9],
        ]
        .iter()
        .map(|d| {
            let n = DVec3::from_array(*d).normalize();
            let c = DVec3::splat(20.0) + 8.0 * n;
            (c.to_array(), 1.0, 0, turning([0.0, 0.0, 1.0], *d))
        })
        .collect();
        let p = grains(40.0, vec![cube.clone()], &list);
        for v in orientation_p2(&p, &grain).unwrap() {
            assert!((v - 1.0).abs() < 1e-12, "{v}");
        }
        // Spheres have none.
        assert!(orientation_p2(&lattice(2, 3.0, 1.0), &walls_x(&p)).is_none());
    }

    #[test]
    fn random_orientations_have_p2_zero_within_the_standard_error() {
        // n uniformly random orientations: the mean P2 is 0 with standard error 1/√(5n); the file has
        // the stage's bins (2 µm out to half the 20 µm box: 5 rows) and the manifest's summary its
        // standard error.
        let (cube, _) = normalised_cube();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let n = 4000;
        let list: Vec<_> = (0..n)
            .map(|_| {
                let c = [0, 1, 2].map(|_| rng.random_range(1.0..19.0));
                let q = crate::methods::grains::shoemake(
                    rng.random_range(0.0..1.0),
                    rng.random_range(0.0..1.0),
                    rng.random_range(0.0..1.0),
                );
                (c, 0.5, 0, q)
            })
            .collect();
        let p = grains(20.0, vec![cube], &list);
        let walls = Walls::of(&p, 0);
        let p2 = orientation_p2(&p, &walls).unwrap();
        let mean = p2.iter().sum::<f64>() / n as f64;
        let se = 1.0 / (5.0 * n as f64).sqrt();
        assert!(mean.abs() < 3.0 * se, "{mean} against {se}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("orientation_profile.csv");
        let summary = write_orientation_profile(&path, &p, &walls, 2.0, &p2).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("distance_um,p2,count"));
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 5);
        assert_eq!(rows.iter().map(|r| r[2] as usize).sum::<usize>(), n);
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(r[0], 2.0 * k as f64 + 1.0);
            assert!(r[1].abs() < 4.0 / (5.0 * r[2]).sqrt(), "{r:?}");
        }
        let all = &summary["all"];
        assert_eq!(all["count"], n);
        assert!((all["p2"].as_f64().unwrap() - mean).abs() < 1e-12);
        let error = all["standard_error"].as_f64().unwrap();
        assert!((error / se - 1.0).abs() < 0.1, "{error} against {se}");
        assert_eq!(
            summary["first_layer"]["count"].as_u64(),
            Some(rows[0][2] as u64)
        );
    }

    #[test]
    fn fractions_double_from_the_smallest_diameter() {
        let p = lattice(2, 10.0, 1.0);
        assert_eq!(fraction_edges(Some(&[1.0, 2.0]), &p), vec![1.0, 2.0]);
        let edges = vec![2.0, 4.0, 8.0];
        assert_eq!(fraction_of(&edges, 2.0), Some(0));
        assert_eq!(fraction_of(&edges, 4.0), Some(1));
        assert_eq!(fraction_of(&edges, 8.0), Some(1));
        assert_eq!(fraction_of(&edges, 9.0), None);
    }
}
