//! What a C3D file holds besides its points: every parameter, the analog samples and the
//! header's events, kept so that rewriting the file loses nothing the rewrite does not change.

use super::header::Processor;
use super::params::{Group, Param, Params};

/// Everything of a C3D file besides its point data, re-encoded for an Intel file.
#[derive(Debug, Clone)]
pub struct C3dExtras {
    pub(super) groups: Vec<Group>,
    pub(super) params: Vec<Param>,
    /// The point labels the parameters describe (`POINT:DESCRIPTIONS` follows them).
    pub(super) labels: Vec<String>,
    /// Analog words stored after each frame's points.
    pub analog_words: usize,
    /// Analog samples per channel per point frame (header word 10).
    pub(super) analog_per_frame: u16,
    /// The raw analog values as stored (before `ANALOG:OFFSET`, `SCALE` and `GEN_SCALE`),
    /// `frames x analog_words`.
    pub analog: Vec<f32>,
    /// Header bytes 298..512 (the event block), Intel byte order.
    pub(super) events: Vec<u8>,
    /// Point frames the analog samples and events belong to.
    pub frames: usize,
    /// Their frame rate.
    pub rate: f64,
}

/// Parameters the point writer sets itself, by group; every other parameter is carried.
pub(super) fn owned(group: &str, name: &str) -> bool {
    match group {
        "POINT" => {
            matches!(name, "USED" | "SCALE" | "RATE" | "DATA_START" | "FRAMES" | "LONG_FRAMES" | "UNITS")
                || name.strip_prefix("LABELS").is_some_and(|n| n.chars().all(|c| c.is_ascii_digit()))
        }
        "TRIAL" => matches!(name, "ACTUAL_START_FIELD" | "ACTUAL_END_FIELD"),
        _ => false,
    }
}

/// Parameters measured in the points' length unit (the C3D specification: force plate corners
/// and origins are in `POINT:UNITS`), rescaled with the points.
const LENGTHS: [(&str, &str); 2] = [("FORCE_PLATFORM", "CORNERS"), ("FORCE_PLATFORM", "ORIGIN")];

impl C3dExtras {
    /// Rescales the parameters that are lengths in the points' unit by `factor`, for a take whose
    /// points change units (`convert --units`).
    pub fn scale_lengths(&mut self, factor: f64) {
        for q in &mut self.params {
            let group = self.groups.iter().find(|g| g.id == q.group).map(|g| g.name.as_str());
            if !LENGTHS.iter().any(|&(g, n)| group == Some(g) && q.name == n) {
                continue;
            }
            match q.kind {
                4 => q.data.chunks_exact_mut(4).for_each(|c| {
                    let v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64 * factor;
                    c.copy_from_slice(&(v as f32).to_le_bytes());
                }),
                2 => q.data.chunks_exact_mut(2).for_each(|c| {
                    let v = (i16::from_le_bytes([c[0], c[1]]) as f64 * factor).round();
                    c.copy_from_slice(&(v.clamp(i16::MIN as f64, i16::MAX as f64) as i16).to_le_bytes());
                }),
                _ => {}
            }
        }
    }

    /// Collects a file's extras: `params` and `header` as read (in `p`'s encoding), `analog`
    /// already decoded.
    pub(super) fn new(
        params: &Params,
        p: Processor,
        header: &[u8],
        labels: &[String],
        (analog_words, analog): (usize, Vec<f32>),
        frames: usize,
        rate: f64,
    ) -> C3dExtras {
        let groups = params.groups.clone();
        let params = params.params.iter().map(|q| Param { data: q.intel(p), ..q.clone() }).collect();
        let mut events = header[298..512].to_vec();
        let u16_at = |e: &mut [u8], at: usize| {
            let v = p.u16(&header[at..]);
            e[at - 298..at - 296].copy_from_slice(&v.to_le_bytes());
        };
        for at in [298, 300, 302, 394] {
            u16_at(&mut events, at);
        }
        for k in 0..18 {
            let at = 304 + 4 * k;
            let t = p.f32(&header[at..]);
            events[at - 298..at - 294].copy_from_slice(&t.to_le_bytes());
        }
        C3dExtras {
            groups,
            params,
            labels: labels.to_vec(),
            analog_words,
            analog_per_frame: p.u16(&header[18..]),
            analog,
            events,
            frames,
            rate,
        }
    }

    /// Events in the header.
    pub fn events(&self) -> usize {
        u16::from_le_bytes([self.events[2], self.events[3]]).min(18) as usize
    }

    /// Analog channels (`ANALOG:USED`).
    pub fn analog_channels(&self) -> usize {
        self.find("ANALOG", "USED")
            .filter(|q| q.kind == 2 && q.data.len() >= 2)
            .map_or(0, |q| u16::from_le_bytes([q.data[0], q.data[1]]) as usize)
    }

    pub(super) fn find(&self, group: &str, name: &str) -> Option<&Param> {
        let id = self.groups.iter().find(|g| g.name == group)?.id;
        self.params.iter().find(|q| q.group == id && q.name == name)
    }

    /// What a file of the points alone would lose, for messages; `None` when nothing.
    pub fn would_lose(&self) -> Option<String> {
        let mut lost = Vec::new();
        if self.analog_words > 0 {
            lost.push(format!("{} analog channels", self.analog_channels()));
        }
        if self.events() > 0 {
            lost.push(format!("{} events", self.events()));
        }
        let carried = self
            .params
            .iter()
            .filter(|q| {
                let g = self.groups.iter().find(|g| g.id == q.group).map_or("", |g| g.name.as_str());
                let ours_anyway = g == "ANALOG" && matches!(q.name.as_str(), "USED" | "RATE");
                !(owned(g, &q.name) || ours_anyway)
            })
            .count();
        if carried > 0 {
            let names: Vec<&str> = self
                .groups
                .iter()
                .filter(|g| self.params.iter().any(|q| q.group == g.id))
                .map(|g| g.name.as_str())
                .collect();
            lost.push(format!("{carried} parameters (groups {})", names.join(", ")));
        }
        (!lost.is_empty()).then(|| lost.join(", "))
    }
}
