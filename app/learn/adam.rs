//! Adam (Kingma & Ba; PyTorch's `torch.optim.Adam` without weight decay) over plain vectors.
//!
//! `candle_nn::AdamW` builds its update from about a dozen tensor operations per variable, each a
//! pass over memory with a fresh allocation: 11 ms of MyNet's step for half a million weights.
//! Here the moments live in `Vec`s and each variable is updated in place, in one pass.

use super::step::GradientSource;
use candle_core::{CpuStorage, InplaceOp1, Layout, Result, Tensor, Var, bail};
use rayon::prelude::*;
use std::cell::RefCell;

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

    /// One step with the gradients of `grads` (candle's `GradStore`, or [`super::step`]'s).
    pub fn step(&mut self, grads: &impl GradientSource) -> Result<()> {
        self.steps += 1;
        let constants = Constants {
            b1: BETA1 as f32,
            b2: BETA2 as f32,
            lr: self.lr as f32,
            eps: EPS as f32,
            correction1: (1.0 - BETA1.powi(self.steps)) as f32,
            correction2: (1.0 - BETA2.powi(self.steps)) as f32,
        };
        for (var, (m, v)) in self.vars.iter().zip(&mut self.moments) {
            let Some(grad) = grads.gradient(var.as_tensor())? else { continue };
            if grad.len() != m.len() {
                bail!("adam: {} gradients for a weight of {} elements", grad.len(), m.len());
            }
            var.as_tensor().inplace_op1(&Update { constants, m: RefCell::new(m), v: RefCell::new(v), grad: &grad })?;
        }
        Ok(())
    }
}

#[derive(Clone, Copy)]
struct Constants {
    b1: f32,
    b2: f32,
    lr: f32,
    eps: f32,
    correction1: f32,
    correction2: f32,
}

/// Adam's update of one weight tensor, applied to its storage in place.
struct Update<'a> {
    constants: Constants,
    m: RefCell<&'a mut Vec<f32>>,
    v: RefCell<&'a mut Vec<f32>>,
    grad: &'a [f32],
}

impl InplaceOp1 for Update<'_> {
    fn name(&self) -> &'static str {
        "pitlane-adam"
    }

    fn cpu_fwd(&self, storage: &mut CpuStorage, layout: &Layout) -> Result<()> {
        let CpuStorage::F32(data) = storage else { bail!("adam: weights must be f32") };
        let Some((start, end)) = layout.contiguous_offsets() else { bail!("adam: weights must be contiguous") };
        if end - start != self.grad.len() {
            bail!("adam: {} gradients for a weight of {} elements", self.grad.len(), end - start);
        }
        let Constants { b1, b2, lr, eps, correction1, correction2 } = self.constants;
        let (mut m, mut v) = (self.m.borrow_mut(), self.v.borrow_mut());
        data[start..end].par_iter_mut().zip(m.par_iter_mut()).zip(v.par_iter_mut()).zip(self.grad.par_iter()).with_min_len(4096).for_each(
            |(((w, m), v), g)| {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *w -= lr * (*m / correction1) / ((*v / correction2).sqrt() + eps);
            },
        );
        Ok(())
    }
}
