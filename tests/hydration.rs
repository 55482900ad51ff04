//! `spacepack hydrate` on the tiny hydration scene: every output, the column contract, the phase balance
//! and the errors for bad [hydration] keys.

mod common;
use common::{outputs_with_threads, scene, spacepack};

#[test]
fn hydrate_writes_the_series_snapshots_images_and_pores() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("h");
    let o = spacepack(&[
        "-q",
        "hydrate",
        &scene("hydration-tiny.toml"),
        "--out",
        &out.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "hydration.csv",
        "hydration.png",
        "hydration.svg",
        "pore_connectivity.csv",
        "manifest.json",
        "packing.csv",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    for t in ["0", "77", "2000"] {
        let csv = std::fs::read_to_string(out.join(format!("hydrated_{t}h.csv"))).unwrap();
        assert!(csv.starts_with("id,x,y,z,r_in,r_out,r_fw\n"));
        assert_eq!(csv.lines().count(), 151);
        for line in csv.lines().skip(1) {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            assert!(v[4] <= v[5] && v[5] <= v[6], "{line}");
        }
        let png = image::open(out.join(format!("section_{t}h.png"))).unwrap();
        assert!(png.width() > 200);
    }
    let text = std::fs::read_to_string(out.join("hydration.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "time_h,alpha,cement,gel,water,air,free_water_left,omega1_mean,omega2_mean,omega3_mean,n_diffusion,gel_contact_area_density"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let (first, last) = (&rows[0], rows.last().unwrap());
    assert_eq!((first[0], first[1]), (0.0, 0.0));
    // The gel shells grow into each other: their contact area rises from its packed value.
    assert!(last[11] > first[11], "{first:?} {last:?}");
    assert_eq!(last[0], 2000.0);
    let mut previous = -1.0;
    for r in &rows {
        assert!((r[2] + r[3] + r[4] + r[5] - 1.0).abs() < 1e-9, "{r:?}");
        assert!(r[1] >= previous, "α never falls");
        previous = r[1];
    }
    // Sealed curing at w/c 0.5 has water for full hydration; after 2000 h most cement has reacted.
    assert!(last[1] > 0.5 && last[1] < 1.0, "{last:?}");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["status"], "ok");
    assert_eq!(manifest["results"]["hydration"]["patches_per_sphere"], 240);
    let pores = std::fs::read_to_string(out.join("pore_connectivity.csv")).unwrap();
    assert_eq!(pores.lines().count(), 4);
    assert!(
        pores.lines().nth(1).unwrap().ends_with(",1"),
        "fresh paste percolates: {pores}"
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let s = scene("hydration-tiny.toml");
    let files = [
        "hydration.csv",
        "hydrated_2000h.csv",
        "pore_connectivity.csv",
    ];
    let run = |t: &str| outputs_with_threads(dir.path(), t, &["hydrate", &s], &files);
    assert_eq!(run("1"), run("2"));
}

#[test]
fn hydrate_rejects_bad_hydration_keys() {
    let o = spacepack(&[
        "-q",
        "hydrate",
        &scene("hydration-tiny.toml"),
        "--set",
        "hydration.tessellation_order=0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("hydration.tessellation_order"));
    let o = spacepack(&[
        "-q",
        "hydrate",
        &scene("hydration-tiny.toml"),
        "--set",
        "hydration.curing=\"wet\"",
    ]);
    assert_eq!(o.status.code(), Some(2));
}
