//! Models (candle): the paper's nets, their training, and checkpoints.

pub mod adam;
pub mod checkpoint;
pub mod conv;
pub mod dropout;
pub mod init;
pub mod nets;
pub mod policy;
pub mod pool;
pub mod train;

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
