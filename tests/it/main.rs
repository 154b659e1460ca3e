//! Pitlane's integration tests: one binary, one module per capability.

mod autopilot;
mod cli;
mod codec;
mod corpus;
mod dataset;
mod drive;
mod env;
mod fuzz;
mod nets;
mod physics;
mod pipeline;
mod record;
mod render;
mod rng;
mod safety;
mod takeover;
mod telemetry;
mod teleop;
mod track;
mod train;
mod window;

use pitlane::learn::policy::Policy;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The checkpoint at `path` (one shipped in `assets/models/`), loaded once for all the tests.
pub fn shipped(path: &Path) -> Arc<Policy> {
    static LOADED: Mutex<Vec<(PathBuf, Arc<Policy>)>> = Mutex::new(Vec::new());
    let mut loaded = LOADED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, policy)) = loaded.iter().find(|(p, _)| p == path) {
        return policy.clone();
    }
    let policy = Arc::new(Policy::load(path).unwrap_or_else(|e| panic!("{} loads: {e:#}", path.display())));
    loaded.push((path.to_path_buf(), policy.clone()));
    policy
}

/// Runs the `pitlane` binary with `args`.
pub fn pitlane(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pitlane")).args(args).output().expect("pitlane runs")
}

/// Runs `pitlane args`, which must succeed; its stdout.
pub fn ok(args: &[&str]) -> String {
    let out = pitlane(args);
    assert!(out.status.success(), "pitlane {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `pitlane args`, which must fail with an error, not a panic; its stderr.
pub fn fails(args: &[&str]) -> String {
    let out = pitlane(args);
    assert!(!out.status.success(), "pitlane {args:?} should fail");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// `../shared/reference/NAME` relative to the project root.
pub fn reference(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference").join(name)
}

pub fn reference_file(name: &str) -> pitlane::parity::ReferenceFile {
    pitlane::parity::load_reference(&reference(name)).expect("reference file loads")
}
