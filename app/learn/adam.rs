//! Adam (Kingma & Ba; PyTorch's `torch.optim.Adam` without weight decay) over plain vectors.
//!
//! `candle_nn::AdamW` builds its update from about a dozen tensor operations per variable, each a
//! pass over memory with a fresh allocation: 11 ms of MyNet's step for half a million weights.
//! Here the moments live in `Vec`s and each variable is updated in one pass.

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use rayon::prelude::*;

pub struct Adam {
    vars: Vec<Var>,
    /// First and second moment of each variable, in its element order.
    moments: Vec<(Vec<f32>, Vec<f32>)>,
    steps: i32,
    pub lr: f64,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

impl Adam {
    pub fn new(vars: Vec<Var>, lr: f64) -> Adam {
        let moments = vars.iter().map(|v| (vec![0.0; v.elem_count()], vec![0.0; v.elem_count()])).collect();
        Adam { vars, moments, steps: 0, lr }
    }

    /// Backpropagates `loss` and takes one step.
    pub fn backward_step(&mut self, loss: &Tensor) -> Result<()> {
        let grads = loss.backward()?;
        self.step(&grads)
    }

    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.steps += 1;
        let correction1 = (1.0 - BETA1.powi(self.steps)) as f32;
        let correction2 = (1.0 - BETA2.powi(self.steps)) as f32;
        let (b1, b2, lr, eps) = (BETA1 as f32, BETA2 as f32, self.lr as f32, EPS as f32);
        for (var, (m, v)) in self.vars.iter().zip(&mut self.moments) {
            let Some(grad) = grads.get(var) else { continue };
            let grad = grad.flatten_all()?.to_vec1::<f32>()?;
            let mut w = var.flatten_all()?.to_vec1::<f32>()?;
            w.par_iter_mut().zip(m.par_iter_mut()).zip(v.par_iter_mut()).zip(grad.par_iter()).with_min_len(4096).for_each(|(((w, m), v), g)| {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *w -= lr * (*m / correction1) / ((*v / correction2).sqrt() + eps);
            });
            var.set(&Tensor::from_vec(w, var.shape(), var.device())?)?;
        }
        Ok(())
    }
}
