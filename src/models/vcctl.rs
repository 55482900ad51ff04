//! The packing as a VCCTL/CEMHYD3D microstructure image: `packing.img` (phase ids) and `packing.pimg`
//! (particle ids), for NIST's hydration models.
//!
//! Source: the VCCTL programs of J. W. Bullard (NIST; repository jwbullard/VCCTL): the header is what
//! `vcctllib/write_imgheader.c` writes, with the strings of `include/vcctl.h`; the phase ids are those of
//! `include/vcctl.h` (POROSITY 0, C3S 1, …, INERTAGG 13; solid phases 1–38); the voxel order is the one
//! VCCTL's readers use since 2025-08-05 (`perc3d.c`: "C-ordering … Z varies fastest, then Y, then X"),
//! [`VoxelOrder::XSlowest`]. Older readers (CEMHYD3D, and VCCTL programs not yet converted, such as
//! `distfapart.c`) loop z outermost and x innermost: [`VoxelOrder::XFastest`] writes for them.
//!
//! File layout, each line ending in a newline (NIST's writer omits the newline after the header's last
//! line and starts every voxel line with one; its readers skip whitespace, so both read alike):
//!
//! ```text
//! Version: 7.0
//! X_Size: nx
//! Y_Size: ny
//! Z_Size: nz
//! Image_Resolution: 1.00
//! <one id per line: for x { for y { for z } } (x slowest), or for z { for y { for x } } (x fastest)>
//! ```
//!
//! The box is cut into cubic voxels of edge v (µm, `Image_Resolution`), n_k = round(L_k / v) along each
//! axis from the box's lower corner, at least 10 each; a voxel belongs to a sphere when its centre is
//! inside it (the first sphere of the packing keeps a voxel two overlapping spheres share). Phases:
//! porosity 0, the spheres' phase (C3S 1 unless the scene names another), and `aggregate_voxels` layers of
//! inert aggregate (13) appended after x = max: the interface walls, which VCCTL's periodic box otherwise
//! lacks (one slab bounds both faces through the periodic wrap, as genmic's aggregate slab normal to x).
//! In `.pimg` a voxel holds the 1-based row of its sphere in `packing.csv`, 0 outside the spheres. Around
//! an aggregate grain (`[interface] shape = "sphere"`) the voxels whose centres lie inside the grain are
//! inert aggregate (13) too, and 0 in `.pimg`.
//!
//! **Convex grains** (a packing with [`crate::geometry::packing::Grains`]): a voxel belongs to a grain
//! when its centre p satisfies n·p ≤ d for every face plane of the grain in the world (a convex
//! polyhedron is the intersection of its faces' half-spaces), the body-frame planes
//! ([`crate::geometry::polyhedron::Polyhedron::face_planes`]) turned by R(q), scaled by 2r and moved to
//! the centroid: n_w = R(q) n, d_w = 2r d + n_w·c. Over the grain's bounding box, each column of voxel
//! centres (x, y) meets the grain in the z interval that the planes bound (n_z > 0 from above, n_z < 0
//! from below), so the cost is that of its columns times its faces; the first grain of `packing.csv`
//! keeps a voxel two grains share, as for spheres.

use std::io::Write;
use std::path::Path;

use glamx::DVec3;
use serde::Serialize;

use crate::base::error::Result;
use crate::base::io::write_atomic;
use crate::geometry::interface::Grain;
use crate::geometry::packing::Packing;
use crate::geometry::polyhedron::quat;
use crate::models::microstructure::span;

/// Porosity (water-filled pore), VCCTL's phase 0.
pub const POROSITY: u8 = 0;
/// C3S, VCCTL's phase 1: the default phase of the spheres.
pub const C3S: u8 = 1;
/// Inert aggregate, VCCTL's phase 13 (INERTAGG).
pub const INERT_AGGREGATE: u8 = 13;
/// The largest solid phase id of VCCTL (NSPHASES, orthorhombic C3A).
pub const MAX_SOLID_PHASE: u8 = 38;
/// Fewest voxels along an edge.
pub const MIN_VOXELS: usize = 10;
/// The largest edge VCCTL's programs take (MAXSIZE in vcctl.h).
pub const VCCTL_MAX_SIZE: usize = 400;
/// The most voxels an image may have (2^28: about 1.3 GB in memory and a 1 GB phase file).
pub const MAX_VOXELS: usize = 1 << 28;
/// The `Version:` the header states.
pub const VERSION: &str = "7.0";

/// The order of the voxel lines.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Deserialize,
    Serialize,
    clap::ValueEnum,
    schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum VoxelOrder {
    /// x outermost, z fastest: VCCTL's readers since 2025-08-05.
    #[default]
    XSlowest,
    /// z outermost, x fastest: older VCCTL and CEMHYD3D readers.
    XFastest,
}

/// How to cut the packing into voxels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Voxel edge, µm.
    pub voxel_um: f64,
    /// The phase id of the spheres (1–38).
    pub phase: u8,
    /// Layers of inert aggregate appended after x = max.
    pub aggregate_voxels: usize,
    /// The order of the voxel lines in the files.
    pub order: VoxelOrder,
    /// The aggregate grain of `[interface] shape = "sphere"`: its voxels are inert aggregate (13).
    pub grain: Option<Grain>,
}

/// A voxel image: phase and particle ids, x varying slowest and z fastest.
pub struct Image {
    /// Voxels along x (aggregate layers included), y, z.
    pub size: [usize; 3],
    /// Voxel edge, µm.
    pub voxel_um: f64,
    /// The order the files list the voxels in (the arrays are x slowest whatever it is).
    pub order: VoxelOrder,
    pub phase: Vec<u8>,
    pub particle: Vec<u32>,
    /// Layers of inert aggregate after x = max.
    pub aggregate_voxels: usize,
    /// Voxels of the packing's box (the aggregate layers left out).
    pub box_voxels: usize,
    /// Of those, the voxels inside a sphere.
    pub solid_voxels: usize,
    /// Of those, the voxels inside the aggregate grain (0 without one).
    pub grain_voxels: usize,
}

/// What the image shows of the packing, for the manifest.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub voxels: [usize; 3],
    pub voxel_um: f64,
    pub aggregate_voxels: usize,
    /// Solid voxels over the voxels of the box.
    pub voxel_solid_fraction: f64,
    /// The exact φ = Σ V_i / V_box of the packing.
    pub volume_fraction: f64,
    /// voxel_solid_fraction − volume_fraction.
    pub difference: f64,
    /// Voxels of the aggregate grain (inert aggregate, 13) inside the box, and the exact grain volume
    /// over the box volume they estimate (absent without a grain).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grain_voxel_fraction: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grain_volume_fraction: Option<f64>,
}

impl Image {
    /// The index of voxel (ix, iy, iz) in the arrays (x slowest, z fastest).
    pub fn index(&self, ix: usize, iy: usize, iz: usize) -> usize {
        (ix * self.size[1] + iy) * self.size[2] + iz
    }

    /// Gives voxel (ix, iy, iz) to the particle of 0-based `row` and `phase` unless an earlier particle
    /// holds it.
    fn mark(&mut self, row: usize, phase: u8, ix: usize, iy: usize, iz: usize) {
        let i = self.index(ix, iy, iz);
        if self.particle[i] == 0 {
            self.particle[i] = row as u32 + 1;
            self.phase[i] = phase;
            self.solid_voxels += 1;
        }
    }

    /// The array indices in the order of the files' voxel lines.
    fn file_order(&self) -> impl Iterator<Item = usize> + '_ {
        let [nx, ny, nz] = self.size;
        let total = nx * ny * nz;
        (0..total).map(move |line| match self.order {
            VoxelOrder::XSlowest => line,
            VoxelOrder::XFastest => {
                let (ix, iy, iz) = (line % nx, (line / nx) % ny, line / (nx * ny));
                self.index(ix, iy, iz)
            }
        })
    }

    /// The image against the packing's exact φ.
    pub fn summary(&self, packing: &Packing, grain: Option<&Grain>) -> Summary {
        let f = self.solid_voxels as f64 / self.box_voxels as f64;
        let phi = packing.volume_fraction();
        Summary {
            voxels: self.size,
            voxel_um: self.voxel_um,
            aggregate_voxels: self.aggregate_voxels,
            voxel_solid_fraction: f,
            volume_fraction: phi,
            difference: f - phi,
            grain_voxel_fraction: grain.map(|_| self.grain_voxels as f64 / self.box_voxels as f64),
            grain_volume_fraction: grain.map(|g| {
                let s = packing.box_size();
                g.volume() / (s[0] * s[1] * s[2])
            }),
        }
    }
}

/// The voxel counts of the box at edge `voxel_um`, or why they are not usable (fewer than [`MIN_VOXELS`]
/// along an edge, or more than [`MAX_VOXELS`] in all).
pub fn voxel_counts(packing: &Packing, voxel_um: f64) -> Result<[usize; 3], String> {
    let size = packing.box_size();
    let n = size.map(|s| (s / voxel_um).round() as usize);
    if n.iter().any(|&k| k < MIN_VOXELS) {
        return Err(format!(
            "a voxel edge of {voxel_um} µm cuts the box of {:.3} × {:.3} × {:.3} µm into {} × {} × {} voxels; \
             VCCTL images need at least {MIN_VOXELS} along every edge: use at most {:.3} µm",
            size[0],
            size[1],
            size[2],
            n[0],
            n[1],
            n[2],
            size.iter().cloned().fold(f64::INFINITY, f64::min) / MIN_VOXELS as f64
        ));
    }
    let total = n.iter().try_fold(1usize, |a, &k| a.checked_mul(k));
    if total.is_none_or(|t| t > MAX_VOXELS) {
        return Err(format!(
            "a voxel edge of {voxel_um} µm cuts the box of {:.3} × {:.3} × {:.3} µm into {} × {} × {} voxels, \
             more than the {MAX_VOXELS} an image may have (VCCTL's programs take at most {VCCTL_MAX_SIZE} along \
             an edge): use a coarser edge",
            size[0], size[1], size[2], n[0], n[1], n[2]
        ));
    }
    Ok(n)
}

/// Cuts `packing` into voxels (see the module documentation).
pub fn voxelize(packing: &Packing, p: &Params) -> Result<Image, String> {
    let n = voxel_counts(packing, p.voxel_um)?;
    let v = p.voxel_um;
    let size = [n[0] + p.aggregate_voxels, n[1], n[2]];
    let mut image = Image {
        size,
        voxel_um: v,
        order: p.order,
        phase: vec![POROSITY; size.iter().product()],
        particle: vec![0; size.iter().product()],
        aggregate_voxels: p.aggregate_voxels,
        box_voxels: n.iter().product(),
        solid_voxels: 0,
        grain_voxels: 0,
    };
    let lo = packing.box_min;
    if let Some(grains) = &packing.grains {
        let planes: Vec<Vec<([f64; 3], f64)>> =
            grains.shapes.iter().map(|s| s.face_planes()).collect();
        for (row, (s, pose)) in packing.spheres.iter().zip(&grains.poses).enumerate() {
            let world = grain_planes(&planes[pose.shape as usize], s.center, s.radius, pose.q);
            let corners =
                grains.shapes[pose.shape as usize].world_vertices(s.center, s.radius, pose.q);
            let (bmin, bmax) =
                corners
                    .iter()
                    .fold(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]), |(a, b), v| {
                        (
                            [0, 1, 2].map(|k| a[k].min(v[k])),
                            [0, 1, 2].map(|k| b[k].max(v[k])),
                        )
                    });
            for ix in span(bmin[0], bmax[0], lo[0], v, n[0]) {
                let x = lo[0] + (ix as f64 + 0.5) * v;
                for iy in span(bmin[1], bmax[1], lo[1], v, n[1]) {
                    let y = lo[1] + (iy as f64 + 0.5) * v;
                    if let Some((z0, z1)) = column(&world, x, y) {
                        for iz in span(z0, z1, lo[2], v, n[2]) {
                            image.mark(row, p.phase, ix, iy, iz);
                        }
                    }
                }
            }
        }
    } else {
        for (row, s) in packing.spheres.iter().enumerate() {
            let (c, r) = (s.center, s.radius);
            for ix in span(c[0] - r, c[0] + r, lo[0], v, n[0]) {
                let x = lo[0] + (ix as f64 + 0.5) * v;
                let h2 = r * r - (x - c[0]).powi(2);
                if h2 <= 0.0 {
                    continue;
                }
                let rho = h2.sqrt();
                for iy in span(c[1] - rho, c[1] + rho, lo[1], v, n[1]) {
                    let y = lo[1] + (iy as f64 + 0.5) * v;
                    let w2 = h2 - (y - c[1]).powi(2);
                    if w2 <= 0.0 {
                        continue;
                    }
                    let w = w2.sqrt();
                    for iz in span(c[2] - w, c[2] + w, lo[2], v, n[2]) {
                        image.mark(row, p.phase, ix, iy, iz);
                    }
                }
            }
        }
    }
    if let Some(g) = &p.grain {
        // A voxel whose centre lies inside the grain is aggregate, like the wall layers (no cement sphere
        // reaches into the grain beyond the overlap tolerance, so none is overwritten but by that much).
        let (c, r) = (g.centre, g.radius);
        for ix in span(c[0] - r, c[0] + r, lo[0], v, n[0]) {
            let x = lo[0] + (ix as f64 + 0.5) * v;
            for iy in span(c[1] - r, c[1] + r, lo[1], v, n[1]) {
                let y = lo[1] + (iy as f64 + 0.5) * v;
                for iz in span(c[2] - r, c[2] + r, lo[2], v, n[2]) {
                    let z = lo[2] + (iz as f64 + 0.5) * v;
                    if (x - c[0]).powi(2) + (y - c[1]).powi(2) + (z - c[2]).powi(2) < r * r {
                        let i = image.index(ix, iy, iz);
                        if image.particle[i] != 0 {
                            image.particle[i] = 0;
                            image.solid_voxels -= 1;
                        }
                        image.phase[i] = INERT_AGGREGATE;
                        image.grain_voxels += 1;
                    }
                }
            }
        }
    }
    for ix in n[0]..size[0] {
        for iy in 0..size[1] {
            for iz in 0..size[2] {
                let i = image.index(ix, iy, iz);
                image.phase[i] = INERT_AGGREGATE;
            }
        }
    }
    Ok(image)
}

/// The face planes n·x = d of a grain in the world: the body-frame planes `body` (unit diameter, about
/// the centroid) rotated by `q`, scaled by 2r and moved to `center` (µm).
fn grain_planes(
    body: &[([f64; 3], f64)],
    center: [f64; 3],
    r: f64,
    q: [f64; 4],
) -> Vec<(DVec3, f64)> {
    let rot = quat(q);
    let c = DVec3::from_array(center);
    body.iter()
        .map(|&(n, d)| {
            let n = rot * DVec3::from_array(n);
            (n, 2.0 * r * d + n.dot(c))
        })
        .collect()
}

/// The z interval [z0, z1] of the line (x, y, ·) inside the convex body n·p ≤ d of every plane (None when
/// it misses it): each plane bounds z from above (n_z > 0) or below (n_z < 0), or holds or fails for the
/// whole line (n_z = 0).
fn column(planes: &[(DVec3, f64)], x: f64, y: f64) -> Option<(f64, f64)> {
    let (mut z0, mut z1) = (f64::NEG_INFINITY, f64::INFINITY);
    for &(n, d) in planes {
        let rest = d - n.x * x - n.y * y;
        if n.z > 0.0 {
            z1 = z1.min(rest / n.z);
        } else if n.z < 0.0 {
            z0 = z0.max(rest / n.z);
        } else if rest < 0.0 {
            return None;
        }
    }
    (z0 <= z1).then_some((z0, z1))
}

fn write_image(path: &Path, image: &Image, value: impl Fn(usize) -> u32) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "Version: {VERSION}")?;
        writeln!(w, "X_Size: {}", image.size[0])?;
        writeln!(w, "Y_Size: {}", image.size[1])?;
        writeln!(w, "Z_Size: {}", image.size[2])?;
        writeln!(w, "Image_Resolution: {:.2}", image.voxel_um)?;
        for i in image.file_order() {
            writeln!(w, "{}", value(i))?;
        }
        Ok(())
    })
}

/// Writes the phase image (`packing.img`).
pub fn write_img(path: &Path, image: &Image) -> Result<()> {
    write_image(path, image, |i| u32::from(image.phase[i]))
}

/// Writes the particle image (`packing.pimg`).
pub fn write_pimg(path: &Path, image: &Image) -> Result<()> {
    write_image(path, image, |i| image.particle[i])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::packing::Sphere;

    /// A 10 × 11 × 12 µm box with one sphere of r = 1.2 µm near the corner (1.5, 2.5, 3.5) and one
    /// of r = 0.4 µm at (8.5, 9.5, 10.5): every axis has its own size, so a wrong order shows.
    fn asymmetric() -> Packing {
        Packing {
            box_min: [0.0; 3],
            box_max: [10.0, 11.0, 12.0],
            spheres: vec![
                Sphere {
                    id: 0,
                    center: [1.5, 2.5, 3.5],
                    radius: 1.2,
                },
                Sphere {
                    id: 1,
                    center: [8.5, 9.5, 10.5],
                    radius: 0.4,
                },
            ],
            grains: None,
        }
    }

    const PARAMS: Params = Params {
        voxel_um: 1.0,
        phase: C3S,
        aggregate_voxels: 2,
        order: VoxelOrder::XSlowest,
        grain: None,
    };

    #[test]
    fn the_header_has_five_lines_and_the_voxels_run_x_slowest_z_fastest() {
        let dir = tempfile::tempdir().unwrap();
        let img = dir.path().join("packing.img");
        let pimg = dir.path().join("packing.pimg");
        let image = voxelize(&asymmetric(), &PARAMS).unwrap();
        write_img(&img, &image).unwrap();
        write_pimg(&pimg, &image).unwrap();
        let text = std::fs::read_to_string(&img).unwrap();
        assert!(text.starts_with(
            "Version: 7.0\nX_Size: 12\nY_Size: 11\nZ_Size: 12\nImage_Resolution: 1.00\n"
        ));
        assert!(text.ends_with('\n'));
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 5 + 12 * 11 * 12);
        let at = |ix: usize, iy: usize, iz: usize| lines[5 + (ix * 11 + iy) * 12 + iz];
        // The big sphere covers the voxels with centres within 1.2 µm of (1.5, 2.5, 3.5): the voxel
        // (1, 2, 3) and its six face neighbours (distance 1), not the diagonal ones (distance √2).
        assert_eq!(at(1, 2, 3), "1");
        for (ix, iy, iz) in [
            (0, 2, 3),
            (2, 2, 3),
            (1, 1, 3),
            (1, 3, 3),
            (1, 2, 2),
            (1, 2, 4),
        ] {
            assert_eq!(at(ix, iy, iz), "1", "({ix}, {iy}, {iz})");
        }
        assert_eq!(at(2, 3, 3), "0");
        // The axes are not swapped: (3, 2, 1) and (1, 3, 2) are pore.
        assert_eq!(at(3, 2, 1), "0");
        assert_eq!(at(1, 3, 2), "0");
        // The small sphere holds exactly the voxel whose centre is its centre.
        assert_eq!(at(8, 9, 10), "1");
        assert_eq!(at(8, 9, 11), "0");
        // Two aggregate layers after x = max, over the whole y–z face.
        assert_eq!(at(10, 0, 0), "13");
        assert_eq!(at(11, 10, 11), "13");
        assert_eq!(at(9, 10, 11), "0");
        assert_eq!(image.solid_voxels, 8);
        assert_eq!(image.box_voxels, 10 * 11 * 12);
        // The particle image: rows 1 and 2, 0 elsewhere (the aggregate too).
        let p = std::fs::read_to_string(&pimg).unwrap();
        let pl: Vec<&str> = p.lines().collect();
        assert_eq!(&pl[..5], &lines[..5]);
        assert_eq!(pl[5 + (11 + 2) * 12 + 3], "1");
        assert_eq!(pl[5 + (8 * 11 + 9) * 12 + 10], "2");
        assert_eq!(pl[5 + (10 * 11) * 12], "0");
    }

    #[test]
    fn the_older_order_runs_x_fastest() {
        let dir = tempfile::tempdir().unwrap();
        let img = dir.path().join("old.img");
        let p = Params {
            order: VoxelOrder::XFastest,
            ..PARAMS
        };
        write_img(&img, &voxelize(&asymmetric(), &p).unwrap()).unwrap();
        let text = std::fs::read_to_string(&img).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(&lines[1..4], &["X_Size: 12", "Y_Size: 11", "Z_Size: 12"]);
        let at = |ix: usize, iy: usize, iz: usize| lines[5 + (iz * 11 + iy) * 12 + ix];
        assert_eq!(at(1, 2, 3), "1");
        assert_eq!(at(2, 2, 3), "1");
        assert_eq!(at(2, 3, 3), "0");
        assert_eq!(at(8, 9, 10), "1");
        assert_eq!(at(10, 0, 0), "13");
        assert_eq!(at(9, 10, 11), "0");
        assert_eq!(lines.iter().filter(|l| **l == "13").count(), 2 * 11 * 12);
    }

    #[test]
    fn overlapping_spheres_leave_a_shared_voxel_to_the_first() {
        let mut p = asymmetric();
        p.spheres[1].center = [2.5, 2.5, 3.5];
        p.spheres[1].radius = 0.6;
        let image = voxelize(&p, &PARAMS).unwrap();
        assert_eq!(image.particle[image.index(2, 2, 3)], 1);
        assert_eq!(image.solid_voxels, 7);
    }

    #[test]
    fn the_voxel_solid_fraction_approaches_the_exact_one() {
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [20.0; 3],
            spheres: vec![Sphere {
                id: 0,
                center: [10.0; 3],
                radius: 7.0,
            }],
            grains: None,
        };
        let coarse = voxelize(
            &p,
            &Params {
                voxel_um: 1.0,
                ..PARAMS
            },
        )
        .unwrap();
        let fine = voxelize(
            &p,
            &Params {
                voxel_um: 0.25,
                ..PARAMS
            },
        )
        .unwrap();
        let s = |i: &Image| i.summary(&p, None).difference.abs();
        assert!(
            s(&coarse) < 1e-2 && s(&fine) < 1e-3,
            "{} {}",
            s(&coarse),
            s(&fine)
        );
    }

    #[test]
    fn too_coarse_a_voxel_is_refused_with_the_largest_usable_edge() {
        let e = voxelize(
            &asymmetric(),
            &Params {
                voxel_um: 2.0,
                ..PARAMS
            },
        )
        .err()
        .unwrap();
        assert!(
            e.contains("5 × 6 × 6 voxels") && e.contains("at least 10"),
            "{e}"
        );
        assert!(e.contains("at most 1.000 µm"), "{e}");
        let mut big = asymmetric();
        big.box_max = [12000.0, 12000.0, 40000.0];
        let e = voxelize(&big, &PARAMS).err().unwrap();
        assert!(
            e.contains("12000 × 12000 × 40000 voxels") && e.contains("coarser"),
            "{e}"
        );
    }

    /// Cubes of the normalised cube (volume π/6, edge e = (π/6)^(1/3)) in a 12 µm box, each with its
    /// edge (µm), centre and orientation [w, x, y, z].
    fn cubes(list: &[(f64, [f64; 3], [f64; 4])]) -> Packing {
        use crate::geometry::packing::{Grains, Pose};
        use crate::geometry::polyhedron::Polyhedron;
        let mut points = Vec::new();
        for i in 0..8 {
            points.push([0, 1, 2].map(|k| if i >> k & 1 == 1 { 1.0 } else { -1.0 }));
        }
        let cube = Polyhedron::hull(&points).unwrap().normalised();
        let e = (std::f64::consts::PI / 6.0).cbrt();
        Packing {
            box_min: [0.0; 3],
            box_max: [12.0; 3],
            spheres: list
                .iter()
                .enumerate()
                .map(|(i, &(edge, center, _))| Sphere {
                    id: i as u64,
                    center,
                    // A world vertex is c + 2r·R(q)·v with |v_k| = e/2: the edge is 2r·e.
                    radius: edge / (2.0 * e),
                })
                .collect(),
            grains: Some(Grains {
                shapes: vec![cube],
                poses: list.iter().map(|&(_, _, q)| Pose { shape: 0, q }).collect(),
            }),
        }
    }

    #[test]
    fn a_cube_holds_exactly_the_voxels_whose_centres_lie_inside_it() {
        // Edge 4.5 at (5, 5, 5): x ∈ [2.75, 7.25] holds the centres 3.5 … 6.5, four along each axis: 64.
        let p = cubes(&[(4.5, [5.0; 3], [1.0, 0.0, 0.0, 0.0])]);
        let image = voxelize(&p, &PARAMS).unwrap();
        assert_eq!(image.solid_voxels, 64);
        assert_eq!(image.particle[image.index(3, 3, 3)], 1);
        assert_eq!(image.particle[image.index(6, 6, 6)], 1);
        assert_eq!(image.particle[image.index(2, 3, 3)], 0);
        assert_eq!(image.particle[image.index(7, 3, 3)], 0);
        // Turned 45° about z, edge 2.2·√2 at a voxel centre (6.5, 6.5, 6.5): in each layer the square
        // |x| + |y| ≤ 2.2 holds the 13 centres with |i| + |j| ≤ 2, and z ∈ ±1.556 the layers −1, 0, 1: 39.
        let (c, s) = (
            std::f64::consts::FRAC_PI_8.cos(),
            std::f64::consts::FRAC_PI_8.sin(),
        );
        let p = cubes(&[(2.2 * 2f64.sqrt(), [6.5; 3], [c, 0.0, 0.0, s])]);
        let image = voxelize(&p, &PARAMS).unwrap();
        assert_eq!(image.solid_voxels, 39);
        assert_eq!(image.particle[image.index(8, 6, 6)], 1);
        assert_eq!(image.particle[image.index(7, 7, 6)], 1);
        assert_eq!(image.particle[image.index(8, 7, 6)], 0);
        assert_eq!(image.phase[image.index(8, 6, 6)], C3S);
    }

    #[test]
    fn overlapping_cubes_leave_a_shared_voxel_to_the_first_and_the_phase_fraction_converges() {
        // Two cubes of edge 3.5 overlapping by one voxel layer (centres 3 µm apart along x): 4³ + 4³ − 16
        // voxels, the shared layer the first's.
        let id = [1.0, 0.0, 0.0, 0.0];
        let p = cubes(&[(3.5, [4.0, 6.0, 6.0], id), (3.5, [7.0, 6.0, 6.0], id)]);
        let image = voxelize(&p, &PARAMS).unwrap();
        assert_eq!(image.solid_voxels, 64 + 64 - 16);
        assert_eq!(image.particle[image.index(5, 6, 6)], 1);
        assert_eq!(image.particle[image.index(6, 6, 6)], 2);
        // A tilted cube: the voxel fraction approaches its exact volume over the box's.
        let q = crate::methods::grains::shoemake(0.3, 0.7, 0.2);
        let p = cubes(&[(5.0, [6.0; 3], q)]);
        let exact = 125.0 / 12f64.powi(3);
        // Measured: −0.6 % at 0.5 µm, 0.006 % at 0.1 µm.
        for (voxel, within) in [(0.5, 2e-2), (0.1, 1e-3)] {
            let image = voxelize(
                &p,
                &Params {
                    voxel_um: voxel,
                    ..PARAMS
                },
            )
            .unwrap();
            let s = image.summary(&p, None);
            assert!((s.volume_fraction - exact).abs() < 1e-12);
            assert!(s.difference.abs() < within * exact, "{voxel}: {s:?}");
        }
    }

    #[test]
    fn the_aggregate_grain_is_inert_aggregate_and_no_particle() {
        // A grain of R = 6 at the centre of a 24 µm box, one cement sphere beside it (r = 2 at x = 3).
        let p = Packing {
            box_min: [0.0; 3],
            box_max: [24.0; 3],
            spheres: vec![Sphere {
                id: 1,
                center: [3.0, 12.0, 12.0],
                radius: 2.0,
            }],
            grains: None,
        };
        let grain = Grain::of(&p, 6.0);
        let params = Params {
            grain: Some(grain),
            ..PARAMS
        };
        let image = voxelize(&p, &params).unwrap();
        let at = |x: usize, y: usize, z: usize| image.index(x, y, z);
        // The centre voxel is aggregate, not a particle; a corner voxel is pore; the sphere keeps its own.
        assert_eq!(image.phase[at(12, 12, 12)], INERT_AGGREGATE);
        assert_eq!(image.particle[at(12, 12, 12)], 0);
        assert_eq!(image.phase[at(0, 0, 0)], POROSITY);
        assert_eq!(
            (image.phase[at(3, 12, 12)], image.particle[at(3, 12, 12)]),
            (C3S, 1)
        );
        // The wall layers after x = max are still aggregate.
        assert_eq!(image.phase[at(24, 0, 0)], INERT_AGGREGATE);
        // The grain's voxels estimate its volume 4π·6³/3 = 904.8 µm³ (voxel-centre counting on a 1 µm
        // lattice: within 3 %), and the sphere's are untouched by it.
        let s = image.summary(&p, Some(&grain));
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 216.0 / 24f64.powi(3);
        assert!((s.grain_volume_fraction.unwrap() - exact).abs() < 1e-12);
        assert!(
            (s.grain_voxel_fraction.unwrap() / exact - 1.0).abs() < 0.03,
            "{s:?}"
        );
        let alone = voxelize(&p, &PARAMS).unwrap();
        assert_eq!(image.solid_voxels, alone.solid_voxels);
    }
}
