//! The maps of the tree that contributors read are the tree: every source file of the library
//! is in the module map of `docs/DESIGN.md` and every path that map or the README's layout
//! names exists; nothing in the repository's docs points outside it.

use std::fs;
use std::path::{Path, PathBuf};

use tests::workspace_root;

fn read(rel: &str) -> String {
    let path = workspace_root().join(rel);
    fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The text of `doc` from the heading `from` up to the next heading of the same level.
fn section<'a>(doc: &'a str, from: &str) -> &'a str {
    let start = doc
        .find(from)
        .unwrap_or_else(|| panic!("no heading {from:?}"));
    let rest = &doc[start + from.len()..];
    let level = from.chars().take_while(|c| *c == '#').count();
    let next = rest
        .match_indices('\n')
        .map(|(i, _)| i + 1)
        .find(|&i| {
            let line = &rest[i..];
            let hashes = line.chars().take_while(|c| *c == '#').count();
            hashes > 0 && hashes <= level && line[hashes..].starts_with(' ')
        })
        .unwrap_or(rest.len());
    &rest[..next]
}

/// The `.rs` files below `dir`, relative to it, test files left out.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.expect("directory entry").path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if path.is_dir() {
                if name != "tests" {
                    stack.push(path);
                }
            } else if name.ends_with(".rs") && name != "tests.rs" {
                out.push(path.strip_prefix(dir).expect("below dir").to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// Backquoted tokens of `text` that look like paths of the tree (`x.rs`, `dir/`, `a/b.rs`).
fn path_tokens(text: &str) -> Vec<&str> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|t| {
            !t.contains(' ')
                && !t.contains("::")
                && !t.starts_with('<')
                && !t.contains('*')
                && (t.ends_with(".rs") || (t.ends_with('/') && t.len() > 1))
        })
        .collect()
}

#[test]
fn every_library_file_is_in_the_module_map() {
    let design = read("docs/DESIGN.md");
    let map = section(&design, "## Module map");
    let src = workspace_root().join("genmapping_node/src");
    let mut missing = Vec::new();
    for rel in sources(&src) {
        let parts: Vec<String> = rel
            .iter()
            .map(|p| p.to_string_lossy().into_owned())
            .collect();
        let path = parts.join("/");
        let name = parts.last().cloned().unwrap_or_default();
        let named = map.contains(&format!("`{path}`")) || map.contains(&format!("`{name}`"));
        // A file two folders down is covered by its folder's row (`model/scan/`); `mod.rs` by
        // its folder's.
        let folder = parts[..parts.len() - 1].join("/");
        let by_folder =
            (parts.len() > 2 || name == "mod.rs") && map.contains(&format!("`{folder}/`"));
        if !(named || by_folder) {
            missing.push(path);
        }
    }
    assert!(
        missing.is_empty(),
        "docs/DESIGN.md, Module map, lacks {missing:?}"
    );
}

#[test]
fn every_path_the_module_map_names_exists() {
    let design = read("docs/DESIGN.md");
    let map = section(&design, "## Module map");
    let root = workspace_root();
    let src = root.join("genmapping_node/src");
    let all = sources(&src);
    let mut unknown = Vec::new();
    for token in path_tokens(map) {
        let exists = src.join(token).exists()
            || root.join(token).exists()
            // A bare file name (`world.rs` in the sim row) names a file somewhere below src/.
            || (!token.contains('/')
                && all
                    .iter()
                    .any(|p| p.file_name().is_some_and(|n| n == token)));
        if !exists {
            unknown.push(token);
        }
    }
    assert!(unknown.is_empty(), "the module map names {unknown:?}");
}

#[test]
fn the_readme_layout_names_only_what_exists_and_every_folder() {
    let readme = read("README.md");
    let layout = section(&readme, "## Layout");
    let root = workspace_root();
    let mut unknown = Vec::new();
    for line in layout.lines() {
        let Some(first) = line.split_whitespace().next() else {
            continue;
        };
        // Entries are `name/` or `src/name.rs` (below genmapping_node/), one per line.
        if first.ends_with('/') || first.ends_with(".rs") {
            let exists =
                root.join(first).exists() || root.join("genmapping_node").join(first).exists();
            if !exists {
                unknown.push(first.to_string());
            }
        }
    }
    assert!(unknown.is_empty(), "README Layout names {unknown:?}");
    let src = root.join("genmapping_node/src");
    let mut folders: Vec<String> = fs::read_dir(&src)
        .expect("src/")
        .filter_map(Result::ok)
        // Folders that hold only a module's tests (`ipm/tests.rs`) are part of that module.
        .filter(|e| e.path().is_dir() && !sources(&e.path()).is_empty())
        .map(|e| format!("src/{}/", e.file_name().to_string_lossy()))
        .collect();
    folders.sort();
    let missing: Vec<_> = folders
        .iter()
        .filter(|f| !layout.contains(f.as_str()))
        .collect();
    assert!(missing.is_empty(), "README Layout lacks {missing:?}");
}

#[test]
fn the_docs_point_inside_the_repository() {
    for doc in [
        "README.md",
        "docs/DESIGN.md",
        "CHANGELOG.md",
        "params/README.md",
    ] {
        let text = read(doc);
        // Spelt in two pieces so that this file does not match a search for the path itself.
        let outside = concat!("..", "/shared");
        assert!(!text.contains(outside), "{doc} points at {outside}");
    }
}
