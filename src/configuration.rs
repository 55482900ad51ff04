//! Configuration measures of a packing: nearest-neighbour gaps, pair correlation and contacts, overall,
//! per size fraction and against distance from the interface — the seed paper's case against RSA
//! (sections 1, 2.1, 3: rejection-based static methods bias nearest-neighbour distances and clustering,
//! more and more as density rises).
//!
//! **Nearest-neighbour gap** of sphere i: g_i = min_j (|x_i − x_j| − r_i − r_j), the surface-to-surface
//! distance to the closest other sphere (µm; negative when they overlap). Found with the cell grid by a
//! search radius doubled until a neighbour lies within it, so the cost is linear in N.
//!
//! **Pair correlation of centres** with the container's edge handled exactly: the Ohser–Stoyan estimator
//! ĝ(bin) = Σ_{i≠j, |x_i−x_j| ∈ bin} 1/γ̄_W(|x_i−x_j|) / (λ² ∫_bin 4πr² dr), λ² = N(N−1)/V², where γ̄_W is the
//! isotropised set covariance of the box window W = a × b × c (Ohser & Mücklich, Statistical Analysis of
//! Microstructures in Materials Science, 2000, ch. 4):
//! γ̄_W(r) = abc − (r/2)(ab + bc + ca) + (2r²/3π)(a + b + c) − r³/(4π), valid for r ≤ min(a, b, c).
//! Without the correction (γ̄_W = V) ĝ falls below 1 with r because pairs that would reach past the walls
//! are missing. For polydisperse packings the **surface-gap pair correlation** uses the gap h = |x_i − x_j|
//! − r_i − r_j with the same pair weights, normalised by what independently placed spheres of the same
//! radii would give: (1/V²) Σ_{i≠j} ∫_bin 4π (h + r_i + r_j)² dh, summed in closed form from Σr and Σr².
//! For equal spheres it is ĝ of centres shifted by 2r.
//!
//! **Contacts**: a pair is in contact when its gap is at most `contact_tolerance · min(r_i, r_j)`; the
//! coordination number z_i counts a sphere's contacts; a **rattler** has z_i < 4, fewer than the d + 1
//! contacts a frictionless sphere needs to be held in place in 3-D.
//!
//! **Against distance**: a sphere's distance to the interface is its centre's distance to the nearer of the
//! two box walls normal to `axis` (the folding of the stereology stage); spheres are binned by it.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::error::Result;
use crate::grid::CellGrid;
use crate::io::write_atomic;
use crate::packing::Packing;
use crate::pipeline::{RunContext, Stage};
use crate::scene::{LoadedScene, Scene};

/// Contacts a sphere needs to be held in place (d + 1 in d = 3 dimensions); fewer makes it a rattler.
pub const RATTLER_BELOW: usize = 4;

/// `[configuration]`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ConfigurationSettings {
    /// The axis normal to the two interface walls: "x", "y" or "z" (default "x").
    #[serde(default = "default_axis")]
    pub axis: String,
    /// Contact gap relative to the smaller radius (default 0.01).
    #[serde(default = "default_tolerance")]
    pub contact_tolerance: f64,
    /// Size-fraction edges in µm (default: edges a factor 2 apart from d_min up to d_max).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fractions_um: Option<Vec<f64>>,
    /// Histogram of nearest-neighbour gaps and of pair gaps: upper end (µm, default 10) and bins (100).
    #[serde(default = "default_gap_max")]
    pub gap_max_um: f64,
    #[serde(default = "default_bins")]
    pub gap_bins: usize,
    /// Pair correlation of centres: largest distance (µm, default half the smallest box edge) and bins (200).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_max_um: Option<f64>,
    #[serde(default = "default_r_bins")]
    pub r_bins: usize,
    /// Width of the distance bins of `configuration_profile.csv` (µm, default 2).
    #[serde(default = "default_profile_bin")]
    pub profile_bin_um: f64,
}

fn default_axis() -> String {
    "x".into()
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

impl ConfigurationSettings {
    /// Checks the values, naming the key.
    pub fn validate(&self, scene: &LoadedScene) -> Result<()> {
        let key = |k: &str| format!("configuration.{k}");
        if axis_index(&self.axis).is_none() {
            return Err(scene.value_error(
                &key("axis"),
                format!("must be \"x\", \"y\" or \"z\", got {:?}", self.axis),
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
        if let Some(f) = &self.fractions_um
            && (f.len() < 2 || f.windows(2).any(|w| !(w[1] > w[0])) || f[0] <= 0.0)
        {
            return Err(scene.value_error(
                &key("fractions_um"),
                "needs at least two edges, > 0 and strictly increasing",
            ));
        }
        Ok(())
    }
}

fn axis_index(axis: &str) -> Option<usize> {
    ["x", "y", "z"].iter().position(|a| *a == axis)
}

/// Size-fraction edges: given, or a factor 2 apart from the smallest to the largest diameter.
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
    let mut edges = vec![d_min];
    while edges[edges.len() - 1] * 2.0 < d_max {
        edges.push(edges[edges.len() - 1] * 2.0);
    }
    edges.push(d_max);
    edges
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
}

/// Nearest-neighbour gaps and contact counts of every sphere.
pub fn per_sphere(packing: &Packing, tolerance: f64) -> PerSphere {
    let s = &packing.spheres;
    let n = s.len();
    let r_min = s.iter().map(|x| x.radius).fold(f64::INFINITY, f64::min);
    let mut grid = CellGrid::new(packing.box_min, packing.box_max, 2.0 * r_min);
    for (i, x) in s.iter().enumerate() {
        grid.insert(i as u32, x.center, x.radius);
    }
    let box_diagonal = packing.box_size().iter().map(|l| l * l).sum::<f64>().sqrt();
    let mut stamp = vec![u32::MAX; n];
    let mut query = 0u32;
    let mut nn_gap = vec![f64::INFINITY; n];
    let mut contacts = vec![0usize; n];
    for (i, a) in s.iter().enumerate() {
        let mut search = r_min;
        loop {
            let mut best = f64::INFINITY;
            grid.neighbours(a.center, a.radius + search, query, &mut stamp, |j| {
                let j = j as usize;
                if j != i {
                    best = best.min(gap(a, &s[j]));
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
            a.radius + tolerance * a.radius,
            query,
            &mut stamp,
            |j| {
                let j = j as usize;
                if j != i && gap(a, &s[j]) <= tolerance * a.radius.min(s[j].radius) {
                    contacts[i] += 1;
                }
            },
        );
        query = query.wrapping_add(1);
    }
    PerSphere { nn_gap, contacts }
}

fn gap(a: &crate::packing::Sphere, b: &crate::packing::Sphere) -> f64 {
    let d2: f64 = (0..3).map(|k| (a.center[k] - b.center[k]).powi(2)).sum();
    d2.sqrt() - a.radius - b.radius
}

/// Isotropised set covariance of an a × b × c box, γ̄_W(r) (valid for r ≤ min(a, b, c)).
pub fn box_covariance(size: [f64; 3], r: f64) -> f64 {
    let [a, b, c] = size;
    let pi = std::f64::consts::PI;
    a * b * c - 0.5 * r * (a * b + b * c + c * a) + 2.0 * r * r / (3.0 * pi) * (a + b + c)
        - r.powi(3) / (4.0 * pi)
}

/// A histogram bin of the pair correlation: its range and the two estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct PairBin {
    pub lo: f64,
    pub hi: f64,
    /// Ordered pairs counted in the bin.
    pub pairs: u64,
    pub g: f64,
}

/// Pair correlation of centres on `bins` bins over [0, r_max] (r_max ≤ the smallest box edge), with the
/// edge correction when `edge_corrected` (else γ̄_W = V).
pub fn pair_correlation(
    packing: &Packing,
    r_max: f64,
    bins: usize,
    edge_corrected: bool,
) -> Vec<PairBin> {
    let size = packing.box_size();
    let r_max = r_max.min(size.iter().cloned().fold(f64::INFINITY, f64::min));
    let volume = packing.box_volume();
    let n = packing.spheres.len() as f64;
    let width = r_max / bins as f64;
    let mut weight = vec![0.0; bins];
    let mut pairs = vec![0u64; bins];
    for_pairs_within(
        packing,
        |i, j, d| {
            let _ = (i, j);
            if d < r_max {
                let k = ((d / width) as usize).min(bins - 1);
                let w = if edge_corrected {
                    1.0 / box_covariance(size, d)
                } else {
                    1.0 / volume
                };
                weight[k] += 2.0 * w;
                pairs[k] += 2;
            }
        },
        r_max,
    );
    let lambda2 = n * (n - 1.0) / (volume * volume);
    (0..bins)
        .map(|k| {
            let (lo, hi) = (k as f64 * width, (k + 1) as f64 * width);
            let shell = 4.0 / 3.0 * std::f64::consts::PI * (hi.powi(3) - lo.powi(3));
            PairBin {
                lo,
                hi,
                pairs: pairs[k],
                g: weight[k] / (lambda2 * shell),
            }
        })
        .collect()
}

/// Surface-gap pair correlation on `bins` bins over [0, gap_max] (see the module documentation).
pub fn gap_correlation(packing: &Packing, gap_max: f64, bins: usize) -> Vec<PairBin> {
    let size = packing.box_size();
    let s = &packing.spheres;
    let r_big = s.iter().map(|x| x.radius).fold(0.0, f64::max);
    let reach = (2.0 * r_big + gap_max).min(size.iter().cloned().fold(f64::INFINITY, f64::min));
    let width = gap_max / bins as f64;
    let mut weight = vec![0.0; bins];
    let mut pairs = vec![0u64; bins];
    for_pairs_within(
        packing,
        |i, j, d| {
            let h = d - s[i].radius - s[j].radius;
            if (0.0..gap_max).contains(&h) && d <= reach {
                let k = ((h / width) as usize).min(bins - 1);
                weight[k] += 2.0 / box_covariance(size, d);
                pairs[k] += 2;
            }
        },
        reach,
    );
    // Σ_{i≠j} (h + r_i + r_j)² = N(N−1)h² + 4(N−1)S1·h + 2(N−1)S2 + 2(S1² − S2).
    let n = s.len() as f64;
    let s1: f64 = s.iter().map(|x| x.radius).sum();
    let s2: f64 = s.iter().map(|x| x.radius * x.radius).sum();
    let (c2, c1, c0) = (
        n * (n - 1.0),
        4.0 * (n - 1.0) * s1,
        2.0 * (n - 1.0) * s2 + 2.0 * (s1 * s1 - s2),
    );
    let antiderivative = |h: f64| c2 * h.powi(3) / 3.0 + c1 * h * h / 2.0 + c0 * h;
    let volume = packing.box_volume();
    (0..bins)
        .map(|k| {
            let (lo, hi) = (k as f64 * width, (k + 1) as f64 * width);
            let expected = 4.0 * std::f64::consts::PI * (antiderivative(hi) - antiderivative(lo))
                / (volume * volume);
            PairBin {
                lo,
                hi,
                pairs: pairs[k],
                g: weight[k] / expected,
            }
        })
        .collect()
}

/// Calls `f(i, j, centre distance)` once for every pair i < j with centre distance < `reach`.
fn for_pairs_within(packing: &Packing, mut f: impl FnMut(usize, usize, f64), reach: f64) {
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

/// The configuration stage.
pub struct ConfigurationStage;

impl Stage for ConfigurationStage {
    fn name(&self) -> &'static str {
        "configuration"
    }

    fn wanted(&self, scene: &Scene) -> bool {
        scene.configuration.is_some()
    }

    fn run(&self, ctx: &mut RunContext) -> Result<Value> {
        let settings = ctx
            .scene
            .scene
            .configuration
            .clone()
            .expect("wanted only with the table");
        let packing = ctx.packing();
        let axis = axis_index(&settings.axis).expect("validated");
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
        let centres = pair_correlation(packing, r_max, settings.r_bins, true);
        let gaps = gap_correlation(packing, settings.gap_max_um, settings.gap_bins);
        write_pair_correlation(&ctx.out.join("pair_correlation.csv"), &centres, &gaps)?;
        write_contacts(&ctx.out.join("contacts.csv"), &edges, &fraction, &per)?;
        write_profile(
            &ctx.out.join("configuration_profile.csv"),
            packing,
            axis,
            settings.profile_bin_um,
            &per,
        )?;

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
        Ok(json!({
            "nearest_neighbour_gap_um": {
                "mean": (!finite.is_empty()).then(|| finite.iter().sum::<f64>() / finite.len() as f64),
                "q10": quantile(0.1), "q25": quantile(0.25), "median": quantile(0.5),
                "q75": quantile(0.75), "q90": quantile(0.9),
            },
            "contacts": total_contacts,
            "coordination": 2.0 * total_contacts as f64 / n as f64,
            "rattlers": per.contacts.iter().filter(|&&z| z < RATTLER_BELOW).count(),
            "fractions_um": edges,
        }))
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
            for b in 0..=bins {
                cumulative += counts[t][b];
                let (g0, g1, wdt) = if b == 0 {
                    (f64::NEG_INFINITY, 0.0, f64::NAN)
                } else {
                    ((b - 1) as f64 * width, b as f64 * width, width)
                };
                let density = if b == 0 {
                    String::new()
                } else {
                    (counts[t][b] as f64 / total / wdt).to_string()
                };
                let g0 = if g0.is_finite() {
                    g0.to_string()
                } else {
                    "-inf".into()
                };
                writeln!(
                    w,
                    "{group},{lo},{hi},{g0},{g1},{},{density},{}",
                    counts[t][b],
                    cumulative as f64 / total
                )?;
            }
        }
        Ok(())
    })
}

fn write_pair_correlation(path: &Path, centres: &[PairBin], gaps: &[PairBin]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "kind,distance_min_um,distance_max_um,pairs,g")?;
        for (kind, bins) in [("centres", centres), ("gaps", gaps)] {
            for b in bins {
                writeln!(w, "{kind},{},{},{},{}", b.lo, b.hi, b.pairs, b.g)?;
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

fn write_profile(
    path: &Path,
    packing: &Packing,
    axis: usize,
    bin: f64,
    per: &PerSphere,
) -> Result<()> {
    let (lo, hi) = (packing.box_min[axis], packing.box_max[axis]);
    let half = 0.5 * (hi - lo);
    let bins = ((half / bin).ceil() as usize).max(1);
    let mut count = vec![0usize; bins];
    let mut gap_sum = vec![0.0; bins];
    let mut gap_n = vec![0usize; bins];
    let mut z = vec![0usize; bins];
    let mut rattlers = vec![0usize; bins];
    for (i, s) in packing.spheres.iter().enumerate() {
        let x = s.center[axis];
        let dist = (x - lo).min(hi - x).clamp(0.0, half);
        let k = ((dist / bin) as usize).min(bins - 1);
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
            let (a, b) = (k as f64 * bin, ((k + 1) as f64 * bin).min(half));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packing::Sphere;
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
        }
    }

    #[test]
    fn simple_cubic_lattice_gaps_and_pair_peaks() {
        let p = lattice(8, 3.0, 1.0);
        let per = per_sphere(&p, 0.01);
        assert!(per.nn_gap.iter().all(|&g| (g - 1.0).abs() < 1e-12)); // a − 2R
        assert!(per.contacts.iter().all(|&c| c == 0));
        let g = pair_correlation(&p, 6.0, 120, true);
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
        };
        let corrected = pair_correlation(&p, 8.0, 8, true);
        let naive = pair_correlation(&p, 8.0, 8, false);
        for b in &corrected[1..] {
            assert!((b.g - 1.0).abs() < 0.05, "{b:?}");
        }
        // Without the correction the far bins miss the pairs beyond the walls: visibly below 1.
        assert!(naive[7].g < 0.75, "{:?}", naive[7]);
    }

    #[test]
    fn box_covariance_is_the_volume_at_zero_and_falls_with_the_surface() {
        let size = [2.0, 3.0, 4.0];
        assert_eq!(box_covariance(size, 0.0), 24.0);
        // Monte Carlo-free check at small r: dγ̄/dr(0) = −(ab + bc + ca)/2 = −S/4 (S the surface area 52).
        let h = 1e-6;
        assert!(((box_covariance(size, h) - 24.0) / h + 13.0).abs() < 1e-4);
    }

    #[test]
    fn box_covariance_matches_the_direction_average_of_the_set_covariance() {
        // γ_W(h) = Π (L_k − |h_k|), averaged over uniformly random directions (Monte Carlo).
        let size = [2.0, 3.0, 4.0];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for r in [0.5, 1.5] {
            let m = 200_000;
            let mut sum = 0.0;
            for _ in 0..m {
                let z: f64 = rng.random_range(-1.0..1.0);
                let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let s = (1.0 - z * z).sqrt();
                let u = [s * phi.cos(), s * phi.sin(), z];
                sum += (0..3).map(|k| size[k] - r * u[k].abs()).product::<f64>();
            }
            let mc = sum / m as f64;
            assert!(
                (mc / box_covariance(size, r) - 1.0).abs() < 2e-3,
                "r {r}: {mc}"
            );
        }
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
        };
        let per = per_sphere(&p, 0.01);
        assert!((per.nn_gap[0] - 0.01).abs() < 1e-12 && (per.nn_gap[1] - 0.01).abs() < 1e-12);
        assert_eq!(per.contacts, vec![1, 1]);
        let per = per_sphere(&p, 0.005);
        assert_eq!(per.contacts, vec![0, 0]);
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
