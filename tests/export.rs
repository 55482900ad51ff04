//! The real binary on `scenes/export-small.toml`: the `[export]` stage's LAMMPS dump and VCCTL images,
//! `spacepack export` on a finished run, imports of dumps and packing-generation files through
//! `method = "file"`, and their errors.

use std::path::{Path, PathBuf};

mod common;
use common::{outputs_with_threads, scene, spacepack, stderr};

fn run(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let out_s = out.display().to_string();
    let mut all = vec!["-q"];
    all.extend_from_slice(args);
    all.extend(["--out", &out_s]);
    let o = spacepack(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn a_run_writes_the_dump_and_the_vcctl_images_by_their_rules() {
    let dir = tempfile::tempdir().unwrap();
    let out = run(dir.path(), "run", &["run", &scene("export-small.toml")]);
    let csv = read(&out.join("packing.csv"));
    let n = csv.lines().count() - 1;
    assert_eq!(n, 300);
    // The dump: the four items, N rows, ids from 1, types 1 (4 µm) and 2 (8 µm).
    let dump = read(&out.join("packing.dump"));
    let lines: Vec<&str> = dump.lines().collect();
    assert_eq!(
        &lines[..5],
        &[
            "ITEM: TIMESTEP",
            "0",
            "ITEM: NUMBER OF ATOMS",
            "300",
            "ITEM: BOX BOUNDS ff ff ff"
        ]
    );
    assert_eq!(lines[8], "ITEM: ATOMS id type x y z radius");
    assert_eq!(lines.len(), 9 + n);
    for (row, atom) in csv.lines().skip(1).zip(&lines[9..]) {
        let c: Vec<&str> = row.split(',').collect();
        let a: Vec<&str> = atom.split(' ').collect();
        assert_eq!(
            a[0].parse::<u64>().unwrap(),
            c[0].parse::<u64>().unwrap() + 1
        );
        assert_eq!(&a[2..], &c[1..]);
        assert_eq!(a[1], if c[4] == "2.0" { "1" } else { "2" }, "{atom}");
    }
    // The images: five header lines, one voxel a line, the aggregate layer after x = max.
    let manifest: serde_json::Value =
        serde_json::from_str(&read(&out.join("manifest.json"))).unwrap();
    let v = &manifest["results"]["export"]["vcctl"];
    let size: Vec<usize> = v["voxels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect();
    let img = read(&out.join("packing.img"));
    let header = format!(
        "Version: 7.0\nX_Size: {}\nY_Size: {}\nZ_Size: {}\nImage_Resolution: 1.00\n",
        size[0], size[1], size[2]
    );
    assert!(img.starts_with(&header), "{}", &img[..100]);
    let voxels: Vec<u32> = img.lines().skip(5).map(|l| l.parse().unwrap()).collect();
    assert_eq!(voxels.len(), size.iter().product::<usize>());
    let layer = size[1] * size[2];
    assert!(voxels[voxels.len() - layer..].iter().all(|&p| p == 13));
    assert!(
        voxels[..voxels.len() - layer]
            .iter()
            .all(|&p| p == 0 || p == 1)
    );
    let pimg = read(&out.join("packing.pimg"));
    assert!(pimg.starts_with(&header));
    let ids: Vec<usize> = pimg.lines().skip(5).map(|l| l.parse().unwrap()).collect();
    assert_eq!(ids.len(), voxels.len());
    assert!(ids.iter().zip(&voxels).all(|(&i, &p)| (i > 0) == (p == 1)));
    assert_eq!(*ids.iter().max().unwrap(), n);
    // The voxel solid fraction against the exact φ.
    let (f, phi) = (
        v["voxel_solid_fraction"].as_f64().unwrap(),
        v["volume_fraction"].as_f64().unwrap(),
    );
    assert!(
        (phi - 0.3).abs() < 1e-9 && (f - phi).abs() < 0.01,
        "{f} {phi}"
    );
}

#[test]
fn the_exports_have_the_same_bytes_for_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let files = ["packing.dump", "packing.img", "packing.pimg"];
    let args = ["run", &scene("export-small.toml")];
    let one = outputs_with_threads(dir.path(), "1", &args, &files);
    let two = outputs_with_threads(dir.path(), "2", &args, &files);
    assert!(one == two);
}

#[test]
fn export_on_a_finished_run_gives_the_stages_files() {
    let dir = tempfile::tempdir().unwrap();
    let first = run(dir.path(), "run", &["run", &scene("export-small.toml")]);
    let later = dir.path().join("later");
    let o = spacepack(&[
        "-q",
        "export",
        &first.display().to_string(),
        "--format",
        "lammps-dump",
        "--format",
        "vcctl",
        "--fractions-um",
        "3,6,9",
        "--out",
        &later.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["vcctl"]["voxels"][0], 40);
    for f in ["packing.dump", "packing.img", "packing.pimg"] {
        assert!(
            std::fs::read(first.join(f)).unwrap() == std::fs::read(later.join(f)).unwrap(),
            "{f}"
        );
    }
    // Without --out it writes into the run folder; --format picks the formats.
    let bare = dir.path().join("bare");
    std::fs::create_dir(&bare).unwrap();
    for f in ["packing.csv", "packing.json"] {
        std::fs::copy(first.join(f), bare.join(f)).unwrap();
    }
    let o = spacepack(&[
        "-q",
        "export",
        &bare.display().to_string(),
        "--format",
        "vcctl",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(bare.join("packing.img").exists() && !bare.join("packing.dump").exists());
    // Into a finished run's own folder, the files join its manifest; a run without [export] gets them too.
    let plain = run(dir.path(), "plain", &["pack", &scene("rsa-mono.toml")]);
    let listed = |m: &serde_json::Value| -> Vec<String> {
        m["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_str().unwrap().to_string())
            .collect()
    };
    let before: serde_json::Value =
        serde_json::from_str(&read(&plain.join("manifest.json"))).unwrap();
    assert!(!listed(&before).contains(&"packing.dump".to_string()));
    let o = spacepack(&[
        "-q",
        "export",
        &plain.display().to_string(),
        "--format",
        "lammps-dump",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let after: serde_json::Value =
        serde_json::from_str(&read(&plain.join("manifest.json"))).unwrap();
    let mut expected = listed(&before);
    expected.push("packing.dump".into());
    expected.sort();
    assert_eq!(listed(&after), expected);
    let spheres = read(&plain.join("packing.csv")).lines().count() - 1;
    assert_eq!(after["results"]["export"]["lammps_dump"]["atoms"], spheres);
    assert_eq!(after["results"]["pack"], before["results"]["pack"]);
}

#[test]
fn a_dump_read_back_through_method_file_keeps_every_sphere() {
    let dir = tempfile::tempdir().unwrap();
    let first = run(dir.path(), "first", &["run", &scene("export-small.toml")]);
    let reload = dir.path().join("reload.toml");
    std::fs::write(
        &reload,
        "name = \"reload\"\nseed = 5\n[cement]\npsd = \"fractions\"\nd_um = [4.0, 8.0]\nmass_fraction = [0.5, 0.5]\n\
         [pack]\nmethod = \"file\"\nfile = \"first/packing.dump\"\n\
         [export]\nformats = [\"lammps-dump\"]\nfractions_um = [3.0, 6.0, 9.0]\n",
    )
    .unwrap();
    let second = run(
        dir.path(),
        "second",
        &["run", &reload.display().to_string()],
    );
    for f in ["packing.dump", "packing.csv"] {
        assert!(
            std::fs::read(first.join(f)).unwrap() == std::fs::read(second.join(f)).unwrap(),
            "{f}"
        );
    }
    let resolved = read(&second.join("scene.toml"));
    assert!(resolved.contains("format = \"lammps-dump\""), "{resolved}");
}

#[test]
fn a_packing_generation_file_is_read_with_its_nfo() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("gen");
    std::fs::create_dir(&folder).unwrap();
    // Two spheres of stored diameter 4 in a 20 µm box; Pt = Pf: the diameters are final.
    let bytes: Vec<u8> = [[5.0f64, 5.0, 5.0, 4.0], [12.0, 13.0, 14.0, 4.0]]
        .iter()
        .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()))
        .collect();
    std::fs::write(folder.join("packing.xyzd"), bytes).unwrap();
    std::fs::write(
        folder.join("packing.nfo"),
        "N: 2\n Dimensions: 20 20 20\n Theoretical Porosity: 0.99\nFinal Porosity: 0.99 (Tolerance: 1.000100)\n",
    )
    .unwrap();
    let s = dir.path().join("gen.toml");
    std::fs::write(
        &s,
        "name = \"gen\"\n[cement]\npsd = \"mono\"\nd_um = 4.0\n[pack]\nmethod = \"file\"\nfile = \"gen/packing.xyzd\"\n",
    )
    .unwrap();
    let out = run(dir.path(), "out", &["pack", &s.display().to_string()]);
    assert_eq!(
        read(&out.join("packing.csv")),
        "id,x,y,z,r\n0,5.0,5.0,5.0,2.0\n1,12.0,13.0,14.0,2.0\n"
    );
    let meta: serde_json::Value = serde_json::from_str(&read(&out.join("packing.json"))).unwrap();
    assert_eq!(meta["box_max"], serde_json::json!([20.0, 20.0, 20.0]));
    // The same file in millimetres.
    let mm = run(
        dir.path(),
        "mm",
        &[
            "pack",
            &s.display().to_string(),
            "--set",
            "pack.length_unit_um=1000",
        ],
    );
    assert_eq!(
        read(&mm.join("packing.csv")),
        "id,x,y,z,r\n0,5000.0,5000.0,5000.0,2000.0\n1,12000.0,13000.0,14000.0,2000.0\n"
    );
}

/// Runs `args` (with a scene `bad.toml` made of `text` and extra files in a temporary folder) and returns
/// (exit code, stderr).
fn run_bad(text: &str, files: &[(&str, &[u8])], args: &[&str]) -> (Option<i32>, String) {
    let dir = tempfile::tempdir().unwrap();
    for (name, content) in files {
        std::fs::write(dir.path().join(name), content).unwrap();
    }
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, text).unwrap();
    let p = path.display().to_string();
    let out = dir.path().join("out").display().to_string();
    let mut all = vec!["-q", "run", &p, "--out", &out];
    all.extend_from_slice(args);
    let o = spacepack(&all);
    (o.status.code(), stderr(&o))
}

#[test]
fn bad_input_names_the_file_and_what_is_wrong_and_exits_2() {
    let file_scene = |file: &str, boxed: bool| {
        format!(
            "name = \"b\"\n[cement]\npsd = \"mono\"\nd_um = 2.0\n[pack]\nmethod = \"file\"\nfile = \"{file}\"\n{}",
            if boxed {
                "box_min_um = [0, 0, 0]\nbox_max_um = [10, 10, 10]\n"
            } else {
                ""
            }
        )
    };
    let no_radius: &[u8] = b"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS ff ff ff\n0 10\n0 10\n0 10\nITEM: ATOMS id type x y z\n1 1 5 5 5\n";
    let (code, err) = run_bad(&file_scene("p.dump", false), &[("p.dump", no_radius)], &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("p.dump: line 9") && err.contains("no radius or diameter"),
        "{err}"
    );
    let (code, err) = run_bad(&file_scene("p.xyzd", true), &[("p.xyzd", &[0u8; 40])], &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("p.xyzd") && err.contains("40 bytes") && err.contains("32 bytes"),
        "{err}"
    );
    // A dump states its box: the scene's box keys are refused.
    let (code, err) = run_bad(&file_scene("p.dump", true), &[("p.dump", no_radius)], &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("pack.box_min_um") && err.contains("BOX BOUNDS"),
        "{err}"
    );
    // A format named explicitly wins over the extension; an unknown one is refused.
    let (code, err) = run_bad(
        &file_scene("p.txt", false),
        &[("p.txt", no_radius)],
        &["--set", "pack.format=lammps-dump"],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no radius or diameter"), "{err}");
    let (code, err) = run_bad(
        &file_scene("p.txt", false),
        &[],
        &["--set", "pack.format=pdb"],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("pack.format") && err.contains("xyzd"), "{err}");
    // A voxel edge that leaves fewer than 10 voxels along an edge: in a run, and in `spacepack export`.
    let base = read(Path::new(&scene("export-small.toml")));
    let (code, err) = run_bad(&base, &[], &["--set", "export.vcctl_voxel_um=5"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("bad.toml")
            && err.contains("export.vcctl_voxel_um")
            && err.contains("at least 10"),
        "{err}"
    );
    let (code, err) = run_bad(&base, &[], &["--set", "export.vcctl_voxel_um=0.333"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("export.vcctl_voxel_um") && err.contains("0.01"),
        "{err}"
    );
    let dir = tempfile::tempdir().unwrap();
    let first = run(dir.path(), "run", &["pack", &scene("export-small.toml")]);
    assert!(first.join("packing.dump").exists() && first.join("packing.img").exists());
    let o = spacepack(&[
        "export",
        &first.display().to_string(),
        "--format",
        "vcctl",
        "--vcctl-voxel-um",
        "5",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("packing.csv") && stderr(&o).contains("at least 10"),
        "{}",
        stderr(&o)
    );
    let o = spacepack(&[
        "export",
        &first.display().to_string(),
        "--format",
        "vcctl",
        "--vcctl-phase",
        "40",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--vcctl-phase"), "{}", stderr(&o));
}

/// The unit cube of unit equivalent-volume diameter (edge (π/6)^(1/3), volume π/6, centroid at the
/// origin) as `shapes.json` writes it, and its edge e (in equivalent diameters; a grain of radius r has
/// the edge 2r·e).
fn cube_library() -> (String, f64) {
    let h = 0.5 * (std::f64::consts::PI / 6.0).cbrt();
    let mut vertices = Vec::new();
    for x in [-h, h] {
        for y in [-h, h] {
            for z in [-h, h] {
                vertices.push(format!("[{x:?},{y:?},{z:?}]"));
            }
        }
    }
    // Vertex k has x = bit 2, y = bit 1, z = bit 0; faces counter-clockwise seen from outside.
    let faces = "[[0,1,3,2],[4,6,7,5],[0,4,5,1],[2,3,7,6],[0,2,6,4],[1,5,7,3]]";
    (
        format!(
            "{{\"shapes\":[\n{{\"id\":0,\"vertices\":[{}],\"faces\":{faces}}}\n]}}\n",
            vertices.join(",")
        ),
        2.0 * h,
    )
}

#[test]
fn a_packing_of_grains_reads_back_through_method_file_and_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("grains");
    std::fs::create_dir(&folder).unwrap();
    let (library, edge) = cube_library();
    std::fs::write(folder.join("shapes.json"), &library).unwrap();
    // Two cubes of r = 1 µm (edge 2e = 1.612 µm) side by side, the second turned 90° about z (a symmetry)
    // and pressed 0.004 µm into the first; a third small one turned 45° about z, its corner 0.002 µm
    // (0.004 r) past the wall x = 0. Box 0–10 µm.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let (c, s) = (
        std::f64::consts::FRAC_PI_8.cos(),
        std::f64::consts::FRAC_PI_8.sin(),
    );
    let x2 = 5.0 + 2.0 * edge - 0.004;
    let x3 = 0.5 * edge * std::f64::consts::SQRT_2 - 0.002;
    let csv = format!(
        "id,x,y,z,r,shape,qw,qx,qy,qz\n0,5.0,5.0,5.0,1.0,0,1.0,0.0,0.0,0.0\n\
         1,{x2:?},5.0,5.0,1.0,0,{h:?},0.0,0.0,{h:?}\n2,{x3:?},2.0,2.0,0.5,0,{c:?},0.0,0.0,{s:?}\n"
    );
    std::fs::write(folder.join("packing.csv"), &csv).unwrap();
    let scene_path = dir.path().join("grains.toml");
    std::fs::write(
        &scene_path,
        "name = \"grains\"\nseed = 1\n[cement]\npsd = \"mono\"\nd_um = 2.0\n[pack]\nmethod = \"file\"\n\
         file = \"grains/packing.csv\"\nbox_min_um = [0, 0, 0]\nbox_max_um = [10, 10, 10]\n",
    )
    .unwrap();
    let scene_s = scene_path.display().to_string();
    let out = run(dir.path(), "out", &["pack", &scene_s]);
    // The same bytes, the library beside them, and the grains' checks in packing.json.
    assert_eq!(read(&out.join("packing.csv")), csv);
    assert_eq!(read(&out.join("shapes.json")), library);
    let meta: serde_json::Value = serde_json::from_str(&read(&out.join("packing.json"))).unwrap();
    assert_eq!(meta["shapes_file"], "shapes.json");
    assert_eq!(meta["shape_count"], 1);
    let overlap = meta["max_overlap_rel"].as_f64().unwrap();
    assert!((overlap - 0.004).abs() < 1e-5, "{overlap}");
    let wall = meta["max_wall_penetration_rel"].as_f64().unwrap();
    assert!((wall - 0.004).abs() < 1e-12, "{wall}");
    let vtu = read(&out.join("packing.vtu"));
    assert!(
        vtu.contains(r#"NumberOfPoints="24" NumberOfCells="3""#),
        "{vtu}"
    );
    // Read again from the output folder (box and library from the files beside the CSV): the same bytes.
    let again = dir.path().join("again.toml");
    std::fs::write(
        &again,
        "name = \"grains\"\nseed = 1\n[cement]\npsd = \"mono\"\nd_um = 2.0\n[pack]\nmethod = \"file\"\nfile = \"out/packing.csv\"\n",
    )
    .unwrap();
    let second = run(
        dir.path(),
        "second",
        &["pack", &again.display().to_string()],
    );
    for f in ["packing.csv", "shapes.json", "packing.vtu", "packing.json"] {
        assert_eq!(read(&second.join(f)), read(&out.join(f)), "{f}");
    }
    // A library whose shape is not closed is refused, naming the file and the shape (exit 2).
    std::fs::write(
        folder.join("shapes.json"),
        library.replace("[0,1,3,2]", "[2,3,1,0]"),
    )
    .unwrap();
    let o = spacepack(&[
        "-q",
        "pack",
        &scene_s,
        "--out",
        &dir.path().join("bad").display().to_string(),
    ]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("shapes.json") && e.contains("shape id 0"), "{e}");
}
