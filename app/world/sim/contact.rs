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
}

impl Convex {
    pub fn new(verts: Vec<Point>) -> Convex {
        let n = verts.len() as f64;
        let center = [verts.iter().map(|v| v[0]).sum::<f64>() / n, verts.iter().map(|v| v[1]).sum::<f64>() / n];
        let radius = verts.iter().map(|v| dist2(*v, center)).fold(0.0, f64::max).sqrt();
        Convex { verts, center, radius }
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
    if intersects(&a.verts, &b.verts) {
        return true;
    }
    let m2 = margin * margin;
    let near = |p: &[Point], q: &[Point]| p.iter().any(|&v| (0..q.len()).any(|i| point_segment_dist2(v, q[i], q[(i + 1) % q.len()]) < m2));
    near(&a.verts, &b.verts) || near(&b.verts, &a.verts)
}
