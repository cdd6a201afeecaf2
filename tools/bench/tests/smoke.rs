//! The benchmark's smoke mode: a few hundred round trips per case, every case
//! measured and reported (the full run is not part of the test suite).

use std::process::Command;

#[test]
fn pingpong_smoke_measures_every_case() {
    let d = tempfile::tempdir().unwrap();
    let json = d.path().join("pingpong.json");
    let o = Command::new(env!("CARGO_BIN_EXE_chair-bench"))
        .args(["pingpong", "--iterations", "300", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let cases = v.as_array().unwrap();
    assert_eq!(cases.len(), 8, "2 transports x 2 wake-ups x 2 payloads");
    for c in cases {
        let p50 = c["one_way_us"]["p50"].as_f64().unwrap();
        let max = c["one_way_us"]["max"].as_f64().unwrap();
        assert!(p50 > 0.0 && p50 <= max, "{c}");
    }
}
