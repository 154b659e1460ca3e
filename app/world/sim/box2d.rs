//! The one Box2D computation Pitlane reproduces bit for bit: the position solver of the
//! world step inside `reset()`, which pulls the wheels (created at unrotated offsets, a
//! reference quirk) onto their joint anchors. Velocities and forces are all zero in that
//! step, so Box2D's whole step reduces to this projection, in float32 as Box2D computes it.
//! The pose it leaves is where every episode starts and what the first observation shows.

use super::consts::SIZE;

/// `b2_linearSlop`: the joint error at which the position iterations stop.
const LINEAR_SLOP: f32 = 0.005;
/// `world.Step(dt, 6 * 30, 2 * 30)`.
const POSITION_ITERATIONS: usize = 60;

/// Box2D's `b2Rot::Set`.
fn rot(a: f32) -> (f32, f32) {
    (a.sin(), a.cos())
}

fn mul(q: (f32, f32), v: [f32; 2]) -> [f32; 2] {
    let (s, c) = q;
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// Mass data of a body as `b2Body::ResetMassData` sums its fixtures (newest first).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassData {
    pub mass: f32,
    pub local_center: [f32; 2],
    /// Rotational inertia about the centre of mass.
    pub inertia: f32,
}

/// `b2PolygonShape::ComputeMass`: (mass, centre, inertia about the body origin).
fn polygon_mass(verts: &[[f32; 2]], density: f32) -> (f32, [f32; 2], f32) {
    let n = verts.len();
    let mut s = [0.0f32; 2];
    for v in verts {
        s[0] += v[0];
        s[1] += v[1];
    }
    let inv_n = 1.0 / n as f32;
    s = [s[0] * inv_n, s[1] * inv_n];
    let k_inv3 = 1.0f32 / 3.0;
    let (mut center, mut area, mut inertia) = ([0.0f32; 2], 0.0f32, 0.0f32);
    for i in 0..n {
        let e1 = [verts[i][0] - s[0], verts[i][1] - s[1]];
        let next = if i + 1 < n { verts[i + 1] } else { verts[0] };
        let e2 = [next[0] - s[0], next[1] - s[1]];
        let d = e1[0] * e2[1] - e1[1] * e2[0];
        let triangle_area = 0.5 * d;
        area += triangle_area;
        let k = triangle_area * k_inv3;
        center[0] += k * (e1[0] + e2[0]);
        center[1] += k * (e1[1] + e2[1]);
        let intx2 = e1[0] * e1[0] + e2[0] * e1[0] + e2[0] * e2[0];
        let inty2 = e1[1] * e1[1] + e2[1] * e1[1] + e2[1] * e2[1];
        inertia += (0.25 * k_inv3 * d) * (intx2 + inty2);
    }
    let mass = density * area;
    let inv_area = 1.0 / area;
    center = [center[0] * inv_area, center[1] * inv_area];
    let c = [center[0] + s[0], center[1] + s[1]];
    let mut i_origin = density * inertia;
    i_origin += mass * ((c[0] * c[0] + c[1] * c[1]) - (center[0] * center[0] + center[1] * center[1]));
    (mass, c, i_origin)
}

/// `b2Body::ResetMassData` over fixtures given in creation order.
pub fn body_mass(fixtures: &[Vec<[f32; 2]>], density: f32) -> MassData {
    let (mut mass, mut lc, mut inertia) = (0.0f32, [0.0f32; 2], 0.0f32);
    for verts in fixtures.iter().rev() {
        let (m, c, i) = polygon_mass(verts, density);
        mass += m;
        lc[0] += m * c[0];
        lc[1] += m * c[1];
        inertia += i;
    }
    let inv_mass = 1.0 / mass;
    lc = [lc[0] * inv_mass, lc[1] * inv_mass];
    inertia -= mass * (lc[0] * lc[0] + lc[1] * lc[1]);
    MassData { mass, local_center: lc, inertia }
}

/// A body's origin pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub p: [f32; 2],
    pub a: f32,
}

/// Runs Box2D's position iterations for the hull and four wheels joined at `anchors`
/// (hull-local, design units × SIZE); returns the new hull and wheel poses.
pub fn snap_in(hull: Pose, hull_mass: MassData, wheels: [Pose; 4], wheel_mass: MassData, anchors: [(f64, f64); 4]) -> (Pose, [Pose; 4]) {
    // Solver state: centre of mass and angle.
    let world_center = |pose: Pose, lc: [f32; 2]| {
        let r = mul(rot(pose.a), lc);
        [pose.p[0] + r[0], pose.p[1] + r[1]]
    };
    let mut c_a = world_center(hull, hull_mass.local_center);
    let mut a_a = hull.a;
    let mut wheel_c: [[f32; 2]; 4] = wheels.map(|w| world_center(w, wheel_mass.local_center));
    let wheel_a: [f32; 4] = wheels.map(|w| w.a);
    let (m_a, i_a) = (1.0 / hull_mass.mass, 1.0 / hull_mass.inertia);
    let (m_b, i_b) = (1.0 / wheel_mass.mass, 1.0 / wheel_mass.inertia);
    let anchor = anchors.map(|(x, y)| [(x * SIZE) as f32, (y * SIZE) as f32]);
    for _ in 0..POSITION_ITERATIONS {
        let mut all_ok = true;
        // Island order: the last wheel created seeds the island, so its joint comes first.
        for j in (0..4).rev() {
            let (q_a, q_b) = (rot(a_a), rot(wheel_a[j]));
            let la = [anchor[j][0] - hull_mass.local_center[0], anchor[j][1] - hull_mass.local_center[1]];
            let lb = [0.0 - wheel_mass.local_center[0], 0.0 - wheel_mass.local_center[1]];
            let r_a = mul(q_a, la);
            let r_b = mul(q_b, lb);
            let c_b = wheel_c[j];
            let cv = [c_b[0] + r_b[0] - c_a[0] - r_a[0], c_b[1] + r_b[1] - c_a[1] - r_a[1]];
            let error = (cv[0] * cv[0] + cv[1] * cv[1]).sqrt();
            let k11 = m_a + m_b + i_a * r_a[1] * r_a[1] + i_b * r_b[1] * r_b[1];
            let k12 = -i_a * r_a[0] * r_a[1] - i_b * r_b[0] * r_b[1];
            let k22 = m_a + m_b + i_a * r_a[0] * r_a[0] + i_b * r_b[0] * r_b[0];
            // b2Mat22::Solve with ex = (k11, k12), ey = (k12, k22).
            let mut det = k11 * k22 - k12 * k12;
            if det != 0.0 {
                det = 1.0 / det;
            }
            let x = [det * (k22 * cv[0] - k12 * cv[1]), det * (k11 * cv[1] - k12 * cv[0])];
            let impulse = [-x[0], -x[1]];
            c_a = [c_a[0] - m_a * impulse[0], c_a[1] - m_a * impulse[1]];
            a_a -= i_a * (r_a[0] * impulse[1] - r_a[1] * impulse[0]);
            wheel_c[j] = [c_b[0] + m_b * impulse[0], c_b[1] + m_b * impulse[1]];
            // The wheel's anchor is its centre: cross(r_b, impulse) = 0, its angle stays.
            all_ok &= error <= LINEAR_SLOP;
        }
        if all_ok {
            break;
        }
    }
    // b2Body::SynchronizeTransform: origin = centre − R·localCenter.
    let origin = |c: [f32; 2], a: f32, lc: [f32; 2]| {
        let r = mul(rot(a), lc);
        Pose { p: [c[0] - r[0], c[1] - r[1]], a }
    };
    let hull = origin(c_a, a_a, hull_mass.local_center);
    let wheels = std::array::from_fn(|j| origin(wheel_c[j], wheel_a[j], wheel_mass.local_center));
    (hull, wheels)
}

/// Box2D's `b2PolygonShape::Set` vertex order (gift wrapping from the rightmost point),
/// which decides the edge order `pygame.draw.polygon` walks.
pub fn box2d_hull_order(points: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let n = points.len();
    let mut i0 = 0;
    for i in 1..n {
        let (x, x0) = (points[i][0], points[i0][0]);
        if x > x0 || (x == x0 && points[i][1] < points[i0][1]) {
            i0 = i;
        }
    }
    let mut hull = Vec::with_capacity(n);
    let mut ih = i0;
    loop {
        hull.push(ih);
        let mut ie = 0;
        for j in 1..n {
            if ie == ih {
                ie = j;
                continue;
            }
            let h = points[*hull.last().unwrap_or(&ih)];
            let r = [points[ie][0] - h[0], points[ie][1] - h[1]];
            let v = [points[j][0] - h[0], points[j][1] - h[1]];
            let c = r[0] * v[1] - r[1] * v[0];
            if c < 0.0 || (c == 0.0 && v[0] * v[0] + v[1] * v[1] > r[0] * r[0] + r[1] * r[1]) {
                ie = j;
            }
        }
        ih = ie;
        if ie == i0 || hull.len() > n {
            break;
        }
    }
    hull.into_iter().map(|i| points[i]).collect()
}
