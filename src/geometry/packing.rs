//! Static sphere packings and their files.
//!
//! A packing is a set of spheres (centre in µm, radius in µm) in an axis-aligned box `[box_min, box_max]`
//! (µm). The box walls are the interfaces (aggregate surfaces) of the ITZ studies. Three files describe one:
//!
//! * `packing.csv`: header `id,x,y,z,r`, one sphere a row, in µm. Numbers are written in Rust's shortest
//!   round-trip form, so reading the file back gives the same `f64` bits (lossless).
//! * `packing.json`: [`PackingMeta`], at least `box_min`, `box_max` (µm), `n`, `volume_fraction`,
//!   `max_overlap_rel`, `seed`, `method`.
//! * `packing.vtu`: a VTK XML UnstructuredGrid of VTK_VERTEX cells with a `radius` point array; ParaView's
//!   Glyph filter (sphere, scale by `radius`, scale factor 1) shows the spheres at their true size.
//!
//! Reading ([`read_packing`]) accepts our own CSV and plain `x,y,z,r` CSV from other tools (columns found by
//! name, extra columns ignored), takes the box from the JSON beside the CSV or from the caller, and rejects
//! non-finite numbers, non-positive radii, spheres outside the box and an id given twice, naming the line.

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
    /// Largest pairwise overlap r_i + r_j − |x_i − x_j| divided by min(r_i, r_j) (0 when none).
    pub max_overlap_rel: f64,
    /// Largest depth a sphere pokes through a wall, divided by its radius (0 when none).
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
}

/// Writes `packing.csv` (`id,x,y,z,r`, lossless shortest round-trip numbers).
pub fn write_csv(path: &Path, packing: &Packing) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "id,x,y,z,r")?;
        for s in &packing.spheres {
            let [x, y, z] = s.center;
            writeln!(w, "{},{x:?},{y:?},{z:?},{:?}", s.id, s.radius)?;
        }
        Ok(())
    })
}

/// Writes `packing.json`.
pub fn write_meta(path: &Path, meta: &PackingMeta) -> Result<()> {
    write_json_atomic(path, meta)
}

/// Writes `packing.vtu`: VTK XML UnstructuredGrid, one VTK_VERTEX (type 1) cell per sphere, with point
/// arrays `radius` (µm) and `id`.
pub fn write_vtu(path: &Path, packing: &Packing) -> Result<()> {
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

/// The JSON file that describes a packing CSV: the same path with the extension `.json`.
pub fn meta_path_for(csv: &Path) -> PathBuf {
    csv.with_extension("json")
}

/// Reads a packing CSV. The box comes from the JSON beside the file when there is one, else from `bounds`
/// (the scene's `pack.box_min_um` / `pack.box_max_um`); with neither the file is rejected.
pub fn read_packing(csv_path: &Path, bounds: Option<([f64; 3], [f64; 3])>) -> Result<Packing> {
    let meta_path = meta_path_for(csv_path);
    let (box_min, box_max) = if meta_path.exists() {
        let text = std::fs::read_to_string(&meta_path).map_err(|e| Error::InputFile {
            file: meta_path.clone(),
            message: format!("cannot read the box of the packing beside it: {e}"),
        })?;
        let meta: BoxOnly = serde_json::from_str(&text).map_err(|e| Error::InputFile {
            file: meta_path.clone(),
            message: format!("not a packing description ({e}); it needs box_min and box_max in µm"),
        })?;
        (meta.box_min, meta.box_max)
    } else if let Some(b) = bounds {
        b
    } else {
        return Err(Error::InputFile {
            file: csv_path.to_path_buf(),
            message: format!(
                "no box: there is no {} beside it; give pack.box_min_um and pack.box_max_um in the scene",
                meta_path.display()
            ),
        });
    };
    check_box(csv_path, box_min, box_max)?;
    let spheres = read_spheres(csv_path, box_min, box_max)?;
    Ok(Packing {
        box_min,
        box_max,
        spheres,
        grains: None,
    })
}

#[derive(Deserialize)]
struct BoxOnly {
    box_min: [f64; 3],
    box_max: [f64; 3],
}

/// Checks a sphere read from a file against the rules every packing file obeys: finite numbers, r > 0 µm,
/// and no part more than [`WALL_TOLERANCE_REL`] r outside the box. The message says what is wrong.
pub fn check_sphere(
    center: [f64; 3],
    r: f64,
    box_min: [f64; 3],
    box_max: [f64; 3],
) -> Result<(), String> {
    let [x, y, z] = center;
    if !(center.iter().all(|c| c.is_finite()) && r.is_finite()) {
        return Err(format!(
            "the sphere at ({x}, {y}, {z}) with r = {r} µm: every number must be finite"
        ));
    }
    if r <= 0.0 {
        return Err(format!("radius r = {r} µm: radii must be > 0"));
    }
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

fn read_spheres(path: &Path, box_min: [f64; 3], box_max: [f64; 3]) -> Result<Vec<Sphere>> {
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
    let mut spheres = Vec::new();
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
        let mut v = [0.0; 4];
        for (k, &c) in cols.iter().enumerate() {
            let name = ["x", "y", "z", "r"][k];
            let text = record.get(c).unwrap_or("");
            let value: f64 = text
                .parse()
                .map_err(|_| bad(format!("column {name}: `{text}` is not a number")))?;
            if !value.is_finite() {
                return Err(bad(format!(
                    "column {name}: `{text}` is not a finite number"
                )));
            }
            v[k] = value;
        }
        let [x, y, z, r] = v;
        let center = [x, y, z];
        check_sphere(center, r, box_min, box_max).map_err(bad)?;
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
    Ok(spheres)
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
