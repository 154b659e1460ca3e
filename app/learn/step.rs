//! MyNet's training step written out: forward pass, cross-entropy and backward pass over a batch
//! in plain slices, with the gradients handed to [`Adam`](super::adam::Adam). It computes what
//! candle's autograd computes on [`Net::forward`](super::nets::Net::forward) for MyNet (same
//! weights, same dropout masks; `tests/it/nets.rs` checks the loss and every gradient against it).
//!
//! Why: MyNet's layers are small, and candle's bookkeeping around them cost as much as the
//! arithmetic. Its backward pass zero-fills a gradient for every tensor of the graph before
//! adding into it, takes each ReLU, dropout, reshape and concatenation as a pass of its own, and
//! runs elementwise ops on a thread pool of its own beside rayon's. Here each image goes through
//! both convolutions, their ReLUs and dropouts in one task on the way forward and one on the way
//! back, the buffers are kept from step to step, and the dense layers are one `gemm` each over
//! the batch. AlexNet and VGG16, whose time is all in large convolutions, keep candle's autograd.

use super::conv::{Geometry, Mat, Scratch, matmul, matmul_parallel, through_relu};
use super::dropout::Mask;
use super::f32_elements;
use super::nets::{CLASSES, MyNet};
use crate::sim::consts::{STATE_H, STATE_W};
use candle_core::{Result, Storage, Tensor, TensorId, bail};
use rayon::prelude::*;
use std::borrow::Cow;

/// The gradient of each weight of the net, by the weight's tensor id.
#[derive(Default)]
pub struct Gradients(Vec<(TensorId, Vec<f32>)>);

impl Gradients {
    pub fn get(&self, id: TensorId) -> Option<&[f32]> {
        self.0.iter().find(|(i, _)| *i == id).map(|(_, g)| g.as_slice())
    }
}

/// What [`Adam`](super::adam::Adam) reads a weight's gradient from.
pub trait GradientSource {
    /// The gradient of `weight`, flattened in its element order; `None` if it has none.
    fn gradient(&self, weight: &Tensor) -> Result<Option<Cow<'_, [f32]>>>;
}

impl GradientSource for Gradients {
    fn gradient(&self, weight: &Tensor) -> Result<Option<Cow<'_, [f32]>>> {
        Ok(self.get(weight.id()).map(Cow::Borrowed))
    }
}

impl GradientSource for candle_core::backprop::GradStore {
    fn gradient(&self, weight: &Tensor) -> Result<Option<Cow<'_, [f32]>>> {
        self.get(weight).map(|g| Ok(Cow::Owned(g.flatten_all()?.to_vec1::<f32>()?))).transpose()
    }
}

/// One step's result.
pub struct StepOutput {
    /// Mean cross-entropy over the batch.
    pub loss: f32,
    /// The class each sample's logits rank first.
    pub predicted: Vec<u32>,
    pub gradients: Gradients,
}

/// One image's activations, kept from the forward pass for the backward pass. The column
/// matrices are not kept: the backward pass builds them again. Kept, a batch's would not fit
/// in the cache and cost more to write out and read back than to rebuild.
#[derive(Default)]
struct ImageState {
    /// conv1's output after ReLU and dropout.
    out1: Vec<f32>,
}

/// A convolution's weights as slices, and its geometry for one image.
struct ConvWeights<'a> {
    geometry: Geometry,
    kernel: &'a [f32],
    bias: &'a [f32],
}

/// A linear layer's weights as slices: `weight` is `(out, in)` row-major, as candle stores it.
struct LinearWeights<'a> {
    inputs: usize,
    outputs: usize,
    weight: &'a [f32],
    bias: &'a [f32],
}

/// The buffers of MyNet's training step, kept between steps so that no step allocates or
/// page-faults its activations again.
#[derive(Default)]
pub struct MyNetStep {
    images: Vec<ImageState>,
    /// The dense layer's input, `(N, features [+ sensor features])`.
    joined: Vec<f32>,
    /// The sensor branch's output after its ReLU, `(N, SENSOR_FEATURES)`.
    sensor_features: Vec<f32>,
    hidden: Vec<f32>,
    logits: Vec<f32>,
}

/// A read lock on a tensor's storage (the weights cannot change during a step).
struct Held<'a> {
    storage: candle_core::StorageRef<'a>,
    layout: &'a candle_core::Layout,
}

impl<'a> Held<'a> {
    fn new(t: &'a Tensor) -> Held<'a> {
        let (storage, layout) = t.storage_and_layout();
        Held { storage, layout }
    }

    fn slice(&self) -> Result<&[f32]> {
        match &*self.storage {
            Storage::Cpu(s) => f32_elements(s, self.layout, "MyNet input or weight"),
            _ => bail!("MyNet's training step runs on the CPU"),
        }
    }
}

impl MyNetStep {
    pub fn new() -> MyNetStep {
        MyNetStep::default()
    }

    /// Forward and backward pass of `net` in training mode (dropout on) on a batch:
    /// `images` `(N, C, 96, 96)`, `sensors` `(N, 7)` (normalised; `None` for the image-only
    /// net) and `labels` (class indices).
    pub fn run(&mut self, net: &MyNet, images: &[f32], sensors: Option<&[f32]>, labels: &[u32]) -> Result<StepOutput> {
        let n = labels.len();
        if let Some(&bad) = labels.iter().find(|&&l| l as usize >= CLASSES) {
            bail!("MyNet step: label {bad} is not one of the {CLASSES} classes");
        }
        let weights = net.weights();
        let held: Vec<Held> = weights.iter().map(Held::new).collect();
        let w: Vec<&[f32]> = held.iter().map(Held::slice).collect::<Result<_>>()?;
        let bound = Bound::new(net, &w, images, sensors, n)?;
        let masks = (net.dropout1.next_training_mask(), net.dropout2.next_training_mask());
        self.forward(&bound, images, sensors, n, &masks);
        let Bound { conv1, conv2, dense, out, sensors: sensor_layer, flat, joined } = bound;
        let sensor_layer = sensor_layer.zip(sensors);
        let g1 = conv1.geometry;
        let (image_size, l1) = (g1.image(), g1.cout * g1.positions());

        // The loss, and its gradient with respect to the logits (turned into it in place).
        let (loss, predicted) = softmax_cross_entropy(&mut self.logits, labels);
        let d_logits = &self.logits;

        // Backward through the dense layers.
        let (d_out_w, d_out_b) = linear_weight_grad(&out, n, d_logits, &self.hidden);
        let mut d_hidden = vec![0f32; n * dense.outputs];
        matmul(n, dense.outputs, CLASSES, &mut d_hidden, false, Mat::rows(d_logits, CLASSES), Mat::rows(out.weight, dense.outputs));
        let (d_dense_w, d_dense_b) = linear_weight_grad(&dense, n, &d_hidden, &self.joined);
        let mut d_joined = vec![0f32; n * joined];
        matmul_parallel(n, joined, dense.outputs, &mut d_joined, false, Mat::rows(&d_hidden, dense.outputs), Mat::rows(dense.weight, joined));
        let sensor_grads = sensor_layer.as_ref().map(|(layer, s)| {
            let mut d: Vec<f32> = d_joined.chunks(joined).flat_map(|row| row[flat..].iter().copied()).collect();
            through_relu(&mut d, &self.sensor_features, 1.0);
            linear_weight_grad(layer, n, &d, s)
        });

        // Backward through the convolutions, image by image, summing the kernel gradients.
        let scales = (masks.0.as_ref().map_or(1.0, Mask::scale), masks.1.as_ref().map_or(1.0, Mask::scale));
        let (kk1, kk2) = (g1.patch(), conv2.geometry.patch());
        let o2 = conv2.geometry.cout;
        let zero = || ConvGrads::new(g1.cout, kk1, o2, kk2);
        let grads = self
            .images
            .par_iter()
            .zip(self.joined.par_chunks(joined))
            .zip(d_joined.par_chunks_mut(joined))
            .enumerate()
            .fold(zero, |mut acc, (i, ((state, row), d_row))| {
                Scratch::with(|scratch| {
                    let d2 = &mut d_row[..flat];
                    through_relu(d2, &row[..flat], scales.1);
                    conv2.geometry.columns_into(&state.out1, &mut scratch.phases, &mut scratch.columns);
                    conv2.geometry.kernel_grad(d2, &scratch.columns, &mut acc.kernel2, &mut acc.bias2);
                    acc.d1.resize(l1, 0.0);
                    conv2.geometry.input_grad(conv2.kernel, d2, &mut scratch.product, &mut acc.d1);
                    through_relu(&mut acc.d1, &state.out1, scales.0);
                    g1.columns_into(&images[i * image_size..(i + 1) * image_size], &mut scratch.phases, &mut scratch.columns);
                    g1.kernel_grad(&acc.d1, &scratch.columns, &mut acc.kernel1, &mut acc.bias1);
                    acc
                })
            })
            .reduce(zero, ConvGrads::sum);

        let mut gradients = vec![
            (net.conv1.weight().id(), transpose(&grads.kernel1, kk1, g1.cout)),
            (net.conv1.bias().id(), grads.bias1),
            (net.conv2.weight().id(), transpose(&grads.kernel2, kk2, conv2.geometry.cout)),
            (net.conv2.bias().id(), grads.bias2),
        ];
        let (dense_layer, out_layer) = (net.dense.weight().id(), net.out.weight().id());
        gradients.extend([(dense_layer, d_dense_w), (bias_id(&net.dense)?, d_dense_b), (out_layer, d_out_w), (bias_id(&net.out)?, d_out_b)]);
        if let (Some(branch), Some((w, b))) = (&net.sensors, sensor_grads) {
            gradients.extend([(branch.0.weight().id(), w), (bias_id(&branch.0)?, b)]);
        }
        drop(held);
        Ok(StepOutput { loss, predicted, gradients: Gradients(gradients) })
    }

    /// Logits `(N, 7)` of `net` without dropout (evaluation, the autopilot): the forward half
    /// of [`MyNetStep::run`], with no candle op per layer.
    pub fn infer(&mut self, net: &MyNet, images: &[f32], sensors: Option<&[f32]>) -> Result<Vec<f32>> {
        let n = images.len() / (net.channels * STATE_H * STATE_W).max(1);
        let weights = net.weights();
        let held: Vec<Held> = weights.iter().map(Held::new).collect();
        let w: Vec<&[f32]> = held.iter().map(Held::slice).collect::<Result<_>>()?;
        let bound = Bound::new(net, &w, images, sensors, n)?;
        self.forward(&bound, images, sensors, n, &(None, None));
        Ok(self.logits.clone())
    }

    /// Each image through both convolutions into its row of `joined`, the sensor branch beside
    /// it, then the dense layers into `logits`; dropout where `masks` are given.
    fn forward(&mut self, b: &Bound<'_>, images: &[f32], sensors: Option<&[f32]>, n: usize, masks: &(Option<Mask>, Option<Mask>)) {
        let (g1, g2, flat, joined) = (b.conv1.geometry, b.conv2.geometry, b.flat, b.joined);
        self.images.resize_with(n, ImageState::default);
        self.joined.resize(n * joined, 0.0);
        let (image_size, l1) = (g1.image(), g1.cout * g1.positions());
        let each = |i: usize, state: &mut ImageState, row: &mut [f32]| {
            Scratch::with(|scratch| {
                let image = &images[i * image_size..(i + 1) * image_size];
                g1.columns_into(image, &mut scratch.phases, &mut scratch.columns);
                state.out1.resize(l1, 0.0);
                g1.conv_relu(b.conv1.kernel, b.conv1.bias, &scratch.columns, &mut scratch.product, &mut state.out1);
                if let Some(m) = &masks.0 {
                    m.apply_in_place(i * l1, &mut state.out1);
                }
                g2.columns_into(&state.out1, &mut scratch.phases, &mut scratch.columns);
                let features = &mut row[..flat];
                g2.conv_relu(b.conv2.kernel, b.conv2.bias, &scratch.columns, &mut scratch.product, features);
                if let Some(m) = &masks.1 {
                    m.apply_in_place(i * flat, features);
                }
            })
        };
        if n == 1 {
            // One image (the autopilot's step): no thread hand-off.
            each(0, &mut self.images[0], &mut self.joined);
        } else {
            self.images.par_iter_mut().zip(self.joined.par_chunks_mut(joined)).enumerate().for_each(|(i, (state, row))| each(i, state, row));
        }
        if let (Some(layer), Some(s)) = (&b.sensors, sensors) {
            self.sensor_features.resize(n * layer.outputs, 0.0);
            linear_forward(layer, n, Mat::rows(s, 7), &mut self.sensor_features);
            self.sensor_features.iter_mut().for_each(|v| *v = v.max(0.0));
            for (row, s) in self.joined.chunks_mut(joined).zip(self.sensor_features.chunks(layer.outputs)) {
                row[flat..].copy_from_slice(s);
            }
        }
        self.hidden.resize(n * b.dense.outputs, 0.0);
        linear_forward(&b.dense, n, Mat::rows(&self.joined, joined), &mut self.hidden);
        self.logits.resize(n * CLASSES, 0.0);
        linear_forward(&b.out, n, Mat::rows(&self.hidden, b.dense.outputs), &mut self.logits);
    }
}

/// [`MyNetStep::infer`] on tensors, with buffers of its own.
pub(crate) fn infer(net: &MyNet, images: &Tensor, sensors: Option<&Tensor>) -> Result<Vec<f32>> {
    let held = (Held::new(images), sensors.map(Held::new));
    let sensors = held.1.as_ref().map(Held::slice).transpose()?;
    MyNetStep::new().infer(net, held.0.slice()?, sensors)
}

/// A MyNet's weights as slices, checked against each other and against a batch.
struct Bound<'a> {
    conv1: ConvWeights<'a>,
    conv2: ConvWeights<'a>,
    dense: LinearWeights<'a>,
    out: LinearWeights<'a>,
    sensors: Option<LinearWeights<'a>>,
    /// conv2's output per image (the flattened features).
    flat: usize,
    /// The dense layer's input per image: the features and the sensor branch's output.
    joined: usize,
}

impl<'a> Bound<'a> {
    /// `w`: the slices of [`MyNet::weights`].
    fn new(net: &MyNet, w: &[&'a [f32]], images: &[f32], sensors: Option<&[f32]>, n: usize) -> Result<Bound<'a>> {
        let c = net.channels;
        if n == 0 || images.len() != n * c * STATE_H * STATE_W {
            bail!("MyNet step: {} image values for {n} samples of {c}x96x96", images.len());
        }
        let [k1, b1, k2, b2, dw, db, ow, ob] = w[..8] else { bail!("MyNet step: the net has too few weights") };
        let conv1 = ConvWeights { geometry: Geometry::new(&[1, c, STATE_H, STATE_W], net.conv1.weight().dims(), net.conv1.shape())?, kernel: k1, bias: b1 };
        let g1 = conv1.geometry;
        let conv2 = ConvWeights { geometry: Geometry::new(&[1, g1.cout, g1.ho, g1.wo], net.conv2.weight().dims(), net.conv2.shape())?, kernel: k2, bias: b2 };
        let flat = conv2.geometry.cout * conv2.geometry.positions();
        let dense = LinearWeights { inputs: dw.len() / db.len(), outputs: db.len(), weight: dw, bias: db };
        let out = LinearWeights { inputs: ow.len() / ob.len(), outputs: ob.len(), weight: ow, bias: ob };
        let sensor_layer = match (&net.sensors, sensors) {
            (Some(_), Some(s)) if s.len() == n * 7 => {
                let (Some(sw), Some(sb)) = (w.get(8).copied(), w.get(9).copied()) else { bail!("MyNet step: the sensor branch has no weights") };
                Some(LinearWeights { inputs: 7, outputs: sb.len(), weight: sw, bias: sb })
            }
            (Some(_), Some(s)) => bail!("MyNet step: {} sensor values for {n} samples of 7", s.len()),
            (Some(_), None) => bail!("this net was built with sensors: pass the 7 sensors"),
            (None, _) => None,
        };
        let joined = flat + sensor_layer.as_ref().map_or(0, |l| l.outputs);
        if dense.inputs != joined || out.inputs != dense.outputs || out.outputs != CLASSES {
            bail!("MyNet step: dense layers {}→{} and {}→{} do not fit {joined} features", dense.inputs, dense.outputs, out.inputs, out.outputs);
        }
        Ok(Bound { conv1, conv2, dense, out, sensors: sensor_layer, flat, joined })
    }
}

fn bias_id(layer: &candle_nn::Linear) -> Result<TensorId> {
    match layer.bias() {
        Some(b) => Ok(b.id()),
        None => bail!("MyNet step: a dense layer without a bias"),
    }
}

/// The kernel (transposed, `CKK×O`) and bias gradients of both convolutions, summed over images.
struct ConvGrads {
    kernel1: Vec<f32>,
    bias1: Vec<f32>,
    kernel2: Vec<f32>,
    bias2: Vec<f32>,
    /// The gradient with respect to conv1's output, one image at a time.
    d1: Vec<f32>,
}

impl ConvGrads {
    fn new(o1: usize, kk1: usize, o2: usize, kk2: usize) -> ConvGrads {
        ConvGrads { kernel1: vec![0.0; o1 * kk1], bias1: vec![0.0; o1], kernel2: vec![0.0; o2 * kk2], bias2: vec![0.0; o2], d1: Vec::new() }
    }

    fn sum(mut self, other: ConvGrads) -> ConvGrads {
        for (a, b) in
            [(&mut self.kernel1, &other.kernel1), (&mut self.bias1, &other.bias1), (&mut self.kernel2, &other.kernel2), (&mut self.bias2, &other.bias2)]
        {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
        }
        self
    }
}

/// The `cols × rows` transpose of a row-major `rows × cols` matrix.
fn transpose(m: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    (0..cols).flat_map(|c| (0..rows).map(move |r| m[r * cols + c])).collect()
}

/// `out (N×O) = input (N×I) · weightᵀ + bias`.
fn linear_forward(layer: &LinearWeights<'_>, n: usize, input: Mat<'_>, out: &mut [f32]) {
    for row in out.chunks_mut(layer.outputs) {
        row.copy_from_slice(layer.bias);
    }
    matmul_parallel(n, layer.outputs, layer.inputs, out, true, input, Mat::transposed(layer.weight, layer.inputs));
}

/// A linear layer's weight gradient `gradᵀ (O×N) · input (N×I)` and bias gradient `Σ_N grad`.
fn linear_weight_grad(layer: &LinearWeights<'_>, n: usize, grad: &[f32], input: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let mut weight = vec![0f32; layer.outputs * layer.inputs];
    matmul_parallel(layer.outputs, layer.inputs, n, &mut weight, false, Mat::transposed(grad, layer.outputs), Mat::rows(input, layer.inputs));
    let mut bias = vec![0f32; layer.outputs];
    for row in grad.chunks(layer.outputs) {
        bias.iter_mut().zip(row).for_each(|(b, g)| *b += g);
    }
    (weight, bias)
}

/// The mean cross-entropy of `logits` `(N, 7)` against `labels` and each row's first-ranked
/// class; `logits` becomes the loss's gradient with respect to them, `(softmax − one-hot) / N`.
fn softmax_cross_entropy(logits: &mut [f32], labels: &[u32]) -> (f32, Vec<u32>) {
    let n = labels.len() as f32;
    let mut loss = 0.0f64;
    let mut predicted = Vec::with_capacity(labels.len());
    for (row, &label) in logits.chunks_mut(CLASSES).zip(labels) {
        let (best, max) = row.iter().enumerate().fold((0, f32::NEG_INFINITY), |(bi, bm), (i, &v)| if v > bm { (i, v) } else { (bi, bm) });
        predicted.push(best as u32);
        let sum: f32 = row.iter().map(|v| (v - max).exp()).sum();
        let log_sum = max + sum.ln();
        loss += f64::from(log_sum - row[label as usize]);
        for (i, v) in row.iter_mut().enumerate() {
            *v = ((*v - log_sum).exp() - if i == label as usize { 1.0 } else { 0.0 }) / n;
        }
    }
    ((loss / f64::from(n)) as f32, predicted)
}
