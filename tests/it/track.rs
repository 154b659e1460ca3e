use pitlane::cli::track_report;

fn round6(v: f64) -> f64 {
    format!("{v:.5e}").parse().unwrap()
}

#[test]
fn tracks_tiles_kerbs_and_colours_equal_gymnasium_for_every_reference_seed() {
    for file in ["reference-dev.json", "reference-dev-retries.json"] {
        let reference = crate::reference_file(file);
        for s in &reference.seeds {
            let mine = track_report(s.seed, false);
            assert_eq!(mine.n_tiles, s.n_tiles, "seed {}", s.seed);
            assert_eq!(mine.failed_attempts, s.failed_attempts, "retries of seed {}", s.seed);
            assert_eq!(mine.n_border_polys, s.n_border_polys, "kerbs of seed {}", s.seed);
            assert_eq!(mine.car_create, s.car_create, "car pose of seed {}", s.seed);
            for (i, (a, b)) in mine.track.iter().zip(&s.track).enumerate() {
                for k in 0..4 {
                    assert_eq!(a[k].to_bits(), b[k].to_bits(), "seed {} point {i} field {k}", s.seed);
                }
            }
            assert_eq!(mine.road_poly_xy.len(), s.road_poly_xy.len());
            for (i, (a, b)) in mine.road_poly_xy.iter().zip(&s.road_poly_xy).enumerate() {
                assert_eq!(a.map(round6), *b, "seed {} polygon {i}", s.seed);
            }
            for (i, (a, b)) in mine.road_poly_rgb.iter().zip(&s.road_poly_rgb).enumerate() {
                assert_eq!(a.map(round6), *b, "seed {} colour {i}", s.seed);
            }
        }
    }
}

#[test]
fn retried_seeds_report_their_failed_attempts() {
    // Fact sheet §4.3: seeds 36, 100 and 105 need one retry; 1010 and 1013 two.
    for (seed, retries) in [(36, 1), (100, 1), (105, 1), (1010, 2), (1013, 2), (0, 0)] {
        assert_eq!(track_report(seed, false).failed_attempts, retries, "seed {seed}");
    }
}

#[test]
fn domain_randomize_draws_colours_first_and_shifts_the_track() {
    let plain = track_report(3, false);
    let random = track_report(3, true);
    assert_ne!(plain.track, random.track, "the 7 colour draws come before the track draws");
    let road = random.road_poly_rgb[0];
    assert!(road.iter().all(|c| (0.0..210.0).contains(c)), "road colour {road:?}");
    assert_ne!(road, plain.road_poly_rgb[0]);
}
