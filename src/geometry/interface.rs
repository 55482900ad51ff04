//! The interface the ITZ forms against, and the distances measured from it.
//!
//! An [`Interface`] gives the distance of a point to it, folded over its faces (a point counts for the
//! nearest face), the largest such distance in the specimen, and where the bulk region begins. Its first
//! implementation is [`Walls`]: the pair of planar box walls normal to one axis, x = lo and x = hi. The
//! distance of a point is min(x − lo, hi − x) ∈ [0, L/2]; the section surfaces at distance d are the
//! planes x = lo + d and x = hi − d (one plane at d = L/2); the bulk region is by default the central half
//! of the box, d ≥ L/4. Stereology ([`crate::models::stereology`]), the configuration profile and the
//! compaction's wall profile ([`wall_profile`]) measure their distances through it. Its normal at a
//! point (the wall axis; around a grain the radial direction) is what the grains' orientation profile
//! measures their axes against ([`crate::stages::configuration`]).
//!
//! Exact sphere–slab volumes: the volume of a sphere of centre coordinate c and radius r between the planes
//! x = a and x = b is π ∫ (r² − (x − c)²) dx over [a, b] ∩ [c − r, c + r] (a spherical segment).
//!
//! The second implementation is [`Grain`]: a spherical aggregate grain of radius R (`[interface] shape =
//! "sphere"`). The distance of a point is its distance to the grain's surface, δ = |p − c| − R (0 inside
//! the grain); the largest distance in the box is that of its farthest corner. Its profiles are measured in
//! spherical shells R + a ≤ |p − c| ≤ R + b, exactly from closed forms (µm):
//!
//! * the volume common to two balls of radii a and b whose centres are d apart (a lens),
//!   V = π (a + b − d)² (d² + 2d(a + b) − 3(a − b)²) / (12 d) for |a − b| < d < a + b, the smaller ball
//!   for d ≤ |a − b| and 0 for d ≥ a + b ([`ball_lens_volume`]); a shell's share is the difference of two;
//! * the area of a sphere of radius r, centre at distance d from c, inside the ball |p − c| < ρ: the
//!   spherical zone cos θ < (ρ² − d² − r²)/(2dr) (θ from the direction away from c), of area
//!   2πr²(1 + clamp(…, −1, 1)) (Archimedes: a zone's area is proportional to its height)
//!   ([`sphere_area_inside_ball`]);
//! * in a plane, the same for discs: the lens area of two discs of radii a, b, centres d apart,
//!   a² acos((d² + a² − b²)/(2da)) + b² acos((d² + b² − a²)/(2db)) − ½√((−d+a+b)(d+a−b)(d−a+b)(d+a+b))
//!   ([`disc_lens_area`]), and the arc length of a circle of radius r inside a disc of radius ρ,
//!   2r(π − acos(clamp((ρ² − d² − r²)/(2dr), −1, 1))) ([`circle_length_inside_disc`]).
//!
//! These are the standard lens formulas (e.g. Weisstein, "Sphere–Sphere Intersection" and
//! "Circle–Circle Intersection", MathWorld); the tests check them against direct integration.

use serde::{Deserialize, Serialize};

use super::packing::Packing;

/// The axis normal to the interfaces.
#[derive(
    Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq, Eq, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    #[default]
    X,
    Y,
    Z,
}

/// What the profiles measure their distances from.
pub trait Interface {
    /// Distance (µm) of the point `p` to the interface, folded over its faces.
    fn distance(&self, p: [f64; 3]) -> f64;
    /// The largest folded distance in the specimen (µm).
    fn max_distance(&self) -> f64;
    /// The unit normal of the interface at its point nearest `p` (either sense: the orientation measures
    /// are even in it).
    fn normal(&self, p: [f64; 3]) -> [f64; 3];
    /// Where the bulk region begins by default (µm from the interface): half the largest distance.
    fn default_bulk_from(&self) -> f64 {
        0.5 * self.max_distance()
    }
}

/// Layers of width `width` parallel to an interface, out to `reach` (µm): layer k holds the distances
/// [k·w, (k + 1)·w), and the last one reaches to `reach` (its width between w/2 and 3w/2: no sliver of a
/// layer at the end), a distance of exactly `reach` (the box's centre plane between walls) included. Every profile against an interface is measured in
/// these (the hydration stage's phase profiles, [`crate::models::phase_profile`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layers {
    pub width: f64,
    pub reach: f64,
}

impl Layers {
    /// How many layers there are (at least one).
    pub fn count(&self) -> usize {
        (self.reach / self.width).round().max(1.0) as usize
    }

    /// The layer of distance `d`; None outside [0, reach].
    pub fn index(&self, d: f64) -> Option<usize> {
        (d >= 0.0 && d <= self.reach).then(|| ((d / self.width) as usize).min(self.count() - 1))
    }

    /// The distances [from, to) of layer `k`.
    pub fn bounds(&self, k: usize) -> (f64, f64) {
        let from = k as f64 * self.width;
        let last = k + 1 == self.count();
        (from, if last { self.reach } else { from + self.width })
    }
}

/// The pair of planar walls normal to `axis` at x = `lo` and x = `hi` (the box faces), sides 0 and 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walls {
    pub axis: usize,
    pub lo: f64,
    pub hi: f64,
    /// Half the distance between the walls, L/2: the largest folded distance.
    pub half: f64,
}

impl Walls {
    /// The box faces of `packing` normal to `axis`.
    pub fn of(packing: &Packing, axis: usize) -> Walls {
        let (lo, hi) = (packing.box_min[axis], packing.box_max[axis]);
        Walls {
            axis,
            lo,
            hi,
            half: 0.5 * (hi - lo),
        }
    }

    /// The coordinate along the axis of the section plane at distance `d` from wall `side`.
    pub fn plane(&self, side: usize, d: f64) -> f64 {
        if side == 0 { self.lo + d } else { self.hi - d }
    }

    /// The slab of distances [a, b] from wall `side` as coordinates along the axis (low, high).
    pub fn slab(&self, side: usize, a: f64, b: f64) -> (f64, f64) {
        if side == 0 {
            (self.lo + a, self.lo + b)
        } else {
            (self.hi - b, self.hi - a)
        }
    }

    /// The distances from each wall spanned by a sphere at coordinate `x` of radius `r`: (nearest, farthest).
    pub fn spans(&self, x: f64, r: f64) -> [(f64, f64); 2] {
        [
            (x - r - self.lo, x + r - self.lo),
            (self.hi - x - r, self.hi - x + r),
        ]
    }

    /// The signed distances of the coordinate `x` from each wall, [x − lo, hi − x].
    pub fn offsets(&self, x: f64) -> [f64; 2] {
        [x - self.lo, self.hi - x]
    }

    /// Whether the two walls' planes at distance `d` coincide (d = L/2).
    pub fn single_plane(&self, d: f64) -> bool {
        (self.half - d).abs() <= 1e-9 * self.half.max(1.0)
    }
}

impl Interface for Walls {
    fn distance(&self, p: [f64; 3]) -> f64 {
        let x = p[self.axis];
        (x - self.lo).min(self.hi - x).clamp(0.0, self.half)
    }

    fn max_distance(&self) -> f64 {
        self.half
    }

    /// The wall axis.
    fn normal(&self, _: [f64; 3]) -> [f64; 3] {
        let mut n = [0.0; 3];
        n[self.axis] = 1.0;
        n
    }
}

/// A spherical aggregate grain: centre c and radius R (µm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grain {
    pub centre: [f64; 3],
    pub radius: f64,
    /// The largest distance from its surface to a point of the box (its farthest corner), µm.
    pub reach: f64,
}

impl Grain {
    /// The grain of radius `r` at the centre of the box [box_min, box_max].
    pub fn centred(box_min: [f64; 3], box_max: [f64; 3], r: f64) -> Grain {
        let centre = [0, 1, 2].map(|k| 0.5 * (box_min[k] + box_max[k]));
        let corner = (0..3)
            .map(|k| (0.5 * (box_max[k] - box_min[k])).powi(2))
            .sum::<f64>()
            .sqrt();
        Grain {
            centre,
            radius: r,
            reach: corner - r,
        }
    }

    /// The grain of `packing`'s box centre.
    pub fn of(packing: &Packing, r: f64) -> Grain {
        Grain::centred(packing.box_min, packing.box_max, r)
    }

    /// Its volume 4πR³/3 (µm³).
    pub fn volume(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.radius.powi(3)
    }

    /// Distance of `p` to the centre (µm).
    pub fn centre_distance(&self, p: [f64; 3]) -> f64 {
        (0..3)
            .map(|k| (p[k] - self.centre[k]).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// The distance from the grain's surface to the nearest box wall (µm).
    pub fn clearance(&self, box_min: [f64; 3], box_max: [f64; 3]) -> f64 {
        (0..3)
            .map(|k| (self.centre[k] - box_min[k]).min(box_max[k] - self.centre[k]))
            .fold(f64::INFINITY, f64::min)
            - self.radius
    }

    /// How deep a sphere of centre `p` and radius `r` reaches into the grain, R + r − |p − c| (µm; ≤ 0
    /// when it does not).
    pub fn penetration(&self, p: [f64; 3], r: f64) -> f64 {
        self.radius + r - self.centre_distance(p)
    }
}

impl Interface for Grain {
    fn distance(&self, p: [f64; 3]) -> f64 {
        (self.centre_distance(p) - self.radius).max(0.0)
    }

    fn max_distance(&self) -> f64 {
        self.reach
    }

    /// The radial direction (p − c)/|p − c| (the x axis at the centre itself, where every direction is
    /// one).
    fn normal(&self, p: [f64; 3]) -> [f64; 3] {
        let d = self.centre_distance(p);
        if d > 0.0 {
            [0, 1, 2].map(|k| (p[k] - self.centre[k]) / d)
        } else {
            [1.0, 0.0, 0.0]
        }
    }
}

/// The interface of a specimen: the pair of walls or the grain, behind one [`Interface`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Specimen {
    Walls(Walls),
    Grain(Grain),
}

impl Specimen {
    /// "walls" or "sphere" (the `[interface] shape` of a grain).
    pub fn kind(&self) -> &'static str {
        match self {
            Specimen::Walls(_) => "walls",
            Specimen::Grain(_) => "sphere",
        }
    }
}

impl Interface for Specimen {
    fn distance(&self, p: [f64; 3]) -> f64 {
        match self {
            Specimen::Walls(w) => w.distance(p),
            Specimen::Grain(g) => g.distance(p),
        }
    }

    fn max_distance(&self) -> f64 {
        match self {
            Specimen::Walls(w) => w.max_distance(),
            Specimen::Grain(g) => g.max_distance(),
        }
    }

    fn normal(&self, p: [f64; 3]) -> [f64; 3] {
        match self {
            Specimen::Walls(w) => w.normal(p),
            Specimen::Grain(g) => g.normal(p),
        }
    }
}

/// The volume common to two balls of radii `a` and `b` whose centres are `d` apart (µm³).
pub fn ball_lens_volume(a: f64, b: f64, d: f64) -> f64 {
    let pi = std::f64::consts::PI;
    if a <= 0.0 || b <= 0.0 || d >= a + b {
        return 0.0;
    }
    if d <= (a - b).abs() {
        return 4.0 / 3.0 * pi * a.min(b).powi(3);
    }
    pi * (a + b - d).powi(2) * (d * d + 2.0 * d * (a + b) - 3.0 * (a - b).powi(2)) / (12.0 * d)
}

/// The area of the sphere of radius `r` whose centre is `d` from the centre of the ball of radius `rho`
/// that lies inside that ball (µm²).
pub fn sphere_area_inside_ball(r: f64, d: f64, rho: f64) -> f64 {
    let full = 4.0 * std::f64::consts::PI * r * r;
    if rho <= 0.0 {
        return 0.0;
    }
    if d + r <= rho {
        return full;
    }
    if d >= r + rho || r - d >= rho {
        // Outside the ball, or the ball lies inside the sphere, clear of its surface.
        return 0.0;
    }
    let c = ((rho * rho - d * d - r * r) / (2.0 * d * r)).clamp(-1.0, 1.0);
    2.0 * std::f64::consts::PI * r * r * (1.0 + c)
}

/// The area common to two discs of radii `a` and `b` whose centres are `d` apart (µm²).
pub fn disc_lens_area(a: f64, b: f64, d: f64) -> f64 {
    let pi = std::f64::consts::PI;
    if a <= 0.0 || b <= 0.0 || d >= a + b {
        return 0.0;
    }
    if d <= (a - b).abs() {
        return pi * a.min(b).powi(2);
    }
    let ca = ((d * d + a * a - b * b) / (2.0 * d * a)).clamp(-1.0, 1.0);
    let cb = ((d * d + b * b - a * a) / (2.0 * d * b)).clamp(-1.0, 1.0);
    let k = ((-d + a + b) * (d + a - b) * (d - a + b) * (d + a + b)).max(0.0);
    a * a * ca.acos() + b * b * cb.acos() - 0.5 * k.sqrt()
}

/// The length of the circle of radius `r` whose centre is `d` from the centre of the disc of radius `rho`
/// that lies inside that disc (µm).
pub fn circle_length_inside_disc(r: f64, d: f64, rho: f64) -> f64 {
    let full = 2.0 * std::f64::consts::PI * r;
    if rho <= 0.0 {
        return 0.0;
    }
    if d + r <= rho {
        return full;
    }
    if d >= r + rho || r - d >= rho {
        return 0.0;
    }
    let c = ((rho * rho - d * d - r * r) / (2.0 * d * r)).clamp(-1.0, 1.0);
    2.0 * r * (std::f64::consts::PI - c.acos())
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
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
        let walls = Walls::of(p, k);
        let area = e[(k + 1) % 3] * e[(k + 2) % 3];
        for s in &p.spheres {
            for dist in walls.offsets(s.center[k]) {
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
    use crate::geometry::packing::Sphere;

    #[test]
    fn slab_volumes_are_exact() {
        let pi = std::f64::consts::PI;
        assert!((slab_volume(0.0, 2.0, -5.0, 5.0) - 32.0 / 3.0 * pi).abs() < 1e-12);
        assert!((slab_volume(0.0, 2.0, 0.0, 5.0) - 16.0 / 3.0 * pi).abs() < 1e-12);
        // A cap of height 1 of a unit sphere: π h² (3r − h)/3 = 2π/3.
        assert!((slab_volume(0.0, 1.0, 0.0, 3.0) - 2.0 * pi / 3.0).abs() < 1e-12);
        assert_eq!(slab_volume(0.0, 1.0, 1.5, 3.0), 0.0);
    }

    /// Volume of ball (b, at distance d on the x axis) inside ball (a, at the origin) by integrating
    /// its cross-sections along x: both discs of a cross-section are centred on the axis, so their
    /// common area is π min(a² − x², b² − (x − d)²) (midpoint rule).
    fn lens_by_slices(a: f64, b: f64, d: f64) -> f64 {
        let n = 200_000;
        let (lo, hi) = ((-a).max(d - b), a.min(d + b));
        if hi <= lo {
            return 0.0;
        }
        let h = (hi - lo) / n as f64;
        (0..n)
            .map(|i| {
                let x = lo + (i as f64 + 0.5) * h;
                let ra = (a * a - x * x).max(0.0);
                let rb = (b * b - (x - d).powi(2)).max(0.0);
                std::f64::consts::PI * ra.min(rb) * h
            })
            .sum()
    }

    #[test]
    fn ball_lenses_match_slices_and_limits() {
        let pi = std::f64::consts::PI;
        for (a, b, d) in [
            (10.0f64, 3.0f64, 11.0f64),
            (10.0, 3.0, 8.0),
            (5.0, 5.0, 5.0),
            (2.0, 7.0, 6.5),
        ] {
            let exact = ball_lens_volume(a, b, d);
            let num = lens_by_slices(a, b, d);
            assert!(
                (exact - num).abs() < 1e-6 * num.max(1.0),
                "{a} {b} {d}: {exact} {num}"
            );
        }
        // Two unit balls at distance 1: 5π/12.
        assert!((ball_lens_volume(1.0, 1.0, 1.0) - 5.0 * pi / 12.0).abs() < 1e-12);
        assert!((ball_lens_volume(10.0, 2.0, 5.0) - 32.0 / 3.0 * pi).abs() < 1e-9);
        assert_eq!(ball_lens_volume(1.0, 1.0, 2.5), 0.0);
        // Continuity at d = a + b and d = a − b.
        assert!(ball_lens_volume(10.0, 2.0, 12.0 - 1e-9) < 1e-12);
        assert!((ball_lens_volume(10.0, 2.0, 8.0 + 1e-9) - 32.0 / 3.0 * pi).abs() < 1e-6);
    }

    #[test]
    fn sphere_zones_inside_a_ball_are_archimedes() {
        let pi = std::f64::consts::PI;
        // A unit sphere centred on the ball's surface (d = ρ = 10): the zone below the plane at height
        // (ρ² − d² − r²)/(2d) = −0.05 from its centre: 2π r · (1 − 0.05).
        assert!((sphere_area_inside_ball(1.0, 10.0, 10.0) - 2.0 * pi * 0.95).abs() < 1e-12);
        assert!((sphere_area_inside_ball(1.0, 3.0, 10.0) - 4.0 * pi).abs() < 1e-12);
        assert_eq!(sphere_area_inside_ball(1.0, 12.0, 10.0), 0.0);
        // The ball inside a large sphere, clear of its surface.
        assert_eq!(sphere_area_inside_ball(10.0, 1.0, 2.0), 0.0);
        // Two spheres that cut each other: the area of each inside the other over a shell split adds up.
        let (r, d) = (2.0, 5.0);
        let inner = sphere_area_inside_ball(r, d, 4.5);
        let outer = sphere_area_inside_ball(r, d, 6.0) - inner;
        assert!(
            (inner + outer + (4.0 * pi * r * r - sphere_area_inside_ball(r, d, 6.0))
                - 4.0 * pi * r * r)
                .abs()
                < 1e-12
        );
        // Cap height from the closed form: the plane |p|² = 4.5² meets the sphere at x = (ρ² + d² − r²)/(2d)
        // from the ball centre; the zone nearer the ball centre has height x − (d − r).
        let x = (4.5f64 * 4.5 + d * d - r * r) / (2.0 * d);
        assert!((inner - 2.0 * pi * r * (x - (d - r))).abs() < 1e-12);
    }

    #[test]
    fn disc_lenses_and_arcs_match_direct_integration() {
        let pi = std::f64::consts::PI;
        // Area: integrate chord lengths of disc b inside disc a along x.
        for (a, b, d) in [(10.0f64, 3.0f64, 11.0f64), (4.0, 4.0, 3.0), (2.0, 7.0, 6.0)] {
            let n = 200_000;
            let (lo, hi) = ((-a).max(d - b), a.min(d + b));
            let h = (hi - lo) / n as f64;
            let num: f64 = (0..n)
                .map(|i| {
                    let x = lo + (i as f64 + 0.5) * h;
                    let ya = (a * a - x * x).max(0.0).sqrt();
                    let yb = (b * b - (x - d).powi(2)).max(0.0).sqrt();
                    2.0 * ya.min(yb) * h
                })
                .sum();
            let exact = disc_lens_area(a, b, d);
            assert!(
                (exact - num).abs() < 1e-6 * num,
                "{a} {b} {d}: {exact} {num}"
            );
            // Arc of circle b inside disc a: count the angles.
            let m = 400_000;
            let inside = (0..m)
                .filter(|&i| {
                    let t = 2.0 * pi * (i as f64 + 0.5) / m as f64;
                    let (x, y) = (d + b * t.cos(), b * t.sin());
                    x * x + y * y < a * a
                })
                .count();
            let arc = 2.0 * pi * b * inside as f64 / m as f64;
            assert!(
                (circle_length_inside_disc(b, d, a) - arc).abs() < 1e-4 * b,
                "{a} {b} {d}"
            );
        }
        assert!((disc_lens_area(10.0, 2.0, 3.0) - 4.0 * pi).abs() < 1e-12);
        assert_eq!(circle_length_inside_disc(1.0, 5.0, 2.0), 0.0);
    }

    #[test]
    fn a_grain_measures_from_its_surface() {
        let g = Grain::centred([0.0; 3], [100.0, 100.0, 80.0], 20.0);
        assert_eq!(g.centre, [50.0, 50.0, 40.0]);
        assert!((g.distance([50.0, 80.0, 40.0]) - 10.0).abs() < 1e-12);
        assert_eq!(g.distance([55.0, 50.0, 40.0]), 0.0);
        assert!((g.clearance([0.0; 3], [100.0, 100.0, 80.0]) - 20.0).abs() < 1e-12);
        assert!((g.penetration([50.0, 71.0, 40.0], 2.0) - 1.0).abs() < 1e-12);
        assert!((g.max_distance() - ((2500.0f64 * 2.0 + 1600.0).sqrt() - 20.0)).abs() < 1e-12);
    }

    #[test]
    fn layers_end_at_the_reach_without_a_sliver() {
        let l = Layers {
            width: 1.0,
            reach: 10.3,
        };
        assert_eq!(l.count(), 10);
        assert_eq!(l.bounds(0), (0.0, 1.0));
        assert_eq!(l.bounds(9), (9.0, 10.3));
        assert_eq!(
            [0.0, 0.99, 1.0, 9.5, 10.3].map(|d| l.index(d)),
            [Some(0), Some(0), Some(1), Some(9), Some(9)]
        );
        assert_eq!((l.index(-0.1), l.index(10.31)), (None, None));
        let l = Layers {
            width: 1.0,
            reach: 10.6,
        };
        assert_eq!((l.count(), l.bounds(10)), (11, (10.0, 10.6)));
        let one = Layers {
            width: 2.0,
            reach: 0.5,
        };
        assert_eq!(
            (one.count(), one.bounds(0), one.index(0.5)),
            (1, (0.0, 0.5), Some(0))
        );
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
            grains: None,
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
}
