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
fn the_shipped_config_loads_with_the_papers_values() {
    let dir = repo_config();
    let cfg = load_chair(&dir.chair_file(), &[]).unwrap();
    assert_eq!(cfg.chair.mass_kg, 90.0);
    assert_eq!(cfg.control.k_p, 100.0);
    assert_eq!(cfg.control.k_d, 20.0);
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
    assert_eq!(cfg.estimator.mode, onboard::params::EstimatorMode::Raw);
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
    // A scenario's `[set]` comes first, the command line's overrides after it.
    let with_set = |extra: &[Override]| {
        let file = read_scenario(&dir, "paper-estimation-two-sensor")?;
        let all: Vec<Override> = file.chair_overrides.iter().chain(extra).cloned().collect();
        load_chair(&dir.chair_file(), &all)
    };
    let chair = with_set(&[]).unwrap();
    assert_eq!(chair.estimator.mode.name(), "two-sensor");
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
    let e = with_set(&o).unwrap_err().to_string();
    assert!(e.contains("swap"), "{e}");
}

#[test]
fn an_unknown_key_is_named_with_the_keys_that_exist() {
    // Issue 35, item 8: an override's key is not "in" the file it misses from.
    let e = err_text(&["control.kp=1"]);
    assert!(
        e.contains("cannot set `control.kp`: ") && e.contains("has no such key"),
        "{e}"
    );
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

/// Issue 35, item 5: a mass of 1e308 passed `chair check`, ran, and gave NaN.
#[test]
fn numbers_whose_products_overflow_are_refused() {
    let e = err_text(&["chair.mass_kg=1e308"]);
    assert!(
        e.contains("chair.mass_kg") && e.contains("too large to compute with"),
        "{e}"
    );
    let e = err_text(&["chair.mass_kg=5000.0"]);
    assert!(
        e.contains("chair.mass_kg") && e.contains("[0, 1000]"),
        "{e}"
    );
    let e = err_text(&["sensors.torque.range_nm=1e11"]);
    assert!(e.contains("sensors.torque.range_nm"), "{e}");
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

    /// Any override text parses or is refused, and applying it never panics.
    #[test]
    fn arbitrary_overrides_never_panic(text in "[a-z_.\\[\\]0-9=\" -]{0,40}") {
        if let Ok(o) = text.parse::<Override>() {
            let _ = chair_from_str(Path::new("chair.toml"), &shipped_text(), &[o]);
        }
    }
}

/// A chair.toml written in `dir` as `text` (and its folder made).
fn write_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn a_change_of_a_base_sets_only_what_it_names_over_the_base() {
    let t = tempfile::tempdir().unwrap();
    write_file(t.path(), "chair.toml", &shipped_text());
    let change = write_file(
        t.path(),
        "site/chair.toml",
        "base = \"../chair.toml\"\n[control]\nk_p = 120.0\n\
         [realtime]\nio = { fifo_priority = 80, cpu = -1, lock_memory = true }\n",
    );
    let cfg = load_chair(&change, &[]).unwrap();
    let plain = load_chair(&t.path().join("chair.toml"), &[]).unwrap();
    assert_eq!(cfg.control.k_p, 120.0);
    assert_eq!(cfg.realtime.io.fifo_priority, 80);
    assert!(cfg.realtime.io.lock_memory);
    // Everything else is the base's, and overrides still come last.
    assert_eq!(cfg.chair.mass_kg, plain.chair.mass_kg);
    assert_eq!(cfg.realtime.controller.fifo_priority, 0);
    let o: Override = "control.k_p=90".parse().unwrap();
    assert_eq!(load_chair(&change, &[o]).unwrap().control.k_p, 90.0);
}

#[test]
fn a_change_is_refused_where_it_names_a_key_its_base_lacks_or_a_base_of_a_base() {
    let t = tempfile::tempdir().unwrap();
    write_file(t.path(), "chair.toml", &shipped_text());
    let typo = write_file(
        t.path(),
        "a/chair.toml",
        "base = \"../chair.toml\"\n[control]\nk_pp = 1.0\n",
    );
    let e = load_chair(&typo, &[]).unwrap_err().to_string();
    assert!(e.contains("cannot set `control.k_pp`"), "{e}");
    assert!(e.contains("the base of"), "{e}");
    let chained = write_file(t.path(), "b/chair.toml", "base = \"../a/chair.toml\"\n");
    let e = load_chair(&chained, &[]).unwrap_err().to_string();
    assert!(e.contains("names a base of its own"), "{e}");
    let missing = write_file(t.path(), "c/chair.toml", "base = \"../none.toml\"\n");
    let e = load_chair(&missing, &[]).unwrap_err().to_string();
    assert!(e.contains("none.toml"), "{e}");
    let number = write_file(t.path(), "d/chair.toml", "base = 3\n");
    let e = load_chair(&number, &[]).unwrap_err().to_string();
    assert!(e.contains("`base`"), "{e}");
    // A base given in text (a recording's header) is no file to read.
    let e = chair_from_str(Path::new("x.toml"), "base = \"../chair.toml\"\n", &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("base"), "{e}");
}

/// docs/INPUTS.md shows the ranges `validate_chair` checks, as `chair
/// check --ranges` prints them.
#[test]
fn the_ranges_in_the_docs_are_those_checked() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/INPUTS.md");
    let doc = std::fs::read_to_string(&path).unwrap();
    let begin = "<!-- begin: chair check --ranges -->\n";
    let start = doc.find(begin).expect("the begin mark") + begin.len();
    let end = doc
        .find("<!-- end: chair check --ranges -->")
        .expect("the end mark");
    assert_eq!(
        &doc[start..end],
        crate::validate::ranges_markdown(),
        "regenerate the block with `chair check --ranges`"
    );
}
