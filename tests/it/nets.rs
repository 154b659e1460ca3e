//! The paper's nets: shapes, the sensor switch, and learning on a tiny batch.

use candle_core::{DType, Device, Tensor};
use candle_nn::{Optimizer, VarBuilder, VarMap};
use pitlane::learn::nets::{Arch, InputMode, Net, NetSpec};

fn net(spec: NetSpec) -> (Net, VarMap) {
    let vars = VarMap::new();
    let vb = VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu);
    (Net::new(spec, vb).unwrap(), vars)
}

fn params(vars: &VarMap) -> usize {
    vars.all_vars().iter().map(|v| v.elem_count()).sum()
}

#[test]
fn every_net_maps_96x96_images_and_sensors_to_7_logits() {
    let dev = Device::Cpu;
    for arch in [Arch::Mynet, Arch::Alexnet, Arch::Vgg16] {
        for input in [InputMode::Rgb, InputMode::Gray] {
            let (n, _) = net(NetSpec { arch, input, sensors: true });
            let images = Tensor::rand(0f32, 1f32, (2, input.channels(), 96, 96), &dev).unwrap();
            let sensors = Tensor::rand(-1f32, 1f32, (2, 7), &dev).unwrap();
            let logits = n.forward(&images, Some(&sensors), false).unwrap();
            assert_eq!(logits.dims(), &[2, 7], "{arch:?} {input:?}");
            assert!(n.forward(&images, None, false).is_err(), "{arch:?} needs its sensors");
        }
    }
}

#[test]
fn mynet_is_table_2_and_runs_image_only_for_the_ablation() {
    let (with, vars) = net(NetSpec { arch: Arch::Mynet, input: InputMode::Rgb, sensors: true });
    // conv1 5·5·3·16+16, conv2 3·3·16·32+32, sensors 7·16+16, dense (3872+16)·128+128, out 128·7+7.
    assert_eq!(params(&vars), 1216 + 4640 + 128 + 497_792 + 903);
    let (without, vars) = net(NetSpec { arch: Arch::Mynet, input: InputMode::Gray, sensors: false });
    assert_eq!(params(&vars), 416 + 4640 + 3872 * 128 + 128 + 903);
    let images = Tensor::zeros((3, 1, 96, 96), DType::F32, &Device::Cpu).unwrap();
    assert_eq!(without.forward(&images, None, false).unwrap().dims(), &[3, 7]);
    let rgb = Tensor::zeros((1, 3, 96, 96), DType::F32, &Device::Cpu).unwrap();
    let sensors = Tensor::zeros((1, 7), DType::F32, &Device::Cpu).unwrap();
    // Dropout only while training: inference is deterministic.
    let a = with.forward(&rgb, Some(&sensors), false).unwrap().to_vec2::<f32>().unwrap();
    let b = with.forward(&rgb, Some(&sensors), false).unwrap().to_vec2::<f32>().unwrap();
    assert_eq!(a, b);
}

#[test]
fn mynet_overfits_a_small_batch() {
    let dev = Device::Cpu;
    let (n, vars) = net(NetSpec { arch: Arch::Mynet, input: InputMode::Gray, sensors: true });
    let images = Tensor::rand(0f32, 1f32, (16, 1, 96, 96), &dev).unwrap();
    let sensors = Tensor::rand(-1f32, 1f32, (16, 7), &dev).unwrap();
    let labels = Tensor::new(&[0u32, 1, 2, 3, 4, 5, 6, 0, 1, 2, 3, 4, 5, 6, 5, 5], &dev).unwrap();
    let mut opt = candle_nn::AdamW::new(vars.all_vars(), candle_nn::ParamsAdamW { lr: 1e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
    let loss = |train: bool| candle_nn::loss::cross_entropy(&n.forward(&images, Some(&sensors), train).unwrap(), &labels).unwrap();
    let first = loss(false).to_scalar::<f32>().unwrap();
    for _ in 0..60 {
        opt.backward_step(&loss(true)).unwrap();
    }
    let last = loss(false).to_scalar::<f32>().unwrap();
    assert!(last < first * 0.2, "loss {first} → {last}");
    let predicted = n.forward(&images, Some(&sensors), false).unwrap().argmax(1).unwrap().to_vec1::<u32>().unwrap();
    assert_eq!(predicted, labels.to_vec1::<u32>().unwrap(), "the batch is learnt by heart");
}
