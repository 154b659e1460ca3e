//! How the library's enums are spelled on the command line. The layers below `cli` know nothing
//! of clap: their enums get their flag values here.

use clap::ValueEnum;
use clap::builder::PossibleValue;
use clap::builder::TypedValueParser;

/// `impl ValueEnum` for an enum of a lower layer: each variant, its flag value and its help.
macro_rules! flag_values {
    ($ty:ty { $($variant:path => $name:literal: $help:literal,)* }) => {
        impl ValueEnum for $ty {
            fn value_variants<'a>() -> &'a [Self] {
                &[$($variant),*]
            }

            fn to_possible_value(&self) -> Option<PossibleValue> {
                Some(match self {
                    $($variant => PossibleValue::new($name).help($help),)*
                })
            }
        }
    };
}

/// `--render`: the world crate's [`ObsMode`](crate::render::ObsMode) (a foreign type here, so a
/// parser rather than `ValueEnum`).
pub fn obs_mode() -> impl TypedValueParser<Value = crate::render::ObsMode> {
    use crate::render::ObsMode;
    let help = |mode| match mode {
        ObsMode::Exact => "Gymnasium's 1000x800 pygame pipeline, byte for byte",
        ObsMode::Fast => "drawn straight at 96x96 with anti-aliasing (≈ the reference, much faster)",
        ObsMode::Off => "no observation (all black): physics and rewards only",
    };
    clap::builder::PossibleValuesParser::new(ObsMode::ALL.map(|m| PossibleValue::new(m.name()).help(help(m))))
        // The parser above only lets the modes' own names through.
        .map(|name| ObsMode::from_name(&name).unwrap_or_default())
}

flag_values!(crate::ui::Mode {
    crate::ui::Mode::Manual => "manual": "a person drives (keyboard, gamepad) through the assists",
    crate::ui::Mode::Autopilot => "autopilot": "the trained policy drives; any input of the person takes over",
    crate::ui::Mode::Expert => "expert": "the scripted, track-reading expert drives",
    crate::ui::Mode::Review => "review": "a recorded episode, frame by frame",
});

flag_values!(crate::drive::autopilot::Split {
    crate::drive::autopilot::Split::Full => "full": "the policy drives; any input of the person takes over",
    crate::drive::autopilot::Split::SteerOnly => "steer-only": "the policy steers, the person controls gas and brake",
});

flag_values!(crate::learn::nets::Arch {
    crate::learn::nets::Arch::Mynet => "mynet": "the paper's MyNet (Table 2)",
    crate::learn::nets::Arch::Alexnet => "alexnet": "AlexNet for 96x96 inputs",
    crate::learn::nets::Arch::Vgg16 => "vgg16": "VGG16 for 96x96 inputs",
});

flag_values!(crate::learn::nets::InputMode {
    crate::learn::nets::InputMode::Rgb => "rgb": "the observation's three channels",
    crate::learn::nets::InputMode::Gray => "gray": "ITU-R 601 luma",
});
