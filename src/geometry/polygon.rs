//! Convex polygons in a plane: the sections of convex grains, measured inside a rectangular window.
//!
//! A polygon is its corners (u, v) in order (either sense). Everything is exact up to rounding:
//!
//! * the area by the shoelace formula, A = ½|Σ (uₖ vₖ₊₁ − uₖ₊₁ vₖ)|;
//! * the part inside the window [0, w] × [0, h] by Sutherland–Hodgman clipping against its four edge lines
//!   (Sutherland & Hodgman 1974, Comm. ACM 17, 32–42), which keeps a convex polygon convex;
//! * the perimeter inside the window as the sum over the edges of their parts inside it, each edge clipped
//!   by Liang–Barsky (Liang & Barsky 1984, ACM Trans. Graph. 3, 1–22): the window's own edges are not
//!   counted, only the polygon's boundary;
//! * the chord of a line of constant v (or u) as the interval between the crossings of the edges that
//!   straddle it (a line meets a convex polygon in one interval).
//!
//! Lengths are in the caller's units (µm in the sections).

/// The polygon's area, ½|Σ (uₖ vₖ₊₁ − uₖ₊₁ vₖ)| (0 for fewer than three corners).
pub fn area(poly: &[[f64; 2]]) -> f64 {
    if poly.len() < 3 {
        return 0.0;
    }
    let o = poly[0];
    let mut twice = 0.0;
    for k in 1..poly.len() - 1 {
        let (a, b) = (poly[k], poly[k + 1]);
        twice += (a[0] - o[0]) * (b[1] - o[1]) - (b[0] - o[0]) * (a[1] - o[1]);
    }
    0.5 * twice.abs()
}

/// The part of the convex polygon inside the window [0, w] × [0, h] (Sutherland–Hodgman).
pub fn clip_to_rect(poly: &[[f64; 2]], w: f64, h: f64) -> Vec<[f64; 2]> {
    let mut out = poly.to_vec();
    // Each edge line as (coordinate, bound, keep below the bound?).
    for (k, bound, below) in [(0, 0.0, false), (0, w, true), (1, 0.0, false), (1, h, true)] {
        if out.is_empty() {
            break;
        }
        let d = |p: &[f64; 2]| if below { p[k] - bound } else { bound - p[k] };
        let mut next = Vec::with_capacity(out.len() + 1);
        for i in 0..out.len() {
            let (p, q) = (out[i], out[(i + 1) % out.len()]);
            let (dp, dq) = (d(&p), d(&q));
            if dp <= 0.0 {
                next.push(p);
            }
            if (dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0) {
                let t = dp / (dp - dq);
                let mut x = [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])];
                x[k] = bound;
                next.push(x);
            }
        }
        out = next;
    }
    out
}

/// The length of the segment p–q inside the window [0, w] × [0, h] (Liang–Barsky).
pub fn segment_in_rect(p: [f64; 2], q: [f64; 2], w: f64, h: f64) -> f64 {
    let d = [q[0] - p[0], q[1] - p[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (k, lo, hi) in [(0, 0.0, w), (1, 0.0, h)] {
        if d[k] == 0.0 {
            if p[k] < lo || p[k] > hi {
                return 0.0;
            }
            continue;
        }
        let (a, b) = ((lo - p[k]) / d[k], (hi - p[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t1 - t0).max(0.0) * d[0].hypot(d[1])
}

/// The polygon's perimeter inside the window [0, w] × [0, h] (the window's edges not counted).
pub fn perimeter_in_rect(poly: &[[f64; 2]], w: f64, h: f64) -> f64 {
    (0..poly.len())
        .map(|k| segment_in_rect(poly[k], poly[(k + 1) % poly.len()], w, h))
        .sum()
}

/// The chord of the convex polygon on the line where coordinate `1 − dir` equals `t` (dir 0: the line
/// v = t, running along u; dir 1: the line u = t, running along v): the interval (lo, hi) of the other
/// coordinate, None when the line misses the polygon or only touches it.
pub fn chord(poly: &[[f64; 2]], dir: usize, t: f64) -> Option<(f64, f64)> {
    let (along, across) = (dir, 1 - dir);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..poly.len() {
        let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
        let (dp, dq) = (p[across] - t, q[across] - t);
        if (dp <= 0.0 && dq >= 0.0) || (dp >= 0.0 && dq <= 0.0) {
            if dp == dq {
                // The edge lies on the line.
                lo = lo.min(p[along].min(q[along]));
                hi = hi.max(p[along].max(q[along]));
            } else {
                let x = p[along] + dp / (dp - dq) * (q[along] - p[along]);
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
    }
    (hi > lo).then_some((lo, hi))
}

/// The bounding box of the polygon: ([u_min, v_min], [u_max, v_max]).
pub fn bounds(poly: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    poly.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * b.abs().max(1.0)
    }

    /// The regular hexagon of circumradius 1 centred at (cu, cv), corners at (cu ± 1, cv) and
    /// (cu ± ½, cv ± √3/2), counter-clockwise.
    fn hexagon(cu: f64, cv: f64) -> Vec<[f64; 2]> {
        let s = 3f64.sqrt() / 2.0;
        [
            [1.0, 0.0],
            [0.5, s],
            [-0.5, s],
            [-1.0, 0.0],
            [-0.5, -s],
            [0.5, -s],
        ]
        .map(|[u, v]| [cu + u, cv + v])
        .to_vec()
    }

    #[test]
    fn areas_and_perimeters_inside_the_window_are_exact() {
        // A hexagon of side 1 well inside: area 3√3/2, perimeter 6.
        let h = hexagon(5.0, 5.0);
        assert!(close(area(&h), 1.5 * 3f64.sqrt()));
        assert!(close(perimeter_in_rect(&h, 10.0, 10.0), 6.0));
        assert!(close(area(&clip_to_rect(&h, 10.0, 10.0)), area(&h)));
        // Centred on the window's left edge u = 0: half of the area; the perimeter inside is the three
        // edges right of u = 0 (the cut along the window's edge is not boundary of the grain).
        let h = hexagon(0.0, 5.0);
        assert!(close(
            area(&clip_to_rect(&h, 10.0, 10.0)),
            0.75 * 3f64.sqrt()
        ));
        assert!(close(perimeter_in_rect(&h, 10.0, 10.0), 3.0));
        // A unit square over the corner (0, 0) by (0.25, 0.5): a 0.75 × 0.5 rectangle inside, perimeter
        // 0.75 + 0.5 inside.
        let sq = [[-0.25, -0.5], [0.75, -0.5], [0.75, 0.5], [-0.25, 0.5]];
        let c = clip_to_rect(&sq, 10.0, 10.0);
        assert!(close(area(&c), 0.375), "{c:?}");
        assert!(close(perimeter_in_rect(&sq, 10.0, 10.0), 1.25));
        // Outside the window: nothing.
        assert_eq!(area(&clip_to_rect(&hexagon(20.0, 5.0), 10.0, 10.0)), 0.0);
        assert_eq!(perimeter_in_rect(&hexagon(20.0, 5.0), 10.0, 10.0), 0.0);
        // A triangle clipped at two edges: (−1, −1), (3, −1), (−1, 3) in [0, 10]²: the triangle
        // (0, 0), (2, 0), (0, 2), area 2; boundary inside: the hypotenuse from (2, 0) to (0, 2).
        let t = [[-1.0, -1.0], [3.0, -1.0], [-1.0, 3.0]];
        assert!(close(area(&clip_to_rect(&t, 10.0, 10.0)), 2.0));
        assert!(close(perimeter_in_rect(&t, 10.0, 10.0), 8f64.sqrt()));
    }

    #[test]
    fn chords_of_a_convex_polygon_are_exact() {
        let h = hexagon(0.0, 0.0);
        // The line v = 0 through two corners: u ∈ [−1, 1]; v = √3/4: u ∈ [−3/4, 3/4].
        assert_eq!(chord(&h, 0, 0.0), Some((-1.0, 1.0)));
        let (lo, hi) = chord(&h, 0, 3f64.sqrt() / 4.0).unwrap();
        assert!(close(lo, -0.75) && close(hi, 0.75));
        // The top edge v = √3/2 lies on the line: its chord is the edge.
        let top = (3f64.sqrt() / 2.0, 0.5);
        let (lo, hi) = chord(&h, 0, top.0).unwrap();
        assert!(close(lo, -top.1) && close(hi, top.1), "{lo} {hi}");
        // Lines of constant u: u = 1 touches one corner only (no chord); u = 0.5 the full height.
        assert_eq!(chord(&h, 1, 1.0), None);
        let (lo, hi) = chord(&h, 1, 0.5).unwrap();
        assert!(close(lo, -top.0) && close(hi, top.0));
        assert_eq!(chord(&h, 0, 2.0), None);
        assert_eq!(
            bounds(&[[1.0, 2.0], [0.0, 5.0], [3.0, 1.0]]),
            ([0.0, 1.0], [3.0, 5.0])
        );
    }
}
