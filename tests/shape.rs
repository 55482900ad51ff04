//! The `[shape]` table on the command line: bad shape keys and a shaped scene with `[hydration]` are
//! refused with exit code 2, naming the key or both tables; spheres (no table, or kind = "sphere") pack to
//! the same bytes as before.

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
