//! Training and checkpoints on a tiny recorded dataset (a few epochs, never a full run).

use candle_core::Device;
use pitlane::data::pipeline::{self, Loaded, PipelineSettings};
use pitlane::learn::checkpoint;
use pitlane::learn::nets::{Arch, InputMode, NetSpec};
use pitlane::learn::train::{self, TrainSettings};

const SPEC: NetSpec = NetSpec { arch: Arch::Mynet, input: InputMode::Gray, sensors: true };

fn settings(out: std::path::PathBuf) -> (Loaded, pipeline::Plan, TrainSettings) {
    let data = crate::pipeline::dataset().clone();
    let loaded = Loaded::read(std::slice::from_ref(&data), &|_| {}).unwrap();
    let p = PipelineSettings { augment_copies: 1, validation_fraction: 0.25, ..PipelineSettings::default() };
    let plan = pipeline::plan(&loaded, &p);
    let t = TrainSettings {
        spec: SPEC,
        epochs: 4,
        batch: 32,
        lr: 1e-3,
        seed: 1,
        pipeline: p,
        resume: None,
        out,
        dataset_fingerprint: train::fingerprint(std::slice::from_ref(&data)).unwrap(),
        datasets: vec![data.display().to_string()],
        time_budget: None,
    };
    (loaded, plan, t)
}

#[test]
fn training_lowers_the_loss_and_keeps_the_best_checkpoint() {
    let dir = crate::dataset::scratch("train");
    let (loaded, plan, t) = settings(dir.join("m.safetensors"));
    let mut batches = 0;
    let reports = train::train(&loaded, &plan, &t, &mut |p| {
        if let train::Progress::Batch { .. } = p {
            batches += 1;
        }
    })
    .unwrap();
    assert_eq!(reports.len(), 4);
    assert_eq!(batches, 4 * plan.train.len().div_ceil(32));
    assert!(reports[3].train_loss < reports[0].train_loss, "{:?}", reports.iter().map(|r| r.train_loss).collect::<Vec<_>>());
    let best = reports.iter().rfind(|r| r.saved).unwrap();

    // The checkpoint alone is enough: it rebuilds the net, which scores what training reported.
    let (net, _, meta) = checkpoint::load(&t.out, Some(SPEC)).unwrap();
    assert_eq!(meta.epoch, best.epoch);
    assert_eq!(meta.classes[5], "Accelerate");
    assert_eq!(meta.pipeline, t.pipeline);
    assert_eq!(meta.dataset_fingerprint, t.dataset_fingerprint);
    let (loss, accuracy, confusion) = train::evaluate(&net, SPEC, &loaded, &plan.validation, &t.pipeline, 32).unwrap();
    assert_eq!(Some(accuracy), meta.validation_accuracy);
    assert!((loss - meta.validation_loss.unwrap()).abs() < 1e-6);
    assert_eq!(confusion, best.confusion);
    let (again, _, _) = checkpoint::load(&t.out, None).unwrap();
    let (images, sensors, _) = train::batch(&loaded, &plan.validation[..4], &t.pipeline, t.spec.input, &Device::Cpu).unwrap();
    let a = net.forward(&images, Some(&sensors), false).unwrap().to_vec2::<f32>().unwrap();
    let b = again.forward(&images, Some(&sensors), false).unwrap().to_vec2::<f32>().unwrap();
    assert_eq!(a, b, "identical logits after a round trip");

    // Resuming starts from the stored weights.
    let resumed = TrainSettings { resume: Some(t.out.clone()), epochs: 1, out: dir.join("resumed.safetensors"), ..t.clone() };
    let r = train::train(&loaded, &plan, &resumed, &mut |_| {}).unwrap();
    assert!(r[0].train_loss < reports[0].train_loss, "resumed training does not start from scratch");
}

#[test]
fn broken_or_mismatched_checkpoints_are_refused_with_reasons() {
    let dir = crate::dataset::scratch("train-bad");
    let (loaded, plan, mut t) = settings(dir.join("m.safetensors"));
    t.epochs = 1;
    train::train(&loaded, &plan, &t, &mut |_| {}).unwrap();
    let err = |path: &std::path::Path, spec: Option<NetSpec>| checkpoint::load(path, spec).err().map(|e| e.to_string()).unwrap_or_default();
    let wrong = NetSpec { arch: Arch::Alexnet, ..SPEC };
    assert!(err(&t.out, Some(wrong)).contains("Alexnet"), "{}", err(&t.out, Some(wrong)));
    let bytes = std::fs::read(&t.out).unwrap();
    let cut = dir.join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(!err(&cut, None).is_empty());
    let junk = dir.join("junk.safetensors");
    std::fs::write(&junk, b"not a checkpoint").unwrap();
    assert!(err(&junk, None).contains("not a safetensors file"), "{}", err(&junk, None));
    let plain = dir.join("plain.safetensors");
    let t0 = candle_core::Tensor::zeros(3, candle_core::DType::F32, &Device::Cpu).unwrap();
    candle_core::safetensors::save(&std::collections::HashMap::from([("w", t0)]), &plain).unwrap();
    assert!(err(&plain, None).contains("pitlane train"), "{}", err(&plain, None));
    assert!(err(&dir.join("missing.safetensors"), None).contains("missing.safetensors"));
}

#[test]
fn pitlane_train_writes_a_checkpoint_and_curves_to_rerun() {
    let dir = crate::dataset::scratch("train-cli");
    let data = crate::pipeline::dataset();
    let (ckpt, rrd) = (dir.join("m.safetensors"), dir.join("train.rrd"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pitlane"))
        .args([
            "train",
            "--data",
            data.to_str().unwrap(),
            "--arch",
            "mynet",
            "--input",
            "gray",
            "--epochs",
            "2",
            "--batch",
            "64",
            "--lr",
            "1e-3",
            "--augment",
            "1",
            "--validation",
            "0.25",
        ])
        .args(["--out", ckpt.to_str().unwrap(), "--rerun", &format!("save={}", rrd.display())])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("epoch 2: train loss") && err.contains("validation confusion"), "{err}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("validation accuracy"));
    let (_, _, meta) = checkpoint::load(&ckpt, None).unwrap();
    assert_eq!(meta.spec, SPEC);
    let rrd = crate::telemetry::read_rrd(&rrd);
    let run = &rrd.recordings["train/m"];
    let batches = 2 * 300usize.div_ceil(64); // 3 training episodes × 100 frames, before the Accelerate drop
    assert!(run["train/loss"].1 <= batches && run["train/loss"].1 >= 2, "{run:?}");
    assert_eq!(run["train/validation_accuracy"].1, 2, "one point per epoch");
    assert!(run["dataset/balance/balanced"].0.contains("BarChart"));
}
