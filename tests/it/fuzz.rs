//! Mutation fuzzing of everything that reads a file a user or a crash can damage: the dataset
//! reader and `check` (data files, the episode index, info.json, stats.json), the journal reader
//! and recovery, and the checkpoint loader. Each input is a valid file with random damage
//! (bit flips, overwritten, inserted and deleted bytes, cuts, splices); a panic is a finding.
//!
//! `PITLANE_FUZZ_SECONDS` (default 12) is the time per target; `PITLANE_FUZZ_SEED` picks the
//! run. A finding is saved under `target/tmp/fuzz-findings/` and fails the test; inputs that
//! found bugs live in `tests/fuzz-corpus/` and are replayed on every run.

use crate::dataset::{copy_dir, frame, meta, scratch, written};
use pitlane::data::journal::Journal;
use pitlane::data::lerobot::{self, Dataset, Unfinished, Writer, recover_journal};
use pitlane::sim::rng::Pcg64;
use std::path::{Path, PathBuf};

/// The files a target damages, relative to its dataset (or the checkpoint itself).
#[derive(Clone, Copy, Debug)]
enum Target {
    DataFile,
    EpisodeIndex,
    Info,
    Stats,
    Journal,
    Checkpoint,
}

const TARGETS: [Target; 6] = [Target::DataFile, Target::EpisodeIndex, Target::Info, Target::Stats, Target::Journal, Target::Checkpoint];

impl Target {
    fn file(self) -> &'static str {
        match self {
            Target::DataFile => "data/chunk-000/file-001.parquet",
            Target::EpisodeIndex => "meta/episodes/chunk-000/file-000.parquet",
            Target::Info => "meta/info.json",
            Target::Stats => "meta/stats.json",
            Target::Journal => ".pitlane/journal.bin",
            Target::Checkpoint => "model.safetensors",
        }
    }

    fn name(self) -> String {
        format!("{self:?}").to_lowercase()
    }
}

/// Runs every reader of `target` over the damaged file in `root`. Errors are fine; panics are not.
fn exercise(target: Target, root: &Path) {
    match target {
        Target::Checkpoint => {
            let _ = pitlane::learn::checkpoint::load(&root.join(target.file()), None);
        }
        Target::Journal => {
            let _ = pitlane::data::journal::read(root);
            if let Ok((mut w, _)) = Writer::open(root) {
                let _ = recover_journal(&mut w, Unfinished::Keep);
            }
            let _ = lerobot::check(root);
        }
        _ => {
            let _ = lerobot::check(root);
            if let Ok(ds) = Dataset::open(root) {
                for e in &ds.episodes {
                    let _ = ds.read_episode(e);
                }
                let _ = ds.class_histogram();
                let _ = ds.compute_stats();
            }
            if let Ok((mut w, _)) = Writer::open(root) {
                let _ = w.append(meta(99), &[frame(1), frame(2)]);
            }
        }
    }
}

/// A dataset with a journal and a checkpoint beside it: the valid inputs every target damages.
fn seed_dir() -> PathBuf {
    let root = written("fuzz-seed");
    let mut j = Journal::create(&root, &meta(3)).unwrap();
    for i in 0..4 {
        j.frame(&frame(i)).unwrap();
    }
    j.erase(1).unwrap();
    drop(j);
    root
}

/// 0..n (0 when n is 0).
fn below(rng: &mut Pcg64, n: usize) -> usize {
    if n == 0 { 0 } else { (rng.next_u64() % n as u64) as usize }
}

fn mutate(rng: &mut Pcg64, input: &[u8], other: &[u8]) -> Vec<u8> {
    let mut out = input.to_vec();
    let pick = |rng: &mut Pcg64, n: usize| below(rng, n);
    // Most damage lands early (headers, lengths, footers are where readers trust sizes) or late.
    let spot = |rng: &mut Pcg64, n: usize| match below(rng, 3) {
        0 => pick(rng, n.min(64)),
        1 => n.saturating_sub(1 + pick(rng, n.min(64))),
        _ => pick(rng, n),
    };
    for _ in 0..1 + below(rng, 4) {
        let n = out.len();
        match below(rng, 7) {
            0 if n > 0 => {
                let i = spot(rng, n);
                out[i] ^= 1 << below(rng, 8);
            }
            1 if n > 0 => {
                let i = spot(rng, n);
                out[i] = [0, 0xff, 0x7f, 0x80, below(rng, 256) as u8][pick(rng, 5)];
            }
            2 if n >= 4 => {
                // A length or offset field made huge, zero or negative.
                let i = spot(rng, n - 3);
                let v: u32 = [0, u32::MAX, 0x7fff_ffff, 0x8000_0000, below(rng, 1 << 20) as u32][pick(rng, 5)];
                out[i..i + 4].copy_from_slice(&v.to_le_bytes());
            }
            3 => {
                let i = spot(rng, n + 1);
                let len = 1 + pick(rng, 16);
                let bytes: Vec<u8> = (0..len).map(|_| below(rng, 256) as u8).collect();
                out.splice(i..i, bytes);
            }
            4 if n > 0 => {
                let i = spot(rng, n);
                let len = (1 + pick(rng, 32)).min(n - i);
                out.drain(i..i + len);
            }
            5 => out.truncate(spot(rng, n + 1)),
            _ if !other.is_empty() && n > 0 => {
                // A splice from another valid file of the same kind.
                let i = spot(rng, n);
                let j = pick(rng, other.len());
                let len = (1 + pick(rng, 64)).min(other.len() - j).min(n - i);
                out[i..i + len].copy_from_slice(&other[j..j + len]);
            }
            _ => {}
        }
    }
    out
}

/// One execution: `input` as the target's file in a fresh copy of the seed; a panic's message.
fn run_one(target: Target, seed: &Path, work: &Path, input: &[u8]) -> Option<String> {
    let _ = std::fs::remove_dir_all(work);
    if matches!(target, Target::Checkpoint) {
        std::fs::create_dir_all(work).unwrap();
    } else {
        copy_dir_into(seed, work);
    }
    std::fs::write(work.join(target.file()), input).unwrap();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| exercise(target, work)));
    outcome.err().map(|e| {
        let message = e.downcast_ref::<String>().cloned().or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
        format!("{message} (at {})", PANICKED_AT.with(|p| p.borrow().clone()))
    })
}

thread_local! {
    /// Where the last panic on this thread happened (the hook records it).
    static PANICKED_AT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

fn copy_dir_into(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    copy_dir(from, to);
}

fn seconds() -> f64 {
    std::env::var("PITLANE_FUZZ_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(12.0)
}

#[test]
fn the_readers_survive_damaged_files() {
    let seed = seed_dir();
    let work = scratch("fuzz-work");
    let findings = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-findings");
    let run_seed: u64 = std::env::var("PITLANE_FUZZ_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(20261216);
    // Panics are caught and counted; their messages would drown the output.
    let hook: std::sync::Arc<dyn Fn(&std::panic::PanicHookInfo<'_>) + Send + Sync> = std::panic::take_hook().into();
    let others = hook.clone();
    std::panic::set_hook(Box::new(move |info| {
        // Only this test's panics are silenced: the other tests run beside it.
        if !std::thread::current().name().is_some_and(|n| n.contains("readers_survive_damaged_files")) {
            others(info);
        } else if let Some(at) = info.location() {
            PANICKED_AT.with(|p| *p.borrow_mut() = format!("{}:{}", at.file(), at.line()));
        }
    }));
    let mut failures = Vec::new();
    let mut total = 0u64;
    // First the inputs that found bugs before.
    let corpus = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-corpus");
    for entry in std::fs::read_dir(&corpus).into_iter().flatten().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(target) = TARGETS.iter().copied().find(|t| name.starts_with(&format!("{}-", t.name()))) else { continue };
        total += 1;
        if let Some(why) = run_one(target, &seed, &work.join("w"), &std::fs::read(entry.path()).unwrap()) {
            failures.push(format!("regression {name}: {why}"));
        }
    }
    let regressions = total;
    for (t, target) in TARGETS.iter().copied().enumerate() {
        let original = match target {
            Target::Checkpoint => std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/mynet.safetensors")).unwrap(),
            _ => std::fs::read(seed.join(target.file())).unwrap(),
        };
        let other = match target {
            Target::DataFile => std::fs::read(seed.join("data/chunk-000/file-000.parquet")).unwrap(),
            _ => original.clone(),
        };
        let mut rng = Pcg64::from_seed(run_seed.wrapping_add(t as u64));
        let started = std::time::Instant::now();
        let mut execs = 0u64;
        while started.elapsed().as_secs_f64() < seconds() {
            let input = mutate(&mut rng, &original, &other);
            execs += 1;
            if let Some(why) = run_one(target, &seed, &work.join("w"), &input) {
                std::fs::create_dir_all(&findings).unwrap();
                let path = findings.join(format!("{}-{run_seed}-{execs}.bin", target.name()));
                std::fs::write(&path, &input).unwrap();
                failures.push(format!("{target:?}: {why} (input saved as {})", path.display()));
                if failures.len() > 20 {
                    break;
                }
            }
        }
        eprintln!("fuzz {target:?}: {execs} executions in {:.0} s", started.elapsed().as_secs_f64());
        total += execs;
    }
    std::panic::set_hook(Box::new(move |info| hook(info)));
    eprintln!("fuzz: {total} executions ({regressions} regression inputs), {} findings", failures.len());
    assert!(failures.is_empty(), "{} inputs made a reader panic:\n{}", failures.len(), failures.join("\n"));
}
