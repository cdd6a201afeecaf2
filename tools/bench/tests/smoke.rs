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
    // 2 transports x 2 wake-ups x 2 payloads, and the semaphore-woken
    // iceoryx2 (64 B, event).
    assert_eq!(cases.len(), 9);
    assert!(cases.iter().any(|c| c["transport"] == "Iceoryx2Semaphore"));
    for c in cases {
        let p50 = c["one_way_us"]["p50"].as_f64().unwrap();
        let max = c["one_way_us"]["max"].as_f64().unwrap();
        assert!(p50 > 0.0 && p50 <= max, "{c}");
    }
}

/// The chain benchmark's smoke mode: one short real-time run per variant
/// (iceoryx2 time-triggered and event-woken, the Unix-socket baseline),
/// every hop, the end-to-end latency and each service's cost measured, one
/// lockstep speed run per variant, and the report, JSON and CDF plot
/// written (timing is not judged here: the machine running the tests is busy).
#[test]
fn chain_smoke_measures_every_variant_hop_by_hop() {
    let d = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_chair-bench"))
        .args([
            "chain",
            "--rates",
            "100",
            "--duration-s",
            "2",
            "--warmup-s",
            "0.5",
            "--repeats",
            "1",
            "--pingpong-iterations",
            "200",
            "--lockstep-scenario",
            "paper-estimation",
            "--lockstep-repeats",
            "1",
            "--out",
        ])
        .arg(d.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("chain.json")).unwrap())
            .unwrap();
    let cases = v["cases"].as_array().unwrap();
    let variants: Vec<(&str, &str)> = cases
        .iter()
        .map(|c| {
            (
                c["transport"].as_str().unwrap(),
                c["wait"].as_str().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        variants,
        [
            ("iceoryx2", "time-triggered"),
            ("iceoryx2", "event"),
            ("unix", "event")
        ]
    );
    let lockstep = v["lockstep"].as_array().unwrap();
    assert_eq!(lockstep.len(), 3);
    for l in lockstep {
        // paper-estimation is 15 s: any process set runs it faster than that.
        assert!(l["median"].as_f64().unwrap() > 1.0, "{l}");
        assert!(l["ticks"].as_u64().unwrap() >= 1400, "{l}");
    }
    for c in cases {
        // 1.5 s at 100 Hz after the warm-up.
        assert!(c["ticks"].as_u64().unwrap() >= 140, "{c}");
        let e2e = &c["end_to_end_us"];
        assert!(e2e["count"].as_u64().unwrap() >= 140, "{c}");
        assert!(e2e["p50"].as_f64().unwrap() > 0.0, "{c}");
        let hops = c["hops_us"].as_object().unwrap();
        assert_eq!(hops.len(), 10);
        let sum_p50: f64 = hops.values().map(|h| h["p50"].as_f64().unwrap()).sum();
        assert!(sum_p50 > 0.0, "{c}");
        for s in ["io", "plant", "estimator", "controller"] {
            let p = &c["proc"][s][0];
            assert!(p["rss_kib"].as_u64().unwrap() > 0, "{s}: {c}");
            assert!(p["wall_s"].as_f64().unwrap() > 1.0, "{s}: {c}");
        }
    }
    let md = std::fs::read_to_string(d.path().join("chain.md")).unwrap();
    assert!(md.contains("Ratio to the Unix-socket chain"), "{md}");
    assert!(md.contains("Lockstep process set"), "{md}");
    let png = std::fs::metadata(d.path().join("chain-cdf.png")).unwrap();
    assert!(png.len() > 10_000, "a plot, not an empty picture");
}

/// The timer probe: every period measured, lateness never negative.
#[test]
fn timers_reports_the_lateness_of_each_period() {
    let o = Command::new(env!("CARGO_BIN_EXE_chair-bench"))
        .args(["timers", "--periods-us", "1000,2000", "--count", "50"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for p in ["| 1000 us |", "| 2000 us |"] {
        let row = out.lines().find(|l| l.starts_with(p)).expect(p);
        let p50: f64 = row.split('|').nth(2).unwrap().trim().parse().unwrap();
        assert!(p50 >= 0.0, "{row}");
    }
}
