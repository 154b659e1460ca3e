use pitlane::data::codec::ActionClass;

#[test]
fn every_class_round_trips_through_its_action() {
    for class in ActionClass::ALL {
        assert_eq!(ActionClass::of(class.action()), class, "{class}");
        assert_eq!(ActionClass::from_index(class.index() as i64), Some(class));
    }
    assert_eq!(ActionClass::from_index(7), None);
    assert_eq!(ActionClass::from_index(-1), None);
}

#[test]
fn continuous_actions_get_the_documented_classes() {
    let cases = [
        ([-0.5, 0.0, 0.0], ActionClass::Left),
        ([-0.5, 1.0, 0.0], ActionClass::Left), // gas in a turn is cut, the class is a turn
        ([-1.0, 0.0, 0.5], ActionClass::LeftBrake),
        ([0.3, 0.0, 0.0], ActionClass::Right),
        ([1.0, 0.0, 0.8], ActionClass::RightBrake),
        ([0.05, 0.0, 0.0], ActionClass::Keep), // inside the 0.1 steering threshold
        ([0.0, 0.05, 0.05], ActionClass::Keep),
        ([0.0, 0.5, 0.0], ActionClass::Accelerate),
        ([0.0, 1.0, 0.9], ActionClass::Brake), // braking wins over gas
        ([0.1, 0.0, 0.1], ActionClass::Keep),  // thresholds are exclusive
        ([-0.11, 0.0, 0.11], ActionClass::LeftBrake),
    ];
    for (action, class) in cases {
        assert_eq!(ActionClass::of(action), class, "{action:?}");
    }
}

#[test]
fn class_actions_are_the_table_of_the_paper() {
    assert_eq!(ActionClass::Left.action(), [-1.0, 0.0, 0.0]);
    assert_eq!(ActionClass::RightBrake.action(), [1.0, 0.0, 0.8]);
    assert_eq!(ActionClass::Accelerate.action(), [0.0, 1.0, 0.0]);
    assert_eq!(ActionClass::Keep.action(), [0.0, 0.0, 0.0]);
    // Turns carry no gas: the gas cut.
    for class in [ActionClass::Left, ActionClass::LeftBrake, ActionClass::Right, ActionClass::RightBrake] {
        assert_eq!(class.action()[1], 0.0);
    }
}

#[test]
fn mirroring_swaps_left_and_right_and_commutes_with_the_codec() {
    for class in ActionClass::ALL {
        let [s, g, b] = class.action();
        assert_eq!(ActionClass::of([-s, g, b]), class.mirrored());
        assert_eq!(class.mirrored().mirrored(), class);
    }
}
