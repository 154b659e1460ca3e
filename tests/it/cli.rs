use crate::pitlane;

fn stdout_json(args: &[&str]) -> serde_json::Value {
    let out = pitlane(args);
    assert!(out.status.success(), "pitlane {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

#[test]
fn track_json_has_the_reference_keys_and_values() {
    let mine = stdout_json(&["track", "--seed", "105", "--json"]);
    let text = std::fs::read_to_string(crate::reference("reference-dev-retries.json")).unwrap();
    let reference: serde_json::Value = serde_json::from_str(&text).unwrap();
    let seed = reference["seeds"].as_array().unwrap().iter().find(|s| s["seed"] == 105).unwrap();
    for key in ["seed", "n_tiles", "failed_attempts", "track", "n_border_polys", "car_create"] {
        assert_eq!(mine[key], seed[key], "{key}");
    }
    assert_eq!(mine["road_poly_xy"].as_array().unwrap().len(), seed["road_poly_xy"].as_array().unwrap().len());
}

#[test]
fn rollout_json_reports_steps_and_observation_digests() {
    let r = stdout_json(&["rollout", "--seed", "0", "--actions", "[[60,[0,1,0]]]", "--json"]);
    assert_eq!(r["n_steps"], 60);
    for col in ["x", "y", "angle", "vx", "vy", "angvel", "omega", "joint", "reward", "terminated", "truncated", "tiles_visited"] {
        assert_eq!(r["steps"][col].as_array().map(Vec::len), Some(60), "{col}");
    }
    // Exact rendering by default: the reference's digest of seed 0 after 60 steps of full gas.
    assert_eq!(r["obs"]["60"]["sha256"], "48f434e7e05b30164fffada6b11f3e13bf3782f4e32d257193c71391727865dd");
    assert_eq!(r["obs"]["0"]["sha256"], "6abc2c45e7ef8c797c9d7e3e887e649d8a39e540a51e231817eac40975b37feb");
}

#[test]
fn parity_prints_a_table_and_a_summary() {
    let path = crate::reference("reference-dev-retries.json");
    let out = pitlane(&["parity", "--reference", path.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("tracks and polygons exact: 3/3"), "{text}");
    assert!(text.contains("observations byte-identical:"));
    assert_eq!(text.lines().filter(|l| l.contains("offtrack_half_gas400")).count(), 3);
}

#[test]
fn render_writes_a_png_of_the_requested_size() {
    let dir = std::env::temp_dir().join(format!("pitlane-render-{}", std::process::id()));
    let out = dir.join("frame.png");
    let o = pitlane(&[
        "render",
        "--seed",
        "1",
        "--actions",
        "[[30,[0,1,0]]]",
        "--steps",
        "30",
        "--out",
        out.to_str().unwrap(),
        "--render",
        "fast",
        "--size",
        "320x240",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(image::open(&out).unwrap().to_rgb8().dimensions(), (320, 240));
    let o = pitlane(&["render", "--seed", "1", "--out", out.to_str().unwrap()]);
    assert!(o.status.success());
    assert_eq!(image::open(&out).unwrap().to_rgb8().dimensions(), (96, 96));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_arguments_fail_with_a_message_that_says_what_to_do() {
    let o = pitlane(&["rollout", "--seed", "0", "--actions", "[[10, [0, 1]]"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("[repeat, [steer, gas, brake]]"), "{err}");
    let o = pitlane(&["render", "--seed", "0", "--out", "/tmp/x.png", "--size", "big"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("WIDTHxHEIGHT"));
    let o = pitlane(&["render", "--seed", "0", "--out", "/tmp/x.png", "--size", "300x200", "--render", "exact"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--render fast"));
    let o = pitlane(&["parity", "--reference", "/nonexistent/ref.json"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read the reference file"));
}

#[test]
fn bench_env_json_reports_throughput() {
    let b = stdout_json(&["bench", "env", "--steps", "300", "--resets", "3", "--json"]);
    assert!(b["steps_per_s"].as_f64().unwrap() > 0.0);
    assert!(b["reset_ms_median"].as_f64().unwrap() > 0.0);
    assert_eq!(b["render"], "fast");
    // The vector path says which of smoothscale's paths this CPU runs.
    let paths: Vec<&str> = pitlane::render::smoothscale::Isa::available().iter().map(|i| i.name()).collect();
    assert_eq!(b["simd"].as_str(), paths.last().copied());
}
