//! Seeded weight initialisation.
//!
//! candle's CPU device cannot be seeded (`set_seed` is refused), so nets built on a plain
//! `VarMap` start from different weights every run. [`seeded`] gives a `VarBuilder` that draws
//! every fresh weight from our own PCG64, with the distribution candle's hints ask for, so a
//! training run with a given `--seed` starts from the same weights every time (what follows
//! can still differ in the last bits: parallel sums are not ordered).

use super::poisoned;
use crate::sim::rng::Pcg64;
use candle_core::{DType, Device, Result, Shape, Tensor, Var};
use candle_nn::init::{Init, NormalOrUniform};
use candle_nn::var_builder::SimpleBackend;
use candle_nn::{VarBuilder, VarMap};
use std::sync::Mutex;

struct Seeded {
    vars: VarMap,
    rng: Mutex<Pcg64>,
}

/// A `VarBuilder` over `vars` whose new weights are drawn from `seed`.
pub fn seeded(vars: &VarMap, seed: u64) -> VarBuilder<'static> {
    VarBuilder::from_backend(Box::new(Seeded { vars: vars.clone(), rng: Mutex::new(Pcg64::from_seed(seed)) }), DType::F32, Device::Cpu)
}

impl Seeded {
    fn draw(&self, shape: &Shape, init: Init) -> Result<Vec<f32>> {
        let n = shape.elem_count();
        let mut rng = self.rng.lock().map_err(poisoned)?;
        let mut uniform = |lo: f64, up: f64| -> Vec<f32> { (0..n).map(|_| rng.uniform(lo, up) as f32).collect() };
        Ok(match init {
            Init::Const(c) => vec![c as f32; n],
            Init::Uniform { lo, up } => uniform(lo, up),
            Init::Randn { mean, stdev } => normal(&mut uniform, mean, stdev),
            Init::Kaiming { dist, fan, non_linearity } => {
                let std = non_linearity.gain() / (fan.for_shape(shape) as f64).sqrt();
                match dist {
                    NormalOrUniform::Uniform => uniform(-(3f64.sqrt() * std), 3f64.sqrt() * std),
                    NormalOrUniform::Normal => normal(&mut uniform, 0.0, std),
                }
            }
        })
    }
}

/// Normal draws by Box–Muller from two rows of uniform ones.
fn normal(uniform: &mut dyn FnMut(f64, f64) -> Vec<f32>, mean: f64, stdev: f64) -> Vec<f32> {
    let u = uniform(0.0, 1.0);
    let v = uniform(0.0, 1.0);
    u.iter()
        .zip(&v)
        .map(|(&a, &b)| {
            let r = (-2.0 * (1.0 - f64::from(a)).ln()).sqrt();
            (mean + stdev * r * (std::f64::consts::TAU * f64::from(b)).cos()) as f32
        })
        .collect()
}

impl SimpleBackend for Seeded {
    fn get(&self, s: Shape, name: &str, h: Init, dtype: DType, dev: &Device) -> Result<Tensor> {
        let mut data = self.vars.data().lock().map_err(poisoned)?;
        if let Some(var) = data.get(name) {
            if var.shape() != &s {
                candle_core::bail!("init: {name} is {:?}, not {s:?}", var.shape());
            }
            return Ok(var.as_tensor().clone());
        }
        let values = self.draw(&s, h)?;
        let var = Var::from_tensor(&Tensor::from_vec(values, s, dev)?.to_dtype(dtype)?)?;
        let tensor = var.as_tensor().clone();
        data.insert(name.to_string(), var);
        Ok(tensor)
    }

    fn get_unchecked(&self, name: &str, _dtype: DType, _dev: &Device) -> Result<Tensor> {
        candle_core::bail!("init: {name} has no shape to be drawn with")
    }

    fn contains_tensor(&self, name: &str) -> bool {
        self.vars.data().lock().is_ok_and(|d| d.contains_key(name))
    }
}
