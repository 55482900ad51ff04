//! The `[shape]` table on the command line: bad shape keys and a shaped scene with `[hydration]` are
//! refused with exit code 2, naming the key or both tables; spheres (no table, or kind = "sphere") pack to
//! the same bytes as before; convex grains pack by compaction and RSA into a packing.csv with the shape
//! columns and a shapes.json that `method = "file"` reads back to the same bytes, and the methods and stages
//! that cannot take them refuse them by name.

mod common;
use common::{scene, spacepack, stderr};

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
            &["--set", "sections.spacing_um=1.0"][..],
            ["[sections]", "[shape]"],
        ),
        (
            &["--set", "configuration.r_bins=50"][..],
            ["[configuration]", "[shape]"],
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
