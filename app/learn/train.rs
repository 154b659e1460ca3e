//! The training loop: Adam on cross-entropy over the pipeline's samples, validation with a
//! per-class confusion matrix every epoch, and the best checkpoint kept. Progress goes through
//! a callback (the CLI draws a progress bar; `learn` knows no terminal or Rerun).

use super::adam::Adam;
use super::checkpoint::{self, CheckpointMeta};
use super::nets::{CLASSES, InputMode, Net, NetSpec};
use super::step::MyNetStep;
use crate::data::pipeline::{self, Loaded, PipelineSettings, Plan, Sample};
use crate::sim::consts::{STATE_H, STATE_W};
use crate::sim::rng::Pcg64;
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Clone, Debug)]
pub struct TrainSettings {
    pub spec: NetSpec,
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
    pub pipeline: PipelineSettings,
    /// Continue from these weights.
    pub resume: Option<PathBuf>,
    pub out: PathBuf,
    pub dataset_fingerprint: String,
    pub datasets: Vec<String>,
    /// Stop after the batch that passes this much training time (the epoch is then validated
    /// and kept as usual); `None`: all epochs.
    pub time_budget: Option<std::time::Duration>,
}

#[derive(Clone, Debug, Serialize)]
pub struct EpochReport {
    pub epoch: usize,
    pub train_loss: f64,
    pub train_accuracy: f64,
    pub validation_loss: Option<f64>,
    pub validation_accuracy: Option<f64>,
    /// `confusion[true][predicted]` on the validation split.
    pub confusion: [[u64; CLASSES]; CLASSES],
    pub samples_per_second: f64,
    /// Training samples this epoch went through (all of them, unless the time budget ran out).
    pub samples: usize,
    /// This epoch's checkpoint is the best so far (and was written).
    pub saved: bool,
}

pub enum Progress<'a> {
    Batch { epoch: usize, done: usize, total: usize, loss: f64, accuracy: f64, samples_per_second: f64 },
    Epoch(&'a EpochReport),
}

/// A batch as the nets take it: images `(N, C, 96, 96)` in [0, 1], sensors `(N, 7)` (normalised
/// when the pipeline says so) and class labels.
#[derive(Clone)]
pub struct Batch {
    pub channels: usize,
    pub images: Vec<f32>,
    pub sensors: Vec<f32>,
    pub labels: Vec<u32>,
}

impl Batch {
    pub fn new(loaded: &Loaded, samples: &[Sample], s: &PipelineSettings, input: InputMode) -> Batch {
        let channels = input.channels();
        let grayscale = input == InputMode::Gray;
        let plane = channels * pipeline::SIDE * pipeline::SIDE;
        let mut images = vec![0f32; samples.len() * plane];
        images.par_chunks_mut(plane).zip(samples.par_iter()).for_each_init(Vec::new, |buf, (out, sample)| {
            buf.clear();
            pipeline::picture(loaded, sample, grayscale, buf);
            out.copy_from_slice(buf);
        });
        let sensors = samples
            .iter()
            .flat_map(|x| {
                let raw = pipeline::sensors(loaded, x);
                if s.normalise_sensors { loaded.normalisation.apply(&raw) } else { raw }
            })
            .collect();
        let labels = samples.iter().map(|x| pipeline::label(loaded, x).index() as u32).collect();
        Batch { channels, images, sensors, labels }
    }

    pub fn len(&self) -> usize {
        self.labels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Images, sensors and labels as tensors.
    pub fn into_tensors(self, device: &Device) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let n = self.len();
        Ok((
            Tensor::from_vec(self.images, (n, self.channels, pipeline::SIDE, pipeline::SIDE), device)?,
            Tensor::from_vec(self.sensors, (n, 7), device)?,
            Tensor::from_vec(self.labels, n, device)?,
        ))
    }
}

/// Images, sensors and labels of a batch as tensors.
pub fn batch(loaded: &Loaded, samples: &[Sample], s: &PipelineSettings, input: InputMode, device: &Device) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
    Batch::new(loaded, samples, s, input).into_tensors(device)
}

/// How a training step gets its gradients: MyNet's written-out step ([`super::step`]), or
/// candle's autograd for the other nets.
pub enum Backprop {
    Autograd,
    MyNet(Box<MyNetStep>),
}

impl Backprop {
    pub fn for_net(net: &Net) -> Backprop {
        match net {
            Net::MyNet(_) => Backprop::MyNet(Box::new(MyNetStep::new())),
            _ => Backprop::Autograd,
        }
    }

    /// One optimisation step on `batch` (dropout on): the mean loss and the predicted classes.
    pub fn step(&mut self, net: &Net, spec: NetSpec, batch: &Batch, opt: &mut Adam) -> candle_core::Result<(f32, Vec<u32>)> {
        match (self, net) {
            (Backprop::MyNet(step), Net::MyNet(n)) => {
                let out = step.run(n, &batch.images, spec.sensors.then_some(batch.sensors.as_slice()), &batch.labels)?;
                opt.step(&out.gradients)?;
                Ok((out.loss, out.predicted))
            }
            _ => {
                // (A copy: the caller keeps the batch's labels.)
                let (images, sensors, labels) = batch.clone().into_tensors(&Device::Cpu)?;
                let logits = net.forward(&images, spec.sensors.then_some(&sensors), true)?;
                let loss = candle_nn::loss::cross_entropy(&logits, &labels)?;
                opt.backward_step(&loss)?;
                Ok((loss.to_scalar::<f32>()?, logits.argmax(1)?.to_vec1::<u32>()?))
            }
        }
    }
}

/// Loss, accuracy and confusion of `net` on `samples` (no dropout).
pub fn evaluate(
    net: &Net,
    spec: NetSpec,
    loaded: &Loaded,
    samples: &[Sample],
    s: &PipelineSettings,
    batch_size: usize,
) -> candle_core::Result<(f64, f64, [[u64; CLASSES]; CLASSES])> {
    let mut confusion = [[0u64; CLASSES]; CLASSES];
    let (mut loss_sum, mut correct) = (0.0, 0usize);
    for chunk in samples.chunks(batch_size.max(1)) {
        let (images, sensors, labels) = batch(loaded, chunk, s, spec.input, &Device::Cpu)?;
        let logits = net.infer(&images, spec.sensors.then_some(&sensors))?;
        loss_sum += f64::from(candle_nn::loss::cross_entropy(&logits, &labels)?.to_scalar::<f32>()?) * chunk.len() as f64;
        let predicted = logits.argmax(1)?.to_vec1::<u32>()?;
        for (p, t) in predicted.iter().zip(labels.to_vec1::<u32>()?) {
            confusion[t as usize][*p as usize] += 1;
            correct += usize::from(*p == t);
        }
    }
    let n = samples.len().max(1) as f64;
    Ok((loss_sum / n, correct as f64 / n, confusion))
}

pub fn train(loaded: &Loaded, plan: &Plan, t: &TrainSettings, progress: &mut dyn FnMut(Progress<'_>)) -> anyhow::Result<Vec<EpochReport>> {
    if plan.train.is_empty() {
        anyhow::bail!("the pipeline left no training samples (too few frames after the zoom-in skip?)");
    }
    let (net, vars) = match &t.resume {
        Some(path) => {
            let (net, vars, _) = checkpoint::load(path, Some(t.spec))?;
            (net, vars)
        }
        None => {
            let vars = VarMap::new();
            let net = Net::new(t.spec, super::init::seeded(&vars, t.seed))?;
            (net, vars)
        }
    };
    let mut opt = Adam::new(vars.all_vars(), t.lr);
    let mut backprop = Backprop::for_net(&net);
    let mut rng = Pcg64::from_seed(t.seed);
    let mut order = plan.train.clone();
    let mut best: Option<f64> = None;
    let mut reports = Vec::new();
    let training_started = Instant::now();
    let over_budget = || t.time_budget.is_some_and(|b| training_started.elapsed() >= b);
    for epoch in 1..=t.epochs {
        if over_budget() {
            break;
        }
        pipeline::shuffle(&mut order, &mut rng);
        let started = Instant::now();
        let (mut loss_sum, mut correct, mut seen) = (0.0, 0usize, 0usize);
        let total = order.len().div_ceil(t.batch);
        for (k, chunk) in order.chunks(t.batch).enumerate() {
            let batch = Batch::new(loaded, chunk, &t.pipeline, t.spec.input);
            let (loss, predicted) = backprop.step(&net, t.spec, &batch, &mut opt)?;
            if !loss.is_finite() {
                anyhow::bail!(
                    "training diverged at epoch {epoch}, batch {} of {total}: the loss is {loss}; nothing more is written ({}): lower --lr (it is {})",
                    k + 1,
                    if best.is_some() { format!("{} holds the best epoch before it", t.out.display()) } else { "no checkpoint was saved".into() },
                    t.lr
                );
            }
            correct += predicted.iter().zip(&batch.labels).filter(|(p, l)| p == l).count();
            loss_sum += f64::from(loss) * chunk.len() as f64;
            seen += chunk.len();
            progress(Progress::Batch {
                epoch,
                done: k + 1,
                total,
                loss: loss_sum / seen as f64,
                accuracy: correct as f64 / seen as f64,
                samples_per_second: seen as f64 / started.elapsed().as_secs_f64().max(1e-9),
            });
            if over_budget() {
                break;
            }
        }
        let samples_per_second = seen as f64 / started.elapsed().as_secs_f64().max(1e-9);
        let train_loss = loss_sum / seen.max(1) as f64;
        let (validation_loss, validation_accuracy, confusion) = if plan.validation.is_empty() {
            (None, None, [[0; CLASSES]; CLASSES])
        } else {
            let (l, a, c) = evaluate(&net, t.spec, loaded, &plan.validation, &t.pipeline, t.batch)?;
            (Some(l), Some(a), c)
        };
        // Best by validation accuracy, or by training loss when nothing is held out.
        let score = validation_accuracy.unwrap_or(-train_loss);
        let saved = best.is_none_or(|b| score > b);
        if saved {
            best = Some(score);
            let meta = CheckpointMeta {
                format: checkpoint::FORMAT.into(),
                spec: t.spec,
                classes: CheckpointMeta::classes(),
                normalisation: if t.pipeline.normalise_sensors { loaded.normalisation } else { Default::default() },
                pipeline: t.pipeline,
                dataset_fingerprint: t.dataset_fingerprint.clone(),
                datasets: t.datasets.clone(),
                epoch,
                validation_accuracy,
                validation_loss,
                train_loss,
            };
            // The loss stayed finite, but a weight can still have overflowed: never write one.
            checkpoint::check_finite(&vars).map_err(|what| anyhow::anyhow!("training diverged at epoch {epoch}: {what}; lower --lr (it is {})", t.lr))?;
            checkpoint::save(&t.out, &vars, &meta)?;
        }
        let report = EpochReport {
            epoch,
            train_loss,
            train_accuracy: correct as f64 / seen.max(1) as f64,
            validation_loss,
            validation_accuracy,
            confusion,
            samples_per_second,
            samples: seen,
            saved,
        };
        progress(Progress::Epoch(&report));
        reports.push(report);
    }
    Ok(reports)
}

/// sha256 over each dataset's `meta/info.json` and episode index: which data a model saw.
pub fn fingerprint(datasets: &[PathBuf]) -> anyhow::Result<String> {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for root in datasets {
        // A folder that is no dataset gets the reader's error, which says so.
        crate::data::lerobot::Dataset::open(root)?;
        for file in ["meta/info.json", "meta/episodes/chunk-000/file-000.parquet"] {
            let path: PathBuf = Path::new(root).join(file);
            h.update(std::fs::read(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?);
        }
    }
    Ok(format!("{:x}", h.finalize()))
}

/// What `pitlane bench train` measures, on random data as the PyTorch anchor does.
#[derive(Clone, Debug, Serialize)]
pub struct TrainBench {
    pub spec: NetSpec,
    pub batch: usize,
    /// Which backward pass the training figure timed: "written-out" (MyNet's) or "autograd".
    pub backprop: &'static str,
    /// Forward + backward + Adam step: batch / median step time, samples per second.
    pub train_samples_per_second: f64,
    /// Median latency of one sample through the net (no dropout), milliseconds.
    pub inference_ms: f64,
    /// Batched inference throughput, samples per second.
    pub inference_samples_per_second: f64,
}

/// `autograd`: time candle's autograd even for MyNet (the path [`Backprop::MyNet`] replaces).
pub fn bench(spec: NetSpec, batch_size: usize, seconds: f64, latency_calls: usize, autograd: bool) -> candle_core::Result<TrainBench> {
    let device = Device::Cpu;
    let vars = VarMap::new();
    let net = Net::new(spec, VarBuilder::from_varmap(&vars, DType::F32, &device))?;
    let mut opt = Adam::new(vars.all_vars(), 1e-5);
    let mut backprop = if autograd { Backprop::Autograd } else { Backprop::for_net(&net) };
    let c = spec.input.channels();
    let images = Tensor::rand(0f32, 1f32, (batch_size, c, STATE_H, STATE_W), &device)?;
    let sensors = Tensor::rand(-1f32, 1f32, (batch_size, 7), &device)?;
    let data = Batch {
        channels: c,
        images: images.flatten_all()?.to_vec1()?,
        sensors: sensors.flatten_all()?.to_vec1()?,
        labels: (0..batch_size as u32).map(|i| i % CLASSES as u32).collect(),
    };
    let s = spec.sensors.then_some(&sensors);
    let mut step = |opt: &mut Adam| backprop.step(&net, spec, &data, opt).map(drop);
    for _ in 0..3 {
        step(&mut opt)?;
    }
    // As the PyTorch anchor counts: batch / median step time.
    let started = Instant::now();
    let mut step_times = Vec::new();
    while started.elapsed().as_secs_f64() < seconds || step_times.len() < 3 {
        let t = Instant::now();
        step(&mut opt)?;
        step_times.push(t.elapsed().as_secs_f64());
    }
    step_times.sort_by(f64::total_cmp);
    let train_samples_per_second = batch_size as f64 / step_times[step_times.len() / 2];

    let one = images.narrow(0, 0, 1)?;
    let one_s = sensors.narrow(0, 0, 1)?;
    let mut times = Vec::with_capacity(latency_calls);
    for _ in 0..latency_calls.max(1) {
        let t = Instant::now();
        net.infer(&one, spec.sensors.then_some(&one_s))?.to_vec2::<f32>()?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let inference_ms = times[times.len() / 2];
    let started = Instant::now();
    let mut batches = 0;
    while started.elapsed().as_secs_f64() < seconds / 2.0 || batches < 3 {
        net.infer(&images, s)?.to_vec2::<f32>()?;
        batches += 1;
    }
    let inference_samples_per_second = (batches * batch_size) as f64 / started.elapsed().as_secs_f64();
    let backprop = if matches!(backprop, Backprop::MyNet(_)) { "written-out" } else { "autograd" };
    Ok(TrainBench { spec, batch: batch_size, backprop, train_samples_per_second, inference_ms, inference_samples_per_second })
}
