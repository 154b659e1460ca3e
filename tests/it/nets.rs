//! The paper's nets: shapes, the sensor switch, and learning on a tiny batch.

use candle_core::{DType, Device, Tensor};
use candle_core::{Module, Var};
use candle_nn::{Optimizer, VarBuilder, VarMap};
use pitlane::learn::adam::Adam;
use pitlane::learn::conv::{ConvRelu, ConvShape};
use pitlane::learn::dropout::Dropout;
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
    let mut opt = Adam::new(vars.all_vars(), 1e-3);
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

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    assert_eq!(a.dims(), b.dims());
    (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar::<f32>().unwrap()
}

#[test]
fn the_im2col_convolution_matches_candles_conv2d_forward_and_backward() {
    let dev = Device::Cpu;
    // Odd sizes, strides and padding. In the unpadded cases the stride leaves the last rows or
    // columns uncovered, as 96x96 does for MyNet's first layer (5x5, stride 4): candle's backward
    // cannot size that input gradient, so it runs on the covered part, and ours must give the
    // uncovered pixels a zero gradient.
    for (cin, cout, h, w, shape) in [
        (3, 4, 13, 11, ConvShape { kernel: 3, stride: 2, padding: 1 }),
        (2, 5, 17, 19, ConvShape { kernel: 5, stride: 4, padding: 0 }),
        (3, 2, 9, 9, ConvShape { kernel: 3, stride: 1, padding: 1 }),
        (1, 3, 12, 9, ConvShape { kernel: 4, stride: 3, padding: 2 }),
        (3, 16, 96, 96, ConvShape { kernel: 5, stride: 4, padding: 0 }),
    ] {
        let vars = VarMap::new();
        let layer = ConvRelu::new(cin, cout, shape, VarBuilder::from_varmap(&vars, DType::F32, &dev)).unwrap();
        let input = Var::from_tensor(&Tensor::randn(0f32, 1f32, (3, cin, h, w), &dev).unwrap()).unwrap();
        let covered = |size: usize| if shape.padding == 0 { (size - shape.kernel) / shape.stride * shape.stride + shape.kernel } else { size };
        let (hc, wc) = (covered(h), covered(w));
        let cropped = Var::from_tensor(&input.narrow(2, 0, hc).unwrap().narrow(3, 0, wc).unwrap()).unwrap();

        let ours = layer.forward(&input).unwrap();
        let theirs = cropped
            .conv2d(layer.weight(), shape.padding, shape.stride, 1, 1)
            .unwrap()
            .broadcast_add(&layer.bias().reshape((1, cout, 1, 1)).unwrap())
            .unwrap()
            .relu()
            .unwrap();
        assert!(max_diff(&ours, &theirs) < 1e-4, "forward {shape:?}");

        let r = Tensor::randn(0f32, 1f32, ours.dims(), &dev).unwrap();
        let g_ours = (&ours * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let g_theirs = (&theirs * &r).unwrap().sum_all().unwrap().backward().unwrap();
        for (what, t) in [("kernel", layer.weight()), ("bias", layer.bias())] {
            let (a, b) = (g_ours.get(t).unwrap(), g_theirs.get(t).unwrap());
            assert!(max_diff(a, b) < 1e-3, "{what} gradient {shape:?}: {}", max_diff(a, b));
        }
        let g_input = g_ours.get(&input).unwrap();
        let inside = g_input.narrow(2, 0, hc).unwrap().narrow(3, 0, wc).unwrap();
        assert!(max_diff(&inside, g_theirs.get(&cropped).unwrap()) < 1e-3, "input gradient {shape:?}");
        let zero = |t: Tensor| t.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap() == 0.0;
        assert!(hc == h || zero(g_input.narrow(2, hc, h - hc).unwrap()), "uncovered rows have no gradient {shape:?}");
        assert!(wc == w || zero(g_input.narrow(3, wc, w - wc).unwrap()), "uncovered columns have no gradient {shape:?}");
    }
}

#[test]
fn max_pooling_matches_candle_and_trains_through_overlapping_windows() {
    let dev = Device::Cpu;
    let x = Var::from_tensor(&Tensor::randn(0f32, 1f32, (2, 3, 12, 12), &dev).unwrap()).unwrap();
    // Windows as large as the stride: the forward pass is candle's. The gradient of a max is
    // the output's gradient at the winner and 0 elsewhere. (candle's own backward scales it by
    // 1/k², the share of one winner in the window's average, so it is not the reference here.)
    let ours = pitlane::learn::pool::max_pool(&x, 2, 2).unwrap();
    assert_eq!(max_diff(&ours, &x.max_pool2d(2).unwrap()), 0.0);
    let r = Tensor::randn(0f32, 1f32, ours.dims(), &dev).unwrap();
    let g = (&ours * &r).unwrap().sum_all().unwrap().backward().unwrap().get(&x).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let r = r.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let mut nonzero: Vec<f32> = g.iter().copied().filter(|v| *v != 0.0).collect();
    let mut expected = r.clone();
    nonzero.sort_by(f32::total_cmp);
    expected.sort_by(f32::total_cmp);
    assert_eq!(nonzero, expected, "each output's gradient lands on exactly one input");
    // AlexNet's 3x3 windows with stride 2 overlap (and cover 11x11 exactly); candle has no
    // backward for them. The forward matches candle's; each output's gradient lands on its
    // window's maximum only.
    let x = Var::from_tensor(&Tensor::randn(0f32, 1f32, (2, 3, 11, 11), &dev).unwrap()).unwrap();
    let ours = pitlane::learn::pool::max_pool(&x, 3, 2).unwrap();
    assert_eq!(ours.dims(), &[2, 3, 5, 5]);
    assert_eq!(max_diff(&ours, &x.max_pool2d_with_stride(3, 2).unwrap()), 0.0);
    let x12 = Tensor::zeros((1, 1, 12, 12), DType::F32, &dev).unwrap();
    assert_eq!(pitlane::learn::pool::max_pool(&x12, 3, 2).unwrap().dims(), &[1, 1, 5, 5], "windows that do not fit are dropped");
    let g = ours.sum_all().unwrap().backward().unwrap().get(&x).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(g.iter().sum::<f32>(), 2.0 * 3.0 * 25.0, "one unit of gradient per output");
    let values = x.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let plane = &values[..121];
    let top = plane.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let at = plane.iter().position(|v| *v == top).unwrap();
    assert!(g[at] >= 1.0, "the plane's maximum wins every window it is in");
}

#[test]
fn alexnet_and_vgg_take_a_training_step() {
    let dev = Device::Cpu;
    for arch in [Arch::Alexnet, Arch::Vgg16] {
        let (n, vars) = net(NetSpec { arch, input: InputMode::Gray, sensors: true });
        let images = Tensor::rand(0f32, 1f32, (2, 1, 96, 96), &dev).unwrap();
        let sensors = Tensor::rand(-1f32, 1f32, (2, 7), &dev).unwrap();
        let labels = Tensor::new(&[0u32, 5], &dev).unwrap();
        let data = vars.data().lock().unwrap().clone();
        let snapshot = |name: &str| data[name].flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let first = if arch == Arch::Alexnet { "conv1.weight" } else { "conv0.weight" };
        let before = (snapshot(first), snapshot("out.weight"));
        let mut opt = Adam::new(vars.all_vars(), 1e-3);
        opt.backward_step(&candle_nn::loss::cross_entropy(&n.forward(&images, Some(&sensors), true).unwrap(), &labels).unwrap()).unwrap();
        assert_ne!(before.0, snapshot(first), "{arch:?}: the first convolution learns (the gradient flows through every pool)");
        assert_ne!(before.1, snapshot("out.weight"), "{arch:?}: the output layer learns");
    }
}

#[test]
fn the_first_convolution_skips_the_gradient_of_its_data() {
    let dev = Device::Cpu;
    let vars = VarMap::new();
    let layer = ConvRelu::new(3, 4, ConvShape { kernel: 5, stride: 4, padding: 0 }, VarBuilder::from_varmap(&vars, DType::F32, &dev)).unwrap();
    let images = Tensor::rand(0f32, 1f32, (2, 3, 96, 96), &dev).unwrap();
    let grads = layer.forward(&images).unwrap().sum_all().unwrap().backward().unwrap();
    assert!(grads.get(&images).is_none(), "no gradient for the data");
    assert!(grads.get(layer.weight()).is_some() && grads.get(layer.bias()).is_some());
}

#[test]
fn dropout_drops_its_share_scales_the_rest_and_masks_the_gradient_alike() {
    let dev = Device::Cpu;
    let drop = Dropout::new(0.2, 7);
    let x = Var::from_tensor(&Tensor::ones((64, 16, 23, 23), DType::F32, &dev).unwrap()).unwrap();
    let y = drop.forward(&x, true).unwrap();
    let values = y.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let dropped = values.iter().filter(|v| **v == 0.0).count() as f64 / values.len() as f64;
    assert!((dropped - 0.2).abs() < 0.005, "dropped {dropped}");
    assert!(values.iter().all(|v| *v == 0.0 || (*v - 1.25).abs() < 1e-6), "kept values scaled by 1/(1-p)");
    // d(sum y)/dx is the mask itself: the same elements, the same scale.
    let grad = y.sum_all().unwrap().backward().unwrap().get(&x).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(grad, values);
    // A second call draws a different mask; evaluation is the identity.
    assert_ne!(drop.forward(&x, true).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap(), values);
    assert_eq!(max_diff(&drop.forward(&x, false).unwrap(), &x), 0.0);
}

#[test]
fn adam_takes_the_same_steps_as_candles_adamw_without_decay() {
    let dev = Device::Cpu;
    let start = Tensor::randn(0f32, 1f32, (5, 3), &dev).unwrap();
    let target = Tensor::randn(0f32, 1f32, (5, 3), &dev).unwrap();
    let (a, b) = (Var::from_tensor(&start).unwrap(), Var::from_tensor(&start).unwrap());
    let mut ours = Adam::new(vec![a.clone()], 0.05);
    let mut theirs = candle_nn::AdamW::new(vec![b.clone()], candle_nn::ParamsAdamW { lr: 0.05, weight_decay: 0.0, ..Default::default() }).unwrap();
    let loss = |v: &Var| (v.as_tensor() - &target).unwrap().sqr().unwrap().sum_all().unwrap();
    for _ in 0..20 {
        ours.backward_step(&loss(&a)).unwrap();
        theirs.backward_step(&loss(&b)).unwrap();
    }
    assert!(max_diff(a.as_tensor(), b.as_tensor()) < 1e-5);
    assert!(loss(&a).to_scalar::<f32>().unwrap() < 0.5 * start.sub(&target).unwrap().sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap());
}

#[test]
fn a_seeded_net_starts_from_the_same_weights_with_candles_distributions() {
    let spec = NetSpec { arch: Arch::Mynet, input: InputMode::Rgb, sensors: true };
    let weights = |seed: u64| {
        let vars = VarMap::new();
        Net::new(spec, pitlane::learn::init::seeded(&vars, seed)).unwrap();
        let data = vars.data().lock().unwrap();
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        names.iter().map(|n| (n.to_string(), data[*n].flatten_all().unwrap().to_vec1::<f32>().unwrap())).collect::<Vec<_>>()
    };
    let (a, b, c) = (weights(3), weights(3), weights(4));
    assert_eq!(a, b, "the same seed, the same weights");
    assert_ne!(a, c, "another seed, other weights");
    let get = |name: &str| a.iter().find(|(n, _)| n == name).unwrap().1.clone();
    // conv1: Kaiming normal over a fan-in of 3·5·5 (std = √2/√75 ≈ 0.163); its bias uniform in ±1/√3.
    let w = get("conv1.weight");
    let std = (w.iter().map(|v| v * v).sum::<f32>() / w.len() as f32).sqrt();
    assert!((std - (2.0f32 / 75.0).sqrt()).abs() < 0.03, "std {std}");
    assert!(get("conv1.bias").iter().all(|v| v.abs() <= 1.0 / 3f32.sqrt()));
    assert_eq!(params_of(&a), 504_679);
}

fn params_of(weights: &[(String, Vec<f32>)]) -> usize {
    weights.iter().map(|(_, w)| w.len()).sum()
}

#[test]
fn mynets_written_out_step_computes_what_candles_autograd_does() {
    use pitlane::learn::step::{GradientSource, MyNetStep};
    let dev = Device::Cpu;
    for (input, sensors) in [(InputMode::Rgb, true), (InputMode::Gray, true), (InputMode::Gray, false)] {
        let spec = NetSpec { arch: Arch::Mynet, input, sensors };
        // Two identical nets (seeded weights, dropout masks keyed alike): one trained by the
        // written-out step, one by candle's autograd.
        let (ours_vars, theirs_vars) = (VarMap::new(), VarMap::new());
        let ours = Net::new(spec, pitlane::learn::init::seeded(&ours_vars, 11)).unwrap();
        let theirs = Net::new(spec, pitlane::learn::init::seeded(&theirs_vars, 11)).unwrap();
        let Net::MyNet(ours_mynet) = &ours else { unreachable!() };
        let (mut ours_opt, mut theirs_opt) = (Adam::new(ours_vars.all_vars(), 1e-3), Adam::new(theirs_vars.all_vars(), 1e-3));
        let mut step = MyNetStep::new();
        for round in 0..2 {
            let n = 5 + round;
            let images = Tensor::rand(0f32, 1f32, (n, input.channels(), 96, 96), &dev).unwrap();
            let s = Tensor::rand(-1f32, 1f32, (n, 7), &dev).unwrap();
            let labels: Vec<u32> = (0..n as u32).map(|i| (i * 3) % 7).collect();
            let out = step
                .run(
                    ours_mynet,
                    &images.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                    sensors.then(|| s.flatten_all().unwrap().to_vec1::<f32>().unwrap()).as_deref(),
                    &labels,
                )
                .unwrap();
            let logits = theirs.forward(&images, sensors.then_some(&s), true).unwrap();
            let loss = candle_nn::loss::cross_entropy(&logits, &Tensor::new(labels.as_slice(), &dev).unwrap()).unwrap();
            let grads = loss.backward().unwrap();
            let context = format!("{input:?} sensors {sensors} step {round}");
            assert!((out.loss - loss.to_scalar::<f32>().unwrap()).abs() < 1e-5, "{context}: loss {} vs {loss}", out.loss);
            assert_eq!(out.predicted, logits.argmax(1).unwrap().to_vec1::<u32>().unwrap(), "{context}");
            let (ours_data, theirs_data) = (ours_vars.data().lock().unwrap(), theirs_vars.data().lock().unwrap());
            assert_eq!(ours_data.len(), if sensors { 10 } else { 8 });
            for (name, var) in ours_data.iter() {
                let ours_grad = out.gradients.gradient(var.as_tensor()).unwrap().unwrap_or_else(|| panic!("{context}: no gradient for {name}"));
                let theirs_grad = grads.get(&theirs_data[name]).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let scale = theirs_grad.iter().fold(1e-6f32, |m, g| m.max(g.abs()));
                let worst = ours_grad.iter().zip(&theirs_grad).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
                assert!(worst <= 1e-4 * scale, "{context}: {name} gradient off by {worst} (largest {scale})");
            }
            drop((ours_data, theirs_data));
            ours_opt.step(&out.gradients).unwrap();
            theirs_opt.step(&grads).unwrap();
            // After an Adam step on each, the weights agree. Adam divides each gradient by its
            // own running magnitude, so where a gradient is within rounding of zero its weight's
            // step (up to lr) amplifies the rounding: a few weights in ten thousand may differ by
            // up to lr. A gradient handed to the wrong weight would move nearly all of them.
            let theirs_data = theirs_vars.data().lock().unwrap();
            for (name, var) in ours_vars.data().lock().unwrap().iter() {
                let a = var.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let b = theirs_data[name].as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let off: Vec<(usize, f32, f32)> =
                    a.iter().zip(&b).enumerate().filter(|(_, (x, y))| (*x - *y).abs() >= 1e-5).map(|(i, (x, y))| (i, *x, *y)).collect();
                let (few, small) = (off.len() <= 1 + a.len() / 2_000, off.iter().all(|(_, x, y)| (x - y).abs() <= 2.0 * 1e-3));
                assert!(few && small, "{context}: {name}: {} of {} off, e.g. {:?}", off.len(), a.len(), &off[..off.len().min(5)]);
                // The next step starts both nets from the same weights, so that its loss and
                // gradients compare to rounding rather than through those few weights.
                theirs_data[name].set(var.as_tensor()).unwrap();
            }
        }
    }
}

#[test]
fn mynets_written_out_step_refuses_a_malformed_batch() {
    use pitlane::learn::step::MyNetStep;
    let (net, _) = net(NetSpec { arch: Arch::Mynet, input: InputMode::Gray, sensors: true });
    let Net::MyNet(n) = &net else { unreachable!() };
    let image = vec![0.5f32; 96 * 96];
    let mut step = MyNetStep::new();
    let err = |r: candle_core::Result<_>| r.err().map(|e: candle_core::Error| e.to_string()).unwrap_or_default();
    assert!(err(step.run(n, &image, Some(&[0.0; 7]), &[7]).map(drop)).contains("label 7"));
    assert!(err(step.run(n, &image[1..], Some(&[0.0; 7]), &[0]).map(drop)).contains("image values"));
    assert!(err(step.run(n, &image, None, &[0]).map(drop)).contains("pass the 7 sensors"));
    assert!(err(step.run(n, &image, Some(&[0.0; 6]), &[0]).map(drop)).contains("sensor values"));
    assert!(step.run(n, &image, Some(&[0.0; 7]), &[0]).unwrap().loss.is_finite());
}

#[test]
fn every_nets_inference_gives_the_logits_of_its_forward_pass() {
    let dev = Device::Cpu;
    for (arch, input, sensors) in [(Arch::Mynet, InputMode::Rgb, true), (Arch::Mynet, InputMode::Gray, false), (Arch::Alexnet, InputMode::Gray, true)] {
        let (n, _) = net(NetSpec { arch, input, sensors });
        for batch in [1, 3] {
            let images = Tensor::rand(0f32, 1f32, (batch, input.channels(), 96, 96), &dev).unwrap();
            let s = Tensor::rand(-1f32, 1f32, (batch, 7), &dev).unwrap();
            let s = sensors.then_some(&s);
            let (fast, reference) = (n.infer(&images, s).unwrap(), n.forward(&images, s, false).unwrap());
            assert_eq!(fast.dims(), &[batch, 7]);
            assert!(max_diff(&fast, &reference) < 1e-4, "{arch:?} {input:?} batch {batch}: {}", max_diff(&fast, &reference));
        }
        // One image cut from a batch (a view with an offset) reads the right pixels.
        let images = Tensor::rand(0f32, 1f32, (2, input.channels(), 96, 96), &dev).unwrap();
        let s = Tensor::rand(-1f32, 1f32, (2, 7), &dev).unwrap();
        let (second, second_s) = (images.narrow(0, 1, 1).unwrap(), s.narrow(0, 1, 1).unwrap());
        let s1 = sensors.then_some(&second_s);
        assert!(max_diff(&n.infer(&second, s1).unwrap(), &n.forward(&second.contiguous().unwrap(), s1, false).unwrap()) < 1e-4);
    }
}
