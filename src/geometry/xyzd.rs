//! Packings of Baranau's packing-generation program (`packing.xyzd` with its `packing.nfo`), read by
//! `pack.method = "file"`.
//!
//! Source: V. Baranau, PackingGeneration, README "Packing file format" and
//! `Docs/MATLAB scripts for interpreting results/ReadPackingScript.m` (repository
//! VasiliBaranov/packing-generation; Baranau et al. 2013, doi:10.1039/C3SM27374A).
//!
//! * `packing.xyzd`: binary, per particle four little-endian IEEE doubles x, y, z, d (centre and diameter),
//!   32 bytes a particle, no header. Lengths are taken as µm.
//! * `packing.nfo`: text, `N: n`, `Dimensions: Lx Ly Lz` (the box [0, L]), `Theoretical Porosity: Pt`,
//!   `Final Porosity: Pf (Tolerance: …)`. packing-generation stores the diameters it started from, not the
//!   final ones; the final diameters are d·((1 − Pf)/(1 − Pt))^(1/3), which is applied when the `.nfo` is
//!   there. Without it the box comes from the scene (`pack.box_min_um`, `pack.box_max_um`) and the
//!   diameters are used as stored.
//!
//! packing-generation's boxes are periodic; spacepack's are walled, so a sphere crossing a face by more
//! than the wall tolerance is refused like in any other packing file.

use std::path::{Path, PathBuf};

use crate::base::error::{Error, Result};
use crate::geometry::packing::{Packing, Sphere, check_box, check_sphere};

/// Bytes per particle: x, y, z, d as f64.
pub const RECORD_BYTES: usize = 32;

/// What `packing.nfo` says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Info {
    pub n: usize,
    /// Box edges Lx, Ly, Lz (the box is [0, L]).
    pub dimensions: [f64; 3],
    pub theoretical_porosity: f64,
    pub final_porosity: f64,
}

impl Info {
    /// The factor that turns the stored diameters into the final ones, ((1 − Pf)/(1 − Pt))^(1/3).
    pub fn diameter_scale(&self) -> f64 {
        ((1.0 - self.final_porosity) / (1.0 - self.theoretical_porosity)).cbrt()
    }
}

/// The `.nfo` file beside an `.xyzd` file: the same path with the extension `nfo`.
pub fn info_path_for(xyzd: &Path) -> PathBuf {
    xyzd.with_extension("nfo")
}

/// Reads `packing.nfo`.
pub fn read_info(path: &Path) -> Result<Info> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut n = None;
    let mut dimensions = None;
    let mut pt = None;
    let mut pf = None;
    for (i, line) in text.lines().enumerate() {
        let bad = |message: String| Error::InputLine {
            file: path.to_path_buf(),
            line: i as u64 + 1,
            message,
        };
        let Some((key, value)) = line.trim().split_once(':') else {
            continue;
        };
        let numbers = || -> Result<Vec<f64>> {
            value
                .split_whitespace()
                .take_while(|w| !w.starts_with('('))
                .map(|w| {
                    w.parse()
                        .map_err(|_| bad(format!("{key}: `{w}` is not a number")))
                })
                .collect()
        };
        match key.trim() {
            "N" => {
                n = Some(
                    value
                        .trim()
                        .parse()
                        .map_err(|_| bad(format!("N: `{}` is not a whole number", value.trim())))?,
                )
            }
            "Dimensions" => match numbers()?[..] {
                [x, y, z] => dimensions = Some([x, y, z]),
                _ => return Err(bad("Dimensions: expected three edges Lx Ly Lz".into())),
            },
            "Theoretical Porosity" => pt = numbers()?.first().copied(),
            "Final Porosity" => pf = numbers()?.first().copied(),
            _ => {}
        }
    }
    match (n, dimensions, pt, pf) {
        (Some(n), Some(dimensions), Some(tp), Some(fp)) if tp < 1.0 && fp < 1.0 => Ok(Info {
            n,
            dimensions,
            theoretical_porosity: tp,
            final_porosity: fp,
        }),
        _ => Err(Error::InputFile {
            file: path.to_path_buf(),
            message: "not a packing-generation packing.nfo: it needs the lines N, Dimensions, \
                      Theoretical Porosity and Final Porosity (porosities < 1)"
                .into(),
        }),
    }
}

/// Reads a packing-generation `.xyzd` file. The box and the final diameters come from the `.nfo` beside it
/// when there is one, else the box from `bounds` (the scene's `pack.box_min_um` / `pack.box_max_um`).
pub fn read_xyzd(path: &Path, bounds: Option<([f64; 3], [f64; 3])>) -> Result<Packing> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let file_error = |message: String| Error::InputFile {
        file: path.to_path_buf(),
        message,
    };
    if bytes.len() % RECORD_BYTES != 0 || bytes.is_empty() {
        return Err(file_error(format!(
            "{} bytes is not a whole, non-zero number of particles: a packing-generation .xyzd file holds \
             32 bytes per particle (x, y, z, d as little-endian doubles)",
            bytes.len()
        )));
    }
    let n = bytes.len() / RECORD_BYTES;
    let info_path = info_path_for(path);
    let (box_min, box_max, scale) = if info_path.exists() {
        let info = read_info(&info_path)?;
        if info.n != n {
            return Err(file_error(format!(
                "holds {n} particles but {} says N: {}",
                info_path.display(),
                info.n
            )));
        }
        ([0.0; 3], info.dimensions, info.diameter_scale())
    } else if let Some((lo, hi)) = bounds {
        (lo, hi, 1.0)
    } else {
        return Err(file_error(format!(
            "no box: there is no {} beside it; give pack.box_min_um and pack.box_max_um in the scene",
            info_path.display()
        )));
    };
    check_box(path, box_min, box_max)?;
    let mut spheres = Vec::with_capacity(n);
    for (i, record) in bytes.chunks_exact(RECORD_BYTES).enumerate() {
        let v: [f64; 4] = std::array::from_fn(|k| {
            f64::from_le_bytes(record[8 * k..8 * k + 8].try_into().expect("8 bytes"))
        });
        let center = [v[0], v[1], v[2]];
        let radius = 0.5 * v[3] * scale;
        check_sphere(center, radius, box_min, box_max).map_err(|m| {
            file_error(format!(
                "particle {} (bytes {}–{}): {m}",
                i + 1,
                i * RECORD_BYTES,
                (i + 1) * RECORD_BYTES - 1
            ))
        })?;
        spheres.push(Sphere {
            id: i as u64,
            center,
            radius,
        });
    }
    Ok(Packing {
        box_min,
        box_max,
        spheres,
        grains: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(rows: &[[f64; 4]]) -> Vec<u8> {
        rows.iter()
            .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()))
            .collect()
    }

    #[test]
    fn an_xyzd_with_its_nfo_gives_the_box_and_the_final_diameters() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("packing.xyzd");
        std::fs::write(&path, bytes(&[[2.0, 3.0, 4.0, 2.0], [6.0, 6.0, 6.0, 1.0]])).unwrap();
        // The layout of packing-generation's own example packing.nfo (leading spaces included).
        std::fs::write(
            dir.path().join("packing.nfo"),
            "N: 2\n Dimensions: 10 11 12\n Theoretical Porosity: 0.6\nFinal Porosity: 0.8 (Tolerance: 1.000100)\nTotal Iterations: 5",
        )
        .unwrap();
        let p = read_xyzd(&path, None).unwrap();
        assert_eq!((p.box_min, p.box_max), ([0.0; 3], [10.0, 11.0, 12.0]));
        let scale = ((1.0f64 - 0.8) / (1.0 - 0.6)).cbrt();
        assert_eq!(p.spheres[0].center, [2.0, 3.0, 4.0]);
        assert_eq!(p.spheres[0].radius, scale);
        assert_eq!((p.spheres[1].id, p.spheres[1].radius), (1, 0.5 * scale));
    }

    #[test]
    fn without_an_nfo_the_scene_box_is_used_and_diameters_are_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("other.xyzd");
        std::fs::write(&path, bytes(&[[5.0, 5.0, 5.0, 3.0]])).unwrap();
        let p = read_xyzd(&path, Some(([0.0; 3], [10.0; 3]))).unwrap();
        assert_eq!(p.spheres[0].radius, 1.5);
        let e = read_xyzd(&path, None).unwrap_err().to_string();
        assert!(e.contains("no box") && e.contains("other.nfo"), "{e}");
    }

    #[test]
    fn bad_files_say_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cut.xyzd");
        let mut b = bytes(&[[5.0, 5.0, 5.0, 3.0]]);
        b.truncate(31);
        std::fs::write(&path, &b).unwrap();
        let e = read_xyzd(&path, Some(([0.0; 3], [10.0; 3]))).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = e.to_string();
        assert!(
            e.contains("cut.xyzd") && e.contains("31 bytes") && e.contains("32 bytes"),
            "{e}"
        );
        std::fs::write(
            &path,
            bytes(&[[5.0, 5.0, 9.5, 2.0], [1.0, 1.0, 1.0, f64::NAN]]),
        )
        .unwrap();
        let e = read_xyzd(&path, Some(([0.0; 3], [10.0; 3])))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("particle 1") && e.contains("outside the box"),
            "{e}"
        );
        std::fs::write(dir.path().join("cut.nfo"), "N: 3\nDimensions: 10 10 10\n").unwrap();
        let e = read_xyzd(&path, None).unwrap_err().to_string();
        assert!(e.contains("cut.nfo") && e.contains("Final Porosity"), "{e}");
    }
}
