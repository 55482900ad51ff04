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
