//! Helpers shared by the CLI tests: run the real binary from the crate root, find a shipped scene.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::Path;
use std::process::{Command, Output};

/// Runs `spacepack` with `args` in the crate root.
pub fn spacepack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_spacepack"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs")
}

/// The absolute path of `scenes/<name>`.
pub fn scene(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
        .display()
        .to_string()
}

/// A command's standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `spacepack -q --threads <threads> <args…> --out <dir>/<threads>` and returns the bytes of the
/// named output files (for the same-bytes-whatever-the-thread-count checks).
pub fn outputs_with_threads(
    dir: &Path,
    threads: &str,
    args: &[&str],
    files: &[&str],
) -> Vec<Vec<u8>> {
    let out = dir.join(threads);
    let out_s = out.display().to_string();
    let mut all = vec!["-q", "--threads", threads];
    all.extend_from_slice(args);
    all.extend(["--out", &out_s]);
    let o = spacepack(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    files
        .iter()
        .map(|f| std::fs::read(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}")))
        .collect()
}
