use super::*;
use proptest::prelude::*;
use std::path::PathBuf;

fn repo_config() -> ConfigDir {
    ConfigDir(PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config"
    )))
}

#[test]
fn every_shipped_scenario_loads() {
    let dir = repo_config();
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
    let crate::scenario::UserParams::Strokes(u) = &rc.scenario.user else {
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
    let crate::scenario::UserParams::Csv { profile, .. } = &s.scenario.user else {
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

/// A person's parameters are checked by key like everything else.
#[test]
fn a_person_beyond_a_persons_strength_is_refused_by_key() {
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("person.toml");
    let with = |strength: f64| {
        std::fs::write(
            &scen,
            format!(
                "name = \"p\"\ndescription = \"d\"\nduration_s = 5.0\nseed = 1\nmodes = [\"none\"]\n\
                 [road]\npoints = [[0.0, 0.0]]\n[user]\nkind = \"propulsion\"\ncadence_hz = 1.0\n\
                 contact_fraction = 0.4\ntarget_speed_mps = 1.0\nstrength_nm = {strength:?}\n"
            ),
        )
        .unwrap();
        load_scenario(&repo_config(), scen.to_str().unwrap())
    };
    let ok = with(40.0).unwrap();
    let crate::scenario::UserParams::Propulsion(u) = &ok.scenario.user else {
        panic!("a propulsion user expected")
    };
    assert_eq!(u.comfort_effort, 0.5, "the documented default");
    let e = with(150.0).unwrap_err().to_string();
    assert!(e.contains("user.strength_nm") && e.contains("150"), "{e}");
}

/// The SmartWheel recording the real-push scenarios push with.
fn smartwheel_sample() -> &'static str {
    static TEXT: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TEXT.get_or_init(|| {
        std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../data/pushrim/kineticstoolkit/sample_swl_overground_propulsion_withrubber.csv"
        ))
        .unwrap()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]

    /// Issue 35: any bytes are a torque profile or an error naming the row.
    #[test]
    fn arbitrary_profiles_never_panic(text in "[0-9.,eE+\\-\n a-z]{0,300}") {
        if let Ok(p) = parse_profile(text.as_bytes()) {
            prop_assert!(p.time_s.windows(2).all(|w| w[0] < w[1]));
            prop_assert!(p.time_s.len() <= text.len());
        }
    }

    /// Any text is a SmartWheel recording or an error; the shipped one with
    /// a line mangled too.
    #[test]
    fn arbitrary_smartwheel_files_never_panic(text in "\\PC{0,300}", line in 0usize..20_000, junk in "[ -~]{0,12}") {
        let _ = crate::pushrim::Recording::parse_smartwheel(&text);
        let shipped = smartwheel_sample();
        let mut lines: Vec<&str> = shipped.lines().take(300).collect();
        let i = line % lines.len();
        lines[i] = &junk;
        let _ = crate::pushrim::Recording::parse_smartwheel(&lines.join("\n"));
    }

    /// A shipped scenario with one line cut and mangled: a scenario or an
    /// error, never a panic.
    #[test]
    fn a_mangled_scenario_never_panics(which in 0usize..64, line in 0usize..200, cut in 0usize..40, junk in "[ -~]{0,14}") {
        let names = repo_config().scenario_names();
        let name = &names[which % names.len()];
        let text = std::fs::read_to_string(repo_config().scenario_file(name)).unwrap();
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let i = line % lines.len();
        let keep = lines[i].len().min(cut);
        lines[i] = format!("{}{}", &lines[i][..keep], junk);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.toml");
        std::fs::write(&p, lines.join("\n")).unwrap();
        let _ = load_scenario(&repo_config(), p.to_str().unwrap());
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
}
