//! The window app driven through `egui_kittest`, without a display: the real UI, keys and
//! clicks, one 50 Hz step per frame; pictures rendered with wgpu on a software adapter.

use crate::dataset::scratch;
use egui::Key;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use pitlane::data::codec::ActionClass;
use pitlane::data::lerobot::Dataset;
use pitlane::drive::Source;
use pitlane::ui::{self, App, Clock, Mode, Options};
use std::path::Path;
use std::time::{Duration, Instant};

const SIZE: [f32; 2] = [1500.0, 900.0];

fn app(recordings: &Path, mode: Mode, seed: u64) -> App {
    App::new(Options {
        recordings: recordings.to_path_buf(),
        dataset: "kt".into(),
        seed: Some(seed),
        mode,
        clock: Clock::Fixed(1),
        wait_for_input: false,
        ..Options::default()
    })
    .unwrap()
}

fn frames(h: &mut Harness<'_, App>, n: usize) {
    for _ in 0..n {
        h.step();
    }
}

/// Steps until the recorder's thread has reported `episodes` saved episodes.
fn wait_for_episodes(h: &mut Harness<'_, App>, episodes: usize) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while h.state().dataset.episodes.len() < episodes {
        assert!(Instant::now() < deadline, "the recorder did not save in time: {:?}", h.state().notices);
        std::thread::sleep(Duration::from_millis(20));
        h.step();
    }
}

fn hold(h: &mut Harness<'_, App>, key: Key, n: usize) {
    h.key_down(key);
    frames(h, n);
    h.key_up(key);
    h.step();
}

#[test]
fn a_person_drives_records_and_saves_and_the_balance_charts_count_the_frames() {
    let dir = scratch("window-record");
    let mut h = ui::harness(app(&dir, Mode::Manual, 3), SIZE);
    frames(&mut h, 2);
    assert!(!h.state().board.borrow().armed);
    h.key_press(Key::C);
    h.step();
    assert!(h.state().board.borrow().recording(), "C starts recording from the start line: {:?}", h.state().notices);
    assert_eq!(h.state().session.open_episode().map(|(seed, _)| seed), Some(3), "recording restarts the same seed");
    h.get_by_label_contains("REC");
    hold(&mut h, Key::ArrowUp, 80);
    let speed = h.state().session.last_step().unwrap().sensors.speed;
    assert!(speed > 5.0, "the car accelerates under ArrowUp: {speed} m/s");
    hold(&mut h, Key::ArrowLeft, 20);
    // The frame on which Enter goes down is driven too.
    let driven = h.state().session.open_episode().unwrap().1 as u64 + 1;
    h.get_by_label("raw: 0 frames");
    h.key_press(Key::Enter);
    h.step();
    wait_for_episodes(&mut h, 1);

    let app = h.state();
    let saved = &app.dataset.episodes[0];
    assert_eq!((saved.seed, saved.frames as u64, saved.driver.as_str()), (3, driven, "human"));
    assert_eq!(app.dataset.raw.iter().sum::<u64>(), driven, "the raw chart counts every saved frame");
    let acc = ActionClass::Accelerate.index();
    assert!(app.dataset.raw[acc] > 50, "{:?}", app.dataset.raw);
    assert_eq!(app.dataset.balanced()[acc], app.dataset.raw[acc] - app.dataset.raw[acc] / 2, "the paper drops half of Accelerate");
    h.step();
    h.get_by_label(&format!("raw: {driven} frames"));
    h.get_by_label(&format!("balanced (½ of Accelerate dropped): {} frames", driven - app_raw_acc(&h) / 2));
    assert!(h.state().board.borrow().armed, "recording goes on with the next episode");

    // The dataset on disk is the one the chart describes.
    let dataset = Dataset::open(&dir.join("kt")).unwrap();
    assert_eq!(dataset.episodes.len(), 1);
    let frames = dataset.read_episode(&dataset.episodes[0]).unwrap();
    assert!(frames.iter().all(|f| f.source == Source::Human as i64 && !f.intervention));
    assert_eq!(pitlane::data::stats::histogram(frames.iter().filter_map(|f| ActionClass::from_index(f.class))), h.state().dataset.raw);
}

fn app_raw_acc(h: &Harness<'_, App>) -> u64 {
    h.state().dataset.raw[ActionClass::Accelerate.index()]
}

#[test]
fn the_autopilot_drives_shows_its_decision_and_a_person_takes_over_and_hands_back() {
    let dir = scratch("window-autopilot");
    let mut h = ui::harness(app(&dir, Mode::Manual, 7), SIZE);
    h.get_by_label("Autopilot").click();
    h.step();
    assert_eq!(h.state().mode, Mode::Autopilot);
    h.key_press(Key::C);
    frames(&mut h, 120);
    {
        let live = h.state().board.borrow().live.clone();
        let decision = live.decision.expect("the policy decided");
        assert!((decision.probs.iter().sum::<f32>() - 1.0).abs() < 1e-3);
        assert_eq!(live.source, Some(Source::Autopilot));
        assert!(!live.intervention);
    }
    h.get_by_label_contains("chose ");
    h.get_by_label("model drives (any input takes over)");
    // The person steers: those frames are interventions, driven by a human.
    h.key_down(Key::ArrowRight);
    frames(&mut h, 10);
    {
        let live = h.state().board.borrow().live.clone();
        assert!(live.intervention && live.source == Some(Source::Human), "{live:?}");
    }
    h.get_by_label("the person is driving (intervention frames)");
    h.key_up(Key::ArrowRight);
    frames(&mut h, 5);
    assert_eq!(h.state().board.borrow().live.source, Some(Source::Autopilot), "released: the autopilot drives again");
    // The hand-back is judged as `pitlane eval --takeover` judges it, and the panel says so,
    // beside the policy's confidence.
    assert!(h.state().board.borrow().live.recovery.handed_back_at().is_some());
    h.get_by_label_contains("handed back");
    h.get_by_label_contains("confidence ");
    h.key_press(Key::Enter);
    h.step();
    wait_for_episodes(&mut h, 1);
    let dataset = Dataset::open(&dir.join("kt")).unwrap();
    let frames = dataset.read_episode(&dataset.episodes[0]).unwrap();
    let taken = frames.iter().filter(|f| f.intervention).count();
    assert!((9..=11).contains(&taken), "{taken} intervention frames");
    assert!(frames.iter().filter(|f| f.intervention).all(|f| f.source == Source::Human as i64));
    assert!(frames.iter().filter(|f| !f.intervention).all(|f| f.source == Source::Autopilot as i64));
    assert_eq!(dataset.episodes[0].meta.as_ref().unwrap().driver, "autopilot");
    // Handed back a car braked to a standstill, the recovery model drives (until the car rolls
    // along the road again: a tenth of a second or so), and the panel says so.
    h.key_down(Key::ArrowDown);
    self::frames(&mut h, 250);
    assert!(h.state().session.world().is_some_and(|w| w.sensors().speed < 1.0), "braked to a standstill");
    h.key_up(Key::ArrowDown);
    let said = (0..5).any(|_| {
        self::frames(&mut h, 1);
        h.query_by_label_contains("the recovery model drives").is_some()
    });
    assert!(said, "the panel never said the recovery model drives");
}

#[test]
fn the_model_steers_and_the_person_works_the_pedals_in_split_mode() {
    let dir = scratch("window-split");
    let mut h = ui::harness(app(&dir, Mode::Autopilot, 7), SIZE);
    h.get_by_label("model steers, person works gas/brake").click();
    h.step();
    assert_eq!(h.state().split, pitlane::drive::autopilot::Split::SteerOnly);
    hold(&mut h, Key::ArrowUp, 60);
    let live = h.state().board.borrow().live.clone();
    assert!(!live.intervention, "pedals alone do not take over in split mode");
    assert!(h.state().session.last_step().unwrap().sensors.speed > 3.0, "the person's gas moves the car");
}

#[test]
fn assists_toggled_in_the_panel_take_effect_at_once() {
    let dir = scratch("window-assists");
    let mut h = ui::harness(app(&dir, Mode::Manual, 1), SIZE);
    h.step();
    assert!(h.state().config.assists.gas_cut.enabled);
    h.get_by_label("gas cut while turning").click();
    h.step();
    h.step();
    let app = h.state_mut();
    assert!(!app.config.assists.gas_cut.enabled);
    let driver = app.session.driver_mut().assists_mut().map(|a| a.settings);
    assert_eq!(driver.map(|s| s.gas_cut.enabled), Some(false), "the driver's assists follow the panel");
}

#[test]
fn m_cycles_the_modes_and_review_scrubs_a_saved_episode_frame_by_frame() {
    let dir = scratch("window-review");
    let mut h = ui::harness(app(&dir, Mode::Expert, 5), SIZE);
    h.key_press(Key::C);
    frames(&mut h, 60);
    // The window applies the expert's controls before the frame's step.
    let n = h.state().session.open_episode().unwrap().1 as usize;
    h.key_press(Key::Enter);
    h.step();
    wait_for_episodes(&mut h, 1);
    assert_eq!(h.state().dataset.episodes[0].driver, "expert");
    // Expert → Review (M), then scrub.
    h.key_press(Key::M);
    h.step();
    assert_eq!(h.state().mode, Mode::Review);
    let review = h.state().review.as_ref().expect("the last episode opens");
    assert_eq!((review.episode, review.cursor, review.frames.len()), (0, 0, n));
    h.key_press(Key::ArrowRight);
    h.key_press(Key::ArrowRight);
    h.key_press(Key::PageDown);
    h.step();
    assert_eq!(h.state().review.as_ref().unwrap().cursor, 52);
    h.key_press(Key::End);
    h.step();
    assert_eq!(h.state().review.as_ref().unwrap().cursor, n - 1);
    h.get_by_label_contains(&format!("Review: episode 0 (seed 5), {n} frames"));
    // The simulation waits while reviewing.
    let frames_before = h.state().session.open_episode().unwrap().1;
    frames(&mut h, 5);
    assert_eq!(h.state().session.open_episode().unwrap().1, frames_before);
    h.key_press(Key::M);
    h.step();
    assert_eq!(h.state().mode, Mode::Expert, "M leaves review for the mode it was entered from");
    assert!(h.state().session.paused, "and the car waits for Space");
    frames(&mut h, 3);
    assert_eq!(h.state().session.open_episode().unwrap().1, frames_before);
}

#[test]
fn pause_step_and_reset_to_a_chosen_seed() {
    let dir = scratch("window-pause");
    let mut h = ui::harness(app(&dir, Mode::Manual, 11), SIZE);
    frames(&mut h, 10);
    h.key_press(Key::Space);
    h.step();
    assert!(h.state().session.paused);
    let at = h.state().session.open_episode().unwrap().1;
    frames(&mut h, 10);
    assert_eq!(h.state().session.open_episode().unwrap().1, at, "paused");
    h.get_by_label("step").click();
    // The click lands in one frame; the step runs in the next.
    h.step();
    h.step();
    assert_eq!(h.state().session.open_episode().unwrap().1, at + 1, "one step");
    h.key_press(Key::Space);
    frames(&mut h, 3);
    assert!(!h.state().session.paused, "Space resumes a paused session");
    assert!(h.state().session.open_episode().unwrap().1 > at + 1);
    h.state_mut().top_bar.seed_text = "42".into();
    h.get_by_label("go").click();
    h.step();
    assert_eq!(h.state().session.open_episode().map(|(s, _)| s), Some(42));
    // Typed into the field: only digits stay, and Enter applies the seed.
    let field = h.get_by_role_and_label(egui::accesskit::Role::TextInput, "seed");
    field.click();
    h.step();
    h.state_mut().top_bar.seed_text.clear();
    h.get_by_role_and_label(egui::accesskit::Role::TextInput, "seed").type_text("7x1");
    h.step();
    assert_eq!(h.state().top_bar.seed_text, "71");
    h.key_press(Key::Enter);
    h.step();
    h.step();
    assert_eq!(h.state().session.open_episode().map(|(s, _)| s), Some(71), "{:?}", h.state().notices);
}

#[test]
fn the_whole_window_renders_offscreen_with_wgpu() {
    let dir = scratch("window-render");
    let shot = dir.join("autopilot.png");
    let options = Options { recordings: dir.clone(), dataset: "kt".into(), seed: Some(7), mode: Mode::Autopilot, ..Options::default() };
    let report = ui::run_headless(options, 80, None, Some(&shot), SIZE).unwrap();
    assert_eq!(report.mode, "Autopilot");
    let image = image::open(&shot).unwrap().to_rgb8();
    assert_eq!(image.dimensions(), (1500, 900));
    // The world view is drawn: road grey and grass green cover much of the picture.
    let (mut road, mut grass) = (0, 0);
    for p in image.pixels() {
        let [r, g, b] = p.0;
        if r.abs_diff(102) < 8 && g.abs_diff(102) < 8 && b.abs_diff(102) < 8 {
            road += 1;
        }
        if g > 180 && r.abs_diff(102) < 20 && b.abs_diff(102) < 20 {
            grass += 1;
        }
    }
    let total = 1500 * 900;
    assert!(road > total / 50 && grass > total / 20, "road {road}, grass {grass} of {total} pixels");
}

#[test]
fn without_a_display_the_window_says_so_and_points_to_the_headless_commands() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pitlane")).arg("run").env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY").output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no display") && stderr.contains("--headless") && !stderr.contains("panicked"), "{stderr}");
}

#[test]
fn the_rrd_file_is_named_after_the_dataset_and_follows_a_switch_unless_the_person_named_one() {
    let dir = scratch("window-rrd-name");
    let mut h = ui::harness(app(&dir, Mode::Manual, 1), SIZE);
    assert_eq!(h.state().left.rerun.file, dir.join("kt.rrd").display().to_string());
    h.state_mut().dataset.name = "laps".into();
    h.get_by_label("open").click();
    h.step();
    assert_eq!(h.state().dataset.root, dir.join("laps"));
    assert_eq!(h.state().left.rerun.file, dir.join("laps.rrd").display().to_string(), "{:?}", h.state().notices);
    h.state_mut().left.rerun.file = "mine.rrd".into();
    h.state_mut().dataset.name = "other".into();
    h.get_by_label("open").click();
    h.step();
    assert_eq!(h.state().left.rerun.file, "mine.rrd", "a name the person typed stays");
}

#[test]
fn the_rerun_toggle_streams_the_session_from_the_open_episode_on_into_an_rrd() {
    let dir = scratch("window-rerun");
    let rrd = dir.join("session.rrd");
    let mut h = ui::harness(app(&dir, Mode::Autopilot, 7), SIZE);
    frames(&mut h, 20);
    // (The file field is labelled by the radio button too.)
    h.get_by_role_and_label(egui::accesskit::Role::RadioButton, "save .rrd").click();
    h.state_mut().left.rerun.file = rrd.display().to_string();
    h.step();
    h.get_by_label("stream the session").click();
    h.step();
    assert!(h.state().board.borrow().streaming(), "{:?}", h.state().notices);
    frames(&mut h, 30);
    h.get_by_label("stop streaming").click();
    h.step();
    assert!(!h.state().board.borrow().streaming());
    assert!(h.state().notices.iter().any(|n| n.text.contains("session.rrd")), "{:?}", h.state().notices);
    let streamed = crate::telemetry::read_rrd(&rrd);
    let (id, entities) = streamed.recordings.iter().next().expect("one recording");
    assert!(id.starts_with("kt/episode_"), "{id}");
    let steps = |path: &str| entities.get(path).map_or(0, |e| e.1);
    assert!((29..=33).contains(&steps("camera/obs")), "{} observation rows", steps("camera/obs"));
    assert!(steps("policy/probs") >= 29, "the autopilot's decisions are streamed");
    assert!(entities.contains_key("world/track/road"), "the track is logged when the stream starts midway");
}

#[test]
fn pitlane_run_headless_replays_a_key_script_through_the_window_and_saves_what_it_recorded() {
    let dir = scratch("window-headless-keys");
    let keys = dir.join("drive.keys");
    // Record from frame 1, full gas, a left turn, save at frame 120, then drive on unsaved.
    std::fs::write(&keys, "1 +c\n2 -c\n3 +up\n60 +left\n70 -left\n120 +enter\n121 -enter\n").unwrap();
    let shot = dir.join("manual.png");
    let dir_s = dir.display().to_string();
    let out = crate::ok(&[
        "run",
        "--headless",
        "--seed",
        "4",
        "--frames",
        "160",
        "--recordings",
        &dir_s,
        "--dataset",
        "keys",
        "--keys",
        &keys.display().to_string(),
        "--screenshot",
        &shot.display().to_string(),
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    // The episode saved at frame 120, and the one still open when the run ended.
    assert_eq!(report["episodes_saved"], 2, "{report}");
    assert_eq!(report["mode"], "Manual");
    let dataset = Dataset::open(&dir.join("keys")).unwrap();
    let first = dataset.read_episode(&dataset.episodes[0]).unwrap();
    assert_eq!(dataset.episodes[0].meta.as_ref().unwrap().seed, 4);
    assert!((117..=120).contains(&first.len()), "{} frames", first.len());
    assert!(first.iter().any(|f| f.class == ActionClass::Left as i64), "the left turn was recorded");
    assert!(image::open(&shot).is_ok());
    // Without --dataset an offscreen run records into recordings/headless, never the window's dataset.
    crate::ok(&["run", "--headless", "--seed", "4", "--frames", "30", "--record", "--recordings", &dir_s]);
    assert_eq!(Dataset::open(&dir.join("headless")).unwrap().episodes.len(), 1);
    assert!(!dir.join("window").exists(), "the person's dataset is untouched");
    let bad = crate::fails(&["run", "--headless", "--frames", "1", "--recordings", &dir_s, "--keys", &dir.join("missing.keys").display().to_string()]);
    assert!(bad.contains("cannot read the key script"), "{bad}");
    let bad = crate::fails(&["run", "--headless", "--driver", "autopilot", "--frames", "1", "--recordings", &dir_s, "--model", &keys.display().to_string()]);
    assert!(bad.contains("cannot use") && bad.contains("as an autopilot"), "a model that does not load is an error, not a silent manual run: {bad}");
}

#[test]
fn egui_keys_and_pitlane_keys_map_both_ways() {
    use pitlane::drive::teleop::Key as P;
    for key in [P::Left, P::Right, P::Up, P::Down, P::Save, P::Discard, P::ReRecord, P::Erase, P::Pause, P::Mode, P::Record] {
        assert_eq!(pitlane::ui::app::pitlane_key(pitlane::ui::app::egui_key(key)), Some(key));
        let binding = key.binding();
        assert_eq!(binding.key, key, "every key has its row in the key map");
        // Every keyboard key of the map is one egui knows, and each script name parses back.
        for name in binding.keyboard {
            assert_eq!(egui::Key::from_name(name).and_then(pitlane::ui::app::pitlane_key), Some(key), "{name}");
        }
        for name in binding.script_names {
            assert_eq!(P::parse(name), Some(key), "{name}");
        }
    }
}

#[test]
fn an_episode_cut_short_by_a_crash_comes_back_when_the_window_opens_again() {
    let dir = scratch("window-crash");
    let root = dir.join("kt");
    // The real window, offscreen, in a process of its own, recording the expert; killed while
    // it drives (SIGKILL: nothing is closed, saved or flushed, and the OS frees its lock).
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_pitlane"))
        .args(["run", "--headless", "--mode", "expert", "--seed", "9", "--record", "--frames", "100000", "--dataset", "kt", "--recordings"])
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let journaled = || pitlane::data::journal::read(&root).ok().flatten().map_or(0, |j| j.frames.len());
    let deadline = Instant::now() + Duration::from_secs(120);
    while journaled() < 40 {
        assert!(Instant::now() < deadline, "the journal did not fill");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let driven = journaled();
    let reopened = app(&dir, Mode::Manual, 9);
    assert!(reopened.notices.iter().any(|n| n.text.contains("recovered the unfinished episode")), "{:?}", reopened.notices);
    assert_eq!(reopened.dataset.episodes.len(), 1);
    let dataset = Dataset::open(&root).unwrap();
    let meta = dataset.episodes[0].meta.clone().unwrap();
    assert!(meta.recovered && meta.seed == 9 && dataset.episodes[0].length as usize == driven, "{meta:?}");
}

#[test]
fn the_real_time_clock_drives_every_step_that_came_due_and_skips_only_a_stall() {
    let mut clock = Clock::real_time();
    assert_eq!(clock.steps_due(), 0, "nothing is due at the first frame");
    // A slow frame (a software renderer at a large size): its steps are all driven, so the
    // simulation keeps wall-clock time and only pictures are lost.
    std::thread::sleep(Duration::from_millis(250));
    let due = clock.steps_due();
    assert!((12..=14).contains(&due), "12 steps came due in 250 ms: {due}");
    assert_eq!(clock.skipped(), 0.0);
    // A stall (the window dragged, the machine suspended) is skipped, and counted.
    std::thread::sleep(Duration::from_millis(1100));
    assert_eq!(clock.steps_due(), 0, "a stall is not raced through");
    assert!(clock.skipped() > 1.0);
    let mut fixed = Clock::Fixed(3);
    assert_eq!((fixed.steps_due(), fixed.steps_due()), (3, 3));
}

#[test]
fn the_world_view_follows_the_car_north_up_and_pans_freely_when_dragged() {
    use pitlane::ui::world_view::CameraMode;
    let dir = scratch("window-camera");
    let mut h = ui::harness(app(&dir, Mode::Expert, 3), SIZE);
    frames(&mut h, 100);
    h.state_mut().driving.world_view.camera = CameraMode::Follow;
    h.step();
    let hull = h.state().session.world().unwrap().car.hull_pose();
    let center = h.state().driving.world_view.center;
    assert!((center[0] - hull.x).abs() < 1.0 && (center[1] - hull.y).abs() < 1.0, "follow centres the car");
    // Dragging the view turns it into the free camera, which stays where it was dragged.
    let at = egui::pos2(500.0, 300.0);
    h.drag_at(at);
    h.step();
    h.hover_at(at + egui::vec2(-120.0, 0.0));
    h.step();
    h.drop_at(at + egui::vec2(-120.0, 0.0));
    h.step();
    assert_eq!(h.state().driving.world_view.camera, CameraMode::Free);
    let moved = h.state().driving.world_view.center;
    assert!(moved[0] > center[0] + 1.0, "dragging left moves the view east: {center:?} → {moved:?}");
    frames(&mut h, 20);
    assert_eq!(h.state().driving.world_view.center, moved, "the free view does not follow the car");
}

#[test]
fn f1_opens_the_help_overlay_listing_keys_and_pad_buttons() {
    let dir = scratch("window-help");
    let mut h = ui::harness(app(&dir, Mode::Manual, 1), SIZE);
    h.key_press(Key::F1);
    h.step();
    assert!(h.state().help.open);
    h.get_by_label("Keys and buttons");
    h.get_by_label("start / stop recording");
    h.get_by_label("RB");
    h.key_press(Key::F1);
    h.step();
    assert!(!h.state().help.open);
    assert!(h.query_by_label("Keys and buttons").is_none());
}

#[test]
fn the_window_opens_on_a_dataset_another_process_writes_and_says_so() {
    let dir = scratch("window-locked");
    let root = dir.join("kt");
    let (mut writer, _) = pitlane::data::lerobot::Writer::open(&root).unwrap();
    writer.append(crate::dataset::meta(1), &[crate::dataset::frame(0), crate::dataset::frame(1)]).unwrap();
    let mut app = app(&dir, Mode::Manual, 9);
    assert!(app.notices.iter().any(|n| n.error && n.text.contains("another process is writing")), "{:?}", app.notices);
    assert_eq!(app.dataset.episodes.len(), 1, "what it holds is shown");
    // Recording refuses, with the reason, and loses nothing.
    assert!(app.dataset.recorder().is_err());
    drop(writer);
    assert!(app.dataset.recorder().is_ok(), "once the other writer is gone, recording works");
}

#[test]
fn the_hud_says_which_way_the_wheels_turn_and_what_speed_is_in() {
    let dir = scratch("window-hud");
    let mut h = ui::harness(app(&dir, Mode::Manual, 3), SIZE);
    h.key_down(Key::ArrowUp);
    h.key_down(Key::ArrowLeft);
    frames(&mut h, 30);
    assert!(h.state().session.last_step().unwrap().sensors.steering > 0.0, "left turns the wheels to positive angles");
    h.get_by_label_contains("° left");
    h.get_by_label_contains("units/s");
    h.key_up(Key::ArrowLeft);
    h.key_down(Key::ArrowRight);
    frames(&mut h, 40);
    h.get_by_label_contains("° right");
    h.key_up(Key::ArrowRight);
    h.key_up(Key::ArrowUp);
}

fn waiting_app(recordings: &Path, mode: Mode, seed: u64) -> App {
    App::new(Options { recordings: recordings.to_path_buf(), dataset: "kt".into(), seed: Some(seed), mode, clock: Clock::Fixed(1), ..Options::default() })
        .unwrap()
}

#[test]
fn the_simulation_waits_at_the_start_line_for_the_first_input_and_says_so() {
    let dir = scratch("window-wait");
    let mut h = ui::harness(waiting_app(&dir, Mode::Manual, 4), SIZE);
    frames(&mut h, 20);
    assert!(h.state().waiting);
    assert_eq!(h.state().session.open_episode().map(|(_, f)| f), Some(0), "nothing is driven (or recorded) before the person starts");
    h.get_by_label_contains("waiting for you to start");
    // The first driving key starts the simulation, and drives.
    hold(&mut h, Key::ArrowUp, 30);
    assert!(!h.state().waiting);
    assert!(h.state().session.open_episode().unwrap().1 >= 30);
    assert!(h.state().session.last_step().unwrap().sensors.speed > 1.0);
    // A new episode (N) waits again; Space starts it too.
    h.key_press(Key::N);
    frames(&mut h, 10);
    assert!(h.state().waiting && h.state().session.open_episode().unwrap().1 == 0);
    h.key_press(Key::Space);
    frames(&mut h, 10);
    assert!(!h.state().waiting && h.state().session.open_episode().unwrap().1 > 5, "{:?}", h.state().notices);
    // Recording restarts the episode at the line: it waits for the person once more.
    h.key_press(Key::C);
    frames(&mut h, 10);
    assert!(h.state().waiting && h.state().board.borrow().recording());
    assert_eq!(h.state().board.borrow().live.recorded.len(), 0, "the wait is not recorded");
}

#[test]
fn a_mode_switch_keeps_the_episode_and_every_frame_and_the_episode_list_say_who_drove() {
    let dir = scratch("window-mix");
    let mut h = ui::harness(app(&dir, Mode::Manual, 7), SIZE);
    h.key_press(Key::C);
    h.step();
    hold(&mut h, Key::ArrowUp, 29);
    let human = h.state().session.open_episode().unwrap().1 as usize;
    h.get_by_label("Autopilot").click();
    frames(&mut h, 71);
    h.key_press(Key::Enter);
    h.step();
    wait_for_episodes(&mut h, 1);
    let saved = h.state().dataset.episodes[0].clone();
    let total = saved.frames as usize;
    let [people, _, autopilot] = saved.sources;
    assert_eq!(people + autopilot, total);
    // (A click lands a few frames after it is made.)
    assert!((human..=human + 4).contains(&people), "{people} human frames of {total} (the person drove {human})");
    let shares = saved.drivers();
    assert!(shares.starts_with("autopilot ") && shares.contains(" · human "), "{shares}");
    h.step();
    h.get_by_label(&shares);
    // The frames on disk say the same, and so does the list read back from disk.
    let dataset = Dataset::open(&dir.join("kt")).unwrap();
    let frames = dataset.read_episode(&dataset.episodes[0]).unwrap();
    assert_eq!(frames.iter().filter(|f| f.source == Source::Human as i64).count(), people);
    assert_eq!(frames.iter().filter(|f| f.source == Source::Autopilot as i64).count(), autopilot);
    assert!(frames[..people].iter().all(|f| f.source == Source::Human as i64), "the person drove first");
    let reopened = ui::dataset::DatasetPanel::open(&dir, "kt", &mut Vec::new()).unwrap();
    assert_eq!(reopened.episodes[0].drivers(), shares);
}

/// Holds the gas until the car leaves the playfield (the question opens), at most `limit` frames.
fn drive_off_the_playfield(h: &mut Harness<'_, App>, limit: usize) {
    h.key_down(Key::ArrowUp);
    for _ in 0..limit {
        h.step();
        if h.state().session.crashed() {
            break;
        }
    }
    h.key_up(Key::ArrowUp);
    h.step();
    assert!(h.state().session.crashed(), "the car did not leave the playfield in {limit} frames");
}

#[test]
fn a_recorded_episode_that_leaves_the_playfield_asks_to_keep_or_discard_it() {
    let dir = scratch("window-leaves-playfield");
    let mut h = ui::harness(app(&dir, Mode::Manual, 2), SIZE);
    h.key_press(Key::C);
    h.step();
    drive_off_the_playfield(&mut h, 3000);
    h.get_by_label("keep it");
    h.get_by_label_contains("Keep this episode in the dataset?");
    // Nothing moves while the question is open, and Space does not resume.
    let at = h.state().session.open_episode().unwrap().1;
    h.key_press(Key::Space);
    frames(&mut h, 5);
    assert_eq!(h.state().session.open_episode().unwrap().1, at);
    h.get_by_label("discard it").click();
    frames(&mut h, 3);
    assert!(!h.state().session.crashed());
    assert!(h.state().dataset.episodes.is_empty(), "discarded: {:?}", h.state().notices);
    // Again, kept with Enter this time: saved as having left the playfield.
    drive_off_the_playfield(&mut h, 3000);
    let driven = h.state().session.open_episode().unwrap().1 as i64;
    h.key_press(Key::Enter);
    h.step();
    wait_for_episodes(&mut h, 1);
    let saved = &h.state().dataset.episodes[0];
    assert_eq!((saved.frames, saved.ending.as_str()), (driven, "off_playfield"));
    // "Always discard": the next crash ends without a question and saves nothing.
    h.state_mut().apply(ui::UiAction::SetCrashes(pitlane::drive::session::Crashes::Discard));
    h.key_down(Key::ArrowUp);
    let mut ended = false;
    for _ in 0..3000 {
        h.step();
        assert!(!h.state().session.crashed());
        if h.state().notices.iter().any(|n| n.text.contains("Discarded")) {
            ended = true;
            break;
        }
    }
    assert!(ended, "{:?}", h.state().notices);
    frames(&mut h, 5);
    assert_eq!(h.state().dataset.episodes.len(), 1);
}

#[test]
fn erasing_says_what_went_and_rec_and_the_recorded_score_follow_and_the_steps_left_are_shown() {
    let dir = scratch("window-erase");
    let mut h = ui::harness(app(&dir, Mode::Manual, 3), SIZE);
    h.state_mut().apply(ui::UiAction::SetEraseSeconds(1.0));
    h.key_press(Key::C);
    h.step();
    hold(&mut h, Key::ArrowUp, 120);
    let before = h.state().board.borrow().live.recorded.len();
    h.get_by_label(&format!("REC {:.1} s", before as f64 * 0.02));
    h.get_by_label_contains(&format!("{:4} of 1000", 1000 - h.state().session.open_episode().unwrap().1));
    h.key_press(Key::E);
    h.step();
    // The frame of the key press is driven (and recorded) before the erase; the notice says
    // what was left, and REC counts the frames the recorder holds.
    let after = h.state().board.borrow().live.recorded.len();
    let notice = h.state().notices.last().unwrap().text.clone();
    let left = before + 1 - 50;
    assert!(
        notice.starts_with("erased the last 50 frames (1.0 s, reward ") && notice.ends_with(&format!(": {left} frames ({:.1} s) recorded", left as f64 * 0.02)),
        "{notice}"
    );
    assert!((left..=left + 1).contains(&after), "{after} frames recorded after erasing 50 of {before}");
    h.get_by_label(&format!("REC {:.1} s", after as f64 * 0.02));
    let recorded = h.state().board.borrow().live.recorded_reward();
    let score = h.state().session.score().unwrap();
    assert!(recorded < score, "the recorded score lost the erased tiles: {recorded} vs {score}");
    h.get_by_label("recorded");
    // What is saved is what REC said (and the frame of the Enter press).
    h.key_press(Key::Enter);
    h.step();
    wait_for_episodes(&mut h, 1);
    assert_eq!(h.state().dataset.episodes[0].frames as usize, after + 1);
}

#[test]
fn a_stuck_autopilot_is_shown_with_a_way_to_take_the_wheel() {
    let dir = scratch("window-stuck");
    let mut h = ui::harness(app(&dir, Mode::Autopilot, 7), SIZE);
    // The model steers, the person works the pedals and gives no gas: the car stays put.
    h.get_by_label("model steers, person works gas/brake").click();
    frames(&mut h, 40);
    // The person brakes it to a stop (the pedals are theirs: no take-over); two seconds after its
    // last new tile the window says it is stuck.
    h.key_down(Key::ArrowDown);
    let (mut tiles, mut last_new) = (0, 0u32);
    let mut shown = None;
    for _ in 0..600 {
        h.step();
        let frame = h.state().session.open_episode().unwrap().1;
        let now = h.state().session.last_step().unwrap().info.tiles_visited;
        if now != tiles {
            (tiles, last_new) = (now, frame);
        }
        if h.state().stuck().is_some() {
            shown = Some(frame);
            break;
        }
    }
    let speed = h.state().session.last_step().unwrap().sensors.speed;
    let shown = shown
        .unwrap_or_else(|| panic!("no new tile for over two seconds, and the window did not say so: tiles {tiles} (last new at {last_new}), speed {speed}"));
    // (Within a frame: the harness may run the window twice in one step.)
    assert!((99..=101).contains(&(shown - last_new)), "said {} frames after the last new tile", shown - last_new);
    h.key_up(Key::ArrowDown);
    h.step();
    h.get_by_label_contains("stuck: no new tile for");
    h.get_by_label("take the wheel").click();
    h.step();
    assert_eq!(h.state().mode, Mode::Manual);
    assert!(h.state().stuck().is_none());
}

#[test]
fn the_top_bar_shows_the_frame_time_and_that_the_simulation_keeps_real_time() {
    let dir = scratch("window-pace");
    let options =
        Options { recordings: dir.clone(), dataset: "kt".into(), seed: Some(3), clock: Clock::real_time(), wait_for_input: false, ..Options::default() };
    let mut h = ui::harness(App::new(options).unwrap(), SIZE);
    h.step();
    let started = Instant::now();
    let frames_at = h.state().session.open_episode().unwrap().1;
    while started.elapsed() < Duration::from_millis(800) {
        h.step();
        std::thread::sleep(Duration::from_millis(30));
    }
    h.step();
    let driven = h.state().session.open_episode().unwrap().1 - frames_at;
    let due = started.elapsed().as_secs_f64() * 50.0;
    assert!((driven as f64 - due).abs() <= 3.0, "{driven} steps in {due:.1} steps' time: the simulation keeps wall-clock time");
    h.get_by_label_contains("ms/frame");
    h.get_by_label_contains("real time");
}

#[test]
fn a_saved_episode_is_deleted_from_the_episode_list_after_a_yes_and_the_charts_follow() {
    use crate::dataset::{frame, meta};
    let dir = scratch("window-delete");
    {
        let (mut w, _) = pitlane::data::lerobot::Writer::open(&dir.join("kt")).unwrap();
        w.append(meta(4), &(0..12).map(frame).collect::<Vec<_>>()).unwrap();
        w.append(meta(5), &(0..8).map(frame).collect::<Vec<_>>()).unwrap();
    }
    let mut h = ui::harness(app(&dir, Mode::Manual, 3), SIZE);
    h.step();
    assert_eq!(h.state().dataset.raw.iter().sum::<u64>(), 20);
    // Rows are listed newest first: the last delete button is episode 0's.
    let buttons = h.get_all_by_label("delete").count();
    assert_eq!(buttons, 2);
    let rects: Vec<_> = h.get_all_by_label("delete").map(|n| n.rect()).collect();
    h.get_all_by_label("delete").last().unwrap().click();
    h.step();
    h.step();
    assert_eq!(h.state().dataset.confirm_delete, Some(0), "{rects:?}");
    h.get_by_label("delete #0 (seed 4, 12 frames)?");
    h.get_by_label("yes, delete").click();
    frames(&mut h, 3);
    let app = h.state();
    assert_eq!(app.dataset.episodes.iter().map(|e| (e.index, e.seed, e.frames)).collect::<Vec<_>>(), vec![(0, 5, 8)], "{:?}", app.notices);
    assert_eq!(app.dataset.raw.iter().sum::<u64>(), 8, "the class charts count what is left");
    assert!(app.notices.iter().any(|n| n.text.starts_with("deleted episode 0 (12 frames)")));
    h.get_by_label("raw: 8 frames");
    let dataset = Dataset::open(&dir.join("kt")).unwrap();
    assert_eq!(dataset.episodes.len(), 1);
    // Recording still works into the same dataset, as the next episode.
    h.key_press(Key::C);
    h.step();
    hold(&mut h, Key::ArrowUp, 20);
    h.key_press(Key::Enter);
    h.step();
    wait_for_episodes(&mut h, 2);
    assert_eq!(h.state().dataset.episodes[1].index, 1);
}

#[test]
fn the_layout_holds_at_three_sizes_with_the_world_view_the_largest_and_nothing_cut_off() {
    for (size, mode) in
        [([1280.0, 720.0], Mode::Manual), ([1600.0, 950.0], Mode::Autopilot), ([1920.0, 1080.0], Mode::Manual), ([1280.0, 720.0], Mode::Autopilot)]
    {
        let what = format!("{size:?} {mode:?}");
        let dir = scratch(&format!("window-layout-{}-{}", size[0], mode.name()));
        let mut h = ui::harness(app(&dir, mode, 7), size);
        h.key_press(Key::C);
        frames(&mut h, 150);
        let window = egui::Rect::from_min_size(egui::Pos2::ZERO, size.into());
        let inside = |rect: egui::Rect, name: &str| assert!(window.contains_rect(rect), "{what}: {name} at {rect:?} is cut off by the window");
        let mut labels =
            vec!["Manual", "Autopilot", "Expert", "Review", "stop recording", "help", "speed", "steering", "steps left", "reward", "Episodes", "camera"];
        labels.extend(if mode == Mode::Autopilot {
            vec!["load", "rescan", "model drives (any input takes over)"]
        } else {
            vec!["stream the session", "stronger brakes"]
        });
        for label in labels {
            let nodes: Vec<_> = h.get_all_by_label(label).collect();
            assert!(!nodes.is_empty(), "{what}: no {label}");
            for node in nodes {
                inside(node.rect(), label);
            }
        }
        inside(h.get_by_label_contains("REC").rect(), "REC");
        inside(h.get_by_label_contains("raw: ").rect(), "the raw chart's title");
        inside(h.get_by_label_contains("balanced (").rect(), "the balanced chart's title");
        // Every text field is shown whole, and wide enough to read (long paths have tooltips).
        for field in h.get_all_by_role(egui::accesskit::Role::TextInput) {
            let rect = field.rect();
            if rect.top() < window.bottom() {
                inside(rect, "a text field");
                assert!(rect.width() >= 80.0, "{what}: a text field {} wide", rect.width());
            }
        }
        let app = h.state();
        let (view, obs) = (app.driving.world_view.last_rect, app.driving.obs_rect);
        inside(view, "the world view");
        assert!(view.area() > 2.0 * obs.area(), "{what}: the world view {view:?} is the largest element, not the observation {obs:?}");
        assert!(view.width() >= 0.35 * size[0], "{what}: the world view is {} of the window's {} points wide", view.width(), size[0]);
        assert!(h.query_by_label_contains("some panels are cut").is_none(), "{what}");
    }
    // Below the size the layout is made for, the window says so.
    let dir = scratch("window-layout-small");
    let mut h = ui::harness(app(&dir, Mode::Manual, 7), [1000.0, 640.0]);
    frames(&mut h, 2);
    h.get_by_label_contains("the window is below 1280x720: some panels are cut");
}
