//! VTK XML unstructured grids (`.vtu`) of point clouds, appended raw binary with UInt64
//! headers (read by ParaView, VTK and meshio), and `.pvd` collections.
//! Each point is a `VTK_VERTEX` cell so that ParaView renders the cloud directly.

use nalgebra::{Matrix3, Vector3};
use std::fmt::Write as _;

/// One named array attached to the points.
pub enum Field<'a> {
    Scalar(&'a [f64]),
    Vector(&'a [Vector3<f64>]),
    /// Symmetric tensors written as 9 components (ParaView's tensor convention).
    Tensor(&'a [Matrix3<f64>]),
    Integer(&'a [i32]),
}

impl Field<'_> {
    fn len(&self) -> usize {
        match self {
            Field::Scalar(v) => v.len(),
            Field::Vector(v) => v.len(),
            Field::Tensor(v) => v.len(),
            Field::Integer(v) => v.len(),
        }
    }
}

/// Serialise a point cloud with its fields to `.vtu` bytes.
pub fn point_cloud(points: &[Vector3<f64>], fields: &[(&str, Field)]) -> Vec<u8> {
    let n = points.len();
    for (name, f) in fields {
        assert_eq!(f.len(), n, "field {name} has {} values for {n} points", f.len());
    }
    let mut blocks: Vec<Vec<u8>> = Vec::new();
    let mut xml = String::new();
    let mut offset = 0usize;
    let mut array = |xml: &mut String, kind: &str, name: Option<&str>, components: usize, data: Vec<u8>| {
        let name = name.map(|n| format!(" Name=\"{n}\"")).unwrap_or_default();
        let _ = writeln!(xml, "<DataArray type=\"{kind}\"{name} NumberOfComponents=\"{components}\" format=\"appended\" offset=\"{offset}\"/>");
        offset += 8 + data.len();
        blocks.push(data);
    };
    let f64s = |it: &mut dyn Iterator<Item = f64>| it.flat_map(f64::to_le_bytes).collect::<Vec<u8>>();
    xml.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n");
    let _ = writeln!(xml, "<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">");
    xml.push_str("<PointData>\n");
    for (name, f) in fields {
        match f {
            Field::Scalar(v) => array(&mut xml, "Float64", Some(name), 1, f64s(&mut v.iter().copied())),
            Field::Vector(v) => {
                array(&mut xml, "Float64", Some(name), 3, f64s(&mut v.iter().flat_map(|x| [x.x, x.y, x.z])))
            }
            Field::Tensor(v) => array(
                &mut xml,
                "Float64",
                Some(name),
                9,
                f64s(&mut v.iter().flat_map(|m| m.transpose().as_slice().to_vec())),
            ),
            Field::Integer(v) => {
                array(&mut xml, "Int32", Some(name), 1, v.iter().flat_map(|i| i.to_le_bytes()).collect())
            }
        }
    }
    xml.push_str("</PointData>\n<Points>\n");
    array(&mut xml, "Float64", None, 3, f64s(&mut points.iter().flat_map(|x| [x.x, x.y, x.z])));
    xml.push_str("</Points>\n<Cells>\n");
    let ints = |it: &mut dyn Iterator<Item = i64>| it.flat_map(i64::to_le_bytes).collect::<Vec<u8>>();
    array(&mut xml, "Int64", Some("connectivity"), 1, ints(&mut (0..n as i64)));
    array(&mut xml, "Int64", Some("offsets"), 1, ints(&mut (1..=n as i64)));
    array(&mut xml, "UInt8", Some("types"), 1, vec![1u8; n]);
    xml.push_str("</Cells>\n</Piece>\n</UnstructuredGrid>\n<AppendedData encoding=\"raw\">\n_");
    let mut bytes = xml.into_bytes();
    for b in blocks {
        bytes.extend_from_slice(&(b.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&b);
    }
    bytes.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
    bytes
}

/// A `.pvd` collection: `(time, part, file)` entries.
pub fn collection(entries: &[(f64, usize, String)]) -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n");
    for (time, part, file) in entries {
        let _ = writeln!(s, "<DataSet timestep=\"{time:e}\" group=\"\" part=\"{part}\" file=\"{file}\"/>");
    }
    s.push_str("</Collection>\n</VTKFile>\n");
    s
}
