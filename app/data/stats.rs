//! Action-class histograms, before and after the paper's balancing.

use super::codec::{ActionClass, ClassHistogram};

/// The paper balances its data by dropping half of the Accelerate frames (the class a driver
/// uses most); the others are kept whole.
pub const PAPER_ACCELERATE_DROP: f64 = 0.5;

pub fn histogram(classes: impl IntoIterator<Item = ActionClass>) -> ClassHistogram {
    let mut h = [0u64; ActionClass::COUNT];
    for class in classes {
        h[class.index()] += 1;
    }
    h
}

/// The histogram after dropping `floor(n · accelerate_drop)` of the n Accelerate frames (what
/// `data::pipeline` drops).
pub fn balanced(raw: &ClassHistogram, accelerate_drop: f64) -> ClassHistogram {
    let mut h = *raw;
    let a = ActionClass::Accelerate.index();
    h[a] = raw[a] - (raw[a] as f64 * accelerate_drop).floor() as u64;
    h
}
