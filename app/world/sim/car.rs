//! The car of `car_dynamics.py` on rapier2d: a hull of four convex parts, four wheels on
//! revolute joints with steering motors, and the reference's tyre model (fact sheet §5, §6).
//!
//! Rapier integrates the rigid bodies; everything the reference computes in Python (engine,
//! brakes, slip forces, friction limits) is computed here in f64 from the f32 body state, as
//! the reference does with Box2D's float32 values. Box2D's sleeping is modelled by hand
//! because an idle car's trajectory depends on it.

use super::box2d::{self, MassData, box2d_hull_order};
use super::consts::*;
use super::sign;
use rapier2d::math::{Rotation, Vector};
use rapier2d::prelude::*;

/// Rapier's solver settings that track Box2D's 180 velocity / 60 position iterations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverSettings {
    pub substeps: usize,
    pub pgs_iterations: usize,
    pub stabilization_iterations: usize,
    pub max_corrective_velocity: f32,
    pub warmstart_joints: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings { substeps: 1, pgs_iterations: 20, stabilization_iterations: 5, max_corrective_velocity: 3.0, warmstart_joints: true }
    }
}

/// One wheel's Python-side state plus its rapier handles.
#[derive(Clone, Debug)]
pub struct Wheel {
    pub gas: f64,
    pub brake: f64,
    /// Steering target handed to the joint motor (already sign-flipped from the action).
    pub steer: f64,
    /// Rotation of the wheel drawing (the stripe), radians.
    pub phase: f64,
    /// Spin rate, rad/s.
    pub omega: f64,
    /// Tiles this wheel touches, as of the last contact update.
    pub tiles: Vec<usize>,
    body: RigidBodyHandle,
    joint: ImpulseJointHandle,
    /// Box2D's `sleepTime`, accumulated in float32.
    sleep_time: f32,
    angle: f64,
}

/// Pose of a body as the reference reads it: origin position and unwrapped angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyPose {
    pub x: f64,
    pub y: f64,
    pub angle: f64,
}

pub struct Car {
    world: PhysicsWorld,
    hull: RigidBodyHandle,
    pub wheels: [Wheel; 4],
    hull_angle: f64,
    hull_sleep_time: f32,
    /// Box2D's mass data of the hull and of one wheel.
    masses: (MassData, MassData),
    /// True until the world step inside reset() has run.
    reset_step_pending: bool,
}

/// Polygon vertices in metres of a design-unit polygon.
pub fn scaled(poly: &[(f64, f64)]) -> Vec<[f64; 2]> {
    poly.iter().map(|&(x, y)| [x * SIZE, y * SIZE]).collect()
}

/// The four hull parts in body coordinates (metres).
pub fn hull_polys() -> [Vec<[f64; 2]>; 4] {
    [scaled(&HULL_POLY1), scaled(&HULL_POLY2), scaled(&HULL_POLY3), scaled(&HULL_POLY4)]
}

/// The wheel box in wheel coordinates: ±0.28 × ±0.54 m.
pub fn wheel_poly() -> [[f64; 2]; 4] {
    let (hw, hr) = (WHEEL_W * SIZE, WHEEL_R * SIZE);
    [[-hw, hr], [hw, hr], [hw, -hr], [-hw, -hr]]
}

/// Box2D's float32 form of a polygon given in metres: its vertices in `b2PolygonShape`
/// order.
pub fn box2d_polygon(poly: &[[f64; 2]]) -> Vec<[f32; 2]> {
    box2d_hull_order(&poly.iter().map(|p| [p[0] as f32, p[1] as f32]).collect::<Vec<_>>())
}

fn vec2(x: f64, y: f64) -> Vector {
    Vector::new(x as f32, y as f32)
}

impl Car {
    /// `Car(world, angle, x, y)`: wheels are placed at unrotated offsets (a reference quirk)
    /// and pulled into place by the joints during the first step.
    pub fn new(angle: f64, x: f64, y: f64, solver: SolverSettings) -> Car {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        let params = &mut world.integration_parameters;
        params.dt = DT as f32;
        params.num_solver_iterations = solver.substeps;
        params.num_internal_pgs_iterations = solver.pgs_iterations;
        params.num_internal_stabilization_iterations = solver.stabilization_iterations;
        params.normalized_max_corrective_velocity = solver.max_corrective_velocity;
        params.warmstart_joints = solver.warmstart_joints;
        // Box2D caps a body's motion at 2 m per step (`b2_maxTranslation`) by scaling its
        // velocity; rapier's speed cap does the same. Flat out, the car reaches it.
        params.normalized_max_linear_velocity = BOX2D_MAX_TRANSLATION / DT as f32;

        let hull_mass = box2d::body_mass(&hull_polys().map(|p| box2d_polygon(&p)), HULL_DENSITY as f32);
        let wheel_mass = box2d::body_mass(&[box2d_polygon(&wheel_poly())], WHEEL_DENSITY as f32);
        let props = |m: &MassData| MassProperties::new(Vector::from(m.local_center), m.mass, m.inertia);
        let hull_body =
            RigidBodyBuilder::dynamic().translation(vec2(x, y)).rotation(angle as f32).can_sleep(false).additional_mass_properties(props(&hull_mass)).build();
        let hull = world.bodies.insert(hull_body);

        let wheels = WHEELPOS.map(|(wx, wy)| {
            let body = RigidBodyBuilder::dynamic()
                .translation(vec2(x + wx * SIZE, y + wy * SIZE))
                .rotation(angle as f32)
                .can_sleep(false)
                .additional_mass_properties(props(&wheel_mass))
                .build();
            let body = world.bodies.insert(body);
            let joint = RevoluteJointBuilder::new()
                .local_anchor1(vec2(wx * SIZE, wy * SIZE))
                .local_anchor2(Vector::ZERO)
                .contacts_enabled(false)
                .limits(box2d_limit_window(0.0))
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, 1.0e9)
                .motor_max_force(STEER_MOTOR_MAX_TORQUE as f32)
                .build();
            let joint = world.impulse_joints.insert(hull, body, joint, true);
            Wheel { gas: 0.0, brake: 0.0, steer: 0.0, phase: 0.0, omega: 0.0, tiles: Vec::new(), body, joint, sleep_time: 0.0, angle }
        });
        Car { world, hull, wheels, hull_angle: angle, hull_sleep_time: 0.0, masses: (hull_mass, wheel_mass), reset_step_pending: true }
    }

    /// Front wheels' steering target; the env passes `-action[0]`.
    pub fn steer(&mut self, s: f64) {
        self.wheels[0].steer = s;
        self.wheels[1].steer = s;
    }

    /// Rear-wheel drive: gas rises by at most 0.1 per step and drops at once.
    pub fn gas(&mut self, gas: f64) {
        let gas = gas.clamp(0.0, 1.0);
        for w in &mut self.wheels[2..4] {
            let diff = gas - w.gas;
            w.gas += diff.min(0.1);
        }
    }

    pub fn brake(&mut self, b: f64) {
        for w in &mut self.wheels {
            w.brake = b;
        }
    }

    /// The tyre model for one step: motors, engine, brakes, slip forces (before the world step).
    pub fn apply_tyre_forces(&mut self, dt: f64) {
        for i in 0..4 {
            let joint_angle = self.joint_angle(i);
            let w = &mut self.wheels[i];
            let body = &self.world.bodies[w.body];
            let err = w.steer - joint_angle;
            let motor_speed = sign(err) * (STEER_MOTOR_GAIN * err.abs()).min(STEER_MOTOR_SPEED);

            let friction_limit =
                if w.tiles.is_empty() { FRICTION_LIMIT * GRASS_FRICTION_FACTOR } else { (FRICTION_LIMIT * GRASS_FRICTION_FACTOR).max(FRICTION_LIMIT) };
            let rot = body.rotation();
            let (c, s) = (rot.cos(), rot.sin());
            let forw = [f64::from(-s), f64::from(c)];
            let side = [f64::from(c), f64::from(s)];
            let v = body.linvel();
            let (vx, vy) = (f64::from(v.x), f64::from(v.y));
            let vf = forw[0] * vx + forw[1] * vy;
            let vs = side[0] * vx + side[1] * vy;

            w.omega += dt * ENGINE_POWER * w.gas / WHEEL_MOMENT_OF_INERTIA / (w.omega.abs() + 5.0);
            if w.brake >= 0.9 {
                w.omega = 0.0;
            } else if w.brake > 0.0 {
                let dir = -sign(w.omega);
                let val = BRAKE_RATE * w.brake;
                let val = if val.abs() > w.omega.abs() { w.omega.abs() } else { val };
                w.omega += dir * val;
            }
            w.phase += w.omega * dt;

            let vr = w.omega * WHEEL_R * SIZE;
            let mut f_force = (-vf + vr) * SLIP_FORCE_GAIN;
            let mut p_force = -vs * SLIP_FORCE_GAIN;
            let force = (f_force * f_force + p_force * p_force).sqrt();
            if force.abs() > friction_limit {
                f_force /= force;
                p_force /= force;
                f_force *= friction_limit;
                p_force *= friction_limit;
            }
            w.omega -= dt * f_force * WHEEL_R * SIZE / WHEEL_MOMENT_OF_INERTIA;

            let fx = p_force * side[0] + f_force * forw[0];
            let fy = p_force * side[1] + f_force * forw[1];
            let (body_handle, joint_handle) = (w.body, w.joint);
            let body = &mut self.world.bodies[body_handle];
            body.reset_forces(false);
            body.add_force(vec2(fx, fy), false);
            if let Some(joint) = self.world.impulse_joints.get_mut(joint_handle, false)
                && let Some(rev) = joint.data.as_revolute_mut()
            {
                rev.set_motor_velocity(motor_speed as f32, 1.0e9);
                rev.set_limits(box2d_limit_window(joint_angle as f32));
            }
        }
    }

    /// `world.Step(dt, 180, 60)`, then Box2D's island sleeping.
    pub fn step_world(&mut self) {
        let reset_step = std::mem::take(&mut self.reset_step_pending);
        if reset_step {
            // The first step is the one inside reset(): replay Box2D's own projection.
            self.snap_in();
        } else {
            self.world.step();
        }
        let mut min_sleep = f32::MAX;
        let dt = DT as f32;
        let lin_tol = LINEAR_SLEEP_TOLERANCE * LINEAR_SLEEP_TOLERANCE;
        let ang_tol = ANGULAR_SLEEP_TOLERANCE * ANGULAR_SLEEP_TOLERANCE;
        let mut update = |body: &RigidBody, sleep_time: &mut f32| {
            let v = body.linvel();
            let w = body.angvel();
            if w * w > ang_tol || v.dot(v) > lin_tol {
                *sleep_time = 0.0;
            } else {
                *sleep_time += dt;
            }
            min_sleep = min_sleep.min(*sleep_time);
        };
        update(&self.world.bodies[self.hull], &mut self.hull_sleep_time);
        for w in &mut self.wheels {
            update(&self.world.bodies[w.body], &mut w.sleep_time);
        }
        if !reset_step {
            self.correct_limit_overshoot();
            // Unwrap the angles as Box2D keeps them (its sweep angle is never reduced).
            self.hull_angle = unwrap(self.hull_angle, self.world.bodies[self.hull].rotation());
            for w in &mut self.wheels {
                w.angle = unwrap(w.angle, self.world.bodies[w.body].rotation());
            }
        }
        if min_sleep >= TIME_TO_SLEEP {
            // Box2D's SetAwake(false): velocities zeroed, timers reset.
            for handle in std::iter::once(self.hull).chain(self.wheels.iter().map(|w| w.body)) {
                let body = &mut self.world.bodies[handle];
                body.set_linvel(Vector::ZERO, false);
                body.set_angvel(0.0, false);
            }
            self.hull_sleep_time = 0.0;
            for w in &mut self.wheels {
                w.sleep_time = 0.0;
            }
        }
    }

    /// Reset's world step: forces and velocities are zero, so Box2D only runs its position
    /// solver, which pulls the misplaced wheels onto their anchors without turning them.
    fn snap_in(&mut self) {
        let (hull_mass, wheel_mass) = self.masses;
        let pose = |h: RigidBodyHandle| {
            let b = &self.world.bodies[h];
            box2d::Pose { p: [b.translation().x, b.translation().y], a: b.rotation().angle() }
        };
        let hull = box2d::Pose { a: self.hull_angle as f32, ..pose(self.hull) };
        let wheels = std::array::from_fn(|i| box2d::Pose { a: self.wheels[i].angle as f32, ..pose(self.wheels[i].body) });
        let (hull, wheels) = box2d::snap_in(hull, hull_mass, wheels, wheel_mass, WHEELPOS);
        let mut place = |h: RigidBodyHandle, p: box2d::Pose| {
            let body = &mut self.world.bodies[h];
            body.set_translation(Vector::from(p.p), false);
            body.set_rotation(Rotation::from_angle(p.a), false);
        };
        place(self.hull, hull);
        for (w, p) in self.wheels.iter_mut().zip(wheels) {
            place(w.body, p);
            w.angle = f64::from(p.a);
        }
        self.hull_angle = f64::from(hull.a);
    }

    /// Box2D's position solver pulls a joint back only to within `b2_angularSlop` of its
    /// limit (and almost entirely by turning the light wheel).
    fn correct_limit_overshoot(&mut self) {
        let hull_rot = *self.world.bodies[self.hull].rotation();
        for i in 0..4 {
            let angle = self.joint_angle(i) as f32;
            let max = STEER_LIMIT + ANGULAR_SLOP;
            if angle.abs() > max {
                let target = hull_rot * Rotation::from_angle(max.copysign(angle));
                self.world.bodies[self.wheels[i].body].set_rotation(target, false);
            }
        }
    }

    pub fn hull_pose(&self) -> BodyPose {
        let t = self.world.bodies[self.hull].translation();
        BodyPose { x: f64::from(t.x), y: f64::from(t.y), angle: self.hull_angle }
    }

    pub fn wheel_pose(&self, i: usize) -> BodyPose {
        let t = self.world.bodies[self.wheels[i].body].translation();
        BodyPose { x: f64::from(t.x), y: f64::from(t.y), angle: self.wheels[i].angle }
    }

    /// A wheel touches a road tile (with all four on the grass, the car is off the road).
    pub fn on_road(&self) -> bool {
        self.wheels.iter().any(|w| !w.tiles.is_empty())
    }

    /// World-frame linear velocity of the hull's centre of mass.
    pub fn hull_linvel(&self) -> [f64; 2] {
        let v = self.world.bodies[self.hull].linvel();
        [f64::from(v.x), f64::from(v.y)]
    }

    pub fn hull_angvel(&self) -> f64 {
        f64::from(self.world.bodies[self.hull].angvel())
    }

    /// Steering joint angle of wheel `i` (wheel angle − hull angle).
    pub fn joint_angle(&self, i: usize) -> f64 {
        let hull = self.world.bodies[self.hull].rotation();
        let wheel = self.world.bodies[self.wheels[i].body].rotation();
        f64::from((hull.inverse() * *wheel).angle())
    }

    /// Box2D's mass data of the hull and of one wheel.
    pub fn masses(&self) -> (MassData, MassData) {
        self.masses
    }
}

/// The limits a Box2D revolute joint enforces during one step, given its angle at the start:
/// none while the angle is inside the limits (so a step can overshoot them), and a one-sided
/// velocity constraint at the current angle once it is at or past one (no position bias).
fn box2d_limit_window(angle: f32) -> [f32; 2] {
    // Rapier measures limits around the middle of the range, wrapped to ±π: keep the range
    // well inside that. The active bound sits a hair inside the angle so rapier engages it.
    const FREE: f32 = 1.5;
    const ENGAGE: f32 = 1e-6;
    if angle >= STEER_LIMIT {
        [-FREE, angle - ENGAGE]
    } else if angle <= -STEER_LIMIT {
        [angle + ENGAGE, FREE]
    } else {
        [-FREE, FREE]
    }
}

fn unwrap(previous: f64, rotation: &Rotation) -> f64 {
    let wrapped = f64::from(rotation.angle());
    let delta = (wrapped - previous).rem_euclid(std::f64::consts::TAU);
    let delta = if delta > std::f64::consts::PI { delta - std::f64::consts::TAU } else { delta };
    previous + delta
}

impl Car {
    /// Box2D-style float32 transform of wheel `i`: position and (cos, sin).
    pub fn wheel_transform(&self, i: usize) -> ([f32; 2], (f32, f32)) {
        transform_of(&self.world.bodies[self.wheels[i].body])
    }

    pub fn hull_transform(&self) -> ([f32; 2], (f32, f32)) {
        transform_of(&self.world.bodies[self.hull])
    }
}

fn transform_of(body: &RigidBody) -> ([f32; 2], (f32, f32)) {
    let t = body.translation();
    let r = body.rotation();
    ([t.x, t.y], (r.cos(), r.sin()))
}
