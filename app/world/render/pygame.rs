//! Bit-exact ports of the pygame-ce 2.5.8 routines Gymnasium draws the observation with
//! (`shared/spec/pygame-raster.md`): gfxdraw's filled polygon and anti-aliased outline,
//! `pygame.draw.polygon` and the reward text (`smoothscale` is in `render::smoothscale`).

/// An XRGB8888 surface like pygame's (`0x00RRGGBB` per pixel), or a band of its rows.
#[derive(Clone)]
pub struct Surface {
    pub width: usize,
    pub height: usize,
    /// The stored rows `band_start..` that are held (all of them unless
    /// [`Surface::set_band`] says otherwise); drawing elsewhere is dropped. On a surface held
    /// in cells ([`Surface::with_cells`]) they are the picture only after
    /// [`Surface::materialise`]. Drawing every shape
    /// band by band leaves each band exactly as drawing the whole surface would: every
    /// primitive decides each pixel from its own coordinates and that pixel's previous value.
    pub pixels: Vec<u32>,
    band_start: usize,
    /// Row `y` is stored at row `height − 1 − y` while set. Drawing mirrored and then clearing
    /// the flag leaves exactly what drawing plainly and then flipping
    /// (`pygame.transform.flip(surf, False, True)`) would, without moving any pixel.
    pub mirrored: bool,
    /// Rows held cell by cell, where [`Surface::with_cells`] asked for it.
    cells: Option<Cells>,
}

/// A row's columns in runs (cells), each of which may be held as one colour rather than in its
/// pixels: filling a whole cell then writes a word, not its pixels, and `smoothscale`'s x pass,
/// whose segments the cells are, sums a one-colour cell without reading them. The value of
/// pixel `x` of stored row `r` is `flat[r · cells + cell(x)]` unless that is [`MIXED`], and then
/// the pixel itself; a cell's pixels are written (and it becomes `MIXED`) only when something
/// draws part of it.
#[derive(Clone)]
struct Cells {
    /// The cell of each column.
    of_column: Vec<u16>,
    /// Each cell's columns, `first..=last`.
    first: Vec<u32>,
    last: Vec<u32>,
    /// Each held row's cells, row after row.
    flat: Vec<u32>,
}

/// A cell held in its pixels (any value with a top byte: pixels are `0x00RRGGBB`).
pub const MIXED: u32 = 0xFF00_0000;

impl Cells {
    fn new(width: usize, firsts: &[usize]) -> Option<Cells> {
        // Runs of whole columns from 0, left to right, and no more than u16 counts.
        let ordered = firsts.first() == Some(&0) && firsts.windows(2).all(|w| w[0] < w[1]) && firsts.last().is_some_and(|&f| f < width);
        if !ordered || firsts.len() > usize::from(u16::MAX) {
            return None;
        }
        let last = firsts.iter().skip(1).map(|&f| f as u32 - 1).chain([width as u32 - 1]).collect();
        let mut of_column = vec![0; width];
        for (j, &f) in firsts.iter().enumerate() {
            of_column[f..].fill(j as u16);
        }
        Some(Cells { of_column, first: firsts.iter().map(|&f| f as u32).collect(), last, flat: Vec::new() })
    }

    fn count(&self) -> usize {
        self.first.len()
    }

    /// Held row `r`, whose pixels are `pixels`, to draw on.
    #[inline(always)]
    fn row<'a>(&'a mut self, pixels: &'a mut [u32], r: usize) -> CellRow<'a> {
        let n = self.count();
        let Cells { of_column, first, last, flat } = self;
        CellRow { of_column, first, last, flat: &mut flat[r * n..(r + 1) * n], pixels }
    }
}

/// One held row of a surface in cells: its cells and its pixels.
struct CellRow<'a> {
    of_column: &'a [u16],
    first: &'a [u32],
    last: &'a [u32],
    flat: &'a mut [u32],
    pixels: &'a mut [u32],
}

impl<'a> CellRow<'a> {
    /// Writes cell `j` into its pixels, if it is held as one colour.
    #[inline(always)]
    fn materialise(&mut self, j: usize) {
        let f = &mut self.flat[j];
        if *f != MIXED {
            fill(&mut self.pixels[self.first[j] as usize..=self.last[j] as usize], *f);
            *f = MIXED;
        }
    }

    /// Columns `lo..=hi` of cell `j` filled with `value` in its pixels (unless it is held as
    /// that colour already).
    ///
    /// # Safety
    /// The CPU runs `S`'s stores.
    #[inline(always)]
    unsafe fn fill_part<S: Stores>(&mut self, j: usize, lo: usize, hi: usize, value: u32) {
        let held = self.flat[j];
        if held == value {
            return;
        }
        // SAFETY (both): the caller's promise.
        if held == MIXED {
            return unsafe { S::run(&mut self.pixels[lo..=hi], value) };
        }
        // The cell's colour where the span leaves it, the span's where it covers it.
        let first = self.first[j] as usize;
        unsafe { S::split(&mut self.pixels[first..=self.last[j] as usize], lo - first, hi - first, value, held) };
        self.flat[j] = MIXED;
    }

    /// `hline`'s fill of columns `lo..=hi` (in range, `lo ≤ hi`): the cells it covers whole
    /// are held as its colour, the one or two at its ends it may cover in part.
    ///
    /// # Safety
    /// The CPU runs `S`'s stores.
    #[inline(always)]
    unsafe fn fill_with<S: Stores>(&mut self, lo: usize, hi: usize, value: u32) {
        let (ja, jb) = (usize::from(self.of_column[lo]), usize::from(self.of_column[hi]));
        let (lo_whole, hi_whole) = (lo == self.first[ja] as usize, hi == self.last[jb] as usize);
        // SAFETY (all): the caller's promise.
        if ja == jb && !(lo_whole && hi_whole) {
            return unsafe { self.fill_part::<S>(ja, lo, hi, value) };
        }
        if !lo_whole {
            unsafe { self.fill_part::<S>(ja, lo, self.last[ja] as usize, value) };
        }
        if !hi_whole {
            unsafe { self.fill_part::<S>(jb, self.first[jb] as usize, hi, value) };
        }
        unsafe { S::run(&mut self.flat[ja + usize::from(!lo_whole)..jb + usize::from(hi_whole)], value) };
    }
}

/// How [`CellRow::fill_with`] stores pixels: each store picking its instructions where it is made
/// (`Detected`: what [`fill`] and [`fill_split`] find the CPU has), or with AVX-512's masked
/// stores inlined, in code compiled for AVX-512 (`Masked`).
trait Stores {
    /// [`fill_split`].
    ///
    /// # Safety
    /// The CPU runs the type's stores.
    unsafe fn split(cell: &mut [u32], lo: usize, hi: usize, inside: u32, outside: u32);
    /// [`fill`].
    ///
    /// # Safety
    /// As above.
    unsafe fn run(span: &mut [u32], value: u32);
}

struct Detected;

impl Stores for Detected {
    #[inline(always)]
    unsafe fn split(cell: &mut [u32], lo: usize, hi: usize, inside: u32, outside: u32) {
        fill_split(cell, lo, hi, inside, outside);
    }
    #[inline(always)]
    unsafe fn run(span: &mut [u32], value: u32) {
        fill(span, value);
    }
}

#[cfg(target_arch = "x86_64")]
struct Masked;

#[cfg(target_arch = "x86_64")]
impl Stores for Masked {
    #[inline(always)]
    unsafe fn split(cell: &mut [u32], lo: usize, hi: usize, inside: u32, outside: u32) {
        if cell.len() <= 16 {
            // SAFETY: the caller's promise; the cell has at most 16 pixels.
            return unsafe { fill_split_avx512(cell, lo, hi, inside, outside) };
        }
        fill_split(cell, lo, hi, inside, outside);
    }
    #[inline(always)]
    unsafe fn run(span: &mut [u32], value: u32) {
        // SAFETY (both): the caller's promise; a span of at most 16 pixels goes to the first.
        if span.len() <= 16 {
            return unsafe { fill_short_avx512(span, value) };
        }
        unsafe { fill_avx512(span, value) }
    }
}

pub fn pack(c: [u8; 3]) -> u32 {
    (u32::from(c[0]) << 16) | (u32::from(c[1]) << 8) | u32::from(c[2])
}

pub fn unpack(p: u32) -> [u8; 3] {
    [(p >> 16) as u8, (p >> 8) as u8, p as u8]
}

impl Surface {
    pub fn new(width: usize, height: usize) -> Surface {
        Surface { width, height, pixels: vec![0; width * height], band_start: 0, mirrored: false, cells: None }
    }

    /// A surface whose rows are held in cells starting at columns `firsts` (0 first, rising,
    /// inside the width; otherwise plainly, pixel by pixel) — `smoothscale`'s segments
    /// ([`crate::render::smoothscale::Shrink::segment_firsts`]). Its pixels are then only whole
    /// after [`Surface::materialise`].
    pub fn with_cells(width: usize, height: usize, firsts: &[usize]) -> Surface {
        let mut surface = Surface::new(width, height);
        surface.cells = Cells::new(width, firsts);
        if let Some(cells) = &mut surface.cells {
            cells.flat = vec![MIXED; cells.count() * height];
        }
        surface
    }

    /// Writes every cell held as one colour into its pixels: after this `pixels` is the
    /// picture.
    pub fn materialise(&mut self) {
        let Some(cells) = self.cells.as_mut() else { return };
        for (r, row) in self.pixels.chunks_exact_mut(self.width).enumerate() {
            let mut row = cells.row(row, r);
            for j in 0..row.flat.len() {
                row.materialise(j);
            }
        }
    }

    /// The first column of each cell and every held row's cells (row after row; [`MIXED`]
    /// where the pixels hold it), if the rows are held in cells.
    pub fn cells(&self) -> Option<(&[u32], &[u32])> {
        self.cells.as_ref().map(|c| (&c.first[..], &c.flat[..]))
    }

    /// Holds only the stored rows `rows` (rows after the flip) from now on; their pixels are
    /// left as they were, to be cleared or covered.
    pub fn set_band(&mut self, rows: std::ops::Range<usize>) {
        let rows = rows.start.min(self.height)..rows.end.min(self.height);
        self.band_start = rows.start;
        self.pixels.resize(self.width * rows.len(), 0);
        if let Some(cells) = &mut self.cells {
            let n = cells.count();
            cells.flat.resize(n * rows.len(), MIXED);
        }
    }

    /// The stored rows held.
    pub fn band(&self) -> std::ops::Range<usize> {
        self.band_start..self.band_start + self.pixels.len() / self.width.max(1)
    }

    /// The drawing rows (before the mirror) that land in the band, inclusive (none when the
    /// first is above the second).
    pub fn drawing_rows(&self) -> (i32, i32) {
        let band = self.band();
        let (lo, hi) = (band.start as i32, band.end as i32 - 1);
        if self.mirrored { (self.height as i32 - 1 - hi, self.height as i32 - 1 - lo) } else { (lo, hi) }
    }

    /// Whether drawing rows `lo..=hi` touch the band.
    pub fn touches(&self, lo: i32, hi: i32) -> bool {
        let (a, b) = self.drawing_rows();
        lo <= b && hi >= a
    }

    pub fn clear(&mut self) {
        match self.cells.as_mut() {
            Some(cells) => cells.flat.fill(0),
            None => self.pixels.fill(0),
        }
    }

    /// The pixels as RGB bytes, row by row (cells held as one colour materialised in a copy).
    pub fn rgb(&self) -> Vec<u8> {
        let mut whole = self.clone();
        whole.materialise();
        whole.pixels.iter().flat_map(|&p| unpack(p)).collect()
    }

    /// The held rows, to draw on pixel by pixel.
    #[inline(always)]
    fn pen(&mut self) -> Pen<'_> {
        let rows = self.pixels.len() / self.width.max(1);
        let cells = self.cells.as_mut().map(|c| {
            let n = c.count();
            PenCells { of_column: &c.of_column, first: &c.first, last: &c.last, flat: &mut c.flat, n }
        });
        debug_assert!(self.band_start + rows <= self.height);
        let (h, start) = (self.height as i64, self.band_start as i64);
        let (base, flip) = if self.mirrored { (h - 1 - start, -1) } else { (-start, 0) };
        Pen { width: self.width, base, flip, rows, pixels: &mut self.pixels, cells }
    }

    fn hline(&mut self, x1: i32, x2: i32, y: i32, color: [u8; 3]) {
        self.pen().hline(x1, x2, y, color);
    }

    /// `put` of `pixels` at (`x0`, `y`), (`x0 + 1`, `y`), …: clipped to the surface, one
    /// colour held as a cell's where it covers one whole.
    fn put_row(&mut self, x0: i32, y: i32, pixels: &[u32]) {
        let Some(r) = self.pen().held_row(y) else { return };
        // The columns in the surface, and where they start in `pixels`.
        let (lo, hi) = (x0.max(0), (x0 + pixels.len() as i32).min(self.width as i32));
        if lo >= hi {
            return;
        }
        let (lo, hi) = (lo as usize, hi as usize);
        let from = |x: usize| (x as i64 - i64::from(x0)) as usize;
        let row = &mut self.pixels[r * self.width..(r + 1) * self.width];
        let Some(cells) = self.cells.as_mut() else {
            row[lo..hi].copy_from_slice(&pixels[from(lo)..from(hi)]);
            return;
        };
        let mut row = cells.row(row, r);
        let mut x = lo;
        while x < hi {
            let j = usize::from(row.of_column[x]);
            let (first, last) = (row.first[j] as usize, row.last[j] as usize);
            let end = hi.min(last + 1);
            let part = &pixels[from(x)..from(end)];
            if x == first && end == last + 1 && part.iter().all(|&p| p == part[0]) {
                row.flat[j] = part[0];
            } else {
                row.materialise(j);
                row.pixels[x..end].copy_from_slice(part);
            }
            x = end;
        }
    }
}

/// A surface's held rows borrowed field by field, to draw on pixel by pixel (the outline's
/// walk: two blends a step): what locates a pixel — the width, the band, the mirror, the cells —
/// then stays in registers while pixels are written, where through `&mut Surface` every
/// write might have changed it.
struct Pen<'a> {
    width: usize,
    /// Drawing row `y` is held row `base + (y ^ flip) - flip` (`flip` −1 where mirrored, else 0:
    /// then `(y ^ flip) - flip` is −y), if that is one of the `rows` held (the band lies on the
    /// surface, so a held row's `y` does too).
    base: i64,
    flip: i64,
    rows: usize,
    pixels: &'a mut [u32],
    cells: Option<PenCells<'a>>,
}

struct PenCells<'a> {
    of_column: &'a [u16],
    first: &'a [u32],
    last: &'a [u32],
    flat: &'a mut [u32],
    n: usize,
}

impl PenCells<'_> {
    /// Held row `r`, whose pixels are `pixels`.
    #[inline(always)]
    fn row<'b>(&'b mut self, pixels: &'b mut [u32], r: usize) -> CellRow<'b> {
        let (of_column, first, last) = (self.of_column, self.first, self.last);
        CellRow { of_column, first, last, flat: &mut self.flat[r * self.n..(r + 1) * self.n], pixels }
    }
}

impl Pen<'_> {
    /// The held row that drawing row `y` is stored in, if it is on the surface and in the band.
    #[inline(always)]
    fn held_row(&self, y: i32) -> Option<usize> {
        let row = (self.base + ((i64::from(y) ^ self.flip) - self.flip)) as usize;
        (row < self.rows).then_some(row)
    }

    /// Held row `r`'s pixel `x` (in range) set to `f` of its value. A cell of one colour stays
    /// so where `f` leaves that colour; otherwise the value comes from the cell, not from the
    /// pixels its materialising just stored (a load right after those stores would wait for
    /// them).
    #[inline(always)]
    fn update(&mut self, r: usize, x: usize, f: impl FnOnce(u32) -> u32) {
        let at = r * self.width;
        let Some(c) = &mut self.cells else {
            let p = &mut self.pixels[at + x];
            return *p = f(*p);
        };
        let j = usize::from(c.of_column[x]);
        let k = r * c.n + j;
        let held = c.flat[k];
        if held == MIXED {
            let p = &mut self.pixels[at + x];
            return *p = f(*p);
        }
        let new = f(held);
        if new != held {
            // (`CellRow::materialise`, written out: a `CellRow` here costs two slices a pixel.)
            fill(&mut self.pixels[at + c.first[j] as usize..=at + c.last[j] as usize], held);
            c.flat[k] = MIXED;
            self.pixels[at + x] = new;
        }
    }

    /// `hline`'s fill of each row's columns `[lo, hi]` (in range; none where `lo > hi`), the
    /// first of them drawing row `y`: on a surface in cells, by code compiled for AVX-512 where
    /// the CPU has it (a call to a masked store from code without it costs more than the store).
    fn fill_rows(&mut self, y: i32, rows: &[[i32; 2]], value: u32) {
        #[cfg(target_arch = "x86_64")]
        if self.cells.is_some() && std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 F, checked just above.
            return unsafe { self.fill_rows_avx512(y, rows, value) };
        }
        // SAFETY: detected stores run anywhere.
        unsafe { self.fill_rows_with::<Detected>(y, rows, value) }
    }

    /// [`Pen::fill_rows`] compiled for AVX-512, the cells' masked stores inlined.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    fn fill_rows_avx512(&mut self, y: i32, rows: &[[i32; 2]], value: u32) {
        // SAFETY: this function runs only where AVX-512 F is (its target feature).
        unsafe { self.fill_rows_with::<Masked>(y, rows, value) }
    }

    /// # Safety
    /// The CPU runs `S`'s stores.
    #[inline(always)]
    unsafe fn fill_rows_with<S: Stores>(&mut self, y: i32, rows: &[[i32; 2]], value: u32) {
        for (y, &[lo, hi]) in (y..).zip(rows) {
            let Some(r) = self.held_row(y).filter(|_| lo <= hi) else { continue };
            let (lo, hi) = (lo as usize, hi as usize);
            let row = &mut self.pixels[r * self.width..(r + 1) * self.width];
            match &mut self.cells {
                // SAFETY: the caller's promise.
                Some(c) => unsafe { c.row(row, r).fill_with::<S>(lo, hi, value) },
                None => fill(&mut row[lo..=hi], value),
            }
        }
    }

    #[inline(always)]
    fn hline(&mut self, x1: i32, x2: i32, y: i32, color: [u8; 3]) {
        let [lo, hi] = span_columns(x1, x2, self.width);
        if lo > hi {
            return;
        }
        self.fill_rows(y, &[[lo, hi]], pack(color));
    }

    #[inline(always)]
    fn put(&mut self, x: i32, y: i32, color: [u8; 3]) {
        if x >= 0
            && (x as usize) < self.width
            && let Some(r) = self.held_row(y)
        {
            self.update(r, x as usize, |_| pack(color));
        }
    }

    /// SDL_gfx's weighted pixel blend: alpha = (255·w) >> 8, new = old + ⌊(src − old)·α/256⌋.
    #[inline(always)]
    fn blend(&mut self, x: i32, y: i32, color: [u8; 3], weight: u32) {
        if x < 0 || x as usize >= self.width {
            return;
        }
        let alpha = ((255 * weight) >> 8) as i32;
        if alpha == 0 {
            return;
        }
        let Some(r) = self.held_row(y) else { return };
        // Each channel old + ⌊(src − old)·α / 256⌋ = ⌊(old·(256 − α) + src·α) / 256⌋ (old·256
        // is a whole multiple of 256), computed for red and blue at once and for green: each
        // sum stays below 2¹⁶ within its field, so none carries into the next.
        let (src, alpha) = (pack(color), alpha as u32);
        self.update(r, x as usize, |old| {
            let rb = ((old & 0xFF_00FF) * (256 - alpha) + (src & 0xFF_00FF) * alpha) >> 8;
            let g = ((old & 0xFF00) * (256 - alpha) + (src & 0xFF00) * alpha) >> 8;
            (rb & 0xFF_00FF) | (g & 0xFF00)
        });
    }
}

/// The columns `hline(x1, x2, …)` writes on a surface `width` wide: either way round, clipped
/// (empty when `lo > hi`).
#[inline(always)]
fn span_columns(x1: i32, x2: i32, width: usize) -> [i32; 2] {
    [x1.min(x2).max(0), x1.max(x2).min(width as i32 - 1)]
}

/// `cell` filled with `outside` but for its columns `lo..=hi` (in range; `lo > hi`: none),
/// filled with `inside`: each pixel stored once, where AVX-512 has it in one masked store.
#[inline(always)]
fn fill_split(cell: &mut [u32], lo: usize, hi: usize, inside: u32, outside: u32) {
    #[cfg(target_arch = "x86_64")]
    if cell.len() <= 16 && std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512 F, checked just above; the cell has at most 16 pixels.
        return unsafe { fill_split_avx512(cell, lo, hi, inside, outside) };
    }
    for (x, p) in cell.iter_mut().enumerate() {
        *p = if lo <= x && x <= hi { inside } else { outside };
    }
}

/// [`fill`] of a span of up to 16 pixels: a cell's split with nothing inside.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fill_short_avx512(span: &mut [u32], value: u32) {
    fill_split_avx512(span, 1, 0, value, value);
}

/// [`fill_split`] of a cell of up to 16 pixels.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fill_split_avx512(cell: &mut [u32], lo: usize, hi: usize, inside: u32, outside: u32) {
    debug_assert!(cell.len() <= 16);
    use std::arch::x86_64::{_mm512_mask_blend_epi32, _mm512_mask_storeu_epi32, _mm512_set1_epi32};
    let mask = |n: usize| if n >= 16 { u16::MAX } else { (1u16 << n) - 1 };
    let span = if lo <= hi { mask(hi + 1) & !mask(lo) } else { 0 };
    let v = _mm512_mask_blend_epi32(span, _mm512_set1_epi32(outside as i32), _mm512_set1_epi32(inside as i32));
    // SAFETY: the mask writes only the cell's pixels (at most 16, the caller's promise).
    unsafe { _mm512_mask_storeu_epi32(cell.as_mut_ptr().cast(), mask(cell.len()), v) };
}

/// `span.fill(value)`: most of what drawing a frame stores, so with the widest stores the CPU
/// has (a plain `fill` compiles to SSE2's 16 bytes). Spans of a cell or fewer (the parts of
/// cells, the cells of a short span) are stored in one masked store where AVX-512 has it (a
/// loop of their varying lengths costs a mispredicted branch as often as not), else in place.
#[inline(always)]
fn fill(span: &mut [u32], value: u32) {
    #[cfg(target_arch = "x86_64")]
    if span.len() <= 16 && std::arch::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512 F, checked just above; the span has at most 16 pixels.
        return unsafe { fill_short_avx512(span, value) };
    }
    if span.len() <= 12 {
        for p in span {
            *p = value;
        }
        return;
    }
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512 F, checked just above.
            return unsafe { fill_avx512(span, value) };
        }
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX, checked just above.
            return unsafe { fill_avx(span, value) };
        }
    }
    span.fill(value);
}

/// [`fill`] in 32-byte stores (LLVM's own vectorisation of the loop under AVX).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn fill_avx(span: &mut [u32], value: u32) {
    span.fill(value);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn fill_avx512(span: &mut [u32], value: u32) {
    use std::arch::x86_64::{_mm512_mask_storeu_epi32, _mm512_set1_epi32, _mm512_storeu_epi32};
    let v = _mm512_set1_epi32(value as i32);
    let mut chunks = span.chunks_exact_mut(16);
    for chunk in &mut chunks {
        // SAFETY: the store writes the chunk's 16 u32.
        unsafe { _mm512_storeu_epi32(chunk.as_mut_ptr().cast(), v) };
    }
    let rest = chunks.into_remainder();
    // SAFETY: the mask writes only the remainder's lanes.
    unsafe { _mm512_mask_storeu_epi32(rest.as_mut_ptr().cast(), ((1u32 << rest.len()) - 1) as u16, v) };
}

/// gfxdraw's vertex conversion: `int()` truncation, then a wrapping cast to 16 bits.
pub fn gfx_coord(v: f64) -> i16 {
    (v.trunc() as i64) as i16
}

/// `gfxdraw.filled_polygon` (SDL_gfx `filledPolygon`): 16.16 scanline fill.
pub fn filled_polygon(surf: &mut Surface, vx: &[i16], vy: &[i16], color: [u8; 3], scratch: &mut Scanlines) {
    let (rows, height) = (surf.drawing_rows(), surf.height as i32);
    for_each_fill_span(vx, vy, rows, height, scratch, |y, xa, xb| surf.hline(xa, xb, y, color));
}

/// `gfxdraw.aapolygon` then `gfxdraw.filled_polygon` of the same polygon, as the reference draws
/// every ground shape. The fill overwrites whatever the outline blended inside its spans, so
/// where each row has one span (every convex shape) those blends are skipped: the pixels come
/// out as drawing both in full leaves them.
pub fn aa_filled_polygon(surf: &mut Surface, vx: &[i16], vy: &[i16], color: [u8; 3], spans: &mut Spans) {
    spans.compute(surf, vx, vy);
    aa_filled_polygon_spanned(surf, vx, vy, color, spans, &Spans::default());
}

/// [`aa_filled_polygon`] with its spans computed ([`Spans::compute`]) and those of the shape
/// drawn right after it, `next` (or none): the outline's pixels that the next shape's fill
/// overwrites are skipped too. Whatever runs in between — this shape's fill, the next one's
/// outline — writes such a pixel from its own value or over it, never another pixel from it,
/// and the next fill then overwrites it whatever it holds.
pub fn aa_filled_polygon_spanned(surf: &mut Surface, vx: &[i16], vy: &[i16], color: [u8; 3], spans: &Spans, next: &Spans) {
    aapolygon_outside(surf, vx, vy, color, Skip([spans, next]));
    // (The spans may be of more rows than the band's: those of the band are drawn. Clipped to
    // another width, they would be wrong.)
    debug_assert!(spans.rows.is_empty() || spans.width == surf.width);
    let (band_lo, band_hi) = surf.drawing_rows();
    let (mut pen, value) = (surf.pen(), pack(color));
    let in_band = (band_lo - spans.first).max(0) as usize..((band_hi + 1 - spans.first).max(0) as usize).min(spans.rows.len());
    pen.fill_rows(spans.first + in_band.start as i32, spans.rows.get(in_band).unwrap_or(&[]), value);
    for &(y, xa, xb) in spans.all.iter().filter(|&&(y, ..)| band_lo <= y && y <= band_hi) {
        pen.hline(xa, xb, y, color);
    }
}

/// A polygon's fill spans on the rows they were computed for (a band's, or the whole
/// surface's): where each row has at most one (every convex shape), row by row — what the fill
/// draws and so what it overwrites; otherwise one after another.
#[derive(Default)]
pub struct Spans {
    /// The first row of `rows`, and each row's columns, clipped to the surface (`lo > hi`:
    /// none). Empty where a row has two spans.
    first: i32,
    rows: Vec<[i32; 2]>,
    /// Where a row has two spans, every span `(row, x1, x2)` as `filled_polygon` draws them,
    /// in order (and nothing is skipped).
    all: Vec<(i32, i32, i32)>,
    /// The width of the surface they were clipped to.
    width: usize,
    scanlines: Scanlines,
}

/// The pixels an outline leaves out: those its own fill overwrites and those of the next
/// shape's.
#[derive(Clone, Copy)]
struct Skip<'a>([&'a Spans; 2]);

impl Skip<'_> {
    /// Whether pixel (`x`, `y`) is left out.
    #[inline(always)]
    fn covers(&self, x: i32, y: i32) -> bool {
        self.0.iter().any(|s| s.rows.get(y.wrapping_sub(s.first) as u32 as usize).is_some_and(|&[lo, hi]| lo <= x && x <= hi))
    }
}

/// The scanline walk's scratch, kept from shape to shape.
#[derive(Default)]
pub struct Scanlines {
    ints: Vec<i32>,
    edges: Vec<Edge>,
    /// The rows where the edges crossing a scanline change, and those edges.
    cuts: Vec<i32>,
    active: Vec<usize>,
}

/// One edge of a filled polygon over the scanlines it crosses, `y1 < y2`. SDL_gfx computes its
/// crossing at each scanline `y` with a division, `t = 65536·(y − y1) / (y2 − y1)`; here the
/// quotient `q` and remainder `r` step from one scanline to the next by those of 65536, which
/// gives the same `t` (the numerator is never negative, so truncation is the floor) — unless
/// the numerator would overflow i32 (a vertex 32,768 rows above), where it divides as SDL_gfx.
#[derive(Clone, Copy)]
struct Edge {
    /// The scanlines it crosses, inclusive (clipped to the band).
    first: i32,
    last: i32,
    y1: i32,
    x1: i32,
    x2: i32,
    d: i32,
    /// `t` at the next scanline and its remainder; the steps per scanline.
    q: i32,
    r: i32,
    step_q: i32,
    step_r: i32,
    divide: bool,
}

impl Edge {
    /// The crossing at scanline `y` (the next one), and on to the one after.
    #[inline(always)]
    fn cross(&mut self, y: i32) -> i32 {
        if self.divide {
            return self.at((65536i32.wrapping_mul(y - self.y1)) / self.d);
        }
        let (mut q, mut r) = (self.q, self.r);
        let x = self.walk(&mut q, &mut r);
        (self.q, self.r) = (q, r);
        x
    }

    /// [`Edge::cross`] of an edge that does not divide, its walk `q`, `r` held by the caller
    /// (in registers, where the edge's fields would be read back from memory).
    #[inline(always)]
    fn walk(&self, q: &mut i32, r: &mut i32) -> i32 {
        // (Without a branch: whether the remainder wraps follows the slope, not a pattern the
        // CPU predicts.)
        let t = *q;
        *r += self.step_r;
        let wraps = i32::from(*r >= self.d);
        *q += self.step_q + wraps;
        *r -= self.d & -wraps;
        self.at(t)
    }

    /// The 16.16 crossing at `t` = 65536 · (the scanline's share of the way from `y1` to `y2`).
    #[inline(always)]
    fn at(&self, t: i32) -> i32 {
        t.wrapping_mul(self.x2 - self.x1).wrapping_add(65536i32.wrapping_mul(self.x1))
    }

    /// The walk (of an edge that does not divide) `steps` scanlines on, as that many
    /// [`Edge::cross`]es leave it.
    fn advance(&mut self, steps: i64) {
        debug_assert!(!self.divide);
        let r = i64::from(self.r) + steps * i64::from(self.step_r);
        let d = i64::from(self.d);
        self.q = (i64::from(self.q) + steps * i64::from(self.step_q) + r / d) as i32;
        self.r = (r % d) as i32;
    }

    /// SDL_gfx's rounding of a 16.16 crossing to a column.
    #[inline(always)]
    fn round(v: i32) -> i32 {
        (((v >> 16) + ((v >> 15) & 1)) as i16) as i32
    }

    /// The span `(x1, x2)` of scanline `y` between `a` and `b`, the only edges crossing it.
    #[inline(always)]
    fn span(a: &mut Edge, b: &mut Edge, y: i32) -> (i32, i32) {
        Edge::between(a.cross(y), b.cross(y))
    }

    /// The span `(x1, x2)` between a scanline's two crossings `xa` and `xb`, either way round.
    #[inline(always)]
    fn between(xa: i32, xb: i32) -> (i32, i32) {
        let (xa, xb) = if xa > xb { (xb, xa) } else { (xa, xb) };
        (Edge::round(xa.wrapping_add(1)), Edge::round(xb.wrapping_sub(1)))
    }
}

impl Spans {
    /// The spans `filled_polygon` of the polygon fills in `surf`'s band.
    pub fn compute(&mut self, surf: &Surface, vx: &[i16], vy: &[i16]) {
        self.compute_rows(surf.drawing_rows(), surf.width, surf.height, vx, vy);
    }

    /// The spans of the polygon on drawing rows `rows` (inclusive) of a surface `width` ×
    /// `height`: those of every band at once, for a frame drawn band by band.
    pub fn compute_rows(&mut self, rows: (i32, i32), width: usize, height: usize, vx: &[i16], vy: &[i16]) {
        self.width = width;
        let Spans { all, first, rows: spans, scanlines, .. } = self;
        all.clear();
        spans.clear();
        for_each_fill_span(vx, vy, rows, height as i32, scanlines, RowSink { rows: spans, first, all, width });
    }

    /// A span that is not on the row after the last one: after a row without any, or a second
    /// on a row (every span from then on in `all`, those so far first).
    #[cold]
    #[inline(never)]
    fn push_out_of_line(rows: &mut Vec<[i32; 2]>, first: i32, all: &mut Vec<(i32, i32, i32)>, (y, xa, xb): (i32, i32, i32), width: usize) {
        let row = (y - first) as usize;
        if row < rows.len() {
            all.extend((first..).zip(rows.iter()).filter(|(_, c)| c[0] <= c[1]).map(|(y, c)| (y, c[0], c[1])));
            all.push((y, xa, xb));
            return rows.clear();
        }
        rows.resize(row, [1, 0]);
        rows.push(span_columns(xa, xb, width));
    }
}

/// [`Spans::compute_rows`]'s sink: the spans into `rows` while each row has one, else into
/// `all`.
struct RowSink<'a> {
    rows: &'a mut Vec<[i32; 2]>,
    first: &'a mut i32,
    all: &'a mut Vec<(i32, i32, i32)>,
    width: usize,
}

impl SpanSink for RowSink<'_> {
    #[inline(always)]
    fn span(&mut self, y: i32, x1: i32, x2: i32) {
        if !self.all.is_empty() {
            return self.all.push((y, x1, x2));
        }
        if self.rows.is_empty() {
            *self.first = y;
        }
        if (y - *self.first) as usize != self.rows.len() {
            return Spans::push_out_of_line(self.rows, *self.first, self.all, (y, x1, x2), self.width);
        }
        self.rows.push(span_columns(x1, x2, self.width));
    }

    /// The rows after the last one, row by row without a test: the edges' walk stays in
    /// registers (through `&mut` fields every push might have changed it).
    #[inline(always)]
    fn run(&mut self, from: i32, to: i32, a: &mut Edge, b: &mut Edge) {
        let next = if self.rows.is_empty() { from } else { *self.first + self.rows.len() as i32 };
        if !self.all.is_empty() || from != next || a.divide || b.divide {
            return self.spans_of_run(from, to, a, b);
        }
        if self.rows.is_empty() {
            *self.first = from;
        }
        let (width, rows) = (self.width, &mut *self.rows);
        let mut from = from;
        rows.reserve((to - from + 1) as usize);
        #[cfg(target_arch = "x86_64")]
        if to - from + 1 >= 16 && std::arch::is_x86_feature_detected!("avx512f") {
            let blocks = ((to - from + 1) / 16) as usize;
            // SAFETY: the CPU has AVX-512 F, checked just above.
            unsafe { walk16_avx512(rows, blocks, a, b, width) };
            for e in [&mut *a, &mut *b] {
                e.advance(16 * blocks as i64);
            }
            from += 16 * blocks as i32;
        }
        let ([mut qa, mut ra], [mut qb, mut rb]) = ([a.q, a.r], [b.q, b.r]);
        for _ in from..=to {
            let (x1, x2) = Edge::between(a.walk(&mut qa, &mut ra), b.walk(&mut qb, &mut rb));
            rows.push(span_columns(x1, x2, width));
        }
        ([a.q, a.r], [b.q, b.r]) = ([qa, ra], [qb, rb]);
    }
}

/// [`RowSink::run`]'s spans of `blocks` · 16 rows between `a` and `b` (edges that do not
/// divide), pushed onto `rows` (room reserved): 16 rows at once, lane l a row, each lane's
/// quotient and remainder stepped 16 scanlines at a time (the remainder wraps at most 16 times
/// in 16 steps, taken off in binary: 16, 8, 4, 2, 1 times the divisor), the crossings, their
/// order, rounding and clipping as [`Edge::span`] and [`span_columns`] have them. The edges
/// are left as they were (the caller advances them).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn walk16_avx512(rows: &mut Vec<[i32; 2]>, blocks: usize, a: &Edge, b: &Edge, width: usize) {
    use std::arch::x86_64::*;
    /// One edge's walk over 16 rows: the lanes' quotients and remainders, and what steps them.
    struct Lanes {
        q: __m512i,
        r: __m512i,
        step_q: __m512i,
        step_r: __m512i,
        d: [__m512i; 5],
        dx: __m512i,
        x1: __m512i,
    }
    let lanes = |e: &Edge| {
        let (mut q, mut r) = ([0i32; 16], [0i32; 16]);
        let (mut walk_q, mut walk_r) = (e.q, e.r);
        for l in 0..16 {
            (q[l], r[l]) = (walk_q, walk_r);
            e.walk(&mut walk_q, &mut walk_r);
        }
        let load = |v: &[i32; 16]| {
            // SAFETY: 16 lanes, in the array.
            unsafe { _mm512_loadu_si512(v.as_ptr().cast()) }
        };
        Lanes {
            q: load(&q),
            r: load(&r),
            step_q: _mm512_set1_epi32(e.step_q.wrapping_mul(16)),
            step_r: _mm512_set1_epi32(e.step_r * 16),
            d: [16, 8, 4, 2, 1].map(|k| _mm512_set1_epi32(e.d * k)),
            dx: _mm512_set1_epi32(e.x2.wrapping_sub(e.x1)),
            x1: _mm512_set1_epi32(65536i32.wrapping_mul(e.x1)),
        }
    };
    let (mut ea, mut eb) = (lanes(a), lanes(b));
    let cross = |e: &Lanes| _mm512_add_epi32(_mm512_mullo_epi32(e.q, e.dx), e.x1);
    let step = |e: &mut Lanes| {
        // r < d and 16·step_r < 16·d, so the new remainder is below 17·d: it wraps w ≤ 16 times.
        let mut r = _mm512_add_epi32(e.r, e.step_r);
        let mut q = _mm512_add_epi32(e.q, e.step_q);
        for (k, d) in [16, 8, 4, 2, 1].into_iter().zip(e.d) {
            let wraps = _mm512_cmpge_epi32_mask(r, d);
            r = _mm512_mask_sub_epi32(r, wraps, r, d);
            q = _mm512_mask_add_epi32(q, wraps, q, _mm512_set1_epi32(k));
        }
        (e.q, e.r) = (q, r);
    };
    let round = |v: __m512i| {
        let rounded = _mm512_add_epi32(_mm512_srai_epi32::<16>(v), _mm512_and_si512(_mm512_srai_epi32::<15>(v), _mm512_set1_epi32(1)));
        _mm512_srai_epi32::<16>(_mm512_slli_epi32::<16>(rounded))
    };
    let (one, zero, last) = (_mm512_set1_epi32(1), _mm512_setzero_si512(), _mm512_set1_epi32(width as i32 - 1));
    // Lane l of `lo` then of `hi`, l = 0..8 and l = 8..16: the rows' [lo, hi] pairs in order.
    let (pairs_lo, pairs_hi) = (
        _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23),
        _mm512_setr_epi32(8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31),
    );
    for _ in 0..blocks {
        let (xa, xb) = (cross(&ea), cross(&eb));
        let (x1, x2) = (round(_mm512_add_epi32(_mm512_min_epi32(xa, xb), one)), round(_mm512_sub_epi32(_mm512_max_epi32(xa, xb), one)));
        let (lo, hi) = (_mm512_max_epi32(_mm512_min_epi32(x1, x2), zero), _mm512_min_epi32(_mm512_max_epi32(x1, x2), last));
        let mut block = [[0i32; 2]; 16];
        // SAFETY: 16 pairs, 32 lanes, in the array.
        unsafe {
            _mm512_storeu_si512(block.as_mut_ptr().cast(), _mm512_permutex2var_epi32(lo, pairs_lo, hi));
            _mm512_storeu_si512(block.as_mut_ptr().add(8).cast(), _mm512_permutex2var_epi32(lo, pairs_hi, hi));
        }
        rows.extend_from_slice(&block);
        step(&mut ea);
        step(&mut eb);
    }
}

/// Where [`for_each_fill_span`] puts the spans it finds.
trait SpanSink {
    /// A span of row `y`, `(x1, x2)` as `hline` takes it.
    fn span(&mut self, y: i32, x1: i32, x2: i32);

    /// The spans of rows `from..=to`, which the edges `a` and `b` alone cross.
    #[inline(always)]
    fn run(&mut self, from: i32, to: i32, a: &mut Edge, b: &mut Edge) {
        self.spans_of_run(from, to, a, b);
    }

    /// [`SpanSink::run`] a span at a time.
    #[inline(always)]
    fn spans_of_run(&mut self, from: i32, to: i32, a: &mut Edge, b: &mut Edge) {
        for y in from..=to {
            let (x1, x2) = Edge::span(a, b, y);
            self.span(y, x1, x2);
        }
    }
}

impl<F: FnMut(i32, i32, i32)> SpanSink for F {
    #[inline(always)]
    fn span(&mut self, y: i32, x1: i32, x2: i32) {
        self(y, x1, x2)
    }
}

/// The scanlines of `filled_polygon` for drawing rows `rows` (inclusive) of a surface `height`
/// high: `f(y, x1, x2)` for each span, as `hline` takes it.
fn for_each_fill_span(vx: &[i16], vy: &[i16], (band_lo, band_hi): (i32, i32), height: i32, scratch: &mut Scanlines, mut f: impl SpanSink) {
    let n = vx.len();
    if n < 3 {
        return;
    }
    let miny = i32::from(*vy.iter().min().unwrap_or(&0));
    let maxy = i32::from(*vy.iter().max().unwrap_or(&0));
    // Scanlines are independent: only the band's are computed.
    let (lo, hi) = (miny.max(0).max(band_lo), maxy.min(height - 1).min(band_hi));
    let Scanlines { ints, edges, cuts, active } = scratch;
    edges.clear();
    for i in 0..n {
        let (i1, i2) = (if i == 0 { n - 1 } else { i - 1 }, i);
        let (mut y1, mut y2) = (i32::from(vy[i1]), i32::from(vy[i2]));
        let (x1, x2);
        if y1 < y2 {
            x1 = i32::from(vx[i1]);
            x2 = i32::from(vx[i2]);
        } else if y1 > y2 {
            y2 = i32::from(vy[i1]);
            y1 = i32::from(vy[i2]);
            x2 = i32::from(vx[i1]);
            x1 = i32::from(vx[i2]);
        } else {
            continue;
        }
        // SDL_gfx's test, `(y >= y1 && y < y2) || (y == maxy && y > y1 && y <= y2)`, holds on
        // one run of scanlines: to y2 for an edge ending at the lowest vertex, else before it.
        let (first, last) = (y1.max(lo), if y2 == maxy { y2 } else { y2 - 1 }.min(hi));
        if first > last {
            continue;
        }
        let d = y2 - y1;
        let divide = last - y1 >= 32768;
        let start = if divide { 0 } else { 65536 * (first - y1) };
        edges.push(Edge { first, last, y1, x1, x2, d, q: start / d, r: start % d, step_q: 65536 / d, step_r: 65536 % d, divide });
    }
    // The scanlines come in runs over which the same edges cross them (from one edge's first or
    // last row to the next): each run is walked with its edges, and a run of two (every run of a
    // convex shape) without testing which edges cross each scanline.
    cuts.clear();
    cuts.push(lo);
    cuts.push(hi + 1);
    for e in edges.iter() {
        cuts.push(e.first);
        cuts.push(e.last.min(hi) + 1);
    }
    cuts.sort_unstable();
    cuts.dedup();
    for run in cuts.windows(2) {
        let (from, to) = (run[0].max(lo), (run[1] - 1).min(hi));
        if from > to {
            continue;
        }
        active.clear();
        active.extend((0..edges.len()).filter(|&k| edges[k].first <= from && from <= edges[k].last));
        if let [a, b] = active[..]
            && let Ok([a, b]) = edges.get_disjoint_mut([a, b])
        {
            f.run(from, to, a, b);
            continue;
        }
        for y in from..=to {
            ints.clear();
            ints.extend(active.iter().map(|&k| edges[k].cross(y)));
            ints.sort_unstable();
            for pair in ints.chunks_exact(2) {
                f.span(y, Edge::round(pair[0].wrapping_add(1)), Edge::round(pair[1].wrapping_sub(1)));
            }
        }
    }
}

/// Sorts a scanline's edge crossings; most scanlines of the quads drawn here cross two edges,
/// which a swap orders without a call into the sort.
#[inline(always)]
fn sort_crossings(ints: &mut [i32]) {
    match ints {
        [a, b] => {
            if *a > *b {
                std::mem::swap(a, b);
            }
        }
        _ => ints.sort_unstable(),
    }
}

const LEFT: u8 = 1;
const RIGHT: u8 = 2;
const BOTTOM: u8 = 4;
const TOP: u8 = 8;

/// SDL_gfx's Cohen–Sutherland clip with its float32 slope and point swap.
fn clip_line(surf: &Surface, p: &mut [i32; 4]) -> bool {
    let (xmax, ymax) = (surf.width as i32 - 1, surf.height as i32 - 1);
    let code = |x: i32, y: i32| {
        let mut c = 0;
        if x < 0 {
            c |= LEFT;
        } else if x > xmax {
            c |= RIGHT;
        }
        if y < 0 {
            c |= TOP;
        } else if y > ymax {
            c |= BOTTOM;
        }
        c
    };
    let wrap16 = |v: i32| i32::from(v as i16);
    loop {
        let (mut c1, mut c2) = (code(p[0], p[1]), code(p[2], p[3]));
        if c1 == 0 && c2 == 0 {
            return true;
        }
        if c1 & c2 != 0 {
            return false;
        }
        if c1 == 0 {
            p.swap(0, 2);
            p.swap(1, 3);
            std::mem::swap(&mut c1, &mut c2);
        }
        let [x1, y1, x2, y2] = *p;
        let m = if x2 != x1 { (y2 - y1) as f32 / (x2 - x1) as f32 } else { 1.0 };
        if c1 & LEFT != 0 {
            p[1] = wrap16(y1 + (((0 - x1) as f32) * m) as i32);
            p[0] = 0;
        } else if c1 & RIGHT != 0 {
            p[1] = wrap16(y1 + (((xmax - x1) as f32) * m) as i32);
            p[0] = xmax;
        } else if c1 & BOTTOM != 0 {
            if x2 != x1 {
                p[0] = wrap16(x1 + (((ymax - y1) as f32) / m) as i32);
            }
            p[1] = ymax;
        } else if c1 & TOP != 0 {
            if x2 != x1 {
                p[0] = wrap16(x1 + (((0 - y1) as f32) / m) as i32);
            }
            p[1] = 0;
        }
    }
}

/// One anti-aliased line without its end point (SDL_gfx `_aalineColor`, draw_endpoint 0),
/// leaving out the pixels `skip` covers.
fn aaline(surf: &mut Surface, x1: i16, y1: i16, x2: i16, y2: i16, color: [u8; 3], left_out: Skip) {
    let skip = |x: i32, y: i32| left_out.covers(x, y);
    let mut p = [i32::from(x1), i32::from(y1), i32::from(x2), i32::from(y2)];
    if !clip_line(surf, &mut p) {
        return;
    }
    let [x1, y1, x2, y2] = p;
    let (xa, ya, xb, yb) = if y1 <= y2 { (x1, y1, x2, y2) } else { (x2, y2, x1, y1) };
    let dx = xb - xa;
    let dy = yb - ya;
    if dx == 0 {
        let (lo, hi) = surf.drawing_rows();
        let mut pen = surf.pen();
        if dy > 0 {
            for y in ya.max(lo)..=yb.min(hi) {
                if !skip(x1, y) {
                    pen.put(x1, y, color);
                }
            }
        } else if !skip(x1, y1) {
            pen.put(x1, y1, color);
        }
        return;
    }
    if dy == 0 {
        surf.hline(xa, xb, y1, color);
        return;
    }
    let (band_lo, band_hi) = surf.drawing_rows();
    let mut pen = surf.pen();
    let xdir = dx.signum();
    let dx = dx.abs();
    if !skip(x1, y1) {
        pen.put(x1, y1, color);
    }
    // Wu's walk: after k steps the accumulator is k·e mod 2³² and has wrapped ⌊k·e / 2³²⌋
    // times (e = 0 stands for 2³², which wraps every step: the 45° line). So the walk can
    // start at the first step whose pixels reach the band's rows and stop after the last.
    let walked = |e: u32, k: i32| -> (u32, i32) {
        let step = if e == 0 { 1u64 << 32 } else { u64::from(e) };
        let total = step * k as u64;
        (total as u32, (total >> 32) as i32)
    };
    if dy > dx {
        let e = (((dx as u32) << 16) / dy as u32) << 16;
        // Step k draws row ya + k.
        let (k0, k1) = ((band_lo - ya).max(1), (band_hi - ya).min(dy - 1));
        if k0 > k1 {
            return;
        }
        let (acc, wraps) = walked(e, k0 - 1);
        wu_steps::<true>(&mut pen, left_out, pack(color), (acc, e), k1 - k0 + 1, [xa + xdir * wraps, ya + k0 - 1], xdir);
    } else {
        let e = (((dy as u32) << 16) / dx as u32) << 16;
        // Step k draws rows r and r + 1, r = ya + ⌊k·e / 2³²⌋: the first step with r + 1 in the
        // band and the last with r in it.
        let step = if e == 0 { 1u64 << 32 } else { u64::from(e) };
        let first_reaching = |rows: i64| if rows <= 0 { 1 } else { (((rows as u64) << 32).div_ceil(step)) as i64 };
        let k0 = first_reaching(i64::from(band_lo - 1 - ya)).max(1);
        let k1 = if band_hi < ya { 0 } else { first_reaching(i64::from(band_hi - ya + 1)) - 1 }.min(i64::from(dx - 1));
        if k0 > k1 {
            return;
        }
        let (acc, wraps) = walked(e, k0 as i32 - 1);
        wu_steps::<false>(&mut pen, left_out, pack(color), (acc, e), (k1 - k0 + 1) as i32, [xa + xdir * (k0 as i32 - 1), ya + wraps], xdir);
    }
}

/// `n` steps of Wu's walk from the accumulator `acc` (adding `e` a step) and the pixel `at`
/// before the first: each step moves `at` along the line's major axis (y where `STEEP`, else
/// x), and across it (the other axis; x by `xdir`, y by 1) where the accumulator wraps, then
/// blends `at` by the accumulator's complement and the pixel beside it across the line by the
/// accumulator, either left out where `left_out` covers it. (Out of line: inlined into the
/// outline, its state went to the stack. One copy for each kind of line, whose axes are then
/// constants: on a steep one LLVM sees that both pixels are on one row.)
#[inline(never)]
fn wu_steps<const STEEP: bool>(pen: &mut Pen, left_out: Skip, src: u32, (mut acc, e): (u32, u32), n: i32, mut at: [i32; 2], xdir: i32) {
    let [major, minor] = if STEEP { [[0, 1], [xdir, 0]] } else { [[xdir, 0], [0, 1]] };
    let color = unpack(src);
    for _ in 0..n {
        let new = acc.wrapping_add(e);
        if new <= acc {
            at = [at[0] + minor[0], at[1] + minor[1]];
        }
        acc = new;
        at = [at[0] + major[0], at[1] + major[1]];
        let w = acc >> 24;
        let beside = [at[0] + minor[0], at[1] + minor[1]];
        if !left_out.covers(at[0], at[1]) {
            pen.blend(at[0], at[1], color, 255 - w);
        }
        if !left_out.covers(beside[0], beside[1]) {
            pen.blend(beside[0], beside[1], color, w);
        }
    }
}

/// `gfxdraw.aapolygon`: the outline as separate lines, each blended onto the last.
pub fn aapolygon(surf: &mut Surface, vx: &[i16], vy: &[i16], color: [u8; 3]) {
    let none = Spans::default();
    aapolygon_outside(surf, vx, vy, color, Skip([&none, &none]));
}

/// [`aapolygon`] but for the pixels `skip` covers.
fn aapolygon_outside(surf: &mut Surface, vx: &[i16], vy: &[i16], color: [u8; 3], skip: Skip) {
    let n = vx.len();
    let (band_lo, band_hi) = surf.drawing_rows();
    for i in 0..n {
        let j = (i + 1) % n;
        // A line's pixels fall on its rows and the one below (clipping to the surface moves its
        // ends along it, a row at most past them by the float32 slope): one that misses the
        // band by more is not set up at all.
        let (lo, hi) = (i32::from(vy[i].min(vy[j])), i32::from(vy[i].max(vy[j])));
        if hi + 2 < band_lo || lo - 2 > band_hi {
            continue;
        }
        aaline(surf, vx[i], vy[i], vx[j], vy[j], color, skip);
    }
}

/// `pygame.draw.polygon`'s scratch, kept from shape to shape.
#[derive(Default)]
pub struct PolygonScratch {
    ints: Vec<i32>,
    /// Each row's span, where it has one.
    rows: Vec<[i32; 2]>,
}

/// `pygame.draw.polygon` with width 0 (pygame's `draw_fillpoly`). Its spans are all of one
/// colour and each overwrites what is there, so the order they are drawn in leaves the same
/// pixels: the rows of one span each are filled in one call.
pub fn draw_polygon(surf: &mut Surface, xs: &[i32], ys: &[i32], color: [u8; 3], scratch: &mut PolygonScratch) {
    let n = xs.len();
    if n == 0 {
        return;
    }
    let miny = *ys.iter().min().unwrap_or(&0);
    let maxy = *ys.iter().max().unwrap_or(&0);
    if miny == maxy {
        let lo = *xs.iter().min().unwrap_or(&0);
        let hi = *xs.iter().max().unwrap_or(&0);
        surf.hline(lo, hi, miny, color);
        return;
    }
    let (band_lo, band_hi) = surf.drawing_rows();
    let PolygonScratch { ints, rows } = scratch;
    rows.clear();
    let first = miny.max(0).max(band_lo);
    for y in first..=maxy.min(surf.height as i32 - 1).min(band_hi) {
        ints.clear();
        for i in 0..n {
            let ip = if i == 0 { n - 1 } else { i - 1 };
            let (mut y1, mut y2) = (ys[ip], ys[i]);
            let (x1, x2);
            if y1 < y2 {
                x1 = xs[ip];
                x2 = xs[i];
            } else if y1 > y2 {
                y2 = ys[ip];
                y1 = ys[i];
                x2 = xs[ip];
                x1 = xs[i];
            } else {
                continue;
            }
            if (y >= y1 && y < y2) || (y == maxy && y2 == maxy) {
                let q = ((y - y1).wrapping_mul(x2 - x1)) as f32 / (y2 - y1) as f32;
                let q = if ints.len().is_multiple_of(2) { q.floor() } else { q.ceil() };
                ints.push(q as i32 + x1);
            }
        }
        sort_crossings(ints);
        if let [a, b] = ints[..] {
            rows.push(span_columns(a, b, surf.width));
            continue;
        }
        rows.push([1, 0]);
        for pair in ints.chunks_exact(2) {
            surf.hline(pair[0], pair[1], y, color);
        }
    }
    surf.pen().fill_rows(first, rows, pack(color));
    for i in 0..n {
        let ip = if i == 0 { n - 1 } else { i - 1 };
        let y = ys[i];
        if miny < y && ys[ip] == y && y < maxy {
            surf.hline(xs[i], xs[ip], y, color);
        }
    }
}

/// The 8-bit glyphs of `freesansbold.ttf` at size 42 with their layout data.
pub struct Font {
    glyphs: std::collections::HashMap<char, Glyph>,
    pair_advance: std::collections::HashMap<(char, char), i32>,
    height: usize,
}

struct Glyph {
    left: i32,
    width: i32,
    top_row: usize,
    advance_px: i32,
    bitmap: Vec<Vec<u8>>,
}

#[derive(serde::Deserialize)]
struct FontFile {
    height: usize,
    glyphs: std::collections::HashMap<String, GlyphFile>,
    pair_advance_26_6: std::collections::HashMap<String, i32>,
}

#[derive(serde::Deserialize)]
struct GlyphFile {
    left: i32,
    width: i32,
    top_row: usize,
    advance_px: i32,
    bitmap: Vec<Vec<u8>>,
}

/// The glyph file shipped in `assets/` (dumped from pygame by `dump_glyphs.py`).
const GLYPHS_JSON: &str = include_str!("../../../assets/glyphs-freesansbold-42.json");

impl Font {
    pub fn reference() -> Font {
        // The asset is compiled in and checked by the tests, so a parse failure is a build bug.
        let file: FontFile = serde_json::from_str(GLYPHS_JSON).expect("assets/glyphs-freesansbold-42.json is valid");
        let first_char = |s: &str| s.chars().next().unwrap_or(' ');
        Font {
            height: file.height,
            glyphs: file
                .glyphs
                .into_iter()
                .map(|(k, g)| {
                    let glyph = Glyph { left: g.left, width: g.width, top_row: g.top_row, advance_px: g.advance_px, bitmap: g.bitmap };
                    (first_char(&k), glyph)
                })
                .collect(),
            pair_advance: file
                .pair_advance_26_6
                .into_iter()
                .filter_map(|(k, v)| {
                    let mut c = k.chars();
                    Some(((c.next()?, c.next()?), v))
                })
                .collect(),
        }
    }

    /// `font.render(text, True, white, black)`: width, height and 8-bit grey values.
    pub fn render(&self, text: &str) -> (usize, usize, Vec<u8>) {
        let chars: Vec<char> = text.chars().filter(|c| self.glyphs.contains_key(c)).collect();
        let mut pens = Vec::with_capacity(chars.len());
        let mut pen = 0i32;
        for (k, &c) in chars.iter().enumerate() {
            pens.push(pen);
            if let Some(&next) = chars.get(k + 1) {
                pen += self.pair_advance.get(&(c, next)).copied().unwrap_or(64 * self.glyphs[&c].advance_px);
            }
        }
        let col = |k: usize| pens[k].div_euclid(64) + self.glyphs[&chars[k]].left;
        let minx = (0..chars.len()).map(col).min().unwrap_or(0).min(0);
        let mut width = (0..chars.len()).map(|k| col(k) + self.glyphs[&chars[k]].width).max().unwrap_or(0);
        if let (Some(&last), Some(&pen_last)) = (chars.last(), pens.last()) {
            width = width.max((pen_last + 64 * self.glyphs[&last].advance_px).div_euclid(64));
        }
        let width = (width - minx).max(0) as usize;
        let mut pixels = vec![0u8; width * self.height];
        for (k, &c) in chars.iter().enumerate() {
            let g = &self.glyphs[&c];
            let x0 = (col(k) - minx) as usize;
            for (r, row) in g.bitmap.iter().enumerate() {
                let y = g.top_row + r;
                if y >= self.height {
                    continue;
                }
                for (i, &v) in row.iter().enumerate() {
                    if x0 + i < width {
                        pixels[y * width + x0 + i] |= v;
                    }
                }
            }
        }
        (width, self.height, pixels)
    }
}

/// Where the reward text's box is centred on the 1000x800 surface (`text_rect.center` in
/// car_racing.py).
pub const REWARD_TEXT_CENTRE: (i32, i32) = (60, 750);

/// The top-left corner of a `w`×`h` text box centred at [`REWARD_TEXT_CENTRE`], as pygame rounds it.
pub fn reward_text_origin(w: usize, h: usize) -> (i32, i32) {
    (REWARD_TEXT_CENTRE.0 - (w as i32).div_euclid(2), REWARD_TEXT_CENTRE.1 - (h as i32).div_euclid(2))
}

/// Blits the reward text, as [`Font::render`] rendered it (`(width, height, grey)`), centred at
/// [`REWARD_TEXT_CENTRE`] as an opaque grey-on-black box.
pub fn blit_rendered(surf: &mut Surface, rendered: &(usize, usize, Vec<u8>)) {
    blit_text(surf, &Text::new(rendered));
}

/// A text [`Font::render`] rendered, as the surface's pixels: kept, it is blitted without
/// converting its greys again.
#[derive(Clone, Default)]
pub struct Text {
    width: usize,
    height: usize,
    pixels: Vec<u32>,
}

impl Text {
    pub fn new((w, h, grey): &(usize, usize, Vec<u8>)) -> Text {
        Text { width: *w, height: *h, pixels: grey.iter().map(|&v| pack([v; 3])).collect() }
    }
}

/// [`blit_rendered`] of a [`Text`].
pub fn blit_text(surf: &mut Surface, text: &Text) {
    let (x0, y0) = reward_text_origin(text.width, text.height);
    if !surf.touches(y0, y0 + text.height as i32) {
        return;
    }
    for (r, row) in text.pixels.chunks_exact(text.width.max(1)).take(text.height).enumerate() {
        surf.put_row(x0, y0 + r as i32, row);
    }
}
