//! The module graph runs one way (`docs/design.md`): code in a module imports only the
//! modules declared before it in `src/lib.rs`, through module paths (`crate::error::Error`,
//! not the root re-export `crate::Error`), and a file in a folder only the files declared
//! before it in the folder's `mod.rs`. Unit tests and doc comments may look anywhere.

use std::path::{Path, PathBuf};

/// The modules in the order `file` (`lib.rs` or a folder's `mod.rs`) declares them.
fn module_order(file: &Path) -> Vec<String> {
    let lib = std::fs::read_to_string(file).expect("a module file");
    lib.lines()
        .take_while(|line| !line.trim_start().starts_with("#[cfg(test)]"))
        .filter_map(|line| {
            let line = line.trim();
            let rest = ["pub mod ", "pub(crate) mod ", "mod "].iter().find_map(|p| line.strip_prefix(p))?;
            Some(rest.trim_end_matches(';').to_string())
        })
        .collect()
}

/// Every `.rs` file below `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable source folder") {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The `crate::name` paths of a file's code (not its comments or unit tests).
fn crate_paths(text: &str) -> Vec<(usize, String)> {
    paths_after(text, "crate::")
}

/// The names after `prefix` in a file's code (not its comments or unit tests).
fn paths_after(text: &str, prefix: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (number, line) in text.lines().enumerate() {
        let code = line.trim_start();
        if code.starts_with("#[cfg(test)]") {
            break;
        }
        if code.starts_with("//") {
            continue;
        }
        let mut rest = code;
        while let Some(at) = rest.find(prefix) {
            rest = &rest[at + prefix.len()..];
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                found.push((number + 1, name));
            }
        }
    }
    found
}

#[test]
fn modules_import_only_earlier_modules() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let order = module_order(&src.join("lib.rs"));
    assert!(order.len() >= 10, "module list not found in src/lib.rs: {order:?}");
    let rank = |name: &str| order.iter().position(|m| m == name);
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut violations = Vec::new();
    for file in &files {
        let relative = file.strip_prefix(&src).expect("inside src");
        let first = relative.components().next().expect("a path").as_os_str().to_string_lossy();
        let module = first.trim_end_matches(".rs").to_string();
        // Binaries are clients of the library, not modules of it.
        if module == "lib" || module == "bin" {
            continue;
        }
        let own = rank(&module).unwrap_or_else(|| panic!("{} is in no module of lib.rs", relative.display()));
        let text = std::fs::read_to_string(file).expect("readable source");
        for (line, name) in crate_paths(&text) {
            match rank(&name) {
                Some(r) if r <= own => {}
                Some(_) => violations
                    .push(format!("{}:{line}: `{module}` imports the later `{name}`", relative.display())),
                None => violations
                    .push(format!("{}:{line}: `crate::{name}` is not a module path", relative.display())),
            }
        }
    }
    assert!(violations.is_empty(), "the module graph runs backwards:\n{}", violations.join("\n"));
}

#[test]
fn files_in_a_folder_import_only_earlier_files() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut violations = Vec::new();
    let mut folders = 0;
    for entry in std::fs::read_dir(&src).expect("src") {
        let folder = entry.expect("entry").path();
        if !folder.join("mod.rs").is_file() {
            continue;
        }
        folders += 1;
        let order = module_order(&folder.join("mod.rs"));
        let name = folder.file_name().expect("a name").to_string_lossy().to_string();
        for (own, file) in order.iter().enumerate() {
            let Ok(text) = std::fs::read_to_string(folder.join(format!("{file}.rs"))) else { continue };
            let inner = paths_after(&text, "super::")
                .into_iter()
                .chain(paths_after(&text, &format!("crate::{name}::")));
            for (line, used) in inner {
                if order.iter().position(|m| *m == used).is_some_and(|r| r > own) {
                    violations.push(format!("{name}/{file}.rs:{line}: imports the later `{used}`"));
                }
            }
        }
    }
    assert!(folders >= 8, "only {folders} module folders found");
    assert!(violations.is_empty(), "files import later files:\n{}", violations.join("\n"));
}

#[test]
fn the_checker_sees_imports_and_skips_comments_and_tests() {
    let text = "use crate::error::Error;\n/// [`X`](crate::later)\nfn f() { crate::scalar::cst(1.0) }\n#[cfg(test)]\nmod tests { use crate::denoise; }\n";
    let names: Vec<String> = crate_paths(text).into_iter().map(|(_, n)| n).collect();
    assert_eq!(names, vec!["error".to_string(), "scalar".to_string()]);
}
