//! LAMMPS text dumps of sphere packings: written for OVITO and LAMMPS's `read_dump`, read from LAMMPS and
//! LIGGGHTS runs (`pack.method = "file"`).
//!
//! Format (the LAMMPS manual, `dump` command, "custom" style; lengths in µm here):
//!
//! ```text
//! ITEM: TIMESTEP
//! 0
//! ITEM: NUMBER OF ATOMS
//! N
//! ITEM: BOX BOUNDS ff ff ff
//! xlo xhi
//! ylo yhi
//! zlo zhi
//! ITEM: ATOMS id type x y z radius
//! 1 1 x y z r
//! …
//! ```
//!
//! Written ([`write_dump`]): one snapshot, timestep 0, fixed (`ff`, non-periodic) bounds, since spacepack's
//! box faces are walls; `id` = spacepack id + 1 (LAMMPS atom ids start at 1); `type` = 1 + the index of the
//! sphere's size fraction (diameter edges, µm; a sphere below the first edge is type 1, one above the last
//! the last type); numbers in Rust's shortest round-trip form, so reading the dump back gives the same bits.
//! OVITO maps the columns to its Particle Identifier, Particle Type, Position and Radius properties.
//!
//! A packing of grains gets the columns `id type x y z radius quatw quati quatj quatk shapex shapey shapez
//! shape`: (x, y, z) the centroid and `radius` the equivalent-volume radius (µm); `quatw quati quatj quatk`
//! the unit quaternion (w, x, y, z) that rotates the body frame into the world, which OVITO reads as the
//! Orientation property; `shapex shapey shapez` the grain's half-extents along its body axes (µm: 2r times
//! the largest |v_x|, |v_y|, |v_z| over the body-frame vertices), OVITO's Aspherical Shape, so that OVITO
//! shows each grain as an oriented box or ellipsoid of its size; `shape` the index into `shapes.json` (a
//! user property in OVITO). The reader ignores these columns (a dump reads back as spheres).
//!
//! Read ([`read_dump`]): the last snapshot of the file; columns found by name on the `ITEM: ATOMS` line
//! (extra columns ignored): the centre from `x y z`, else unwrapped `xu yu zu`, else scaled `xs ys zs`
//! (x = xlo + xs·(xhi − xlo)); the size from `radius`, else `diameter`; `id` optional (spacepack id =
//! id − 1, else the row number). The box is the snapshot's BOX BOUNDS; triclinic boxes are refused.

use std::io::Write;
use std::path::Path;

use crate::base::error::{Error, Result};
use crate::base::io::write_atomic;
use crate::geometry::packing::{Packing, Sphere, UniqueIds, check_box, check_sphere};

/// The LAMMPS atom type of a sphere of diameter `d` (µm) for size-fraction `edges` (µm, increasing): 1 plus
/// the number of inner edges at or below `d`.
pub fn atom_type(d: f64, edges: &[f64]) -> usize {
    let inner = if edges.len() > 2 {
        &edges[1..edges.len() - 1]
    } else {
        &[]
    };
    1 + inner.partition_point(|e| *e <= d)
}

/// Writes `packing` as a LAMMPS text dump (see the module documentation); `fractions_um` are the
/// size-fraction edges that give the atom types.
pub fn write_dump(path: &Path, packing: &Packing, fractions_um: &[f64]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "ITEM: TIMESTEP\n0")?;
        writeln!(w, "ITEM: NUMBER OF ATOMS\n{}", packing.spheres.len())?;
        writeln!(w, "ITEM: BOX BOUNDS ff ff ff")?;
        for k in 0..3 {
            writeln!(w, "{:?} {:?}", packing.box_min[k], packing.box_max[k])?;
        }
        match &packing.grains {
            None => writeln!(w, "ITEM: ATOMS id type x y z radius")?,
            Some(_) => writeln!(
                w,
                "ITEM: ATOMS id type x y z radius quatw quati quatj quatk shapex shapey shapez shape"
            )?,
        }
        // The half-extents of each body-frame shape along x, y, z.
        let half: Vec<[f64; 3]> = packing.grains.as_ref().map_or_else(Vec::new, |g| {
            g.shapes
                .iter()
                .map(|p| {
                    p.vertices
                        .iter()
                        .fold([0.0f64; 3], |a, v| [0, 1, 2].map(|k| a[k].max(v[k].abs())))
                })
                .collect()
        });
        for (i, s) in packing.spheres.iter().enumerate() {
            let [x, y, z] = s.center;
            let t = atom_type(2.0 * s.radius, fractions_um);
            write!(w, "{} {t} {x:?} {y:?} {z:?} {:?}", s.id + 1, s.radius)?;
            if let Some(g) = &packing.grains {
                let p = g.poses[i];
                let [qw, qx, qy, qz] = p.q;
                let [a, b, c] = half[p.shape as usize].map(|h| 2.0 * s.radius * h);
                write!(
                    w,
                    " {qw:?} {qx:?} {qy:?} {qz:?} {a:?} {b:?} {c:?} {}",
                    p.shape
                )?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}

/// One snapshot as found in the file: its box and its atom lines (1-based line numbers).
struct Snapshot<'a> {
    box_min: [f64; 3],
    box_max: [f64; 3],
    columns: Vec<&'a str>,
    /// The line number of the `ITEM: ATOMS` line.
    atoms_line: u64,
    rows: Vec<(u64, &'a str)>,
}

/// Reads the last snapshot of a LAMMPS/LIGGGHTS text dump (see the module documentation).
pub fn read_dump(path: &Path) -> Result<Packing> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let file_error = |message: String| Error::InputFile {
        file: path.to_path_buf(),
        message,
    };
    let line_error = |line: u64, message: String| Error::InputLine {
        file: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate().map(|(i, l)| (i as u64 + 1, l));
    let mut last: Option<Snapshot> = None;
    let mut count: Option<usize> = None;
    let mut bounds: Option<([f64; 3], [f64; 3])> = None;
    // Inside an item spacepack does not read (a LIGGGHTS dump's extra sections): its lines are skipped.
    let mut skipping = false;
    while let Some((n, line)) = lines.next() {
        let Some(item) = line.trim().strip_prefix("ITEM:") else {
            if skipping || line.trim().is_empty() {
                continue;
            }
            return Err(line_error(
                n,
                format!("expected an `ITEM:` line, found `{line}`"),
            ));
        };
        let item = item.trim();
        skipping = false;
        let mut next = |what: &str| {
            lines.next().ok_or_else(|| {
                file_error(format!("ends after line {n} where {what} should follow"))
            })
        };
        if item == "TIMESTEP" {
            next("the timestep")?;
        } else if item == "NUMBER OF ATOMS" {
            let (m, l) = next("the number of atoms")?;
            count = Some(l.trim().parse().map_err(|_| {
                line_error(
                    m,
                    format!("the number of atoms `{l}` is not a whole number"),
                )
            })?);
        } else if let Some(flags) = item.strip_prefix("BOX BOUNDS") {
            if flags
                .split_whitespace()
                .any(|f| ["xy", "xz", "yz"].contains(&f))
            {
                return Err(line_error(
                    n,
                    "a triclinic box (xy xz yz): spacepack's boxes are axis-aligned".into(),
                ));
            }
            let (mut lo, mut hi) = ([0.0; 3], [0.0; 3]);
            for k in 0..3 {
                let (m, l) = next("three lines of box bounds")?;
                let v: Vec<f64> = l
                    .split_whitespace()
                    .map(str::parse)
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| line_error(m, format!("box bounds `{l}` are not numbers")))?;
                if v.len() != 2 {
                    return Err(line_error(
                        m,
                        format!("box bounds `{l}`: expected two numbers, lo hi"),
                    ));
                }
                (lo[k], hi[k]) = (v[0], v[1]);
            }
            bounds = Some((lo, hi));
        } else if let Some(columns) = item.strip_prefix("ATOMS") {
            let n_atoms = count
                .ok_or_else(|| line_error(n, "ITEM: ATOMS before ITEM: NUMBER OF ATOMS".into()))?;
            let (box_min, box_max) = bounds
                .ok_or_else(|| line_error(n, "ITEM: ATOMS before ITEM: BOX BOUNDS".into()))?;
            // NUMBER OF ATOMS is the file's word: grow with the rows actually read.
            let mut rows = Vec::new();
            for _ in 0..n_atoms {
                rows.push(next("the atom rows")?);
            }
            last = Some(Snapshot {
                box_min,
                box_max,
                columns: columns.split_whitespace().collect(),
                atoms_line: n,
                rows,
            });
        } else {
            skipping = true;
        }
    }
    let snap = last.ok_or_else(|| {
        file_error("not a LAMMPS text dump: it has no `ITEM: ATOMS` section".into())
    })?;
    spheres_of(path, &snap)
}

fn spheres_of(path: &Path, snap: &Snapshot) -> Result<Packing> {
    let col = |name: &str| snap.columns.iter().position(|c| *c == name);
    let listed = snap.columns.join(" ");
    let header_error = |message: String| Error::InputLine {
        file: path.to_path_buf(),
        line: snap.atoms_line,
        message,
    };
    let (centre, scaled) = [
        (["x", "y", "z"], false),
        (["xu", "yu", "zu"], false),
        (["xs", "ys", "zs"], true),
    ]
    .into_iter()
    .find_map(|(names, scaled)| {
        let c = names.map(col);
        c.iter()
            .all(Option::is_some)
            .then(|| (c.map(Option::unwrap), scaled))
    })
    .ok_or_else(|| {
        header_error(format!(
            "the ATOMS columns ({listed}) lack the centre: x y z, xu yu zu or xs ys zs"
        ))
    })?;
    let (size, is_diameter) = match (col("radius"), col("diameter")) {
        (Some(c), _) => (c, false),
        (None, Some(c)) => (c, true),
        (None, None) => {
            return Err(header_error(format!(
                "the ATOMS columns ({listed}) have no radius or diameter: spacepack needs the sphere sizes \
                 (dump … custom … radius, or diameter)"
            )));
        }
    };
    check_box(path, snap.box_min, snap.box_max)?;
    let id_col = col("id");
    let mut ids = UniqueIds::default();
    let mut spheres = Vec::with_capacity(snap.rows.len());
    for (i, &(line, text)) in snap.rows.iter().enumerate() {
        let bad = |message: String| Error::InputLine {
            file: path.to_path_buf(),
            line,
            message,
        };
        let fields: Vec<&str> = text.split_whitespace().collect();
        if fields.len() != snap.columns.len() {
            return Err(bad(format!(
                "{} values for the {} columns {listed}",
                fields.len(),
                snap.columns.len()
            )));
        }
        let number = |c: usize| -> Result<f64> {
            fields[c].parse().map_err(|_| {
                bad(format!(
                    "column {}: `{}` is not a number",
                    snap.columns[c], fields[c]
                ))
            })
        };
        let mut center = [0.0; 3];
        for k in 0..3 {
            let v = number(centre[k])?;
            center[k] = if scaled {
                snap.box_min[k] + v * (snap.box_max[k] - snap.box_min[k])
            } else {
                v
            };
        }
        let s = number(size)?;
        let radius = if is_diameter { 0.5 * s } else { s };
        check_sphere(center, radius, snap.box_min, snap.box_max).map_err(bad)?;
        let id = match id_col {
            Some(c) => match fields[c].parse::<u64>() {
                Ok(id) if id >= 1 => id - 1,
                _ => {
                    return Err(bad(format!(
                        "column id: `{}` is not an atom id (a whole number ≥ 1)",
                        fields[c]
                    )));
                }
            },
            None => i as u64,
        };
        if id_col.is_some() {
            // In the file's numbering (spacepack id + 1), as the user reads it.
            ids.check(id + 1, line).map_err(bad)?;
        }
        spheres.push(Sphere { id, center, radius });
    }
    if spheres.is_empty() {
        return Err(Error::InputFile {
            file: path.to_path_buf(),
            message: "no spheres: its last snapshot has 0 atoms".into(),
        });
    }
    Ok(Packing {
        box_min: snap.box_min,
        box_max: snap.box_max,
        spheres,
        grains: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Packing {
        crate::geometry::packing::sample_with_corner([0.0, -1.0, 0.25])
    }

    #[test]
    fn the_dump_has_the_lammps_items_and_counts() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("packing.dump");
        write_dump(&path, &sample(), &[0.5, 2.0, 8.0]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            &lines[..9],
            &[
                "ITEM: TIMESTEP",
                "0",
                "ITEM: NUMBER OF ATOMS",
                "2",
                "ITEM: BOX BOUNDS ff ff ff",
                "0.0 10.0",
                "-1.0 12.5",
                "0.25 7.0",
                "ITEM: ATOMS id type x y z radius",
            ]
        );
        assert_eq!(lines.len(), 9 + 2);
        // d = 0.6 µm is in the first fraction, d = 2π in the second; ids start at 1.
        assert_eq!(
            lines[9],
            "1 1 0.3333333333333333 2.0 3.0 0.30000000000000004"
        );
        assert!(lines[10].starts_with("8 2 5.0 6.000000000000001 3.5 3.14159"));
        assert!(text.ends_with('\n'));
    }

    #[test]
    fn atom_types_follow_the_fraction_edges() {
        let edges = [1.0, 2.0, 4.0, 8.0];
        let types: Vec<usize> = [0.5, 1.0, 1.99, 2.0, 7.9, 8.0, 20.0]
            .iter()
            .map(|&d| atom_type(d, &edges))
            .collect();
        assert_eq!(types, [1, 1, 1, 2, 3, 3, 3]);
        assert_eq!(atom_type(3.0, &[1.0, 8.0]), 1);
    }

    #[test]
    fn a_dump_round_trips_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.dump");
        let p = sample();
        write_dump(&path, &p, &[0.5, 8.0]).unwrap();
        assert_eq!(read_dump(&path).unwrap(), p);
    }

    #[test]
    fn a_dump_of_grains_has_the_orientations_ovito_reads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.dump");
        let p = crate::geometry::packing::sample_grains();
        write_dump(&path, &p, &[0.5, 8.0]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[8],
            "ITEM: ATOMS id type x y z radius quatw quati quatj quatk shapex shapey shapez shape"
        );
        // Atom 8 (id 7): the cube of radius π, unturned; its half-extents are π times the edge
        // (π/6)^(1/3) of the unit cube, along every axis.
        let row: Vec<&str> = lines[10].split(' ').collect();
        assert_eq!(
            &row[..10],
            &[
                "8",
                "1",
                "5.0",
                "6.000000000000001",
                "3.5",
                "3.141592653589793",
                "1.0",
                "0.0",
                "0.0",
                "0.0"
            ]
        );
        let edge = (std::f64::consts::PI / 6.0).cbrt();
        for h in &row[10..13] {
            let h: f64 = h.parse().unwrap();
            assert!((h - std::f64::consts::PI * edge).abs() < 1e-12, "{h}");
        }
        assert_eq!(row[13], "0");
        // Atom 1: shape 1 (the 2 : 1.5 : 1 box) with its quaternion, bit for bit.
        let g = p.grains.as_ref().unwrap();
        let [qw, qx, qy, qz] = g.poses[0].q;
        assert!(lines[9].contains(&format!(" {qw:?} {qx:?} {qy:?} {qz:?} ")));
        assert!(lines[9].ends_with(" 1"));
        // Read back: the equivalent spheres.
        let back = read_dump(&path).unwrap();
        assert_eq!((back.spheres, back.grains), (p.spheres, None));
    }

    fn read_text(text: &str) -> Result<Packing> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("in.dump");
        std::fs::write(&path, text).unwrap();
        read_dump(&path)
    }

    const HEAD: &str = "ITEM: TIMESTEP\n100\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp ff pp\n0 10\n0 20\n0 30\n";

    #[test]
    fn liggghts_columns_are_found_by_name_and_the_last_snapshot_is_read() {
        // A LIGGGHTS-style first snapshot with diameters and scaled centres, then a later one.
        let first = format!(
            "{HEAD}ITEM: ATOMS id type xs ys zs vx diameter\n2 1 0.5 0.5 0.5 0 2\n1 1 0.25 0.25 0.25 0 4\n"
        );
        let p = read_text(&first).unwrap();
        assert_eq!(p.box_max, [10.0, 20.0, 30.0]);
        assert_eq!(p.spheres[0].id, 1);
        assert_eq!(p.spheres[0].center, [5.0, 10.0, 15.0]);
        assert_eq!(p.spheres[1].radius, 2.0);
        let two = format!(
            "{first}{}",
            HEAD.replace("100", "200")
                .replace("ITEM: NUMBER OF ATOMS\n2", "ITEM: NUMBER OF ATOMS\n1")
                + "ITEM: ATOMS radius z y x\n1.5 4 5 6\n"
        );
        let p = read_text(&two).unwrap();
        assert_eq!(p.spheres.len(), 1);
        assert_eq!(p.spheres[0].center, [6.0, 5.0, 4.0]);
        assert_eq!((p.spheres[0].id, p.spheres[0].radius), (0, 1.5));
    }

    #[test]
    fn a_repeated_atom_id_is_refused_naming_both_lines() {
        let e = read_text(&format!(
            "{HEAD}ITEM: ATOMS id type x y z radius\n7 1 5 5 5 1\n7 1 2 2 2 1\n"
        ))
        .unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = e.to_string();
        assert!(
            e.contains("id 7") && e.contains("line 11") && e.contains("line 10"),
            "{e}"
        );
    }

    #[test]
    fn bad_dumps_name_the_file_the_line_and_the_problem() {
        let e = read_text(&format!(
            "{HEAD}ITEM: ATOMS id type x y z\n1 1 5 5 5\n2 1 6 6 6\n"
        ))
        .unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = e.to_string();
        assert!(
            e.contains("in.dump: line 9") && e.contains("no radius or diameter"),
            "{e}"
        );
        let e = read_text(&format!("{HEAD}ITEM: ATOMS x y z radius\n5 5 5 1\n")).unwrap_err();
        assert!(e.to_string().contains("ends after line"), "{e}");
        let e = read_text(&format!(
            "{HEAD}ITEM: ATOMS x y z radius\n5 5 5 1\n9.5 5 5 1\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("line 11") && e.contains("outside the box"),
            "{e}"
        );
        let e = read_text(&format!(
            "{HEAD}ITEM: ATOMS id x y z radius\n0 5 5 5 1\n1 3 3 3 1\n"
        ))
        .unwrap_err()
        .to_string();
        assert!(e.contains("line 10") && e.contains("≥ 1"), "{e}");
        let e = read_text("id,x,y,z,r\n0,1,1,1,1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("ITEM:"), "{e}");
        let e = read_text(&HEAD.replace("pp ff pp", "xy xz yz pp pp pp"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("triclinic"), "{e}");
    }
}
