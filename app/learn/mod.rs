//! Models (candle): the paper's nets, their training, and checkpoints.

pub mod adam;
pub mod checkpoint;
pub mod conv;
pub mod dropout;
pub mod init;
pub mod nets;
pub mod policy;
pub mod pool;
pub mod step;
pub mod train;

/// The f32 elements of a custom op's operand, which must be contiguous; `what` names the operand
/// in the error ("conv kernel").
pub(crate) fn f32_elements<'a>(s: &'a candle_core::CpuStorage, l: &candle_core::Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let candle_core::CpuStorage::F32(data) = s else { candle_core::bail!("{what} must be f32") };
    match l.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => candle_core::bail!("{what} must be contiguous"),
    }
}

/// The error for a lock (an op's cache, the weights) left poisoned by a thread that panicked.
pub(crate) fn poisoned<T>(_: T) -> candle_core::Error {
    candle_core::Error::Msg("a thread panicked while holding a lock of the nets' state".into())
}

/// Keeps freed buffers in the process instead of handing them back to the kernel.
///
/// candle allocates a fresh buffer for every intermediate tensor of every step. glibc serves
/// buffers above its mmap threshold with `mmap` and returns them with `munmap` on free, so each
/// training step page-faults its activations and gradients in again: a fifth of MyNet's step
/// went to the kernel. Raising the mmap and trim thresholds (to 32 MiB, glibc's maximum, and 512 MiB) keeps those
/// pages mapped and reused (759 against 490 samples/s in `pitlane bench train`).
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; it is called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
}
