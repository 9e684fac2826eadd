//! Gmsh ASCII MSH 4.1 tetrahedral meshes: nodes at the vertices used by tetrahedra, material
//! points at tetrahedron barycentres with the tetrahedron's volume.
//! Element types read: 4 (4-node tetrahedron) and 11 (10-node tetrahedron: its corners);
//! other elements (surfaces, lines, points) are skipped.

use super::{Cloud, DiscretisationError};
use nalgebra::Vector3;
use std::collections::HashMap;
use std::path::Path;

/// Line-oriented reader that knows where it is, for errors naming the line.
struct Lines<'a> {
    file: String,
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    line: usize,
}

impl<'a> Lines<'a> {
    fn error(&self, reason: impl Into<String>) -> DiscretisationError {
        DiscretisationError::File { file: self.file.clone(), line: self.line, reason: reason.into() }
    }

    fn next_line(&mut self) -> Result<&'a str, DiscretisationError> {
        match self.lines.next() {
            Some((i, l)) => {
                self.line = i + 1;
                Ok(l.trim())
            }
            None => Err(self.error("unexpected end of file")),
        }
    }

    /// The next line's whitespace-separated numbers, parsed as `T`.
    fn numbers<T: std::str::FromStr>(&mut self, expected: &str) -> Result<Vec<T>, DiscretisationError> {
        let line = self.next_line()?;
        line.split_whitespace()
            .map(|w| w.parse::<T>().map_err(|_| self.error(format!("expected {expected}, found `{w}`"))))
            .collect()
    }

    fn expect(&mut self, tag: &str) -> Result<(), DiscretisationError> {
        let line = self.next_line()?;
        if line == tag {
            Ok(())
        } else {
            Err(self.error(format!("expected `{tag}`, found `{line}`")))
        }
    }
}

fn header<T: Copy>(values: &[T], count: usize, lines: &Lines, what: &str) -> Result<Vec<T>, DiscretisationError> {
    if values.len() < count {
        return Err(lines.error(format!("expected {count} numbers ({what}), found {}", values.len())));
    }
    Ok(values[..count].to_vec())
}

/// The largest mesh file read: far above the text of [`super::MAX_CELLS`] tetrahedra with
/// their nodes (about 60 bytes a tetrahedron and 60 a node, in MSH 4.1 ASCII).
pub const MAX_MESH_BYTES: u64 = 200 * super::MAX_CELLS as u64;

/// Read a tetrahedral mesh from `path`: a regular file (a device or a pipe may never end) of
/// at most [`MAX_MESH_BYTES`], read with that bound (a file that grows while read is cut off
/// and refused).
pub fn read_tetrahedra(path: &Path) -> Result<Cloud, DiscretisationError> {
    use std::io::Read;
    let file = path.display().to_string();
    let error = |reason: String| DiscretisationError::File { file: file.clone(), line: 0, reason };
    let metadata = std::fs::metadata(path).map_err(|e| error(format!("cannot read: {e}")))?;
    if !metadata.is_file() {
        return Err(error("not a regular file (a device, pipe or directory is not read as a mesh)".into()));
    }
    let too_large = |size: u64| error(format!("{size} bytes, larger than any mesh read here ({MAX_MESH_BYTES} bytes)"));
    if metadata.len() > MAX_MESH_BYTES {
        return Err(too_large(metadata.len()));
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_MESH_BYTES + 1).read_to_end(&mut bytes))
        .map_err(|e| error(format!("cannot read: {e}")))?;
    if bytes.len() as u64 > MAX_MESH_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    let text = String::from_utf8(bytes).map_err(|e| error(format!("not text (MSH 4.1 ASCII): {e}")))?;
    parse(&text, &file)
}

/// Parse MSH 4.1 text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Cloud, DiscretisationError> {
    let mut lines = Lines { file: file.to_string(), lines: text.lines().enumerate(), line: 0 };
    let mut coordinates: HashMap<u64, Vector3<f64>> = HashMap::new();
    let mut tetrahedra: Vec<[u64; 4]> = Vec::new();
    let mut seen_format = false;
    while let Some((i, raw)) = lines.lines.next() {
        lines.line = i + 1;
        match raw.trim() {
            "$MeshFormat" => {
                let line = lines.next_line()?;
                let words: Vec<&str> = line.split_whitespace().collect();
                if words.first() != Some(&"4.1") {
                    return Err(lines.error(format!("only MSH version 4.1 is read, found `{line}`")));
                }
                if words.get(1) != Some(&"0") {
                    return Err(lines.error("binary MSH files are not read: save as ASCII"));
                }
                lines.expect("$EndMeshFormat")?;
                seen_format = true;
            }
            "$Nodes" => {
                let h = lines.numbers::<u64>("node block header")?;
                let h = header(&h, 4, &lines, "numEntityBlocks numNodes minNodeTag maxNodeTag")?;
                for _ in 0..h[0] {
                    let b = lines.numbers::<i64>("entity block header")?;
                    let b = header(&b, 4, &lines, "entityDim entityTag parametric numNodesInBlock")?;
                    if b[2] != 0 {
                        return Err(lines.error("parametric nodes are not supported"));
                    }
                    let count = b[3].max(0) as usize;
                    let mut tags = Vec::with_capacity(count);
                    for _ in 0..count {
                        let t = lines.numbers::<u64>("node tag")?;
                        tags.push(header(&t, 1, &lines, "node tag")?[0]);
                    }
                    for tag in tags {
                        let x = lines.numbers::<f64>("coordinates")?;
                        let x = header(&x, 3, &lines, "x y z")?;
                        if x.iter().any(|v| !v.is_finite()) {
                            return Err(lines.error("non-finite coordinate"));
                        }
                        coordinates.insert(tag, Vector3::new(x[0], x[1], x[2]));
                    }
                }
                lines.expect("$EndNodes")?;
            }
            "$Elements" => {
                let h = lines.numbers::<u64>("element block header")?;
                let h = header(&h, 4, &lines, "numEntityBlocks numElements minElementTag maxElementTag")?;
                for _ in 0..h[0] {
                    let b = lines.numbers::<i64>("entity block header")?;
                    let b = header(&b, 4, &lines, "entityDim entityTag elementType numElementsInBlock")?;
                    let is_tet = b[2] == 4 || b[2] == 11;
                    for _ in 0..b[3].max(0) {
                        let e = lines.numbers::<u64>("element tag and node tags")?;
                        if is_tet {
                            let e = header(&e, 5, &lines, "elementTag and 4 node tags")?;
                            tetrahedra.push([e[1], e[2], e[3], e[4]]);
                        }
                    }
                }
                lines.expect("$EndElements")?;
            }
            _ => {}
        }
    }
    if !seen_format {
        return Err(DiscretisationError::File {
            file: file.into(),
            line: 1,
            reason: "no $MeshFormat section: not a Gmsh file".into(),
        });
    }
    if tetrahedra.is_empty() {
        return Err(DiscretisationError::File {
            file: file.into(),
            line: lines.line,
            reason: "the mesh has no tetrahedra".into(),
        });
    }
    // Number the used nodes in order of first use by a tetrahedron (deterministic).
    let mut local: HashMap<u64, usize> = HashMap::new();
    let mut cloud = Cloud::default();
    for (e, tet) in tetrahedra.iter().enumerate() {
        let mut v = [Vector3::zeros(); 4];
        for (c, tag) in tet.iter().enumerate() {
            let x = *coordinates.get(tag).ok_or_else(|| DiscretisationError::File {
                file: file.into(),
                line: 0,
                reason: format!("tetrahedron {} uses undefined node {tag}", e + 1),
            })?;
            v[c] = x;
            local.entry(*tag).or_insert_with(|| {
                cloud.node_positions.push(x);
                cloud.node_positions.len() - 1
            });
        }
        let volume = super::grids::tetrahedron_volume(v);
        if !(volume > 0.0) {
            return Err(DiscretisationError::File {
                file: file.into(),
                line: 0,
                reason: format!("tetrahedron {} is degenerate (zero volume)", e + 1),
            });
        }
        let longest =
            (0..4).flat_map(|a| (a + 1..4).map(move |b| (a, b))).map(|(a, b)| (v[a] - v[b]).norm()).fold(0.0, f64::max);
        cloud.point_positions.push((v[0] + v[1] + v[2] + v[3]) * 0.25);
        cloud.point_volumes.push(volume);
        cloud.point_spacing.push(Vector3::repeat(longest));
        cloud.point_thickness.push(super::grids::tetrahedron_height(v));
    }
    Ok(cloud)
}
