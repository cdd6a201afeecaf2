//! The house's layering, checked: what runs on the chair does not link the
//! simulated world or the lab's tools (Rerun only in the logger and viewer),
//! the algorithms link no transport, and no crate's modules import each
//! other in a cycle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use system_tests::repo_root;

/// Packages in the normal (non-dev) dependency tree of `package`.
fn dependencies(package: &str) -> BTreeSet<String> {
    let out = Command::new(env!("CARGO"))
        .args([
            "tree",
            "--offline",
            "--locked",
            "-e",
            "normal",
            "--prefix",
            "none",
            "-p",
            package,
        ])
        .current_dir(repo_root())
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

/// What systemd starts on the chair: the supervisor and the services it runs.
const ON_CHAIR: [&str; 6] = [
    "chair-supervisor",
    "chair-io",
    "chair-estimator",
    "chair-controller",
    "chair-logger",
    "chair-viewer",
];

#[test]
fn what_runs_on_the_chair_links_no_simulated_world_and_no_lab_tools() {
    for package in ON_CHAIR {
        let deps = dependencies(package);
        assert!(deps.contains("service"), "{package}: {deps:?}");
        for forbidden in ["sim", "evaluation", "lab", "plotters", "chair"] {
            assert!(
                !deps.contains(forbidden),
                "{package} depends on {forbidden}"
            );
        }
        // Rerun only where telemetry is written; rayon and indicatif (the
        // lab trial's) only as Rerun's own: its SDK links them.
        let records = matches!(package, "chair-logger" | "chair-viewer");
        for only_with_rerun in ["rerun", "rayon", "indicatif"] {
            assert_eq!(
                deps.contains(only_with_rerun),
                records,
                "{package} and {only_with_rerun}"
            );
        }
    }
    for package in ["chair-estimator", "chair-controller", "chair-io"] {
        assert!(dependencies(package).contains("onboard"), "{package}");
    }
    // The supervision links no telemetry either.
    let supervision = dependencies("supervision");
    for forbidden in ["sim", "evaluation", "rerun", "plotters", "rayon"] {
        assert!(
            !supervision.contains(forbidden),
            "supervision depends on {forbidden}"
        );
    }
}

#[test]
fn the_algorithms_depend_on_nothing_but_messages_and_maths() {
    let onboard = dependencies("onboard");
    for forbidden in [
        "sim",
        "evaluation",
        "chair-config",
        "can",
        "ipc",
        "service",
        "iceoryx2",
        "libc",
        "tracing",
    ] {
        assert!(
            !onboard.contains(forbidden),
            "onboard depends on {forbidden}: {onboard:?}"
        );
    }
    assert!(onboard.contains("msgs") && onboard.contains("nalgebra"));
    // The messages alone: plain structs, iceoryx2 only where the transport asks.
    assert!(!dependencies("msgs").contains("iceoryx2"));
}

/// The top-level modules of a crate's `src/` and, for each, the crate modules
/// it names: `crate::x` (and `super::x` from a module's own file, where
/// `super` is the crate), each name of a `crate::{x, y::z}` group, and an
/// item the crate's root re-exports (`pub use x::Item`) as its module `x`.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(src).unwrap().flatten() {
        let path = entry.path();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if path.is_dir() {
            for f in walk(&path) {
                files.push((name.clone(), f));
            }
        } else if path.extension().is_some_and(|e| e == "rs") {
            files.push((name, path));
        }
    }
    let modules: BTreeSet<String> = files.iter().map(|(m, _)| m.clone()).collect();
    let reexported = reexports(src, &modules);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (module, file) in &files {
        if is_test_file(file) {
            continue;
        }
        let text = std::fs::read_to_string(file).unwrap();
        // In `src/x.rs` and `src/x/mod.rs`, `super` is the crate.
        let super_is_crate =
            file.parent() == Some(src) || file.file_name().is_some_and(|n| n == "mod.rs");
        let edges = graph.entry(module.clone()).or_default();
        let prefixes: &[&str] = if super_is_crate {
            &["crate::", "super::"]
        } else {
            &["crate::"]
        };
        for prefix in prefixes {
            for (i, _) in text.match_indices(prefix) {
                if in_test_code(&text, i)
                    || text[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_')
                {
                    continue;
                }
                for name in names_at(&text[i + prefix.len()..]) {
                    let target = if modules.contains(&name) {
                        Some(name)
                    } else {
                        reexported.get(&name).cloned()
                    };
                    if let Some(t) = target.filter(|t| t != module) {
                        edges.insert(t);
                    }
                }
            }
        }
    }
    graph
}

/// The first name of a path (`x` of `x::y`), or of each path of a group
/// (`{x, y::z, w as v}`).
fn names_at(rest: &str) -> Vec<String> {
    let ident = |t: &str| -> String {
        t.trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let Some(group) = rest.strip_prefix('{') else {
        return vec![ident(rest)];
    };
    let (mut depth, mut start, mut names) = (0usize, 0usize, Vec::new());
    for (k, c) in group.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => {
                names.push(ident(&group[start..k]));
                break;
            }
            '}' => depth -= 1,
            ',' if depth == 0 => {
                names.push(ident(&group[start..k]));
                start = k + 1;
            }
            _ => {}
        }
    }
    names.into_iter().filter(|n| !n.is_empty()).collect()
}

/// What the crate's root (`lib.rs` or `main.rs`) re-exports from its own
/// modules: each item's name and the module it comes from.
fn reexports(src: &Path, modules: &BTreeSet<String>) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for root in ["lib.rs", "main.rs"] {
        let Ok(text) = std::fs::read_to_string(src.join(root)) else {
            continue;
        };
        let text = text.split("#[cfg(test)]").next().unwrap_or("").to_string();
        for stmt in text.split(';') {
            let stmt = stmt.trim();
            let Some(path) = stmt
                .strip_prefix("pub use ")
                .or_else(|| stmt.strip_prefix("pub(crate) use "))
            else {
                continue;
            };
            let path = path
                .trim_start_matches("self::")
                .trim_start_matches("crate::");
            let module: String = path
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if !modules.contains(&module) {
                continue;
            }
            let items = &path[module.len()..];
            let items = items.trim_start_matches("::");
            let names: Vec<String> = match items.strip_prefix('{') {
                Some(group) => group
                    .trim_end_matches('}')
                    .split(',')
                    .map(|i| i.rsplit([':', ' ']).next().unwrap_or("").trim().to_string())
                    .collect(),
                None => vec![
                    items
                        .rsplit([':', ' '])
                        .next()
                        .unwrap_or("")
                        .trim()
                        .to_string(),
                ],
            };
            for n in names.into_iter().filter(|n| !n.is_empty() && n != "*") {
                out.insert(n, module.clone());
            }
        }
    }
    out
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let p = entry.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
    out
}

/// Tests may reach anywhere (a test is not a layer): a use after
/// `#[cfg(test)]` in a file is not counted, nor any in a test file.
fn in_test_code(text: &str, at: usize) -> bool {
    text[..at].contains("#[cfg(test)]")
}

fn is_test_file(file: &Path) -> bool {
    let name = file.file_stem().unwrap().to_string_lossy();
    name == "tests" || name == "testutil" || name.ends_with("_tests")
}

/// A cycle in `graph`, if any, as the modules along it.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == node) {
            let mut c = path[i..].to_vec();
            c.push(node.to_string());
            return Some(c);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|n| visit(n, graph, &mut Vec::new(), &mut done))
}

#[test]
fn no_crate_has_an_import_cycle_among_its_modules() {
    let root = repo_root();
    let mut checked = 0;
    for group in ["shared", "services", "tools"] {
        for entry in std::fs::read_dir(root.join(group)).unwrap().flatten() {
            let src = entry.path().join("src");
            if !src.is_dir() {
                continue;
            }
            let graph = module_graph(&src);
            if let Some(c) = cycle(&graph) {
                panic!("{}: import cycle {}", src.display(), c.join(" -> "));
            }
            checked += 1;
        }
    }
    assert!(checked >= 15, "only {checked} crates found");
}

#[test]
fn the_graph_sees_groups_and_re_exports() {
    assert_eq!(names_at("{a, b::c, d as e}; x"), ["a", "b", "d"]);
    assert_eq!(names_at("{a::{b, c}, d}"), ["a", "d"]);
    assert_eq!(names_at("x::y"), ["x"]);
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path();
    std::fs::write(
        src.join("lib.rs"),
        "mod a;\nmod b;\npub use a::{Alpha, Beta};\npub use b::Gamma;\n",
    )
    .unwrap();
    std::fs::write(
        src.join("a.rs"),
        "use crate::Gamma;\npub struct Alpha;\npub struct Beta;\n",
    )
    .unwrap();
    std::fs::write(
        src.join("b.rs"),
        "use crate::{Alpha, lib};\npub struct Gamma;\n",
    )
    .unwrap();
    let g = module_graph(src);
    assert!(g["a"].contains("b"), "{g:?}");
    assert!(g["b"].contains("a"), "{g:?}");
    assert_eq!(cycle(&g).map(|c| c.len()), Some(3), "{g:?}");
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    g.entry("a".into()).or_default().insert("b".into());
    g.entry("b".into()).or_default().insert("c".into());
    g.entry("c".into()).or_default().insert("a".into());
    assert_eq!(cycle(&g).unwrap().len(), 4);
    g.get_mut("c").unwrap().clear();
    assert!(cycle(&g).is_none());
}
