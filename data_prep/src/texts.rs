//! Caption handling needed at preparation time: mirroring a caption file for an `M` clip.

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
