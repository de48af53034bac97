//! Docs that cannot rot: every relative link and `#anchor` in README.md and
//! docs/ resolves inside the repository, and every `hhma …` (and `hhma-sim`,
//! `hhma-uav`, `hhma-usv`, `hhma-uuv`) command line in a fenced shell block
//! parses with the current CLI. Parsing only: the binaries run with
//! `HHMA_PARSE_ONLY` set, which exits after clap has read the flags.

use pulldown_cmark::{CodeBlockKind, Event, Parser, Tag, TagEnd};
use std::collections::{BTreeSet, HashMap};
use std::path::{Component, Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// README.md and every Markdown file under docs/, sorted.
fn doc_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "md") {
                out.push(path);
            }
        }
    }
    let mut files = vec![root().join("README.md")];
    walk(&root().join("docs"), &mut files);
    files.sort();
    files
}

/// What one page holds for this test.
#[derive(Default)]
struct Page {
    /// Link and image targets, as written.
    links: Vec<String>,
    /// The anchors its headings get, as a code host renders them.
    anchors: BTreeSet<String>,
    /// The lines of its fenced shell blocks (`sh`, `bash`, `console`, `shell`;
    /// untagged blocks are diagrams and listings).
    shell: Vec<String>,
}

fn read_page(path: &Path) -> Page {
    let text = std::fs::read_to_string(path).unwrap();
    let mut page = Page::default();
    let mut heading: Option<String> = None;
    let mut shell: Option<String> = None;
    let mut seen: HashMap<String, usize> = HashMap::new();
    for event in Parser::new_ext(&text, pulldown_cmark::Options::ENABLE_TABLES) {
        match event {
            Event::Start(Tag::Link { dest_url, .. } | Tag::Image { dest_url, .. }) => {
                page.links.push(dest_url.into_string())
            }
            Event::Start(Tag::Heading { .. }) => heading = Some(String::new()),
            Event::End(TagEnd::Heading(_)) => {
                let slug = slug(&heading.take().unwrap_or_default());
                let n = seen.entry(slug.clone()).or_insert(0);
                page.anchors.insert(match *n {
                    0 => slug.clone(),
                    k => format!("{slug}-{k}"),
                });
                *n += 1;
            }
            Event::Start(Tag::CodeBlock(CodeBlockKind::Fenced(lang)))
                if matches!(&*lang, "sh" | "bash" | "console" | "shell") =>
            {
                shell = Some(String::new())
            }
            Event::End(TagEnd::CodeBlock) => {
                if let Some(block) = shell.take() {
                    page.shell.extend(command_lines(&block));
                }
            }
            Event::Text(t) | Event::Code(t) => {
                if let Some(h) = heading.as_mut() {
                    h.push_str(&t);
                } else if let Some(s) = shell.as_mut() {
                    s.push_str(&t);
                }
            }
            _ => {}
        }
    }
    page
}

/// A heading's anchor as GitHub makes it: lower case, spaces to `-`,
/// punctuation other than `-` and `_` dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// A block's lines with `\` continuations joined and a leading `$ ` dropped.
fn command_lines(block: &str) -> Vec<String> {
    let mut lines = Vec::new();
    let mut pending = String::new();
    for line in block.lines() {
        let line = line.trim();
        let line = line.strip_prefix("$ ").unwrap_or(line);
        if let Some(head) = line.strip_suffix('\\') {
            pending.push_str(head.trim_end());
            pending.push(' ');
        } else {
            pending.push_str(line);
            lines.push(std::mem::take(&mut pending));
        }
    }
    lines
}

/// The `hhma*` invocations of one shell line: split as a shell splits words,
/// cut at a comment, at `&&`, `||`, `|`, `;` and `&`, without redirections and
/// leading `VAR=value` assignments.
fn invocations(line: &str) -> Vec<Vec<String>> {
    let Some(words) = shlex::split(line) else {
        return vec![vec!["<unbalanced quotes>".into(), line.into()]];
    };
    let mut commands = vec![Vec::new()];
    let mut words = words.into_iter();
    while let Some(w) = words.next() {
        match w.as_str() {
            w if w.starts_with('#') => break,
            "&&" | "||" | "|" | ";" | "&" => commands.push(Vec::new()),
            ">" | ">>" | "2>" | "<" => {
                words.next();
            }
            _ => commands.last_mut().unwrap().push(w),
        }
    }
    commands
        .into_iter()
        .map(|c| {
            c.into_iter()
                .skip_while(|w| w.contains('=') && !w.starts_with('-'))
                .collect::<Vec<_>>()
        })
        .filter(|c| c.first().is_some_and(|w| binary(w).is_some()))
        .collect()
}

/// The built binary a command's first word names, if it is one of ours.
fn binary(word: &str) -> Option<&'static str> {
    match word {
        "hhma" => Some(env!("CARGO_BIN_EXE_hhma")),
        "hhma-sim" => Some(env!("CARGO_BIN_EXE_hhma-sim")),
        "hhma-uav" => Some(env!("CARGO_BIN_EXE_hhma-uav")),
        "hhma-usv" => Some(env!("CARGO_BIN_EXE_hhma-usv")),
        "hhma-uuv" => Some(env!("CARGO_BIN_EXE_hhma-uuv")),
        _ => None,
    }
}

/// Why `link` on page `from` does not resolve, if it does not.
fn broken(from: &Path, link: &str, anchors: &HashMap<PathBuf, BTreeSet<String>>) -> Option<String> {
    if link.contains("://") || link.starts_with("mailto:") {
        return None;
    }
    let (path, anchor) = link.split_once('#').unwrap_or((link, ""));
    let target = if path.is_empty() {
        from.to_path_buf()
    } else {
        let joined = from.parent().unwrap().join(path);
        // Lexically: a link may not leave the repository.
        let mut resolved = PathBuf::new();
        for c in joined.components() {
            match c {
                Component::ParentDir => {
                    resolved.pop();
                }
                Component::CurDir => {}
                c => resolved.push(c),
            }
        }
        if !resolved.starts_with(root()) {
            return Some(format!("{link}: leaves the repository"));
        }
        if !resolved.exists() {
            return Some(format!("{link}: {} does not exist", resolved.display()));
        }
        resolved
    };
    if anchor.is_empty() {
        return None;
    }
    match anchors.get(&target) {
        Some(known) if known.contains(anchor) => None,
        Some(_) => Some(format!(
            "{link}: no heading makes #{anchor} in {}",
            target.display()
        )),
        None => Some(format!(
            "{link}: #{anchor} points into {}, which is not a docs page",
            target.display()
        )),
    }
}

#[test]
fn every_relative_link_and_anchor_in_the_docs_resolves() {
    let pages: Vec<(PathBuf, Page)> = doc_files()
        .into_iter()
        .map(|f| {
            let page = read_page(&f);
            (f, page)
        })
        .collect();
    let anchors: HashMap<PathBuf, BTreeSet<String>> = pages
        .iter()
        .map(|(f, p)| (f.clone(), p.anchors.clone()))
        .collect();
    let mut checked = 0;
    let mut bad = Vec::new();
    for (file, page) in &pages {
        for link in &page.links {
            checked += 1;
            if let Some(why) = broken(file, link, &anchors) {
                bad.push(format!(
                    "{}: {why}",
                    file.strip_prefix(root()).unwrap().display()
                ));
            }
        }
    }
    assert!(
        checked > 20,
        "only {checked} links found: is the parser reading the pages?"
    );
    assert!(
        bad.is_empty(),
        "{} broken links:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn every_hhma_command_line_in_the_docs_parses() {
    let mut checked = 0;
    let mut bad = Vec::new();
    for file in doc_files() {
        let name = file.strip_prefix(root()).unwrap().display().to_string();
        for line in read_page(&file).shell {
            for words in invocations(&line) {
                checked += 1;
                let Some(bin) = binary(&words[0]) else {
                    bad.push(format!("{name}: {line}: unbalanced quotes"));
                    continue;
                };
                let out = Command::new(bin)
                    .args(&words[1..])
                    .current_dir(root())
                    .env("HHMA_PARSE_ONLY", "1")
                    .output()
                    .expect("the binary runs");
                if !out.status.success() {
                    let err = String::from_utf8_lossy(&out.stderr);
                    let first = err.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
                    bad.push(format!("{name}: `{line}`: {first}"));
                }
            }
        }
    }
    assert!(checked > 20, "only {checked} hhma command lines found");
    assert!(
        bad.is_empty(),
        "{} command lines do not parse:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn the_checker_itself_reads_links_anchors_and_command_lines() {
    // Guards the two tests above against passing because they read nothing.
    assert_eq!(slug("The Bayesian planner"), "the-bayesian-planner");
    assert_eq!(slug("`hhma run`: over Zenoh"), "hhma-run-over-zenoh");
    assert_eq!(
        invocations("RUST_LOG=info hhma eval --planner rl  # Table II && more"),
        vec![vec!["hhma", "eval", "--planner", "rl"]]
    );
    assert_eq!(
        invocations("bash scripts/demo.sh && hhma-sim --listen tcp/0.0.0.0:7447 > log").len(),
        1
    );
    assert_eq!(
        invocations("hhma-sim --run r1 &   # and the agents"),
        vec![vec!["hhma-sim", "--run", "r1"]]
    );
    assert_eq!(
        command_lines("hhma eval \\\n  --episodes 3\nls"),
        ["hhma eval --episodes 3", "ls"]
    );
    let fixed = HashMap::from([(root().join("README.md"), BTreeSet::from(["a".to_string()]))]);
    let readme = root().join("README.md");
    assert!(broken(&readme, "README.md#a", &fixed).is_none());
    assert!(broken(&readme, "#b", &fixed).is_some());
    assert!(broken(&readme, "no-such-file.md", &fixed).is_some());
    assert!(broken(&readme, "../outside.md", &fixed).is_some());
}
