use super::*;
use proptest::prelude::*;
use std::path::PathBuf;

fn repo_config() -> ConfigDir {
    ConfigDir(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config"
    )))
}

fn shipped_text() -> String {
    std::fs::read_to_string(repo_config().chair_file()).unwrap()
}

fn load_with(overrides: &[&str]) -> Result<ChairConfig, ConfigError> {
    let o: Vec<Override> = overrides.iter().map(|s| s.parse().unwrap()).collect();
    chair_from_str(Path::new("chair.toml"), &shipped_text(), &o)
}

fn err_text(overrides: &[&str]) -> String {
    load_with(overrides).unwrap_err().to_string()
}

#[test]
fn the_shipped_config_and_every_scenario_load() {
    let dir = repo_config();
    let cfg = load_chair(&dir.chair_file(), &[]).unwrap();
    assert_eq!(cfg.chair.mass_kg, 90.0);
    assert_eq!(cfg.control.k_p, 100.0);
    assert_eq!(cfg.control.k_d, 20.0);
    let names = dir.scenario_names();
    for required in [
        "paper-estimation",
        "paper-adaptive",
        "hands-free-hold",
        "uphill-effort",
        "downhill",
        "turn-on-slope",
    ] {
        assert!(
            names.iter().any(|n| n == required),
            "missing scenario {required}"
        );
    }
    for name in names {
        load_run(&dir, &name, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn overrides_change_values_and_are_validated_the_same_way() {
    let cfg = load_with(&[
        "control.k_p=120",
        "estimator.mode=raw",
        "control.gamma=[1.0, 2.0, 3.0]",
    ])
    .unwrap();
    assert_eq!(cfg.control.k_p, 120.0);
    assert_eq!(cfg.estimator.mode, model::params::EstimatorMode::Raw);
    assert_eq!(cfg.control.gamma, [1.0, 2.0, 3.0]);
    let e = err_text(&["chair.mass_kg=-3"]);
    assert!(e.contains("chair.mass_kg") && e.contains("-3"), "{e}");
}

#[test]
fn two_sensor_mode_with_two_identical_inclinometers_is_refused_as_singular() {
    let e = err_text(&["estimator.mode=two-sensor"]);
    assert!(e.contains("estimator.mode"), "{e}");
    assert!(e.contains("singular"), "{e}");
    assert!(e.contains("UV-1W"), "{e}");
}

#[test]
fn two_sensor_mode_with_the_sensors_swapped_is_refused_as_unstable() {
    let dir = repo_config();
    let rc = load_run(&dir, "paper-estimation-two-sensor", &[]).unwrap();
    assert_eq!(rc.chair.estimator.mode.name(), "two-sensor");
    let swapped = [
        "sensors.incl2.g_theta.num=[20.0]",
        "sensors.incl2.g_theta.den=[1.0, 20.0]",
        "sensors.incl2.g_accel.num=[0.36697]",
        "sensors.incl2.g_accel.den=[1.0, 8.4, 36.0]",
        "sensors.incl1.g_theta.num=[13.2]",
        "sensors.incl1.g_theta.den=[1.0, 13.2]",
        "sensors.incl1.g_accel.num=[14.678899]",
        "sensors.incl1.g_accel.den=[1.0, 16.8, 144.0]",
    ];
    let o: Vec<Override> = swapped.iter().map(|s| s.parse().unwrap()).collect();
    let e = load_run(&dir, "paper-estimation-two-sensor", &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("swap"), "{e}");
}

#[test]
fn an_unknown_key_is_named_with_the_keys_that_exist() {
    let e = err_text(&["control.kp=1"]);
    assert!(e.contains("unknown key `control.kp`"), "{e}");
    assert!(e.contains("k_p"), "{e}");
    let text = shipped_text().replace("[control]\n", "[control]\nsurprise = 1\n");
    let e = chair_from_str(Path::new("chair.toml"), &text, &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("control") && e.contains("surprise"), "{e}");
}

#[test]
fn a_wrongly_typed_value_names_its_key() {
    let e = err_text(&["control.k_p=\"fast\""]);
    assert!(e.contains("control.k_p"), "{e}");
    let e = err_text(&["estimator.mode=sideways"]);
    assert!(
        e.contains("estimator.mode") && e.contains("sideways"),
        "{e}"
    );
}

#[test]
fn non_finite_numbers_are_refused() {
    let e = err_text(&["chair.viscous_nspm=nan"]);
    assert!(
        e.contains("chair.viscous_nspm") && e.contains("finite"),
        "{e}"
    );
    let e = err_text(&["control.gamma=[1.0, inf, 1.0]"]);
    assert!(e.contains("control.gamma[1]"), "{e}");
}

#[test]
fn an_unstable_sensor_model_is_refused() {
    let e = err_text(&["sensors.incl1.g_theta.den=[1.0, -13.2]"]);
    assert!(
        e.contains("sensors.incl1.g_theta") && e.contains("right half-plane"),
        "{e}"
    );
}

#[test]
fn malformed_overrides_say_what_is_wrong() {
    for bad in [
        "k_p",
        "=3",
        "control..k_p=1",
        "control.k_p=",
        "control.k_p=[1,",
    ] {
        let e = bad.parse::<Override>().unwrap_err().to_string();
        assert!(e.contains("bad override"), "{bad}: {e}");
    }
    let e = err_text(&["control=3"]);
    assert!(e.contains("is a table"), "{e}");
}

#[test]
fn a_missing_or_truncated_file_gives_a_clear_error() {
    let e = load_chair(Path::new("/nonexistent/chair.toml"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("cannot read /nonexistent/chair.toml"), "{e}");
    let text = shipped_text();
    let truncated = &text[..text.len() / 2];
    let e = chair_from_str(Path::new("chair.toml"), truncated, &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("chair.toml"), "{e}");
    let e = chair_from_str(Path::new("chair.toml"), "rate_hz = [", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("not valid TOML"), "{e}");
}

#[test]
fn an_unknown_scenario_lists_the_available_ones() {
    let e = load_scenario(&repo_config(), "moon-landing")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("moon-landing") && e.contains("paper-estimation"),
        "{e}"
    );
}

#[test]
fn scenario_overrides_reach_the_scenario() {
    let o: Vec<Override> = ["scenario.seed=99", "scenario.user.target_speed_mps=0.4"]
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
    let rc = load_run(&repo_config(), "paper-estimation", &o).unwrap();
    assert_eq!(rc.scenario.seed, 99);
    let model::scenario::UserParams::Strokes(u) = &rc.scenario.user else {
        panic!("strokes expected")
    };
    assert_eq!(u.target_speed_mps, 0.4);
    let bad: Vec<Override> = vec!["scenario.duration_s=-1".parse().unwrap()];
    let e = load_run(&repo_config(), "paper-estimation", &bad)
        .unwrap_err()
        .to_string();
    assert!(e.contains("duration_s"), "{e}");
}

#[test]
fn a_rig_out_of_range_is_refused_by_name() {
    for (set, key) in [
        ("scenario.rig.amplitude=45", "rig.amplitude"),
        ("scenario.rig.order=20", "rig.order"),
        ("scenario.rig.hold=0", "rig.hold"),
        ("scenario.rig.start_s=100", "rig.start_s"),
    ] {
        let o: Vec<Override> = vec![set.parse().unwrap()];
        let e = load_run(&repo_config(), "sysid-rotary", &o)
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "{set}: {e}");
    }
}

#[test]
fn a_torque_profile_is_loaded_and_checked() {
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("s.toml");
    std::fs::write(
        &scen,
        "name = \"p\"\ndescription = \"d\"\nduration_s = 2.0\nseed = 1\nmodes = [\"adaptive\"]\n\
         [road]\npoints = [[0.0, 0.0]]\n[user]\nkind = \"csv\"\npath = \"push.csv\"\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("push.csv"),
        "time_s,left_nm,right_nm\n0,0,0\n1,10,12\n",
    )
    .unwrap();
    let s = load_scenario(&repo_config(), scen.to_str().unwrap()).unwrap();
    let model::scenario::UserParams::Csv { profile, .. } = &s.scenario.user else {
        panic!("csv user expected")
    };
    assert_eq!(profile.right_nm, vec![0.0, 12.0]);
    std::fs::write(
        dir.path().join("push.csv"),
        "time_s,left_nm,right_nm\n1,0,0\n0,1,1\n",
    )
    .unwrap();
    let e = load_scenario(&repo_config(), scen.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.contains("time must increase"), "{e}");
}

/// A scenario's faults are checked like everything else: the fault and the
/// reason are named.
#[test]
fn a_fault_that_cannot_happen_is_refused_with_its_reason() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo_config().scenario_file("matrix-level-push")).unwrap();
    let with = |fault: &str| {
        let p = dir.path().join("s.toml");
        std::fs::write(&p, format!("{base}\n[[faults]]\n{fault}\n")).unwrap();
        load_scenario(&repo_config(), p.to_str().unwrap())
    };
    let e = with("at_s = 1.0\ntarget = \"controller\"\nkind = \"sensor-bias\"\nduration_s = 1.0")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("faults[0]") && e.contains("does not apply to controller"),
        "{e}"
    );
    let e = with("at_s = 99.0\ntarget = \"io\"\nkind = \"kill\"")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("faults[0].at_s") && e.contains("not within the run"),
        "{e}"
    );
    let e = with("at_s = 1.0\ntarget = \"io\"\nkind = \"explode\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("explode"), "{e}");
    let ok = with("at_s = 1.0\ntarget = \"incl1\"\nkind = \"incl-disconnect\"\nduration_s = 0.5")
        .unwrap();
    assert_eq!(ok.scenario.faults.len(), 1);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]

    /// Any text, however broken, gives a result or an error, never a panic.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,400}") {
        let _ = chair_from_str(Path::new("fuzz.toml"), &text, &[]);
    }

    /// The shipped file with one line cut, doubled or mangled: an error or a config, never a panic.
    #[test]
    fn mutated_config_never_panics(line in 0usize..200, cut in 0usize..40, junk in "[ -~]{0,12}") {
        let text = shipped_text();
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        if !lines.is_empty() {
            let i = line % lines.len();
            let keep = lines[i].len().min(cut);
            lines[i] = format!("{}{}", &lines[i][..keep], junk);
        }
        let _ = chair_from_str(Path::new("fuzz.toml"), &lines.join("\n"), &[]);
    }

    /// Any fault table, however wrong: a scenario or an error, never a panic.
    #[test]
    fn arbitrary_faults_never_panic(
        at in any::<f64>(), duration in any::<f64>(), magnitude in any::<f64>(),
        target in "[a-z0-9-]{0,14}", kind in "[a-z-]{0,16}",
    ) {
        let base = std::fs::read_to_string(repo_config().scenario_file("matrix-level-push")).unwrap();
        let f = |v: f64| if v.is_finite() { format!("{v:?}") } else { "1.0".into() };
        let text = format!(
            "{base}\n[[faults]]\nat_s = {}\ntarget = {target:?}\nkind = {kind:?}\nduration_s = {}\nmagnitude = {}\n",
            f(at), f(duration), f(magnitude)
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, text).unwrap();
        let _ = load_scenario(&repo_config(), p.to_str().unwrap());
    }

    /// Any override text parses or is refused, and applying it never panics.
    #[test]
    fn arbitrary_overrides_never_panic(text in "[a-z_.\\[\\]0-9=\" -]{0,40}") {
        if let Ok(o) = text.parse::<Override>() {
            let _ = chair_from_str(Path::new("chair.toml"), &shipped_text(), &[o]);
        }
    }
}
