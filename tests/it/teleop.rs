use pitlane::drive::Control;
use pitlane::drive::assists::{AssistSettings, Assists, RawCommand};
use pitlane::drive::config::Config;
use pitlane::drive::teleop::{GamepadSettings, Gamepads, Key, KeyScript, Keyboard, PadButton, PadInput};

const DT: f64 = 0.02;

fn off() -> AssistSettings {
    let mut a = AssistSettings::default();
    a.brake_boost.enabled = false;
    a.gas_cut.enabled = false;
    a.steering.enabled = false;
    a.throttle.enabled = false;
    a
}

#[test]
fn without_assists_the_raw_command_reaches_the_car() {
    let mut assists = Assists::new(off());
    assert_eq!(assists.apply(RawCommand { steer: -1.0, gas: 1.0, brake: 0.5 }, DT), [-1.0, 1.0, 0.5]);
}

#[test]
fn steering_ramps_at_its_rate_and_returns_at_the_return_rate() {
    let mut settings = off();
    settings.steering.enabled = true;
    settings.steering.rate = 2.5; // 0.05 per step
    settings.steering.return_rate = 5.0; // 0.1 per step
    let mut assists = Assists::new(settings);
    let held = RawCommand { steer: 1.0, ..RawCommand::default() };
    let ramp: Vec<f64> = (0..4).map(|_| assists.apply(held, DT)[0]).collect();
    for (got, want) in ramp.iter().zip([0.05, 0.10, 0.15, 0.20]) {
        assert!((got - want).abs() < 1e-12, "{ramp:?}");
    }
    let released: Vec<f64> = (0..3).map(|_| assists.apply(RawCommand::default(), DT)[0]).collect();
    assert!((released[0] - 0.10).abs() < 1e-12 && released[1].abs() < 1e-12 && released[2] == 0.0, "{released:?}");
}

#[test]
fn throttle_ramps_up_but_drops_at_once() {
    let mut settings = off();
    settings.throttle.enabled = true;
    settings.throttle.rate = 5.0; // 0.1 per step
    let mut assists = Assists::new(settings);
    let gas = RawCommand { gas: 1.0, ..RawCommand::default() };
    let up: Vec<f64> = (0..3).map(|_| assists.apply(gas, DT)[1]).collect();
    assert!((up[2] - 0.3).abs() < 1e-12, "{up:?}");
    assert_eq!(assists.apply(RawCommand::default(), DT)[1], 0.0);
}

#[test]
fn gas_is_cut_while_turning_beyond_the_threshold() {
    let mut settings = off();
    settings.gas_cut.enabled = true;
    settings.gas_cut.steer_threshold = 0.4;
    let mut assists = Assists::new(settings);
    assert_eq!(assists.apply(RawCommand { steer: 0.3, gas: 1.0, brake: 0.0 }, DT), [0.3, 1.0, 0.0]);
    assert_eq!(assists.apply(RawCommand { steer: -0.5, gas: 1.0, brake: 0.0 }, DT), [-0.5, 0.0, 0.0]);
}

#[test]
fn brake_boost_multiplies_and_clamps() {
    let mut settings = off();
    settings.brake_boost.enabled = true;
    settings.brake_boost.gain = 1.25;
    let mut assists = Assists::new(settings);
    assert_eq!(assists.apply(RawCommand { brake: 0.4, ..RawCommand::default() }, DT)[2], 0.5);
    assert_eq!(assists.apply(RawCommand { brake: 1.0, ..RawCommand::default() }, DT)[2], 1.0);
}

#[test]
fn keyboard_holds_keys_and_turns_presses_into_controls() {
    let mut kb = Keyboard::new(2.0);
    kb.key(Key::Left, true);
    kb.key(Key::Up, true);
    assert_eq!(kb.command(), RawCommand { steer: -1.0, gas: 1.0, brake: 0.0 });
    kb.key(Key::Right, true);
    assert_eq!(kb.command().steer, 0.0, "left and right cancel");
    kb.key(Key::Left, false);
    kb.key(Key::Up, false);
    kb.key(Key::Down, true);
    assert_eq!(kb.command(), RawCommand { steer: 1.0, gas: 0.0, brake: 1.0 });
    kb.key(Key::Save, true);
    kb.key(Key::Save, false);
    kb.key(Key::Erase, true);
    kb.key(Key::Pause, true);
    assert_eq!(kb.take_controls(), vec![Control::Save, Control::EraseLast(2.0), Control::TogglePause]);
    assert!(kb.take_controls().is_empty());
}

#[test]
fn key_scripts_parse_and_bad_lines_name_the_line() {
    assert!(KeyScript::parse("# warm up\n0 +up\n50 -up   # release\n50 +LEFT\n60 -a\n").is_ok());
    let err = KeyScript::parse("0 +up\n10 up\n").unwrap_err().to_string();
    assert!(err.contains("line 2"), "{err}");
    let err = KeyScript::parse("x +up").unwrap_err().to_string();
    assert!(err.contains("line 1"), "{err}");
    assert!(KeyScript::parse("3 +jump").unwrap_err().to_string().contains("keys:"));
}

#[test]
fn gamepad_stick_has_a_deadzone_and_triggers_drive() {
    let mut pads = Gamepads::new(GamepadSettings { deadzone: 0.2 }, 3.0);
    pads.input(0, PadInput::Connected);
    pads.input(0, PadInput::StickX(0.15));
    assert_eq!(pads.command(), RawCommand::default(), "inside the deadzone");
    pads.input(0, PadInput::StickX(-0.6));
    assert!((pads.command().steer + 0.5).abs() < 1e-12, "rescaled past the deadzone: {:?}", pads.command());
    pads.input(0, PadInput::Gas(0.7));
    pads.input(0, PadInput::Brake(0.2));
    pads.input(0, PadInput::DpadRight(true));
    assert_eq!(pads.command(), RawCommand { steer: 1.0, gas: 0.7, brake: 0.2 }, "the d-pad overrides the stick");
}

#[test]
fn the_first_active_pad_drives_until_it_idles_or_leaves() {
    let mut pads = Gamepads::new(GamepadSettings::default(), 3.0);
    pads.input(1, PadInput::Connected);
    pads.input(2, PadInput::Connected);
    assert_eq!(pads.connected(), 2);
    pads.input(2, PadInput::Gas(1.0));
    assert_eq!(pads.active(), Some(2));
    pads.input(1, PadInput::StickX(-1.0));
    assert_eq!(pads.active(), Some(2), "pad 2 is still driving");
    assert_eq!(pads.command().gas, 1.0);
    pads.input(2, PadInput::Gas(0.0));
    pads.input(1, PadInput::StickX(-0.9));
    assert_eq!(pads.active(), Some(1), "pad 2 idled, pad 1 takes over");
    pads.input(1, PadInput::Disconnected);
    assert_eq!(pads.active(), None);
    assert_eq!(pads.command(), RawCommand::default());
    assert_eq!(pads.take_controls(), vec![Control::Pause], "pulling the driving pad pauses");
}

#[test]
fn pad_buttons_are_episode_controls() {
    let mut pads = Gamepads::new(GamepadSettings::default(), 4.0);
    for b in [PadButton::South, PadButton::East, PadButton::North, PadButton::West, PadButton::Start, PadButton::Select, PadButton::RightBumper] {
        pads.input(0, PadInput::Button(b));
    }
    assert_eq!(
        pads.take_controls(),
        vec![Control::Save, Control::Discard, Control::ReRecord, Control::EraseLast(4.0), Control::TogglePause, Control::NextMode, Control::ToggleRecording]
    );
    use pitlane::drive::teleop::pressed_button;
    assert_eq!(pressed_button(gilrs::Button::RightTrigger), Some(PadInput::Button(PadButton::RightBumper)), "RB is gilrs' RightTrigger");
    assert_eq!(pressed_button(gilrs::Button::RightTrigger2), None, "RT is gas, an axis");
}

#[test]
fn config_files_override_defaults_and_reject_unknown_keys() {
    let config = Config::parse("[assists.gas_cut]\nsteer_threshold = 0.25\n[gamepad]\ndeadzone = 0.3\n").unwrap();
    assert_eq!(config.assists.gas_cut.steer_threshold, 0.25);
    assert!(config.assists.gas_cut.enabled, "unset keys keep their defaults");
    assert_eq!(config.gamepad.deadzone, 0.3);
    assert_eq!(config.assists.steering, AssistSettings::default().steering);
    let err = Config::parse("[assists.gas_cut]\nthreshold = 0.25\n").unwrap_err().to_string();
    assert!(err.contains("threshold"), "{err}");
    assert_eq!(Config::parse("").unwrap(), Config::default());
}
