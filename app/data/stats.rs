//! Action-class histograms, before and after the paper's balancing.

use super::codec::{ActionClass, ClassHistogram};

/// The paper balances its data by dropping half of the Accelerate frames (the class a driver
/// uses most); the others are kept whole.
pub const ACCELERATE_KEEP_FRACTION: f64 = 0.5;

pub fn histogram(classes: impl IntoIterator<Item = ActionClass>) -> ClassHistogram {
    let mut h = [0u64; ActionClass::COUNT];
    for class in classes {
        h[class.index()] += 1;
    }
    h
}

/// The histogram after balancing: Accelerate keeps every second frame (rounded up).
pub fn balanced(raw: &ClassHistogram) -> ClassHistogram {
    let mut h = *raw;
    let a = ActionClass::Accelerate.index();
    h[a] = (raw[a] as f64 * ACCELERATE_KEEP_FRACTION).ceil() as u64;
    h
}
