//! The suggestion as a layout file with its evidence in comments: what decided each choice, and
//! what came next, so that a user reviews it before building on it.

use std::fmt::Write;

use super::{PlacedMarker, SuggestedBinding, Suggestion};
use crate::layout::Components;

/// A TOML string (quoted and escaped).
fn quoted(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

fn list(items: &[String]) -> String {
    format!("[{}]", items.iter().map(|s| quoted(s)).collect::<Vec<_>>().join(", "))
}

fn count(c: Components) -> String {
    match c {
        Components::Count(k) => format!("components = {k}"),
        Components::Variance(v) => format!("variance = {v}"),
    }
}

impl Suggestion {
    /// The layout file: the layout as `build` reads it, each choice commented with its evidence.
    pub fn to_toml(&self) -> String {
        let l = &self.layout;
        let units = l.mocap_units.map_or("", |u| u.as_str());
        let frames: usize = self.takes.iter().map(|t| t.0).sum();
        let mut s = String::new();
        let _ = writeln!(
            s,
            "# Suggested by `orthoblend layout suggest` from {} take(s), {frames} frames: review it",
            self.takes.len()
        );
        let named = if self.named.is_some() {
            "Regions are named by where they sit\n# on the face (its axes from the markers' symmetry plane and the jaw's motion);"
        } else {
            "Regions are named by their order;"
        };
        let _ = writeln!(s, "# before building on it. Each choice says what decided it. {named}");
        let bind = if self.binding.is_some() {
            "Check [bind], at the end, least confident first."
        } else {
            "Bind markers to the mesh in [bind]."
        };
        let _ = writeln!(s, "# rename them (and the nodes' children) as you like. {bind}");
        let _ = writeln!(s);
        let _ = writeln!(s, "mocap_units = {}", quoted(units));
        if let Some(b) = &self.binding {
            let (u, guessed) = b.mesh_units;
            let how = if guessed { " # from the mesh's size" } else { "" };
            let _ = writeln!(s, "mesh_units = {}{how}", quoted(u.as_str()));
        }
        let _ = writeln!(s);
        let h = &self.head;
        let _ = writeln!(s, "[stabilize]");
        let _ = writeln!(
            s,
            "# The head set: markers that keep their distances and whose residual from a rigid fit is the tracker's noise"
        );
        let slow: Vec<String> = h.slow.iter().map(|x| format!("{x:.2}")).collect();
        let _ = writeln!(
            s,
            "# alone (slow residual {}; 1 is noise alone), {:.3} {units} RMS from rigid over the first take.",
            slow.join(", "),
            h.rms_residual
        );
        if let Some((m, r)) = h.runner_up {
            // Quoted: a label is the capture's, and a line break in it would end the comment.
            let _ = writeln!(
                s,
                "# Next in line: {} (slow residual {r:.2}), which the face moves.",
                quoted(&self.labels[m])
            );
        }
        let _ = writeln!(s, "markers = {}", list(&l.stabilize));
        let _ = writeln!(s);
        let c = &self.chosen;
        let tried: Vec<String> = c.tried.iter().map(|t| format!("{} regions {:.3}", t.count, t.rmse)).collect();
        let total: usize = c.components.iter().sum();
        let _ = writeln!(
            s,
            "# {} regions of {total} components, held-out RMSE {:.3} {units} per marker (fitted on the first 80% of the",
            c.regions.len(),
            c.rmse
        );
        let _ = writeln!(s, "# frames, scored on the rest). Counts tried:");
        for row in tried.chunks(5) {
            let _ = writeln!(s, "#   {}", row.join(", "));
        }
        let _ = writeln!(
            s,
            "# Chosen: the most regions within {:.0}% of the best; components go where they carry the most variance.",
            super::choose::TOLERANCE * 100.0
        );
        for (i, (r, explained)) in l.regions.iter().zip(&self.explained).enumerate() {
            let _ = writeln!(s);
            let _ = writeln!(s, "[[region]]");
            let _ = writeln!(s, "name = {}", quoted(&r.name));
            let _ = writeln!(
                s,
                "# {} markers; its components explain {:.1}% of its motion.",
                r.markers.len(),
                explained * 100.0
            );
            if let Some(line) = self.mirror_line(i) {
                let _ = writeln!(s, "{line}");
            }
            let _ = writeln!(s, "markers = {}", list(&r.markers));
            let _ = writeln!(s, "{}", count(r.components));
        }
        for (n, space) in l.nodes.iter().zip(&self.model.nodes) {
            let _ = writeln!(s);
            let _ = writeln!(s, "[[node]]");
            let _ = writeln!(s, "name = {}", quoted(&n.name));
            let _ = writeln!(
                s,
                "# Its components explain {:.1}% of its regions' motion together.",
                space.space.explained(space.space.components()) * 100.0
            );
            let _ = writeln!(s, "children = {}", list(&n.children));
            let _ = writeln!(s, "{}", count(n.components));
        }
        if let Some(b) = &self.binding {
            self.write_bind(&mut s, b);
        }
        s
    }

    /// The comment on region `i`'s mirror image across the face's symmetry plane.
    fn mirror_line(&self, i: usize) -> Option<String> {
        let named = self.named.as_ref()?;
        let r = &self.layout.regions[i];
        Some(match named.mirrors.get(i).copied().flatten() {
            Some((j, n)) if j == i => {
                format!("# Its own mirror image ({n} of its {} markers' twins in it).", r.markers.len())
            }
            Some((j, n)) => {
                let other = &self.layout.regions[j];
                let back = named.mirrors.get(j).copied().flatten().is_some_and(|(k, _)| k == i);
                let pair = if back { ", and it of this one" } else { "; not the other way" };
                format!("# Mirror image of {} ({n} of its {} markers' twins there{pair}).", other.name, r.markers.len())
            }
            None => "# No marker of it has a twin across the symmetry plane.".to_string(),
        })
    }

    /// `[bind]`, found with no marker bound: how the capture was placed on the mesh, and each
    /// marker's distance from the surface and confidence.
    fn write_bind(&self, s: &mut String, b: &SuggestedBinding) {
        let a = &b.alignment;
        let (u, _) = b.mesh_units;
        let to_mm = u.factor_to(crate::mocap::Units::Millimeters);
        let _ = writeln!(s);
        let _ = writeln!(s, "# Found with no marker bound: the capture's left/right is its markers' symmetry plane");
        let _ = writeln!(
            s,
            "# (asymmetry {:.3}: mirrored markers miss their twin by that share of the marker spacing), up is away",
            a.asymmetry
        );
        let _ =
            writeln!(s, "# from the markers that move most (the jaw), forward is where the midline stands out; the");
        let pose = b.frame.map_or("the take's mean shape".to_string(), |f| format!("frame {f} of the first take"));
        let _ = writeln!(
            s,
            "# mesh is +Y up. ICP of {pose} (the pose closest to the surface, each region then at its own\n# closest frame) leaves the markers {:.2} mm RMS",
            a.rms * to_mm
        );
        match a.runner_up {
            Some(r) => {
                let _ = writeln!(s, "# from the surface; the best fit elsewhere on the mesh, {:.2} mm.", r * to_mm);
            }
            None => {
                let _ = writeln!(s, "# from the surface.");
            }
        }
        let _ = writeln!(
            s,
            "# Each marker: its vertex, its distance from the surface and a confidence (1: as close as the fit's"
        );
        let _ = writeln!(s, "# typical marker, toward 0: several times farther). Check the least confident first.");
        let _ = writeln!(s, "[bind]");
        let mut markers: Vec<&PlacedMarker> = b.markers.iter().collect();
        markers.sort_by(|x, y| x.label.cmp(&y.label));
        for m in markers {
            let _ = writeln!(
                s,
                "{} = {} # {:.2} mm, confidence {:.2}",
                quoted(&m.label),
                m.vertex,
                m.distance,
                m.confidence
            );
        }
    }
}
