//! A take's shape names matched to a rig's across the conventions that ARKit takes and rigs are
//! written in: `EyeBlinkLeft` (Live Link Face), `eyeBlinkLeft` (Apple's ARKit), `eyeBlink_L`
//! (ICT-FaceKit), `eyeBlinkL`, `EyeBlink.L` (Blender).

use serde::Serialize;

/// How one take shape found its rig shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Matched {
    /// The same name.
    Exact,
    /// The same name but for letter case.
    Case,
    /// The same shape and side under another side convention (`Left`, `_L`, `L`, `.L`).
    Convention,
    /// One shape of the take drives both halves a rig splits it into (`BrowInnerUp` onto
    /// `browInnerUp_L` and `browInnerUp_R`).
    Halves,
}

/// The take's shapes against the rig's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NameMatch {
    /// `(take shape, rig shape, how)`, one row per rig shape driven, in the take's order.
    pub pairs: Vec<(usize, usize, Matched)>,
    /// Take shapes that drive no rig shape.
    pub unmatched_take: Vec<usize>,
    /// Rig shapes no take shape drives.
    pub unmatched_rig: Vec<usize>,
}

impl NameMatch {
    /// Rig weights (`rig` shapes long) from one frame of take weights; shapes not driven take
    /// `rest`'s value.
    pub fn rig_weights(&self, take: &[f32], rest: &[f32]) -> Vec<f32> {
        let mut out = rest.to_vec();
        for &(t, r, _) in &self.pairs {
            out[r] = take[t];
        }
        out
    }
}

/// The side a name ends in, and the name without it, lowercased.
fn split_side(name: &str) -> (String, Option<char>) {
    let lower = name.to_ascii_lowercase();
    for (suffix, side) in [("left", 'L'), ("right", 'R')] {
        if let Some(stem) = lower.strip_suffix(suffix).filter(|s| !s.is_empty()) {
            return (stem.trim_end_matches(['_', '.', '-']).to_string(), Some(side));
        }
    }
    for (suffixes, side) in [(["_l", ".l", "-l"], 'L'), (["_r", ".r", "-r"], 'R')] {
        if let Some(stem) = suffixes.iter().find_map(|s| lower.strip_suffix(s)).filter(|s| !s.is_empty()) {
            return (stem.to_string(), Some(side));
        }
    }
    // A bare capital `L` or `R` after a lower-case letter: `eyeBlinkL`.
    let b = name.as_bytes();
    if b.len() > 1 && b[b.len() - 2].is_ascii_lowercase() && matches!(b[b.len() - 1], b'L' | b'R') {
        return (lower[..lower.len() - 1].to_string(), Some(b[b.len() - 1] as char));
    }
    (lower, None)
}

/// Whether take shape `t` and rig shape `r` match at one stage of [`match_names`].
type Same<'a> = &'a dyn Fn(usize, usize) -> bool;

/// Matches `take` names to `rig` names: exact first, then ignoring case, then by the side
/// conventions, then a sideless take shape onto a rig's two halves. Each rig shape is driven by
/// at most one take shape; the first in those stages wins.
pub fn match_names(take: &[String], rig: &[String]) -> NameMatch {
    let mut by_rig: Vec<Option<(usize, Matched)>> = vec![None; rig.len()];
    let mut used = vec![false; take.len()];
    let take_keys: Vec<(String, Option<char>)> = take.iter().map(|n| split_side(n)).collect();
    let rig_keys: Vec<(String, Option<char>)> = rig.iter().map(|n| split_side(n)).collect();
    let stages: [(Matched, Same); 4] = [
        (Matched::Exact, &|t, r| take[t] == rig[r]),
        (Matched::Case, &|t, r| take[t].eq_ignore_ascii_case(&rig[r])),
        (Matched::Convention, &|t, r| take_keys[t] == rig_keys[r]),
        (Matched::Halves, &|t, r| {
            take_keys[t].1.is_none() && rig_keys[r].1.is_some() && take_keys[t].0 == rig_keys[r].0
        }),
    ];
    for (how, same) in stages {
        for (t, used) in used.iter_mut().enumerate() {
            if *used {
                continue;
            }
            for (r, driven) in by_rig.iter_mut().enumerate() {
                if driven.is_none() && same(t, r) {
                    *driven = Some((t, how));
                    *used = true;
                    // Halves: a take shape drives every rig half of its name.
                    if how != Matched::Halves {
                        break;
                    }
                }
            }
        }
    }
    let mut pairs: Vec<(usize, usize, Matched)> =
        by_rig.iter().enumerate().filter_map(|(r, b)| b.map(|(t, how)| (t, r, how))).collect();
    pairs.sort_by_key(|&(t, r, _)| (t, r));
    NameMatch {
        pairs,
        unmatched_take: (0..take.len()).filter(|&t| !used[t]).collect(),
        unmatched_rig: (0..rig.len()).filter(|&r| by_rig[r].is_none()).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(s: &[&str]) -> Vec<String> {
        s.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn live_link_names_find_ict_shapes() {
        let take = names(&["EyeBlinkLeft", "JawOpen", "MouthLeft", "BrowInnerUp", "TongueOut", "mouthClose"]);
        let rig = names(&[
            "eyeBlink_L",
            "jawOpen",
            "mouthLeft",
            "mouthRight",
            "browInnerUp_L",
            "browInnerUp_R",
            "mouthClose",
        ]);
        let m = match_names(&take, &rig);
        assert_eq!(
            m.pairs,
            [
                (0, 0, Matched::Convention),
                (1, 1, Matched::Case),
                (2, 2, Matched::Case),
                (3, 4, Matched::Halves),
                (3, 5, Matched::Halves),
                (5, 6, Matched::Exact)
            ]
        );
        assert_eq!(m.unmatched_take, [4]);
        assert_eq!(m.unmatched_rig, [3]);
        let w = m.rig_weights(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], &[0.0; 7]);
        assert_eq!(w, [0.1, 0.2, 0.3, 0.0, 0.4, 0.4, 0.6]);
    }

    #[test]
    fn side_conventions() {
        for (a, b) in [("eyeBlinkL", "EyeBlinkLeft"), ("EyeBlink.L", "eyeBlink_L"), ("cheek-r", "CheekRight")] {
            assert_eq!(split_side(a), split_side(b), "{a} {b}");
        }
        assert_eq!(split_side("jawOpen"), ("jawopen".into(), None));
        assert_eq!(split_side("Left"), ("left".into(), None));
    }
}
