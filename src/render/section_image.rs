//! Pictures of sections: a plane through the packing, and a thin-section projection of a slab.
//!
//! A section image shows the whole box cross-section on the plane at folded distance d from the first
//! wall normal to the section axis: the circles of radius √(r² − δ²) where the plane cuts the spheres (for
//! convex grains, the polygons where it cuts them, [`plane_section`]), dark on light (or coloured by size
//! fraction, grains by their equivalent-volume diameter), drawn with exact horizontal coverage on four
//! sub-rows a pixel (anti-aliased), and the measuring window (inside the side margins) outlined. A
//! thin-section image projects the slab [d, d + t] along the axis, as transmitted light sees a thin section
//! of thickness t: each pixel's darkness is the solid path length through the slab at its centre divided by
//! t (clamped to 1); through a convex grain the path runs between the planes of its faces
//! ([`axis_chord`]). Both are framed by axes in µm (the two in-plane box axes) with a title (what the image shows,
//! then whose run: the scene, cement, w/c, seed) and, for colours, a legend of the size fractions. Pixels: `px` across the longer side of the cross-section (µm are square).

use std::path::Path;

use plotters::prelude::*;

use crate::base::error::{Error, Result};
use crate::geometry::packing::{Grains, Packing};
use crate::geometry::polygon;
use crate::geometry::polyhedron::{axis_chord, face_planes, plane_section};
use crate::models::stereology::Frame;
use crate::render::plot::{palette, register_font, write_png_rgb};

/// Background and particle colours.
const LIGHT: [u8; 3] = [250, 248, 242];
const DARK: [u8; 3] = [40, 40, 40];
const WINDOW: [u8; 3] = [200, 30, 30];

/// A raster of the box cross-section: coverage in [0, 1] and the colour of each pixel.
pub struct Raster {
    pub width: u32,
    pub height: u32,
    /// Pixels per µm.
    pub scale: f64,
    pub coverage: Vec<f32>,
    pub colour: Vec<[u8; 3]>,
}

impl Raster {
    fn new(frame_size: (f64, f64), px: u32) -> Raster {
        let (lu, lv) = frame_size;
        let scale = f64::from(px.max(1)) / lu.max(lv);
        let width = ((lu * scale).round() as u32).max(1);
        let height = ((lv * scale).round() as u32).max(1);
        let n = (width * height) as usize;
        Raster {
            width,
            height,
            scale,
            coverage: vec![0.0; n],
            colour: vec![DARK; n],
        }
    }

    /// The shaded pixels (RGB, row-major).
    pub fn rgb(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.coverage.len() * 3);
        for (c, col) in self.coverage.iter().zip(&self.colour) {
            out.extend(shade(*col, *c));
        }
        out
    }
}

/// `colour` at coverage `a` (clamped to [0, 1]) over the light background.
fn shade(colour: [u8; 3], a: f32) -> [u8; 3] {
    let a = a.clamp(0.0, 1.0);
    [0, 1, 2].map(|k| (f32::from(LIGHT[k]) * (1.0 - a) + f32::from(colour[k]) * a).round() as u8)
}

/// In-plane extent of the box: (u_min, u_max, v_min, v_max).
fn extent(packing: &Packing, f: &Frame) -> (f64, f64, f64, f64) {
    (
        packing.box_min[f.p],
        packing.box_max[f.p],
        packing.box_min[f.q],
        packing.box_max[f.q],
    )
}

/// Rasterises the section at `distance_um` from the first wall. `fraction_of` gives a sphere's colour
/// (None: the dark default).
pub fn section_raster(
    packing: &Packing,
    f: &Frame,
    distance_um: f64,
    px: u32,
    colour_of: impl Fn(f64) -> Option<[u8; 3]>,
) -> Raster {
    let (u0, u1, v0, v1) = extent(packing, f);
    let mut img = Raster::new((u1 - u0, v1 - v0), px);
    let pos = f.walls.lo + distance_um;
    if let Some(grains) = &packing.grains {
        grain_section_raster(&mut img, packing, grains, f, pos, colour_of);
        return img;
    }
    let (hgt, s) = (img.height as usize, img.scale);
    for sp in &packing.spheres {
        let rho2 = sp.radius * sp.radius - (pos - sp.center[f.axis]).powi(2);
        if rho2 <= 0.0 {
            continue;
        }
        let rho = rho2.sqrt();
        let colour = colour_of(2.0 * sp.radius).unwrap_or(DARK);
        // Image row y spans v ∈ [v1 − (y + 1)/s, v1 − y/s].
        let (cu, cv) = (sp.center[f.p] - u0, v1 - sp.center[f.q]);
        let y0 = ((cv - rho) * s).floor().max(0.0) as usize;
        let y1 = (((cv + rho) * s).ceil().max(0.0) as usize).min(hgt);
        for y in y0..y1 {
            for sub in 0..SUB {
                let dv = (y as f64 + (sub as f64 + 0.5) / SUB as f64) / s - cv;
                let hc2 = rho2 - dv * dv;
                if hc2 <= 0.0 {
                    continue;
                }
                let hc = hc2.sqrt();
                fill_span(&mut img, y, (cu - hc) * s, (cu + hc) * s, colour);
            }
        }
    }
    img
}

/// Sub-rows a pixel of a section image.
const SUB: usize = 4;

/// Adds one sub-row's coverage of the span [x0, x1] (pixels, clipped to the image) in image row y.
fn fill_span(img: &mut Raster, y: usize, x0: f64, x1: f64, colour: [u8; 3]) {
    let w = img.width as usize;
    let (x0, x1) = (x0.max(0.0), x1.min(w as f64));
    if x1 <= x0 {
        return;
    }
    for x in (x0.floor() as usize)..(x1.ceil() as usize).min(w) {
        let overlap = x1.min(x as f64 + 1.0) - x0.max(x as f64);
        if overlap > 0.0 {
            let k = y * w + x;
            img.coverage[k] += (overlap / SUB as f64) as f32;
            img.colour[k] = colour;
        }
    }
}

/// The world vertices of each grain of `grains` (in the order of the packing's spheres) with its faces.
fn grain_bodies<'a>(
    packing: &Packing,
    grains: &'a Grains,
) -> impl Iterator<Item = (f64, Vec<[f64; 3]>, &'a [Vec<u32>])> {
    packing.spheres.iter().zip(&grains.poses).map(|(sp, pose)| {
        let shape = &grains.shapes[pose.shape as usize];
        (
            2.0 * sp.radius,
            shape.world_vertices(sp.center, sp.radius, pose.q),
            shape.faces.as_slice(),
        )
    })
}

/// Rasterises the polygons in which the plane at `pos` along the axis cuts the grains, as
/// [`section_raster`] does the circles: exact horizontal coverage of each polygon's chords on four
/// sub-rows a pixel.
fn grain_section_raster(
    img: &mut Raster,
    packing: &Packing,
    grains: &Grains,
    f: &Frame,
    pos: f64,
    colour_of: impl Fn(f64) -> Option<[u8; 3]>,
) {
    let (u0, _, _, v1) = extent(packing, f);
    let (hgt, s) = (img.height as usize, img.scale);
    let mut normal = [0.0; 3];
    normal[f.axis] = 1.0;
    for (d, world, faces) in grain_bodies(packing, grains) {
        let Some(sec) = plane_section(&world, faces, normal, pos) else {
            continue;
        };
        // Image coordinates (µm): across from the box's low side, down from its high side.
        let poly: Vec<[f64; 2]> = sec
            .vertices
            .iter()
            .map(|p| [p[f.p] - u0, v1 - p[f.q]])
            .collect();
        let (lo, hi) = polygon::bounds(&poly);
        let colour = colour_of(d).unwrap_or(DARK);
        let y0 = (lo[1] * s).floor().max(0.0) as usize;
        let y1 = ((hi[1] * s).ceil().max(0.0) as usize).min(hgt);
        for y in y0..y1 {
            for sub in 0..SUB {
                let t = (y as f64 + (sub as f64 + 0.5) / SUB as f64) / s;
                if let Some((a, b)) = polygon::chord(&poly, 0, t) {
                    fill_span(img, y, a * s, b * s, colour);
                }
            }
        }
    }
}

/// Rasterises the thin-section projection of the slab [from, from + thickness] (distances from the first
/// wall): darkness = solid path length at the pixel centre / thickness.
pub fn thin_section_raster(
    packing: &Packing,
    f: &Frame,
    from_um: f64,
    thickness_um: f64,
    px: u32,
) -> Raster {
    let (u0, u1, v0, v1) = extent(packing, f);
    let mut img = Raster::new((u1 - u0, v1 - v0), px);
    let (za, zb) = (
        f.walls.lo + from_um,
        (f.walls.lo + from_um + thickness_um).min(f.walls.hi),
    );
    let t = (zb - za).max(f64::MIN_POSITIVE);
    let (w, hgt, s) = (img.width as usize, img.height as usize, img.scale);
    if let Some(grains) = &packing.grains {
        for (_, world, faces) in grain_bodies(packing, grains) {
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for p in &world {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            if hi[f.axis] <= za || lo[f.axis] >= zb {
                continue;
            }
            let planes = face_planes(&world, faces);
            let y0 = ((v1 - hi[f.q]) * s).floor().max(0.0) as usize;
            let y1 = (((v1 - lo[f.q]) * s).ceil().max(0.0) as usize).min(hgt);
            let x0 = ((lo[f.p] - u0) * s).floor().max(0.0) as usize;
            let x1 = (((hi[f.p] - u0) * s).ceil().max(0.0) as usize).min(w);
            for py in y0..y1 {
                for pxl in x0..x1 {
                    let mut origin = [0.0; 3];
                    origin[f.p] = u0 + (pxl as f64 + 0.5) / s;
                    origin[f.q] = v1 - (py as f64 + 0.5) / s;
                    if let Some((a, b)) = axis_chord(&planes, origin, f.axis) {
                        let len = b.min(zb) - a.max(za);
                        if len > 0.0 {
                            img.coverage[py * w + pxl] += (len / t) as f32;
                        }
                    }
                }
            }
        }
        return img;
    }
    for sp in &packing.spheres {
        let (x, r) = (sp.center[f.axis], sp.radius);
        if x + r <= za || x - r >= zb {
            continue;
        }
        // Widest circle of the sphere inside the slab.
        let near = if x < za {
            za - x
        } else if x > zb {
            x - zb
        } else {
            0.0
        };
        let reach = (r * r - near * near).max(0.0).sqrt();
        let (cu, cv) = (sp.center[f.p] - u0, v1 - sp.center[f.q]);
        let y0 = ((cv - reach) * s).floor().max(0.0) as usize;
        let y1 = (((cv + reach) * s).ceil().max(0.0) as usize).min(hgt);
        let x0 = ((cu - reach) * s).floor().max(0.0) as usize;
        let x1 = (((cu + reach) * s).ceil().max(0.0) as usize).min(w);
        for py in y0..y1 {
            let dv = (py as f64 + 0.5) / s - cv;
            for pxl in x0..x1 {
                let du = (pxl as f64 + 0.5) / s - cu;
                let half2 = r * r - du * du - dv * dv;
                if half2 <= 0.0 {
                    continue;
                }
                let half = half2.sqrt();
                let len = (x + half).min(zb) - (x - half).max(za);
                if len > 0.0 {
                    img.coverage[py * w + pxl] += (len / t) as f32;
                }
            }
        }
    }
    img
}

/// Outlines the window [u0 + m, u1 − m] × [v0 + m, v1 − m] in the raster (2 px, red).
fn outline_window(img: &mut Raster, packing: &Packing, f: &Frame) {
    let (u0, _, _, v1) = extent(packing, f);
    let s = img.scale;
    let (w, h) = (img.width as i64, img.height as i64);
    let xa = ((f.u0 - u0) * s).round() as i64;
    let xb = ((f.u0 + f.width - u0) * s).round() as i64;
    let ya = ((v1 - (f.v0 + f.height)) * s).round() as i64;
    let yb = ((v1 - f.v0) * s).round() as i64;
    let mut set = |x: i64, y: i64| {
        if (0..w).contains(&x) && (0..h).contains(&y) {
            let k = (y * w + x) as usize;
            img.coverage[k] = 1.0;
            img.colour[k] = WINDOW;
        }
    };
    for t in 0..2 {
        for x in xa..=xb {
            set(x, ya + t);
            set(x, yb - t);
        }
        for y in ya..=yb {
            set(xa + t, y);
            set(xb - t, y);
        }
    }
}

/// What to draw around a raster.
pub struct Framing {
    pub title: String,
    /// Whose run it is, the title's second line ([`crate::scene::LoadedScene::caption`]).
    pub run: String,
    /// Legend entries (colour, label), after the measuring window's.
    pub legend: Vec<([u8; 3], String)>,
}

const LEFT: u32 = 130;
const BOTTOM: u32 = 90;
const TOP: u32 = 100;
const RIGHT: u32 = 300;

/// Writes the raster framed by µm axes, a title and an optional legend as a PNG.
pub fn write_framed(
    path: &Path,
    img: &Raster,
    packing: &Packing,
    f: &Frame,
    framing: &Framing,
) -> Result<()> {
    register_font();
    let right = RIGHT;
    let (cw, ch) = (LEFT + img.width + right, TOP + img.height + BOTTOM);
    let mut canvas = vec![255u8; (cw * ch * 3) as usize];
    let rgb = img.rgb();
    for y in 0..img.height as usize {
        let src = &rgb[y * img.width as usize * 3..(y + 1) * img.width as usize * 3];
        let start = ((y + TOP as usize) * cw as usize + LEFT as usize) * 3;
        canvas[start..start + src.len()].copy_from_slice(src);
    }
    let (u0, u1, v0, v1) = extent(packing, f);
    let axis = |k: usize| ["x", "y", "z"][k];
    let x_desc = format!("{} (µm)", axis(f.p));
    let y_desc = format!("{} (µm)", axis(f.q));
    {
        let root = BitMapBackend::with_buffer(&mut canvas, (cw, ch)).into_drawing_area();
        let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
            let mut chart = ChartBuilder::on(&root)
                .margin_top(TOP)
                .margin_right(right)
                .margin_left(24)
                .x_label_area_size(BOTTOM)
                .y_label_area_size(LEFT - 24)
                .build_cartesian_2d(u0..u1, v0..v1)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(&x_desc)
                .y_desc(&y_desc)
                .label_style(("sans-serif", 22))
                .axis_desc_style(("sans-serif", 24))
                .draw()?;
            root.draw_text(
                &framing.title,
                &("sans-serif", 28).into_text_style(&root),
                (LEFT as i32, 16),
            )?;
            root.draw_text(
                &framing.run,
                &("sans-serif", 22)
                    .into_text_style(&root)
                    .color(&RGBColor(110, 110, 110)),
                (LEFT as i32, 54),
            )?;
            let window = (WINDOW, "measuring window".to_string());
            for (k, (c, label)) in std::iter::once(&window).chain(&framing.legend).enumerate() {
                let x = (LEFT + img.width + 24) as i32;
                let y = (TOP + 10) as i32 + 40 * k as i32;
                root.draw(&Rectangle::new(
                    [(x, y), (x + 28, y + 28)],
                    RGBColor(c[0], c[1], c[2]).filled(),
                ))?;
                root.draw_text(
                    label,
                    &("sans-serif", 22).into_text_style(&root),
                    (x + 40, y + 2),
                )?;
            }
            root.present()?;
            Ok(())
        };
        draw().map_err(|e| Error::Run {
            stage: "sections",
            message: format!("{}: {e}", path.display()),
        })?;
    }
    write_png_rgb(path, cw, ch, &canvas)
}

/// Size-fraction colours for a section image: fraction k gets palette colour k.
pub fn fraction_colour(edges: &[f64], d: f64) -> Option<[u8; 3]> {
    let last = edges.len().checked_sub(1)?;
    if last == 0 || d < edges[0] || d > edges[last] {
        return None;
    }
    let k = edges.partition_point(|e| *e <= d).clamp(1, last) - 1;
    let c = palette(k);
    Some([c.0, c.1, c.2])
}

/// Writes the section at `distance_um` (coloured by size fraction when `edges` is given) as a PNG.
pub fn section_png(
    path: &Path,
    packing: &Packing,
    f: &Frame,
    distance_um: f64,
    px: u32,
    edges: Option<&[f64]>,
    run: &str,
) -> Result<()> {
    let mut img = section_raster(packing, f, distance_um, px, |d| {
        edges.and_then(|e| fraction_colour(e, d))
    });
    outline_window(&mut img, packing, f);
    let legend = edges
        .map(|e| {
            e.windows(2)
                .enumerate()
                .map(|(k, w)| {
                    let c = palette(k);
                    ([c.0, c.1, c.2], format!("d {}–{} µm", w[0], w[1]))
                })
                .collect()
        })
        .unwrap_or_default();
    let axis = ["x", "y", "z"][f.axis];
    let framing = Framing {
        title: format!(
            "section {axis} = {:.2} µm ({distance_um} µm from the interface)",
            f.walls.lo + distance_um
        ),
        run: run.into(),
        legend,
    };
    write_framed(path, &img, packing, f, &framing)
}

/// Writes the thin-section projection of [from, from + thickness] as a PNG.
pub fn thin_section_png(
    path: &Path,
    packing: &Packing,
    f: &Frame,
    from_um: f64,
    thickness_um: f64,
    px: u32,
    run: &str,
) -> Result<()> {
    let mut img = thin_section_raster(packing, f, from_um, thickness_um, px);
    outline_window(&mut img, packing, f);
    let framing = Framing {
        title: format!(
            "thin section {from_um}–{} µm from the interface ({thickness_um} µm thick; grey ∝ solid path)",
            from_um + thickness_um
        ),
        run: run.into(),
        // The grey-scale key: the share of the slab's thickness that runs through solid.
        legend: (0..=4)
            .map(|k| {
                let a = k as f32 / 4.0;
                let label = format!("{}{} % solid", if k == 4 { "≥ " } else { "" }, k * 25);
                (shade(DARK, a), label)
            })
            .collect(),
    };
    write_framed(path, &img, packing, f, &framing)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::packing::Sphere;

    fn one(center: [f64; 3], radius: f64) -> Packing {
        Packing {
            box_min: [0.0; 3],
            box_max: [20.0, 20.0, 10.0],
            spheres: vec![Sphere {
                id: 0,
                center,
                radius,
            }],
            grains: None,
        }
    }

    #[test]
    fn a_section_image_covers_the_circle_area_in_pixels() {
        // Plane x = 5 cuts the sphere (r = 4, centre x = 7) in a circle of radius √12.
        let p = one([7.0, 8.0, 5.0], 4.0);
        let f = Frame::new(&p, 0, 0.0);
        let img = section_raster(&p, &f, 5.0, 400, |_| None);
        assert_eq!((img.width, img.height), (400, 200));
        let covered: f64 = img.coverage.iter().map(|c| f64::from(*c)).sum();
        let expected = std::f64::consts::PI * 12.0 * img.scale * img.scale;
        assert!(
            (covered / expected - 1.0).abs() < 1e-3,
            "{covered} vs {expected}"
        );
        assert!(img.coverage.iter().all(|c| *c <= 1.0 + 1e-6));
    }

    #[test]
    fn a_thin_section_darkens_by_solid_path_length() {
        // Slab x ∈ [7, 9] through a sphere centred at x = 7: on the axis the path is 2 of 2 (black);
        // at lateral distance s the path is min(√(16 − s²), 2).
        let p = one([7.0, 10.0, 5.0], 4.0);
        let f = Frame::new(&p, 0, 0.0);
        let img = thin_section_raster(&p, &f, 7.0, 2.0, 200);
        let at = |y: f64, z: f64| {
            let x = (y * img.scale) as usize;
            let row = ((10.0 - z) * img.scale) as usize;
            f64::from(img.coverage[row * img.width as usize + x])
        };
        assert!((at(10.02, 5.02) - 1.0).abs() < 1e-3);
        // s ≈ 3.9: path √(16 − 15.2) < 2.
        let s = 3.9 + 0.5 / img.scale;
        let expected = (16.0 - s * s).sqrt() / 2.0;
        assert!(
            (at(10.0 + 3.9, 5.0) - expected).abs() < 0.05,
            "{}",
            at(13.9, 5.0)
        );
        assert_eq!(at(1.0, 1.0), 0.0);
    }

    /// One cube of edge `edge` at `center`, turned by `q`, in the 20 × 20 × 10 box.
    fn cube(center: [f64; 3], edge: f64, q: [f64; 4]) -> Packing {
        use crate::geometry::packing::Pose;
        use crate::geometry::polyhedron::Polyhedron;
        let a = (std::f64::consts::PI / 6.0).cbrt();
        let corners: Vec<[f64; 3]> = (0..8)
            .map(|i| [0, 1, 2].map(|k| if i >> k & 1 == 1 { 0.5 * a } else { -0.5 * a }))
            .collect();
        let mut p = one(center, edge / (2.0 * a));
        p.grains = Some(Grains {
            shapes: vec![Polyhedron::hull(&corners).unwrap()],
            poses: vec![Pose { shape: 0, q }],
        });
        p
    }

    #[test]
    fn a_section_image_covers_the_grain_polygons_area_in_pixels() {
        // A cube of edge 4 turned 30° about x: the plane x = 5 cuts a 4 × 4 square (16 µm²), tilted.
        let h = std::f64::consts::PI / 12.0;
        let (c, s) = (h.cos(), h.sin());
        let p = cube([6.0, 8.0, 5.0], 4.0, [c, s, 0.0, 0.0]);
        let f = Frame::new(&p, 0, 0.0);
        let img = section_raster(&p, &f, 5.0, 400, |_| None);
        let covered: f64 = img.coverage.iter().map(|c| f64::from(*c)).sum();
        let expected = 16.0 * img.scale * img.scale;
        assert!(
            (covered / expected - 1.0).abs() < 1e-3,
            "{covered} vs {expected}"
        );
        assert!(img.coverage.iter().all(|c| *c <= 1.0 + 1e-6));
        // A plane that misses the grain draws nothing.
        let empty = section_raster(&p, &f, 9.0, 400, |_| None);
        assert!(empty.coverage.iter().all(|c| *c == 0.0));
    }

    #[test]
    fn a_thin_section_darkens_by_the_path_through_a_grain() {
        // The upright cube x ∈ [5, 9], y ∈ [8, 12], z ∈ [3, 7]: the slab x ∈ [7, 9] runs 2 of 2 through
        // it over its square (black), and the slab [8, 10] 1 of 2.
        let p = cube([7.0, 10.0, 5.0], 4.0, [1.0, 0.0, 0.0, 0.0]);
        let f = Frame::new(&p, 0, 0.0);
        for (from, dark) in [(7.0, 1.0), (8.0, 0.5)] {
            let img = thin_section_raster(&p, &f, from, 2.0, 200);
            let total: f64 = img.coverage.iter().map(|c| f64::from(*c)).sum();
            let expected = dark * 16.0 * img.scale * img.scale;
            assert!(
                (total / expected - 1.0).abs() < 1e-3,
                "{from}: {total} vs {expected}"
            );
            let x = (10.0 * img.scale) as usize;
            let row = ((10.0 - 5.0) * img.scale) as usize;
            assert!((f64::from(img.coverage[row * img.width as usize + x]) - dark).abs() < 1e-6);
        }
    }

    #[test]
    fn fractions_get_palette_colours_and_outsiders_none() {
        let e = [2.0, 4.0, 8.0];
        assert_eq!(
            fraction_colour(&e, 4.0),
            Some([palette(1).0, palette(1).1, palette(1).2])
        );
        assert_eq!(fraction_colour(&e, 8.0), fraction_colour(&e, 5.0));
        assert_eq!(fraction_colour(&e, 1.0), None);
    }
}
