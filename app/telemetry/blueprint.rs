//! The viewer layout every Pitlane recording carries: the observation and the world on the
//! left; sensors, actions and rewards over time in the middle; the dataset's balance, the
//! policy's probabilities and the episode events on the right.

use super::paths;
use re_sdk::blueprint::{BarChartView, Blueprint, Horizontal, Spatial2DView, Tabs, TextLogView, TimeSeriesView, Vertical};

/// `policy`: a policy drives, so its probabilities are the tab shown first (else the balance).
pub fn blueprint(policy: bool) -> Blueprint {
    let left =
        Vertical::new([Spatial2DView::new("observation").with_origin(paths::CAMERA_OBS).into(), Spatial2DView::new("world").with_origin("world").into()])
            .with_row_shares([1.0, 1.4]);
    let middle = Vertical::new([
        TimeSeriesView::new("sensors").with_origin(paths::SENSORS).into(),
        TimeSeriesView::new("action").with_origin(paths::ACTION).into(),
        TimeSeriesView::new("reward").with_origin(paths::REWARD).into(),
    ]);
    let right = Vertical::new([
        Tabs::new({
            let mut tabs = vec![
                BarChartView::new("balance: raw").with_origin(paths::BALANCE_RAW).into(),
                BarChartView::new("balance: balanced").with_origin(paths::BALANCE_BALANCED).into(),
            ];
            let probs = BarChartView::new("policy").with_origin(paths::POLICY_PROBS).into();
            if policy {
                tabs.insert(0, probs)
            } else {
                tabs.push(probs)
            }
            tabs
        })
        .into(),
        TextLogView::new("events").with_origin(paths::EVENTS).into(),
    ]);
    Blueprint::new(Horizontal::new([left.into(), middle.into(), right.into()]).with_column_shares([1.2, 1.2, 0.8]))
}
