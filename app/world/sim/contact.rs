//! Sensor overlap between car parts and road tiles, as Box2D's `b2TestOverlap` decides it:
//! two convex polygons touch when their distance is below the sum of their skins
//! (`b2_polygonRadius` each).

use super::consts::POLYGON_RADIUS;

pub type Point = [f64; 2];

/// A convex polygon with a bounding circle for cheap rejection.
#[derive(Clone, Debug)]
pub struct Convex {
    pub verts: Vec<Point>,
    pub center: Point,
    pub radius: f64,
    /// The bounding box, for a second cheap rejection.
    pub lo: Point,
    pub hi: Point,
}

impl Convex {
    pub fn new(verts: Vec<Point>) -> Convex {
        let n = verts.len() as f64;
        let center = [verts.iter().map(|v| v[0]).sum::<f64>() / n, verts.iter().map(|v| v[1]).sum::<f64>() / n];
        let radius = verts.iter().map(|v| dist2(*v, center)).fold(0.0, f64::max).sqrt();
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for v in &verts {
            for k in 0..2 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        Convex { verts, center, radius, lo, hi }
    }
}

fn dist2(a: Point, b: Point) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

fn point_segment_dist2(p: Point, a: Point, b: Point) -> f64 {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let len2 = abx * abx + aby * aby;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * abx + (p[1] - a[1]) * aby) / len2).clamp(0.0, 1.0) } else { 0.0 };
    dist2(p, [a[0] + t * abx, a[1] + t * aby])
}

/// Separating-axis test for two convex polygons (either winding).
fn intersects(a: &[Point], b: &[Point]) -> bool {
    for poly in [a, b] {
        let n = poly.len();
        for i in 0..n {
            let (p, q) = (poly[i], poly[(i + 1) % n]);
            let axis = [q[1] - p[1], p[0] - q[0]];
            let project = |pts: &[Point]| {
                pts.iter().fold((f64::MAX, f64::MIN), |(lo, hi), v| {
                    let d = v[0] * axis[0] + v[1] * axis[1];
                    (lo.min(d), hi.max(d))
                })
            };
            let (alo, ahi) = project(a);
            let (blo, bhi) = project(b);
            if ahi < blo || bhi < alo {
                return false;
            }
        }
    }
    true
}

/// Whether two skinned polygons overlap (distance of the cores below two skins).
pub fn touching(a: &Convex, b: &Convex) -> bool {
    let margin = 2.0 * POLYGON_RADIUS;
    let reach = a.radius + b.radius + margin;
    if dist2(a.center, b.center) > reach * reach {
        return false;
    }
    // Boxes apart by more than the skins along an axis: the polygons are at least that far apart.
    if (0..2).any(|k| b.lo[k] - a.hi[k] > margin || a.lo[k] - b.hi[k] > margin) {
        return false;
    }
    if intersects(&a.verts, &b.verts) {
        return true;
    }
    let m2 = margin * margin;
    let near = |p: &[Point], q: &[Point]| p.iter().any(|&v| (0..q.len()).any(|i| point_segment_dist2(v, q[i], q[(i + 1) % q.len()]) < m2));
    near(&a.verts, &b.verts) || near(&b.verts, &a.verts)
}

/// The tiles a shape may touch, without a scan of them all: a uniform grid of cells, each
/// listing the tiles whose bounding circle, grown by both skins, reaches into it. A shape's
/// candidates are the tiles of the cells its own bounding circle reaches, in ascending order —
/// the order a scan visits them, which the reward and the lap test depend on — and every tile
/// it touches is among them ([`touching`] still decides).
#[derive(Clone, Debug, Default)]
pub struct Grid {
    min: Point,
    cell: f64,
    cols: usize,
    rows: usize,
    /// The tiles of cell `k` are `tiles[starts[k]..starts[k + 1]]` (one allocation each, not
    /// one per cell: a reset builds the grid).
    starts: Vec<u32>,
    tiles: Vec<u32>,
}

impl Grid {
    /// Cells of `cell` units (about a tile's length) over `shapes`.
    pub fn new<'a>(shapes: impl Iterator<Item = &'a Convex> + Clone, cell: f64) -> Grid {
        let margin = 2.0 * POLYGON_RADIUS;
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for s in shapes.clone() {
            for k in 0..2 {
                lo[k] = lo[k].min(s.center[k] - s.radius - margin);
                hi[k] = hi[k].max(s.center[k] + s.radius + margin);
            }
        }
        if lo[0] > hi[0] {
            return Grid::default();
        }
        let cols = (((hi[0] - lo[0]) / cell).floor() as usize + 1).min(4096);
        let rows = (((hi[1] - lo[1]) / cell).floor() as usize + 1).min(4096);
        let mut grid = Grid { min: lo, cell, cols, rows, starts: vec![0; cols * rows + 1], tiles: Vec::new() };
        // Count each cell's tiles, turn the counts into starts, then place the tiles.
        for s in shapes.clone() {
            let (c0, c1, r0, r1) = grid.span(s.center, s.radius + margin);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    grid.starts[r * cols + c + 1] += 1;
                }
            }
        }
        for k in 1..grid.starts.len() {
            grid.starts[k] += grid.starts[k - 1];
        }
        let mut next = grid.starts.clone();
        grid.tiles = vec![0; grid.starts[cols * rows] as usize];
        for (i, s) in shapes.enumerate() {
            let (c0, c1, r0, r1) = grid.span(s.center, s.radius + margin);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let slot = &mut next[r * cols + c];
                    grid.tiles[*slot as usize] = i as u32;
                    *slot += 1;
                }
            }
        }
        grid
    }

    /// The cells (columns, rows) a circle reaches, clamped to the grid.
    fn span(&self, center: Point, radius: f64) -> (usize, usize, usize, usize) {
        let at = |v: f64, min: f64, n: usize| (((v - min) / self.cell).floor().max(0.0) as usize).min(n - 1);
        (
            at(center[0] - radius, self.min[0], self.cols),
            at(center[0] + radius, self.min[0], self.cols),
            at(center[1] - radius, self.min[1], self.rows),
            at(center[1] + radius, self.min[1], self.rows),
        )
    }

    /// Adds the tiles `shape` may touch to `out`, then leaves `out` sorted and without repeats.
    pub fn candidates(&self, shape: &Convex, out: &mut Vec<usize>) {
        if self.cols == 0 {
            return;
        }
        // (A shape beyond the grid's edge gets the edge cells' tiles: `touching` turns them down.)
        let (c0, c1, r0, r1) = self.span(shape.center, shape.radius);
        for r in r0..=r1 {
            for c in c0..=c1 {
                let k = r * self.cols + c;
                out.extend(self.tiles[self.starts[k] as usize..self.starts[k + 1] as usize].iter().map(|&i| i as usize));
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}
