//! `pitlane table3`: the paper's Table 3 again — VGG16, AlexNet and MyNet trained on RGB and on
//! grayscale with the same pipeline, each evaluated, beside the paper's scores.

use super::eval::eval_plan;
use super::train::{Verbosity, fit, load};
use crate::data::pipeline::PipelineSettings;
use crate::drive::autopilot::Autopilot;
use crate::drive::eval;
use crate::learn::nets::{Arch, InputMode, NetSpec};
use crate::learn::policy::Policy;
use crate::learn::train::{self, TrainSettings};
use crate::render::ObsMode;
use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The paper's Table 3: average score per net and input.
pub const PAPER: [(Arch, InputMode, f64); 6] = [
    (Arch::Vgg16, InputMode::Rgb, 438.8),
    (Arch::Alexnet, InputMode::Rgb, 471.5),
    (Arch::Mynet, InputMode::Rgb, 594.9),
    (Arch::Vgg16, InputMode::Gray, 432.4),
    (Arch::Alexnet, InputMode::Gray, 464.9),
    (Arch::Mynet, InputMode::Gray, 558.3),
];

// The arguments of `pitlane table3`.
#[derive(clap::Args)]
pub struct Table3Args {
    /// A dataset directory (repeat for several).
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Where the six checkpoints and the table go.
    #[arg(long, default_value = "recordings/table3")]
    pub out: PathBuf,
    /// Epochs per net (the paper: 100).
    #[arg(long, default_value_t = 100)]
    pub epochs: usize,
    /// Training time per net in minutes (VGG16 takes days at 100 epochs on a CPU).
    #[arg(long)]
    pub minutes: Option<f64>,
    #[arg(long, default_value_t = 1e-5)]
    pub lr: f64,
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    #[arg(long, value_enum, default_value_t = super::eval::Protocol::Paper)]
    pub protocol: super::eval::Protocol,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only these nets (repeat; default all three).
    #[arg(long, value_enum)]
    pub arch: Vec<crate::learn::nets::Arch>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Row {
    pub arch: Arch,
    pub input: InputMode,
    pub epochs_run: usize,
    pub samples_seen: usize,
    pub train_seconds: f64,
    pub validation_accuracy: Option<f64>,
    pub mean: f64,
    pub std: f64,
    pub laps_finished: usize,
    pub paper: f64,
    pub model: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Table {
    pub budget: String,
    pub protocol: String,
    pub pipeline: PipelineSettings,
    pub lr: f64,
    pub batch: usize,
    pub datasets: Vec<String>,
    pub rows: Vec<Row>,
}

fn name(arch: Arch) -> &'static str {
    match arch {
        Arch::Mynet => "MyNet",
        Arch::Alexnet => "AlexNet",
        Arch::Vgg16 => "VGG16",
    }
}

pub fn table3(o: Table3Args) -> anyhow::Result<()> {
    if o.data.is_empty() {
        bail!("give at least one --data DIR (a dataset recorded with `pitlane record`)");
    }
    if o.epochs == 0 {
        bail!("--epochs must be at least 1");
    }
    if let Some(m) = o.minutes.filter(|m| !(m.is_finite() && *m > 0.0)) {
        bail!("--minutes {m} must be a positive number");
    }
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create {}", o.out.display()))?;
    let (seeds, steps) = eval_plan(o.protocol, None, None, None)?;
    let budget = match o.minutes {
        Some(m) => format!("at most {} epochs or {m} min of training per net, whichever ends first", o.epochs),
        None => format!("{} epochs per net", o.epochs),
    };
    let protocol = format!("{:?}: {} seeds, {steps} steps", o.protocol, seeds.len());
    let fingerprint = train::fingerprint(&o.data)?;
    let datasets: Vec<String> = o.data.iter().map(|d| d.display().to_string()).collect();
    // Rows of an earlier run into the same directory with the same settings are kept, so the
    // nets can be trained one `--arch` at a time.
    let earlier: Vec<Row> = std::fs::read(o.out.join("table3.json"))
        .ok()
        .and_then(|bytes| serde_json::from_slice::<Table>(&bytes).ok())
        .filter(|t| t.budget == budget && t.protocol == protocol && t.lr == o.lr && t.batch == o.batch && t.datasets == datasets)
        .map(|t| t.rows)
        .unwrap_or_default();
    // Decoded once for all six nets (grayscale is made per sample, not stored).
    let loaded = load(&o.data)?;
    let mut rows: Vec<Row> = earlier.into_iter().filter(|r| !(o.arch.is_empty() || o.arch.contains(&r.arch))).collect();
    for (arch, input, paper) in PAPER.iter().copied().filter(|(a, _, _)| o.arch.is_empty() || o.arch.contains(a)) {
        // The paper's pipeline for every net: the same data, the same steps.
        let pipeline = PipelineSettings { seed: o.seed, ..PipelineSettings::default() };
        let out = o.out.join(format!("{}-{}.safetensors", name(arch).to_lowercase(), if input == InputMode::Rgb { "rgb" } else { "gray" }));
        eprintln!("{} {input:?}: training ({budget})", name(arch));
        let t = TrainSettings {
            spec: NetSpec { arch, input, sensors: true },
            epochs: o.epochs,
            batch: o.batch,
            lr: o.lr,
            seed: o.seed,
            pipeline,
            resume: None,
            out: out.clone(),
            dataset_fingerprint: fingerprint.clone(),
            datasets: datasets.clone(),
            time_budget: o.minutes.map(|m| Duration::from_secs_f64(m * 60.0)),
        };
        let started = Instant::now();
        let epochs = fit(&loaded, &t, &[], Verbosity::Quiet)?;
        let train_seconds = started.elapsed().as_secs_f64(); // training and its validation passes
        let best = epochs.iter().rfind(|r| r.saved);
        eprintln!("{} {input:?}: evaluating ({protocol})", name(arch));
        let policy = Arc::new(Policy::load(&out)?);
        let report = eval::evaluate(&seeds, steps, ObsMode::Fast, || Box::new(Autopilot::new(policy.clone())), &|| {})?;
        let row = Row {
            arch,
            input,
            epochs_run: epochs.len(),
            samples_seen: epochs.iter().map(|r| r.samples).sum(),
            train_seconds,
            validation_accuracy: best.and_then(|b| b.validation_accuracy),
            mean: report.mean,
            std: report.std,
            laps_finished: report.laps_finished,
            paper,
            model: out.display().to_string(),
        };
        eprintln!("{} {input:?}: {:.1} ± {:.1} (paper {paper})", name(arch), row.mean, row.std);
        rows.push(row);
        // In the paper's order.
        rows.sort_by_key(|r| PAPER.iter().position(|(a, i, _)| (*a, *i) == (r.arch, r.input)));
        let table =
            Table { budget: budget.clone(), protocol: protocol.clone(), pipeline, lr: o.lr, batch: o.batch, datasets: datasets.clone(), rows: rows.clone() };
        write(&o.out, &table)?;
    }
    let md = std::fs::read_to_string(o.out.join("table3.md")).with_context(|| "table3.md was not written")?;
    println!("{md}");
    Ok(())
}

fn markdown(t: &Table) -> String {
    let mut md = format!(
        "# Table 3, again\n\nBudget: {}. Evaluation: {} protocol. lr {}, batch {}, the paper's pipeline (skip {} frames, drop {:.0}% of Accelerate, ×{} augmentation). Data: {}.\n\n",
        t.budget,
        t.protocol,
        t.lr,
        t.batch,
        t.pipeline.skip_first,
        100.0 * t.pipeline.accelerate_drop,
        t.pipeline.augment_copies,
        t.datasets.join(", ")
    );
    md.push_str("| net | input | epochs | samples seen | training + validation | validation accuracy | score (ours) | laps | score (paper) |\n|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in &t.rows {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {:.0} s | {} | {:.1} ± {:.1} | {} | {:.1} |\n",
            name(r.arch),
            if r.input == InputMode::Rgb { "RGB" } else { "gray" },
            r.epochs_run,
            r.samples_seen,
            r.train_seconds,
            r.validation_accuracy.map_or("n/a".into(), |a| format!("{:.1}%", 100.0 * a)),
            r.mean,
            r.std,
            r.laps_finished,
            r.paper
        ));
    }
    md
}

fn write(out: &std::path::Path, t: &Table) -> anyhow::Result<()> {
    crate::data::files::write_atomic(&out.join("table3.json"), serde_json::to_string_pretty(t)?.as_bytes())?;
    crate::data::files::write_atomic(&out.join("table3.md"), markdown(t).as_bytes())?;
    Ok(())
}
