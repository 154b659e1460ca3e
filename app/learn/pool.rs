//! Max pooling with a backward pass for overlapping windows.
//!
//! candle's `max_pool2d_with_stride` has no backward pass when the window is larger than the
//! stride, and AlexNet pools 3x3 with stride 2. Here the forward pass keeps, for every output,
//! which input won, and the backward pass sends each gradient back to that input.

use super::{f32_elements, poisoned};
use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor, bail};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// `(N, C, H, W) → (N, C, (H−k)/s + 1, (W−k)/s + 1)`, the maximum of each k×k window (no
/// padding, windows that do not fit are dropped, as PyTorch's default).
pub fn max_pool(x: &Tensor, kernel: usize, stride: usize) -> Result<Tensor> {
    x.contiguous()?.apply_op1(MaxPool { kernel, stride, winners: Mutex::new(None) })
}

struct MaxPool {
    kernel: usize,
    stride: usize,
    /// For each output, the index of the winning input within its plane.
    winners: Mutex<Option<Arc<Vec<u32>>>>,
}

impl CustomOp1 for MaxPool {
    fn name(&self) -> &'static str {
        "pitlane-max-pool"
    }

    fn cpu_fwd(&self, s: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let input = f32_elements(s, layout, "max pool input")?;
        let &[n, c, h, w] = layout.dims() else { bail!("max pool: expected (N, C, H, W), got {:?}", layout.dims()) };
        let (k, st) = (self.kernel, self.stride);
        if k == 0 || st == 0 || h < k || w < k {
            bail!("max pool: a {k}x{k} window with stride {st} does not fit {h}x{w}");
        }
        let (ho, wo) = ((h - k) / st + 1, (w - k) / st + 1);
        let mut out = vec![0f32; n * c * ho * wo];
        let mut winners = vec![0u32; n * c * ho * wo];
        out.par_chunks_mut(ho * wo).zip(winners.par_chunks_mut(ho * wo)).zip(input.par_chunks(h * w)).for_each(|((out, winners), plane)| {
            for oy in 0..ho {
                for ox in 0..wo {
                    let (mut best, mut at) = (f32::NEG_INFINITY, oy * st * w + ox * st);
                    for y in oy * st..oy * st + k {
                        for x in ox * st..ox * st + k {
                            let v = plane[y * w + x];
                            if v > best {
                                (best, at) = (v, y * w + x);
                            }
                        }
                    }
                    out[oy * wo + ox] = best;
                    winners[oy * wo + ox] = at as u32;
                }
            }
        });
        *self.winners.lock().map_err(poisoned)? = Some(Arc::new(winners));
        Ok((CpuStorage::F32(out), Shape::from((n, c, ho, wo))))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let Some(winners) = self.winners.lock().map_err(poisoned)?.clone() else {
            bail!("max pool: backward pass without a forward pass");
        };
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&Unpool { winners, input: arg.dims().to_vec() })?))
    }
}

/// Each output gradient added onto the input that won its window.
struct Unpool {
    winners: Arc<Vec<u32>>,
    input: Vec<usize>,
}

impl CustomOp1 for Unpool {
    fn name(&self) -> &'static str {
        "pitlane-max-unpool"
    }

    fn cpu_fwd(&self, s: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let grad = f32_elements(s, layout, "max pool gradient")?;
        let (&[n, c, h, w], &[_, _, ho, wo]) = (self.input.as_slice(), layout.dims()) else {
            bail!("max pool: gradient {:?} for input {:?}", layout.dims(), self.input)
        };
        if grad.len() != self.winners.len() {
            bail!("max pool: gradient {:?} does not match the forward pass", layout.dims());
        }
        let mut out = vec![0f32; n * c * h * w];
        out.par_chunks_mut(h * w).zip(grad.par_chunks(ho * wo)).zip(self.winners.par_chunks(ho * wo)).for_each(|((plane, grad), winners)| {
            for (g, &at) in grad.iter().zip(winners) {
                plane[at as usize] += g;
            }
        });
        Ok((CpuStorage::F32(out), Shape::from(self.input.as_slice())))
    }
}
