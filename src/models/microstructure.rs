//! The phase map of a hydrating packing: section images (the seed paper's Fig. 10) and the 3-D
//! connectivity of the capillary pores.
//!
//! Phase of a point: aggregate inside the grain (when the model has one, [`Model::set_grain`]); else
//! cement inside any core sphere r_in; else gel inside any r_out; else air inside any r_fw; else water.
//! The grain is solid for the pores too. Spheres are rasterised one by one (each fills the pixel or voxel spans it covers,
//! the highest phase winning), which costs the covered area or volume, not pixels × spheres.
//!
//! * Section maps ([`section`]): the phase codes of the plane z = z0 of the box (drawn as the seed's Fig. 10
//!   by [`crate::render::phase_image`]).
//! * Pore connectivity ([`PhaseGrid`], [`connectivity`]): the box is cut into voxels of edge ≈ `voxel_um` (rounded so a whole number fits each
//!   edge), a voxel is pore (water or air) when its centre is outside every r_out sphere, and pore voxels are
//!   labelled into clusters through shared faces (6-connectivity, walls not periodic). Reported: the pore
//!   fraction of the box, the number of clusters, the largest cluster's share of the pore volume, the
//!   connected fraction (share of the pore volume in clusters touching both interface walls x = min and
//!   x = max) and whether any cluster does (the pores percolate between the walls).

use serde::Serialize;

use crate::models::hydration::Model;

/// Phase codes, in rising priority.
pub const WATER: u8 = 0;
pub const AIR: u8 = 1;
pub const GEL: u8 = 2;
pub const CEMENT: u8 = 3;
/// The aggregate grain around which the paste was packed (`[interface] shape = "sphere"`).
pub const AGGREGATE: u8 = 4;

/// Phase map of the plane z = `z` over an `nx × ny` pixel grid covering the box's x–y extent, row-major with
/// the first row at y = max (image order).
pub fn section(m: &Model, z: f64, nx: usize, ny: usize) -> Vec<u8> {
    let (x0, y0) = (m.box_min[0], m.box_min[1]);
    let (dx, dy) = (
        (m.box_max[0] - x0) / nx as f64,
        (m.box_max[1] - y0) / ny as f64,
    );
    let mut codes = vec![WATER; nx * ny];
    let grain = m.grain.map(|g| (g.centre, g.radius, AGGREGATE));
    let layers = (0..m.centres.len()).flat_map(|i| {
        let c = m.centres[i];
        [(m.r_fw[i], AIR), (m.r_out[i], GEL), (m.r_in[i], CEMENT)].map(|(r, code)| (c, r, code))
    });
    for (c, r, code) in layers.chain(grain) {
        {
            let h2 = r * r - (z - c[2]).powi(2);
            if h2 <= 0.0 {
                continue;
            }
            let rho = h2.sqrt();
            let rows = span(c[1] - rho, c[1] + rho, y0, dy, ny);
            for row in rows {
                let y = y0 + (row as f64 + 0.5) * dy;
                let w2 = h2 - (y - c[1]).powi(2);
                if w2 <= 0.0 {
                    continue;
                }
                let w = w2.sqrt();
                let line = (ny - 1 - row) * nx;
                for col in span(c[0] - w, c[0] + w, x0, dx, nx) {
                    let p = &mut codes[line + col];
                    *p = (*p).max(code);
                }
            }
        }
    }
    codes
}

/// Indices k of cells with centre lo + (k + ½)·d inside (a, b).
pub(crate) fn span(a: f64, b: f64, lo: f64, d: f64, n: usize) -> std::ops::Range<usize> {
    let first = ((a - lo) / d - 0.5).ceil().max(0.0);
    let last = ((b - lo) / d - 0.5).floor().min(n as f64 - 1.0);
    if last < first {
        0..0
    } else {
        first as usize..last as usize + 1
    }
}

/// The phase of every voxel of the box: edges ≈ `voxel_um` (rounded so that a whole number fits each box
/// edge), the phase of a voxel that of its centre (the rule of [`section`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseGrid {
    /// Voxels along x, y, z.
    pub n: [usize; 3],
    /// Voxel edges along x, y, z (µm).
    pub d: [f64; 3],
    /// The box's low corner (µm).
    pub origin: [f64; 3],
    /// Phase codes, x fastest: voxel (i, j, k) at (k·n_y + j)·n_x + i.
    pub codes: Vec<u8>,
}

impl PhaseGrid {
    /// Rasterises the phases of `m` on voxels of about `voxel_um`: each particle once, over the voxels its
    /// r_fw sphere covers (cement inside r_in, gel inside r_out, air inside r_fw, the highest phase
    /// winning), and the grain; the rest is water.
    pub fn of(m: &Model, voxel_um: f64) -> PhaseGrid {
        let size = [0, 1, 2].map(|k| m.box_max[k] - m.box_min[k]);
        let n = size.map(|s| ((s / voxel_um).round() as usize).max(1));
        let d = [0, 1, 2].map(|k| size[k] / n[k] as f64);
        let o = m.box_min;
        let mut codes = vec![WATER; n[0] * n[1] * n[2]];
        let grain = m.grain.map(|g| (g.centre, [g.radius; 3], AGGREGATE));
        let particles = (0..m.centres.len())
            .map(|s| (m.centres[s], [m.r_in[s], m.r_out[s], m.r_fw[s]], CEMENT));
        for (c, [r_in, r_out, r_fw], top) in particles.chain(grain) {
            let (in2, out2, fw2) = (r_in * r_in, r_out * r_out, r_fw * r_fw);
            // The model keeps r_in ≤ r_out ≤ r_fw; the outermost radius bounds the voxels either way.
            let outer = r_fw.max(r_out).max(r_in);
            let all2 = outer * outer;
            for k in span(c[2] - outer, c[2] + outer, o[2], d[2], n[2]) {
                let dz2 = (o[2] + (k as f64 + 0.5) * d[2] - c[2]).powi(2);
                let h2 = all2 - dz2;
                if h2 <= 0.0 {
                    continue;
                }
                let rho = h2.sqrt();
                for j in span(c[1] - rho, c[1] + rho, o[1], d[1], n[1]) {
                    let dyz2 = dz2 + (o[1] + (j as f64 + 0.5) * d[1] - c[1]).powi(2);
                    let w2 = all2 - dyz2;
                    if w2 <= 0.0 {
                        continue;
                    }
                    let w = w2.sqrt();
                    let row = (k * n[1] + j) * n[0];
                    for i in span(c[0] - w, c[0] + w, o[0], d[0], n[0]) {
                        let r2 = dyz2 + (o[0] + (i as f64 + 0.5) * d[0] - c[0]).powi(2);
                        let code = if r2 < in2 {
                            top
                        } else if r2 < out2 {
                            GEL
                        } else if r2 < fw2 {
                            AIR
                        } else {
                            continue;
                        };
                        let v = &mut codes[row + i];
                        *v = (*v).max(code);
                    }
                }
            }
        }
        PhaseGrid {
            n,
            d,
            origin: o,
            codes,
        }
    }

    /// The mean voxel edge (µm).
    pub fn voxel_um(&self) -> f64 {
        (self.d[0] * self.d[1] * self.d[2]).cbrt()
    }

    /// The centre of voxel `index` (µm).
    pub fn centre(&self, index: usize) -> [f64; 3] {
        let (i, j, k) = (
            index % self.n[0],
            (index / self.n[0]) % self.n[1],
            index / (self.n[0] * self.n[1]),
        );
        [
            self.origin[0] + (i as f64 + 0.5) * self.d[0],
            self.origin[1] + (j as f64 + 0.5) * self.d[1],
            self.origin[2] + (k as f64 + 0.5) * self.d[2],
        ]
    }

    /// The voxels whose centres lie in `window` ([low, high] along x, y, z, µm): per axis the first and
    /// last index (first > last: none).
    pub fn bounds(&self, window: [[f64; 2]; 3]) -> [(usize, usize); 3] {
        [0, 1, 2].map(|k| {
            let r = span(
                window[k][0],
                window[k][1],
                self.origin[k],
                self.d[k],
                self.n[k],
            );
            (r.start, r.end.max(1) - 1)
        })
    }

    /// The index box of the whole grid.
    pub fn all(&self) -> [(usize, usize); 3] {
        self.n.map(|n| (0, n - 1))
    }

    /// Whether voxel `index` is pore (water or air).
    pub fn is_pore(&self, index: usize) -> bool {
        self.codes[index] <= AIR
    }

    /// Labels the pore clusters among the voxels of the index box `bounds` ([`PhaseGrid::bounds`]; the
    /// whole grid: [`PhaseGrid::all`]) where `inside` holds (6-connectivity through shared faces, not
    /// periodic); a cluster spans an axis when it touches both faces of `bounds` normal to it.
    pub fn pore_clusters(
        &self,
        bounds: [(usize, usize); 3],
        inside: impl Fn(usize) -> bool,
    ) -> Clusters {
        let n = self.n;
        let plane = n[0] * n[1];
        let ijk = |p: usize| [p % n[0], (p / n[0]) % n[1], p / plane];
        let within = |p: usize| {
            ijk(p)
                .into_iter()
                .zip(bounds)
                .all(|(x, (lo, hi))| lo <= x && x <= hi)
        };
        // 0 = pore of the region not yet labelled, 1 = outside the region, 2 = labelled pore, 3 = solid of
        // the region; the region's membership is evaluated once per voxel.
        let mut cell: Vec<u8> = (0..self.codes.len())
            .map(|v| match (within(v) && inside(v), self.is_pore(v)) {
                (false, _) => 1,
                (true, true) => 0,
                (true, false) => 3,
            })
            .collect();
        let face_of = |p: usize| -> u8 {
            let mut f = 0u8;
            for (axis, x) in ijk(p).into_iter().enumerate() {
                f |= u8::from(x == bounds[axis].0) << (2 * axis);
                f |= u8::from(x == bounds[axis].1) << (2 * axis + 1);
            }
            f
        };
        let region = cell.iter().filter(|&&c| c != 1).count();
        let total = cell.iter().filter(|&&c| c == 0).count();
        let (mut clusters, mut largest) = (0usize, 0usize);
        let mut spanning = [0usize; 3];
        let mut stack: Vec<u32> = Vec::new();
        for start in 0..cell.len() {
            if cell[start] != 0 {
                continue;
            }
            clusters += 1;
            cell[start] = 2;
            stack.push(start as u32);
            let (mut size, mut faces) = (0usize, 0u8);
            while let Some(p) = stack.pop() {
                let p = p as usize;
                size += 1;
                let f = face_of(p);
                faces |= f;
                let mut visit = |q: usize| {
                    if cell[q] == 0 {
                        cell[q] = 2;
                        stack.push(q as u32);
                    }
                };
                // Neighbours across the faces this voxel is not on.
                if f & 1 == 0 {
                    visit(p - 1);
                }
                if f & 2 == 0 {
                    visit(p + 1);
                }
                if f & 4 == 0 {
                    visit(p - n[0]);
                }
                if f & 8 == 0 {
                    visit(p + n[0]);
                }
                if f & 16 == 0 {
                    visit(p - plane);
                }
                if f & 32 == 0 {
                    visit(p + plane);
                }
            }
            largest = largest.max(size);
            for (axis, s) in spanning.iter_mut().enumerate() {
                if (faces >> (2 * axis)) & 3 == 3 {
                    *s += size;
                }
            }
        }
        Clusters {
            voxels: region,
            pore_voxels: total,
            clusters,
            largest,
            spanning,
        }
    }
}

/// The pore clusters of a region of a [`PhaseGrid`] ([`PhaseGrid::pore_clusters`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clusters {
    /// Voxels of the region.
    pub voxels: usize,
    /// Pore voxels of the region.
    pub pore_voxels: usize,
    /// Number of pore clusters.
    pub clusters: usize,
    /// Voxels of the largest.
    pub largest: usize,
    /// Per axis, the pore voxels in clusters that touch both box faces normal to it (a region that does
    /// not reach both faces of an axis has none: say only the axes it crosses).
    pub spanning: [usize; 3],
}

impl Clusters {
    /// `v` pore voxels as a share of the region's pores (0 without pores).
    pub fn share(&self, v: usize) -> f64 {
        if self.pore_voxels > 0 {
            v as f64 / self.pore_voxels as f64
        } else {
            0.0
        }
    }

    /// The pores' share of the region (0 for an empty region).
    pub fn pore_fraction(&self) -> f64 {
        if self.voxels > 0 {
            self.pore_voxels as f64 / self.voxels as f64
        } else {
            0.0
        }
    }
}

/// Connectivity of the capillary pores (water + air) at one moment.
#[derive(Debug, Clone, Serialize)]
pub struct Connectivity {
    /// Voxels along x, y, z.
    pub voxels: [usize; 3],
    /// Pore voxels over all voxels.
    pub pore_fraction: f64,
    /// Number of pore clusters.
    pub clusters: usize,
    /// The largest cluster's share of the pore volume.
    pub largest_cluster_fraction: f64,
    /// Share of the pore volume in clusters touching both walls normal to x.
    pub connected_fraction: f64,
    /// Whether some cluster touches both walls normal to x.
    pub percolates: bool,
}

impl Connectivity {
    /// The connectivity between the walls normal to x of the whole box's clusters `c` on `voxels`.
    pub fn of(voxels: [usize; 3], c: &Clusters) -> Connectivity {
        Connectivity {
            voxels,
            pore_fraction: c.pore_fraction(),
            clusters: c.clusters,
            largest_cluster_fraction: c.share(c.largest),
            connected_fraction: c.share(c.spanning[0]),
            percolates: c.spanning[0] > 0,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::packing::{Packing, Sphere};
    use crate::models::hydration::{Curing, Params};

    fn pore_connectivity(m: &Model, voxel_um: f64) -> Connectivity {
        let grid = PhaseGrid::of(m, voxel_um);
        Connectivity::of(grid.n, &grid.pore_clusters(grid.all(), |_| true))
    }

    /// A model of `spheres` (centre, radius) in a cube of edge `edge` (µm), at the seed's constants.
    pub(crate) fn model(spheres: Vec<([f64; 3], f64)>, edge: f64) -> Model {
        let packing = Packing {
            box_min: [0.0; 3],
            box_max: [edge; 3],
            spheres: spheres
                .into_iter()
                .enumerate()
                .map(|(i, (center, radius))| Sphere {
                    id: i as u64,
                    center,
                    radius,
                })
                .collect(),
            grains: None,
        };
        let p = Params {
            k0: 0.05,
            delta_tr: 3.0,
            beta: 1.0,
            nu: 2.2,
            bound: 1.24,
            curing: Curing::Sealed,
            order: 1,
        };
        Model::new(&packing, p, 1).unwrap()
    }

    #[test]
    fn a_section_through_three_spheres_shows_the_disc_areas() {
        let mut m = model(vec![([50.0, 50.0, 50.0], 30.0)], 100.0);
        m.r_in[0] = 10.0;
        m.r_out[0] = 20.0;
        let codes = section(&m, 50.0, 400, 400);
        let frac = |c: u8| codes.iter().filter(|&&v| v == c).count() as f64 / codes.len() as f64;
        let disc = |r: f64| std::f64::consts::PI * r * r / 1.0e4;
        assert!((frac(CEMENT) - disc(10.0)).abs() < 2e-3);
        assert!((frac(GEL) - (disc(20.0) - disc(10.0))).abs() < 2e-3);
        assert!((frac(AIR) - (disc(30.0) - disc(20.0))).abs() < 2e-3);
        // Image order: the first row is y = max, so a sphere near y = 100 shows in the top rows.
        let top = model(vec![([50.0, 90.0, 50.0], 5.0)], 100.0);
        let codes = section(&top, 50.0, 100, 100);
        assert_eq!(codes[5 * 100 + 50], CEMENT);
        assert_eq!(codes[95 * 100 + 50], WATER);
    }

    #[test]
    fn a_solid_slab_disconnects_the_walls_and_a_gap_reconnects_them() {
        // A sphere in the middle of a 20 × 10 × 10 box leaves the corners of the cross-section open; grown
        // past the corners it blocks every path from x = 0 to x = 20 and splits the pores in two halves.
        // Each state is a solid sphere, r_in = r_out = r_fw (the model keeps r_in ≤ r_out ≤ r_fw).
        let mut m = model(vec![([10.0, 5.0, 5.0], 8.0)], 20.0);
        m.box_max = [20.0, 10.0, 10.0];
        let solid = |m: &mut Model, r: f64| {
            m.r_in[0] = r;
            m.r_out[0] = r;
            m.r_fw[0] = r;
        };
        solid(&mut m, 6.0);
        let c = pore_connectivity(&m, 0.25);
        assert!(
            c.percolates,
            "the corners of the cross-section stay open: {c:?}"
        );
        solid(&mut m, 7.5f64.hypot(7.5));
        let c = pore_connectivity(&m, 0.25);
        assert!(
            !c.percolates && c.connected_fraction == 0.0 && c.clusters == 2,
            "{c:?}"
        );
        assert!((c.largest_cluster_fraction - 0.5).abs() < 1e-9, "{c:?}");
        // No spheres within reach: one cluster, all pore, connected.
        solid(&mut m, 0.0);
        let c = pore_connectivity(&m, 0.5);
        assert_eq!((c.clusters, c.percolates), (1, true));
        assert_eq!((c.pore_fraction, c.connected_fraction), (1.0, 1.0));
    }

    #[test]
    fn a_region_spans_only_the_axes_whose_faces_it_touches() {
        // An empty 20 × 10 × 10 box (one small sphere at its centre): the two slabs x < 4 and x > 16 (the
        // layers next to the walls) hold two pore clusters, each spanning y and z but not x, which neither
        // crosses; the whole box spans every axis.
        let mut m = model(vec![([10.0, 5.0, 5.0], 1.0)], 20.0);
        m.box_max = [20.0, 10.0, 10.0];
        let grid = PhaseGrid::of(&m, 0.5);
        let near = |v: usize| {
            let x = grid.centre(v)[0];
            !(4.0..=16.0).contains(&x)
        };
        let c = grid.pore_clusters(grid.all(), near);
        assert_eq!(c.clusters, 2);
        assert_eq!(c.voxels, 2 * 8 * 20 * 20);
        assert_eq!(c.pore_voxels, c.voxels);
        assert_eq!(c.spanning, [0, c.pore_voxels, c.pore_voxels]);
        assert!((c.share(c.largest) - 0.5).abs() < 1e-12);
        let all = grid.pore_clusters(grid.all(), |_| true);
        assert_eq!(all.clusters, 1);
        assert_eq!(all.spanning, [all.pore_voxels; 3]);
        // The sphere's voxels are cement: 4/3 π r³ ≈ 4.19 µm³ = 33.5 voxels of 0.125 µm³.
        let solid = grid.codes.iter().filter(|&&c| c == CEMENT).count();
        assert!((25..=42).contains(&solid), "{solid}");
    }
}
