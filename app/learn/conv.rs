//! 2-D convolution as im2col + one matrix product per image, forward and backward, as a candle
//! custom op.
//!
//! Why not candle's `conv2d`: on the CPU its backward pass goes through a naive transposed
//! convolution for the input gradient, and computes that gradient even for the first layer,
//! whose input is data. That dominated MyNet's training step (DEPENDENCIES.md: 127–165 ms of a
//! 190 ms step). Here the kernel gradient and the input gradient are each one `gemm` per image
//! (the images of a batch in parallel on rayon), and the input gradient is skipped when the input
//! does not track gradients. The weights are candle's (`(out, in, k, k)`, same names and
//! initialisation as `candle_nn::conv2d`), so checkpoints do not depend on which path ran.

use super::{f32_elements, poisoned};
use candle_core::{CpuStorage, CustomOp1, CustomOp2, CustomOp3, Layout, Module, Result, Shape, Tensor, bail};
use candle_nn::VarBuilder;
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// A square-kernel convolution: kernel size, stride and zero padding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

/// The sizes of one convolution applied to one input.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Geometry {
    batch: usize,
    cin: usize,
    h: usize,
    w: usize,
    pub(crate) cout: usize,
    k: usize,
    stride: usize,
    pad: usize,
    pub(crate) ho: usize,
    pub(crate) wo: usize,
}

impl Geometry {
    pub(crate) fn new(input: &[usize], weight: &[usize], s: ConvShape) -> Result<Geometry> {
        let (&[batch, cin, h, w], &[cout, wcin, k1, k2]) = (input, weight) else {
            bail!("conv: expected a (N, C, H, W) input and a (O, C, k, k) kernel, got {input:?} and {weight:?}");
        };
        if wcin != cin || k1 != s.kernel || k2 != s.kernel {
            bail!("conv: kernel {weight:?} does not fit input {input:?} with kernel size {}", s.kernel);
        }
        if h + 2 * s.padding < s.kernel || w + 2 * s.padding < s.kernel || s.stride == 0 {
            bail!("conv: input {input:?} is smaller than the {}x{} kernel", s.kernel, s.kernel);
        }
        let ho = (h + 2 * s.padding - s.kernel) / s.stride + 1;
        let wo = (w + 2 * s.padding - s.kernel) / s.stride + 1;
        Ok(Geometry { batch, cin, h, w, cout, k: s.kernel, stride: s.stride, pad: s.padding, ho, wo })
    }

    /// Rows of the column matrix: one per (input channel, kernel row, kernel column).
    pub(crate) fn patch(&self) -> usize {
        self.cin * self.k * self.k
    }

    /// Output positions per image.
    pub(crate) fn positions(&self) -> usize {
        self.ho * self.wo
    }

    pub(crate) fn image(&self) -> usize {
        self.cin * self.h * self.w
    }

    /// The input coordinate under kernel tap `tap` of output position `out` along one axis, or
    /// `None` in the padding.
    fn source(&self, out: usize, tap: usize, size: usize) -> Option<usize> {
        (out * self.stride + tap).checked_sub(self.pad).filter(|&i| i < size)
    }

    /// The output columns `lo..hi` whose kernel tap `kx` lands inside the image (not in the
    /// padding), and the input column of `lo`.
    fn inside(&self, kx: usize) -> (usize, usize, usize) {
        let lo = self.pad.saturating_sub(kx).div_ceil(self.stride);
        let hi = ((self.w + self.pad).saturating_sub(kx).div_ceil(self.stride)).min(self.wo);
        (lo, hi.max(lo), (lo * self.stride + kx).saturating_sub(self.pad))
    }

    /// Output positions per image rounded up to a multiple of 8 (gemm's SIMD width): the row
    /// length of [`Geometry::columns_into`]'s matrix. With rows of that length gemm reads the
    /// matrix in place; with 529 or 121 it copies ("packs") it first.
    pub(crate) fn padded_positions(&self) -> usize {
        self.positions().next_multiple_of(8)
    }

    /// The column matrix of one image, `(C·k·k) × Lp` row-major (Lp the padded positions): row
    /// `(c, ky, kx)`, column `(oy, ox)` holds `image[c, oy*s + ky - p, ox*s + kx - p]`, 0 in the
    /// padding and in the columns past the last position: the first `C·k·k·Lp` elements of
    /// `out`. Every one is written, so `out` is reused from call to call without being cleared.
    ///
    /// A strided convolution reads every `s`-th pixel of a row. So that each piece of the
    /// matrix is one contiguous copy rather than a gather, the image's rows are first split into
    /// their `s` phases (`phases`: pixels `r, r+s, r+2s, …` of each row together, for each `r`).
    pub(crate) fn columns_into(&self, image: &[f32], phases: &mut Vec<f32>, out: &mut Vec<f32>) {
        let (l, lp, s, w) = (self.positions(), self.padded_positions(), self.stride, self.w);
        // Where phase r starts within a row: after the (w - q) / s pixels (rounded up) of each phase q < r.
        let starts: Vec<usize> = (0..s).scan(0, |at, r| Some(std::mem::replace(at, *at + w.saturating_sub(r).div_ceil(s)))).collect();
        let rows: &[f32] = if s == 1 {
            image
        } else {
            let phases = at_least(phases, image.len());
            match s {
                2 => split_phases::<2>(image, w, &starts, phases),
                4 => split_phases::<4>(image, w, &starts, phases),
                _ => {
                    for (line, phased) in image.chunks_exact(w).zip(phases.chunks_exact_mut(w)) {
                        for (x, v) in line.iter().enumerate() {
                            phased[starts[x % s] + x / s] = *v;
                        }
                    }
                }
            }
            phases
        };
        for (tap, row) in at_least(out, self.patch() * lp).chunks_exact_mut(lp).enumerate() {
            let (c, ky, kx) = (tap / (self.k * self.k), tap / self.k % self.k, tap % self.k);
            let plane = &rows[c * self.h * w..(c + 1) * self.h * w];
            let (lo, hi, x0) = self.inside(kx);
            let from = starts[x0 % s] + x0 / s;
            let (row, past) = row.split_at_mut(l);
            for (oy, dst) in row.chunks_exact_mut(self.wo).enumerate() {
                let Some(y) = self.source(oy, ky, self.h) else {
                    dst.fill(0.0);
                    continue;
                };
                // (`fill` on an empty slice is still a call to memset: only where there is padding.)
                if lo > 0 {
                    dst[..lo].fill(0.0);
                }
                if hi < dst.len() {
                    dst[hi..].fill(0.0);
                }
                copy_short(&mut dst[lo..hi], &plane[y * w + from..][..hi - lo]);
            }
            past.fill(0.0);
        }
    }

    /// `out (O×L) = relu(kernel (O×CKK) · columns (CKK×Lp) + bias)` for one image, through
    /// `scratch` (the `O×Lp` product).
    pub(crate) fn conv_relu(&self, kernel: &[f32], bias: &[f32], columns: &[f32], scratch: &mut Vec<f32>, out: &mut [f32]) {
        let (kk, l, lp) = (self.patch(), self.positions(), self.padded_positions());
        let scratch = at_least(scratch, self.cout * lp);
        for (row, b) in scratch.chunks_mut(lp).zip(bias) {
            row.fill(*b);
        }
        matmul(self.cout, lp, kk, scratch, true, Mat::rows(kernel, kk), Mat::rows(columns, lp));
        for (out, row) in out.chunks_mut(l).zip(scratch.chunks(lp)) {
            out.iter_mut().zip(row).for_each(|(o, v)| *o = v.max(0.0));
        }
    }

    /// `kernelᵀ (CKK×O) += columns (CKK×L) · gradᵀ (L×O)`, `bias += Σ_L grad`, from one image's
    /// `grad (O×L)` with respect to the pre-activation. The kernel gradient is summed transposed
    /// because in that orientation gemm reads the columns in place.
    pub(crate) fn kernel_grad(&self, grad: &[f32], columns: &[f32], kernel_t: &mut [f32], bias: &mut [f32]) {
        let (kk, l, lp) = (self.patch(), self.positions(), self.padded_positions());
        matmul(kk, self.cout, l, kernel_t, true, Mat { data: columns, rs: lp, cs: 1 }, Mat::transposed(grad, l));
        for (b, row) in bias.iter_mut().zip(grad.chunks(l)) {
            *b += row.iter().sum::<f32>();
        }
    }

    /// One image's gradient with respect to the input, from its `grad (O×L)` with respect to
    /// the pre-activation: col2im of `kernelᵀ (CKK×O) · grad`, through `cols` (the product).
    pub(crate) fn input_grad(&self, kernel: &[f32], grad: &[f32], cols: &mut Vec<f32>, image: &mut [f32]) {
        let (kk, l) = (self.patch(), self.positions());
        let cols = at_least(cols, kk * l);
        matmul(kk, l, self.cout, cols, false, Mat::transposed(kernel, kk), Mat::rows(grad, l));
        self.col2im(cols, image);
    }

    /// Adds each entry of a column matrix `(C·k·k) × (Ho·Wo)` (unpadded) back onto its pixel.
    pub(crate) fn col2im(&self, cols: &[f32], image: &mut [f32]) {
        let l = self.positions();
        image.fill(0.0);
        for c in 0..self.cin {
            let plane = &mut image[c * self.h * self.w..(c + 1) * self.h * self.w];
            for ky in 0..self.k {
                for kx in 0..self.k {
                    let row = &cols[((c * self.k + ky) * self.k + kx) * l..][..l];
                    for oy in 0..self.ho {
                        let Some(y) = self.source(oy, ky, self.h) else { continue };
                        let line = &mut plane[y * self.w..(y + 1) * self.w];
                        let (lo, hi, x0) = self.inside(kx);
                        let part = &row[oy * self.wo + lo..oy * self.wo + hi];
                        for (v, x) in part.iter().zip(line[x0..].iter_mut().step_by(self.stride)) {
                            *x += v;
                        }
                    }
                }
            }
        }
    }
}

/// The first `n` elements of `v`, grown to that length if shorter. Buffers that several layers
/// share are only ever grown, so they are not zero-filled again each time a larger layer
/// follows a smaller one; their users overwrite what they read.
pub(crate) fn at_least(v: &mut Vec<f32>, n: usize) -> &mut [f32] {
    if v.len() < n {
        v.resize(n, 0.0);
    }
    &mut v[..n]
}

/// Splits each `w`-pixel row of `image` into its `S` phases (pixels `r, r+S, …` from
/// `starts[r]` on), for [`Geometry::columns_into`].
fn split_phases<const S: usize>(image: &[f32], w: usize, starts: &[usize], phases: &mut [f32]) {
    let full = w / S;
    for (line, phased) in image.chunks_exact(w).zip(phases.chunks_exact_mut(w)) {
        let (body, tail) = line.split_at(full * S);
        for (r, &start) in starts.iter().enumerate().take(S) {
            for (d, pixels) in phased[start..start + full].iter_mut().zip(body.chunks_exact(S)) {
                *d = pixels[r];
            }
        }
        for (&start, v) in starts.iter().zip(tail) {
            phased[start + full] = *v;
        }
    }
}

/// Copies a short run (a row of a convolution's output, 2 to 55 pixels in the nets) with a few
/// fixed-size moves instead of a call to `memcpy`, which costs more than the copy at this size.
fn copy_short(dst: &mut [f32], src: &[f32]) {
    let n = dst.len();
    if !(8..=24).contains(&n) {
        dst.copy_from_slice(src);
        return;
    }
    // Up to three 8-float moves; the last may overlap the one before (it writes the same values).
    dst[..8].copy_from_slice(&src[..8]);
    if n > 16 {
        dst[8..16].copy_from_slice(&src[8..16]);
    }
    dst[n - 8..].copy_from_slice(&src[n - 8..n]);
}

/// A thread's buffers for convolving one image after another.
#[derive(Default)]
pub(crate) struct Scratch {
    /// The image's rows split into phases ([`Geometry::columns_into`]).
    pub phases: Vec<f32>,
    /// The padded product of [`Geometry::conv_relu`] (or any other product).
    pub product: Vec<f32>,
    /// A column matrix.
    pub columns: Vec<f32>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
}

impl Scratch {
    /// Runs `f` with this thread's scratch buffers, which live as long as the thread (rayon's
    /// workers live as long as the process), so a step does not allocate and zero them again.
    pub(crate) fn with<R>(f: impl FnOnce(&mut Scratch) -> R) -> R {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut scratch) => f(&mut scratch),
            // Re-entered on this thread (a task stolen while `f` waited): fresh buffers.
            Err(_) => f(&mut Scratch::default()),
        })
    }
}

/// A row-major or transposed view of a matrix in a slice: element (i, j) at `i*rs + j*cs`.
#[derive(Clone, Copy)]
pub(crate) struct Mat<'a> {
    pub data: &'a [f32],
    pub rs: usize,
    pub cs: usize,
}

impl<'a> Mat<'a> {
    /// A row-major matrix with `cols` columns.
    pub fn rows(data: &'a [f32], cols: usize) -> Mat<'a> {
        Mat { data, rs: cols, cs: 1 }
    }

    /// The transpose of a row-major matrix with `cols` columns.
    pub fn transposed(data: &'a [f32], cols: usize) -> Mat<'a> {
        Mat { data, rs: 1, cs: cols }
    }
}

impl Mat<'_> {
    /// The slice holds every element of a `rows × cols` view.
    fn covers(&self, rows: usize, cols: usize) -> bool {
        rows == 0 || cols == 0 || (rows - 1) * self.rs + (cols - 1) * self.cs < self.data.len()
    }
}

/// `dst (m×n, row-major) = [dst +] lhs (m×k) · rhs (k×n)`, on this thread.
pub(crate) fn matmul(m: usize, n: usize, k: usize, dst: &mut [f32], accumulate: bool, lhs: Mat<'_>, rhs: Mat<'_>) {
    product(m, n, k, dst, accumulate, lhs, rhs, gemm::Parallelism::None)
}

/// [`matmul`] split over rayon's threads, for products too large for one.
pub(crate) fn matmul_parallel(m: usize, n: usize, k: usize, dst: &mut [f32], accumulate: bool, lhs: Mat<'_>, rhs: Mat<'_>) {
    product(m, n, k, dst, accumulate, lhs, rhs, gemm::Parallelism::Rayon(0))
}

#[allow(clippy::too_many_arguments)]
fn product(m: usize, n: usize, k: usize, dst: &mut [f32], accumulate: bool, lhs: Mat<'_>, rhs: Mat<'_>, parallelism: gemm::Parallelism) {
    assert!(dst.len() >= m * n && lhs.covers(m, k) && rhs.covers(k, n), "conv: matmul operands out of bounds");
    // SAFETY: the assert above checks that every element the product reads or writes lies in
    // its slice; `dst` is borrowed mutably, so it aliases neither operand.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.cs as isize,
            lhs.rs as isize,
            rhs.data.as_ptr(),
            rhs.cs as isize,
            rhs.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// The convolution with its bias and the ReLU that follows it in every net:
/// `relu((N, C, H, W) ⊛ (O, C, k, k) + (O)) → (N, O, Ho, Wo)`. The column matrices of the forward
/// pass are kept for the kernel gradient of the backward pass (for AlexNet and VGG16; MyNet's
/// written-out step in `learn::step` rebuilds them instead).
struct ConvReluOp {
    shape: ConvShape,
    cols: Mutex<Option<Arc<Vec<Vec<f32>>>>>,
}

impl CustomOp3 for ConvReluOp {
    fn name(&self) -> &'static str {
        "pitlane-conv2d-relu"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout, s3: &CpuStorage, l3: &Layout) -> Result<(CpuStorage, Shape)> {
        let g = Geometry::new(l1.dims(), l2.dims(), self.shape)?;
        let (input, weight, bias) = (f32_elements(s1, l1, "conv input")?, f32_elements(s2, l2, "conv kernel")?, f32_elements(s3, l3, "conv bias")?);
        if bias.len() != g.cout {
            bail!("conv: {} biases for {} output channels", bias.len(), g.cout);
        }
        let l = g.positions();
        let mut out = vec![0f32; g.batch * g.cout * l];
        let each = |scratch: &mut Scratch, (image, out): (&[f32], &mut [f32])| {
            let mut columns = Vec::new();
            g.columns_into(image, &mut scratch.phases, &mut columns);
            g.conv_relu(weight, bias, &columns, &mut scratch.product, out);
            columns
        };
        let cols: Vec<Vec<f32>> = if g.batch == 1 {
            // A single image (the autopilot's step): no thread hand-off.
            vec![Scratch::with(|scratch| each(scratch, (input, &mut out)))]
        } else {
            input.par_chunks(g.image()).zip(out.par_chunks_mut(g.cout * l)).map(|job| Scratch::with(|scratch| each(scratch, job))).collect()
        };
        *self.cols.lock().map_err(poisoned)? = Some(Arc::new(cols));
        Ok((CpuStorage::F32(out), Shape::from((g.batch, g.cout, g.ho, g.wo))))
    }

    fn bwd(&self, input: &Tensor, weight: &Tensor, _bias: &Tensor, out: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let geometry = Geometry::new(input.dims(), weight.dims(), self.shape)?;
        let Some(cols) = self.cols.lock().map_err(poisoned)?.clone() else {
            bail!("conv: backward pass without a forward pass");
        };
        // Through the ReLU: the gradient where the output was positive.
        let grad = grad.contiguous()?.apply_op2_no_bwd(out, &ReluGrad)?;
        let (kk, o) = (geometry.patch(), geometry.cout);
        let both = grad.apply_op1_no_bwd(&KernelGrad { geometry, cols })?;
        let kernel_grad = both.narrow(1, 0, kk)?.reshape(weight.dims())?;
        let bias_grad = both.narrow(1, kk, 1)?.reshape(o)?;
        // The first layer's input is data: nothing upstream wants its gradient.
        let input_grad =
            if input.track_op() { Some(grad.apply_op2_no_bwd(weight, &InputGrad { shape: self.shape, input: input.dims().to_vec() })?) } else { None };
        Ok((input_grad, Some(kernel_grad), Some(bias_grad)))
    }
}

/// The gradient through a ReLU (and a dropout after it, which scaled what it kept by `scale`),
/// from the layer's output: the output is positive exactly where the ReLU passed and dropout
/// kept; elsewhere the gradient is 0.
pub(crate) fn through_relu(grad: &mut [f32], out: &[f32], scale: f32) {
    for (g, o) in grad.iter_mut().zip(out) {
        *g = if *o > 0.0 { *g * scale } else { 0.0 };
    }
}

/// `grad ⊙ (out > 0)`.
struct ReluGrad;

impl CustomOp2 for ReluGrad {
    fn name(&self) -> &'static str {
        "pitlane-relu-grad"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let (grad, out) = (f32_elements(s1, l1, "conv gradient")?, f32_elements(s2, l2, "conv output")?);
        if grad.len() != out.len() {
            bail!("conv: gradient {:?} does not match output {:?}", l1.dims(), l2.dims());
        }
        let mut masked = grad.to_vec();
        through_relu(&mut masked, out, 1.0);
        Ok((CpuStorage::F32(masked), l1.shape().clone()))
    }
}

/// `∂L/∂kernel` and `∂L/∂bias` from `∂L/∂(pre-activation)` and the forward pass's columns:
/// `(O, CKK + 1)`, the kernel gradient Σ over images of `grad (O×L) · columnsᵀ (L×CKK)`, then the
/// bias gradient (the sum of each output channel's gradient) as the last column.
struct KernelGrad {
    geometry: Geometry,
    cols: Arc<Vec<Vec<f32>>>,
}

impl CustomOp1 for KernelGrad {
    fn name(&self) -> &'static str {
        "pitlane-conv2d-kernel-grad"
    }

    fn cpu_fwd(&self, s: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let (g, grad) = (self.geometry, f32_elements(s, layout, "conv gradient")?);
        let (kk, l) = (g.patch(), g.positions());
        if grad.len() != g.batch * g.cout * l || self.cols.len() != g.batch {
            bail!("conv: gradient {:?} does not match the forward pass", layout.dims());
        }
        let zero = || (vec![0f32; kk * g.cout], vec![0f32; g.cout]);
        let (kernel_t, bias) = grad
            .par_chunks(g.cout * l)
            .zip(self.cols.par_iter())
            .fold(zero, |(mut kernel_t, mut bias), (grad, cols)| {
                g.kernel_grad(grad, cols, &mut kernel_t, &mut bias);
                (kernel_t, bias)
            })
            .reduce(zero, |(mut k1, mut b1), (k2, b2)| {
                k1.iter_mut().zip(k2).for_each(|(x, y)| *x += y);
                b1.iter_mut().zip(b2).for_each(|(x, y)| *x += y);
                (k1, b1)
            });
        let kernel_t = &kernel_t;
        let both: Vec<f32> = (0..g.cout).flat_map(|o| (0..kk).map(move |t| kernel_t[t * g.cout + o]).chain([bias[o]])).collect();
        Ok((CpuStorage::F32(both), Shape::from((g.cout, kk + 1))))
    }
}

/// `∂L/∂input` from `∂L/∂out` and the kernel: col2im of `kernelᵀ (CKK×O) · grad (O×L)`.
struct InputGrad {
    shape: ConvShape,
    input: Vec<usize>,
}

impl CustomOp2 for InputGrad {
    fn name(&self) -> &'static str {
        "pitlane-conv2d-input-grad"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let (grad, weight) = (f32_elements(s1, l1, "conv gradient")?, f32_elements(s2, l2, "conv kernel")?);
        let g = Geometry::new(&self.input, l2.dims(), self.shape)?;
        let mut out = vec![0f32; g.batch * g.image()];
        out.par_chunks_mut(g.image())
            .zip(grad.par_chunks(g.cout * g.positions()))
            .for_each_init(Vec::new, |cols, (image, grad)| g.input_grad(weight, grad, cols, image));
        Ok((CpuStorage::F32(out), Shape::from(self.input.as_slice())))
    }
}

/// A convolution layer with bias, followed by a ReLU; its weights are stored as
/// `candle_nn::Conv2d` stores them.
pub struct ConvRelu {
    weight: Tensor,
    bias: Tensor,
    shape: ConvShape,
}

impl ConvRelu {
    /// Weights named `weight` and `bias` under `vb`, initialised as `candle_nn::conv2d` does.
    pub fn new(cin: usize, cout: usize, shape: ConvShape, vb: VarBuilder) -> Result<ConvRelu> {
        let weight = vb.get_with_hints((cout, cin, shape.kernel, shape.kernel), "weight", candle_nn::init::DEFAULT_KAIMING_NORMAL)?;
        let bound = 1. / (cin as f64).sqrt();
        let bias = vb.get_with_hints(cout, "bias", candle_nn::Init::Uniform { lo: -bound, up: bound })?;
        Ok(ConvRelu { weight, bias, shape })
    }

    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    pub fn bias(&self) -> &Tensor {
        &self.bias
    }

    pub fn shape(&self) -> ConvShape {
        self.shape
    }
}

impl Module for ConvRelu {
    /// `relu(conv(input) + bias)`, differentiable.
    fn forward(&self, input: &Tensor) -> Result<Tensor> {
        input.contiguous()?.apply_op3(&self.weight, &self.bias, ConvReluOp { shape: self.shape, cols: Mutex::new(None) })
    }
}
