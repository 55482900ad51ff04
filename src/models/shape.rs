//! Particle shapes: the `[shape]` table of a scene and the library of convex bodies it makes.
//!
//! Every shape is a convex [`Polyhedron`] in its body frame ([`Polyhedron::normalised`]: centroid at the
//! origin, volume π/6, so that a particle whose equivalent-volume diameter d is drawn from the size
//! distribution is the shape scaled by d; principal axes of decreasing second moment along x, y, z). Each
//! particle draws one shape of the library ([`library`]); `kind = "sphere"` (the default, or no table) has
//! no library and the packers place spheres.
//!
//! * `kind = "ellipsoid"`: the convex hull of `vertices` points of the ellipsoid x²/a² + y²/b² + z²/c² = 1,
//!   `axes = [a, b, c]` (ratios; only their proportions matter). The points are a Fibonacci spiral on
//!   the unit sphere (zₖ = 1 − (2k + 1)/N, φₖ = k·π(3 − √5), González 2010, Math. Geosci. 42, 49–64), mapped
//!   by (x, y, z) → (a x, b y, c z); the hull is inscribed, so it has a little less volume and surface than
//!   the ellipsoid. [`DEFAULT_ELLIPSOID_VERTICES`] is chosen by measuring both against the exact
//!   ellipsoid (the guide's table; the test `ellipsoid_hulls_converge_to_the_ellipsoid`).
//! * `kind = "cement"`: random convex grains. Each grain draws its elongation L/T and flatness W/T
//!   (length ≥ width ≥ thickness) from normal laws of the given means and spreads (standard deviations),
//!   redrawn until L/T ≥ W/T ≥ 1; the defaults are the X-ray CT statistics of NIST's cement CCRL-133,
//!   L/T = 2.0 ± 0.6 and W/T = 1.55 ± 0.45 (Garboczi & Bullard 2004, Cem. Concr. Res. 34, 1933–1937). The
//!   grain is the hull of `vertices` points uniform on the unit sphere (an angular random polytope),
//!   put in its body frame, then stretched along its body axes so that its extents are in the
//!   proportions L/T : W/T : 1. Stretching along principal axes keeps them principal (C̄ → S C̄ S stays
//!   diagonal; when two nearly equal second moments swap, the stretch is repeated in the new frame), so
//!   the grain's measured body-frame extents are the drawn ones. The redraws lift the achieved means a
//!   little above the laws' (defaults: L/T 2.26, W/T 1.56 over 400 grains). The point count sets the
//!   angularity: [`DEFAULT_CEMENT_VERTICES`] gives a mean surface area, over the equal-volume sphere's,
//!   of 1.32 ± 0.08, the CT's (test `cement_grains_have_the_ct_statistics`). `library_size` grains are
//!   made, all from the ChaCha8 stream [`SHAPE_STREAM`] of the scene seed.
//! * `kind = "file"`: a library read from `file`. A `.json` file is the packing output's `shapes.json`,
//!   `{"shapes":[{"id":0,"vertices":[[x,y,z],…],"faces":[[i,j,k,…],…]}]}`, ids 0, 1, 2, … in order, each
//!   checked by [`Polyhedron::from_faces`] (closed, convex, faces counter-clockwise from outside). Any
//!   other file is a spherical-harmonic particle of NIST's VCCTL (Garboczi 2002, Cem. Concr. Res. 32,
//!   1621–1638; the `*-anm.dat` files of its shape sets): lines `n m Re(aₙₘ) Im(aₙₘ)`, 0 ≤ n ≤ N, |m| ≤ n,
//!   describing the star-shaped surface r(θ, φ) = Re Σ aₙₘ Yₙₘ(θ, φ) with the orthonormal complex
//!   harmonics Yₙₘ = (−1)ᵐ √((2n+1)/4π · (n−m)!/(n+m)!) Pₙᵐ(cos θ) e^{imφ}, Yₙ,₋ₘ = (−1)ᵐ Ȳₙₘ (Arfken; as
//!   VCCTL's own reader). The particle is the hull of r at `vertices` Fibonacci directions; its volume is
//!   logged against the true shape's V = ⅓ ∮ r³ dΩ (Gauss–Legendre in cos θ, equal steps in φ: exact for
//!   r³, a polynomial of degree 3N on the sphere). A folder is a shape set: its `*.anm` and `*anm.dat`
//!   files in name order.
//!
//! **Sieve sizes.** A particle's size in the scene is its equivalent-volume diameter d, the size
//! distribution's d. A square-mesh sieve sorts grains by their intermediate dimension, the width W
//! (Garboczi & Bullard 2004; Erdoğan, Garboczi & Fowler 2007, Powder Technol. 177, 53–63): a grain passes
//! an opening a when W ≤ a. A shape's width in units of its own d is w = W/d (the y extent of the
//! normalised shape, [`extents`]), so a sieve opening a corresponds to d = a/w; w = 1 only for a sphere.
//!

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use glamx::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::base::error::Result;
use crate::base::quadrature::gauss_legendre;
use crate::geometry::polyhedron::{Polyhedron, PolyhedronError};
use crate::scene::LoadedScene;

/// The ChaCha stream of the cement grains' draws (RSA uses 1, compaction 2, hydration 5, sections 7).
pub const SHAPE_STREAM: u64 = 8;
/// The hull's point count of an ellipsoid (see the module doc and the guide's table).
pub const DEFAULT_ELLIPSOID_VERTICES: usize = 64;
/// The point count of a cement grain: sets its angularity (surface ratio near the CT's 1.32).
pub const DEFAULT_CEMENT_VERTICES: usize = 10;
/// The directions at which a spherical-harmonic particle is sampled before it is hulled.
pub const DEFAULT_HARMONIC_VERTICES: usize = 256;
/// The number of distinct cement grains.
pub const DEFAULT_LIBRARY_SIZE: usize = 64;
/// CCRL-133's X-ray CT elongation L/T, mean and spread (Garboczi & Bullard 2004).
pub const CT_ELONGATION: (f64, f64) = (2.0, 0.6);
/// CCRL-133's X-ray CT flatness W/T, mean and spread (Garboczi & Bullard 2004).
pub const CT_FLATNESS: (f64, f64) = (1.55, 0.45);
/// CCRL-133's surface area over that of the sphere of equal volume, mean and spread.
pub const CT_SURFACE_RATIO: (f64, f64) = (1.32, 0.08);
/// The range of `shape.vertices`.
pub const VERTICES_RANGE: (usize, usize) = (4, 10_000);
/// The largest `shape.library_size`.
pub const MAX_LIBRARY_SIZE: usize = 100_000;
/// Draws of (L/T, W/T) per grain before the laws are judged unable to give L/T ≥ W/T ≥ 1.
const MAX_DRAWS: usize = 10_000;
/// The most stretches of a grain towards its drawn proportions (one, unless the principal axes reorder).
const STRETCHES: usize = 8;

/// `shape.kind`.
#[derive(
    Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    /// Spheres (no library).
    #[default]
    Sphere,
    /// The hull of `vertices` points on the ellipsoid of `axes`.
    Ellipsoid,
    /// Random convex grains with the L/T and W/T laws of `elongation_*` and `flatness_*`.
    Cement,
    /// A library read from `file` (shapes.json, a VCCTL spherical-harmonic file, or a folder of them).
    File,
}

impl ShapeKind {
    /// The kind as a scene writes it.
    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Sphere => "sphere",
            ShapeKind::Ellipsoid => "ellipsoid",
            ShapeKind::Cement => "cement",
            ShapeKind::File => "file",
        }
    }
}

/// `[shape]`: the particles' shape. Without the table, spheres.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ShapeTable {
    /// "sphere" (default), "ellipsoid", "cement" or "file".
    #[serde(default)]
    pub kind: ShapeKind,
    /// ellipsoid: the semi-axes [a, b, c] as ratios (each > 0); the body frame puts the longest along x.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<[f64; 3]>,
    /// ellipsoid, cement, and a spherical-harmonic file: the hull's point count, 4–10000 (default 64 for an
    /// ellipsoid, 10 for a cement grain, 256 directions for a spherical-harmonic particle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 4, max = 10000))]
    pub vertices: Option<usize>,
    /// cement: the mean elongation L/T (≥ 1; default 2.0, CCRL-133's X-ray CT).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elongation_mean: Option<f64>,
    /// cement: the spread (standard deviation) of L/T (≥ 0; default 0.6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elongation_spread: Option<f64>,
    /// cement: the mean flatness W/T (≥ 1; default 1.55, CCRL-133's X-ray CT).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flatness_mean: Option<f64>,
    /// cement: the spread (standard deviation) of W/T (≥ 0; default 0.45).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flatness_spread: Option<f64>,
    /// cement: how many distinct grains the library holds, 1–100000 (default 64); each particle draws one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 1, max = 100000))]
    pub library_size: Option<usize>,
    /// file: a shapes.json, a VCCTL spherical-harmonic file (lines n m Re(a_nm) Im(a_nm)), or a folder of
    /// `*.anm` / `*anm.dat` files (relative paths are relative to the scene file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
}

/// The keys each kind takes (besides `kind`).
fn keys_of(kind: ShapeKind) -> &'static [&'static str] {
    match kind {
        ShapeKind::Sphere => &[],
        ShapeKind::Ellipsoid => &["axes", "vertices"],
        ShapeKind::Cement => &[
            "vertices",
            "elongation_mean",
            "elongation_spread",
            "flatness_mean",
            "flatness_spread",
            "library_size",
        ],
        ShapeKind::File => &["file", "vertices"],
    }
}

/// Whether `path` names a shapes.json library (else spherical-harmonic files).
fn is_json(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

impl ShapeTable {
    /// Whether the particles are spheres.
    pub fn is_sphere(&self) -> bool {
        self.kind == ShapeKind::Sphere
    }

    /// The table checked and with its kind's defaults filled in (`file` made absolute): what the run's
    /// scene.toml records. Keys of another kind, and values out of range, are refused by name.
    pub fn resolve(&self, l: &LoadedScene) -> Result<ShapeTable> {
        let kind = self.kind;
        let present = [
            ("axes", self.axes.is_some()),
            ("vertices", self.vertices.is_some()),
            ("elongation_mean", self.elongation_mean.is_some()),
            ("elongation_spread", self.elongation_spread.is_some()),
            ("flatness_mean", self.flatness_mean.is_some()),
            ("flatness_spread", self.flatness_spread.is_some()),
            ("library_size", self.library_size.is_some()),
            ("file", self.file.is_some()),
        ];
        let used = keys_of(kind);
        let takes = if used.is_empty() {
            "no other key".to_string()
        } else {
            used.join(", ")
        };
        for (key, set) in present {
            if set && !used.contains(&key) {
                return Err(l.value_error(
                    &format!("shape.{key}"),
                    format!(
                        "is not used by kind = \"{}\", which takes {takes}",
                        kind.name()
                    ),
                ));
            }
        }
        let mut r = self.clone();
        let count = |key: &str, v: usize, (lo, hi): (usize, usize)| {
            if (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(l.value_error(
                    &format!("shape.{key}"),
                    format!("got {v}; allowed: a whole number in [{lo}, {hi}]"),
                ))
            }
        };
        let at_least = |key: &str, v: f64, lo: f64, what: &str| {
            if v.is_finite() && v >= lo {
                Ok(v)
            } else {
                Err(l.value_error(
                    &format!("shape.{key}"),
                    format!("got {v}; allowed: a finite number ≥ {lo} ({what})"),
                ))
            }
        };
        match kind {
            ShapeKind::Sphere => {}
            ShapeKind::Ellipsoid => {
                let axes = self.axes.ok_or_else(|| {
                    l.value_error(
                        "shape.axes",
                        "kind = \"ellipsoid\" needs axes = [a, b, c] (ratios, each > 0)",
                    )
                })?;
                if let Some(a) = axes.iter().find(|a| !(a.is_finite() && **a > 0.0)) {
                    return Err(l.value_error(
                        "shape.axes",
                        format!("got {a} in {axes:?}; allowed: three finite numbers > 0"),
                    ));
                }
                let n = self.vertices.unwrap_or(DEFAULT_ELLIPSOID_VERTICES);
                r.vertices = Some(count("vertices", n, VERTICES_RANGE)?);
            }
            ShapeKind::Cement => {
                let n = self.vertices.unwrap_or(DEFAULT_CEMENT_VERTICES);
                r.vertices = Some(count("vertices", n, VERTICES_RANGE)?);
                let size = self.library_size.unwrap_or(DEFAULT_LIBRARY_SIZE);
                r.library_size = Some(count("library_size", size, (1, MAX_LIBRARY_SIZE))?);
                let lt = self.elongation_mean.unwrap_or(CT_ELONGATION.0);
                let wt = self.flatness_mean.unwrap_or(CT_FLATNESS.0);
                r.elongation_mean = Some(at_least("elongation_mean", lt, 1.0, "L/T, L ≥ T")?);
                r.flatness_mean = Some(at_least("flatness_mean", wt, 1.0, "W/T, W ≥ T")?);
                let ls = self.elongation_spread.unwrap_or(CT_ELONGATION.1);
                let ws = self.flatness_spread.unwrap_or(CT_FLATNESS.1);
                r.elongation_spread = Some(at_least(
                    "elongation_spread",
                    ls,
                    0.0,
                    "a standard deviation",
                )?);
                r.flatness_spread = Some(at_least(
                    "flatness_spread",
                    ws,
                    0.0,
                    "a standard deviation",
                )?);
                if wt > lt {
                    return Err(l.value_error(
                        "shape.flatness_mean",
                        format!(
                            "is {wt}, above shape.elongation_mean = {lt}: the width W lies between the length L and the thickness T, so W/T ≤ L/T"
                        ),
                    ));
                }
            }
            ShapeKind::File => {
                let file = self.file.as_ref().ok_or_else(|| {
                    l.value_error(
                        "shape.file",
                        "kind = \"file\" needs file = \"…\" (a shapes.json, a VCCTL spherical-harmonic file or a folder of them)",
                    )
                })?;
                let file = l.resolve(file);
                if is_json(&file) {
                    if self.vertices.is_some() {
                        return Err(l.value_error(
                            "shape.vertices",
                            "is not used with a shapes.json file, whose shapes have their own vertices (it sets the directions of a spherical-harmonic file)",
                        ));
                    }
                } else {
                    let n = self.vertices.unwrap_or(DEFAULT_HARMONIC_VERTICES);
                    r.vertices = Some(count("vertices", n, VERTICES_RANGE)?);
                }
                r.file = Some(file);
            }
        }
        Ok(r)
    }
}

/// The scene's shape library: None for spheres (no `[shape]`, or `kind = "sphere"`), else the body-frame
/// shapes (normalised), the same for the same scene and seed. Errors name the scene's key, or the file
/// and the shape.
pub fn library(l: &LoadedScene) -> Result<Option<Vec<Polyhedron>>> {
    let Some(t) = &l.scene.shape else {
        return Ok(None);
    };
    let t = t.resolve(l)?;
    let shapes = match t.kind {
        ShapeKind::Sphere => return Ok(None),
        ShapeKind::Ellipsoid => {
            let axes = t.axes.expect("resolved");
            let n = t.vertices.expect("resolved");
            vec![ellipsoid(axes, n).map_err(|e| l.value_error("shape.axes", e.to_string()))?]
        }
        ShapeKind::Cement => {
            let laws = GrainLaws {
                elongation: (
                    t.elongation_mean.expect("resolved"),
                    t.elongation_spread.expect("resolved"),
                ),
                flatness: (
                    t.flatness_mean.expect("resolved"),
                    t.flatness_spread.expect("resolved"),
                ),
                vertices: t.vertices.expect("resolved"),
            };
            let mut rng = ChaCha8Rng::seed_from_u64(l.seed());
            rng.set_stream(SHAPE_STREAM);
            (0..t.library_size.expect("resolved"))
                .map(|_| {
                    laws.grain(&mut rng).ok_or_else(|| {
                        l.value_error(
                            "shape.elongation_mean",
                            format!(
                                "{MAX_DRAWS} draws of L/T (elongation_mean ± elongation_spread) and W/T (flatness_mean ± flatness_spread) gave no L/T ≥ W/T ≥ 1: bring the means apart or the spreads down"
                            ),
                        )
                    })
                })
                .collect::<Result<_>>()?
        }
        ShapeKind::File => read_library(l, &t)?,
    };
    Ok(Some(shapes))
}

/// The unit vectors of the Fibonacci spiral on the sphere (see the module doc): nearly uniform, and the
/// same for the same count.
pub fn fibonacci_directions(n: usize) -> Vec<DVec3> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|k| {
            let z = 1.0 - (2.0 * k as f64 + 1.0) / n as f64;
            let s = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * k as f64;
            DVec3::new(s * a.cos(), s * a.sin(), z)
        })
        .collect()
}

/// The hull of `n` Fibonacci points on the ellipsoid of semi-axes `axes`, in its body frame.
pub fn ellipsoid(axes: [f64; 3], n: usize) -> Result<Polyhedron, PolyhedronError> {
    let a = DVec3::from_array(axes);
    let points: Vec<[f64; 3]> = fibonacci_directions(n)
        .into_iter()
        .map(|u| (u * a).to_array())
        .collect();
    Ok(Polyhedron::hull(&points)?.normalised())
}

/// A body-frame polyhedron's extents along x, y, z (the body axes): [L, W, T] for a normalised shape.
pub fn extents(p: &Polyhedron) -> [f64; 3] {
    [0, 1, 2].map(|k| {
        let (lo, hi) = p
            .vertices
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
                (a.min(q[k]), b.max(q[k]))
            });
        hi - lo
    })
}

/// A shape's surface area over that of the sphere of equal volume: S / (π^(1/3) (6V)^(2/3)).
pub fn surface_ratio(p: &Polyhedron) -> f64 {
    let v = p.mass_properties().volume;
    p.surface_area() / (PI.cbrt() * (6.0 * v).powf(2.0 / 3.0))
}

/// The laws of a cement grain's proportions and its point count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrainLaws {
    /// L/T: mean and spread.
    pub elongation: (f64, f64),
    /// W/T: mean and spread.
    pub flatness: (f64, f64),
    /// The hull's point count.
    pub vertices: usize,
}

impl GrainLaws {
    /// One (L/T, W/T) pair with L/T ≥ W/T ≥ 1, redrawn from the normal laws until it is (None after
    /// [`MAX_DRAWS`] draws).
    pub fn ratios(&self, rng: &mut ChaCha8Rng) -> Option<(f64, f64)> {
        for _ in 0..MAX_DRAWS {
            let zl: f64 = rng.sample(StandardNormal);
            let zw: f64 = rng.sample(StandardNormal);
            let lt = self.elongation.0 + self.elongation.1 * zl;
            let wt = self.flatness.0 + self.flatness.1 * zw;
            if wt >= 1.0 && lt >= wt {
                return Some((lt, wt));
            }
        }
        None
    }

    /// One grain (see the module doc): draws its proportions, then the hull of its points, stretched to
    /// them, in its body frame. None when the laws give no proportions ([`Self::ratios`]).
    pub fn grain(&self, rng: &mut ChaCha8Rng) -> Option<Polyhedron> {
        let (lt, wt) = self.ratios(rng)?;
        loop {
            let points: Vec<[f64; 3]> = (0..self.vertices)
                .map(|_| {
                    let z: f64 = rng.random_range(-1.0..1.0);
                    let a: f64 = rng.random_range(0.0..2.0 * PI);
                    let s = (1.0 - z * z).sqrt();
                    [s * a.cos(), s * a.sin(), z]
                })
                .collect();
            // Four or a few points can fall nearly in a plane: draw again.
            let Ok(hull) = Polyhedron::hull(&points) else {
                continue;
            };
            // Stretch along the body axes to the drawn proportions; when the stretch reorders the
            // principal axes (two nearly equal second moments), stretch again in the new frame.
            let mut body = hull.normalised();
            for _ in 0..STRETCHES {
                let e = extents(&body);
                let scale = [lt / e[0], wt / e[1], 1.0 / e[2]];
                if scale.iter().all(|s| (s * e[2] - 1.0).abs() < 1e-12) {
                    break;
                }
                body = Polyhedron {
                    vertices: body
                        .vertices
                        .iter()
                        .map(|p| [0, 1, 2].map(|k| p[k] * scale[k]))
                        .collect(),
                    faces: body.faces,
                }
                .normalised();
            }
            return Some(body);
        }
    }
}

/// The `[shape] kind = "file"` library.
fn read_library(l: &LoadedScene, t: &ShapeTable) -> Result<Vec<Polyhedron>> {
    let path = t.file.as_ref().expect("resolved");
    let shown = path.display().to_string();
    let err = |message: String| l.value_error("shape.file", format!("{shown}: {message}"));
    if is_json(path) {
        let text =
            std::fs::read_to_string(path).map_err(|e| err(format!("cannot read it: {e}")))?;
        return crate::geometry::packing::parse_shapes(&text)
            .map(|shapes| shapes.iter().map(Polyhedron::normalised).collect())
            .map_err(err);
    }
    let files: Vec<PathBuf> = if path.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| err(format!("cannot read the folder: {e}")))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.is_file()
                    && p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                        let n = n.to_ascii_lowercase();
                        n.ends_with(".anm") || n.ends_with("anm.dat")
                    })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(err(
                "the folder holds no spherical-harmonic files (*.anm, *anm.dat)".into(),
            ));
        }
        files
    } else {
        vec![path.clone()]
    };
    let n = t.vertices.expect("resolved");
    files
        .iter()
        .map(|f| {
            let name = f.display().to_string();
            let ferr = |message: String| l.value_error("shape.file", format!("{name}: {message}"));
            let text = std::fs::read_to_string(f).map_err(|e| ferr(format!("cannot read it: {e}")))?;
            let h = Harmonics::parse(&text).map_err(ferr)?;
            let hull = h.hull(n).map_err(ferr)?;
            let v_hull = hull.mass_properties().volume;
            let v_true = h.volume();
            tracing::info!(
                "shape.file: {name}: the hull of {n} directions has volume {v_hull:.6e}, the harmonic shape {v_true:.6e} (ratio {:.5})",
                v_hull / v_true
            );
            Ok(hull.normalised())
        })
        .collect()
}

/// A spherical-harmonic particle: r(θ, φ) = Re Σ aₙₘ Yₙₘ(θ, φ) (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Harmonics {
    /// The largest degree N.
    pub degree: usize,
    /// aₙₘ as (re, im), at index n² + n + m (m from −n to n).
    pub coefficients: Vec<(f64, f64)>,
}

/// The largest degree of a spherical-harmonic file.
pub const MAX_DEGREE: usize = 200;

impl Harmonics {
    /// Reads lines `n m Re Im` (blank lines skipped; a missing coefficient is 0). Errors name the line.
    pub fn parse(text: &str) -> std::result::Result<Harmonics, String> {
        let mut rows = Vec::new();
        for (k, line) in text.lines().enumerate() {
            let fields: Vec<&str> = line.split_whitespace().collect();
            if fields.is_empty() {
                continue;
            }
            let bad = || {
                format!(
                    "line {}: expected four numbers, n m Re(a_nm) Im(a_nm) with 0 ≤ n ≤ {MAX_DEGREE} and |m| ≤ n, got \"{}\"",
                    k + 1,
                    line.trim()
                )
            };
            if fields.len() != 4 {
                return Err(bad());
            }
            let n: usize = fields[0].parse().map_err(|_| bad())?;
            let m: i64 = fields[1].parse().map_err(|_| bad())?;
            let re: f64 = fields[2].parse().map_err(|_| bad())?;
            let im: f64 = fields[3].parse().map_err(|_| bad())?;
            if n > MAX_DEGREE || m.unsigned_abs() as usize > n || !re.is_finite() || !im.is_finite()
            {
                return Err(bad());
            }
            rows.push((n, m, re, im));
        }
        let degree = rows
            .iter()
            .map(|r| r.0)
            .max()
            .ok_or("holds no coefficients")?;
        let mut coefficients = vec![(0.0, 0.0); (degree + 1) * (degree + 1)];
        for (n, m, re, im) in rows {
            coefficients[((n * n + n) as i64 + m) as usize] = (re, im);
        }
        Ok(Harmonics {
            degree,
            coefficients,
        })
    }

    /// r in the direction (θ, φ): θ from +z, φ about z from +x.
    pub fn radius(&self, theta: f64, phi: f64) -> f64 {
        let (x, s) = (theta.cos(), theta.sin());
        let nmax = self.degree;
        // Orthonormal associated Legendre functions with the Condon–Shortley phase, P̄ₙᵐ (Yₙₘ = P̄ₙᵐ e^{imφ}),
        // by the standard stable recursions in n at fixed m.
        let mut r = 0.0;
        let mut pmm = (0.25 / PI).sqrt();
        for m in 0..=nmax {
            if m > 0 {
                pmm *= -((2 * m + 1) as f64 / (2 * m) as f64).sqrt() * s;
            }
            let (c, sn) = ((m as f64 * phi).cos(), (m as f64 * phi).sin());
            let mut add = |n: usize, p: f64| {
                let (yr, yi) = (p * c, p * sn);
                let (ar, ai) = self.coefficients[n * n + n + m];
                r += ar * yr - ai * yi;
                if m > 0 {
                    // Yₙ,₋ₘ = (−1)ᵐ Ȳₙₘ.
                    let sign = if m % 2 == 0 { 1.0 } else { -1.0 };
                    let (br, bi) = self.coefficients[n * n + n - m];
                    r += sign * (br * yr + bi * yi);
                }
            };
            add(m, pmm);
            if m == nmax {
                break;
            }
            let mut p1 = (2.0 * m as f64 + 3.0).sqrt() * x * pmm;
            add(m + 1, p1);
            let mut p0 = pmm;
            for n in m + 2..=nmax {
                let (nf, mf) = (n as f64, m as f64);
                let a = ((4.0 * nf * nf - 1.0) / (nf * nf - mf * mf)).sqrt();
                let b = (((nf - 1.0).powi(2) - mf * mf) / (4.0 * (nf - 1.0).powi(2) - 1.0)).sqrt();
                let p2 = a * (x * p1 - b * p0);
                add(n, p2);
                p0 = p1;
                p1 = p2;
            }
        }
        r
    }

    /// The true volume ⅓ ∮ r³ dΩ: Gauss–Legendre in cos θ and equal steps in φ, exact for the degree-3N
    /// polynomial r³.
    pub fn volume(&self) -> f64 {
        let k = 3 * self.degree / 2 + 2;
        let m = 3 * self.degree + 2;
        let (nodes, weights) = gauss_legendre(k);
        let mut sum = 0.0;
        for (x, w) in nodes.iter().zip(&weights) {
            let theta = x.clamp(-1.0, 1.0).acos();
            for j in 0..m {
                let phi = 2.0 * PI * j as f64 / m as f64;
                sum += w * self.radius(theta, phi).powi(3);
            }
        }
        sum * (2.0 * PI / m as f64) / 3.0
    }

    /// The convex hull of the surface points at `n` Fibonacci directions. Refused when r ≤ 0 in one of
    /// them (not a star-shaped surface about the origin).
    pub fn hull(&self, n: usize) -> std::result::Result<Polyhedron, String> {
        let mut points = Vec::with_capacity(n);
        for u in fibonacci_directions(n) {
            let theta = u.z.clamp(-1.0, 1.0).acos();
            let phi = u.y.atan2(u.x);
            let r = self.radius(theta, phi);
            if !(r > 0.0 && r.is_finite()) {
                return Err(format!(
                    "r(θ, φ) = {r} ≤ 0 at θ = {theta:.4}, φ = {phi:.4}: not a star-shaped particle about its origin"
                ));
            }
            points.push((u * r).to_array());
        }
        Polyhedron::hull(&points).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::error::Error;
    use crate::scene;

    /// The quickstart scene with `[shape]` overrides.
    /// A scene of spheres without stage tables that refuse grains (`scenes/rsa-mono.toml`), with `set`.
    fn with(set: &[&str]) -> Result<LoadedScene> {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/rsa-mono.toml");
        scene::read(Some(&path), &set)
    }

    /// The key a refusal names.
    fn refused_key(r: Result<impl std::fmt::Debug>) -> String {
        match r {
            Err(Error::SceneValue { key, .. }) => key,
            other => panic!("expected a refused key, got {other:?}"),
        }
    }

    /// The surface of the ellipsoid of semi-axes a, b, c: ∫∫ √(b²c²(1−x²)cos²φ + a²c²(1−x²)sin²φ + a²b²x²)
    /// dx dφ over x = cos θ ∈ [−1, 1], φ ∈ [0, 2π) (Gauss–Legendre × equal steps; the integrand is smooth).
    fn ellipsoid_surface([a, b, c]: [f64; 3]) -> f64 {
        let (nodes, weights) = gauss_legendre(200);
        let m = 400;
        let mut s = 0.0;
        for (x, w) in nodes.iter().zip(&weights) {
            for j in 0..m {
                let phi = 2.0 * PI * j as f64 / m as f64;
                let q = 1.0 - x * x;
                s += w
                    * (b * b * c * c * q * phi.cos().powi(2)
                        + a * a * c * c * q * phi.sin().powi(2)
                        + a * a * b * b * x * x)
                        .sqrt();
            }
        }
        s * 2.0 * PI / m as f64
    }

    #[test]
    fn the_tests_ellipsoid_surface_quadrature_gives_the_sphere() {
        assert!((ellipsoid_surface([1.0; 3]) - 4.0 * PI).abs() < 1e-10);
    }

    #[test]
    fn ellipsoid_hulls_converge_to_the_ellipsoid() {
        // Donev's ellipsoid 1.25 : 1 : 0.8 and the CT's mean proportions 2 : 1.55 : 1.
        for axes in [[1.25, 1.0, 0.8], [2.0, 1.55, 1.0]] {
            let v_exact = 4.0 / 3.0 * PI * axes[0] * axes[1] * axes[2];
            let s_exact = ellipsoid_surface(axes);
            let mut previous = 0.0;
            println!("axes {axes:?}: vertices, V_hull/V, S_hull/S, (S/V^(2/3)) hull/exact");
            for n in [16, 32, 64, 128, 256, 512, 1024] {
                let a = DVec3::from_array(axes);
                let pts: Vec<[f64; 3]> = fibonacci_directions(n)
                    .into_iter()
                    .map(|u| (u * a).to_array())
                    .collect();
                let h = Polyhedron::hull(&pts).unwrap();
                let (v, s) = (h.mass_properties().volume, h.surface_area());
                let shape = (s / v.powf(2.0 / 3.0)) / (s_exact / v_exact.powf(2.0 / 3.0));
                println!("{n:5} {:.5} {:.5} {:.5}", v / v_exact, s / s_exact, shape);
                assert!(v < v_exact && s < s_exact, "an inscribed hull is smaller");
                assert!(v / v_exact > previous, "more points, more volume");
                previous = v / v_exact;
                if n == DEFAULT_ELLIPSOID_VERTICES {
                    assert!(v / v_exact > 0.9 && s / s_exact > 0.95, "{n}: {v} {s}");
                    // Normalised to equal volume, the surface is within 1.5 % of the ellipsoid's.
                    assert!((shape - 1.0).abs() < 0.015, "{shape}");
                }
            }
        }
        // The body frame puts the longest axis along x, the shortest along z, and measures the axes' ratios.
        let e = extents(&ellipsoid([0.8, 1.25, 1.0], 256).unwrap());
        assert!(
            (e[0] / e[2] - 1.25 / 0.8).abs() < 0.01 && (e[1] / e[2] - 1.0 / 0.8).abs() < 0.01,
            "{e:?}"
        );
    }

    /// The mean surface ratio, its spread, the mean L/T and W/T (body-frame extents), the mean width W/d,
    /// and the mean and largest relative errors of the extents' proportions against the drawn ones, over
    /// `n` grains of `vertices` points with the CT laws.
    fn grain_statistics(vertices: usize, n: usize) -> [f64; 7] {
        let laws = GrainLaws {
            elongation: CT_ELONGATION,
            flatness: CT_FLATNESS,
            vertices,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        rng.set_stream(SHAPE_STREAM);
        let mut sum = [0.0; 7];
        for _ in 0..n {
            // Draw the proportions as the grain will, then build the grain from the same stream state.
            let mut peek = rng.clone();
            let (l_t, w_t) = laws.ratios(&mut peek).unwrap();
            let g = laws.grain(&mut rng).unwrap();
            assert!((g.mass_properties().volume - PI / 6.0).abs() < 1e-12);
            let e = extents(&g);
            let err = ((e[0] / e[2] - l_t).abs() / l_t).max((e[1] / e[2] - w_t).abs() / w_t);
            let r = surface_ratio(&g);
            sum[0] += r;
            sum[1] += r * r;
            sum[2] += e[0] / e[2];
            sum[3] += e[1] / e[2];
            sum[4] += e[1];
            sum[5] += err;
            sum[6] = f64::max(sum[6], err);
        }
        let m = |k: usize| sum[k] / n as f64;
        [
            m(0),
            (m(1) - m(0) * m(0)).sqrt(),
            m(2),
            m(3),
            m(4),
            m(5),
            sum[6],
        ]
    }

    #[test]
    fn cement_grains_have_the_ct_statistics() {
        println!("points, S/S_sphere, spread, L/T, W/T, W/d, mean and largest proportion error");
        for vertices in [8, 10, 12, 16, 24, 32, 64] {
            let s = grain_statistics(vertices, 400);
            println!(
                "{vertices:3} {:.3} {:.3} {:.3} {:.3} {:.3} {:.1e} {:.1e}",
                s[0], s[1], s[2], s[3], s[4], s[5], s[6]
            );
            if vertices == DEFAULT_CEMENT_VERTICES {
                // The CT's 1.32 ± 0.08.
                assert!(
                    (s[0] - CT_SURFACE_RATIO.0).abs() < 0.5 * CT_SURFACE_RATIO.1,
                    "{s:?}"
                );
                // The truncation L/T ≥ W/T ≥ 1 lifts the means a little above the laws'.
                assert!(
                    (s[2] - CT_ELONGATION.0).abs() < 0.3 && (s[3] - CT_FLATNESS.0).abs() < 0.2,
                    "{s:?}"
                );
                // The achieved extents are the drawn proportions.
                assert!(s[5] < 1e-3, "{s:?}");
            }
        }
    }

    #[test]
    fn no_table_and_sphere_have_no_library_and_write_no_table() {
        let plain = with(&[]).unwrap();
        assert!(library(&plain).unwrap().is_none());
        assert!(!plain.to_toml().contains("[shape]"));
        let sphere = with(&["shape.kind=\"sphere\""]).unwrap();
        assert!(library(&sphere).unwrap().is_none());
        // Everything else about the scene is unchanged.
        let mut t = sphere.scene.to_table();
        t.remove("shape");
        assert_eq!(t, plain.scene.to_table());
    }

    #[test]
    fn libraries_are_deterministic_and_normalised() {
        let e = with(&["shape.kind=\"ellipsoid\"", "shape.axes=[1.25, 1, 0.8]"]).unwrap();
        let lib = library(&e).unwrap().unwrap();
        assert_eq!(lib.len(), 1);
        assert_eq!(lib[0].vertices.len(), DEFAULT_ELLIPSOID_VERTICES);
        assert!(
            e.to_toml()
                .contains(&format!("vertices = {DEFAULT_ELLIPSOID_VERTICES}"))
        );
        let c = ["shape.kind=\"cement\"", "shape.library_size=5"];
        let a = library(&with(&c).unwrap()).unwrap().unwrap();
        assert_eq!(a.len(), 5);
        assert_eq!(a, library(&with(&c).unwrap()).unwrap().unwrap());
        assert!(
            a.iter()
                .all(|p| (p.mass_properties().volume - PI / 6.0).abs() < 1e-12)
        );
        assert_ne!(a[0], a[1]);
        let other = library(&with(&[c[0], c[1], "seed=2"]).unwrap())
            .unwrap()
            .unwrap();
        assert_ne!(a, other, "another seed, other grains");
        // The resolved table records the CT defaults.
        let toml = with(&c).unwrap().to_toml();
        assert!(
            toml.contains("elongation_mean = 2.0") && toml.contains("flatness_spread = 0.45"),
            "{toml}"
        );
    }

    #[test]
    fn bad_shape_tables_are_refused_by_key() {
        let cases: [(&[&str], &str); 12] = [
            (&["shape.kind=\"cube\""], "shape.kind"),
            (&["shape.kind=\"ellipsoid\""], "shape.axes"),
            (
                &["shape.kind=\"ellipsoid\"", "shape.axes=[1, 0, 1]"],
                "shape.axes",
            ),
            (
                &["shape.kind=\"ellipsoid\"", "shape.axes=[1, nan, 1]"],
                "shape.axes",
            ),
            (
                &[
                    "shape.kind=\"ellipsoid\"",
                    "shape.axes=[1, 1, 1]",
                    "shape.vertices=3",
                ],
                "shape.vertices",
            ),
            (
                &["shape.kind=\"cement\"", "shape.elongation_spread=-0.1"],
                "shape.elongation_spread",
            ),
            (
                &["shape.kind=\"cement\"", "shape.flatness_spread=-1"],
                "shape.flatness_spread",
            ),
            (
                &["shape.kind=\"cement\"", "shape.flatness_mean=0.5"],
                "shape.flatness_mean",
            ),
            (
                &["shape.kind=\"cement\"", "shape.flatness_mean=3"],
                "shape.flatness_mean",
            ),
            (
                &["shape.kind=\"cement\"", "shape.axes=[1, 1, 1]"],
                "shape.axes",
            ),
            (&["shape.vertices=20"], "shape.vertices"),
            (&["shape.kind=\"file\""], "shape.file"),
        ];
        for (set, key) in cases {
            assert_eq!(refused_key(with(set)), key, "{set:?}");
        }
        // An unknown key: "did you mean".
        match with(&["shape.vertex=20"]) {
            Err(e @ Error::SceneValue { .. }) => {
                assert!(e.to_string().contains("did you mean shape.vertices"), "{e}");
                assert_eq!(e.exit_code(), 2);
            }
            other => panic!("{other:?}"),
        }
        match with(&["shape.kind=\"cube\""]) {
            Err(e) => assert!(e.to_string().contains("ellipsoid"), "{e}"),
            Ok(_) => panic!("accepted"),
        }
    }

    #[test]
    fn shapes_json_files_are_read_checked_and_named() {
        let dir = tempfile::tempdir().unwrap();
        let cube: Vec<[f64; 3]> = (0..8)
            .map(|i| [0, 1, 2].map(|k| (i >> k & 1) as f64))
            .collect();
        let c = Polyhedron::hull(&cube).unwrap();
        let file = |name: &str, shapes: serde_json::Value| {
            let path = dir.path().join(name);
            std::fs::write(&path, serde_json::json!({ "shapes": shapes }).to_string()).unwrap();
            path.display().to_string()
        };
        let good = file(
            "good.json",
            serde_json::json!([{"id": 0, "vertices": c.vertices, "faces": c.faces}]),
        );
        let l = with(&["shape.kind=\"file\"", &format!("shape.file=\"{good}\"")]).unwrap();
        let lib = library(&l).unwrap().unwrap();
        assert_eq!(lib, vec![c.normalised()]);
        // Directions are not a shapes.json's key.
        assert_eq!(
            refused_key(with(&[
                "shape.kind=\"file\"",
                &format!("shape.file=\"{good}\""),
                "shape.vertices=9"
            ])),
            "shape.vertices"
        );
        let mut dented = c.vertices.clone();
        dented[7] = [0.6, 0.6, 0.6];
        let mut flat = c.vertices.clone();
        for p in &mut flat {
            p[2] = 0.0;
        }
        for (name, shapes, says) in [
            (
                "dent.json",
                serde_json::json!([{"id": 0, "vertices": c.vertices, "faces": c.faces},
                                   {"id": 1, "vertices": dented, "faces": c.faces}]),
                "shape id 1: the shape is not convex",
            ),
            (
                "flat.json",
                serde_json::json!([{"id": 0, "vertices": flat, "faces": c.faces}]),
                "shape id 0",
            ),
            (
                "ids.json",
                serde_json::json!([{"id": 3, "vertices": c.vertices, "faces": c.faces}]),
                "id 3",
            ),
            ("empty.json", serde_json::json!([]), "no shapes"),
        ] {
            let path = file(name, shapes);
            let l = with(&["shape.kind=\"file\"", &format!("shape.file=\"{path}\"")]).unwrap();
            match library(&l) {
                Err(e @ Error::SceneValue { .. }) => {
                    let text = e.to_string();
                    assert!(
                        text.contains("shape.file") && text.contains(name) && text.contains(says),
                        "{text}"
                    );
                }
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    /// A harmonic file of the given (n, m, re, im) rows.
    fn anm(rows: &[(usize, i64, f64, f64)]) -> String {
        rows.iter()
            .map(|(n, m, a, b)| format!("{n} {m} {a:.17e} {b:.17e}\n"))
            .collect()
    }

    #[test]
    fn spherical_harmonic_particles_have_their_exact_volumes() {
        let r0 = 3.0;
        // A pure a₀₀ sphere: r = a₀₀ Y₀₀ = a₀₀/√(4π).
        let sphere = Harmonics::parse(&anm(&[(0, 0, r0 * (4.0 * PI).sqrt(), 0.0)])).unwrap();
        assert!((sphere.radius(0.7, 2.0) - r0).abs() < 1e-12);
        let v_sphere = 4.0 / 3.0 * PI * r0.powi(3);
        assert!((sphere.volume() / v_sphere - 1.0).abs() < 1e-13);
        // The limaçon of revolution r = R + d cos θ (convex for d ≤ R/2): V = (4π/3)(R³ + R d²), with
        // Y₁₀ = √(3/4π) cos θ; and the same turned onto x, r = R + d sin θ cos φ =
        // R + d √(2π/3) (Y₁,₋₁ − Y₁₁), which tests the phases of m ≠ 0.
        let d = 0.3 * r0;
        let a00 = r0 * (4.0 * PI).sqrt();
        let along_z = Harmonics::parse(&anm(&[
            (0, 0, a00, 0.0),
            (1, 0, d * (4.0 * PI / 3.0).sqrt(), 0.0),
        ]))
        .unwrap();
        let k = d * (2.0 * PI / 3.0).sqrt();
        let along_x =
            Harmonics::parse(&anm(&[(0, 0, a00, 0.0), (1, 1, -k, 0.0), (1, -1, k, 0.0)])).unwrap();
        let v_limacon = 4.0 / 3.0 * PI * (r0.powi(3) + r0 * d * d);
        println!("directions, V_hull/V: sphere, limaçon along z, along x");
        for h in [&along_z, &along_x] {
            assert!(
                (h.volume() / v_limacon - 1.0).abs() < 1e-12,
                "{}",
                h.volume()
            );
        }
        assert!((along_x.radius(PI / 2.0, 0.0) - (r0 + d)).abs() < 1e-12);
        assert!((along_x.radius(PI / 2.0, PI) - (r0 - d)).abs() < 1e-12);
        assert!((along_x.radius(0.3, PI / 2.0) - r0).abs() < 1e-12);
        for n in [64, 128, 256, 512, 1024, 2048] {
            let ratios: Vec<f64> = [
                (&sphere, v_sphere),
                (&along_z, v_limacon),
                (&along_x, v_limacon),
            ]
            .iter()
            .map(|(h, v)| h.hull(n).unwrap().mass_properties().volume / v)
            .collect();
            println!("{n:5} {:.5} {:.5} {:.5}", ratios[0], ratios[1], ratios[2]);
            // Inscribed in a convex body: below 1, and close at the default count.
            assert!(ratios.iter().all(|&r| r < 1.0));
            if n == DEFAULT_HARMONIC_VERTICES {
                assert!(ratios.iter().all(|&r| r > 0.97), "{ratios:?}");
            }
        }
        let x = extents(&along_x.hull(1024).unwrap());
        assert!((x[0] - 2.0 * r0).abs() < 0.02 * r0, "{x:?}");
        // A higher degree: Y₃₂ adds a bump; its volume still by quadrature matches a fine direct sum.
        let bumpy = Harmonics::parse(&anm(&[
            (0, 0, a00, 0.0),
            (3, 2, 0.2, 0.1),
            (3, -2, 0.2, -0.1),
        ]))
        .unwrap();
        let (nodes, weights) = gauss_legendre(80);
        let mut brute = 0.0;
        for (x, w) in nodes.iter().zip(&weights) {
            for j in 0..160 {
                brute += w * bumpy.radius(x.acos(), 2.0 * PI * j as f64 / 160.0).powi(3);
            }
        }
        brute *= 2.0 * PI / 160.0 / 3.0;
        assert!((bumpy.volume() / brute - 1.0).abs() < 1e-12);
    }

    #[test]
    fn harmonic_files_and_folders_load_and_bad_ones_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let set = dir.path().join("set");
        std::fs::create_dir(&set).unwrap();
        let a00 = (4.0 * PI).sqrt();
        std::fs::write(
            set.join("b-anm.dat"),
            anm(&[(0, 0, a00, 0.0), (1, 0, 0.4, 0.0)]),
        )
        .unwrap();
        std::fs::write(set.join("a.anm"), anm(&[(0, 0, a00, 0.0)])).unwrap();
        std::fs::write(set.join("notes.txt"), "not a shape").unwrap();
        let l = with(&[
            "shape.kind=\"file\"",
            &format!("shape.file=\"{}\"", set.display()),
            "shape.vertices=200",
        ])
        .unwrap();
        let lib = library(&l).unwrap().unwrap();
        assert_eq!(lib.len(), 2);
        assert_eq!(
            lib[0].vertices.len(),
            200,
            "a.anm first, a sphere: every direction a vertex"
        );
        let bad = dir.path().join("bad.anm");
        for (text, says) in [
            ("0 0 3.5\n", "line 1"),
            ("0 0 3.5 0\n1 2 0.1 0\n", "line 2"),
            ("0 0 1 0\n1 0 3 0\n", "≤ 0"),
            ("", "no coefficients"),
        ] {
            std::fs::write(&bad, text).unwrap();
            let l = with(&[
                "shape.kind=\"file\"",
                &format!("shape.file=\"{}\"", bad.display()),
            ])
            .unwrap();
            match library(&l) {
                Err(e @ Error::SceneValue { .. }) => {
                    let t = e.to_string();
                    assert!(t.contains("bad.anm") && t.contains(says), "{t}");
                }
                other => panic!("{text:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn a_shaped_scene_with_hydration_is_refused() {
        let set = ["shape.kind=\"cement\"", "hydration.end_h=10"];
        match with(&set) {
            Err(e @ Error::SceneValue { .. }) => {
                let t = e.to_string();
                assert!(
                    t.contains("[hydration]") && t.contains("[shape]") && t.contains("sphere"),
                    "{t}"
                );
                assert_eq!(e.exit_code(), 2);
            }
            other => panic!("{other:?}"),
        }
        with(&["shape.kind=\"sphere\"", "hydration.end_h=10"]).unwrap();
    }
}
