//! Invariants of the source tree, checked by reading it as text (after rust-analyzer's
//! `tidy` test): a broken one fails here naming file, line and rule.
//!
//! Each rule is a pure `check_*(path, text)` over one file, so the planted violations at
//! the end run the very code the walk over the tree does. The checks read code with its
//! comments and string literals blanked out (or, for SQL, only the string literals),
//! which is what keeps a doc comment about "the select loop" from counting as SQL.

use std::fmt;
use std::path::Path;

/// The packages whose sources are checked, relative to the workspace root.
const PACKAGES: &[&str] = &["core", "server", "bridge", "bench", "tests"];

/// Files outside `server/src/api/` that may import `api::` beyond the router and OpenAPI
/// assembly: none. The walk fails if a file here no longer imports `api::`, so it only
/// shrinks.
const API_IMPORT_ALLOWED_FOR_NOW: &[&str] = &[];

/// Files outside `server/src/db/` allowed to hold SQL. The load tool's storage baseline
/// inserts the server's rows with plain prepared statements on purpose: it measures raw
/// SQLite beside the server's own log writer code, so its SQL cannot live in `db/`.
const SQL_ALLOWED: &[&str] = &["bench/src/storage.rs"];

/// A broken rule at a line of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Violation {
    path: String,
    line: usize,
    rule: &'static str,
    message: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Violation {
            path,
            line,
            rule,
            message,
        } = self;
        write!(f, "{path}:{line}: [{rule}] {message}")
    }
}

/// A violation at byte `at` of `text`: the file, or a masked copy of it, which has the
/// same lines.
fn violation(path: &str, text: &str, at: usize, rule: &'static str, message: String) -> Violation {
    Violation {
        path: path.to_string(),
        line: text[..at].matches('\n').count() + 1,
        rule,
        message,
    }
}

// ---------------------------------------------------------------------------------------
// Reading Rust as text

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// A file's text twice over, line for line: `code` with comments and string literals
/// blanked, and `strings` with nothing but the contents of its string literals.
struct Masked {
    code: String,
    strings: String,
}

/// Where a raw string starting at `i` (`r"`, `r#"`, `br#"`, `cr"`...) opens: the index
/// of its opening quote and its number of `#`.
fn raw_string(chars: &[char], i: usize) -> Option<(usize, usize)> {
    let mut j = i;
    if matches!(chars.get(j), Some('b' | 'c')) {
        j += 1;
    }
    if chars.get(j) != Some(&'r') || (i > 0 && is_ident(chars[i - 1])) {
        return None;
    }
    let hashes = chars[j + 1..].iter().take_while(|&&c| c == '#').count();
    (chars.get(j + 1 + hashes) == Some(&'"')).then_some((j + 1 + hashes, hashes))
}

/// Splits a file into its code and its strings (see [`Masked`]).
fn mask(text: &str) -> Masked {
    let chars: Vec<char> = text.chars().collect();
    let (mut code, mut strings) = (String::new(), String::new());
    // What each character goes to: code, a string's contents, or neither (a comment or
    // a quote). Newlines go to both, so a position's line is the same in either.
    #[derive(Clone, Copy, PartialEq)]
    enum To {
        Code,
        String,
        Neither,
    }
    let mut put = |c: char, to: To| {
        let blank = if c == '\n' { '\n' } else { ' ' };
        code.push(if to == To::Code { c } else { blank });
        strings.push(if to == To::String { c } else { blank });
    };
    let at = |j: usize| chars.get(j).copied();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c == '/' && at(i + 1) == Some('/') {
            while i < chars.len() && chars[i] != '\n' {
                put(chars[i], To::Neither);
                i += 1;
            }
        } else if c == '/' && at(i + 1) == Some('*') {
            // Block comments nest.
            let mut depth = 0;
            while i < chars.len() {
                let step = match (chars[i], at(i + 1)) {
                    ('/', Some('*')) => {
                        depth += 1;
                        2
                    }
                    ('*', Some('/')) => {
                        depth -= 1;
                        2
                    }
                    _ => 1,
                };
                for _ in 0..step {
                    put(chars[i], To::Neither);
                    i += 1;
                }
                if depth == 0 {
                    break;
                }
            }
        } else if let Some((open, hashes)) = raw_string(&chars, i) {
            let closing: Vec<char> = std::iter::once('"')
                .chain("#".repeat(hashes).chars())
                .collect();
            (i..=open).for_each(|j| put(chars[j], To::Neither));
            i = open + 1;
            while i < chars.len() && !chars[i..].starts_with(&closing) {
                put(chars[i], To::String);
                i += 1;
            }
            for _ in 0..closing.len().min(chars.len() - i) {
                put(chars[i], To::Neither);
                i += 1;
            }
        } else if c == '"' {
            put(c, To::Neither);
            i += 1;
            while i < chars.len() && chars[i] != '"' {
                // An escape is blanked, so `\nSELECT` still shows the word.
                let to = if chars[i] == '\\' {
                    To::Neither
                } else {
                    To::String
                };
                if to == To::Neither && i + 1 < chars.len() {
                    put(chars[i], to);
                    i += 1;
                }
                put(chars[i], to);
                i += 1;
            }
            if i < chars.len() {
                put(chars[i], To::Neither);
                i += 1;
            }
        } else if c == '\'' && (at(i + 1) == Some('\\') || at(i + 2) == Some('\'')) {
            // A character literal, not a lifetime: blank it to its closing quote.
            let end = if at(i + 1) == Some('\\') {
                (i + 3..chars.len())
                    .find(|&j| chars[j] == '\'')
                    .unwrap_or(chars.len() - 1)
            } else {
                i + 2
            };
            (i..=end).for_each(|j| put(chars[j], To::Neither));
            i = end + 1;
        } else {
            put(c, To::Code);
            i += 1;
        }
    }
    Masked { code, strings }
}

/// Where `word` occurs in `hay` as a whole word or path (`File` but not `Profile`,
/// `rand::rng` but not `rand::rngs`).
fn find_word<'a>(hay: &'a str, word: &'a str) -> impl Iterator<Item = usize> + 'a {
    hay.match_indices(word)
        .map(|(at, _)| at)
        .filter(move |&at| {
            let joined_before = hay[..at].chars().next_back().is_some_and(is_ident);
            // `crate::{` ends where it ends; `File` must not run on into `FileName`.
            let joined_after = word.ends_with(is_ident)
                && hay[at + word.len()..].chars().next().is_some_and(is_ident);
            !joined_before && !joined_after
        })
}

/// The words of `text` (runs of identifier characters) with where each starts.
fn words(text: &str) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    let mut start = None;
    for (at, c) in text.char_indices().chain([(text.len(), ' ')]) {
        match (start, is_ident(c)) {
            (None, true) => start = Some(at),
            (Some(s), false) => {
                out.push((s, &text[s..at]));
                start = None;
            }
            _ => {}
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// The rules

/// Rule `sql`: SQL is written in `server/src/db/` (and `migrations/`), nowhere else in
/// the programs. A string literal holding SQL's uppercase statement keywords is SQL;
/// the house style writes SQL keywords in capitals, prose does not.
fn check_sql(path: &str, text: &str) -> Vec<Violation> {
    let in_scope = ["server/src/", "bench/src/", "bridge/src/"]
        .iter()
        .any(|p| path.starts_with(p));
    if !in_scope || path.starts_with("server/src/db/") {
        return Vec::new();
    }
    // Statement shapes, word by word; `*` is any one word (a table's name).
    const STATEMENTS: &[&[&str]] = &[
        &["SELECT"],
        &["INSERT", "INTO"],
        &["INSERT", "OR"],
        &["REPLACE", "INTO"],
        &["UPDATE", "*", "SET"],
        &["DELETE", "FROM"],
        &["CREATE", "TABLE"],
        &["CREATE", "INDEX"],
        &["CREATE", "UNIQUE"],
        &["DROP", "TABLE"],
        &["ALTER", "TABLE"],
        &["PRAGMA"],
        &["VACUUM"],
        &["BEGIN", "IMMEDIATE"],
    ];
    let strings = mask(text).strings;
    let words = words(&strings);
    let mut found = Vec::new();
    for (i, &(at, _)) in words.iter().enumerate() {
        let matches = |shape: &&&[&str]| {
            shape.iter().enumerate().all(|(k, want)| {
                words
                    .get(i + k)
                    .is_some_and(|(_, w)| *want == "*" || w == want)
            })
        };
        if let Some(shape) = STATEMENTS.iter().find(matches) {
            let statement = shape.join(" ").replace('*', "...");
            found.push(violation(
                path,
                &strings,
                at,
                "sql",
                format!("SQL ({statement}) outside server/src/db/: move it into a db:: function"),
            ));
        }
    }
    found
}

/// Rule `core-io`: the core is sans-IO: no async runtime, clock, filesystem, network,
/// database, environment or global RNG in `core/src`. A seeded RNG is how it takes
/// randomness, and is allowed.
fn check_core_io(path: &str, text: &str) -> Vec<Violation> {
    if !path.starts_with("core/src/") {
        return Vec::new();
    }
    const FORBIDDEN: &[(&str, &str)] = &[
        ("tokio", "an async runtime"),
        ("async", "async"),
        ("SystemTime", "the clock"),
        ("UNIX_EPOCH", "the clock"),
        ("Instant", "the clock"),
        ("chrono", "the clock"),
        ("std::fs", "the filesystem"),
        ("File", "the filesystem"),
        ("OpenOptions", "the filesystem"),
        ("std::net", "the network"),
        ("TcpStream", "the network"),
        ("TcpListener", "the network"),
        ("UdpSocket", "the network"),
        ("sqlx", "a database"),
        ("rusqlite", "a database"),
        ("std::env", "the environment"),
        ("rand::rng", "the global RNG"),
        ("rand::random", "the global RNG"),
        ("rand::random_range", "the global RNG"),
        ("thread_rng", "the global RNG"),
        ("ThreadRng", "the global RNG"),
        ("OsRng", "the OS's RNG"),
        ("from_os_rng", "the OS's RNG"),
        ("from_entropy", "the OS's RNG"),
    ];
    let code = mask(text).code;
    let mut found: Vec<Violation> = FORBIDDEN
        .iter()
        .flat_map(|&(word, what)| find_word(&code, word).map(move |at| (at, word, what)))
        .map(|(at, word, what)| {
            let message = format!("`{word}` in the core reaches {what}; pass it in on the inputs");
            violation(path, &code, at, "core-io", message)
        })
        .collect();
    found.sort_by_key(|v| v.line);
    found
}

/// Rule `static-state`: the server keeps no mutable state in statics (it belongs in
/// `AppState`, where a test can make a fresh one): no `static mut`, no static behind a
/// lock, cell, atomic or lazy initialiser, no `thread_local!`.
fn check_static_state(path: &str, text: &str) -> Vec<Violation> {
    if !path.starts_with("server/src/") {
        return Vec::new();
    }
    const INTERIOR: &[&str] = &[
        "Mutex",
        "RwLock",
        "OnceLock",
        "LazyLock",
        "OnceCell",
        "Lazy",
        "RefCell",
        "Cell",
        "UnsafeCell",
    ];
    let code = mask(text).code;
    let mut found = Vec::new();
    for at in find_word(&code, "static") {
        if code[..at].ends_with('\'') {
            continue; // `'static`
        }
        let rest = &code[at + "static".len()..];
        let declared = &rest[..rest.find(['=', ';']).unwrap_or(rest.len())];
        let mutable = words(declared)
            .into_iter()
            .find(|&(_, w)| w == "mut" || INTERIOR.contains(&w) || w.starts_with("Atomic"));
        if let Some((_, what)) = mutable {
            let message = format!("static with `{what}`: mutable state belongs in AppState");
            found.push(violation(path, &code, at, "static-state", message));
        }
    }
    for at in find_word(&code, "thread_local") {
        let message = "thread_local!: mutable state belongs in AppState".to_string();
        found.push(violation(path, &code, at, "static-state", message));
    }
    found
}

/// Whether the `{...}` group opening at `open` names `api` at its top level, as in
/// `use crate::{api, db}`.
fn group_names_api(code: &str, open: usize) -> bool {
    let mut depth = 0;
    let mut item = String::new();
    for c in code[open..].chars() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            _ => {}
        }
        let item_ends = depth == 0 || (depth == 1 && matches!(c, ',' | '{'));
        if item_ends {
            if words(&item).first().is_some_and(|&(_, w)| w == "api") {
                return true;
            }
            item.clear();
            if depth == 0 {
                return false;
            }
        } else {
            item.push(c);
        }
    }
    false
}

/// Rule `api-imports`: handlers are the API's edge, not a library: nothing in the server
/// outside `server/src/api/` imports `api::`, but the router and the OpenAPI document,
/// which are built from `api::ROUTES`, and the router's tests, which walk it.
fn check_api_imports(path: &str, text: &str) -> Vec<Violation> {
    const ASSEMBLY: &[&str] = &[
        "server/src/lib.rs",
        "server/src/openapi.rs",
        "server/src/router_tests.rs",
    ];
    if !path.starts_with("server/src/") || path.starts_with("server/src/api/") {
        return Vec::new();
    }
    if ASSEMBLY.contains(&path) {
        return Vec::new();
    }
    let code = mask(text).code;
    let mut found = Vec::new();
    for root in ["crate", "super", "wheelgrid_server"] {
        let direct = format!("{root}::api");
        let group = format!("{root}::{{");
        let direct = find_word(&code, &direct).collect::<Vec<_>>();
        let grouped = find_word(&code, &group)
            .filter(|&at| group_names_api(&code, at + group.len() - 1))
            .collect::<Vec<_>>();
        for at in direct.into_iter().chain(grouped) {
            let message = "imports `api::` outside server/src/api/: what it needs belongs \
                           below the API (db::, core, a service)"
                .to_string();
            found.push(violation(path, &code, at, "api-imports", message));
        }
    }
    found.sort_by_key(|v| v.line);
    found
}

/// Rule `module-doc`: every Rust file opens with a `//!` line saying what it is for.
fn check_module_doc(path: &str, text: &str) -> Vec<Violation> {
    if text.starts_with("//!") {
        return Vec::new();
    }
    let message = "the first line is not a `//!` comment saying what the file is for".to_string();
    vec![violation(path, text, 0, "module-doc", message)]
}

// ---------------------------------------------------------------------------------------
// The tree

/// Every `.rs` file under `dir`, as paths relative to `root` with `/` separators.
fn rust_files(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("a directory entry").path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_dir() {
            if !(name.starts_with('.') || name == "target" || name == "node_modules") {
                rust_files(root, &path, out);
            }
        } else if name.ends_with(".rs") {
            let relative = path.strip_prefix(root).expect("under the root");
            let parts: Vec<_> = relative.iter().map(|p| p.to_string_lossy()).collect();
            out.push(parts.join("/"));
        }
    }
}

/// Checks `file` against every rule, leaving out the violations `allowed` (rule, files)
/// expects, and reporting a file `allowed` lists that no longer breaks its rule.
fn check_file(path: &str, text: &str, allowed: &[(&'static str, &[&str])]) -> Vec<Violation> {
    let checks: [fn(&str, &str) -> Vec<Violation>; 5] = [
        check_sql,
        check_core_io,
        check_static_state,
        check_api_imports,
        check_module_doc,
    ];
    let mut found: Vec<Violation> = checks.iter().flat_map(|check| check(path, text)).collect();
    for &(rule, files) in allowed {
        if files.contains(&path) {
            let before = found.len();
            found.retain(|v| v.rule != rule);
            if found.len() == before {
                found.push(Violation {
                    path: path.to_string(),
                    line: 1,
                    rule,
                    message: format!(
                        "allowed to break {rule}, but no longer does: take it off the list"
                    ),
                });
            }
        }
    }
    found
}

#[test]
fn the_tree_keeps_its_invariants() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace");
    let mut files = Vec::new();
    for package in PACKAGES {
        rust_files(root, &root.join(package), &mut files);
    }
    files.sort();
    // A walk that found nothing would pass; make sure it saw the tree.
    for known in [
        "core/src/lib.rs",
        "server/src/db/mod.rs",
        "tests/tests/tidy.rs",
    ] {
        assert!(files.iter().any(|f| f == known), "the walk missed {known}");
    }
    let allowed: &[(&'static str, &[&str])] = &[
        ("api-imports", API_IMPORT_ALLOWED_FOR_NOW),
        ("sql", SQL_ALLOWED),
    ];
    for (_, list) in allowed {
        for file in *list {
            assert!(
                files.iter().any(|f| f == file),
                "an allow-list names {file}, which is gone"
            );
        }
    }
    let mut found = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(root.join(file)).expect("a readable source file");
        found.extend(check_file(file, &text, allowed));
    }
    let report: Vec<String> = found.iter().map(Violation::to_string).collect();
    assert!(
        report.is_empty(),
        "{} broken:\n{}",
        report.len(),
        report.join("\n")
    );
}

// ---------------------------------------------------------------------------------------
// Each rule, broken once

/// The `file:line [rule]` of each violation.
fn lines(found: &[Violation]) -> Vec<String> {
    found
        .iter()
        .map(|v| format!("{}:{} [{}]", v.path, v.line, v.rule))
        .collect()
}

#[test]
fn sql_outside_db_is_found_in_strings_only() {
    let text = r##"//! Handlers.
// The select loop; SELECT in a comment is not SQL.
fn f() {
    let q = "SELECT id FROM users";
    let r = r#"UPDATE
        users SET name = 'a'"#;
    let ok = "select a field from the list; DELETE /api/v1/fields/{id}";
    let s = "\nPRAGMA integrity_check";
}
"##;
    let found = check_sql("server/src/pages/mod.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/pages/mod.rs:4 [sql]",
            "server/src/pages/mod.rs:5 [sql]",
            "server/src/pages/mod.rs:8 [sql]",
        ]
    );
    assert_eq!(check_sql("bridge/src/spool.rs", text).len(), 3);
    assert!(check_sql("server/src/db/users.rs", text).is_empty());
    assert!(check_sql("tests/tests/upgrade.rs", text).is_empty());
}

#[test]
fn io_in_the_core_is_found_in_code_only() {
    let text = r#"//! The job.
use rand::SeedableRng;
/// Time arrives on the inputs; the core never reads the Instant or a File.
fn f() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let s = "std::fs";
    let now = std::time::Instant::now();
    let r: u8 = rand::random();
    let ok: f64 = rng.random_range(0.0..1.0);
}
"#;
    let found = check_core_io("core/src/job.rs", text);
    assert_eq!(
        lines(&found),
        ["core/src/job.rs:7 [core-io]", "core/src/job.rs:8 [core-io]"]
    );
    assert!(found[0].message.contains("`Instant`"), "{}", found[0]);
    assert!(check_core_io("server/src/live/engine.rs", text).is_empty());
}

#[test]
fn mutable_statics_in_the_server_are_found() {
    let text = r#"//! State.
static NAMES: &[&str] = &["a"];
fn f(x: &'static str) {}
static HITS: std::sync::atomic::AtomicU64 = AtomicU64::new(0);
static CACHE: LazyLock<Mutex<Vec<u8>>> =
    LazyLock::new(Default::default);
static mut COUNT: u32 = 0;
const LIMIT: usize = 3;
thread_local! { static SEEN: Vec<u8> = Vec::new(); }
"#;
    let found = check_static_state("server/src/cache.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/cache.rs:4 [static-state]",
            "server/src/cache.rs:5 [static-state]",
            "server/src/cache.rs:7 [static-state]",
            "server/src/cache.rs:9 [static-state]",
        ]
    );
    assert!(check_static_state("tests/src/lib.rs", text).is_empty());
}

#[test]
fn api_imports_outside_the_api_are_found() {
    let text = r#"//! Pages.
use crate::{auth, db};
use crate::{db::{users, tokens}, api::users::sign_in};
/// Not `crate::api::users` itself, which is a comment.
fn f() { crate::api::jobs::load(); }
use crate::api_client;
"#;
    let found = check_api_imports("server/src/pages/mod.rs", text);
    assert_eq!(
        lines(&found),
        [
            "server/src/pages/mod.rs:3 [api-imports]",
            "server/src/pages/mod.rs:5 [api-imports]",
        ]
    );
    assert!(check_api_imports("server/src/api/jobs.rs", text).is_empty());
    assert!(check_api_imports("server/src/openapi.rs", text).is_empty());
    // The load tool has an `api` module of its own.
    assert!(check_api_imports("bench/src/office.rs", text).is_empty());
}

#[test]
fn a_file_without_a_module_doc_is_found() {
    let found = check_module_doc("bridge/src/line.rs", "\n//! Too late.\nfn f() {}\n");
    assert_eq!(lines(&found), ["bridge/src/line.rs:1 [module-doc]"]);
    let found = check_module_doc("core/src/lib.rs", "#![warn(missing_docs)]\n//! Core.\n");
    assert_eq!(lines(&found), ["core/src/lib.rs:1 [module-doc]"]);
    assert!(check_module_doc("core/src/units.rs", "//! Units.\n").is_empty());
}

#[test]
fn an_allowed_file_must_still_break_its_rule() {
    let allowed: &[(&'static str, &[&str])] = &[("api-imports", &["server/src/cli.rs"])];
    let breaking = "//! CLI.\nuse crate::api::users;\n";
    assert!(check_file("server/src/cli.rs", breaking, allowed).is_empty());
    let fixed = "//! CLI.\nuse crate::db::users;\n";
    let found = check_file("server/src/cli.rs", fixed, allowed);
    assert_eq!(lines(&found), ["server/src/cli.rs:1 [api-imports]"]);
    assert!(
        found[0].message.contains("take it off the list"),
        "{}",
        found[0]
    );
}

#[test]
fn masking_tells_strings_chars_lifetimes_and_comments_apart() {
    let text = r#"let a = '"'; let b: &'a str = "x // y"; /* c /* d */ e */ let c = '\'';
z"#;
    let masked = mask(text);
    let squeeze = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    assert_eq!(
        squeeze(&masked.code),
        "let a = ; let b: &'a str = ; let c = ; z"
    );
    assert_eq!(masked.code.lines().count(), 2);
    assert_eq!(squeeze(&masked.strings), "x // y");
}
