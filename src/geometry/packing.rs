//! Static sphere packings and packings of convex grains, and their files.
//!
//! A packing is a set of spheres (centre in µm, radius in µm) in an axis-aligned box `[box_min, box_max]`
//! (µm). The box walls are the interfaces (aggregate surfaces) of the ITZ studies. A packing of convex
//! grains ([`Grains`]) keeps one sphere per grain, its equivalent-volume sphere (centre = the grain's
//! centroid, radius r = the equivalent-volume radius), and adds each grain's shape and orientation. The
//! files that describe one:
//!
//! * `packing.csv`: header `id,x,y,z,r`, one sphere a row, in µm. Numbers are written in Rust's shortest
//!   round-trip form, so reading the file back gives the same `f64` bits (lossless). A packing of grains
//!   has the header `id,x,y,z,r,shape,qw,qx,qy,qz`: `shape` is the index of the grain's shape in
//!   `shapes.json`, (qw, qx, qy, qz) the unit quaternion that rotates the body frame into the world; a
//!   world vertex is (x, y, z) + 2r·R(q)·v.
//! * `shapes.json` (grains only): `{"shapes":[{"id":0,"vertices":[[x,y,z],…],"faces":[[i,j,k,…],…]},…]}`,
//!   one shape a line, ids 0, 1, 2, … in order: body-frame polyhedra of unit equivalent-volume diameter
//!   (volume π/6), centroid at the origin, faces counter-clockwise seen from outside
//!   ([`crate::geometry::polyhedron`]), numbers in the shortest round-trip form.
//! * `packing.json`: [`PackingMeta`], at least `box_min`, `box_max` (µm), `n`, `volume_fraction`,
//!   `max_overlap_rel`, `seed`, `method`; for grains also `shapes_file` and `shape_count`.
//! * `packing.vtu`: a VTK XML UnstructuredGrid. Spheres: VTK_VERTEX cells with a `radius` point array;
//!   ParaView's Glyph filter (sphere, scale by `radius`, scale factor 1) shows the spheres at their true
//!   size. Grains: one VTK_POLYHEDRON (type 42) cell per grain over its world vertices, with the `faces`
//!   and `faceoffsets` arrays of the VTK XML format (per cell: the face count, then each face's point
//!   count and point ids; `faceoffsets` the end of each cell's stream). VTK 9.4 brought a newer layout
//!   (`face_connectivity`, `face_offsets`, `polyhedron_to_faces`, `polyhedron_offsets`), which its writer
//!   now writes; its reader still reads this older one, and the readers of VTK before 9.4 (older ParaViews)
//!   read only this one, so every ParaView opens the file. The cell arrays are `id`, `radius`
//!   (equivalent, µm) and `shape`; ParaView draws the grains as they are.
//!
//! Reading ([`read_packing`]) accepts our own CSV and plain `x,y,z,r` CSV from other tools (columns found by
//! name, extra columns ignored), takes the box from the JSON beside the CSV or from the caller, and rejects
//! non-finite numbers, non-positive radii, spheres outside the box and an id given twice, naming the line.
//! A CSV with the shape columns needs its shape library: the file that the `shapes_file` of the JSON
//! beside the CSV names, else `shapes.json` in the CSV's folder. Each shape must be a closed convex
//! polyhedron ([`Polyhedron::from_faces`]) of volume π/6 within [`SHAPE_VOLUME_TOLERANCE_REL`] and
//! centroid within [`SHAPE_CENTROID_TOLERANCE`] of the origin; each row's shape index must be in range,
//! its quaternion of norm 1 within [`QUATERNION_TOLERANCE`] (normalised when it is off by more than
//! rounding, kept bit for bit otherwise), and no world vertex more than [`WALL_TOLERANCE_REL`] r outside
//! the box (the equivalent sphere may reach through a wall that the grain does not).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::base::error::{Error, Result};
use crate::base::io::{write_atomic, write_json_atomic};
use crate::geometry::polyhedron::Polyhedron;

/// How far (relative to its radius) a sphere read from a file may poke through a box wall before the file
/// is rejected. Dynamic packings end with wall contacts of this order or far less.
pub const WALL_TOLERANCE_REL: f64 = 0.01;

/// The columns `packing.csv` has after `id,x,y,z,r` for a packing of grains.
pub const GRAIN_COLUMNS: [&str; 5] = ["shape", "qw", "qx", "qy", "qz"];

/// The shape library's file name beside `packing.csv`.
pub const SHAPES_FILE: &str = "shapes.json";

/// How far from 1 the norm of a quaternion read from a file may be (it is then normalised): files of
/// other tools with 7 significant digits pass, a quaternion that is not a rotation does not.
pub const QUATERNION_TOLERANCE: f64 = 1e-6;

/// How far (relative) the volume of a shape read from a file may be from π/6, the volume of unit
/// equivalent-volume diameter: a library written with 7 significant digits passes, one in other units or
/// never scaled does not.
pub const SHAPE_VOLUME_TOLERANCE_REL: f64 = 1e-6;

/// How far (in units of the equivalent-volume diameter) the centroid of a shape read from a file may be
/// from the body origin, which the CSV's centre is.
pub const SHAPE_CENTROID_TOLERANCE: f64 = 1e-6;

/// One sphere: an identifier, its centre (µm) and radius (µm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    pub id: u64,
    pub center: [f64; 3],
    pub radius: f64,
}

impl Sphere {
    /// Volume in µm³, 4/3 π r³.
    pub fn volume(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.radius.powi(3)
    }

    /// Volume of a sphere of diameter `d` µm, π/6 d³ µm³ (the mix's sums over sampled diameters).
    pub fn volume_of_diameter(d: f64) -> f64 {
        std::f64::consts::PI / 6.0 * d.powi(3)
    }
}

/// Spheres in a box (µm).
#[derive(Debug, Clone, PartialEq)]
pub struct Packing {
    pub box_min: [f64; 3],
    pub box_max: [f64; 3],
    pub spheres: Vec<Sphere>,
    /// The particles' shapes and orientations when they are not spheres (None: spheres). Each sphere is
    /// then the particle's equivalent-volume sphere: its centre is the particle's centroid and its radius
    /// the equivalent-volume radius.
    pub grains: Option<Grains>,
}

/// The shapes of a packing of convex grains: a library of body-frame polyhedra (unit equivalent-volume
/// diameter, see [`crate::geometry::polyhedron`]) and, for each particle in the order of
/// [`Packing::spheres`], which shape it is and how it is turned.
#[derive(Debug, Clone, PartialEq)]
pub struct Grains {
    pub shapes: Vec<Polyhedron>,
    pub poses: Vec<Pose>,
}

/// One particle's shape (an index into [`Grains::shapes`]) and orientation: the unit quaternion
/// [w, x, y, z] that rotates the body frame into the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub shape: u32,
    pub q: [f64; 4],
}

impl Packing {
    /// The largest sphere diameter d_max (µm; 0 without spheres).
    pub fn max_diameter(&self) -> f64 {
        self.spheres
            .iter()
            .map(|s| 2.0 * s.radius)
            .fold(0.0, f64::max)
    }

    /// Box edge lengths (µm).
    pub fn box_size(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| self.box_max[k] - self.box_min[k])
    }

    /// Box volume (µm³).
    pub fn box_volume(&self) -> f64 {
        self.box_size().iter().product()
    }

    /// Sum of sphere volumes (µm³), overlaps counted twice.
    pub fn solid_volume(&self) -> f64 {
        self.spheres.iter().map(Sphere::volume).sum()
    }

    /// Nominal volume fraction φ = Σ V_i / V_box (overlaps counted twice).
    pub fn volume_fraction(&self) -> f64 {
        self.solid_volume() / self.box_volume()
    }
}

/// The ids read so far from a packing file, with the line that gave each: a repeated id is refused.
#[derive(Debug, Default)]
pub struct UniqueIds(HashMap<u64, u64>);

impl UniqueIds {
    /// Records `id` from `line`; an error message naming both lines when an earlier line had it.
    pub fn check(&mut self, id: u64, line: u64) -> std::result::Result<(), String> {
        match self.0.insert(id, line) {
            Some(first) => Err(format!(
                "id {id} is also the id of line {first}: ids must be unique (renumber the spheres, or \
                 drop the id column to number them by row)"
            )),
            None => Ok(()),
        }
    }
}

/// Two spheres whose coordinates need all 17 digits to round-trip, in a box with lower corner `box_min`
/// (the file formats' tests share it).
#[cfg(test)]
pub(crate) fn sample_with_corner(box_min: [f64; 3]) -> Packing {
    Packing {
        box_min,
        box_max: [10.0, 12.5, 7.0],
        spheres: vec![
            Sphere {
                id: 0,
                center: [1.0 / 3.0, 2.0, 3.0],
                radius: 0.1 + 0.2,
            },
            Sphere {
                id: 7,
                center: [5.0, 6.000000000000001, 3.5],
                radius: std::f64::consts::PI,
            },
        ],
        grains: None,
    }
}

/// Three grains of two shapes (a normalised cube and a normalised 2 : 1.5 : 1 box) whose numbers need all
/// 17 digits, in the box of [`sample_with_corner`] (the file formats' tests share it).
#[cfg(test)]
pub(crate) fn sample_grains() -> Packing {
    let cuboid = |a: f64, b: f64, c: f64| {
        let mut points = Vec::new();
        for x in [-a, a] {
            for y in [-b, b] {
                for z in [-c, c] {
                    points.push([x, y, z]);
                }
            }
        }
        Polyhedron::hull(&points).unwrap().normalised()
    };
    let unit = |q: [f64; 4]| {
        let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
        q.map(|c| c / n)
    };
    let mut p = sample_with_corner([0.0; 3]);
    // Clear of the wall x = 0 whatever the turn (the 2 : 1.5 : 1 box reaches 0.45 µm from its centre).
    p.spheres[0].center[0] += 1.0;
    p.spheres.push(Sphere {
        id: 9,
        center: [7.5, 9.0, 4.0],
        radius: 1.0 / 7.0,
    });
    p.grains = Some(Grains {
        shapes: vec![cuboid(0.5, 0.5, 0.5), cuboid(1.0, 0.75, 0.5)],
        poses: vec![
            Pose {
                shape: 1,
                q: unit([0.9, 0.1, -0.3, 0.2]),
            },
            Pose {
                shape: 0,
                q: [1.0, 0.0, 0.0, 0.0],
            },
            Pose {
                shape: 1,
                q: unit([0.1, 0.7, 0.3, -0.6]),
            },
        ],
    });
    p
}

/// The metadata file written beside `packing.csv`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PackingMeta {
    /// Lower box corner (µm).
    pub box_min: [f64; 3],
    /// Upper box corner (µm).
    pub box_max: [f64; 3],
    /// Number of spheres.
    pub n: usize,
    /// Nominal volume fraction Σ V_i / V_box.
    pub volume_fraction: f64,
    /// Largest pairwise overlap r_i + r_j − |x_i − x_j| divided by min(r_i, r_j) (0 when none); for grains
    /// the largest penetration depth of two grains divided by the smaller equivalent radius.
    pub max_overlap_rel: f64,
    /// Largest depth a sphere pokes through a wall, divided by its radius (0 when none); for grains the
    /// farthest a vertex lies outside the box, divided by the grain's equivalent radius.
    #[serde(default)]
    pub max_wall_penetration_rel: f64,
    /// The seed the packing was made with (absent for packings from other tools).
    pub seed: Option<u64>,
    /// How the packing was made: "rsa", "compaction", "settle" or "file".
    pub method: String,
    /// Cement density (g/cm³) the packing was made for, when known.
    #[serde(default)]
    pub density_g_cm3: Option<f64>,
    /// Water/cement mass ratio the box implies, (1 − φ)/φ · ρw/ρc, when the density is known.
    #[serde(default)]
    pub water_cement: Option<f64>,
    /// A packing of grains: the file of its shape library beside packing.csv (absent for spheres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shapes_file: Option<String>,
    /// A packing of grains: the number of shapes in the library (absent for spheres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape_count: Option<usize>,
}

/// Writes `packing.csv` (`id,x,y,z,r`, and `shape,qw,qx,qy,qz` for grains; lossless shortest round-trip
/// numbers).
pub fn write_csv(path: &Path, packing: &Packing) -> Result<()> {
    write_atomic(path, |w| {
        match &packing.grains {
            None => writeln!(w, "id,x,y,z,r")?,
            Some(_) => writeln!(w, "id,x,y,z,r,{}", GRAIN_COLUMNS.join(","))?,
        }
        for (i, s) in packing.spheres.iter().enumerate() {
            let [x, y, z] = s.center;
            write!(w, "{},{x:?},{y:?},{z:?},{:?}", s.id, s.radius)?;
            if let Some(g) = &packing.grains {
                let Pose {
                    shape,
                    q: [qw, qx, qy, qz],
                } = g.poses[i];
                write!(w, ",{shape},{qw:?},{qx:?},{qy:?},{qz:?}")?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}

/// One shape of `shapes.json`.
#[derive(Serialize, Deserialize)]
struct ShapeEntry {
    id: u64,
    vertices: Vec<[f64; 3]>,
    faces: Vec<Vec<u32>>,
}

/// The whole of `shapes.json`.
#[derive(Deserialize)]
struct ShapesFile {
    shapes: Vec<ShapeEntry>,
}

/// Writes `shapes.json`: the body-frame library, one shape a line, ids in order (see the module doc).
pub fn write_shapes(path: &Path, shapes: &[Polyhedron]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "{{\"shapes\":[")?;
        for (id, p) in shapes.iter().enumerate() {
            let entry = ShapeEntry {
                id: id as u64,
                vertices: p.vertices.clone(),
                faces: p.faces.clone(),
            };
            serde_json::to_writer(&mut *w, &entry).map_err(std::io::Error::other)?;
            writeln!(w, "{}", if id + 1 < shapes.len() { "," } else { "" })?;
        }
        writeln!(w, "]}}")
    })
}

/// The shapes of a `shapes.json` text (see the module doc), each a checked closed convex polyhedron, with
/// ids 0, 1, 2, … in order; the error names the shape by its id. The shapes are as written (not moved to
/// their body frame): [`read_shapes`] checks that they are in it, `[shape] kind = "file"` puts them there.
pub fn parse_shapes(text: &str) -> std::result::Result<Vec<Polyhedron>, String> {
    let file: ShapesFile = serde_json::from_str(text).map_err(|e| {
        format!(
            "not a shape library ({e}); it is {{\"shapes\":[{{\"id\":0,\"vertices\":[[x,y,z],…],\"faces\":[[i,j,k,…],…]}},…]}}"
        )
    })?;
    if file.shapes.is_empty() {
        return Err("the library has no shapes".into());
    }
    file.shapes
        .into_iter()
        .enumerate()
        .map(|(k, e)| {
            if e.id != k as u64 {
                return Err(format!(
                    "shape {} of the list has id {}: the ids must be 0, 1, 2, … in order",
                    k + 1,
                    e.id
                ));
            }
            Polyhedron::from_faces(e.vertices, e.faces)
                .map_err(|err| format!("shape id {k}: {err}"))
        })
        .collect()
}

/// Reads a packing's shape library (`shapes.json`, see the module doc) and checks every shape
/// ([`parse_shapes`]), and that each is in its body frame: volume π/6 and centroid at the origin within
/// the tolerances.
pub fn read_shapes(path: &Path) -> Result<Vec<Polyhedron>> {
    let bad = |message: String| Error::InputFile {
        file: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad(format!("cannot read the shape library of the packing: {e}")))?;
    let shapes = parse_shapes(&text).map_err(bad)?;
    let unit = std::f64::consts::PI / 6.0;
    for (k, p) in shapes.iter().enumerate() {
        let m = p.mass_properties();
        if (m.volume / unit - 1.0).abs() > SHAPE_VOLUME_TOLERANCE_REL {
            return Err(bad(format!(
                "shape id {k} has volume {:.9}, not π/6 = {unit:.9} (within {SHAPE_VOLUME_TOLERANCE_REL} \
                 relative): shapes are of unit equivalent-volume diameter",
                m.volume
            )));
        }
        let [cx, cy, cz] = m.centroid;
        if (cx * cx + cy * cy + cz * cz).sqrt() > SHAPE_CENTROID_TOLERANCE {
            return Err(bad(format!(
                "shape id {k} has its centroid at ({cx:.3e}, {cy:.3e}, {cz:.3e}), not at the origin \
                 (within {SHAPE_CENTROID_TOLERANCE}): a packing's centres are its grains' centroids"
            )));
        }
    }
    Ok(shapes)
}

/// Writes `packing.json`.
pub fn write_meta(path: &Path, meta: &PackingMeta) -> Result<()> {
    write_json_atomic(path, meta)
}

/// Writes `packing.vtu`: VTK XML UnstructuredGrid, one VTK_VERTEX (type 1) cell per sphere, with point
/// arrays `radius` (µm) and `id`; for grains one VTK_POLYHEDRON cell per grain ([`write_vtu_grains`]).
pub fn write_vtu(path: &Path, packing: &Packing) -> Result<()> {
    if let Some(grains) = &packing.grains {
        return write_vtu_grains(path, packing, grains);
    }
    let n = packing.spheres.len();
    write_atomic(path, |w| {
        writeln!(w, r#"<?xml version="1.0"?>"#)?;
        writeln!(
            w,
            r#"<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">"#
        )?;
        writeln!(w, "<UnstructuredGrid>")?;
        writeln!(w, r#"<Piece NumberOfPoints="{n}" NumberOfCells="{n}">"#)?;
        writeln!(w, r#"<PointData Scalars="radius">"#)?;
        writeln!(
            w,
            r#"<DataArray type="Float64" Name="radius" format="ascii">"#
        )?;
        for s in &packing.spheres {
            writeln!(w, "{:?}", s.radius)?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(w, r#"<DataArray type="UInt64" Name="id" format="ascii">"#)?;
        for s in &packing.spheres {
            writeln!(w, "{}", s.id)?;
        }
        writeln!(w, "</DataArray>\n</PointData>")?;
        writeln!(w, "<Points>")?;
        writeln!(
            w,
            r#"<DataArray type="Float64" NumberOfComponents="3" format="ascii">"#
        )?;
        for s in &packing.spheres {
            let [x, y, z] = s.center;
            writeln!(w, "{x:?} {y:?} {z:?}")?;
        }
        writeln!(w, "</DataArray>\n</Points>")?;
        writeln!(w, "<Cells>")?;
        writeln!(
            w,
            r#"<DataArray type="Int64" Name="connectivity" format="ascii">"#
        )?;
        for i in 0..n {
            writeln!(w, "{i}")?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(
            w,
            r#"<DataArray type="Int64" Name="offsets" format="ascii">"#
        )?;
        for i in 1..=n {
            writeln!(w, "{i}")?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(w, r#"<DataArray type="UInt8" Name="types" format="ascii">"#)?;
        for _ in 0..n {
            writeln!(w, "1")?;
        }
        writeln!(w, "</DataArray>\n</Cells>")?;
        writeln!(w, "</Piece>\n</UnstructuredGrid>\n</VTKFile>")?;
        Ok(())
    })
}

/// The VTK cell type of a polyhedron given by its faces.
const VTK_POLYHEDRON: u8 = 42;

/// Writes the `packing.vtu` of a packing of grains: the world vertices of every grain as points, one
/// VTK_POLYHEDRON cell per grain over its own vertices (`connectivity`, `offsets`), its faces in the
/// `faces` stream (per cell: the face count, then per face its point count and global point ids, counter-
/// clockwise seen from outside) with `faceoffsets` the end of each cell's stream, and the cell arrays
/// `radius` (equivalent, µm), `id` and `shape`.
fn write_vtu_grains(path: &Path, packing: &Packing, grains: &Grains) -> Result<()> {
    let n = packing.spheres.len();
    let shape_of = |i: usize| &grains.shapes[grains.poses[i].shape as usize];
    let points: usize = (0..n).map(|i| shape_of(i).vertices.len()).sum();
    write_atomic(path, |w| {
        writeln!(w, r#"<?xml version="1.0"?>"#)?;
        writeln!(
            w,
            r#"<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">"#
        )?;
        writeln!(w, "<UnstructuredGrid>")?;
        writeln!(
            w,
            r#"<Piece NumberOfPoints="{points}" NumberOfCells="{n}">"#
        )?;
        writeln!(w, r#"<CellData Scalars="radius">"#)?;
        writeln!(
            w,
            r#"<DataArray type="Float64" Name="radius" format="ascii">"#
        )?;
        for s in &packing.spheres {
            writeln!(w, "{:?}", s.radius)?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(w, r#"<DataArray type="UInt64" Name="id" format="ascii">"#)?;
        for s in &packing.spheres {
            writeln!(w, "{}", s.id)?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(
            w,
            r#"<DataArray type="UInt32" Name="shape" format="ascii">"#
        )?;
        for p in &grains.poses {
            writeln!(w, "{}", p.shape)?;
        }
        writeln!(w, "</DataArray>\n</CellData>")?;
        writeln!(w, "<Points>")?;
        writeln!(
            w,
            r#"<DataArray type="Float64" NumberOfComponents="3" format="ascii">"#
        )?;
        for (s, p) in packing.spheres.iter().zip(&grains.poses) {
            let shape = &grains.shapes[p.shape as usize];
            for [x, y, z] in shape.world_vertices(s.center, s.radius, p.q) {
                writeln!(w, "{x:?} {y:?} {z:?}")?;
            }
        }
        writeln!(w, "</DataArray>\n</Points>")?;
        writeln!(w, "<Cells>")?;
        // The first point of each cell.
        let starts: Vec<usize> = (0..n)
            .scan(0, |next, i| {
                let start = *next;
                *next += shape_of(i).vertices.len();
                Some(start)
            })
            .collect();
        let line = |ids: &mut dyn Iterator<Item = usize>| {
            ids.map(|k| k.to_string()).collect::<Vec<_>>().join(" ")
        };
        writeln!(
            w,
            r#"<DataArray type="Int64" Name="connectivity" format="ascii">"#
        )?;
        for (i, &start) in starts.iter().enumerate() {
            let m = shape_of(i).vertices.len();
            writeln!(w, "{}", line(&mut (start..start + m)))?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(
            w,
            r#"<DataArray type="Int64" Name="offsets" format="ascii">"#
        )?;
        for (i, &start) in starts.iter().enumerate() {
            writeln!(w, "{}", start + shape_of(i).vertices.len())?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(w, r#"<DataArray type="UInt8" Name="types" format="ascii">"#)?;
        for _ in 0..n {
            writeln!(w, "{VTK_POLYHEDRON}")?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(w, r#"<DataArray type="Int64" Name="faces" format="ascii">"#)?;
        let mut stream_end = Vec::with_capacity(n);
        let mut length = 0;
        for (i, &start) in starts.iter().enumerate() {
            let faces = &shape_of(i).faces;
            let mut stream = vec![faces.len()];
            for f in faces {
                stream.push(f.len());
                stream.extend(f.iter().map(|&k| start + k as usize));
            }
            length += stream.len();
            stream_end.push(length);
            writeln!(w, "{}", line(&mut stream.into_iter()))?;
        }
        writeln!(w, "</DataArray>")?;
        writeln!(
            w,
            r#"<DataArray type="Int64" Name="faceoffsets" format="ascii">"#
        )?;
        for end in stream_end {
            writeln!(w, "{end}")?;
        }
        writeln!(w, "</DataArray>\n</Cells>")?;
        writeln!(w, "</Piece>\n</UnstructuredGrid>\n</VTKFile>")?;
        Ok(())
    })
}

/// The JSON file that describes a packing CSV: the same path with the extension `.json`.
pub fn meta_path_for(csv: &Path) -> PathBuf {
    csv.with_extension("json")
}

/// Reads a packing CSV. The box comes from the JSON beside the file when there is one, else from `bounds`
/// (the scene's `pack.box_min_um` / `pack.box_max_um`); with neither the file is rejected. A CSV with the
/// shape columns is a packing of grains, with its shape library beside it (see the module doc).
pub fn read_packing(csv_path: &Path, bounds: Option<([f64; 3], [f64; 3])>) -> Result<Packing> {
    let meta_path = meta_path_for(csv_path);
    let meta = if meta_path.exists() {
        let text = std::fs::read_to_string(&meta_path).map_err(|e| Error::InputFile {
            file: meta_path.clone(),
            message: format!("cannot read the box of the packing beside it: {e}"),
        })?;
        let meta: BoxOnly = serde_json::from_str(&text).map_err(|e| Error::InputFile {
            file: meta_path.clone(),
            message: format!("not a packing description ({e}); it needs box_min and box_max in µm"),
        })?;
        Some(meta)
    } else {
        None
    };
    let (box_min, box_max) = match (&meta, bounds) {
        (Some(m), _) => (m.box_min, m.box_max),
        (None, Some(b)) => b,
        (None, None) => {
            return Err(Error::InputFile {
                file: csv_path.to_path_buf(),
                message: format!(
                    "no box: there is no {} beside it; give pack.box_min_um and pack.box_max_um in the scene",
                    meta_path.display()
                ),
            });
        }
    };
    check_box(csv_path, box_min, box_max)?;
    let (spheres, rows) = read_spheres(csv_path, box_min, box_max)?;
    let grains = match rows {
        None => None,
        Some(rows) => {
            let name = meta
                .and_then(|m| m.shapes_file)
                .unwrap_or_else(|| SHAPES_FILE.to_string());
            let shapes_path = csv_path.parent().unwrap_or(Path::new("")).join(name);
            if !shapes_path.exists() {
                return Err(Error::InputFile {
                    file: csv_path.to_path_buf(),
                    message: format!(
                        "the columns {} make it a packing of grains, but its shape library {} is missing",
                        GRAIN_COLUMNS.join(","),
                        shapes_path.display()
                    ),
                });
            }
            let shapes = read_shapes(&shapes_path)?;
            let mut poses = Vec::with_capacity(rows.len());
            for ((pose, line), s) in rows.into_iter().zip(&spheres) {
                let bad = |message: String| Error::InputLine {
                    file: csv_path.to_path_buf(),
                    line,
                    message,
                };
                let shape = shapes.get(pose.shape as usize).ok_or_else(|| {
                    bad(format!(
                        "column shape: {} is not a shape of {} (ids 0 to {})",
                        pose.shape,
                        shapes_path.display(),
                        shapes.len() - 1
                    ))
                })?;
                check_grain_walls(shape, s.center, s.radius, pose.q, box_min, box_max)
                    .map_err(bad)?;
                poses.push(pose);
            }
            Some(Grains { shapes, poses })
        }
    };
    Ok(Packing {
        box_min,
        box_max,
        spheres,
        grains,
    })
}

#[derive(Deserialize)]
struct BoxOnly {
    box_min: [f64; 3],
    box_max: [f64; 3],
    #[serde(default)]
    shapes_file: Option<String>,
}

/// Checks a sphere read from a file against the rules every packing file obeys: finite numbers, r > 0 µm,
/// and no part more than [`WALL_TOLERANCE_REL`] r outside the box. The message says what is wrong.
pub fn check_sphere(
    center: [f64; 3],
    r: f64,
    box_min: [f64; 3],
    box_max: [f64; 3],
) -> Result<(), String> {
    check_numbers(center, r)?;
    let [x, y, z] = center;
    for k in 0..3 {
        let reach = (box_min[k] - (center[k] - r)).max((center[k] + r) - box_max[k]);
        if reach > WALL_TOLERANCE_REL * r {
            return Err(format!(
                "the sphere at ({x}, {y}, {z}) with r = {r} µm reaches {reach:.4} µm outside the box \
                 {box_min:?}–{box_max:?} µm along {} (allowed: {WALL_TOLERANCE_REL} r; spacepack's boxes \
                 are walled, not periodic)",
                ["x", "y", "z"][k]
            ));
        }
    }
    Ok(())
}

/// Finite centre and radius, r > 0 µm.
fn check_numbers(center: [f64; 3], r: f64) -> Result<(), String> {
    let [x, y, z] = center;
    if !(center.iter().all(|c| c.is_finite()) && r.is_finite()) {
        return Err(format!(
            "the sphere at ({x}, {y}, {z}) with r = {r} µm: every number must be finite"
        ));
    }
    if r <= 0.0 {
        return Err(format!("radius r = {r} µm: radii must be > 0"));
    }
    Ok(())
}

/// Checks that no world vertex of the grain `shape` (body frame) at `center` with equivalent radius `r`
/// and orientation `q` lies more than [`WALL_TOLERANCE_REL`] r outside the box.
pub fn check_grain_walls(
    shape: &Polyhedron,
    center: [f64; 3],
    r: f64,
    q: [f64; 4],
    box_min: [f64; 3],
    box_max: [f64; 3],
) -> Result<(), String> {
    let [x, y, z] = center;
    for p in shape.world_vertices(center, r, q) {
        for k in 0..3 {
            let reach = (box_min[k] - p[k]).max(p[k] - box_max[k]);
            if reach > WALL_TOLERANCE_REL * r {
                return Err(format!(
                    "the grain at ({x}, {y}, {z}) with r = {r} µm has a vertex {reach:.4} µm outside the box \
                     {box_min:?}–{box_max:?} µm along {} (allowed: {WALL_TOLERANCE_REL} r; spacepack's boxes \
                     are walled, not periodic)",
                    ["x", "y", "z"][k]
                ));
            }
        }
    }
    Ok(())
}

/// A quaternion (qw, qx, qy, qz) read from a file, finite: refused unless its norm is 1 within
/// [`QUATERNION_TOLERANCE`]; normalised when the norm is off by more than rounding (4 ε), kept bit for bit
/// otherwise (so that our own files read back exactly).
pub fn check_quaternion(q: [f64; 4]) -> Result<[f64; 4], String> {
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    let off = (norm - 1.0).abs();
    if off.is_nan() || off > QUATERNION_TOLERANCE {
        let [w, x, y, z] = q;
        return Err(format!(
            "the quaternion (qw, qx, qy, qz) = ({w}, {x}, {y}, {z}) has norm {norm}: an orientation is a unit \
             quaternion (norm 1 within {QUATERNION_TOLERANCE})"
        ));
    }
    Ok(if off <= 4.0 * f64::EPSILON {
        q
    } else {
        q.map(|c| c / norm)
    })
}

/// Checks that `box_min`–`box_max` is a box: finite corners, every edge > 0. Errors name `file`.
pub fn check_box(file: &Path, box_min: [f64; 3], box_max: [f64; 3]) -> Result<()> {
    for k in 0..3 {
        if !(box_min[k].is_finite() && box_max[k].is_finite() && box_max[k] > box_min[k]) {
            return Err(Error::InputFile {
                file: file.to_path_buf(),
                message: format!(
                    "the box {box_min:?}–{box_max:?} µm is not valid: every box_max must exceed box_min and both be finite"
                ),
            });
        }
    }
    Ok(())
}

/// The poses of a packing of grains as read, each with its line, before the shapes are known.
type PoseRows = Vec<(Pose, u64)>;

/// The spheres of a packing CSV, and the poses when it has the shape columns (then the walls are checked
/// on the grains' vertices by the caller, not on the equivalent spheres).
fn read_spheres(
    path: &Path,
    box_min: [f64; 3],
    box_max: [f64; 3],
) -> Result<(Vec<Sphere>, Option<PoseRows>)> {
    let (mut reader, headers) =
        crate::base::io::open_csv(path, "the packing that pack.file names")?;
    let column = |name: &str| headers.iter().position(|h| h.eq_ignore_ascii_case(name));
    let missing: Vec<&str> = ["x", "y", "z", "r"]
        .into_iter()
        .filter(|c| column(c).is_none())
        .collect();
    if !missing.is_empty() {
        return Err(Error::InputFile {
            file: path.to_path_buf(),
            message: format!(
                "the header lacks the column(s) {}; a packing CSV needs x,y,z,r in µm (id optional)",
                missing.join(", ")
            ),
        });
    }
    let cols = [column("x"), column("y"), column("z"), column("r")].map(Option::unwrap);
    let id_col = column("id");
    let grain_cols = GRAIN_COLUMNS.map(column);
    let grain_cols = if grain_cols.iter().all(Option::is_none) {
        None
    } else {
        let missing: Vec<&str> = GRAIN_COLUMNS
            .into_iter()
            .zip(grain_cols)
            .filter(|(_, c)| c.is_none())
            .map(|(name, _)| name)
            .collect();
        if !missing.is_empty() {
            return Err(Error::InputFile {
                file: path.to_path_buf(),
                message: format!(
                    "the header lacks the column(s) {}: a packing of grains has all of {} (a packing of \
                     spheres none)",
                    missing.join(", "),
                    GRAIN_COLUMNS.join(",")
                ),
            });
        }
        Some(grain_cols.map(Option::unwrap))
    };
    let mut spheres = Vec::new();
    let mut poses = Vec::new();
    let mut ids = UniqueIds::default();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            Error::InputLine {
                file: path.to_path_buf(),
                line,
                message: e.to_string(),
            }
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let bad = |message: String| Error::InputLine {
            file: path.to_path_buf(),
            line,
            message,
        };
        let number = |c: usize, name: &str| -> Result<f64> {
            let text = record.get(c).unwrap_or("");
            let value: f64 = text
                .parse()
                .map_err(|_| bad(format!("column {name}: `{text}` is not a number")))?;
            if !value.is_finite() {
                return Err(bad(format!(
                    "column {name}: `{text}` is not a finite number"
                )));
            }
            Ok(value)
        };
        let mut v = [0.0; 4];
        for (k, &c) in cols.iter().enumerate() {
            v[k] = number(c, ["x", "y", "z", "r"][k])?;
        }
        let [x, y, z, r] = v;
        let center = [x, y, z];
        match grain_cols {
            None => check_sphere(center, r, box_min, box_max).map_err(bad)?,
            Some(g) => {
                check_numbers(center, r).map_err(bad)?;
                let text = record.get(g[0]).unwrap_or("");
                let shape: u32 = text.parse().map_err(|_| {
                    bad(format!(
                        "column shape: `{text}` is not a whole number ≥ 0 (an index into the shape library)"
                    ))
                })?;
                let mut q = [0.0; 4];
                for k in 0..4 {
                    q[k] = number(g[k + 1], GRAIN_COLUMNS[k + 1])?;
                }
                let q = check_quaternion(q).map_err(bad)?;
                poses.push((Pose { shape, q }, line));
            }
        }
        let id = match id_col {
            Some(c) => {
                let text = record.get(c).unwrap_or("");
                text.parse()
                    .map_err(|_| bad(format!("column id: `{text}` is not a whole number ≥ 0")))?
            }
            None => spheres.len() as u64,
        };
        ids.check(id, line).map_err(bad)?;
        spheres.push(Sphere {
            id,
            center,
            radius: r,
        });
    }
    if spheres.is_empty() {
        return Err(Error::InputFile {
            file: path.to_path_buf(),
            message: "no spheres: the file has a header but no rows".into(),
        });
    }
    Ok((spheres, grain_cols.map(|_| poses)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Packing {
        sample_with_corner([0.0; 3])
    }

    #[test]
    fn csv_round_trip_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("packing.csv");
        let p = sample();
        write_csv(&csv, &p).unwrap();
        let back = read_packing(&csv, Some((p.box_min, p.box_max))).unwrap();
        assert_eq!(back, p);
    }

    proptest::proptest! {
        #[test]
        fn any_finite_packing_round_trips_bit_for_bit(
            // A map keeps the ids unique: the reader refuses duplicate ids.
            rows in proptest::collection::btree_map(
                0u64..1_000_000,
                (1.0f64..99.0, 1.0f64..99.0, 1.0f64..99.0, 1e-6f64..1.0),
                1..40,
            )
        ) {
            let dir = tempfile::tempdir().unwrap();
            let csv = dir.path().join("p.csv");
            let p = Packing {
                box_min: [0.0; 3],
                box_max: [100.0; 3],
                spheres: rows
                    .iter()
                    .map(|(&id, &(x, y, z, r))| Sphere { id, center: [x, y, z], radius: r })
                    .collect(),
                grains: None,
            };
            write_csv(&csv, &p).unwrap();
            proptest::prop_assert_eq!(read_packing(&csv, Some((p.box_min, p.box_max))).unwrap(), p);
        }
    }

    #[test]
    fn the_box_is_taken_from_the_json_beside_the_csv() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("packing.csv");
        let p = sample();
        write_csv(&csv, &p).unwrap();
        let meta = PackingMeta {
            box_min: p.box_min,
            box_max: p.box_max,
            n: 2,
            volume_fraction: p.volume_fraction(),
            max_overlap_rel: 0.0,
            max_wall_penetration_rel: 0.0,
            seed: Some(1),
            method: "rsa".into(),
            density_g_cm3: None,
            water_cement: None,
            shapes_file: None,
            shape_count: None,
        };
        write_meta(&meta_path_for(&csv), &meta).unwrap();
        assert_eq!(read_packing(&csv, None).unwrap(), p);
    }

    #[test]
    fn plain_xyzr_without_ids_gets_row_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("other.csv");
        std::fs::write(&csv, "r,x,y,z,colour\n1,2,2,2,red\n0.5,5,5,5,blue\n").unwrap();
        let p = read_packing(&csv, Some(([0.0; 3], [10.0; 3]))).unwrap();
        assert_eq!(p.spheres[1].id, 1);
        assert_eq!(p.spheres[1].center, [5.0; 3]);
        assert_eq!(p.spheres[0].radius, 1.0);
    }

    fn error_of(content: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("bad.csv");
        std::fs::write(&csv, content).unwrap();
        let e = read_packing(&csv, Some(([0.0; 3], [10.0; 3]))).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        e.to_string()
    }

    #[test]
    fn bad_rows_are_rejected_with_their_line() {
        let nan = error_of("id,x,y,z,r\n0,1,1,1,0.5\n1,NaN,2,2,0.5\n");
        assert!(nan.contains("line 3") && nan.contains("finite"), "{nan}");
        let neg = error_of("x,y,z,r\n5,5,5,-1\n");
        assert!(neg.contains("line 2") && neg.contains("> 0"), "{neg}");
        let out = error_of("x,y,z,r\n5,5,5,1\n9.5,5,5,1\n");
        assert!(
            out.contains("line 3") && out.contains("outside the box"),
            "{out}"
        );
        let text = error_of("x,y,z,r\n5,five,5,1\n");
        assert!(text.contains("`five` is not a number"), "{text}");
        let dup = error_of("id,x,y,z,r\n0,1,1,1,0.5\n1,3,3,3,0.5\n0,6,6,6,0.5\n");
        assert!(
            dup.contains("line 4") && dup.contains("id 0") && dup.contains("line 2"),
            "{dup}"
        );
        let cols = error_of("x,y,r\n5,5,1\n");
        assert!(cols.contains("lacks the column(s) z"), "{cols}");
    }

    #[test]
    fn a_csv_without_a_box_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("nobox.csv");
        std::fs::write(&csv, "x,y,z,r\n5,5,5,1\n").unwrap();
        let e = read_packing(&csv, None).unwrap_err().to_string();
        assert!(e.contains("box_min_um"), "{e}");
    }

    /// Writes a packing of grains as the pack stage does (shapes.json, packing.csv, and packing.json naming
    /// the library) into `dir`; the CSV's path.
    fn write_grains(dir: &Path, p: &Packing) -> PathBuf {
        let g = p.grains.as_ref().unwrap();
        write_shapes(&dir.join(SHAPES_FILE), &g.shapes).unwrap();
        let csv = dir.join("packing.csv");
        write_csv(&csv, p).unwrap();
        let meta = PackingMeta {
            box_min: p.box_min,
            box_max: p.box_max,
            n: p.spheres.len(),
            volume_fraction: p.volume_fraction(),
            max_overlap_rel: 0.0,
            max_wall_penetration_rel: 0.0,
            seed: Some(1),
            method: "rsa".into(),
            density_g_cm3: None,
            water_cement: None,
            shapes_file: Some(SHAPES_FILE.into()),
            shape_count: Some(g.shapes.len()),
        };
        write_meta(&meta_path_for(&csv), &meta).unwrap();
        csv
    }

    #[test]
    fn a_packing_of_grains_round_trips_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let p = sample_grains();
        let csv = write_grains(dir.path(), &p);
        let text = std::fs::read_to_string(&csv).unwrap();
        assert!(
            text.starts_with("id,x,y,z,r,shape,qw,qx,qy,qz\n0,"),
            "{text}"
        );
        assert!(
            text.contains("\n7,5.0,6.000000000000001,3.5,3.141592653589793,0,1.0,0.0,0.0,0.0\n")
        );
        let shapes = std::fs::read_to_string(dir.path().join(SHAPES_FILE)).unwrap();
        assert!(
            shapes.starts_with("{\"shapes\":[\n{\"id\":0,\"vertices\":[["),
            "{shapes}"
        );
        assert_eq!(shapes.lines().count(), 4);
        assert_eq!(read_packing(&csv, None).unwrap(), p);
        // Without packing.json (the box from the caller) the library is shapes.json beside the CSV.
        std::fs::remove_file(meta_path_for(&csv)).unwrap();
        assert_eq!(read_packing(&csv, Some((p.box_min, p.box_max))).unwrap(), p);
        // A sphere packing's meta file has no shape fields (its bytes are as before the grains).
        let meta = serde_json::to_string(&PackingMeta {
            box_min: p.box_min,
            box_max: p.box_max,
            n: 2,
            volume_fraction: 0.5,
            max_overlap_rel: 0.0,
            max_wall_penetration_rel: 0.0,
            seed: None,
            method: "file".into(),
            density_g_cm3: None,
            water_cement: None,
            shapes_file: None,
            shape_count: None,
        })
        .unwrap();
        assert!(!meta.contains("shape"), "{meta}");
    }

    #[test]
    fn a_library_named_by_the_meta_file_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = sample_grains();
        let csv = write_grains(dir.path(), &p);
        std::fs::rename(dir.path().join(SHAPES_FILE), dir.path().join("lib.json")).unwrap();
        let meta = meta_path_for(&csv);
        let text = std::fs::read_to_string(&meta)
            .unwrap()
            .replace("\"shapes.json\"", "\"lib.json\"");
        std::fs::write(&meta, text).unwrap();
        assert_eq!(read_packing(&csv, None).unwrap(), p);
    }

    #[test]
    fn a_quaternion_off_unit_by_more_than_rounding_is_normalised() {
        let q = [0.5, 0.5, 0.5, 0.5];
        assert_eq!(check_quaternion(q).unwrap(), q);
        let n = check_quaternion([1.0 + 1e-7, 0.0, 0.0, 0.0]).unwrap();
        assert_eq!(n, [1.0, 0.0, 0.0, 0.0]);
        let e = check_quaternion([1.0 + 2e-6, 0.0, 0.0, 0.0]).unwrap_err();
        assert!(e.contains("unit quaternion"), "{e}");
    }

    /// Reads the sample packing of grains back after `edit(csv text, shapes.json text)`.
    fn grain_read(edit: impl Fn(&mut String, &mut String)) -> Result<Packing> {
        let dir = tempfile::tempdir().unwrap();
        let p = sample_grains();
        let csv = write_grains(dir.path(), &p);
        let shapes = dir.path().join(SHAPES_FILE);
        let (mut c, mut s) = (
            std::fs::read_to_string(&csv).unwrap(),
            std::fs::read_to_string(&shapes).unwrap(),
        );
        edit(&mut c, &mut s);
        std::fs::write(&csv, c).unwrap();
        std::fs::write(&shapes, s).unwrap();
        read_packing(&csv, None)
    }

    /// The error of [`grain_read`].
    fn grain_error(edit: impl Fn(&mut String, &mut String)) -> String {
        let e = grain_read(edit).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        e.to_string()
    }

    /// Replaces line `line` (1-based) of `text` by `new`.
    fn set_line(text: &mut String, line: usize, new: &str) {
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        lines[line - 1] = new.to_string();
        *text = lines.join("\n") + "\n";
    }

    #[test]
    fn bad_grain_rows_are_refused_with_their_line() {
        let q = grain_error(|c, _| set_line(c, 3, "7,5,6,3.5,1,0,0.9,0,0,0"));
        assert!(q.contains("line 3") && q.contains("unit quaternion"), "{q}");
        let idx = grain_error(|c, _| set_line(c, 3, "7,5,6,3.5,1,2,1,0,0,0"));
        assert!(
            idx.contains("line 3") && idx.contains("not a shape of") && idx.contains("0 to 1"),
            "{idx}"
        );
        let neg = grain_error(|c, _| set_line(c, 3, "7,5,6,3.5,1,-1,1,0,0,0"));
        assert!(
            neg.contains("line 3") && neg.contains("column shape"),
            "{neg}"
        );
        let nan = grain_error(|c, _| set_line(c, 4, "9,7.5,9,4,0.1,0,NaN,0,0,0"));
        assert!(nan.contains("line 4") && nan.contains("column qw"), "{nan}");
        // The unit cube (edge 0.806 of the diameter) with r = 1 at 0.9 µm from the wall x = 0: its
        // half-edge 0.806 µm clears the wall although the equivalent sphere (r = 1) does not, but turned
        // 45° about z its corner reaches 0.806·√2 − 0.9 = 0.24 µm past it.
        let near = grain_read(|c, _| set_line(c, 3, "7,0.9,6,3.5,1,0,1,0,0,0")).unwrap();
        assert_eq!(near.spheres[1].center[0], 0.9);
        let c45 = std::f64::consts::FRAC_PI_8.cos();
        let s45 = std::f64::consts::FRAC_PI_8.sin();
        let out = grain_error(|c, _| set_line(c, 3, &format!("7,0.9,6,3.5,1,0,{c45},0,0,{s45}")));
        assert!(
            out.contains("line 3") && out.contains("vertex") && out.contains("along x"),
            "{out}"
        );
        let cols = grain_error(|c, _| *c = c.replacen("qx", "ux", 1));
        assert!(cols.contains("lacks the column(s) qx"), "{cols}");
    }

    #[test]
    fn bad_shape_libraries_are_refused_naming_the_file_and_the_shape() {
        let missing = {
            let dir = tempfile::tempdir().unwrap();
            let csv = write_grains(dir.path(), &sample_grains());
            std::fs::remove_file(dir.path().join(SHAPES_FILE)).unwrap();
            read_packing(&csv, None).unwrap_err().to_string()
        };
        assert!(
            missing.contains("shapes.json") && missing.contains("missing"),
            "{missing}"
        );
        let second = |edit: &dyn Fn(&mut ShapeEntry)| {
            grain_error(|_, s| {
                let mut lines: Vec<String> = s.lines().map(String::from).collect();
                let mut e: ShapeEntry =
                    serde_json::from_str(lines[2].trim_end_matches(',')).unwrap();
                edit(&mut e);
                lines[2] = serde_json::to_string(&e).unwrap();
                *s = lines.join("\n");
            })
        };
        // A face turned inside out: not closed (its edges run the same way as its neighbours').
        let open = second(&|e| e.faces[0].reverse());
        assert!(
            open.contains("shapes.json") && open.contains("shape id 1") && open.contains("close"),
            "{open}"
        );
        let big = second(&|e| {
            for v in &mut e.vertices {
                *v = v.map(|x| 1.01 * x);
            }
        });
        assert!(
            big.contains("shape id 1") && big.contains("volume") && big.contains("π/6"),
            "{big}"
        );
        let moved = second(&|e| {
            for v in &mut e.vertices {
                v[0] += 0.01;
            }
        });
        assert!(
            moved.contains("shape id 1") && moved.contains("centroid"),
            "{moved}"
        );
        let id = second(&|e| e.id = 5);
        assert!(id.contains("has id 5"), "{id}");
        let json = grain_error(|_, s| *s = "{\"shape\":[]}".into());
        assert!(json.contains("not a shape library"), "{json}");
    }

    #[test]
    fn vtu_of_grains_has_a_polyhedron_cell_per_grain() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("packing.vtu");
        let p = sample_grains();
        write_vtu(&path, &p).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let array = |name: &str| -> Vec<f64> {
            let tag = format!(r#"Name="{name}" format="ascii">"#);
            let body = text.split(&tag).nth(1).unwrap();
            let body = &body[..body.find("</DataArray>").unwrap()];
            body.split_whitespace()
                .map(|t| t.parse().unwrap())
                .collect()
        };
        // Three boxes of 8 vertices and 6 quadrilateral faces each.
        assert!(text.contains(r#"NumberOfPoints="24" NumberOfCells="3""#));
        assert_eq!(array("types"), vec![42.0; 3]);
        assert_eq!(array("offsets"), vec![8.0, 16.0, 24.0]);
        assert_eq!(
            array("connectivity"),
            (0..24).map(f64::from).collect::<Vec<_>>()
        );
        assert_eq!(array("faceoffsets"), vec![31.0, 62.0, 93.0]);
        assert_eq!(array("shape"), vec![1.0, 0.0, 1.0]);
        assert_eq!(array("id"), vec![0.0, 7.0, 9.0]);
        assert_eq!(array("radius")[1], std::f64::consts::PI);
        // Each cell's faces name its own points, with the face's count before them; the second cell's
        // stream starts with its face count, then a quadrilateral of points 8–15.
        let faces = array("faces");
        assert_eq!(faces.len(), 93);
        assert_eq!(faces[31], 6.0);
        assert_eq!(faces[32], 4.0);
        assert!(faces[33..37].iter().all(|&k| (8.0..16.0).contains(&k)));
        // The points are the world vertices, cell by cell.
        let g = p.grains.as_ref().unwrap();
        let s = &p.spheres[1];
        let expected = g.shapes[0].world_vertices(s.center, s.radius, g.poses[1].q);
        let body = text
            .split(r#"NumberOfComponents="3" format="ascii">"#)
            .nth(1)
            .unwrap();
        let first = body.lines().nth(9).unwrap();
        let [x, y, z] = expected[0];
        assert_eq!(first, format!("{x:?} {y:?} {z:?}"));
    }

    #[test]
    fn vtu_lists_every_sphere_as_a_vertex_cell() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("packing.vtu");
        write_vtu(&path, &sample()).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(r#"NumberOfPoints="2" NumberOfCells="2""#));
        assert!(text.contains(r#"Name="radius""#));
        assert!(text.contains("3.141592653589793\n"));
        let types = text
            .split(r#"Name="types" format="ascii">"#)
            .nth(1)
            .unwrap();
        assert!(types.trim_start().starts_with("1\n1\n</DataArray>"));
    }
}
