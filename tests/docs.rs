//! The documentation stays true: every relative link and image in `README.md` and `docs/`
//! resolves to a file and every `#anchor` to a heading, and `docs/cli.md` is the binary's own
//! help (`S2A_BLESS=1 cargo test --test docs` rewrites it).

// the shared helpers hold more than these tests call
#[allow(dead_code)]
mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use common::{repo, s2a};

/// `README.md` and every Markdown file under `docs/`.
fn pages(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for path in entries {
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|x| x == "md") {
                out.push(path);
            }
        }
    }
    let mut out = vec![root.join("README.md")];
    walk(&root.join("docs"), &mut out);
    out
}

/// `text` without fenced code blocks and inline code spans, where links are not links.
fn prose(text: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            out.push('\n');
            continue;
        }
        if !fenced {
            let mut in_code = false;
            for c in line.chars() {
                if c == '`' {
                    in_code = !in_code;
                } else if !in_code {
                    out.push(c);
                }
            }
        }
        out.push('\n');
    }
    out
}

/// The targets of the Markdown links and images `[text](target)` and `<img src="target">` of
/// `text`.
fn link_targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let end = after.find([')', ' ', '\n']).unwrap_or(after.len());
        out.push(after[..end].to_string());
        rest = &after[end..];
    }
    let mut rest = text;
    while let Some(i) = rest.find("src=\"") {
        let after = &rest[i + 5..];
        let end = after.find('"').unwrap_or(after.len());
        out.push(after[..end].to_string());
        rest = &after[end..];
    }
    out
}

/// GitHub's anchor of a heading: lower case, spaces to hyphens, punctuation other than `-`
/// and `_` dropped, links and emphasis reduced to their text.
fn slug(heading: &str) -> String {
    let mut text = String::new();
    let mut chars = heading.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            // a link's target is not part of its text
            ']' if chars.peek() == Some(&'(') => {
                for d in chars.by_ref() {
                    if d == ')' {
                        break;
                    }
                }
            }
            _ => text.push(c),
        }
    }
    text.trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The heading anchors of the Markdown file `path` (repeats numbered `-1`, `-2`, … as GitHub
/// does), and the explicit `<a id="…">` / `<a name="…">` ones.
fn anchors(path: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut seen: BTreeSet<String> = BTreeSet::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let hashes = line.chars().take_while(|&c| c == '#').count();
        if (1..=6).contains(&hashes) && line[hashes..].starts_with(' ') {
            let base = slug(line[hashes..].trim().trim_end_matches('#'));
            let mut anchor = base.clone();
            let mut n = 0;
            while seen.contains(&anchor) {
                n += 1;
                anchor = format!("{base}-{n}");
            }
            seen.insert(anchor);
        }
        for key in ["<a id=\"", "<a name=\""] {
            if let Some(i) = line.find(key) {
                let rest = &line[i + key.len()..];
                seen.insert(rest[..rest.find('"').unwrap_or(0)].to_string());
            }
        }
    }
    seen
}

/// Every broken relative link of the pages under `root`: `page: target (why)`.
fn broken_links(root: &Path) -> Vec<String> {
    let mut broken = Vec::new();
    let mut headings: BTreeMap<PathBuf, BTreeSet<String>> = BTreeMap::new();
    for page in pages(root) {
        let text = prose(&std::fs::read_to_string(&page).unwrap());
        for target in link_targets(&text) {
            if target.contains("://") || target.starts_with("mailto:") || target.is_empty() {
                continue;
            }
            let (file, anchor) = target.split_once('#').unwrap_or((&target, ""));
            let resolved = match file {
                "" => page.clone(),
                f => page.parent().unwrap().join(f),
            };
            let name = page
                .strip_prefix(root)
                .unwrap_or(&page)
                .display()
                .to_string();
            if !resolved.exists() {
                broken.push(format!("{name}: {target} (no such file)"));
            } else if !anchor.is_empty()
                && resolved.extension().is_some_and(|x| x == "md")
                && !headings
                    .entry(resolved.clone())
                    .or_insert_with(|| anchors(&resolved))
                    .contains(anchor)
            {
                broken.push(format!("{name}: {target} (no such heading)"));
            }
        }
    }
    broken
}

#[test]
fn every_link_and_image_of_the_docs_resolves() {
    let broken = broken_links(&repo());
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn the_link_check_finds_a_missing_file_and_a_missing_heading() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("docs/results")).unwrap();
    std::fs::write(dir.path().join("docs/results/t.png"), b"png").unwrap();
    std::fs::write(
        dir.path().join("docs/page.md"),
        "# A page\n\n## Storyboard format: `animate`\n\n## Storyboard format: `animate`\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("README.md"),
        "# Title\n\n[ok](docs/page.md#storyboard-format-animate) \
         [ok](docs/page.md#storyboard-format-animate-1) ![ok](docs/results/t.png) \
         [ok](#title) [web](https://example.org/x) `[code](not/a/link.md)`\n\n\
         [gone](docs/missing.md) ![gone](docs/results/gone.png) [bad](docs/page.md#nowhere)\n",
    )
    .unwrap();
    assert_eq!(
        broken_links(dir.path()),
        [
            "README.md: docs/missing.md (no such file)",
            "README.md: docs/results/gone.png (no such file)",
            "README.md: docs/page.md#nowhere (no such heading)",
        ]
    );
}

/// The help text of `s2a ARGS --help`.
fn help(args: &[&str]) -> String {
    let mut all = args.to_vec();
    all.push("--help");
    let out = s2a(&all);
    assert!(out.status.success(), "s2a {all:?}");
    String::from_utf8(out.stdout).unwrap()
}

/// The subcommands `s2a --help` lists (without `help`).
fn subcommands(top: &str) -> Vec<String> {
    top.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter(|l| l.starts_with("  ") && !l.starts_with("   "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|name| name != "help")
        .collect()
}

/// The command-line reference: `s2a --help` and every subcommand's, as Markdown.
fn cli_reference() -> String {
    let top = help(&[]);
    let mut md = String::from(
        "# The `s2a` command line\n\n\
         Generated from the binary's own help by `S2A_BLESS=1 cargo test --test docs`; the test \
         command fails when this page and the binary differ.\n\n",
    );
    let commands = subcommands(&top);
    for name in &commands {
        md.push_str(&format!("- [`s2a {name}`](#s2a-{name})\n"));
    }
    md.push_str(&format!("\n## `s2a`\n\n```text\n{}```\n", top));
    for name in &commands {
        md.push_str(&format!(
            "\n## `s2a {name}`\n\n```text\n{}```\n",
            help(&[name])
        ));
    }
    md
}

#[test]
fn docs_cli_md_is_the_binarys_help() {
    let page = repo().join("docs/cli.md");
    let now = cli_reference();
    assert!(
        subcommands(&help(&[])).len() >= 20,
        "the subcommand list was not parsed"
    );
    if std::env::var_os("S2A_BLESS").is_some() {
        std::fs::write(&page, &now).unwrap();
    }
    let written = std::fs::read_to_string(&page)
        .unwrap_or_else(|e| panic!("{}: {e} (S2A_BLESS=1 writes it)", page.display()));
    assert!(
        written == now,
        "docs/cli.md differs from the binary's help; run S2A_BLESS=1 cargo test --test docs \
         and commit it"
    );
}
