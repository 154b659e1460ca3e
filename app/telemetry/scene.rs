//! What one step looks like in Rerun, shared by live driving and the dataset viewer, so a
//! recorded episode looks like a live one.
//!
//! World entities are logged with y negated: Rerun's 2D views point y down, the world points
//! it up, and the track should not appear mirrored.

use super::paths;
use crate::data::codec::{ActionClass, ClassHistogram};
use crate::data::stats;
use crate::sim::car::{hull_polys, wheel_poly};
use crate::sim::env::{SENSOR_NAMES, World};
use crate::sim::track::Track;
use re_sdk::RecordingStream;
use re_sdk_types::archetypes::{BarChart, Boxes2D, EncodedImage, Image, LineStrips2D, Points2D, Scalars, SeriesLines, TextLog, Transform3D};
use re_sdk_types::components::TextLogLevel;
use re_sdk_types::datatypes::{Angle, RotationAxisAngle};

type Result = re_sdk::RecordingStreamResult<()>;

fn flip([x, y]: [f64; 2]) -> [f32; 2] {
    [x as f32, -y as f32]
}

fn rgb(c: [f64; 3]) -> [u8; 3] {
    c.map(|v| v.clamp(0.0, 255.0).round() as u8)
}

/// Per-recording statics: series names, the track.
pub fn log_statics(rec: &RecordingStream, track: Option<&Track>) -> Result {
    for (path, name) in paths::SENSOR_PATHS.iter().zip(SENSOR_NAMES) {
        rec.log_static(*path, &SeriesLines::new().with_names([name]))?;
    }
    for (path, name) in paths::ACTION_PATHS.iter().zip(["steer", "gas", "brake"]) {
        rec.log_static(*path, &SeriesLines::new().with_names([name]))?;
    }
    rec.log_static(paths::ACTION_CLASS, &SeriesLines::new().with_names(["class (0 Left … 6 Brake)"]))?;
    rec.log_static(paths::REWARD_STEP, &SeriesLines::new().with_names(["reward of the step"]))?;
    rec.log_static(paths::REWARD_TOTAL, &SeriesLines::new().with_names(["total reward"]))?;
    if let Some(track) = track {
        log_track(rec, track)?;
    }
    Ok(())
}

/// Tile outlines, road edges and kerbs, static.
pub fn log_track(rec: &RecordingStream, track: &Track) -> Result {
    let mut tiles = Vec::new();
    let mut kerbs = Vec::new();
    let mut kerb_colors = Vec::new();
    let mut left = Vec::new();
    let mut right = Vec::new();
    for poly in &track.road_polys {
        let mut strip: Vec<[f32; 2]> = poly.quad.iter().map(|&p| flip(p)).collect();
        strip.push(strip[0]);
        if poly.tile.is_some() {
            left.push(flip(poly.quad[0]));
            right.push(flip(poly.quad[1]));
            tiles.push(strip);
        } else {
            kerbs.push(strip);
            kerb_colors.push(rgb(poly.color));
        }
    }
    if let (Some(&l), Some(&r)) = (left.first(), right.first()) {
        left.push(l);
        right.push(r);
    }
    rec.log_static(paths::WORLD_TRACK_TILES, &LineStrips2D::new(tiles).with_colors([[150, 150, 150]]).with_radii([0.08]).with_draw_order(1.0))?;
    rec.log_static(paths::WORLD_TRACK_ROAD, &LineStrips2D::new([left, right]).with_colors([[60, 60, 60]]).with_radii([0.3]).with_draw_order(2.0))?;
    rec.log_static(paths::WORLD_TRACK_KERBS, &LineStrips2D::new(kerbs).with_colors(kerb_colors).with_radii([0.25]).with_draw_order(3.0))?;
    Ok(())
}

fn z_rotation(angle: f64) -> RotationAxisAngle {
    RotationAxisAngle::new((0.0, 0.0, 1.0), Angle::from_radians(-angle as f32))
}

/// The hull and wheels as boxes at the car's pose.
pub fn log_car(rec: &RecordingStream, world: &World) -> Result {
    let hull = world.car.hull_pose();
    let [tx, ty] = flip([hull.x, hull.y]);
    rec.log(paths::WORLD_CAR, &Transform3D::from_translation_rotation([tx, ty, 0.0], z_rotation(hull.angle)))?;
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in hull_polys().iter().flatten() {
        for d in 0..2 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let center = flip([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0]);
    let half = [((hi[0] - lo[0]) / 2.0) as f32, ((hi[1] - lo[1]) / 2.0) as f32];
    rec.log(paths::WORLD_CAR_HULL, &Boxes2D::from_centers_and_half_sizes([center], [half]).with_colors([[204, 0, 0]]).with_draw_order(10.0))?;
    let wheel = wheel_poly();
    let wheel_half = [wheel[1][0] as f32, wheel[0][1] as f32];
    let (s, c) = hull.angle.sin_cos();
    for i in 0..4 {
        let w = world.car.wheel_pose(i);
        let (dx, dy) = (w.x - hull.x, w.y - hull.y);
        // The wheel in the hull's frame.
        let local = flip([c * dx + s * dy, -s * dx + c * dy]);
        let path = paths::wheel(i);
        rec.log(path.as_str(), &Transform3D::from_translation_rotation([local[0], local[1], 0.0], z_rotation(w.angle - hull.angle)))?;
        rec.log(path.as_str(), &Boxes2D::from_half_sizes([wheel_half]).with_colors([[0, 0, 0]]).with_draw_order(11.0))?;
    }
    Ok(())
}

/// Frames between two updates of the trail (the whole path is re-sent each time).
pub const TRAIL_EVERY: u32 = 10;

/// Where the car is, as a point of the trail.
pub fn trail_point(world: &World) -> [f32; 2] {
    let hull = world.car.hull_pose();
    flip([hull.x, hull.y])
}

/// The path driven so far.
pub fn log_trail(rec: &RecordingStream, trail: &[[f32; 2]]) -> Result {
    rec.log(paths::WORLD_TRAIL, &LineStrips2D::new([trail.to_vec()]).with_colors([[0, 120, 255]]).with_radii([0.4]).with_draw_order(5.0))?;
    if let Some(&last) = trail.last() {
        // A marker the size of a road's width: the car itself is a speck at track scale.
        rec.log(paths::WORLD_TRAIL, &Points2D::new([last]).with_radii([2.5]).with_colors([[255, 80, 0]]))?;
    }
    Ok(())
}

/// Moves both timelines to `step`.
pub fn set_time(rec: &RecordingStream, step: u32) {
    rec.set_time_sequence(paths::STEP, i64::from(step));
    rec.set_duration_secs(paths::SIM_TIME, f64::from(step) * crate::sim::consts::DT);
}

pub enum Picture<'a> {
    /// 96x96 RGB pixels.
    Rgb(&'a [u8]),
    /// A PNG file's bytes (what datasets store).
    Png(&'a [u8]),
}

/// The observation, sensors, action, class and rewards of one frame.
pub fn log_values(
    rec: &RecordingStream,
    obs: Picture<'_>,
    sensors: &crate::sim::Sensors,
    action: &[f64; 3],
    class: ActionClass,
    reward: f64,
    total: f64,
) -> Result {
    match obs {
        Picture::Rgb(rgb) => {
            rec.log(paths::CAMERA_OBS, &Image::from_rgb24(rgb.to_vec(), [crate::sim::consts::STATE_W as u32, crate::sim::consts::STATE_H as u32]))?
        }
        Picture::Png(png) => rec.log(paths::CAMERA_OBS, &EncodedImage::from_file_contents(png.to_vec()))?,
    }
    for (path, v) in paths::SENSOR_PATHS.iter().zip(sensors.to_array()) {
        rec.log(*path, &Scalars::single(v))?;
    }
    for (path, v) in paths::ACTION_PATHS.iter().zip(action) {
        rec.log(*path, &Scalars::single(*v))?;
    }
    rec.log(paths::ACTION_CLASS, &Scalars::single(class.index() as f64))?;
    rec.log(paths::REWARD_STEP, &Scalars::single(reward))?;
    rec.log(paths::REWARD_TOTAL, &Scalars::single(total))?;
    Ok(())
}

/// The 7 class probabilities of a policy (autopilot mode).
pub fn log_policy(rec: &RecordingStream, probs: &[f32; 7]) -> Result {
    rec.log(paths::POLICY_PROBS, &BarChart::new(probs.to_vec()))
}

/// The dataset's class histogram before and after the paper's balancing.
pub fn log_balance(rec: &RecordingStream, raw: &ClassHistogram) -> Result {
    let as_f64 = |h: &ClassHistogram| h.iter().map(|&v| v as f64).collect::<Vec<f64>>();
    rec.log(paths::BALANCE_RAW, &BarChart::new(as_f64(raw)).with_color([120, 120, 120]))?;
    rec.log(paths::BALANCE_BALANCED, &BarChart::new(as_f64(&stats::balanced(raw, stats::PAPER_ACCELERATE_DROP))).with_color([0, 150, 80]))?;
    Ok(())
}

pub fn log_event(rec: &RecordingStream, text: &str, warning: bool) -> Result {
    let level = if warning { TextLogLevel::WARN } else { TextLogLevel::INFO };
    rec.log(paths::EVENTS, &TextLog::new(text).with_level(level))
}
