//! The `[shape]` table on the command line: bad shape keys and a shaped scene with `[hydration]` are
//! refused with exit code 2, naming the key or both tables; spheres (no table, or kind = "sphere") pack to
//! the same bytes as before; convex grains pack by compaction and RSA into a packing.csv with the shape
//! columns and a shapes.json that `method = "file"` reads back to the same bytes, the sections stage cuts
//! them exactly (the same bytes on any thread count), the configuration stage measures their surface gaps
//! and orientations and the export stage voxelises them; the methods and stages that cannot take them
//! refuse them by name.

mod common;
use common::{outputs_with_threads, scene, spacepack, stderr};

#[test]
fn a_shaped_scene_with_hydration_is_refused_naming_both_tables() {
    let s = scene("shape-cement-tiny.toml");
    // `hydrate` adds a [hydration] table of defaults; `run` and `pack` are given one.
    let with_table = ["--set", "hydration.end_h=10"];
    for (command, set) in [
        ("hydrate", &[][..]),
        ("run", &with_table[..]),
        ("pack", &with_table[..]),
    ] {
        let mut args = vec!["-q", command, s.as_str()];
        args.extend_from_slice(set);
        let o = spacepack(&args);
        assert_eq!(o.status.code(), Some(2), "{command}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(
            err.contains("[hydration]") && err.contains("[shape]") && err.contains("sphere"),
            "{command}: {err}"
        );
    }
    // Spheres hydrate: the same scene with kind = "sphere" loads (psd reads the scene and stops).
    let o = spacepack(&[
        "-q",
        "psd",
        &s,
        "--set",
        "shape.kind=\"sphere\"",
        "--set",
        with_table[1],
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn bad_shape_keys_exit_2_naming_the_key() {
    let s = scene("rsa-mono.toml");
    for (set, key) in [
        ("shape.vertices=3", "shape.vertices"),
        ("shape.flatness_spread=-0.5", "shape.flatness_spread"),
        ("shape.axes=[1, 1, 1]", "shape.axes"),
        ("shape.vertice=12", "did you mean shape.vertices"),
    ] {
        let o = spacepack(&[
            "-q",
            "psd",
            &s,
            "--set",
            "shape.kind=\"cement\"",
            "--set",
            set,
        ]);
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        assert!(stderr(&o).contains(key), "{set}: {}", stderr(&o));
    }
    let o = spacepack(&["-q", "psd", &s, "--set", "shape.kind=\"cube\""]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("shape.kind"), "{}", stderr(&o));
}

#[test]
fn spheres_pack_to_the_same_bytes_with_or_without_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene("rsa-mono.toml");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let out_s = out.display().to_string();
        let mut args = vec![
            "-q",
            "pack",
            &s,
            "--set",
            "mix.particles=200",
            "--out",
            &out_s,
        ];
        args.extend_from_slice(extra);
        let o = spacepack(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    let plain = run("plain", &[]);
    let sphere = run("sphere", &["--set", "shape.kind=\"sphere\""]);
    let bytes = |d: &std::path::Path| std::fs::read(d.join("packing.csv")).unwrap();
    assert_eq!(bytes(&plain), bytes(&sphere));
    let toml = std::fs::read_to_string(plain.join("scene.toml")).unwrap();
    assert!(!toml.contains("[shape]"), "{toml}");
}

#[test]
fn grains_pack_write_their_shapes_and_read_back_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene("shape-cement-tiny.toml");
    let run = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let out_s = out.display().to_string();
        let mut args = vec!["-q", "pack", &s, "--out", &out_s];
        args.extend_from_slice(extra);
        let o = spacepack(&args);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        out
    };
    for (name, extra) in [
        ("compaction", &[][..]),
        (
            "rsa",
            &[
                "--set",
                "pack.method=\"rsa\"",
                "--set",
                "mix.water_cement=2.0",
            ][..],
        ),
    ] {
        let out = run(name, extra);
        let csv = std::fs::read_to_string(out.join("packing.csv")).unwrap();
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("id,x,y,z,r,shape,qw,qx,qy,qz"), "{name}");
        assert_eq!(lines.count(), 60, "{name}");
        let shapes: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("shapes.json")).unwrap()).unwrap();
        // The library's 64 cement grains (the default library_size), each a closed hull.
        assert_eq!(shapes["shapes"].as_array().unwrap().len(), 64, "{name}");
        let meta: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("packing.json")).unwrap()).unwrap();
        assert!(
            meta["max_overlap_rel"].as_f64().unwrap() <= 0.01,
            "{name}: {meta}"
        );
    }
    // The file method reads the grains back (their shapes from shapes.json) and writes the same bytes.
    let first = dir.path().join("compaction");
    let file = first.join("packing.csv").display().to_string();
    let again = dir.path().join("again");
    let again_s = again.display().to_string();
    let file_scene = dir.path().join("file.toml");
    std::fs::write(
        &file_scene,
        format!(
            "name = \"grains\"\nseed = 3\n[cement]\npsd = \"mono\"\nd_um = 10.0\n[pack]\nmethod = \"file\"\nfile = \"{file}\"\n"
        ),
    )
    .unwrap();
    let o = spacepack(&[
        "-q",
        "pack",
        &file_scene.display().to_string(),
        "--out",
        &again_s,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["packing.csv", "shapes.json"] {
        assert_eq!(
            std::fs::read(first.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn methods_and_stages_that_cannot_take_grains_refuse_them_by_name() {
    let s = scene("shape-cement-tiny.toml");
    for (set, names) in [
        (
            &["--set", "pack.engine=\"lammps\""][..],
            ["shape", "lammps"],
        ),
        (
            &[
                "--set",
                "pack.method=\"file\"",
                "--set",
                "pack.file=\"x.csv\"",
            ][..],
            ["shape", "file"],
        ),
        (
            &[
                "--set",
                "sections.spacing_um=1.0",
                "--set",
                "interface.shape=\"sphere\"",
                "--set",
                "interface.radius_um=20.0",
            ][..],
            ["interface.shape", "[shape]"],
        ),
    ] {
        let mut args = vec!["-q", "run", s.as_str()];
        args.extend_from_slice(set);
        let o = spacepack(&args);
        assert_eq!(o.status.code(), Some(2), "{set:?}: {}", stderr(&o));
        for n in names {
            assert!(stderr(&o).contains(n), "{set:?}: {}", stderr(&o));
        }
    }
}

#[test]
fn a_grain_target_the_sphere_jamming_estimate_refuses_is_tried() {
    // φ = 0.70 is refused for equal spheres (φ_J ≈ 0.64 + 0.03); near-spherical ellipsoids jam denser
    // (0.735, Donev et al. 2004), so for grains the compaction runs, and fails at its jam (exit 1) in a box
    // this small, naming φ.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scene("shape-cement-tiny.toml"))
        .unwrap()
        .replace("water_cement = 0.5", "volume_fraction = 0.70")
        .replace(
            "\nkind = \"cement\"\n",
            "\nkind = \"ellipsoid\"\naxes = [1.25, 1.0, 0.8]\n",
        );
    let grains = dir.path().join("grains.toml");
    std::fs::write(&grains, &text).unwrap();
    let spheres = dir.path().join("spheres.toml");
    std::fs::write(
        &spheres,
        text.replace(
            "kind = \"ellipsoid\"\naxes = [1.25, 1.0, 0.8]",
            "kind = \"sphere\"",
        ),
    )
    .unwrap();
    let out = dir.path().join("out").display().to_string();
    let o = spacepack(&["-q", "pack", &spheres.display().to_string(), "--out", &out]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("mix.volume_fraction"), "{}", stderr(&o));
    let o = spacepack(&["-q", "pack", &grains.display().to_string(), "--out", &out]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    // Jammed before the target, or at it with the walls held (both name φ).
    let e = stderr(&o);
    assert!(
        e.contains("jammed at φ") || e.contains("jammed at the target φ"),
        "{e}"
    );
}

/// The named column of a CSV file's text.
fn column(text: &str, name: &str) -> Vec<f64> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("{name}"));
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn grains_are_sectioned_exactly_whatever_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene("shape-cement-tiny.toml");
    let args = [
        "sections",
        s.as_str(),
        "--set",
        "sections.spacing_um=1.0",
        "--set",
        "sections.side_margin_um=0.0",
        "--set",
        "sections.image_px=200",
    ];
    let files = [
        "profile.csv",
        "profile_fractions.csv",
        "section_10um.png",
        "thin_section_10um.png",
    ];
    let one = common::outputs_with_threads(dir.path(), "1", &args, &files);
    let two = common::outputs_with_threads(dir.path(), "2", &args, &files);
    assert!(one == two, "the sections differ between 1 and 2 threads");
    let out = dir.path().join("1");
    let profile = String::from_utf8(one[0].clone()).unwrap();
    // The slabs tile the box (folded: each row's slab on both sides, 2·W·(to − from) in all): their solid
    // volumes sum to the grains' volume, (4/3)πr³ each, less the slivers of vertices that the packer lets
    // reach past a wall (4e-8 of the volume here).
    let text = std::fs::read_to_string(out.join("packing.json")).unwrap();
    let meta: serde_json::Value = serde_json::from_str(&text).unwrap();
    let b = |k: &str, i: usize| meta[k][i].as_f64().unwrap();
    let window = (b("box_max", 1) - b("box_min", 1)) * (b("box_max", 2) - b("box_min", 2));
    let (vv, from, to) = (
        column(&profile, "slab_volume_fraction"),
        column(&profile, "slab_from_um"),
        column(&profile, "slab_to_um"),
    );
    let solid: f64 = (0..vv.len())
        .map(|k| vv[k] * 2.0 * window * (to[k] - from[k]))
        .sum();
    let packing = std::fs::read_to_string(out.join("packing.csv")).unwrap();
    let grains: f64 = column(&packing, "r")
        .iter()
        .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
        .sum();
    assert!(
        solid <= grains * (1.0 + 1e-9) && solid > grains * (1.0 - 1e-6),
        "slabs {solid} µm³, grains {grains} µm³"
    );
    // Sections cut polygons: the area fraction is a fraction, near the slab's V_V in the bulk, and the
    // surface density beside the slab's exact one gives the ratio column.
    let aa = column(&profile, "area_fraction");
    assert!(aa.iter().all(|a| (0.0..1.0).contains(a)), "{aa:?}");
    let ratio = column(&profile, "surface_density_ratio");
    assert!(
        ratio
            .iter()
            .skip(3)
            .all(|r| r.is_finite() && *r > 0.3 && *r < 2.0),
        "{ratio:?}"
    );
    // One size fraction (mono 10 µm): its slab V_V is the whole slab V_V.
    let fractions = String::from_utf8(one[1].clone()).unwrap();
    let fv = column(&fractions, "slab_volume_fraction");
    assert!(
        fv.iter()
            .zip(&vv)
            .all(|(a, b)| (a - b).abs() <= 1e-12 * b.max(1e-300))
    );
}

#[test]
fn grains_measure_their_configuration_and_orientation_and_export_exact_voxels() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene("shape-cement-tiny.toml");
    let args = [
        "run",
        s.as_str(),
        "--set",
        "configuration.profile_bin_um=5.0",
        "--set",
        "export.vcctl_voxel_um=0.5",
    ];
    let files = [
        "orientation_profile.csv",
        "nearest_neighbour.csv",
        "pair_correlation.csv",
        "contacts.csv",
        "packing.img",
    ];
    // The same bytes whatever the thread count.
    let one = outputs_with_threads(dir.path(), "1", &args, &files);
    let two = outputs_with_threads(dir.path(), "2", &args, &files);
    for ((a, b), f) in one.iter().zip(&two).zip(files) {
        assert!(a == b, "{f} differs between --threads 1 and 2");
    }
    let out = dir.path().join("1");
    let text = String::from_utf8(one[0].clone()).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("distance_um,p2,count"));
    let mut grains = 0;
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let count: usize = cells[2].parse().unwrap();
        grains += count;
        if count > 0 {
            let p2: f64 = cells[1].parse().unwrap();
            assert!((-0.5..=1.0).contains(&p2), "{line}");
        }
    }
    assert_eq!(grains, 60);
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let c = &manifest["results"]["configuration"];
    assert_eq!(c["orientation_p2"]["all"]["count"], 60, "{c}");
    for part in ["first_layer", "bulk"] {
        assert!(c["orientation_p2"][part]["p2"].is_f64(), "{part}: {c}");
    }
    // The packing's overlaps are at most max_overlap_rel of r = 5 µm: no surface gap below that.
    let packing: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("packing.json")).unwrap()).unwrap();
    let overlap = packing["max_overlap_rel"].as_f64().unwrap();
    let q10 = c["nearest_neighbour_gap_um"]["q10"].as_f64().unwrap();
    assert!(q10 >= -5.0 * overlap - 1e-6, "q10 {q10}, overlap {overlap}");
    assert!(c["contacts"].as_u64().unwrap() > 0, "{c}");
    // The voxels of the grains: their solid fraction close to the exact φ at 0.5 µm.
    let v = &manifest["results"]["export"]["vcctl"];
    let (f, phi) = (
        v["voxel_solid_fraction"].as_f64().unwrap(),
        v["volume_fraction"].as_f64().unwrap(),
    );
    assert!((f - phi).abs() < 0.01 * phi, "{f} against {phi}");
    // `spacepack export` on the finished run reads the grains back and writes the same image.
    let again = dir.path().join("again");
    let o = spacepack(&[
        "-q",
        "export",
        &out.display().to_string(),
        "--format",
        "vcctl",
        "--vcctl-voxel-um",
        "0.5",
        "--out",
        &again.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::read(again.join("packing.img")).unwrap() == one[4]);
    // Spheres write no orientation profile.
    let spheres = dir.path().join("spheres");
    let o = spacepack(&[
        "-q",
        "run",
        &s,
        "--set",
        "shape.kind=\"sphere\"",
        "--set",
        "configuration.profile_bin_um=5.0",
        "--out",
        &spheres.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(spheres.join("configuration_profile.csv").is_file());
    assert!(!spheres.join("orientation_profile.csv").exists());
}

#[test]
fn a_hundred_ellipsoids_jam_denser_than_a_hundred_spheres() {
    // The validation scenes (the guide, "Validation") at 100 particles: frictionless equal ellipsoids
    // 1.25 : 1 : 0.8 jam denser than equal spheres by the same protocol (Donev et al. 2004: 0.735 against
    // 0.64 in the bulk). In these small walled boxes, measured in a release build over seeds 1–3: spheres
    // 0.521 ± 0.004, ellipsoids 0.590 ± 0.002 (the box's φ). Ellipsoids that could not turn, or a jam
    // declared early, would lose the gap; the packing's own checks (every pair and wall within
    // max_overlap by parry) must pass.
    let dir = tempfile::tempdir().unwrap();
    let jam = |shape: &str| {
        let out = dir.path().join(shape);
        let o = spacepack(&[
            "-q",
            "pack",
            &scene(&format!("validation-jam-{shape}.toml")),
            "--set",
            "mix.particles=100",
            "--set",
            "seed=2",
            "--out",
            &out.display().to_string(),
        ]);
        assert!(o.status.success(), "{shape}: {}", stderr(&o));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .unwrap();
        let pack = &m["results"]["pack"];
        let worst = pack["diagnostics"]["max_overlap_rel"].as_f64().unwrap();
        assert!(worst <= 0.01 + 1e-4, "{shape}: overlap {worst}");
        pack["jamming"]["phi_j"].as_f64().unwrap()
    };
    let (spheres, ellipsoids) = (jam("spheres"), jam("ellipsoids"));
    assert!(
        ellipsoids > spheres + 0.03,
        "ellipsoids φ_J {ellipsoids}, spheres {spheres}"
    );
}
