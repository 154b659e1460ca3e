//! Dropout as one pass over the activations, forward and backward.
//!
//! candle's `Dropout` draws a uniform tensor, compares, converts and multiplies: four passes and
//! a full-size random tensor per call, 5 ms of MyNet's 27 ms forward pass. Here the keep decision
//! of element `i` is a hash of (call key, `i`), so the backward pass recomputes the same mask
//! instead of storing it, and both directions are a single multiply.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Inverted dropout: zeroes each activation with probability `p` while training and scales the
/// rest by `1 / (1 - p)`; the identity otherwise.
pub struct Dropout {
    p: f32,
    /// Distinguishes the masks of successive calls (and of layers, through the seed).
    calls: AtomicU64,
}

impl Dropout {
    /// `seed` separates the masks of layers that are called in step.
    pub fn new(p: f32, seed: u64) -> Dropout {
        Dropout { p, calls: AtomicU64::new(seed.wrapping_mul(0xD1B5_4A32_D192_ED03)) }
    }

    pub fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        if !train || self.p <= 0.0 {
            return Ok(x.clone());
        }
        if self.p >= 1.0 {
            return x.zeros_like();
        }
        x.contiguous()?.apply_op1(self.next_mask())
    }

    /// The mask of the next call, for a training step that applies it itself
    /// ([`super::step`]); `None` when nothing is dropped.
    pub(crate) fn next_training_mask(&self) -> Option<Mask> {
        (self.p > 0.0).then(|| self.next_mask())
    }

    fn next_mask(&self) -> Mask {
        Mask { p: self.p, key: self.calls.fetch_add(1, Ordering::Relaxed) }
    }
}

/// Multiplies by the mask of call `key`; its own derivative.
pub(crate) struct Mask {
    p: f32,
    key: u64,
}

/// SplitMix64's output function: a well-mixed 64-bit hash of the call key.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Mask {
    fn apply(&self, data: &[f32]) -> Vec<f32> {
        let mut out = data.to_vec();
        const CHUNK: usize = 1 << 14;
        out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| self.apply_in_place(c * CHUNK, out));
        out
    }

    /// What the kept activations are multiplied by.
    pub(crate) fn scale(&self) -> f32 {
        1.0 / (1.0 - self.p)
    }

    /// Masks `data`, elements `offset..offset + data.len()` of the (flattened) tensor, in place.
    pub(crate) fn apply_in_place(&self, offset: usize, data: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.apply_avx2(offset, data) };
        }
        self.apply_any(offset, data)
    }

    /// [`Mask::apply_in_place`] compiled for AVX2: eight hashes per instruction.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn apply_avx2(&self, offset: usize, data: &mut [f32]) {
        self.apply_any(offset, data)
    }

    #[inline(always)]
    fn apply_any(&self, offset: usize, data: &mut [f32]) {
        // Keep when the top 24 bits of the hash, as a fraction, are at least p.
        let threshold = (f64::from(self.p) * f64::from(1u32 << 24)) as u32;
        let key = mix(self.key);
        let (scale, key) = (self.scale(), (key ^ (key >> 32)) as u32);
        for (i, x) in data.iter_mut().enumerate() {
            // Indices wrap at 2³² elements: masks of larger tensors repeat, harmlessly.
            let keep = hash32(key ^ (offset + i) as u32) >> 8 >= threshold;
            *x = if keep { *x * scale } else { 0.0 };
        }
    }
}

/// The keep decision's hash of (call key, element index): the golden-ratio multiply spreads
/// consecutive indices, MurmurHash3's finaliser mixes them. 32-bit arithmetic, so the loop
/// over a tensor vectorises.
#[inline(always)]
fn hash32(x: u32) -> u32 {
    let mut h = x.wrapping_mul(0x9E37_79B9);
    h ^= h >> 16;
    h = h.wrapping_mul(0x85EB_CA6B);
    h ^= h >> 13;
    h = h.wrapping_mul(0xC2B2_AE35);
    h ^ (h >> 16)
}

impl CustomOp1 for Mask {
    fn name(&self) -> &'static str {
        "pitlane-dropout"
    }

    fn cpu_fwd(&self, s: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let data = super::f32_elements(s, layout, "dropout activations")?;
        Ok((CpuStorage::F32(self.apply(data)), layout.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&Mask { p: self.p, key: self.key })?))
    }
}
