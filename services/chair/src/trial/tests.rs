//! The trial file's and the shards' parsers on arbitrary and mangled input
//! (issue 35): an error or a result, never a panic.

use super::*;
use proptest::prelude::*;

fn repo() -> std::path::PathBuf {
    std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn base() -> &'static ChairConfig {
    static BASE: std::sync::OnceLock<ChairConfig> = std::sync::OnceLock::new();
    BASE.get_or_init(|| chair_config::load_chair(&repo().join("config/chair.toml"), &[]).unwrap())
}

fn shipped(which: usize) -> &'static str {
    static TEXTS: std::sync::OnceLock<Vec<String>> = std::sync::OnceLock::new();
    let texts = TEXTS.get_or_init(|| {
        ["population", "steep", "ramps"]
            .iter()
            .map(|t| {
                std::fs::read_to_string(repo().join(format!("config/trials/{t}.toml"))).unwrap()
            })
            .collect()
    });
    &texts[which % texts.len()]
}

#[test]
fn the_shipped_trials_pass_the_configurations_ranges() {
    for which in 0..3 {
        let spec = parse(shipped(which), Path::new("t.toml")).unwrap();
        spec.validate_on(base()).unwrap();
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, rng_seed: proptest::test_runner::RngSeed::Fixed(35), ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,300}") {
        let _ = parse(&text, Path::new("t.toml"));
    }

    /// A shipped trial with one line cut and mangled: refused, or every
    /// chair it can draw checked, never a panic.
    #[test]
    fn a_mangled_trial_never_panics(which in 0usize..3, line in 0usize..100, cut in 0usize..60, junk in "[ -~]{0,16}") {
        let mut lines: Vec<String> = shipped(which).lines().map(str::to_string).collect();
        let i = line % lines.len();
        let keep = lines[i].len().min(cut);
        // Cut on a character boundary (the comments hold non-ASCII text).
        let keep = (0..=keep).rev().find(|k| lines[i].is_char_boundary(*k)).unwrap_or(0);
        lines[i] = format!("{}{}", &lines[i][..keep], junk);
        if let Ok(spec) = parse(&lines.join("\n"), Path::new("t.toml")) {
            let _ = spec.validate_on(base());
        }
    }

    /// Any row of a shard's CSV and any shard description: read or refused.
    #[test]
    fn arbitrary_shard_rows_and_descriptions_never_panic(
        cells in proptest::collection::vec("[0-9.eE+\\-a-z]{0,8}", 0..120),
        runs in 0usize..50,
        json in "\\PC{0,200}",
    ) {
        let record = csv::StringRecord::from(cells);
        if let Ok((index, _)) = shard::parse_row(&record, runs) {
            prop_assert!(index < runs);
        }
        let _ = serde_json::from_str::<shard::Meta>(&json);
    }
}
