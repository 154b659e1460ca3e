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

use candle_core::{CpuStorage, CustomOp1, CustomOp2, CustomOp3, Layout, Module, Result, Shape, Tensor, bail};
use candle_nn::VarBuilder;
use super::{f32_elements, poisoned};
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

    /// The patch matrix of one image, `(Ho·Wo) × (C·k·k)` row-major: row `(oy, ox)` is the
    /// receptive field of that output, `patches[(oy, ox), (c, ky, kx)] =
    /// image[c, oy*s + ky - p, ox*s + kx - p]` (0 in the padding). Built by appending whole
    /// kernel rows, so no pass is spent zeroing it first and the copies are contiguous.
    fn patches(&self, image: &[f32]) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.patch() * self.positions());
        self.patches_into(image, &mut out);
        out
    }

    /// [`Geometry::patches`] into `out` (cleared first), reusing its allocation.
    pub(crate) fn patches_into(&self, image: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.reserve(self.patch() * self.positions());
        for oy in 0..self.ho {
            for ox in 0..self.wo {
                let x0 = (ox * self.stride).checked_sub(self.pad).filter(|x| x + self.k <= self.w);
                for c in 0..self.cin {
                    let plane = &image[c * self.h * self.w..(c + 1) * self.h * self.w];
                    for ky in 0..self.k {
                        let Some(y) = self.source(oy, ky, self.h) else {
                            out.extend(std::iter::repeat_n(0.0, self.k));
                            continue;
                        };
                        let line = &plane[y * self.w..(y + 1) * self.w];
                        match x0 {
                            Some(x0) => extend_row(out, &line[x0..x0 + self.k]),
                            None => out.extend((0..self.k).map(|kx| self.source(ox, kx, self.w).map_or(0.0, |x| line[x]))),
                        }
                    }
                }
            }
        }
    }

    /// Adds each entry of a column matrix — the transpose of [`Geometry::patches`], `(C·k·k) ×
    /// (Ho·Wo)` — back onto its pixel.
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

/// Appends one kernel row of pixels. The nets' kernels are 3, 5 or 11 wide: copies of a size
/// known at compile time are inlined moves, where a slice copy of a few floats is a `memcpy`
/// call (a tenth of MyNet's step went to those calls).
fn extend_row(out: &mut Vec<f32>, row: &[f32]) {
    fn fixed<const K: usize>(out: &mut Vec<f32>, row: &[f32]) {
        match <&[f32; K]>::try_from(row) {
            Ok(row) => out.extend_from_slice(row),
            Err(_) => out.extend_from_slice(row),
        }
    }
    match row.len() {
        3 => fixed::<3>(out, row),
        5 => fixed::<5>(out, row),
        11 => fixed::<11>(out, row),
        _ => out.extend_from_slice(row),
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
/// pass (patches) are kept for the kernel gradient of the backward pass.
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
        let (kk, l) = (g.patch(), g.positions());
        let mut out = vec![0f32; g.batch * g.cout * l];
        let each = |(image, out): (&[f32], &mut [f32])| {
            let cols = g.patches(image);
            for (row, b) in out.chunks_mut(l).zip(bias) {
                row.fill(*b);
            }
            // out (O×L) = kernel (O×CKK) · patchesᵀ (CKK×L)
            matmul(g.cout, l, kk, out, true, Mat { data: weight, rs: kk, cs: 1 }, Mat { data: &cols, rs: 1, cs: kk });
            out.iter_mut().for_each(|v| *v = v.max(0.0));
            cols
        };
        let cols: Vec<Vec<f32>> = if g.batch == 1 {
            // A single image (the autopilot's step): no thread hand-off.
            vec![each((input, &mut out))]
        } else {
            input.par_chunks(g.image()).zip(out.par_chunks_mut(g.cout * l)).map(each).collect()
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
        let input_grad = if input.track_op() { Some(grad.apply_op2_no_bwd(weight, &InputGrad { shape: self.shape, input: input.dims().to_vec() })?) } else { None };
        Ok((input_grad, Some(kernel_grad), Some(bias_grad)))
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
        let masked = grad.iter().zip(out).map(|(g, o)| if *o > 0.0 { *g } else { 0.0 }).collect();
        Ok((CpuStorage::F32(masked), l1.shape().clone()))
    }
}

/// `∂L/∂kernel` and `∂L/∂bias` from `∂L/∂(pre-activation)` and the forward pass's columns:
/// `(O, CKK + 1)`, the kernel gradient Σ over images of `grad (O×L) · patches (L×CKK)`, then the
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
        let zero = || (vec![0f32; g.cout * kk], vec![0f32; g.cout]);
        let (kernel, bias) = grad
            .par_chunks(g.cout * l)
            .zip(self.cols.par_iter())
            .fold(zero, |(mut kernel, mut bias), (grad, cols)| {
                matmul(g.cout, kk, l, &mut kernel, true, Mat { data: grad, rs: l, cs: 1 }, Mat { data: cols, rs: kk, cs: 1 });
                for (b, row) in bias.iter_mut().zip(grad.chunks(l)) {
                    *b += row.iter().sum::<f32>();
                }
                (kernel, bias)
            })
            .reduce(zero, |(mut k1, mut b1), (k2, b2)| {
                k1.iter_mut().zip(k2).for_each(|(x, y)| *x += y);
                b1.iter_mut().zip(b2).for_each(|(x, y)| *x += y);
                (k1, b1)
            });
        let both: Vec<f32> = kernel.chunks(kk).zip(bias).flat_map(|(row, b)| row.iter().copied().chain([b])).collect();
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
        let (kk, l) = (g.patch(), g.positions());
        let mut out = vec![0f32; g.batch * g.image()];
        out.par_chunks_mut(g.image()).zip(grad.par_chunks(g.cout * l)).for_each_init(Vec::new, |cols, (image, grad)| {
            cols.resize(kk * l, 0.0);
            matmul(kk, l, g.cout, cols, false, Mat { data: weight, rs: 1, cs: kk }, Mat { data: grad, rs: l, cs: 1 });
            g.col2im(cols, image);
        });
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
