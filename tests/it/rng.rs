use pitlane::sim::rng::{Pcg64, seed_sequence_state};
use serde_json::Value;

fn vectors() -> Value {
    let text = std::fs::read_to_string(crate::reference("pcg64-vectors.json")).expect("vectors file");
    serde_json::from_str(&text).expect("vectors parse")
}

fn u(v: &Value) -> u128 {
    v.as_str().expect("decimal string").parse().expect("integer")
}

#[test]
fn seed_sequence_pcg64_and_random_match_numpy_bit_for_bit() {
    let v = vectors();
    let list = v["vectors"].as_array().expect("vectors list");
    assert!(list.len() >= 9);
    for case in list {
        let seed = case["seed"].as_u64().expect("seed");
        let words: Vec<u64> = case["seedsequence_generate_state_4xu64"].as_array().unwrap().iter().map(|w| u(w) as u64).collect();
        assert_eq!(seed_sequence_state(seed).to_vec(), words, "SeedSequence({seed})");
        let rng = Pcg64::from_seed(seed);
        let st = &case["pcg64_state_after_seeding"];
        assert_eq!(rng.state(), (u(&st["state"]), u(&st["inc"])), "PCG64 state for seed {seed}");
        let mut raw = rng.clone();
        for (k, want) in case["first5_raw_u64"].as_array().unwrap().iter().enumerate() {
            assert_eq!(u128::from(raw.next_u64()), u(want), "raw u64 #{k} of seed {seed}");
        }
        let mut doubles = rng.clone();
        for want in case["first5_random_f64_bits_hex"].as_array().unwrap() {
            let bits = u64::from_str_radix(want.as_str().unwrap().trim_start_matches("0x"), 16).unwrap();
            assert_eq!(doubles.random().to_bits(), bits, "random() of seed {seed}");
        }
    }
}

#[test]
fn checkpoint_draws_match_the_first_track_attempt() {
    let v = vectors();
    for case in v["carracing_checkpoint_draws"].as_array().expect("draws") {
        let seed = case["seed"].as_u64().unwrap();
        let mut rng = Pcg64::from_seed(seed);
        for pair in case["first_attempt_noise_rad_pairs"].as_array().unwrap() {
            let jitter: f64 = pair[0].as_str().unwrap().parse().unwrap();
            let radius: f64 = pair[1].as_str().unwrap().parse().unwrap();
            assert_eq!(rng.uniform(0.0, 2.0 * std::f64::consts::PI * 1.0 / 12.0), jitter, "seed {seed}");
            assert_eq!(rng.uniform(150.0 / 3.0, 150.0), radius, "seed {seed}");
        }
    }
}

#[test]
fn integers_take_half_a_draw_each_as_numpy_s_buffered_32_bit_generator() {
    // numpy 2.2.6: g = Generator(PCG64(SeedSequence(7)));
    // [g.integers(3) for _ in range(9)], g.random(), g.integers(3), g.uniform(0, 210).
    // Two integers share one u64 (low half, then the high half numpy keeps); random() and
    // uniform() take whole u64s and leave a kept half for the next integers().
    let mut rng = Pcg64::from_seed(7);
    let ints: Vec<u32> = (0..9).map(|_| rng.integers(3)).collect();
    assert_eq!(ints, [2, 1, 2, 2, 1, 2, 2, 0, 0]);
    assert_eq!(rng.random(), 0.8735534453962619);
    assert_eq!(rng.integers(3), 0);
    assert_eq!(rng.uniform(0.0, 210.0), 1.1057139587706921);
}
