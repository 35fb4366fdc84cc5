//! Caption templates in HumanML3D's line format: several phrasings per action, each with its
//! `word/POS` tokens (lemmas for verbs and nouns, the action verb tagged `VERB`).

use super::actions::Action;

/// One phrasing: the sentence and its tokens; `{s}` stands for the side (`left`/`right`).
type Template = (&'static str, &'static str);

fn templates(action: Action) -> &'static [Template] {
    match action {
        Action::Walk => &[
            (
                "a person walks forward.",
                "a/DET person/NOUN walk/VERB forward/ADV",
            ),
            (
                "someone walks straight ahead at a steady pace.",
                "someone/PRON walk/VERB straight/ADV ahead/ADV at/ADP a/DET steady/ADJ pace/NOUN",
            ),
            (
                "the person walks a few steps forward and stops.",
                "the/DET person/NOUN walk/VERB a/DET few/ADJ step/NOUN forward/ADV and/CCONJ stop/VERB",
            ),
        ],
        Action::WalkBackward => &[
            (
                "a person walks backwards.",
                "a/DET person/NOUN walk/VERB backwards/ADV",
            ),
            (
                "someone walks backward slowly.",
                "someone/PRON walk/VERB backward/ADV slowly/ADV",
            ),
            (
                "the person walks back a few steps.",
                "the/DET person/NOUN walk/VERB back/ADV a/DET few/ADJ step/NOUN",
            ),
        ],
        Action::WalkCircle => &[
            (
                "a person walks in a circle.",
                "a/DET person/NOUN walk/VERB in/ADP a/DET circle/NOUN",
            ),
            (
                "someone walks around along a curved path.",
                "someone/PRON walk/VERB around/ADV along/ADP a/DET curved/ADJ path/NOUN",
            ),
            (
                "the person walks in a half circle.",
                "the/DET person/NOUN walk/VERB in/ADP a/DET half/ADJ circle/NOUN",
            ),
        ],
        Action::Run => &[
            (
                "a person runs forward.",
                "a/DET person/NOUN run/VERB forward/ADV",
            ),
            (
                "someone runs quickly straight ahead.",
                "someone/PRON run/VERB quickly/ADV straight/ADV ahead/ADV",
            ),
            (
                "the person runs a short distance and stops.",
                "the/DET person/NOUN run/VERB a/DET short/ADJ distance/NOUN and/CCONJ stop/VERB",
            ),
        ],
        Action::Jump => &[
            ("a person jumps.", "a/DET person/NOUN jump/VERB"),
            (
                "someone jumps up with both feet.",
                "someone/PRON jump/VERB up/ADP with/ADP both/DET foot/NOUN",
            ),
            (
                "the person jumps after crouching.",
                "the/DET person/NOUN jump/VERB after/ADP crouch/VERB",
            ),
        ],
        Action::Kick => &[
            (
                "a person kicks with the {s} leg.",
                "a/DET person/NOUN kick/VERB with/ADP the/DET {s}/ADJ leg/NOUN",
            ),
            (
                "someone kicks forward with their {s} foot.",
                "someone/PRON kick/VERB forward/ADV with/ADP their/PRON {s}/ADJ foot/NOUN",
            ),
            (
                "the person kicks something in front of them.",
                "the/DET person/NOUN kick/VERB something/PRON in/ADP front/NOUN of/ADP them/PRON",
            ),
        ],
        Action::Punch => &[
            (
                "a person punches with the {s} hand.",
                "a/DET person/NOUN punch/VERB with/ADP the/DET {s}/ADJ hand/NOUN",
            ),
            (
                "someone punches forward with the {s} fist.",
                "someone/PRON punch/VERB forward/ADV with/ADP the/DET {s}/ADJ fist/NOUN",
            ),
            (
                "the person punches the air in front of them.",
                "the/DET person/NOUN punch/VERB the/DET air/NOUN in/ADP front/NOUN of/ADP them/PRON",
            ),
        ],
        Action::Wave => &[
            (
                "a person waves with the {s} hand.",
                "a/DET person/NOUN wave/VERB with/ADP the/DET {s}/ADJ hand/NOUN",
            ),
            (
                "someone waves hello with the {s} hand.",
                "someone/PRON wave/VERB hello/INTJ with/ADP the/DET {s}/ADJ hand/NOUN",
            ),
            (
                "the person waves at someone.",
                "the/DET person/NOUN wave/VERB at/ADP someone/PRON",
            ),
        ],
        Action::Bow => &[
            ("a person bows.", "a/DET person/NOUN bow/VERB"),
            (
                "someone bows forward and stands back up.",
                "someone/PRON bow/VERB forward/ADV and/CCONJ stand/VERB back/ADV up/ADP",
            ),
            (
                "the person bows deeply at the waist.",
                "the/DET person/NOUN bow/VERB deeply/ADV at/ADP the/DET waist/NOUN",
            ),
        ],
        Action::Squat => &[
            (
                "a person squats down and stands up.",
                "a/DET person/NOUN squat/VERB down/ADP and/CCONJ stand/VERB up/ADP",
            ),
            (
                "someone squats with arms held forward.",
                "someone/PRON squat/VERB with/ADP arm/NOUN hold/VERB forward/ADV",
            ),
            ("the person squats.", "the/DET person/NOUN squat/VERB"),
        ],
        Action::RaiseArms => &[
            (
                "a person raises both arms.",
                "a/DET person/NOUN raise/VERB both/DET arm/NOUN",
            ),
            (
                "someone raises their arms above their head.",
                "someone/PRON raise/VERB their/PRON arm/NOUN above/ADP their/PRON head/NOUN",
            ),
            (
                "the person raises both arms up and lowers them.",
                "the/DET person/NOUN raise/VERB both/DET arm/NOUN up/ADP and/CCONJ lower/VERB them/PRON",
            ),
        ],
        Action::Throw => &[
            (
                "a person throws something with the {s} hand.",
                "a/DET person/NOUN throw/VERB something/PRON with/ADP the/DET {s}/ADJ hand/NOUN",
            ),
            (
                "someone throws a ball overhand.",
                "someone/PRON throw/VERB a/DET ball/NOUN overhand/ADV",
            ),
            (
                "the person throws forward after a windup.",
                "the/DET person/NOUN throw/VERB forward/ADV after/ADP a/DET windup/NOUN",
            ),
        ],
        Action::Kneel => &[
            (
                "a person kneels down on the {s} knee.",
                "a/DET person/NOUN kneel/VERB down/ADP on/ADP the/DET {s}/ADJ knee/NOUN",
            ),
            (
                "someone kneels and then gets back up.",
                "someone/PRON kneel/VERB and/CCONJ then/ADV get/VERB back/ADV up/ADP",
            ),
            (
                "the person kneels on one knee.",
                "the/DET person/NOUN kneel/VERB on/ADP one/NUM knee/NOUN",
            ),
        ],
        Action::Turn => &[
            (
                "a person turns around.",
                "a/DET person/NOUN turn/VERB around/ADV",
            ),
            (
                "someone turns in place.",
                "someone/PRON turn/VERB in/ADP place/NOUN",
            ),
            (
                "the person turns to face another direction.",
                "the/DET person/NOUN turn/VERB to/PART face/VERB another/DET direction/NOUN",
            ),
        ],
        Action::Sidestep => &[
            (
                "a person sidesteps to the {s}.",
                "a/DET person/NOUN sidestep/VERB to/ADP the/DET {s}/NOUN",
            ),
            (
                "someone sidesteps a few steps to their {s}.",
                "someone/PRON sidestep/VERB a/DET few/ADJ step/NOUN to/ADP their/PRON {s}/NOUN",
            ),
            (
                "the person sidesteps slowly to the {s}.",
                "the/DET person/NOUN sidestep/VERB slowly/ADV to/ADP the/DET {s}/NOUN",
            ),
        ],
        Action::SitDown => &[
            ("a person sits down.", "a/DET person/NOUN sit/VERB down/ADP"),
            (
                "someone sits down on a chair.",
                "someone/PRON sit/VERB down/ADP on/ADP a/DET chair/NOUN",
            ),
            (
                "the person sits down slowly.",
                "the/DET person/NOUN sit/VERB down/ADP slowly/ADV",
            ),
        ],
        Action::StandUp => &[
            ("a person stands up.", "a/DET person/NOUN stand/VERB up/ADP"),
            (
                "someone stands up from a chair.",
                "someone/PRON stand/VERB up/ADP from/ADP a/DET chair/NOUN",
            ),
            (
                "the person stands up after sitting.",
                "the/DET person/NOUN stand/VERB up/ADP after/ADP sit/VERB",
            ),
        ],
        Action::WalkThenJump => &[
            (
                "a person walks forward and then jumps.",
                "a/DET person/NOUN walk/VERB forward/ADV and/CCONJ then/ADV jump/VERB",
            ),
            (
                "someone walks a few steps then jumps.",
                "someone/PRON walk/VERB a/DET few/ADJ step/NOUN then/ADV jump/VERB",
            ),
        ],
        Action::WalkThenTurn => &[
            (
                "a person walks forward and turns around.",
                "a/DET person/NOUN walk/VERB forward/ADV and/CCONJ turn/VERB around/ADV",
            ),
            (
                "someone walks ahead then turns.",
                "someone/PRON walk/VERB ahead/ADV then/ADV turn/VERB",
            ),
        ],
    }
}

/// The caption lines of a clip (`caption#tokens#0.0#0.0`), with `side` (0 left, 1 right)
/// filled in. The first line is the manifest's caption.
pub fn caption_lines(action: Action, side: usize) -> Vec<String> {
    let word = if side == 0 { "left" } else { "right" };
    templates(action)
        .iter()
        .map(|(text, tokens)| {
            format!(
                "{}#{}#0.0#0.0",
                text.replace("{s}", word),
                tokens.replace("{s}", word)
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::actions::ACTIONS;

    #[test]
    fn the_first_verb_of_every_caption_is_the_action_word() {
        for action in ACTIONS {
            for line in caption_lines(action, 1) {
                let tokens = line.split('#').nth(1).unwrap();
                let verb = tokens
                    .split(' ')
                    .find_map(|t| t.strip_suffix("/VERB"))
                    .unwrap();
                assert_eq!(verb, action.word(), "{line}");
                assert_eq!(line.split('#').count(), 4);
            }
        }
    }
}
