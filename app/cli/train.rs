//! `pitlane train`.

use crate::data::codec::ActionClass;
use crate::data::pipeline::{self, Loaded, PipelineSettings};
use crate::learn::nets::NetSpec;
use crate::learn::train::{self, Progress, TrainSettings};
use anyhow::bail;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

// The arguments of `pitlane train`.
#[derive(clap::Args)]
pub struct TrainArgs {
    /// A dataset directory (repeat for several).
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    #[arg(long, value_enum, default_value_t = crate::learn::nets::Arch::Mynet)]
    pub arch: crate::learn::nets::Arch,
    #[arg(long, value_enum, default_value_t = crate::learn::nets::InputMode::Rgb)]
    pub input: crate::learn::nets::InputMode,
    /// Image only (the ablation): no sensor branch.
    #[arg(long)]
    pub no_sensors: bool,
    #[arg(long, default_value_t = 100)]
    pub epochs: usize,
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    #[arg(long, default_value_t = 1e-5)]
    pub lr: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Checkpoint to write (the best epoch is kept).
    #[arg(long)]
    pub out: PathBuf,
    /// Start from this checkpoint's weights.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Training copies per sample (1 = no augmentation).
    #[arg(long, default_value_t = 4)]
    pub augment: usize,
    /// Share of Accelerate samples dropped.
    #[arg(long, default_value_t = 0.5)]
    pub accelerate_drop: f64,
    /// Frames skipped at the start of each episode (the zoom-in).
    #[arg(long, default_value_t = 50)]
    pub skip_first: usize,
    /// Share of episodes held out for validation.
    #[arg(long, default_value_t = 0.1)]
    pub validation: f64,
    /// Training curves to Rerun: `spawn`, `connect[=URL]`, `save=FILE.rrd`.
    #[arg(long, value_name = "TARGET")]
    pub rerun: Vec<crate::telemetry::RerunTarget>,
    /// Print each epoch's report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What a training run prints besides its progress bar.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verbosity {
    /// Nothing (DAgger and Table 3 print their own summaries).
    Quiet,
    /// The dataset summary, every epoch and the final confusion matrix; epochs as JSON lines with `json`.
    Epochs { json: bool },
}

fn report(bar: &ProgressBar, t: &TrainSettings, verbosity: Verbosity, p: Progress<'_>) {
    let (verbose, json) = match verbosity {
        Verbosity::Quiet => (false, false),
        Verbosity::Epochs { json } => (true, json),
    };
    match p {
        Progress::Batch { epoch, done, total, loss, accuracy, samples_per_second } => {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_prefix(format!("{epoch}/{}", t.epochs));
            bar.set_message(format!("loss {loss:.4} acc {:.1}% {samples_per_second:.0} samples/s", 100.0 * accuracy));
        }
        Progress::Epoch(_) if !verbose => {}
        Progress::Epoch(r) => {
            let val = match (r.validation_loss, r.validation_accuracy) {
                (Some(l), Some(a)) => format!("validation loss {l:.4} acc {:.1}%", 100.0 * a),
                _ => "no validation split".into(),
            };
            let line = format!(
                "epoch {}: train loss {:.4} acc {:.1}%, {val}, {:.0} samples/s{}",
                r.epoch,
                r.train_loss,
                100.0 * r.train_accuracy,
                r.samples_per_second,
                if r.saved { " — saved" } else { "" }
            );
            let line = if json { serde_json::to_string(r).unwrap_or(line) } else { line };
            if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) }
        }
    }
}

/// Training curves and the dataset's balance in Rerun (`train/*`, `dataset/balance/*`).
struct Curves {
    rec: re_sdk::RecordingStream,
    batches: i64,
}

impl Curves {
    fn log(&mut self, p: &Progress<'_>) -> re_sdk::RecordingStreamResult<()> {
        use crate::telemetry::paths;
        use re_sdk_types::archetypes::Scalars;
        match p {
            Progress::Batch { loss, accuracy, .. } => {
                self.batches += 1;
                self.rec.set_time_sequence(paths::BATCH, self.batches);
                self.rec.log(paths::TRAIN_LOSS, &Scalars::single(*loss))?;
                self.rec.log(paths::TRAIN_ACCURACY, &Scalars::single(*accuracy))?;
            }
            Progress::Epoch(r) => {
                self.rec.set_time_sequence(paths::EPOCH, r.epoch as i64);
                if let (Some(l), Some(a)) = (r.validation_loss, r.validation_accuracy) {
                    self.rec.log(paths::VALIDATION_LOSS, &Scalars::single(l))?;
                    self.rec.log(paths::VALIDATION_ACCURACY, &Scalars::single(a))?;
                }
            }
        }
        Ok(())
    }
}

/// Reads and decodes `data` once, with a progress bar; [`fit`] trains on it, as often as asked.
pub fn load(data: &[PathBuf]) -> anyhow::Result<Loaded> {
    let decoding = ProgressBar::new(0);
    decoding.set_style(ProgressStyle::with_template("decoding {pos} frames, {per_sec}").unwrap_or_else(|_| ProgressStyle::default_spinner()));
    let loaded = Loaded::read(data, &|n| decoding.inc(n as u64))?;
    decoding.finish_and_clear();
    Ok(loaded)
}

/// Trains `t` on `loaded` with a progress bar (and curves to `rerun`); [`Verbosity::Epochs`] prints the
/// dataset summary, every epoch and the final confusion matrix.
pub fn fit(loaded: &Loaded, t: &TrainSettings, rerun: &[crate::telemetry::RerunTarget], verbosity: Verbosity) -> anyhow::Result<Vec<train::EpochReport>> {
    let verbose = verbosity != Verbosity::Quiet;
    pipeline::check_memory(loaded.frames(), &t.pipeline)?;
    let plan = pipeline::plan(loaded, &t.pipeline);
    let say = |line: String| {
        if verbose {
            eprintln!("{line}")
        }
    };
    say(format!(
        "{} episodes ({} frames): {} training samples from {} episodes, {} validation samples from {} episodes",
        loaded.episodes.len(),
        loaded.frames(),
        plan.train.len(),
        plan.train_episodes.len(),
        plan.validation.len(),
        plan.validation_episodes.len()
    ));
    let names: Vec<&str> = ActionClass::ALL.iter().map(|c| c.name()).collect();
    say(format!("classes {names:?}\n  raw {:?}\n  balanced {:?}\n  augmented {:?}", plan.histograms.raw, plan.histograms.balanced, plan.histograms.augmented));

    let streams = crate::telemetry::Streams::open(rerun)?;
    let mut curves = if streams.is_empty() {
        None
    } else {
        let name = t.out.file_stem().map_or_else(|| "model".to_string(), |n| n.to_string_lossy().into_owned());
        let rec = streams.recording(&format!("train/{name}"), &format!("training {name}"), false)?;
        crate::telemetry::scene::log_balance(&rec, &plan.histograms.raw)?;
        Some(Curves { rec, batches: 0 })
    };
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("epoch {prefix} [{bar:30}] {pos}/{len} batches {msg} eta {eta}")
            .map_or_else(|_| ProgressStyle::default_bar(), |s| s.progress_chars("=> ")),
    );
    let reports = train::train(loaded, &plan, t, &mut |p| {
        if let Some(c) = curves.as_mut() {
            // A viewer that fails is not a reason to stop training.
            if c.log(&p).is_err() {
                curves = None;
            }
        }
        report(&bar, t, verbosity, p)
    })?;
    drop(curves);
    if let Some(rrd) = streams.finish()? {
        eprintln!("wrote {}", rrd.display());
    }
    bar.finish_and_clear();
    if let Some(last) = reports.iter().rev().find(|r| r.validation_accuracy.is_some()).filter(|_| verbose) {
        eprintln!("validation confusion (rows: true class, columns: predicted) of epoch {}:", last.epoch);
        for (class, row) in ActionClass::ALL.iter().zip(last.confusion) {
            eprintln!("  {:<12} {:?}", class.name(), row);
        }
    }
    Ok(reports)
}

/// `--out` can be written, checked before any training time is spent: its folder exists and
/// takes a file, and it is not a folder itself.
pub fn check_out(out: &std::path::Path) -> anyhow::Result<()> {
    if out.is_dir() {
        bail!("--out {} is a folder: name the checkpoint file, e.g. {}", out.display(), out.join("model.safetensors").display());
    }
    let dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    if !dir.is_dir() {
        bail!("--out {}: the folder {} does not exist; create it first", out.display(), dir.display());
    }
    let probe = dir.join(format!(".{}.probe", out.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned())));
    std::fs::write(&probe, b"").map_err(|err| anyhow::anyhow!("--out {}: cannot write into {} ({err})", out.display(), dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

pub fn train(o: TrainArgs) -> anyhow::Result<()> {
    if o.data.is_empty() {
        bail!("give at least one --data DIR (a dataset recorded with `pitlane record`)");
    }
    if o.epochs == 0 || o.batch == 0 {
        bail!("--epochs and --batch must be at least 1");
    }
    if !(o.lr.is_finite() && o.lr > 0.0) {
        bail!("--lr {} must be a positive number", o.lr);
    }
    let settings = PipelineSettings {
        skip_first: o.skip_first,
        accelerate_drop: o.accelerate_drop,
        augment_copies: o.augment,
        validation_fraction: o.validation,
        seed: o.seed,
        ..PipelineSettings::default()
    };
    settings.validate()?;

    let t = TrainSettings {
        spec: NetSpec { arch: o.arch, input: o.input, sensors: !o.no_sensors },
        epochs: o.epochs,
        batch: o.batch,
        lr: o.lr,
        seed: o.seed,
        pipeline: settings,
        resume: o.resume.clone(),
        out: o.out.clone(),
        dataset_fingerprint: train::fingerprint(&o.data)?,
        datasets: o.data.iter().map(|d| d.display().to_string()).collect(),
        time_budget: None,
    };
    check_out(&o.out)?;
    let reports = fit(&load(&o.data)?, &t, &o.rerun, Verbosity::Epochs { json: o.json })?;
    let best = reports.iter().rfind(|r| r.saved);
    println!(
        "wrote {} (epoch {}, validation accuracy {})",
        o.out.display(),
        best.map_or(0, |b| b.epoch),
        best.and_then(|b| b.validation_accuracy).map_or("n/a".into(), |a| format!("{:.1}%", 100.0 * a))
    );
    Ok(())
}
