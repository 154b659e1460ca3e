//! The training data pipeline on a small recorded dataset.

use crate::dataset::scratch;
use pitlane::data::codec::ActionClass;
use pitlane::data::pipeline::{self, Loaded, PipelineSettings, Sample};
use pitlane::data::stats;
use std::path::PathBuf;
use std::sync::OnceLock;

/// Four short expert episodes, recorded once for all tests of this module.
pub fn dataset() -> &'static PathBuf {
    static DATASET: OnceLock<PathBuf> = OnceLock::new();
    DATASET.get_or_init(|| {
        let out = scratch("pipeline").join("ds");
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_pitlane"))
            .args(["record", "--episodes", "4", "--seed", "30", "--max-steps", "150", "--render", "fast", "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        out
    })
}

fn loaded() -> Loaded {
    Loaded::read(&[dataset().clone()], &|_| {}).unwrap()
}

#[test]
fn skipping_and_balancing_give_the_documented_counts() {
    let data = loaded();
    assert_eq!(data.frames(), 600);
    let s = PipelineSettings { augment_copies: 1, validation_fraction: 0.25, ..PipelineSettings::default() };
    let plan = pipeline::plan(&data, &s);
    assert_eq!((plan.train_episodes.len(), plan.validation_episodes.len()), (3, 1));
    assert_eq!(plan.histograms.raw.iter().sum::<u64>(), 450, "all frames of the 3 training episodes");
    // Without the drop: 100 frames per episode survive the zoom-in skip.
    let no_drop = pipeline::plan(&data, &PipelineSettings { accelerate_drop: 0.0, ..s });
    assert_eq!(no_drop.train.len(), 300);
    assert_eq!(no_drop.validation.len(), 100);
    let after_skip = no_drop.histograms.balanced;
    assert_eq!(plan.histograms.balanced, stats::balanced(&after_skip, 0.5), "the chart's rule is the pipeline's");
    let a = ActionClass::Accelerate.index();
    assert!(after_skip[a] > 10, "the expert accelerates a lot: {after_skip:?}");
    assert_eq!(plan.train.len() as u64, 300 - after_skip[a] / 2);
    assert!(plan.train.iter().all(|s| s.frame >= 50), "zoom-in frames never reach training");

    let off = pipeline::plan(&data, &PipelineSettings { skip_first: 0, accelerate_drop: 0.0, augment_copies: 1, validation_fraction: 0.25, ..s });
    assert_eq!(off.train.len() + off.validation.len(), 600, "every step can be switched off");
}

#[test]
fn augmentation_makes_copies_and_flips_swap_labels() {
    let data = loaded();
    let s = PipelineSettings { accelerate_drop: 0.0, augment_copies: 4, ..PipelineSettings::default() };
    let plan = pipeline::plan(&data, &s);
    let base = plan.train.iter().filter(|x| !x.flip && x.shift == (0, 0)).count();
    assert_eq!(plan.train.len(), 4 * plan.histograms.balanced.iter().sum::<u64>() as usize);
    assert!(base >= plan.train.len() / 4, "every sample is kept once as recorded");
    let flips = plan.train.iter().filter(|x| x.flip).count();
    assert!(flips > plan.train.len() / 4 && flips < plan.train.len() / 2, "about half of the copies flip: {flips}");
    assert!(plan.train.iter().all(|x| x.shift.0.abs() <= 4 && x.shift.1.abs() <= 4));
    let h = plan.histograms.augmented;
    let turns = |h: &[u64; 7]| h[ActionClass::Left.index()] + h[ActionClass::Right.index()];
    assert_eq!(turns(&h), 4 * turns(&plan.histograms.balanced), "flipping moves turns between Left and Right, never out of them");

    let flipped = plan.train.iter().find(|x| x.flip && matches!(data.episodes[x.episode][x.frame].class, ActionClass::Left | ActionClass::Right)).unwrap();
    let original = Sample { flip: false, ..*flipped };
    assert_eq!(pipeline::label(&data, flipped), pipeline::label(&data, &original).mirrored());
    let (a, b) = (pipeline::sensors(&data, flipped), pipeline::sensors(&data, &original));
    assert_eq!((a[0], a[1], a[2], a[3], a[4]), (b[0], b[2], b[1], b[4], b[3]), "speed kept, wheels swapped left↔right");
    assert_eq!((a[5], a[6]), (-b[5], -b[6]), "steering and gyro negated");
    assert_eq!(pipeline::flip_action(&[0.3, 1.0, 0.2]), [-0.3, 1.0, 0.2]);
}

#[test]
fn a_flip_mirrors_the_road_and_the_steering_and_gyro_bars_about_their_centres() {
    let mut rgb = vec![0u8; 96 * 96 * 3];
    let set = |rgb: &mut Vec<u8>, row: usize, col: usize, v: u8| rgb[(row * 96 + col) * 3] = v;
    set(&mut rgb, 10, 5, 1); // road
    set(&mut rgb, 88, 40, 2); // steering bar, left of its centre (column 48)
    set(&mut rgb, 88, 65, 3); // gyro bar, left of its centre (column 72)
    set(&mut rgb, 88, 12, 4); // speed bar: stays
    let flipped = pipeline::flip_rgb(&rgb);
    let at = |rgb: &Vec<u8>, row: usize, col: usize| rgb[(row * 96 + col) * 3];
    assert_eq!(at(&flipped, 10, 90), 1);
    assert_eq!(at(&flipped, 88, 55), 2);
    assert_eq!(at(&flipped, 88, 78), 3);
    assert_eq!(at(&flipped, 88, 12), 4);
    assert_eq!(pipeline::flip_rgb(&flipped), rgb, "flipping twice is the identity");
    let shifted = pipeline::shift_rgb(&rgb, (2, -3));
    assert_eq!(at(&shifted, 7, 7), 1);
    assert_eq!(at(&shifted, 0, 0), 0);
}

#[test]
fn recorded_steering_bars_grow_from_column_48_so_a_flip_draws_the_opposite_steering() {
    // The env draws the steering bar from x = 20·s (column 48) towards the steering side; a bar
    // that grows from the mirror axis, mirrored, is the bar of the negated steering.
    let data = loaded();
    let green = |rgb: &[u8], c: usize| rgb[(88 * 96 + c) * 3 + 1] > 128 && rgb[(88 * 96 + c) * 3] < 100;
    let mut seen = 0;
    for f in data.episodes.iter().flatten().filter(|f| f.state[5].abs() > 0.1) {
        let cols: Vec<usize> = (30..66).filter(|&c| green(&f.rgb, c)).collect();
        let Some((&first, &last)) = cols.first().zip(cols.last()) else { continue };
        assert!(first == 48 || last == 47, "the bar grows from column 48: {cols:?}");
        assert!(cols.iter().all(|c| (38..58).contains(c)), "inside the mirrored strip: {cols:?}");
        // Steering left (positive joint angle) draws the bar to the left of 48.
        assert_eq!(last == 47, f.state[5] > 0.0, "{cols:?} for angle {}", f.state[5]);
        let flipped = pipeline::flip_rgb(&f.rgb);
        let mirrored: Vec<usize> = (30..66).filter(|&c| green(&flipped, c)).collect();
        assert_eq!(mirrored, cols.iter().rev().map(|c| 95 - c).collect::<Vec<_>>());
        seen += 1;
    }
    assert!(seen > 5, "frames with a clear steering bar: {seen}");
}

#[test]
fn the_split_is_by_episode_and_seeded() {
    let data = loaded();
    let s = PipelineSettings { validation_fraction: 0.25, ..PipelineSettings::default() };
    let a = pipeline::plan(&data, &s);
    assert!(a.train.iter().all(|x| a.train_episodes.contains(&x.episode)));
    assert!(a.validation.iter().all(|x| a.validation_episodes.contains(&x.episode)));
    assert!(a.validation.iter().all(|x| !x.flip && x.shift == (0, 0)), "validation is not augmented");
    let b = pipeline::plan(&data, &s);
    assert_eq!(a.train, b.train, "the same seed gives the same plan");
    let other = (1..20).map(|seed| pipeline::plan(&data, &PipelineSettings { seed, ..s })).any(|c| c.train != a.train);
    assert!(other, "another seed gives another plan");
}

#[test]
fn pictures_are_channel_first_and_sensors_normalised_from_the_stats() {
    let data = loaded();
    let sample = Sample { episode: 0, frame: 60, flip: false, shift: (0, 0) };
    let mut rgb = Vec::new();
    pipeline::picture(&data, &sample, false, &mut rgb);
    assert_eq!(rgb.len(), 3 * 96 * 96);
    let raw = &data.episodes[0][60].rgb;
    assert_eq!(rgb[96 * 96 + 5], f32::from(raw[5 * 3 + 1]) / 255.0, "plane 1 is green");
    let mut gray = Vec::new();
    pipeline::picture(&data, &sample, true, &mut gray);
    assert_eq!(gray.len(), 96 * 96);
    assert!(gray.iter().all(|v| (0.0..=1.0).contains(v)));

    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dataset().join("meta/stats.json")).unwrap()).unwrap();
    let mean0 = stats["observation.state"]["mean"][0].as_f64().unwrap() as f32;
    assert!((data.normalisation.mean[0] - mean0).abs() < 1e-4);
    let all: Vec<[f32; 7]> = data.episodes.iter().flatten().map(|f| data.normalisation.apply(&f.state)).collect();
    let m: f32 = all.iter().map(|s| s[0]).sum::<f32>() / all.len() as f32;
    assert!(m.abs() < 1e-3, "standardised speed has mean 0: {m}");
}
