//! pygame-ce's SSE2 `smoothscale` (fact sheet §8.4), byte for byte: an x pass then a y pass of
//! 16.16 area averaging on 8-bit values. The fixed-point walk is the same for every line, so it
//! is planned once ([`Plan`]): each output is the sum of whole source pixels plus its shares of
//! the two boundary pixels around it, scaled, with pygame's 16-bit lanes and `pmulhuw`
//! arithmetic.
//!
//! The x pass — most of the exact observation's cost — runs on one of three paths, chosen once
//! by what the CPU has ([`Isa`]) and held to one another on every pixel by the tests:
//! - AVX-512 and AVX2 run it on 16 or 8 rows at once: a block of the rows is transposed in
//!   registers so that each vector holds one column (lane r = row r), the segments are summed
//!   and closed column after column exactly as pygame walks one row, and the outputs are
//!   transposed back. The runs of 9–10 pixels a 1000 → 96 shrink sums stop mattering: every
//!   add serves 8 or 16 rows. On a surface held in cells most of that is skipped: a cell of one
//!   colour is summed without its pixels, a segment held in pixels in one or two rows reads
//!   those rows as they are, and a block of cells alike in every row is closed once, a lane a
//!   segment, and stored into each row.
//! - the portable path runs row by row: a segment's pixels summed as three 21-bit channel fields
//!   of one u64, then every output of the line closed at once in u16 lanes, which LLVM
//!   vectorises.
//!
//! Between the passes each output pixel is 4 bytes, `0x00RRGGBB` little-endian as the surface
//! holds it (the fourth lane stays 0), so that vectors store whole pixels.

use super::pygame::{MIXED, Surface};

/// The instructions the x pass runs with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// Plain Rust, on any CPU.
    Portable,
    /// x86_64 with AVX2: 8 rows at a time.
    Avx2,
    /// x86_64 with AVX-512 F and BW (and AVX2, whose 128- and 256-bit shuffles its code uses
    /// too): 16 rows at a time.
    Avx512,
}

impl Isa {
    /// The fastest path this CPU runs.
    pub fn detected() -> Isa {
        Isa::available().into_iter().last().unwrap_or(Isa::Portable)
    }

    /// Every path this CPU runs, slowest (portable) first.
    pub fn available() -> Vec<Isa> {
        let mut paths = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                paths.push(Isa::Avx2);
            }
            // (With AVX2 too: the AVX-512 path's code uses its 128- and 256-bit instructions.)
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bw")
            {
                paths.push(Isa::Avx512);
            }
        }
        paths
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }
}

/// `pygame.transform.smoothscale(src, (dst_w, dst_h))` into `out` (RGB rows); `tmp` holds the x
/// pass.
pub fn smoothscale(src: &Surface, dst_w: usize, dst_h: usize, out: &mut [u8], tmp: &mut Vec<u8>) {
    let mut shrink = Shrink::new(src.width, src.height, dst_w, dst_h);
    shrink.x_pass(src, tmp);
    shrink.y_pass(tmp, out);
}

/// [`smoothscale`] in its two passes, planned once for a size, so that both can run band by
/// band as the surface is drawn (`render::raster`), while each band is still in the cache.
pub struct Shrink {
    src: (usize, usize),
    dst: (usize, usize),
    isa: Isa,
    xs: Plan,
    ys: Plan,
    /// The portable path's lanes of one line.
    lanes: Lanes,
    /// The vector paths' transposed columns of one group of rows, its outputs, and its cells
    /// held as one colour (transposed like the columns: vector j holds segment j of every row).
    columns: Vec<u32>,
    outputs: Vec<u32>,
    flats: Vec<u32>,
    /// The y pass's leftover share of each lane's boundary row, from one output to the next,
    /// and the output it is for.
    y_carry: Vec<u16>,
    y_next: usize,
    /// Each x-pass segment's share of its boundary pixel, the next output's, and its count of
    /// whole pixels, in both 16-bit halves of a word (room for whole vectors past the last).
    segment_shares: [Vec<u32>; 3],
}

impl Shrink {
    pub fn new(src_w: usize, src_h: usize, dst_w: usize, dst_h: usize) -> Shrink {
        Shrink::build(src_w, src_h, dst_w, dst_h, Isa::detected())
    }

    /// A shrink on the path `isa`, if this CPU runs it.
    pub fn with_isa(src_w: usize, src_h: usize, dst_w: usize, dst_h: usize, isa: Isa) -> Option<Shrink> {
        Isa::available().contains(&isa).then(|| Shrink::build(src_w, src_h, dst_w, dst_h, isa))
    }

    fn build(src_w: usize, src_h: usize, dst_w: usize, dst_h: usize, isa: Isa) -> Shrink {
        let xs = Plan::new(src_w, dst_w);
        let lanes = Lanes::new(&xs);
        // Room for 16 rows of the ring of columns and of every output, in whole vectors.
        let (columns, outputs) = (vec![0; xs.ring(16) * 16], vec![0; dst_w.next_multiple_of(16) * 16]);
        let flats = outputs.clone();
        let share = |f: fn(&Segment) -> usize| {
            let both = |s: &Segment| u32::from(f(s) as u16) * 0x1_0001;
            let mut lanes: Vec<u32> = xs.segments.iter().map(both).collect();
            lanes.resize(xs.segments.len().next_multiple_of(16), 0);
            lanes
        };
        let segment_shares = [share(|s| s.counter as usize), share(|s| s.frac as usize), share(|s| s.whole)];
        Shrink {
            src: (src_w, src_h),
            dst: (dst_w, dst_h),
            isa,
            xs,
            ys: Plan::new(src_h, dst_h),
            lanes,
            columns,
            outputs,
            flats,
            y_carry: Vec::new(),
            y_next: 0,
            segment_shares,
        }
    }

    /// The first column of each output's segment: the cells to draw a surface in
    /// ([`Surface::with_cells`]) so that the x pass sums a cell of one colour without reading
    /// its pixels.
    pub fn segment_firsts(&self) -> Vec<usize> {
        self.xs.segments.iter().map(|s| s.first).collect()
    }

    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// The x pass of the rows `src` holds, into the same rows of `tmp` (`src_h` lines of
    /// `dst_w` 4-byte pixels, sized here).
    pub fn x_pass(&mut self, src: &Surface, tmp: &mut Vec<u8>) {
        let (sw, sh) = self.src;
        // A surface held in cells other than the segments: its pixels made whole first.
        let cells = match src.cells() {
            Some((firsts, flat))
                if src.width == sw && firsts.len() == self.xs.segments.len() && firsts.iter().zip(&self.xs.segments).all(|(&a, s)| a as usize == s.first) =>
            {
                Some(flat)
            }
            Some((_, flat)) if flat.iter().any(|&f| f != MIXED) => {
                let mut whole = src.clone();
                whole.materialise();
                return self.x_pass(&whole, tmp);
            }
            _ => None,
        };
        let line = self.dst.0 * 4;
        tmp.resize(line * sh, 0);
        let band = src.band();
        let rows = (src.pixels.len() / sw.max(1)).min(sh.saturating_sub(band.start));
        let (pixels, out) = (&src.pixels[..rows * sw], &mut tmp[band.start * line..(band.start + rows) * line]);
        let flats = cells.map(|flat| (flat, self.xs.segments.len()));
        let done = match self.isa {
            // SAFETY: `isa` is a path this CPU runs (`Shrink::build` is only given those).
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { self.x_pass_avx512(pixels, flats, out) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { self.x_pass_avx2(pixels, flats, out) },
            _ => 0,
        };
        // The rows left over from whole groups (all of them on the portable path).
        for (r, (row, line)) in pixels.chunks_exact(sw).zip(out.chunks_exact_mut(line)).enumerate().skip(done) {
            self.x_pass_row(row, flats.map(|(flat, n)| &flat[r * n..(r + 1) * n]), line);
        }
    }

    /// The portable x pass of one row, whose cells are `flats` if it is held in cells.
    fn x_pass_row(&mut self, row: &[u32], flats: Option<&[u32]>, line: &mut [u8]) {
        let field = |sum: u64, shift: u32| ((sum >> shift) & 0x1F_FFFF) as u16;
        let lanes = &mut self.lanes;
        let outputs = lanes.whole.chunks_exact_mut(4).zip(lanes.boundary.chunks_exact_mut(4));
        for (j, (seg, (whole, boundary))) in self.xs.segments.iter().zip(outputs).enumerate() {
            // A 1000 → 96 segment has at most 11 pixels: every channel's sum stays in its field,
            // as it does up to 8,224 pixels a segment (pygame's own 16-bit lanes wrap past 257,
            // and `as u16` wraps with them). A segment of one colour is that colour times its
            // whole pixels, wrapped the same way.
            let (sum, b) = match flats.map_or(MIXED, |f| f[j]) {
                MIXED => sum_and_boundary(&row[seg.first..=seg.boundary]),
                colour => {
                    let c = spread_channels(colour);
                    (c.wrapping_mul(seg.whole as u64), c)
                }
            };
            // Blue, green, red: the bytes of a little-endian 0x00RRGGBB.
            for (c, shift) in [0, 21, 42].into_iter().enumerate() {
                whole[c] = field(sum, shift);
                boundary[c] = field(b, shift) * 4;
            }
        }
        self.xs.close(lanes, line);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw")]
    fn x_pass_avx512(&mut self, pixels: &[u32], flats: Option<(&[u32], usize)>, out: &mut [u8]) -> usize {
        // SAFETY: this function runs only where AVX-512 F and BW are (its target features).
        unsafe { self.x_pass_wide::<wide::Avx512>(pixels, flats, out) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn x_pass_avx2(&mut self, pixels: &[u32], flats: Option<(&[u32], usize)>, out: &mut [u8]) -> usize {
        // SAFETY: this function runs only where AVX2 is (its target feature).
        unsafe { self.x_pass_wide::<wide::Avx2>(pixels, flats, out) }
    }

    /// The x pass of as many whole groups of `V::LANES` rows as `pixels` holds (their cells
    /// `flats`, `(cells, cells a row)`, if the rows are held in cells); returns the rows done.
    ///
    /// # Safety
    /// The CPU runs `V`'s instructions, and `flats` (if any) holds `cells ≥` the segments' count
    /// cells for every row of `pixels` (as [`Shrink::x_pass`] checks: the surface is this
    /// shrink's width, held in its segments).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn x_pass_wide<V: wide::Wide>(&mut self, pixels: &[u32], flats: Option<(&[u32], usize)>, out: &mut [u8]) -> usize {
        let lanes = V::LANES;
        let (sw, dw) = (self.src.0, self.dst.0);
        let segments = &self.xs.segments[..self.xs.segments.len().min(dw)];
        let groups = pixels.len() / (sw * lanes);
        debug_assert!(flats.is_none_or(|(flat, cells)| cells >= segments.len() && flat.len() >= groups * lanes * cells));
        // The ring of columns: a power of two that holds a whole segment and the block read
        // past it (`Shrink::build` sized the buffer for the widest vectors).
        let ring = self.xs.ring(lanes) - 1;
        let (columns, outputs, flat_columns) = (self.columns.as_mut_ptr(), self.outputs.as_mut_ptr(), self.flats.as_mut_ptr());
        let every_lane = (1u32 << lanes) - 1;
        // SAFETY (the whole body): the CPU runs `V` (the caller's promise); every pointer stays
        // in its buffer — `pixels` holds `groups · lanes` rows of `sw` pixels, `flats` as many
        // rows of `cells ≥ segments` cells, and `out` as many lines of `dw` 4-byte pixels;
        // `columns` holds the ring's columns (indices masked by `ring`), `outputs` and
        // `flat_columns` every output rounded up to 16, all at 16 lanes; each transpose reads
        // and writes only the lanes and vectors its counts name (a vector loaded under an
        // empty mask reads nothing); every segment's pixels lie in `0..sw`, and the rows a
        // segment reads as they are (`first_row`, `last_row`) are of the group. A block closed
        // once reads `lanes` rows of `lanes` cells (`j0 + lanes ≤ segments ≤ cells`), the
        // segments' shares `j0..j0 + lanes` (`segment_shares` is whole vectors long), and
        // stores `lanes` outputs at `j0` of each of the group's lines (`j0 + lanes ≤ dw`).
        unsafe {
            let (rb_mask, g_mask) = (V::splat(0x00FF_00FF), V::splat(0xFF));
            let recip = V::splat16(self.xs.recip as u16);
            // A segment's shares of its boundary pixel and its count of whole pixels, in every
            // lane (as `segment_shares` holds them a segment a lane).
            let splat_shares = |seg: &Segment| [V::splat16(seg.counter as u16), V::splat16(seg.frac as u16), V::splat16(seg.whole as u16)];
            for g in 0..groups {
                let src = pixels.as_ptr().add(g * lanes * sw);
                let dst = out.as_mut_ptr().cast::<u32>().add(g * lanes * dw);
                let (mut carry_rb, mut carry_g) = (V::splat(0), V::splat(0));
                // The group's columns are transposed a block of `lanes` at a time, just before
                // a segment needs them, into a ring that stays in L1: vector x holds column x
                // of every row. Blocks no segment reads a pixel of (their cells all one
                // colour) are skipped.
                let mut ready = 0;
                let column = |x: usize| columns.add((x & ring) * lanes);
                for j0 in (0..segments.len()).step_by(lanes) {
                    let m = lanes.min(segments.len() - j0);
                    let cells_at = flats.map(|(flat, cells)| (flat.as_ptr().add(g * lanes * cells + j0), cells));
                    // A block of cells each of one colour, every row's alike (most of them: a
                    // shape's edge crosses a row's cells in one place): each output is the same
                    // in every row but for the first, which takes each row's carry. So the
                    // block is closed once, with a lane a segment, and stored into every row.
                    if m == lanes
                        && let Some((at, cells)) = cells_at
                        && let Some(row) = V::same_rows(at, cells)
                    {
                        debug_assert!(j0 + lanes <= cells && j0 + lanes <= dw);
                        let [rb, g, _, _] = one_colour_sums(V::splat(*at), [carry_rb, carry_g], splat_shares(&segments[j0]), [rb_mask, g_mask]);
                        let first = V::pixels(rb.mulhi16(recip), g.mulhi16(recip));
                        // A lane a segment, each carrying into the next lane what it leaves.
                        let shares = self.segment_shares.each_ref().map(|s| V::load(s.as_ptr().add(j0)));
                        let [rb, g, next_rb, next_g] = one_colour_sums(row, [V::splat(0), V::splat(0)], shares, [rb_mask, g_mask]);
                        let rest = V::pixels(rb.add16(next_rb.shift_up()).mulhi16(recip), g.add16(next_g.shift_up()).mulhi16(recip));
                        for r in 0..lanes {
                            rest.with_first_from(first, r).store(dst.add(r * dw + j0));
                        }
                        (carry_rb, carry_g) = (next_rb.splat_last(), next_g.splat_last());
                        continue;
                    }
                    // The block's cells, transposed: vector j holds segment j's cell of every row.
                    if let Some((src, src_stride)) = cells_at {
                        let (loads, load_len, dst, dst_stride, stores, store_len) = (lanes, m, flat_columns.add(j0 * lanes), lanes, m, lanes);
                        V::transpose(wide::Block { src, src_stride, loads, load_len, dst, dst_stride, stores, store_len });
                    }
                    for (j, seg) in segments.iter().enumerate().skip(j0).take(m) {
                        let shares = splat_shares(seg);
                        // The rows whose segment is held in its pixels.
                        let cells = if flats.is_some() { V::load(flat_columns.add(j * lanes)) } else { V::splat(MIXED) };
                        let (mixed, mixed_lanes) = cells.sign_lanes();
                        // Where the rows' segments are of one colour: the sum of its whole pixels
                        // is the colour times their count.
                        let [rb, g, next_rb, next_g] = if mixed_lanes == 0 {
                            one_colour_sums(cells, [carry_rb, carry_g], shares, [rb_mask, g_mask])
                        } else {
                            let [counter, frac, _] = shares;
                            // Where one or two rows hold the segment in pixels (more than half
                            // the time), their pixels are read as they are, each column of them
                            // spread over every lane (the others' sums are not used); otherwise
                            // the columns of every row, transposed.
                            let (first_row, last_row) = (mixed_lanes.trailing_zeros() as usize, 31 - mixed_lanes.leading_zeros() as usize);
                            let few = mixed_lanes.count_ones() <= 2;
                            let (a, b) = (src.add(first_row * sw), src.add(last_row * sw));
                            if !few {
                                ready = ready.max(seg.first - seg.first % lanes);
                                while ready <= seg.boundary {
                                    let n = lanes.min(sw - ready);
                                    let (dst, dst_stride, stores, store_len) = (column(ready), lanes, n, lanes);
                                    V::transpose(wide::Block {
                                        src: src.add(ready),
                                        src_stride: sw,
                                        loads: lanes,
                                        load_len: n,
                                        dst,
                                        dst_stride,
                                        stores,
                                        store_len,
                                    });
                                    ready += lanes;
                                }
                            }
                            let column = |x: usize| if few { V::splat_with_lane(*a.add(x), *b.add(x), last_row) } else { V::load(column(x)) };
                            // Red and blue in the two 16-bit halves of each lane, green in the low
                            // one.
                            let (mut rb, mut g) = (carry_rb, carry_g);
                            for x in seg.first..seg.boundary {
                                let p = column(x);
                                rb = rb.add16(p.and(rb_mask));
                                g = g.add16(p.shr8().and(g_mask));
                            }
                            let p = column(seg.boundary);
                            let (b_rb, b_g) = (p.and(rb_mask).shl2(), p.shr8().and(g_mask).shl2());
                            let summed = [rb.add16(b_rb.mulhi16(counter)), g.add16(b_g.mulhi16(counter)), b_rb.mulhi16(frac), b_g.mulhi16(frac)];
                            if mixed_lanes == every_lane {
                                summed
                            } else {
                                let flat = one_colour_sums(cells, [carry_rb, carry_g], shares, [rb_mask, g_mask]);
                                let ([rb, g, next_rb, next_g], [f_rb, f_g, f_next_rb, f_next_g]) = (summed, flat);
                                [V::select(mixed, rb, f_rb), V::select(mixed, g, f_g), V::select(mixed, next_rb, f_next_rb), V::select(mixed, next_g, f_next_g)]
                            }
                        };
                        (carry_rb, carry_g) = (next_rb, next_g);
                        let pixel = V::pixels(rb.mulhi16(recip), g.mulhi16(recip));
                        pixel.store(outputs.add(j * lanes));
                    }
                    // The block's outputs back into the group's lines.
                    let (src, src_stride, loads, load_len) = (outputs.add(j0 * lanes), lanes, m, lanes);
                    V::transpose(wide::Block { src, src_stride, loads, load_len, dst: dst.add(j0), dst_stride: dw, stores: lanes, store_len: m });
                }
            }
        }
        groups * lanes
    }

    /// The y pass over all of `tmp` into `out` (`dst_h` rows of `dst_w` RGB pixels).
    pub fn y_pass(&mut self, tmp: &[u8], out: &mut [u8]) {
        self.y_pass_rows(tmp, out, 0..self.src.1);
    }

    /// The y pass of the outputs whose last source row is one of `rows`, into their rows of
    /// `out`: run after the x pass of each band in turn from row 0, it shrinks each band's rows
    /// down while they are still in the cache. (Each output carries its share of the row it
    /// ends on to the next; the first starts from none.)
    pub fn y_pass_rows(&mut self, tmp: &[u8], out: &mut [u8], rows: std::ops::Range<usize>) {
        let segments = &self.ys.segments;
        let outputs = segments.partition_point(|s| s.boundary < rows.start)..segments.partition_point(|s| s.boundary < rows.end);
        let mut carry = std::mem::take(&mut self.y_carry);
        carry.resize(self.dst.0 * 4, 0);
        if outputs.start == 0 {
            carry.fill(0);
        }
        debug_assert!(outputs.start == 0 || outputs.start == self.y_next, "the y pass's bands out of order");
        self.y_next = outputs.end;
        match self.isa {
            // SAFETY: `isa` is a path this CPU runs.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { self.y_pass_avx512(tmp, out, outputs, &mut carry) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { self.y_pass_avx2(tmp, out, outputs, &mut carry) },
            _ => self.y_pass_lanes(tmp, out, outputs, &mut carry),
        }
        self.y_carry = carry;
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn y_pass_avx2(&self, tmp: &[u8], out: &mut [u8], outputs: std::ops::Range<usize>, carry: &mut [u16]) {
        // SAFETY: the CPU has AVX2 (this function's feature).
        unsafe { self.y_pass_words::<wide::Avx2>(tmp, out, outputs, carry) }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw")]
    fn y_pass_avx512(&self, tmp: &[u8], out: &mut [u8], outputs: std::ops::Range<usize>, carry: &mut [u16]) {
        // SAFETY: the CPU has AVX-512 F and BW (this function's features).
        unsafe { self.y_pass_words::<wide::Avx512>(tmp, out, outputs, carry) }
    }

    /// [`Shrink::y_pass_rows`] of `outputs` four vectors of `W::WORDS` lanes at a time
    /// ([`y_pass_chunk`]): each lane's sum over its segment's rows kept in a register, closed
    /// with `pmulhuw`, saturated as [`saturate`] does, and the pixels' bytes shuffled into RGB
    /// 16 or 4 at a time. (Left to LLVM, as on the portable path, the sums went through memory
    /// row by row and the multiplies were widened to 32 bits; a vector at a time, each of its
    /// loads was bounds-checked.)
    ///
    /// # Safety
    /// The CPU runs `W`'s instructions and SSSE3.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn y_pass_words<W: wide::Words>(&self, tmp: &[u8], out: &mut [u8], outputs: std::ops::Range<usize>, carry: &mut [u16]) {
        use std::arch::x86_64::*;
        let (dw, ys) = (self.dst.0, &self.ys);
        let lanes = dw * 4;
        let mut line = vec![0u8; lanes];
        // Blue, green, red, 0 of 4 pixels → their red, green, blue (and 4 bytes of nothing).
        // SAFETY: SSE2 is part of x86_64.
        let to_rgb = unsafe { _mm_setr_epi8(2, 1, 0, 6, 5, 4, 10, 9, 8, 14, 13, 12, -1, -1, -1, -1) };
        // (Chunks of four vectors, so that a row's loads are bounds-checked once; then single
        // vectors.)
        let (wide, vector_lanes) = (lanes / (4 * W::WORDS) * (4 * W::WORDS), lanes / W::WORDS * W::WORDS);
        for (seg, out_row) in ys.segments[outputs.clone()].iter().zip(out.chunks_exact_mut(dw * 3).skip(outputs.start)) {
            for c0 in (0..wide).step_by(4 * W::WORDS) {
                // SAFETY: the caller's promise.
                unsafe { y_pass_chunk::<W, 4>(tmp, lanes, c0, seg, ys.recip, carry, &mut line) };
            }
            for c0 in (wide..vector_lanes).step_by(W::WORDS) {
                // SAFETY: as above.
                unsafe { y_pass_chunk::<W, 1>(tmp, lanes, c0, seg, ys.recip, carry, &mut line) };
            }
            let rows = seg.first..seg.first + seg.whole;
            // The lanes left over from whole vectors, as the portable path closes them.
            for k in vector_lanes..lanes {
                let whole = rows.clone().fold(0u16, |w, r| w.wrapping_add(u16::from(tmp[r * lanes + k])));
                line[k] = close_lane(whole, tmp[seg.boundary * lanes + k], &mut carry[k], seg, ys.recip);
            }
            // SAFETY: the caller's promise.
            let mut px = unsafe { W::to_rgb(&line, out_row, to_rgb) };
            // Then four at a time, 16 bytes stored where the row has room for them (the 4 spare
            // overwritten by the next pixels' stores); the last four, and any left over, by way
            // of a copy.
            while px + 4 <= dw {
                let four = &line[px * 4..px * 4 + 16];
                // SAFETY: 16 bytes, in the slice; the caller's promise (SSSE3).
                let rgb = unsafe { _mm_shuffle_epi8(_mm_loadu_si128(four.as_ptr().cast()), to_rgb) };
                if px * 3 + 16 <= out_row.len() {
                    let dst = &mut out_row[px * 3..px * 3 + 16];
                    // SAFETY: 16 bytes, in the slice.
                    unsafe { _mm_storeu_si128(dst.as_mut_ptr().cast(), rgb) };
                } else {
                    let mut bytes = [0u8; 16];
                    // SAFETY: 16 bytes, in the array.
                    unsafe { _mm_storeu_si128(bytes.as_mut_ptr().cast(), rgb) };
                    out_row[px * 3..px * 3 + 12].copy_from_slice(&bytes[..12]);
                }
                px += 4;
            }
            for (rgb, bgrx) in out_row[px * 3..].chunks_exact_mut(3).zip(line[px * 4..].chunks_exact(4)) {
                rgb.copy_from_slice(&[bgrx[2], bgrx[1], bgrx[0]]);
            }
        }
    }

    #[inline(always)]
    fn y_pass_lanes(&self, tmp: &[u8], out: &mut [u8], outputs: std::ops::Range<usize>, carry: &mut [u16]) {
        let (lanes, ys) = (self.dst.0 * 4, &self.ys);
        let (mut whole, mut line) = (vec![0u16; lanes], vec![0u8; lanes]);
        for (seg, out_row) in ys.segments[outputs.clone()].iter().zip(out.chunks_exact_mut(self.dst.0 * 3).skip(outputs.start)) {
            whole.fill(0);
            for src in tmp[seg.first * lanes..(seg.first + seg.whole) * lanes].chunks_exact(lanes) {
                for (w, &v) in whole.iter_mut().zip(src) {
                    // (Wrapping as pygame's 16-bit lanes do past 257 rows a segment.)
                    *w = w.wrapping_add(u16::from(v));
                }
            }
            let boundary = &tmp[seg.boundary * lanes..(seg.boundary + 1) * lanes];
            for (((o, &w), &v), c) in line.iter_mut().zip(whole.iter()).zip(boundary).zip(carry.iter_mut()) {
                *o = close_lane(w, v, c, seg, ys.recip);
            }
            for (rgb, bgrx) in out_row.chunks_exact_mut(3).zip(line.chunks_exact(4)) {
                rgb.copy_from_slice(&[bgrx[2], bgrx[1], bgrx[0]]);
            }
        }
    }
}

/// The y pass of lanes `c0..c0 + W::WORDS·N` of output `seg` (lines of `lanes` bytes in
/// `tmp`) into `line`, its leftover shares into and out of `carry`: the sums in N registers.
///
/// # Safety
/// The CPU runs `W`'s instructions.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn y_pass_chunk<W: wide::Words, const N: usize>(tmp: &[u8], lanes: usize, c0: usize, seg: &Segment, recip: u32, carry: &mut [u16], line: &mut [u8]) {
    let n = W::WORDS;
    // (Every load and store below is of `n` bytes or lanes inside the slice it is taken from,
    // bounds-checked there.)
    // SAFETY (all): the caller's promise, and `n` bytes or lanes in each slice.
    unsafe {
        let load = |bytes: &[u8]| W::load_bytes(bytes[..n].as_ptr());
        let chunk = |r: usize| &tmp[r * lanes + c0..][..n * N];
        // (Wrapping as pygame's 16-bit lanes do past 257 rows a segment.)
        let mut sums = [W::splat(0); N];
        for r in seg.first..seg.first + seg.whole {
            let row = chunk(r);
            for (k, sum) in sums.iter_mut().enumerate() {
                *sum = sum.add(load(&row[n * k..]));
            }
        }
        let (counter, frac, recip) = (W::splat(seg.counter as u16), W::splat(seg.frac as u16), W::splat(recip as u16));
        let (boundary, carried, out) = (chunk(seg.boundary), &mut carry[c0..][..n * N], &mut line[c0..][..n * N]);
        for (k, sum) in sums.into_iter().enumerate() {
            let v4 = load(&boundary[n * k..]).shl2();
            let carried = &mut carried[n * k..][..n];
            let total = v4.mulhi(counter).add(sum).add(W::load(carried.as_ptr()));
            v4.mulhi(frac).store(carried.as_mut_ptr());
            total.mulhi(recip).store_saturated(out[n * k..][..n].as_mut_ptr());
        }
    }
}

/// A segment's red-and-blue and green sums, and the shares of its boundary pixel carried to
/// the next, in rows where every pixel of it is `cells`' colour: the colour times the whole
/// pixels, exactly what summing them gives (pygame's 16-bit lanes wrap alike). `shares`: the
/// segment's shares of its boundary pixel (this output's, the next one's) and its count of whole
/// pixels, in both 16-bit halves of every lane.
///
/// # Safety
/// The CPU runs `V`'s instructions.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn one_colour_sums<V: wide::Wide>(cells: V, [carry_rb, carry_g]: [V; 2], [counter, frac, whole]: [V; 3], [rb_mask, g_mask]: [V; 2]) -> [V; 4] {
    // SAFETY: the caller's promise.
    unsafe {
        let (c_rb, c_g) = (cells.and(rb_mask), cells.shr8().and(g_mask));
        let (b_rb, b_g) = (c_rb.shl2(), c_g.shl2());
        let rb = carry_rb.add16(c_rb.mullo16(whole)).add16(b_rb.mulhi16(counter));
        let g = carry_g.add16(c_g.mullo16(whole)).add16(b_g.mulhi16(counter));
        [rb, g, b_rb.mulhi16(frac), b_g.mulhi16(frac)]
    }
}

/// An XRGB pixel's channels spread over a u64 — blue in bits 0–20, green in 21–41, red in
/// 42–62 — so that one add sums all three of many pixels (up to 8,224 before a field carries).
#[inline(always)]
fn spread_channels(p: u32) -> u64 {
    let p = u64::from(p);
    (p & 0xFF) | ((p & 0xFF00) << 13) | ((p & 0xFF_0000) << 26)
}

/// The [`spread_channels`] sum of a segment's whole pixels (all but the last of `pixels`) and
/// the spread boundary pixel (the last). The lengths a 1000 → 96 shrink has are unrolled: a
/// loop over 9–10 pixels costs more in its own bookkeeping than in the sums.
#[inline(always)]
fn sum_and_boundary(pixels: &[u32]) -> (u64, u64) {
    #[inline(always)]
    fn fixed<const N: usize>(pixels: &[u32; N]) -> (u64, u64) {
        let sum = pixels[..N - 1].iter().fold(0, |s: u64, &p| s.wrapping_add(spread_channels(p)));
        (sum, spread_channels(pixels[N - 1]))
    }
    match pixels.len() {
        10 => <&[u32; 10]>::try_from(pixels).map_or((0, 0), fixed),
        11 => <&[u32; 11]>::try_from(pixels).map_or((0, 0), fixed),
        _ => match pixels.split_last() {
            Some((&last, whole)) => (whole.iter().fold(0, |s: u64, &p| s.wrapping_add(spread_channels(p))), spread_channels(last)),
            None => (0, 0),
        },
    }
}

/// `(a · b) >> 16`, SSE2's `pmulhuw` (LLVM emits it for this pattern on u16 lanes).
fn mulhi(a: u16, b: u16) -> u16 {
    ((u32::from(a) * u32::from(b)) >> 16) as u16
}

/// One y-pass lane of output `seg` closed: its share of the boundary row's value `v`, the
/// previous output's leftover share (`carry`, then this one's for the next), the sum of the
/// whole rows, then the scale `recip` (u16 lanes, as pygame's 16-bit ones).
#[inline(always)]
fn close_lane(whole: u16, v: u8, carry: &mut u16, seg: &Segment, recip: u32) -> u8 {
    let v4 = u16::from(v) * 4;
    let sum = mulhi(v4, seg.counter as u16).wrapping_add(whole).wrapping_add(*carry);
    *carry = mulhi(v4, seg.frac as u16);
    saturate(mulhi(sum, recip as u16))
}

/// `packus_epi16` of one lane: negative (as i16) → 0, above 255 → 255.
fn saturate(d: u16) -> u8 {
    if d >= 0x8000 { 0 } else { d.min(255) as u8 }
}

/// One portable x-pass line as lanes, four per output (blue, green, red, and an empty one): the
/// sums of whole pixels, 4 × the boundary pixel, and the plan's shares of it.
struct Lanes {
    whole: Vec<u16>,
    boundary: Vec<u16>,
    counter: Vec<u16>,
    frac: Vec<u16>,
}

impl Lanes {
    fn new(plan: &Plan) -> Lanes {
        let spread = |f: fn(&Segment) -> u32| plan.segments.iter().flat_map(|s| [f(s) as u16; 4]).collect::<Vec<u16>>();
        let n = plan.segments.len() * 4;
        Lanes { whole: vec![0; n], boundary: vec![0; n], counter: spread(|s| s.counter), frac: spread(|s| s.frac) }
    }
}

/// One output of a pass: the source pixels summed whole, then the boundary pixel split
/// between this output (`counter`) and the next (`frac`).
#[derive(Clone, Copy)]
struct Segment {
    first: usize,
    whole: usize,
    boundary: usize,
    counter: u32,
    frac: u32,
}

struct Plan {
    recip: u32,
    segments: Vec<Segment>,
    /// The most source pixels one segment reads (whole and boundary).
    widest: usize,
}

impl Plan {
    fn new(src_len: usize, dst_len: usize) -> Plan {
        // (A size of 0 plans nothing rather than dividing by it.)
        let space = (((0x4000 * src_len) / dst_len.max(1)) as u32).max(1);
        let mut segments = Vec::with_capacity(dst_len);
        let mut counter = space;
        let mut first = 0;
        for i in 0..src_len {
            if counter > 0x4000 {
                counter -= 0x4000;
            } else {
                let frac = 0x4000 - counter;
                if segments.len() < dst_len {
                    segments.push(Segment { first, whole: i - first, boundary: i, counter, frac });
                }
                counter = space - frac;
                first = i + 1;
            }
        }
        let widest = segments.iter().map(|s| s.boundary + 1 - s.first).max().unwrap_or(0);
        Plan { recip: (0x4000_0000 / space) & 0xFFFF, segments, widest }
    }

    /// The columns the vector paths' ring holds at `lanes` rows: a power of two, at least the
    /// widest segment and a block of `lanes` columns read ahead of it.
    fn ring(&self, lanes: usize) -> usize {
        (self.widest + lanes).next_power_of_two()
    }

    /// Closes every output of one portable x-pass line at once: its share of its boundary pixel
    /// (`counter`, ≤ 0x4000), the previous output's leftover share (`frac`), the whole sums,
    /// then the scale (all values stay below 2¹⁶, so u16 lanes equal pygame's 16-bit ones).
    fn close(&self, lanes: &Lanes, line: &mut [u8]) {
        let recip = self.recip as u16;
        let Lanes { whole, boundary, counter, frac } = lanes;
        let n = whole.len().min(line.len());
        // The first output has no previous one; every other gets the previous output's
        // leftover share of the boundary pixel between them (four lanes back).
        for k in 0..4.min(n) {
            line[k] = saturate(mulhi(mulhi(boundary[k], counter[k]).wrapping_add(whole[k]), recip));
        }
        for k in 4..n {
            let carry = mulhi(boundary[k - 4], frac[k - 4]);
            let sum = mulhi(boundary[k], counter[k]).wrapping_add(whole[k]).wrapping_add(carry);
            line[k] = saturate(mulhi(sum, recip));
        }
    }
}

/// The vector paths' lanes: `LANES` u32 lanes, one pixel (or sum) of each of `LANES` rows.
#[cfg(target_arch = "x86_64")]
mod wide {
    use std::arch::x86_64::*;

    /// # Safety
    /// Every method runs the type's instructions: call them only where the CPU has them.
    pub trait Wide: Copy {
        const LANES: usize;
        unsafe fn load(p: *const u32) -> Self;
        unsafe fn store(self, p: *mut u32);
        unsafe fn splat(v: u32) -> Self;
        /// Both 16-bit halves of every lane set to `v`.
        unsafe fn splat16(v: u16) -> Self;
        unsafe fn and(self, o: Self) -> Self;
        unsafe fn or(self, o: Self) -> Self;
        unsafe fn shr8(self) -> Self;
        unsafe fn shl2(self) -> Self;
        /// Wrapping adds of 16-bit halves.
        unsafe fn add16(self, o: Self) -> Self;
        /// `pmulhuw` of 16-bit halves.
        unsafe fn mulhi16(self, o: Self) -> Self;
        /// Wrapping products of 16-bit halves.
        unsafe fn mullo16(self, o: Self) -> Self;
        /// The lanes whose sign bit is set: as lanes of all ones, and as bits.
        unsafe fn sign_lanes(self) -> (Self, u32);
        /// `a` in the lanes `mask` sets (all ones), `b` in the rest.
        #[inline(always)]
        unsafe fn select(mask: Self, a: Self, b: Self) -> Self {
            unsafe { a.and(mask).or(mask.andnot(b)) }
        }
        /// `!self & o`.
        unsafe fn andnot(self, o: Self) -> Self;
        /// Pixels `0x00RRGGBB` from red-and-blue (the two 16-bit halves of a lane) and green
        /// (the low half; the high one 0), each saturated as `packus_epi16` does (negative → 0,
        /// above 255 → 255): packed so, then each 128-bit lane's bytes shuffled into place.
        unsafe fn pixels(rb: Self, g: Self) -> Self;
        /// Every lane `v` but lane `lane`, `w`.
        unsafe fn splat_with_lane(v: u32, w: u32, lane: usize) -> Self;
        /// The first of `LANES` rows of `LANES` words from `p`, `stride` apart, if every row is
        /// the first and none of its lanes has the sign bit.
        unsafe fn same_rows(p: *const u32, stride: usize) -> Option<Self>;
        /// Lane k from lane k − 1 (lane 0 from none: 0).
        unsafe fn shift_up(self) -> Self;
        /// Every lane the last one.
        unsafe fn splat_last(self) -> Self;
        /// Lane 0 from `o`'s lane `lane`, the rest as they are.
        unsafe fn with_first_from(self, o: Self, lane: usize) -> Self;
        /// Transposes the `LANES × LANES` block `b` describes.
        unsafe fn transpose(b: Block);
    }

    /// A block to transpose: `loads` vectors of `load_len` lanes (the rest 0) read from `src`,
    /// `src_stride` u32 apart; the first `store_len` lanes of the first `stores` vectors of the
    /// transpose written to `dst`, `dst_stride` u32 apart.
    #[derive(Clone, Copy)]
    pub struct Block {
        pub src: *const u32,
        pub src_stride: usize,
        pub loads: usize,
        pub load_len: usize,
        pub dst: *mut u32,
        pub dst_stride: usize,
        pub stores: usize,
        pub store_len: usize,
    }

    /// The 4 × 4 transposes within each 128-bit lane of the four vectors `r[b..b + 4]` (`t` is
    /// scratch): vector b + e then holds, in lane L, column 4L + e of those four rows.
    macro_rules! in_lane_4x4 {
        ($r:ident, $t:ident, $b:expr, $lo32:ident, $hi32:ident, $lo64:ident, $hi64:ident) => {
            let b = $b;
            $t[b] = $lo32($r[b], $r[b + 1]);
            $t[b + 1] = $hi32($r[b], $r[b + 1]);
            $t[b + 2] = $lo32($r[b + 2], $r[b + 3]);
            $t[b + 3] = $hi32($r[b + 2], $r[b + 3]);
            $r[b] = $lo64($t[b], $t[b + 2]);
            $r[b + 1] = $hi64($t[b], $t[b + 2]);
            $r[b + 2] = $lo64($t[b + 1], $t[b + 3]);
            $r[b + 3] = $hi64($t[b + 1], $t[b + 3]);
        };
    }

    /// The one-instruction methods of [`Wide`], the same for every width but for the
    /// intrinsics' names.
    macro_rules! lane_ops {
        ($t:ident: $load:ident, $store:ident, $set1_32:ident, $set1_16:ident, $and:ident, $or:ident, $andnot:ident, $srli:ident, $slli:ident, $add16:ident, $mulhi16:ident, $mullo16:ident, $packus:ident, $shuffle8:ident, $broadcast128:ident) => {
            #[inline(always)]
            unsafe fn load(p: *const u32) -> Self {
                unsafe { $t($load(p.cast())) }
            }
            #[inline(always)]
            unsafe fn store(self, p: *mut u32) {
                unsafe { $store(p.cast(), self.0) }
            }
            #[inline(always)]
            unsafe fn splat(v: u32) -> Self {
                unsafe { $t($set1_32(v as i32)) }
            }
            #[inline(always)]
            unsafe fn splat16(v: u16) -> Self {
                unsafe { $t($set1_16(v as i16)) }
            }
            lane_ops!(@binary $t: and $and, or $or, andnot $andnot, add16 $add16, mulhi16 $mulhi16, mullo16 $mullo16);
            lane_ops!(@shift $t: shr8 $srli 8, shl2 $slli 2);
            #[inline(always)]
            unsafe fn pixels(rb: Self, g: Self) -> Self {
                // Packed, a 128-bit lane holds blue, red of 4 pixels then green, 0 of the same 4.
                unsafe {
                    let order = _mm_setr_epi8(0, 8, 1, 9, 2, 10, 3, 11, 4, 12, 5, 13, 6, 14, 7, 15);
                    $t($shuffle8($packus(rb.0, g.0), $broadcast128(order)))
                }
            }
        };
        (@binary $t:ident: $($name:ident $op:ident),*) => {
            $(
                #[inline(always)]
                unsafe fn $name(self, o: Self) -> Self {
                    unsafe { $t($op(self.0, o.0)) }
                }
            )*
        };
        (@shift $t:ident: $($name:ident $op:ident $by:literal),*) => {
            $(
                #[inline(always)]
                unsafe fn $name(self) -> Self {
                    unsafe { $t($op::<$by>(self.0)) }
                }
            )*
        };
    }

    #[derive(Clone, Copy)]
    pub struct Avx512(__m512i);

    impl Wide for Avx512 {
        const LANES: usize = 16;
        lane_ops!(Avx512: _mm512_loadu_epi32, _mm512_storeu_epi32, _mm512_set1_epi32, _mm512_set1_epi16, _mm512_and_si512, _mm512_or_si512, _mm512_andnot_si512,
            _mm512_srli_epi32, _mm512_slli_epi32, _mm512_add_epi16, mulhi_epu16_512, _mm512_mullo_epi16, _mm512_packus_epi16, _mm512_shuffle_epi8, _mm512_broadcast_i32x4);
        #[inline(always)]
        unsafe fn sign_lanes(self) -> (Self, u32) {
            unsafe { (Avx512(_mm512_srai_epi32::<31>(self.0)), u32::from(_mm512_cmplt_epi32_mask(self.0, _mm512_setzero_si512()))) }
        }
        #[inline(always)]
        unsafe fn splat_with_lane(v: u32, w: u32, lane: usize) -> Self {
            unsafe { Avx512(_mm512_mask_set1_epi32(_mm512_set1_epi32(v as i32), 1 << lane, w as i32)) }
        }
        #[inline(always)]
        unsafe fn same_rows(p: *const u32, stride: usize) -> Option<Self> {
            unsafe {
                let first = _mm512_loadu_epi32(p.cast());
                let mut differ = _mm512_setzero_si512();
                for i in 1..16 {
                    // differ | (row ^ first)
                    differ = _mm512_ternarylogic_epi32::<0xF6>(differ, _mm512_loadu_epi32(p.add(i * stride).cast()), first);
                }
                let signs = _mm512_cmplt_epi32_mask(first, _mm512_setzero_si512());
                (_mm512_test_epi32_mask(differ, differ) == 0 && signs == 0).then_some(Avx512(first))
            }
        }
        #[inline(always)]
        unsafe fn shift_up(self) -> Self {
            unsafe { Avx512(_mm512_alignr_epi32::<15>(self.0, _mm512_setzero_si512())) }
        }
        #[inline(always)]
        unsafe fn splat_last(self) -> Self {
            unsafe { Avx512(_mm512_permutexvar_epi32(_mm512_set1_epi32(15), self.0)) }
        }
        #[inline(always)]
        unsafe fn with_first_from(self, o: Self, lane: usize) -> Self {
            unsafe { Avx512(_mm512_mask_permutexvar_epi32(self.0, 1, _mm512_set1_epi32(lane as i32), o.0)) }
        }
        #[inline(always)]
        unsafe fn transpose(Block { src, src_stride, loads, load_len, dst, dst_stride, stores, store_len }: Block) {
            unsafe {
                // Every vector loaded under a mask, none for those past `loads` (a loop of
                // `loads` loads makes LLVM build the block on the stack, by `memcpy`).
                let load_mask = mask16(load_len);
                let mut r: [__m512i; 16] = std::array::from_fn(|i| {
                    let mask = if i < loads { load_mask } else { 0 };
                    _mm512_maskz_loadu_epi32(mask, src.wrapping_add(i * src_stride).cast())
                });
                // Within each 128-bit lane, 4 × 4 blocks: vector 4g + e then holds, in lane L,
                // column 4L + e of rows 4g..4g + 4.
                let mut t = [_mm512_setzero_si512(); 16];
                for g in 0..4 {
                    in_lane_4x4!(r, t, 4 * g, _mm512_unpacklo_epi32, _mm512_unpackhi_epi32, _mm512_unpacklo_epi64, _mm512_unpackhi_epi64);
                }
                // Then the 4 × 4 transpose of 128-bit lanes across the four groups: column
                // 4L + e gathers lane L of vectors e, 4 + e, 8 + e, 12 + e.
                let mask = mask16(store_len);
                for e in 0..4 {
                    let (a, b, c, d) = (r[e], r[4 + e], r[8 + e], r[12 + e]);
                    let p = _mm512_shuffle_i32x4::<0x44>(a, b);
                    let q = _mm512_shuffle_i32x4::<0x44>(c, d);
                    let s = _mm512_shuffle_i32x4::<0xEE>(a, b);
                    let u = _mm512_shuffle_i32x4::<0xEE>(c, d);
                    let columns = [
                        _mm512_shuffle_i32x4::<0x88>(p, q),
                        _mm512_shuffle_i32x4::<0xDD>(p, q),
                        _mm512_shuffle_i32x4::<0x88>(s, u),
                        _mm512_shuffle_i32x4::<0xDD>(s, u),
                    ];
                    for (lane, v) in columns.into_iter().enumerate() {
                        let k = 4 * lane + e;
                        if k < stores {
                            _mm512_mask_storeu_epi32(dst.add(k * dst_stride).cast(), mask, v);
                        }
                    }
                }
            }
        }
    }

    /// The y pass's lanes: `WORDS` u16 lanes, one byte of `WORDS` of a line's.
    ///
    /// # Safety
    /// Every method runs the type's instructions: call them only where the CPU has them.
    pub trait Words: Copy {
        const WORDS: usize;
        unsafe fn splat(v: u16) -> Self;
        /// `WORDS` bytes from `p`, each in a lane.
        unsafe fn load_bytes(p: *const u8) -> Self;
        unsafe fn load(p: *const u16) -> Self;
        unsafe fn store(self, p: *mut u16);
        /// Wrapping adds.
        unsafe fn add(self, o: Self) -> Self;
        /// `pmulhuw`.
        unsafe fn mulhi(self, o: Self) -> Self;
        unsafe fn shl2(self) -> Self;
        /// Each lane as a byte at `p`, saturated as `packus_epi16` does (negative as i16 → 0,
        /// above 255 → 255).
        unsafe fn store_saturated(self, p: *mut u8);
        /// The first pixels of `line` (4 bytes each, blue first) as RGB into `rgb`, as many at
        /// a time as the type shuffles well (`to_rgb`: 4 pixels' shuffle); returns how many.
        #[inline(always)]
        unsafe fn to_rgb(_line: &[u8], _rgb: &mut [u8], _to_rgb: __m128i) -> usize {
            0
        }
    }

    /// The one-instruction methods of [`Words`], the same for both widths but for the
    /// intrinsics' names.
    macro_rules! word_ops {
        ($t:ident: $set1_16:ident, $load:ident, $store:ident, $add16:ident, $mulhi16:ident, $slli16:ident) => {
            #[inline(always)]
            unsafe fn splat(v: u16) -> Self {
                unsafe { $t($set1_16(v as i16)) }
            }
            #[inline(always)]
            unsafe fn load(p: *const u16) -> Self {
                unsafe { $t($load(p.cast())) }
            }
            #[inline(always)]
            unsafe fn store(self, p: *mut u16) {
                unsafe { $store(p.cast(), self.0) }
            }
            #[inline(always)]
            unsafe fn add(self, o: Self) -> Self {
                unsafe { $t($add16(self.0, o.0)) }
            }
            #[inline(always)]
            unsafe fn mulhi(self, o: Self) -> Self {
                unsafe { $t($mulhi16(self.0, o.0)) }
            }
            #[inline(always)]
            unsafe fn shl2(self) -> Self {
                unsafe { $t($slli16::<2>(self.0)) }
            }
        };
    }

    impl Words for Avx512 {
        const WORDS: usize = 32;
        word_ops!(Avx512: _mm512_set1_epi16, _mm512_loadu_si512, _mm512_storeu_si512, _mm512_add_epi16, mulhi_epu16_512, _mm512_slli_epi16);
        #[inline(always)]
        unsafe fn load_bytes(p: *const u8) -> Self {
            unsafe { Avx512(_mm512_cvtepu8_epi16(_mm256_loadu_si256(p.cast()))) }
        }
        #[inline(always)]
        unsafe fn store_saturated(self, p: *mut u8) {
            // Negative (as i16) → 0, then above 255 → 255.
            unsafe { _mm256_storeu_si256(p.cast(), _mm512_cvtusepi16_epi8(_mm512_max_epi16(self.0, _mm512_setzero_si512()))) }
        }
        #[inline(always)]
        unsafe fn to_rgb(line: &[u8], rgb: &mut [u8], to_rgb: __m128i) -> usize {
            // Sixteen pixels at a time: each 128-bit lane's four shuffled into its first 12
            // bytes, the lanes' 12 put side by side, 48 bytes stored under a mask.
            let mut px = 0;
            while (px + 16) * 4 <= line.len() && (px + 16) * 3 <= rgb.len() {
                let (sixteen, dst) = (&line[px * 4..px * 4 + 64], &mut rgb[px * 3..px * 3 + 48]);
                // SAFETY: 64 bytes loaded and 48 stored, in the slices.
                unsafe {
                    let shuffled = _mm512_shuffle_epi8(_mm512_loadu_si512(sixteen.as_ptr().cast()), _mm512_broadcast_i32x4(to_rgb));
                    let side_by_side = _mm512_permutexvar_epi32(_mm512_setr_epi32(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 0, 0, 0, 0), shuffled);
                    _mm512_mask_storeu_epi8(dst.as_mut_ptr().cast(), (1 << 48) - 1, side_by_side);
                }
                px += 16;
            }
            px
        }
    }

    impl Words for Avx2 {
        const WORDS: usize = 16;
        word_ops!(Avx2: _mm256_set1_epi16, _mm256_loadu_si256, _mm256_storeu_si256, _mm256_add_epi16, mulhi_epu16_256, _mm256_slli_epi16);
        #[inline(always)]
        unsafe fn load_bytes(p: *const u8) -> Self {
            unsafe { Avx2(_mm256_cvtepu8_epi16(_mm_loadu_si128(p.cast()))) }
        }
        #[inline(always)]
        unsafe fn store_saturated(self, p: *mut u8) {
            // `packus` saturates so; it packs each 128-bit lane, the two then side by side.
            unsafe {
                let packed = _mm256_permute4x64_epi64::<0b1000>(_mm256_packus_epi16(self.0, self.0));
                _mm_storeu_si128(p.cast(), _mm256_castsi256_si128(packed))
            }
        }
    }

    /// `pmulhuw`, out of LLVM's sight: where it can bound an operand (a splat of a plan's share,
    /// a zero-extended byte), its instruction selection "widens" the multiply into 32-bit
    /// lanes and packs them back — nine instructions, most of them shuffles, for one.
    #[target_feature(enable = "avx512f,avx512bw")]
    #[inline]
    pub fn mulhi_epu16_512(a: __m512i, b: __m512i) -> __m512i {
        let product;
        // SAFETY: one register-to-register instruction of the enabled features.
        unsafe {
            std::arch::asm!("vpmulhuw {p}, {a}, {b}", p = lateout(zmm_reg) product, a = in(zmm_reg) a, b = in(zmm_reg) b, options(pure, nomem, nostack, preserves_flags))
        };
        product
    }

    /// [`mulhi_epu16_512`] of 16 lanes.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn mulhi_epu16_256(a: __m256i, b: __m256i) -> __m256i {
        let product;
        // SAFETY: as above.
        unsafe {
            std::arch::asm!("vpmulhuw {p}, {a}, {b}", p = lateout(ymm_reg) product, a = in(ymm_reg) a, b = in(ymm_reg) b, options(pure, nomem, nostack, preserves_flags))
        };
        product
    }

    #[inline(always)]
    fn mask16(len: usize) -> __mmask16 {
        if len >= 16 { 0xFFFF } else { (1u16 << len) - 1 }
    }

    #[derive(Clone, Copy)]
    pub struct Avx2(__m256i);

    impl Wide for Avx2 {
        const LANES: usize = 8;
        lane_ops!(Avx2: _mm256_loadu_si256, _mm256_storeu_si256, _mm256_set1_epi32, _mm256_set1_epi16, _mm256_and_si256, _mm256_or_si256, _mm256_andnot_si256,
            _mm256_srli_epi32, _mm256_slli_epi32, _mm256_add_epi16, mulhi_epu16_256, _mm256_mullo_epi16, _mm256_packus_epi16, _mm256_shuffle_epi8, _mm256_broadcastsi128_si256);
        #[inline(always)]
        unsafe fn sign_lanes(self) -> (Self, u32) {
            unsafe { (Avx2(_mm256_srai_epi32::<31>(self.0)), _mm256_movemask_ps(_mm256_castsi256_ps(self.0)) as u32) }
        }
        #[inline(always)]
        unsafe fn splat_with_lane(v: u32, w: u32, lane: usize) -> Self {
            unsafe {
                let at = _mm256_cmpeq_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7), _mm256_set1_epi32(lane as i32));
                Avx2(_mm256_blendv_epi8(_mm256_set1_epi32(v as i32), _mm256_set1_epi32(w as i32), at))
            }
        }
        #[inline(always)]
        unsafe fn same_rows(p: *const u32, stride: usize) -> Option<Self> {
            unsafe {
                let first = _mm256_loadu_si256(p.cast());
                let mut differ = _mm256_setzero_si256();
                for i in 1..8 {
                    differ = _mm256_or_si256(differ, _mm256_xor_si256(_mm256_loadu_si256(p.add(i * stride).cast()), first));
                }
                let signs = _mm256_movemask_ps(_mm256_castsi256_ps(first));
                (_mm256_testz_si256(differ, differ) == 1 && signs == 0).then_some(Avx2(first))
            }
        }
        #[inline(always)]
        unsafe fn shift_up(self) -> Self {
            unsafe { Avx2(_mm256_blend_epi32::<1>(_mm256_permutevar8x32_epi32(self.0, _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6)), _mm256_setzero_si256())) }
        }
        #[inline(always)]
        unsafe fn splat_last(self) -> Self {
            unsafe { Avx2(_mm256_permutevar8x32_epi32(self.0, _mm256_set1_epi32(7))) }
        }
        #[inline(always)]
        unsafe fn with_first_from(self, o: Self, lane: usize) -> Self {
            unsafe { Avx2(_mm256_blend_epi32::<1>(self.0, _mm256_permutevar8x32_epi32(o.0, _mm256_set1_epi32(lane as i32)))) }
        }
        #[inline(always)]
        unsafe fn transpose(Block { src, src_stride, loads, load_len, dst, dst_stride, stores, store_len }: Block) {
            unsafe {
                let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
                let load_mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(load_len as i32), lanes);
                // Every vector loaded under a mask, none for those past `loads` (see
                // `Avx512::transpose`).
                let mut r: [__m256i; 8] = std::array::from_fn(|i| {
                    let mask = if i < loads { load_mask } else { _mm256_setzero_si256() };
                    _mm256_maskload_epi32(src.wrapping_add(i * src_stride).cast(), mask)
                });
                // 4 × 4 blocks within each 128-bit lane, then the lanes swapped across halves.
                let mut t = [_mm256_setzero_si256(); 8];
                for b in [0, 4] {
                    in_lane_4x4!(r, t, b, _mm256_unpacklo_epi32, _mm256_unpackhi_epi32, _mm256_unpacklo_epi64, _mm256_unpackhi_epi64);
                }
                let store_mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(store_len as i32), lanes);
                for e in 0..4 {
                    let columns = [_mm256_permute2x128_si256::<0x20>(r[e], r[4 + e]), _mm256_permute2x128_si256::<0x31>(r[e], r[4 + e])];
                    for (half, v) in columns.into_iter().enumerate() {
                        let k = 4 * half + e;
                        if k < stores {
                            _mm256_maskstore_epi32(dst.add(k * dst_stride).cast(), store_mask, v);
                        }
                    }
                }
            }
        }
    }
}
