//! The layout file: the user's description of the marker set, used by every later step.
//!
//! TOML with a fixed schema (see `docs/layout.md`): optional `mocap_units` and `mesh_units`, a
//! `[stabilize]` table of rigid head markers, `[[region]]` leaf regions (each marker in exactly
//! one), `[[node]]` tables that build the hierarchy above the leaves for weight propagation, and a
//! `[bind]` table of marker label = mesh vertex index (0-based, the OBJ's `v` order). Errors name
//! the line of the offending entry.

mod parse;
mod raw;
mod rig;
pub mod suggest;
mod transfer;

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

use crate::error::{Error, Location, Result};
use crate::mocap::{Take, Units};

pub use rig::{RigSettings, RigTerms};
pub use transfer::{Neutral, Offsets, TransferScale, TransferSettings};

/// How many principal components a region or node keeps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Components {
    /// A fixed count.
    Count(usize),
    /// The smallest count that explains at least this fraction of the variance (0 < v <= 1).
    Variance(f64),
}

/// A leaf region: markers that move together and get their own PCA.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// Region name, used in blendshape names (`<region>_<k>`).
    pub name: String,
    /// Marker labels, in the order the model stores them.
    pub markers: Vec<String>,
    /// Components to keep.
    pub components: Components,
}

/// An internal node of the hierarchy: the union of its children's markers, with its own PCA.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    /// Node name.
    pub name: String,
    /// Names of child regions or nodes.
    pub children: Vec<String>,
    /// Components to keep.
    pub components: Components,
}

/// How a mesh part without markers follows the face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Follow {
    /// Each vertex moves with its nearest skin vertex (a part's vertices keep their spacing to the
    /// skin they sit on: lashes on the eyelids).
    Skin,
    /// The whole part moves with the least-squares affine motion of these markers (lower teeth
    /// and tongue with the jaw markers).
    Markers(Vec<String>),
}

/// A mesh part attached to the face: an OBJ object, group or material name, and/or ranges of
/// vertex indices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attach {
    /// The OBJ object (`o`), group (`g`) or material (`usemtl`) name.
    pub part: Option<String>,
    /// Inclusive ranges of OBJ vertex indices (0-based, `v` order).
    pub vertices: Vec<[u32; 2]>,
    /// What it follows.
    pub follow: Follow,
    /// The layout line, for errors against the mesh.
    #[serde(skip)]
    pub line: usize,
}

/// Settings of the deformation.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DeformSettings {
    /// Skin farther than this geodesic distance (mesh units) from every marker holds still.
    pub radius: Option<f64>,
}

impl Attach {
    /// The part as the user named it, for messages.
    pub fn name(&self) -> String {
        let ranges = self.vertices.iter().map(|[a, b]| format!("vertices {a}-{b}"));
        self.part.iter().cloned().chain(ranges).collect::<Vec<_>>().join(" + ")
    }
}

impl DeformSettings {
    fn is_default(&self) -> bool {
        self == &DeformSettings::default()
    }
}

/// A validated layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// Units the mocap is declared to be in, overriding the take's own (no rescaling).
    pub mocap_units: Option<Units>,
    /// Units of the static mesh.
    pub mesh_units: Option<Units>,
    /// Rigid markers for head-motion removal; empty in the file means all region markers.
    pub stabilize: Vec<String>,
    /// Leaf regions.
    pub regions: Vec<Region>,
    /// Hierarchy nodes above the leaves, children before parents.
    pub nodes: Vec<Node>,
    /// Marker label to mesh vertex index (feature points), sorted by label.
    pub bind: BTreeMap<String, usize>,
    /// The deformation's settings (`[deform]`).
    #[serde(default, skip_serializing_if = "DeformSettings::is_default")]
    pub deform: DeformSettings,
    /// Mesh parts attached to the face (`[[attach]]`); other parts without markers stay still.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub attach: Vec<Attach>,
    /// How the capture is carried onto the mesh (`[neutral]`, `[transfer]`).
    #[serde(default, skip_serializing_if = "TransferSettings::is_default")]
    pub transfer: TransferSettings,
    /// How far markers sit off the skin (`[offset]`, mm).
    #[serde(default, skip_serializing_if = "Offsets::is_zero")]
    pub offsets: Offsets,
    /// How the capture drives a blendshape rig (`[rig]`, for `build --rig`).
    #[serde(default, skip_serializing_if = "RigSettings::is_default")]
    pub rig: RigSettings,
    /// Where each entry was in the file, for error messages against a take or a mesh.
    #[serde(skip)]
    pub lines: Lines,
}

/// Line numbers of layout entries (1-based), kept for errors found later.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Lines {
    /// The file.
    pub path: PathBuf,
    /// Line of each marker label mention, by label (its first mention).
    pub markers: HashMap<String, usize>,
    /// Line of each `[bind]` entry, by label.
    pub bind: HashMap<String, usize>,
}

impl Lines {
    fn error(&self, line: Option<usize>, message: String) -> Error {
        Error::Layout { path: self.path.clone(), at: line.map_or(Location::File, Location::Line), message }
    }
}

impl Layout {
    /// Reads and validates a layout file.
    pub fn read(path: &Path) -> Result<Layout> {
        let src = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Layout::parse(&src, path)
    }

    /// Parses and validates layout text; `path` names it in errors.
    pub fn parse(src: &str, path: &Path) -> Result<Layout> {
        parse::parse(src, path)
    }

    /// The stabilization markers: the `[stabilize]` list, or every region marker without one.
    pub fn stabilization_markers(&self) -> Vec<&str> {
        if self.stabilize.is_empty() {
            self.regions.iter().flat_map(|r| r.markers.iter().map(String::as_str)).collect()
        } else {
            self.stabilize.iter().map(String::as_str).collect()
        }
    }

    /// All region markers, region by region.
    pub fn modelled_markers(&self) -> Vec<&str> {
        self.regions.iter().flat_map(|r| r.markers.iter().map(String::as_str)).collect()
    }

    /// Indices into `take` of the markers of each region, checking that every layout label (region,
    /// stabilize and bind) names exactly one marker of the take.
    pub fn resolve(&self, take: &Take) -> Result<Resolved> {
        let mut index = HashMap::new();
        let mut dups = HashSet::new();
        for (i, l) in take.labels.iter().enumerate() {
            if index.insert(l.as_str(), i).is_some() {
                dups.insert(l.as_str());
            }
        }
        let find = |label: &str, line: Option<usize>| -> Result<usize> {
            if dups.contains(label) {
                return Err(self.lines.error(line, format!("marker '{label}' appears more than once in the take")));
            }
            index.get(label).copied().ok_or_else(|| {
                self.lines.error(line, format!("marker '{label}' is not in the take ({} markers)", take.markers()))
            })
        };
        let mut regions = Vec::new();
        for r in &self.regions {
            regions.push(
                r.markers.iter().map(|m| find(m, self.lines.markers.get(m).copied())).collect::<Result<Vec<_>>>()?,
            );
        }
        let stabilize = self
            .stabilization_markers()
            .iter()
            .map(|m| find(m, self.lines.markers.get(*m).copied()))
            .collect::<Result<Vec<_>>>()?;
        for label in self.bind.keys() {
            find(label, self.lines.bind.get(label).copied())?;
        }
        for label in self.offsets.markers.keys() {
            find(label, self.lines.markers.get(label).copied())?;
        }
        for a in &self.attach {
            if let Follow::Markers(m) = &a.follow {
                for label in m {
                    find(label, Some(a.line))?;
                }
            }
        }
        Ok(Resolved { regions, stabilize })
    }

    /// The layout as TOML text in the documented schema.
    pub fn to_toml(&self) -> String {
        use std::fmt::Write;
        let list = |v: &[String]| v.iter().map(|s| format!("\"{s}\"")).collect::<Vec<_>>().join(", ");
        let comp = |c: &Components| match c {
            Components::Count(n) => format!("components = {n}"),
            Components::Variance(v) => format!("variance = {v}"),
        };
        let mut s = String::new();
        if let Some(u) = self.mocap_units {
            let _ = writeln!(s, "mocap_units = \"{u}\"");
        }
        if let Some(u) = self.mesh_units {
            let _ = writeln!(s, "mesh_units = \"{u}\"");
        }
        if !self.stabilize.is_empty() {
            let _ = writeln!(s, "\n[stabilize]\nmarkers = [{}]", list(&self.stabilize));
        }
        for r in &self.regions {
            let _ = writeln!(
                s,
                "\n[[region]]\nname = \"{}\"\nmarkers = [{}]\n{}",
                r.name,
                list(&r.markers),
                comp(&r.components)
            );
        }
        for n in &self.nodes {
            let _ = writeln!(
                s,
                "\n[[node]]\nname = \"{}\"\nchildren = [{}]\n{}",
                n.name,
                list(&n.children),
                comp(&n.components)
            );
        }
        if let Some(r) = self.deform.radius {
            let _ = writeln!(s, "\n[deform]\nradius = {r:?}");
        }
        match self.transfer.neutral {
            Some(Neutral::At(t)) => {
                let _ = writeln!(s, "\n[neutral]\ntime = {t:?}");
            }
            Some(Neutral::Span(a, b)) => {
                let _ = writeln!(s, "\n[neutral]\nfrom = {a:?}\nto = {b:?}");
            }
            None => {}
        }
        if self.transfer.scale != TransferScale::default() {
            let _ = writeln!(s, "\n[transfer]\nscale = \"region\"");
        }
        if !self.offsets.is_zero() {
            let _ = writeln!(s, "\n[offset]\ndefault = {:?}", self.offsets.default);
            for (k, v) in &self.offsets.markers {
                let _ = writeln!(s, "{k} = {v:?}");
            }
        }
        for a in &self.attach {
            s.push_str("\n[[attach]]\n");
            if let Some(p) = &a.part {
                let _ = writeln!(s, "part = \"{p}\"");
            }
            if !a.vertices.is_empty() {
                let ranges: Vec<String> = a.vertices.iter().map(|[x, y]| format!("[{x}, {y}]")).collect();
                let _ = writeln!(s, "vertices = [{}]", ranges.join(", "));
            }
            match &a.follow {
                Follow::Skin => s.push_str("follow = \"skin\"\n"),
                Follow::Markers(m) => {
                    let _ = writeln!(s, "follow = \"markers\"\nmarkers = [{}]", list(m));
                }
            }
        }
        self.rig.to_toml(&mut s);
        if !self.bind.is_empty() {
            s.push_str("\n[bind]\n");
            for (k, v) in &self.bind {
                let _ = writeln!(s, "{k} = {v}");
            }
        }
        s
    }
}

/// A layout resolved against a take: marker indices into the take.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// Per region, the take's indices of its markers.
    pub regions: Vec<Vec<usize>>,
    /// The take's indices of the stabilization markers.
    pub stabilize: Vec<usize>,
}

/// The ten regions of Li and Deng's face model.
pub const PAPER_REGIONS: [&str; 10] = [
    "forehead",
    "left_eyebrow",
    "right_eyebrow",
    "left_eye",
    "right_eye",
    "left_cheek",
    "right_cheek",
    "upper_lip",
    "lower_lip",
    "jaw",
];

/// The default hierarchy above the paper's ten regions: `upper_face` (forehead, brows, eyes) and
/// `lower_face` (cheeks, lips, jaw), 10 components each, under `face` with 20.
pub fn default_hierarchy() -> Vec<Node> {
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
    vec![
        Node { name: "upper_face".into(), children: names(&PAPER_REGIONS[..5]), components: Components::Count(10) },
        Node { name: "lower_face".into(), children: names(&PAPER_REGIONS[5..]), components: Components::Count(10) },
        Node { name: "face".into(), children: names(&["upper_face", "lower_face"]), components: Components::Count(20) },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
mocap_units = "mm"
mesh_units = "cm"
[stabilize]
markers = ["H1", "H2", "H3"]
[[region]]
name = "upper_lip"
markers = ["U1", "U2"]
components = 3
[[region]]
name = "lower_lip"
markers = ["L1", "L2"]
variance = 0.9
[[node]]
name = "mouth"
children = ["upper_lip", "lower_lip"]
components = 4
[bind]
U1 = 10
L1 = 20
"#;

    fn parse(s: &str) -> Result<Layout> {
        Layout::parse(s, Path::new("layout.toml"))
    }

    fn err(s: &str) -> String {
        parse(s).unwrap_err().to_string()
    }

    #[test]
    fn parses_the_documented_schema() {
        let l = parse(GOOD).unwrap();
        assert_eq!(l.mesh_units, Some(Units::Centimeters));
        assert_eq!(l.regions[1].components, Components::Variance(0.9));
        assert_eq!(l.nodes[0].children, vec!["upper_lip", "lower_lip"]);
        assert_eq!(l.bind["L1"], 20);
        assert_eq!(parse(&l.to_toml()).unwrap().regions, l.regions, "to_toml round-trips");
    }

    #[test]
    fn errors_name_the_line() {
        let e = err(&GOOD.replace(r#"["L1", "L2"]"#, r#"["L1", "U2"]"#));
        assert!(e.contains("line 12") && e.contains("'U2' is in region 'upper_lip'"), "{e}");
        let e = err(&GOOD.replace(r#"children = ["upper_lip", "lower_lip"]"#, r#"children = ["upper_lip", "nose"]"#));
        assert!(e.contains("line 16") && e.contains("unknown child 'nose'"), "{e}");
        let e = err(&GOOD.replace("components = 3", "components = 7"));
        assert!(e.contains("line 6") && e.contains("6 coordinates"), "{e}");
        let e = err(&GOOD.replace("components = 4", "components = 13"));
        assert!(e.contains("12 coordinates"), "{e}");
        let e = err(&GOOD.replace("variance = 0.9", "variance = 1.5"));
        assert!(e.contains("line 13"), "{e}");
        let e = err(&format!("bogus = 1\n{GOOD}"));
        assert!(e.contains("bogus"), "{e}");
        let e = err("[[region]\nname=");
        assert!(e.contains("layout.toml: line 1"), "{e}");
    }

    #[test]
    fn cycles_and_shared_children_are_refused() {
        let cyc = r#"
[[region]]
name = "a"
markers = ["M"]
components = 1
[[node]]
name = "n1"
children = ["a", "n2"]
components = 1
[[node]]
name = "n2"
children = ["n1"]
components = 1
"#;
        assert!(err(cyc).contains("cycle"), "{}", err(cyc));
        let shared = cyc.replace(r#"children = ["n1"]"#, r#"children = ["a"]"#);
        assert!(err(&shared).contains("child of both"), "{}", err(&shared));
    }

    #[test]
    fn deep_chains_and_long_cycles_are_validated_without_recursion() {
        // 20,000 nested nodes: a recursive walk would overflow the stack, and counting lines from
        // the start of the file for every entry made validation quadratic.
        let nodes = |n: usize, child: &dyn Fn(usize) -> String| {
            let mut s = String::from("[[region]]\nname = \"a\"\nmarkers = [\"M\"]\ncomponents = 1\n");
            for i in 0..n {
                s += &format!("[[node]]\nname = \"n{i}\"\nchildren = [\"{}\"]\ncomponents = 1\n", child(i));
            }
            s
        };
        let chain = parse(&nodes(20_000, &|i| if i == 0 { "a".into() } else { format!("n{}", i - 1) })).unwrap();
        assert_eq!(chain.nodes.len(), 20_000);
        assert_eq!(chain.nodes.last().unwrap().name, "n19999", "children come before parents");
        let e = err(&nodes(16_000, &|i| format!("n{}", (i + 1) % 16_000)));
        assert!(e.contains("is part of a cycle") && e.contains("line "), "{e}");
    }

    #[test]
    fn resolve_checks_labels_against_the_take() {
        let l = parse(GOOD).unwrap();
        let labels = ["H1", "H2", "H3", "U1", "U2", "L1", "L2", "X"].map(String::from).to_vec();
        let take = Take::empty(labels.clone(), 100.0, Units::Millimeters, 2);
        let r = l.resolve(&take).unwrap();
        assert_eq!(r.regions, vec![vec![3, 4], vec![5, 6]]);
        assert_eq!(r.stabilize, vec![0, 1, 2]);
        let mut missing = take.clone();
        missing.labels[4] = "U9".into();
        let e = l.resolve(&missing).unwrap_err().to_string();
        assert!(e.contains("'U2' is not in the take") && e.contains("line 8"), "{e}");
        let mut dup = take;
        dup.labels[7] = "U1".into();
        assert!(l.resolve(&dup).unwrap_err().to_string().contains("more than once"));
    }

    #[test]
    fn the_neutral_and_the_transfer_parse_round_trip_and_name_their_lines() {
        let l = parse(&format!("{GOOD}[neutral]\ntime = 0.5\n[transfer]\nscale = \"region\"\n")).unwrap();
        assert_eq!(l.transfer.neutral, Some(Neutral::At(0.5)));
        assert_eq!(l.transfer.scale, TransferScale::Region);
        assert_eq!(parse(&l.to_toml()).unwrap().transfer, l.transfer);
        let span = parse(&format!("{GOOD}[neutral]\nfrom = 0.2\nto = 0.8\n")).unwrap();
        assert_eq!(span.transfer.neutral, Some(Neutral::Span(0.2, 0.8)));
        assert_eq!(parse(&span.to_toml()).unwrap().transfer, span.transfer);
        assert_eq!(parse(GOOD).unwrap().transfer, TransferSettings::default());
        let e = err(&format!("{GOOD}[neutral]\nfrom = 0.8\nto = 0.2\n"));
        assert!(e.contains("line 23") && e.contains("before from"), "{e}");
        let e = err(&format!("{GOOD}[neutral]\ntime = 1\nto = 2\n"));
        assert!(e.contains("line 21") && e.contains("needs time = T"), "{e}");
        let e = err(&format!("{GOOD}[neutral]\ntime = -1.0\n"));
        assert!(e.contains("line 22") && e.contains("not a time"), "{e}");
        let e = err(&format!("{GOOD}[transfer]\nscale = \"affine\"\n"));
        assert!(e.contains("line 22") && e.contains("expected \"similarity\" or \"region\""), "{e}");
    }

    #[test]
    fn the_rig_settings_round_trip_and_name_their_lines() {
        let rig = "[rig]\nsparsity_mm = 0.0\nridge = 0.02\nbounds = { jawOpen = [0.0, 1.5] }\n";
        let l = parse(&format!("{GOOD}{rig}")).unwrap();
        assert_eq!((l.rig.sparsity_mm, l.rig.ridge), (Some(0.0), Some(0.02)), "0 turns the sparsity off");
        assert_eq!(l.rig.bounds["jawOpen"], [0.0, 1.5]);
        let again = parse(&l.to_toml()).unwrap().rig;
        assert_eq!((again.sparsity_mm, again.ridge, &again.bounds), (l.rig.sparsity_mm, l.rig.ridge, &l.rig.bounds));
        assert_eq!(parse(GOOD).unwrap().rig.sparsity_mm, None, "the default is the solver's");
        let e = err(&format!("{GOOD}[rig]\nsparsity_mm = -1.0\n"));
        assert!(e.contains("line 22") && e.contains("sparsity_mm = -1, expected a number of at least 0"), "{e}");
        let e = err(&format!("{GOOD}[rig]\nridge = 0.0\n"));
        assert!(e.contains("line 22") && e.contains("ridge = 0, expected a positive number"), "{e}");
    }

    #[test]
    fn offsets_name_their_markers_and_round_trip() {
        let l = parse(&format!("{GOOD}[offset]\ndefault = 3.0\nU1 = 5.5\n")).unwrap();
        assert_eq!((l.offsets.of("U1"), l.offsets.of("L1")), (5.5, 3.0));
        assert_eq!(parse(&l.to_toml()).unwrap().offsets, l.offsets);
        let e = err(&format!("{GOOD}[offset]\nU1 = 5000.0\n"));
        assert!(e.contains("line 22") && e.contains("expected millimetres"), "{e}");
        let labels = ["H1", "H2", "H3", "U1", "U2", "L1", "L2"].map(String::from).to_vec();
        let take = Take::empty(labels, 100.0, Units::Millimeters, 1);
        assert!(l.resolve(&take).is_ok());
        let unknown = parse(&format!("{GOOD}[offset]\nNOPE = 1.0\n")).unwrap();
        let e = unknown.resolve(&take).unwrap_err().to_string();
        assert!(e.contains("'NOPE' is not in the take") && e.contains("line 22"), "{e}");
    }
}
