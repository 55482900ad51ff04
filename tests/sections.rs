//! The real binary's sections stage: `spacepack sections` on a shipped scene, a lattice packing file with
//! exact answers, and bad `[sections]` input.

use std::path::Path;

mod common;
use common::{outputs_with_threads, scene, spacepack, stderr};

fn manifest(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap()
}

const PROFILE_HEADER: &str = "distance_um,planes,particle_sections,area_fraction,perimeter_density,\
surface_density,mean_free_path_um,bond_capacity,area_fraction_norm,perimeter_density_norm,\
surface_density_norm,mean_free_path_um_norm,bond_capacity_norm,slab_from_um,slab_to_um,\
slab_volume_fraction,slab_surface_density,slab_mean_free_path_um,slab_volume_fraction_norm,\
slab_surface_density_norm,slab_mean_free_path_um_norm,surface_density_ratio,points,point_fraction,\
line_length_um,intercepts,intercept_density,lineal_fraction,mean_free_path_sampled_um";

#[test]
fn sections_writes_profiles_the_itz_table_plots_and_images() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("qs");
    let o = spacepack(&[
        "-q",
        "sections",
        "scenes/quickstart.toml",
        "--out",
        &out.display().to_string(),
        "--set",
        "mix.particles=500",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let profile = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    let mut lines = profile.lines();
    assert_eq!(lines.next(), Some(PROFILE_HEADER));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let m = manifest(&out);
    assert_eq!(m["status"], "ok");
    let sections = &m["results"]["sections"];
    assert_eq!(rows.len() as u64, sections["rows"].as_u64().unwrap());
    assert!(
        rows.iter()
            .all(|r| r.len() == PROFILE_HEADER.split(',').count())
    );
    // Distances step by the spacing from spacing/2; the first row is next to the wall.
    assert_eq!(rows[0][0], "0.25");
    assert_eq!(rows[1][0], "0.75");
    let fractions = std::fs::read_to_string(out.join("profile_fractions.csv")).unwrap();
    assert!(fractions.starts_with(
        "distance_um,d_from_um,d_to_um,particle_sections,area_fraction,area_fraction_norm,slab_volume_fraction\n0.25,1.9,4,"
    ));
    assert_eq!(fractions.lines().count(), 1 + 5 * rows.len());
    let itz = std::fs::read_to_string(out.join("itz_thickness.csv")).unwrap();
    assert!(itz.starts_with(
        "quantity,thickness_um,tolerance,smoothing_um,bulk_value,status,bulk_from_um,thickness_lower_bound_um\narea_fraction,"
    ));
    // A profile that did not settle is censored at the start of the bulk region.
    let bulk_from = sections["bulk_from_um"].as_f64().unwrap();
    for row in itz.lines().skip(1) {
        let cells: Vec<&str> = row.split(',').collect();
        let bound: f64 = cells[7].parse().unwrap();
        assert_eq!(cells[6].parse::<f64>().unwrap(), bulk_from);
        match cells[1].parse::<f64>() {
            Ok(t) => assert_eq!((t, cells[5]), (bound, "settled")),
            Err(_) => assert_eq!(
                (bound, cells[5]),
                (bulk_from, "not settled before the bulk region")
            ),
        }
    }
    assert!(itz.contains("\nsize_grading,") && itz.contains(",0.05,5,"));
    for text in [&profile, &fractions, &itz] {
        let lower = text.to_lowercase();
        assert!(
            !lower.contains("nan") && !lower.contains("inf"),
            "non-finite cell"
        );
    }
    for name in [
        "profile_volume_fraction",
        "profile_mean_free_path",
        "profile_bond_capacity",
        "profile_surface_density",
        "profile_fractions",
        "profile_normalised",
    ] {
        assert!(
            out.join(format!("{name}.png")).exists() && out.join(format!("{name}.svg")).exists(),
            "{name}"
        );
    }
    for name in [
        "section_2um.png",
        "section_30um.png",
        "thin_section_2um.png",
        "thin_section_30um.png",
    ] {
        let img = image::open(out.join(name)).unwrap();
        assert!(img.width() > 1000 && img.height() > 1000, "{name}");
    }
    // Only the packing and sections stages ran.
    let stages: Vec<&String> = m["results"].as_object().unwrap().keys().collect();
    assert_eq!(stages, ["pack", "sections"]);
}

#[test]
fn each_peak_is_the_largest_normalised_section_value_short_of_the_bulk() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("qs");
    let o = spacepack(&[
        "-q",
        "sections",
        "scenes/quickstart.toml",
        "--out",
        &out.display().to_string(),
        "--set",
        "mix.particles=500",
        "--set",
        "sections.peak_smoothing_um=0",
        "--set",
        "sections.image_at_um=[]",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bulk_from = manifest(&out)["results"]["sections"]["bulk_from_um"]
        .as_f64()
        .unwrap();
    let profile = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    let header: Vec<&str> = PROFILE_HEADER.split(',').collect();
    let rows: Vec<Vec<&str>> = profile
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let peaks = std::fs::read_to_string(out.join("itz_peaks.csv")).unwrap();
    let mut lines = peaks.lines();
    assert_eq!(
        lines.next(),
        Some("quantity,smoothing_um,peak_distance_um,peak_norm,bulk_excursion,above_bulk_noise")
    );
    let mut seen = vec![];
    for line in lines.filter(|l| !l.starts_with("fraction_")) {
        let c: Vec<&str> = line.split(',').collect();
        let col = header
            .iter()
            .position(|h| *h == format!("{}_norm", c[0]))
            .unwrap();
        // The first row short of the bulk where the normalised column is largest.
        let best = rows
            .iter()
            .filter(|r| r[0].parse::<f64>().unwrap() < bulk_from)
            .filter_map(|r| Some((r[0], r[col].parse::<f64>().ok()?)))
            .fold(None, |b: Option<(&str, f64)>, (d, v)| match b {
                Some((_, bv)) if bv >= v => b,
                _ => Some((d, v)),
            })
            .unwrap();
        assert_eq!(c[1], "0");
        assert_eq!((c[2], c[3].parse::<f64>().unwrap()), best, "{line}");
        // The bulk's own scatter: the largest |v − 1| of the bulk rows; the peak is called above it only
        // when it rises higher.
        let excursion = rows
            .iter()
            .filter(|r| r[0].parse::<f64>().unwrap() >= bulk_from)
            .filter_map(|r| r[col].parse::<f64>().ok())
            .map(|v| (v - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(
            (c[4].parse::<f64>().unwrap() - excursion).abs() < 1e-9,
            "{line}"
        );
        let above = if best.1 - 1.0 > excursion { "1" } else { "0" };
        assert_eq!(c[5], above, "{line}");
        seen.push(c[0]);
    }
    assert_eq!(
        seen,
        [
            "area_fraction",
            "surface_density",
            "bond_capacity",
            "slab_volume_fraction",
            "slab_surface_density"
        ]
    );
    // One row per size fraction after them.
    assert_eq!(
        peaks.lines().filter(|l| l.starts_with("fraction_")).count(),
        5
    );
}

#[test]
fn a_simple_cubic_lattice_file_gives_the_exact_densities() {
    // R = 1 at spacing 3, four cells a side: V_V = 4π/81, S_V = 4π/27, λ = 7.26103.
    let dir = tempfile::tempdir().unwrap();
    let mut csv = String::from("x,y,z,r\n");
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                let c = |n: i32| 1.5 + 3.0 * f64::from(n);
                csv.push_str(&format!("{},{},{},1\n", c(i), c(j), c(k)));
            }
        }
    }
    std::fs::write(dir.path().join("lattice.csv"), csv).unwrap();
    let scene = dir.path().join("lattice.toml");
    std::fs::write(
        &scene,
        "name = \"lattice\"\nseed = 1\n[cement]\npsd = \"mono\"\nd_um = 2.0\n[pack]\nmethod = \"file\"\n\
         file = \"lattice.csv\"\nbox_min_um = [0, 0, 0]\nbox_max_um = [12, 12, 12]\n[sections]\naxis = \"z\"\n\
         spacing_um = 0.05\nside_margin_um = 0\nbulk_from_um = 0\nimage_at_um = [1.5]\nimage_px = 200\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = spacepack(&[
        "-q",
        "run",
        &scene.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let b = &manifest(&out)["results"]["sections"]["bulk"];
    let get = |k: &str| b[k].as_f64().unwrap();
    let pi = std::f64::consts::PI;
    assert!((get("slab_volume_fraction") - 4.0 * pi / 81.0).abs() < 1e-12);
    assert!((get("slab_surface_density") - 4.0 * pi / 27.0).abs() < 1e-12);
    assert!((get("slab_mean_free_path_um") - 7.26103).abs() < 1e-5);
    assert!((get("area_fraction") / 0.155140 - 1.0).abs() < 1e-3);
    assert!((get("mean_free_path_um") / 7.26103 - 1.0).abs() < 3e-3);
    let img = image::open(out.join("section_1.5um.png")).unwrap();
    assert!(img.width() > 200);
}

#[test]
fn bad_sections_input_names_the_key_and_exits_2() {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/quickstart.toml"),
    )
    .unwrap();
    let cases = [
        (
            base.replace("[sections]", "[sections]\nspacing_um = -1"),
            "sections.spacing_um",
        ),
        (
            base.replace("[sections]", "[sections]\nspacing = 0.5"),
            "unknown key sections.spacing: did you mean sections.spacing_um?",
        ),
        (
            base.replace("[sections]", "[sections]\nside_margin_um = 500"),
            "sections.side_margin_um",
        ),
        (
            base.replace("[sections]", "[sections]\naxis = \"w\""),
            "axis",
        ),
        (
            base.replace(
                "fractions_um = [1.9, 4, 8, 16, 32, 50]",
                "fractions_um = [4, 2]",
            ),
            "sections.fractions_um",
        ),
    ];
    for (text, needle) in cases {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.toml");
        std::fs::write(&path, &text).unwrap();
        let o = spacepack(&[
            "-q",
            "sections",
            &path.display().to_string(),
            "--out",
            &dir.path().join("out").display().to_string(),
            "--set",
            "mix.particles=200",
        ]);
        assert_eq!(o.status.code(), Some(2), "{needle}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{needle}: {}", stderr(&o));
    }
}

#[test]
fn profiles_do_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "sections",
        "scenes/quickstart.toml",
        "--set",
        "mix.particles=300",
        "--set",
        "sections.image_at_um=[]",
    ];
    let files = ["profile.csv", "profile_fractions.csv", "itz_thickness.csv"];
    let run = |t: &str| outputs_with_threads(dir.path(), t, &args, &files);
    assert_eq!(run("1"), run("2"));
    // With no image distances asked for, no section image is drawn.
    assert!(!dir.path().join("1").join("section_2um.png").exists());
}

#[test]
fn sections_without_a_table_run_with_the_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let o = spacepack(&[
        "-q",
        "sections",
        "scenes/rsa-mono.toml",
        "--out",
        &out.display().to_string(),
        "--set",
        "mix.particles=200",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let resolved = std::fs::read_to_string(out.join("scene.toml")).unwrap();
    assert!(resolved.contains("[sections]"), "{resolved}");
    assert!(out.join("profile.csv").exists());
}

/// The bulk of PCC at w/c 0.2 (10,000 particles, sections every 0.25 µm) is a bulk with the affine remap;
/// the walls alone sweep the fines out of the centre, and the inner half's S_V falls by more than the
/// tolerance, beyond one standard error. In this box (the walls 2 d_max apart, each half of the bulk
/// 1.7 correlation lengths wide for S_V and 1.1 for V_V) that is short of the two standard errors that
/// flag a bulk: a box this small cannot tell (the guide, "Is the bulk a bulk?"). Two 10,000-particle
/// compactions: 34 s in a release build, since the remap became a velocity field.
#[test]
fn the_walls_alone_leave_a_gradient_that_the_remap_does_not() {
    let dir = tempfile::tempdir().unwrap();
    for affine in ["true", "false"] {
        let out = dir.path().join(affine);
        let o = spacepack(&[
            "-q",
            "sections",
            &scene("pcc-wc020.toml"),
            "--out",
            out.to_str().unwrap(),
            "--set",
            &format!("pack.affine={affine}"),
            "--set",
            "sections.spacing_um=0.25",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .unwrap();
        let h = &m["results"]["sections"]["bulk_homogeneity"];
        assert_eq!(h["verdict"], "homogeneous", "affine = {affine}: {h}");
        assert!(!stderr(&o).contains("not homogeneous"));
        let sv = &h["quantities"][1];
        assert_eq!(sv["quantity"], "surface_density");
        let rel = sv["relative_difference"].as_f64().unwrap();
        let diff = sv["inner"].as_f64().unwrap() - sv["outer"].as_f64().unwrap();
        let se = sv["standard_error"].as_f64().unwrap();
        if affine == "false" {
            assert!(rel < -0.05 && diff.abs() > se, "{h}");
        }
    }
}
