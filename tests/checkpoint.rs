//! Checkpoints of the compaction through the real binary: a run stopped at a step (the test hook
//! SPACEPACK_STOP_AFTER_STEP, which takes the path of a signal) or by SIGTERM and resumed with --resume
//! ends with the bytes of a run that never stopped, for any thread count and with periodic checkpoints;
//! a checkpoint of another scene, a corrupt one and a negative interval are refused; `sweep run` carries
//! an interrupted task on. The gravity settle keeps the same contract.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{scene, spacepack, stderr};

const STOP: &str = "SPACEPACK_STOP_AFTER_STEP";

/// `spacepack -q --threads <threads> pack compaction-small.toml --out <out> <extra…>`, stopping after
/// step `stop` when given.
fn pack_cmd(out: &Path, threads: &str, extra: &[&str], stop: Option<u64>) -> Command {
    let s = scene("compaction-small.toml");
    let out = out.display().to_string();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_spacepack"));
    cmd.args(["-q", "--threads", threads, "pack", &s, "--out", &out])
        .args(extra)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    if let Some(n) = stop {
        cmd.env(STOP, n.to_string());
    }
    cmd
}

fn pack(out: &Path, threads: &str, extra: &[&str], stop: Option<u64>) -> Output {
    pack_cmd(out, threads, extra, stop).output().unwrap()
}

/// Starts `cmd` (a run into `out` with periodic checkpoints), sends it SIGTERM as soon as its first
/// checkpoint is there (so that it is stepping), and checks that it stopped as a signal stops a run: exit
/// 130, a checkpoint, no packing.csv, and "writing a checkpoint" on stderr.
fn signalled(mut cmd: Command, out: &Path) {
    let child = cmd.stderr(std::process::Stdio::piped()).spawn().unwrap();
    let started = std::time::Instant::now();
    while !out.join("checkpoint.bin").exists() && started.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_stopped(&o, out);
    assert!(
        stderr(&o).contains("writing a checkpoint"),
        "{}",
        stderr(&o)
    );
}

fn manifest(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap()
}

fn bytes(out: &Path, file: &str) -> Vec<u8> {
    std::fs::read(out.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"))
}

/// A stopped run: exit code 130, "interrupted", its checkpoint and no packing.csv.
fn assert_stopped(o: &Output, out: &Path) {
    assert_eq!(o.status.code(), Some(130), "{}", stderr(o));
    assert!(out.join("checkpoint.bin").exists());
    assert!(!out.join("packing.csv").exists());
    assert_eq!(manifest(out)["status"], "interrupted");
}

#[test]
fn a_resumed_compaction_ends_with_the_bytes_of_one_that_never_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let o = pack(&whole, "1", &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!whole.join("checkpoint.bin").exists());
    assert!(manifest(&whole)["results"]["pack"]["resumed_from_step"].is_null());
    // Stopped during the compression and during the hold (the 400 spheres reach the target near step 300).
    for stop in [40, 320] {
        let out = dir.path().join(format!("stopped-{stop}"));
        assert_stopped(&pack(&out, "2", &[], Some(stop)), &out);
        let o = pack(&out, "1", &["--resume"], None);
        assert!(o.status.success(), "{}", stderr(&o));
        for file in ["packing.csv", "compaction.csv"] {
            assert!(
                bytes(&out, file) == bytes(&whole, file),
                "{file}, stop {stop}"
            );
        }
        let m = manifest(&out);
        assert_eq!(m["results"]["pack"]["resumed_from_step"], stop);
        assert!(!out.join("checkpoint.bin").exists());
    }
    // Periodic checkpoints change nothing either.
    let out = dir.path().join("periodic");
    let every = ["--set", "pack.checkpoint_every_steps=25"];
    assert_stopped(&pack(&out, "1", &every, Some(60)), &out);
    let o = pack(&out, "2", &[&every[..], &["--resume"]].concat(), None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(bytes(&out, "packing.csv") == bytes(&whole, "packing.csv"));
    let c = &manifest(&out)["results"]["pack"]["checkpoints"];
    // Steps 75, 100, …: the run went on past 300 steps.
    assert!(c["written"].as_u64().unwrap() >= 9, "{c}");
    assert!(c["last_bytes"].as_u64().unwrap() > 1000, "{c}");
}

#[test]
fn resume_refuses_another_scene_a_corrupt_checkpoint_and_a_negative_interval() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    assert_stopped(&pack(&out, "1", &[], Some(30)), &out);
    let theirs = manifest(&out)["scene_sha256"].as_str().unwrap().to_string();
    let o = pack(&out, "1", &["--resume", "--set", "seed=6"], None);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("checkpoint.bin") && e.contains("another scene"),
        "{e}"
    );
    assert!(e.contains(&theirs), "{e}");
    let ours = manifest(&out)["scene_sha256"].as_str().unwrap().to_string();
    assert!(ours != theirs && e.contains(&ours), "{e}");
    // The refused run kept the checkpoint: the right scene still resumes from it.
    assert!(out.join("checkpoint.bin").exists());
    // Truncated: refused, never decoded.
    let path = out.join("checkpoint.bin");
    let full = std::fs::read(&path).unwrap();
    std::fs::write(&path, &full[..full.len() / 2]).unwrap();
    let o = pack(&out, "1", &["--resume"], None);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("truncated"), "{}", stderr(&o));
    // One flipped byte of the state.
    let mut flipped = full.clone();
    let last = flipped.len() - 1;
    flipped[last] ^= 0x40;
    std::fs::write(&path, &flipped).unwrap();
    let o = pack(&out, "1", &["--resume"], None);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("SHA-256"), "{}", stderr(&o));
    // No checkpoint: --resume starts from the beginning and says so.
    let fresh = dir.path().join("fresh");
    let s = scene("compaction-small.toml");
    let fresh_s = fresh.display().to_string();
    let o = spacepack(&["pack", &s, "--out", &fresh_s, "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("holds no checkpoint: the packing starts from the beginning"),
        "{}",
        stderr(&o)
    );
    // Without --resume a checkpoint left in the folder is removed, not used.
    std::fs::write(fresh.join("checkpoint.bin"), b"stale").unwrap();
    let o = spacepack(&["-q", "pack", &s, "--out", &fresh_s]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!fresh.join("checkpoint.bin").exists());
    let o = spacepack(&[
        "pack",
        &s,
        "--out",
        &fresh_s,
        "--set",
        "pack.checkpoint_every_steps=-1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("pack.checkpoint_every_steps") && stderr(&o).contains("≥ 0"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn sigterm_writes_a_checkpoint_that_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let set = ["--set", "mix.particles=3000"];
    let whole = dir.path().join("whole");
    let o = pack(&whole, "2", &set, None);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("signalled");
    // Periodic checkpoints only to see when the compaction steps (its first one): SIGTERM then.
    let every = [&set[..], &["--set", "pack.checkpoint_every_steps=5"]].concat();
    signalled(pack_cmd(&out, "2", &every, None), &out);
    let o = pack(&out, "1", &[&every[..], &["--resume"]].concat(), None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(bytes(&out, "packing.csv") == bytes(&whole, "packing.csv"));
    assert!(
        manifest(&out)["results"]["pack"]["resumed_from_step"]
            .as_u64()
            .unwrap()
            >= 5
    );
}

fn study(dir: &Path) -> PathBuf {
    std::fs::copy(scene("compaction-small.toml"), dir.join("base.toml")).unwrap();
    let path = dir.join("study.toml");
    std::fs::write(
        &path,
        "name = \"c\"\nseed = 3\nbase = \"base.toml\"\nreplicates = 2\n[sweep]\n\"mix.particles\" = [300]\n\"mix.water_cement\" = [0.45]\n",
    )
    .unwrap();
    path
}

#[test]
fn sweep_run_carries_interrupted_tasks_on_from_their_checkpoints() {
    let dir = tempfile::tempdir().unwrap();
    let s = study(dir.path()).display().to_string();
    let o = Command::new(env!("CARGO_BIN_EXE_spacepack"))
        .args(["-q", "sweep", "run", &s, "--all"])
        .env(STOP, "50")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    let task = |t: usize| dir.path().join(format!("c/tasks/{t:04}"));
    for t in 0..2 {
        assert!(task(t).join("checkpoint.bin").exists());
        assert!(!task(t).join("done.json").exists());
    }
    let o = spacepack(&["-q", "sweep", "run", &s, "--all"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for t in 0..2 {
        assert!(task(t).join("done.json").exists());
        assert!(!task(t).join("checkpoint.bin").exists());
        assert_eq!(
            manifest(&task(t))["results"]["pack"]["resumed_from_step"],
            50
        );
    }
}

/// Runs `spacepack -q --threads <threads> pack settle-mono.toml` at 300 spheres in an 80 × 80 × 200 µm
/// container (320 steps to rest), stopping after step `stop` when given.
fn settle_cmd(out: &Path, threads: &str, extra: &[&str], stop: Option<u64>) -> Command {
    let s = scene("settle-mono.toml");
    let out = out.display().to_string();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_spacepack"));
    cmd.args(["-q", "--threads", threads, "pack", &s, "--out", &out])
        .args([
            "--set",
            "mix.particles=300",
            "--set",
            "pack.box_um=[80.0, 80.0, 200.0]",
        ])
        .args(extra)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    if let Some(n) = stop {
        cmd.env(STOP, n.to_string());
    }
    cmd
}

fn settle(out: &Path, threads: &str, extra: &[&str], stop: Option<u64>) -> Output {
    settle_cmd(out, threads, extra, stop).output().unwrap()
}

#[test]
fn sigterm_stops_a_settle_with_a_checkpoint_that_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let o = settle(&whole, "1", &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("signalled");
    let every = ["--set", "pack.checkpoint_every_steps=5"];
    signalled(settle_cmd(&out, "2", &every, None), &out);
    let o = settle(&out, "1", &[&every[..], &["--resume"]].concat(), None);
    assert!(o.status.success(), "{}", stderr(&o));
    for file in ["packing.csv", "compaction.csv"] {
        assert!(bytes(&out, file) == bytes(&whole, file), "{file}");
    }
    assert!(
        manifest(&out)["results"]["pack"]["resumed_from_step"]
            .as_u64()
            .unwrap()
            >= 5
    );
    assert!(!out.join("checkpoint.bin").exists());
}

#[test]
fn a_resumed_settle_ends_with_the_bytes_of_one_that_never_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let o = settle(&whole, "1", &[], None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!whole.join("checkpoint.bin").exists());
    assert!(manifest(&whole)["results"]["pack"]["resumed_from_step"].is_null());
    // Stopped while the spheres fall and once the bed is nearly at rest (320 steps).
    for stop in [60, 300] {
        let out = dir.path().join(format!("stopped-{stop}"));
        assert_stopped(&settle(&out, "2", &[], Some(stop)), &out);
        let o = settle(&out, "1", &["--resume"], None);
        assert!(o.status.success(), "{}", stderr(&o));
        for file in ["packing.csv", "compaction.csv"] {
            assert!(
                bytes(&out, file) == bytes(&whole, file),
                "{file}, stop {stop}"
            );
        }
        assert_eq!(manifest(&out)["results"]["pack"]["resumed_from_step"], stop);
        assert!(!out.join("checkpoint.bin").exists());
    }
    // Periodic checkpoints change nothing either.
    let out = dir.path().join("periodic");
    let every = ["--set", "pack.checkpoint_every_steps=25"];
    assert_stopped(&settle(&out, "1", &every, Some(110)), &out);
    let o = settle(&out, "2", &[&every[..], &["--resume"]].concat(), None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(bytes(&out, "packing.csv") == bytes(&whole, "packing.csv"));
    let c = &manifest(&out)["results"]["pack"]["checkpoints"];
    // Steps 125, 150, …, 300 after the resume at 110.
    assert!(c["written"].as_u64().unwrap() >= 8, "{c}");
    // A checkpoint of another scene is refused, naming both, and kept.
    let out = dir.path().join("other");
    assert_stopped(&settle(&out, "1", &[], Some(30)), &out);
    let theirs = manifest(&out)["scene_sha256"].as_str().unwrap().to_string();
    let o = settle(&out, "1", &["--resume", "--set", "seed=6"], None);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("another scene") && e.contains(&theirs), "{e}");
    assert!(out.join("checkpoint.bin").exists());
    // A negative interval is named.
    let o = settle(
        &dir.path().join("negative"),
        "1",
        &["--set", "pack.checkpoint_every_steps=-1"],
        None,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("pack.checkpoint_every_steps"),
        "{}",
        stderr(&o)
    );
}
