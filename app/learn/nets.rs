//! The paper's networks in candle: MyNet (the mixed CNN of Table 2) and AlexNet and VGG16
//! adapted to 96x96 inputs. Every net takes a batch of images `(N, C, 96, 96)` in [0, 1]
//! (C = 3 for RGB, 1 for grayscale) and, unless it runs image-only, the 7 normalised sensors
//! `(N, 7)`; it returns the 7 class logits `(N, 7)` (softmax is applied by the loss and the
//! policy).
//!
//! MyNet (Table 2): Conv 5x5×16 stride 4 + ReLU → Dropout 0.2 → Conv 3x3×32 stride 2 + ReLU →
//! Dropout 0.2 → Flatten (32×11×11) ⊕ sensors through Dense 7→[`SENSOR_FEATURES`] + ReLU →
//! Dense 128 (linear) → Dense 7. The paper does not give the sensor layer's width; 16 it is, as
//! in the PyTorch anchor `../shared/tools/torch/bench_torch.py`, so the two measure the same nets.
//!
//! AlexNet-96 and VGG16-96 are torchvision's stacks fed 96x96 (AlexNet: 96 → 2, 256×2×2 features;
//! VGG16 configuration D: 96 → 3, 512×3×3) with their 4096-unit heads and dropout 0.5; the sensor
//! branch joins before the head, as in MyNet.

use super::conv::{ConvRelu, ConvShape};
use super::dropout::Dropout;
use super::pool::max_pool;
use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder, linear};
use serde::{Deserialize, Serialize};

pub const CLASSES: usize = 7;
pub const SENSORS: usize = 7;
/// Width of the sensors' fully connected layer.
pub const SENSOR_FEATURES: usize = 16;
/// Width of AlexNet's and VGG16's fully connected layers.
pub const HEAD: usize = 4096;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    Mynet,
    Alexnet,
    Vgg16,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputMode {
    Rgb,
    Gray,
}

impl InputMode {
    pub fn channels(self) -> usize {
        match self {
            InputMode::Rgb => 3,
            InputMode::Gray => 1,
        }
    }
}

/// What a net is: enough to rebuild it from a checkpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetSpec {
    pub arch: Arch,
    pub input: InputMode,
    /// Whether the sensors join the image (false: the image-only ablation).
    pub sensors: bool,
}

/// A convolution and its ReLU.
fn conv(cin: usize, cout: usize, kernel: usize, stride: usize, padding: usize, vb: VarBuilder) -> Result<ConvRelu> {
    ConvRelu::new(cin, cout, ConvShape { kernel, stride, padding }, vb)
}

/// The sensor branch shared by the three nets.
pub(crate) struct SensorBranch(pub(crate) Linear);

impl SensorBranch {
    fn new(vb: VarBuilder) -> Result<SensorBranch> {
        Ok(SensorBranch(linear(SENSORS, SENSOR_FEATURES, vb)?))
    }

    fn join(&self, features: Tensor, sensors: Option<&Tensor>) -> Result<Tensor> {
        match sensors {
            Some(s) => Tensor::cat(&[features, self.0.forward(s)?.relu()?], D::Minus1),
            None => candle_core::bail!("this net was built with sensors: pass the 7 sensors"),
        }
    }
}

pub struct MyNet {
    pub(crate) channels: usize,
    pub(crate) conv1: ConvRelu,
    pub(crate) conv2: ConvRelu,
    pub(crate) dropout1: Dropout,
    pub(crate) dropout2: Dropout,
    pub(crate) sensors: Option<SensorBranch>,
    pub(crate) dense: Linear,
    pub(crate) out: Linear,
}

impl MyNet {
    pub fn new(input: InputMode, with_sensors: bool, vb: VarBuilder) -> Result<MyNet> {
        let flat = 32 * 11 * 11;
        let joined = flat + if with_sensors { SENSOR_FEATURES } else { 0 };
        Ok(MyNet {
            channels: input.channels(),
            conv1: conv(input.channels(), 16, 5, 4, 0, vb.pp("conv1"))?,
            conv2: conv(16, 32, 3, 2, 0, vb.pp("conv2"))?,
            dropout1: Dropout::new(0.2, 1),
            dropout2: Dropout::new(0.2, 2),
            sensors: if with_sensors { Some(SensorBranch::new(vb.pp("sensors"))?) } else { None },
            dense: linear(joined, 128, vb.pp("dense"))?,
            out: linear(128, CLASSES, vb.pp("out"))?,
        })
    }
}

impl MyNet {
    /// The weights in the order [`super::step`] reads them: conv1 kernel and bias, conv2 kernel
    /// and bias, dense weight and bias, output weight and bias, then the sensor branch's.
    pub(crate) fn weights(&self) -> Vec<Tensor> {
        let mut w = vec![self.conv1.weight().clone(), self.conv1.bias().clone(), self.conv2.weight().clone(), self.conv2.bias().clone()];
        for layer in [&self.dense, &self.out].into_iter().chain(self.sensors.as_ref().map(|s| &s.0)) {
            w.push(layer.weight().clone());
            w.extend(layer.bias().cloned());
        }
        w
    }
}

/// Where the dropout of a fully connected head sits: torchvision's AlexNet drops before each
/// hidden layer, VGG after it.
#[derive(Clone, Copy)]
enum DropoutAt {
    Before,
    After,
}

/// Dropout of AlexNet's and VGG's fully connected heads.
const HEAD_DROPOUT: f32 = 0.5;

/// AlexNet's and VGG16's head: sensors joined, two 4096-unit layers with dropout, 7 logits.
struct Head {
    sensors: Option<SensorBranch>,
    fc1: Linear,
    fc2: Linear,
    out: Linear,
    dropout_at: DropoutAt,
    dropout: [Dropout; 2],
}

impl Head {
    fn new(flat: usize, with_sensors: bool, dropout_at: DropoutAt, vb: VarBuilder) -> Result<Head> {
        let joined = flat + if with_sensors { SENSOR_FEATURES } else { 0 };
        Ok(Head {
            sensors: if with_sensors { Some(SensorBranch::new(vb.pp("sensors"))?) } else { None },
            fc1: linear(joined, HEAD, vb.pp("fc1"))?,
            fc2: linear(HEAD, HEAD, vb.pp("fc2"))?,
            out: linear(HEAD, CLASSES, vb.pp("out"))?,
            dropout_at,
            dropout: [Dropout::new(HEAD_DROPOUT, 1), Dropout::new(HEAD_DROPOUT, 2)],
        })
    }

    fn forward(&self, features: Tensor, sensors: Option<&Tensor>, train: bool) -> Result<Tensor> {
        let mut x = join(&self.sensors, features, sensors)?;
        for (fc, drop) in [&self.fc1, &self.fc2].into_iter().zip(&self.dropout) {
            x = match self.dropout_at {
                DropoutAt::Before => fc.forward(&drop.forward(&x, train)?)?.relu()?,
                DropoutAt::After => drop.forward(&fc.forward(&x)?.relu()?, train)?,
            };
        }
        self.out.forward(&x)
    }
}

/// Image features joined by the sensor branch, if the net has one.
fn join(branch: &Option<SensorBranch>, features: Tensor, sensors: Option<&Tensor>) -> Result<Tensor> {
    match branch {
        Some(b) => b.join(features, sensors),
        None => Ok(features),
    }
}

pub struct AlexNet {
    convs: Vec<ConvRelu>,
    head: Head,
}

impl AlexNet {
    pub fn new(input: InputMode, with_sensors: bool, vb: VarBuilder) -> Result<AlexNet> {
        let c = input.channels();
        let convs = vec![
            conv(c, 64, 11, 4, 2, vb.pp("conv1"))?,
            conv(64, 192, 5, 1, 2, vb.pp("conv2"))?,
            conv(192, 384, 3, 1, 1, vb.pp("conv3"))?,
            conv(384, 256, 3, 1, 1, vb.pp("conv4"))?,
            conv(256, 256, 3, 1, 1, vb.pp("conv5"))?,
        ];
        Ok(AlexNet { convs, head: Head::new(256 * 2 * 2, with_sensors, DropoutAt::Before, vb)? })
    }
}

/// VGG16's 13 convolutions; `0` is a 2x2 max pool.
const VGG16: [usize; 18] = [64, 64, 0, 128, 128, 0, 256, 256, 256, 0, 512, 512, 512, 0, 512, 512, 512, 0];

pub struct Vgg16 {
    convs: Vec<Option<ConvRelu>>,
    head: Head,
}

impl Vgg16 {
    pub fn new(input: InputMode, with_sensors: bool, vb: VarBuilder) -> Result<Vgg16> {
        let mut convs = Vec::new();
        let mut cin = input.channels();
        for (i, &width) in VGG16.iter().enumerate() {
            if width == 0 {
                convs.push(None);
            } else {
                convs.push(Some(conv(cin, width, 3, 1, 1, vb.pp(format!("conv{i}")))?));
                cin = width;
            }
        }
        Ok(Vgg16 { convs, head: Head::new(512 * 3 * 3, with_sensors, DropoutAt::After, vb)? })
    }
}

/// One of the three nets.
pub enum Net {
    MyNet(MyNet),
    AlexNet(AlexNet),
    Vgg16(Vgg16),
}

impl Net {
    /// A net with fresh (or, from a checkpoint's VarBuilder, stored) weights.
    pub fn new(spec: NetSpec, vb: VarBuilder) -> Result<Net> {
        Ok(match spec.arch {
            Arch::Mynet => Net::MyNet(MyNet::new(spec.input, spec.sensors, vb)?),
            Arch::Alexnet => Net::AlexNet(AlexNet::new(spec.input, spec.sensors, vb)?),
            Arch::Vgg16 => Net::Vgg16(Vgg16::new(spec.input, spec.sensors, vb)?),
        })
    }

    /// Class logits `(N, 7)` for evaluation and driving (no dropout, nothing recorded for a
    /// backward pass): MyNet's through [`super::step::MyNetStep::infer`], the others through
    /// [`Net::forward`].
    pub fn infer(&self, images: &Tensor, sensors: Option<&Tensor>) -> Result<Tensor> {
        match self {
            Net::MyNet(n) => {
                let (images, sensors) = (images.contiguous()?, sensors.map(Tensor::contiguous).transpose()?);
                let batch = images.dim(0)?;
                let logits = super::step::infer(n, &images, sensors.as_ref())?;
                Tensor::from_vec(logits, (batch, CLASSES), images.device())
            }
            _ => self.forward(images, sensors, false),
        }
    }

    /// Class logits `(N, 7)`, differentiable; `train` switches dropout on.
    pub fn forward(&self, images: &Tensor, sensors: Option<&Tensor>, train: bool) -> Result<Tensor> {
        match self {
            Net::MyNet(n) => {
                let x = n.dropout1.forward(&n.conv1.forward(images)?, train)?;
                let x = n.dropout2.forward(&n.conv2.forward(&x)?, train)?;
                let x = join(&n.sensors, x.flatten_from(1)?, sensors)?;
                n.out.forward(&n.dense.forward(&x)?)
            }
            Net::AlexNet(n) => {
                let mut x = images.clone();
                for (i, c) in n.convs.iter().enumerate() {
                    x = c.forward(&x)?;
                    if matches!(i, 0 | 1 | 4) {
                        x = max_pool(&x, 3, 2)?;
                    }
                }
                n.head.forward(x.flatten_from(1)?, sensors, train)
            }
            Net::Vgg16(n) => {
                let mut x = images.clone();
                for c in &n.convs {
                    x = match c {
                        Some(c) => c.forward(&x)?,
                        None => max_pool(&x, 2, 2)?,
                    };
                }
                n.head.forward(x.flatten_from(1)?, sensors, train)
            }
        }
    }
}
