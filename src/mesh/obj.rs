//! Wavefront OBJ input: positions in the file's own `v` order (the indices `[bind]` refers to),
//! UVs and normals with their own indices, polygons triangulated as fans, one group per material
//! (`usemtl`), and MTL base colours and textures (read with tobj).
//!
//! Our own parser for the geometry: tobj renumbers vertices per object, which loses the `v` order
//! that marker bindings and the `_OBJ_VERTEX` attribute refer to.

use std::path::{Path, PathBuf};

use crate::error::{Error, Location, Result};

/// A triangle corner: OBJ vertex, UV and normal indices (`u32::MAX` where absent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Corner {
    /// Index into [`Mesh::positions`] (`v` order).
    pub v: u32,
    /// Index into [`Mesh::uvs`], or `u32::MAX`.
    pub vt: u32,
    /// Index into [`Mesh::normals`], or `u32::MAX`.
    pub vn: u32,
}

/// The triangles of one material.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// The material name (`usemtl`), or `None` before any.
    pub material: Option<String>,
    /// Triangle corners, three per triangle.
    pub corners: Vec<Corner>,
}

/// A material from the MTL library.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Name (`newmtl`).
    pub name: String,
    /// Base colour (`Kd` and `d`), linear RGBA.
    pub base_color: [f32; 4],
    /// Base colour texture (`map_Kd`), relative to the MTL file.
    pub texture: Option<PathBuf>,
}

/// The vertices of the faces under one object (`o`) or group (`g`) name.
#[derive(Debug, Clone, PartialEq)]
pub struct Named {
    /// The name.
    pub name: String,
    /// Vertices (sorted, distinct).
    pub vertices: Vec<u32>,
}

/// A static mesh as read from OBJ, in the file's units and frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// `vertices x 3`, in `v` order.
    pub positions: Vec<f32>,
    /// `uvs x 2`.
    pub uvs: Vec<f32>,
    /// `normals x 3`.
    pub normals: Vec<f32>,
    /// Triangles by material, in order of first use.
    pub groups: Vec<Group>,
    /// Materials of the MTL library (those it could read).
    pub materials: Vec<Material>,
    /// Object and group names, in order of first use.
    pub names: Vec<Named>,
}

impl Mesh {
    /// Number of vertices.
    pub fn vertices(&self) -> usize {
        self.positions.len() / 3
    }

    /// Position of vertex `v`.
    pub fn position(&self, v: usize) -> [f32; 3] {
        [self.positions[v * 3], self.positions[v * 3 + 1], self.positions[v * 3 + 2]]
    }

    /// The vertices of the faces under an object, group or material name (sorted, distinct), or
    /// `None` when the mesh has no such name.
    pub fn part(&self, name: &str) -> Option<Vec<u32>> {
        let mut found = false;
        let mut out = Vec::new();
        for n in self.names.iter().filter(|n| n.name == name) {
            found = true;
            out.extend_from_slice(&n.vertices);
        }
        for g in self.groups.iter().filter(|g| g.material.as_deref() == Some(name)) {
            found = true;
            out.extend(g.corners.iter().map(|c| c.v));
        }
        out.sort_unstable();
        out.dedup();
        found.then_some(out)
    }

    /// Every triangle's vertex indices, all groups together.
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        self.groups.iter().flat_map(|g| g.corners.chunks_exact(3).map(|c| [c[0].v, c[1].v, c[2].v])).collect()
    }
}

/// A mesh read from a file, with what the reader worked around.
#[derive(Debug, Clone)]
pub struct ObjRead {
    /// The mesh.
    pub mesh: Mesh,
    /// Missing material libraries and the like.
    pub warnings: Vec<String>,
    /// The files it refers to: the OBJ, its material libraries and their textures.
    pub files: Vec<std::path::PathBuf>,
}

fn index(path: &Path, line: usize, s: &str, count: usize, what: &str) -> Result<u32> {
    let bad = |msg: String| Error::format(path, Location::Line(line), msg);
    let i: i64 = s.parse().map_err(|_| bad(format!("expected a {what} index, found '{s}'")))?;
    let resolved = if i > 0 { i - 1 } else { count as i64 + i };
    if i == 0 || resolved < 0 || resolved >= count as i64 {
        return Err(bad(format!("{what} index {i} is out of range (the file has {count} so far)")));
    }
    Ok(resolved as u32)
}

/// Reads a material library with tobj, after checking the lines that tobj 4.0.5 panics on
/// (a colour with fewer than three numbers; `newmtl` after leading whitespace that is not ASCII)
/// and giving those as errors with their line.
fn read_mtl(path: &Path) -> std::result::Result<Vec<tobj::Material>, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&bytes);
    let mut clean = String::with_capacity(text.len());
    for (i, line) in text.lines().enumerate() {
        let line = line.trim_start();
        let mut words = line.split_whitespace();
        if let Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next() {
            let numbers = words.take(3).filter(|w| w.parse::<f32>().is_ok()).count();
            if numbers < 3 {
                return Err(format!("line {}: {key} needs three numbers", i + 1));
            }
        }
        clean.push_str(line);
        clean.push('\n');
    }
    tobj::load_mtl_buf(&mut clean.as_bytes()).map(|(m, _)| m).map_err(|e| e.to_string())
}

/// Reads an OBJ file and its MTL library.
pub fn read(path: &Path) -> Result<ObjRead> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if bytes.is_empty() {
        return Err(Error::format(path, Location::File, "file is empty"));
    }
    let text = String::from_utf8_lossy(&bytes);
    let mut r =
        Reader { path, mesh: Mesh::default(), current: None, object: None, groups: Vec::new(), libraries: Vec::new() };
    for (i, raw) in text.lines().enumerate() {
        r.line(i + 1, raw.split('#').next().unwrap_or("").trim())?;
    }
    let Reader { mut mesh, libraries, .. } = r;
    if mesh.positions.is_empty() {
        return Err(Error::format(path, Location::File, "no vertices ('v' lines): not an OBJ mesh"));
    }
    mesh.groups.retain(|g| !g.corners.is_empty());
    for n in &mut mesh.names {
        n.vertices.sort_unstable();
        n.vertices.dedup();
    }
    let mut warnings = Vec::new();
    let mut files = vec![path.to_path_buf()];
    for lib in libraries {
        match read_mtl(&lib) {
            Ok(mats) => {
                files.push(lib.clone());
                let dir = lib.parent().unwrap_or(Path::new(".")).to_path_buf();
                for m in mats {
                    let [r, g, b] = m.diffuse.unwrap_or([0.8, 0.8, 0.8]);
                    mesh.materials.push(Material {
                        name: m.name,
                        base_color: [r, g, b, m.dissolve.unwrap_or(1.0)],
                        texture: m.diffuse_texture.map(|t| dir.join(t)),
                    });
                }
            }
            Err(e) => warnings.push(format!("material library {}: {e}; materials get a default colour", lib.display())),
        }
    }
    files.extend(mesh.materials.iter().filter_map(|m| m.texture.clone()));
    Ok(ObjRead { mesh, warnings, files })
}

/// The state of reading an OBJ file line by line.
struct Reader<'a> {
    path: &'a Path,
    mesh: Mesh,
    /// The group of the current material.
    current: Option<usize>,
    /// Indices into `mesh.names` of the current object and groups.
    object: Option<usize>,
    groups: Vec<usize>,
    /// Material libraries named by `mtllib`.
    libraries: Vec<PathBuf>,
}

impl Reader<'_> {
    /// Reads line `ln`, its comment removed.
    fn line(&mut self, ln: usize, line: &str) -> Result<()> {
        let mut parts = line.split_whitespace();
        let Some(tag) = parts.next() else { return Ok(()) };
        let bad = |msg: &str| Error::format(self.path, Location::Line(ln), msg);
        match tag {
            "v" => {
                let v = numbers(self.path, ln, tag, parts, 3)?;
                if v.len() < 3 {
                    return Err(bad("a vertex needs x, y and z"));
                }
                self.mesh.positions.extend_from_slice(&v[..3]);
            }
            "vt" => {
                let v = numbers(self.path, ln, tag, parts, 2)?;
                self.mesh.uvs.extend_from_slice(&[v[0], *v.get(1).unwrap_or(&0.0)]);
            }
            "vn" => {
                let v = numbers(self.path, ln, tag, parts, 3)?;
                if v.len() < 3 {
                    return Err(bad("a normal needs x, y and z"));
                }
                self.mesh.normals.extend_from_slice(&v[..3]);
            }
            "f" => self.face(ln, parts)?,
            "usemtl" => {
                let name = line["usemtl".len()..].trim().to_string();
                let groups = &mut self.mesh.groups;
                self.current = Some(match groups.iter().position(|g| g.material.as_deref() == Some(&name)) {
                    Some(g) => g,
                    None => {
                        groups.push(Group { material: Some(name), corners: Vec::new() });
                        groups.len() - 1
                    }
                });
            }
            "o" => {
                let name = line[1..].trim();
                self.object = (!name.is_empty()).then(|| self.name_index(name));
            }
            "g" => {
                self.groups = line[1..].split_whitespace().map(|n| self.name_index(n)).collect();
            }
            "mtllib" => {
                let dir = self.path.parent().unwrap_or(Path::new("."));
                self.libraries.extend(line["mtllib".len()..].split_whitespace().map(|f| dir.join(f)));
            }
            _ => {}
        }
        Ok(())
    }

    /// A face: its corners, fanned into triangles of the current material's group.
    fn face(&mut self, ln: usize, parts: std::str::SplitWhitespace) -> Result<()> {
        let (path, mesh) = (self.path, &mut self.mesh);
        let (nv, nt, nn) = (mesh.positions.len() / 3, mesh.uvs.len() / 2, mesh.normals.len() / 3);
        let mut poly = Vec::new();
        for c in parts {
            let mut f = c.split('/');
            let v = index(path, ln, f.next().unwrap_or(""), nv, "vertex")?;
            let vt = match f.next() {
                Some(s) if !s.is_empty() => index(path, ln, s, nt, "texture coordinate")?,
                _ => u32::MAX,
            };
            let vn = match f.next() {
                Some(s) if !s.is_empty() => index(path, ln, s, nn, "normal")?,
                _ => u32::MAX,
            };
            poly.push(Corner { v, vt, vn });
        }
        if poly.len() < 3 {
            return Err(Error::format(
                path,
                Location::Line(ln),
                format!("a face needs at least 3 corners, this one has {}", poly.len()),
            ));
        }
        let g = *self.current.get_or_insert_with(|| {
            mesh.groups.push(Group { material: None, corners: Vec::new() });
            mesh.groups.len() - 1
        });
        for k in 1..poly.len() - 1 {
            mesh.groups[g].corners.extend_from_slice(&[poly[0], poly[k], poly[k + 1]]);
        }
        for &n in self.object.iter().chain(&self.groups) {
            mesh.names[n].vertices.extend(poly.iter().map(|c| c.v));
        }
        Ok(())
    }

    /// The index into `mesh.names` of an object or group name, added when new.
    fn name_index(&mut self, name: &str) -> usize {
        let names = &mut self.mesh.names;
        match names.iter().position(|n| n.name == name) {
            Some(i) => i,
            None => {
                names.push(Named { name: name.to_string(), vertices: Vec::new() });
                names.len() - 1
            }
        }
    }
}

/// Up to `n` finite numbers after `tag` on line `ln` (at least two, or `n` when it is less).
fn numbers(path: &Path, ln: usize, tag: &str, parts: std::str::SplitWhitespace, n: usize) -> Result<Vec<f32>> {
    let v: Vec<f32> = parts
        .take(n)
        .map(|p| p.parse::<f32>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::format(path, Location::Line(ln), format!("expected {n} numbers after '{tag}'")))?;
    if v.len() < n.min(2) || v.iter().any(|x| !x.is_finite()) {
        return Err(Error::format(path, Location::Line(ln), format!("expected {n} finite numbers after '{tag}'")));
    }
    Ok(v)
}
