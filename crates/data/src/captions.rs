//! HumanML3D caption files: `texts/<id>.txt`, one `caption#tokens#start#end` line per
//! description. `tokens` is a space-separated list of `word/POS` pairs (lemmas for verbs and
//! nouns); `start`/`end` are seconds of the motion that the description covers (`0#0`: all of it).
//!
//! Also: the action word (the first `VERB` token), the paper's simplified text
//! "a person [action word]" in the third person, and left/right mirroring of a caption.

use std::path::Path;

use crate::error::DataError;

/// Frames per second of HumanML3D; the `start`/`end` tags are seconds at this rate.
pub use motion::FPS;

/// One parsed caption line.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptionLine {
    /// The description as written.
    pub caption: String,
    /// `(word, part of speech)` pairs.
    pub tokens: Vec<(String, String)>,
    /// First second covered (0 with `end` 0: the whole motion).
    pub start: f32,
    /// Last second covered.
    pub end: f32,
    /// Line number in its file, from 1.
    pub line: usize,
}

impl CaptionLine {
    /// Whether the line describes the whole motion (`start` and `end` both 0).
    pub fn whole(&self) -> bool {
        self.start == 0.0 && self.end == 0.0
    }

    /// The covered frames `[⌊start·20⌋, ⌊end·20⌋)`, as the official loader crops them; `None`
    /// for a whole-motion line.
    pub fn frames(&self) -> Option<(usize, usize)> {
        (!self.whole()).then(|| {
            (
                (self.start * FPS).floor() as usize,
                (self.end * FPS).floor() as usize,
            )
        })
    }

    /// The action word: the lemma of the first token tagged `VERB`, lower case.
    pub fn action_word(&self) -> Option<String> {
        self.tokens
            .iter()
            .find(|(_, pos)| pos == "VERB")
            .map(|(w, _)| w.to_lowercase())
    }
}

/// Parses line number `line` (from 1) of `file`; errors name both. A line whose start is not
/// before its end parses: the reader counts it as a skipped segment.
pub fn parse_caption_line(text: &str, file: &Path, line: usize) -> Result<CaptionLine, DataError> {
    let bad = |message: String| DataError::Caption {
        file: file.to_path_buf(),
        line,
        message,
    };
    let fields: Vec<&str> = text.split('#').collect();
    if fields.len() != 4 {
        return Err(bad(format!(
            "expected 4 '#'-separated fields caption#tokens#start#end, found {}",
            fields.len()
        )));
    }
    let tokens = fields[1]
        .split_whitespace()
        .map(|t| {
            t.rsplit_once('/')
                .map(|(w, p)| (w.to_string(), p.to_string()))
                .ok_or_else(|| bad(format!("token {t:?} is not word/POS")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let tag = |name: &str, text: &str| -> Result<f32, DataError> {
        let v: f32 = text
            .trim()
            .parse()
            .map_err(|_| bad(format!("{name} tag {text:?} is not a number")))?;
        // HumanML3D writes `nan` for untagged lines and reads it as 0
        Ok(if v.is_nan() { 0.0 } else { v })
    };
    let (start, end) = (tag("start", fields[2])?, tag("end", fields[3])?);
    if start < 0.0 || end < 0.0 || start.is_infinite() || end.is_infinite() {
        return Err(bad(format!(
            "start {start} / end {end}: expected seconds ≥ 0"
        )));
    }
    Ok(CaptionLine {
        caption: fields[0].trim().to_string(),
        tokens,
        start,
        end,
        line,
    })
}

/// Reads and parses a caption file; blank lines are ignored. Errors name the file and line.
pub fn read_caption_file(path: &Path) -> Result<Vec<CaptionLine>, DataError> {
    let text = std::fs::read_to_string(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| parse_caption_line(l.trim_end(), path, i + 1))
        .collect()
}

/// The third-person singular of an English verb lemma: `kick` → `kicks`, `punch` → `punches`,
/// `carry` → `carries`, `go` → `goes`, `be` → `is`, `have` → `has`.
pub fn third_person(verb: &str) -> String {
    match verb {
        "be" => return "is".into(),
        "have" => return "has".into(),
        _ => {}
    }
    let vowel = |c: char| "aeiou".contains(c);
    let mut chars = verb.chars().rev();
    let (last, before) = (chars.next(), chars.next());
    let sibilant = ["s", "sh", "ch", "x", "z"]
        .iter()
        .any(|e| verb.ends_with(e));
    match (last, before) {
        _ if sibilant => format!("{verb}es"),
        (Some('o'), Some(b)) if !vowel(b) => format!("{verb}es"),
        (Some('y'), Some(b)) if !vowel(b) => format!("{}ies", &verb[..verb.len() - 1]),
        _ => format!("{verb}s"),
    }
}

/// The paper's simplified text for an action word: `"a person kicks"`. Free text (more than
/// one word, e.g. a storyboard's `"kicks twice"`) is taken as written: `"a person kicks twice"`.
pub fn simplified_text(action: &str) -> String {
    let action = action.trim();
    match action.contains(char::is_whitespace) {
        true => format!("a person {action}"),
        false => format!("a person {}", third_person(action)),
    }
}

/// Swaps the words that a left/right mirror inverts, keeping case:
/// `left` ↔ `right`, `clockwise` ↔ `counterclockwise` (`anticlockwise` and
/// `counter-clockwise` become `clockwise`). Applied to whole lines, so the caption and its
/// `word/POS` tokens change together.
pub fn mirror_caption_line(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut word = String::new();
    let flush = |word: &mut String, out: &mut String| {
        out.push_str(&swap_word(word));
        word.clear();
    };
    for ch in line.chars() {
        if ch.is_alphabetic() || (ch == '-' && !word.is_empty()) {
            word.push(ch);
        } else {
            flush(&mut word, &mut out);
            out.push(ch);
        }
    }
    flush(&mut word, &mut out);
    out
}

fn swap_word(word: &str) -> String {
    let lower = word.to_lowercase();
    let swapped = match lower.as_str() {
        "left" => "right",
        "right" => "left",
        "clockwise" => "counterclockwise",
        "counterclockwise" | "counter-clockwise" | "anticlockwise" | "anti-clockwise" => {
            "clockwise"
        }
        _ => return word.to_string(),
    };
    match_case(word, swapped)
}

fn match_case(original: &str, replacement: &str) -> String {
    if original
        .chars()
        .all(|c| !c.is_alphabetic() || c.is_uppercase())
    {
        replacement.to_uppercase()
    } else if original.chars().next().is_some_and(char::is_uppercase) {
        let mut c = replacement.chars();
        c.next()
            .map(|f| f.to_uppercase().chain(c).collect())
            .unwrap_or_default()
    } else {
        replacement.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lines_and_finds_the_action_word() {
        let l = parse_caption_line(
            "a man kicks with his left leg.#a/DET man/NOUN kick/VERB with/ADP his/DET left/ADJ leg/NOUN#1.5#4.25",
            Path::new("t"),
            1,
        )
        .unwrap();
        assert_eq!(l.caption, "a man kicks with his left leg.");
        assert_eq!(l.action_word().as_deref(), Some("kick"));
        assert_eq!(l.frames(), Some((30, 85)));
        let w = parse_caption_line("x#a/DET#nan#nan", Path::new("t"), 2).unwrap();
        assert!(w.whole() && w.action_word().is_none() && w.frames().is_none());
    }

    #[test]
    fn malformed_lines_name_the_place() {
        for (line, needle) in [
            ("no fields", "4 '#'-separated"),
            ("a#b/X#0#x", "end tag"),
            ("a#bad#0#0", "word/POS"),
            ("a#b/X#-1#2.0", "expected seconds"),
        ] {
            let e = parse_caption_line(line, Path::new("texts/1.txt"), 7)
                .unwrap_err()
                .to_string();
            assert!(e.contains("texts/1.txt:7") && e.contains(needle), "{e}");
        }
    }

    #[test]
    fn third_person_forms() {
        for (v, s) in [
            ("kick", "kicks"),
            ("punch", "punches"),
            ("wash", "washes"),
            ("box", "boxes"),
            ("go", "goes"),
            ("carry", "carries"),
            ("play", "plays"),
            ("be", "is"),
            ("have", "has"),
            ("squat", "squats"),
        ] {
            assert_eq!(third_person(v), s);
        }
        assert_eq!(simplified_text("kick"), "a person kicks");
        assert_eq!(simplified_text(" kicks twice"), "a person kicks twice");
    }

    #[test]
    fn swaps_sides_in_caption_and_tokens() {
        let line = "a person kicks with the Left leg, then turns clockwise#a/DET person/NOUN kick/VERB with/ADP the/DET left/ADJ leg/NOUN#0.0#0.0";
        let m = mirror_caption_line(line);
        assert_eq!(
            m,
            "a person kicks with the Right leg, then turns counterclockwise#a/DET person/NOUN kick/VERB with/ADP the/DET right/ADJ leg/NOUN#0.0#0.0"
        );
        assert_eq!(
            mirror_caption_line("RIGHT, anticlockwise; upright"),
            "LEFT, clockwise; upright"
        );
    }
}
