//! How the capture's motion is carried onto the mesh: the actor's neutral pose (`[neutral]`) and
//! how marker displacements are scaled onto a face of other proportions (`[transfer]`).

use serde::{Deserialize, Serialize};

/// Where the actor holds a neutral face, in seconds into the take.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Neutral {
    /// The frame nearest this time.
    At(f64),
    /// Every frame from the first to the second time, averaged.
    Span(f64, f64),
}

impl std::fmt::Display for Neutral {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Neutral::At(t) => write!(f, "{t} s"),
            Neutral::Span(a, b) => write!(f, "{a}..{b} s"),
        }
    }
}

impl std::str::FromStr for Neutral {
    type Err = String;

    /// `T` or `T0..T1`, seconds.
    fn from_str(s: &str) -> std::result::Result<Neutral, String> {
        let time = |x: &str| -> std::result::Result<f64, String> {
            match x.trim().parse::<f64>() {
                Ok(t) if t.is_finite() && t >= 0.0 => Ok(t),
                _ => Err(format!("'{s}' is not a time in seconds (T, or T0..T1 for a still span)")),
            }
        };
        match s.split_once("..") {
            Some((a, b)) => {
                let (a, b) = (time(a)?, time(b)?);
                if b < a {
                    return Err(format!("the neutral span '{s}' ends before it starts"));
                }
                Ok(Neutral::Span(a, b))
            }
            None => Ok(Neutral::At(time(s)?)),
        }
    }
}

/// How a marker displacement in the capture is scaled onto the mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransferScale {
    /// The capture-to-mesh similarity's one scale for the whole face.
    #[default]
    Similarity,
    /// Per region, the ratio of the mesh's bound-vertex spread to the actor's marker spread, so a
    /// wider mouth or a longer chin moves more.
    Region,
}

/// How far markers sit off the skin, along the surface normal (`[offset]`, millimetres): real
/// markers sit a few millimetres above it, head bands more.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Offsets {
    /// Every marker's offset unless named (`default`).
    pub default: f64,
    /// Per marker label.
    pub markers: std::collections::BTreeMap<String, f64>,
}

impl Offsets {
    /// The offset of `label` (mm).
    pub fn of(&self, label: &str) -> f64 {
        self.markers.get(label).copied().unwrap_or(self.default)
    }

    /// No marker is off the skin.
    pub fn is_zero(&self) -> bool {
        self.default == 0.0 && self.markers.values().all(|&x| x == 0.0)
    }
}

/// The layout's `[neutral]` and `[transfer]` settings.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TransferSettings {
    /// Where the actor holds a neutral face (`[neutral]`; `build --neutral` overrides it).
    pub neutral: Option<Neutral>,
    /// How displacements are scaled (`[transfer] scale`).
    pub scale: TransferScale,
}

impl TransferSettings {
    pub(super) fn is_default(&self) -> bool {
        self == &TransferSettings::default()
    }
}

#[cfg(test)]
mod tests {
    use super::Neutral;

    #[test]
    fn a_neutral_is_a_time_or_a_span() {
        assert_eq!("1.5".parse::<Neutral>(), Ok(Neutral::At(1.5)));
        assert_eq!("0..0.5".parse::<Neutral>(), Ok(Neutral::Span(0.0, 0.5)));
        assert!("2..1".parse::<Neutral>().unwrap_err().contains("ends before"));
        assert!("-1".parse::<Neutral>().is_err());
        assert!("soon".parse::<Neutral>().is_err());
    }
}
