//! Discretisations of every geometry kind: cells tile the body (volumes), masses, surfaces.

use nalgebra::Vector3;
use otm_var::kinematics::discretisation::{discretise, CellKind, Geometry};
use std::f64::consts::PI;
use std::path::Path;

fn volume(g: &Geometry, spacing: f64, cells: CellKind) -> (f64, otm_var::kinematics::discretisation::Cloud) {
    let c = discretise(g, spacing, cells, Path::new(".")).unwrap();
    assert_eq!(c.point_positions.len(), c.point_volumes.len());
    assert!(c.point_volumes.iter().all(|v| *v > 0.0));
    (compensated_sum(&c.point_volumes), c)
}

/// Neumaier summation: the tiling is what is tested, not the round-off of a naive sum of
/// 1e5 cell volumes.
fn compensated_sum(values: &[f64]) -> f64 {
    let (mut sum, mut compensation) = (0.0f64, 0.0f64);
    for &v in values {
        let t = sum + v;
        compensation += if sum.abs() >= v.abs() { (sum - t) + v } else { (v - t) + sum };
        sum = t;
    }
    sum + compensation
}

#[test]
fn box_volume_is_exact() {
    let g = Geometry::Box { min: [-0.05, -0.02, -1.27e-3], max: [0.05, 0.03, 0.0] };
    for cells in [CellKind::Hexahedra, CellKind::Tetrahedra] {
        let (v, c) = volume(&g, 0.7e-3, cells);
        let exact = 0.1 * 0.05 * 1.27e-3;
        assert!(((v - exact) / exact).abs() < 1e-12, "{cells:?}: {v} vs {exact}");
        // Every material point inside the box.
        assert!(c.point_positions.iter().all(|p| p.x > -0.05 && p.x < 0.05 && p.z < 0.0 && p.z > -1.27e-3));
    }
}

#[test]
fn graded_plate_volume_is_exact_and_spacing_grows() {
    for quarter in [false, true] {
        let g = Geometry::Plate {
            center: [0.0, 0.0, -0.635e-3],
            half_width: 0.0508,
            thickness: 1.27e-3,
            fine_radius: 6e-3,
            coarsening: 1.15,
            quarter,
        };
        for cells in [CellKind::Hexahedra, CellKind::Tetrahedra] {
            let (v, c) = volume(&g, 0.4e-3, cells);
            let exact = (2.0f64 * 0.0508).powi(2) * 1.27e-3 / if quarter { 4.0 } else { 1.0 };
            assert!(((v - exact) / exact).abs() < 1e-12, "quarter {quarter} {cells:?}: {v} vs {exact}");
            // Fine near the centre, coarser outwards.
            let near = c.point_positions.iter().zip(&c.point_spacing).filter(|(p, _)| p.x.abs().max(p.y.abs()) < 5e-3);
            assert!(near.map(|(_, h)| h.max()).fold(0.0, f64::max) < 0.41e-3);
            assert!(c.point_spacing.iter().map(|h| h.max()).fold(0.0, f64::max) > 2e-3);
            // Thin coarse cells: in-plane spacing large, through-thickness spacing small.
            assert!(c.point_spacing.iter().all(|h| h.z < 0.43e-3));
        }
    }
}

#[test]
fn cylinder_volume_is_exact() {
    let g = Geometry::Cylinder { base: [0.0, 0.0, 0.0], axis: [0.0, 0.0, 2.0], radius: 3.8e-3, length: 25.4e-3 };
    for cells in [CellKind::Hexahedra, CellKind::Tetrahedra] {
        let (v, c) = volume(&g, 0.8e-3, cells);
        let exact = PI * 3.8e-3f64.powi(2) * 25.4e-3;
        assert!(((v - exact) / exact).abs() < 1e-12, "{cells:?}: {v} vs {exact}");
        // Surface nodes on the cylinder, none outside.
        let r = |p: &Vector3<f64>| p.x.hypot(p.y);
        assert!(c.node_positions.iter().all(|p| r(p) <= 3.8e-3 * (1.0 + 1e-12)));
        let on_surface = c.node_positions.iter().filter(|p| (r(p) - 3.8e-3).abs() < 1e-12).count();
        assert!(on_surface > 0);
    }
    // A tilted axis gives the same volume.
    let tilted = Geometry::Cylinder { base: [1.0, 2.0, 3.0], axis: [1.0, 1.0, 0.5], radius: 1.0, length: 3.0 };
    let (v, _) = volume(&tilted, 0.3, CellKind::Hexahedra);
    assert!(((v - 3.0 * PI) / (3.0 * PI)).abs() < 1e-12);
}

#[test]
fn sphere_surface_nodes_on_sphere_and_volume_converges() {
    let r: f64 = 7.9375e-3 / 2.0;
    let exact = 4.0 / 3.0 * PI * r.powi(3);
    let mut previous = f64::INFINITY;
    for nodes_per_diameter in [12usize, 18, 24] {
        let spacing = 2.0 * r / (nodes_per_diameter - 1) as f64;
        let g = Geometry::Sphere { center: [0.0, 0.0, 5e-3], radius: r, quarter: false, lattice: false };
        let (v, c) = volume(&g, spacing, CellKind::Hexahedra);
        let error = ((v - exact) / exact).abs();
        assert!(error < 0.01, "{nodes_per_diameter} nodes per diameter: volume error {error}");
        // The ball map's cell volumes are quadratures of its Jacobian: already at round-off.
        assert!(error <= previous.max(1e-12), "volume error must not grow under refinement: {error} > {previous}");
        previous = error;
        let distance = |p: &Vector3<f64>| (p - Vector3::new(0.0, 0.0, 5e-3)).norm();
        let n = nodes_per_diameter - 1;
        let surface = c.node_positions.iter().filter(|p| (distance(p) - r).abs() < 1e-12 * r).count();
        assert_eq!(surface, 6 * n * n + 2, "every surface node on the sphere");
        assert!(c.node_positions.iter().all(|p| distance(p) <= r * (1.0 + 1e-12)));
        // The projectile's mass with the tabulated density (METHOD 1): 3.324 g.
        let mass = v * 12695.0;
        assert!((mass - 3.324e-3).abs() / 3.324e-3 < 0.01, "sphere mass {mass}");
        // The quarter model: a quarter of the volume, every node in the quadrant.
        let q = Geometry::Sphere { center: [0.0, 0.0, 5e-3], radius: r, quarter: true, lattice: false };
        let (vq, cq) = volume(&q, spacing, CellKind::Hexahedra);
        assert!(((4.0 * vq - exact) / exact).abs() < 1e-12, "quarter sphere volume {vq}");
        assert!(cq.node_positions.iter().all(|p| p.x >= 0.0 && p.y >= 0.0));
    }
}

const TWO_TETS: &str = "$MeshFormat
4.1 0 8
$EndMeshFormat
$Nodes
1 5 1 5
3 1 0 5
1
2
3
4
5
0 0 0
1 0 0
0 1 0
0 0 1
1 1 1
$EndNodes
$Elements
2 3 1 3
2 1 2 1
1 1 2 3
3 1 4 2
2 1 2 3 4
3 2 3 5 4
$EndElements
";

#[test]
fn gmsh_tetrahedra_give_barycentres_and_volumes() {
    let dir = std::env::temp_dir().join(format!("otm-gmsh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("two.msh"), TWO_TETS).unwrap();
    let c = discretise(&Geometry::Gmsh { file: "two.msh".into() }, 1.0, CellKind::Hexahedra, &dir).unwrap();
    assert_eq!(c.node_positions.len(), 5);
    assert_eq!(c.point_positions.len(), 2, "the triangle block is skipped");
    assert!((c.point_volumes[0] - 1.0 / 6.0).abs() < 1e-15);
    assert!((c.point_positions[0] - Vector3::new(0.25, 0.25, 0.25)).norm() < 1e-15);
    // tet (2,3,5,4): |det| / 6
    let (a, b, cc, d) = (
        Vector3::<f64>::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(1.0, 1.0, 1.0),
        Vector3::new(0.0, 0.0, 1.0),
    );
    let v: f64 = (b - a).cross(&(cc - a)).dot(&(d - a)).abs() / 6.0;
    assert!((c.point_volumes[1] - v).abs() < 1e-15);
}

#[test]
fn bad_gmsh_files_name_the_line() {
    let dir = std::env::temp_dir().join(format!("otm-gmsh-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = TWO_TETS.replace("0 1 0\n", "0 one 0\n");
    std::fs::write(dir.join("bad.msh"), bad).unwrap();
    let e = discretise(&Geometry::Gmsh { file: "bad.msh".into() }, 1.0, CellKind::Hexahedra, &dir).unwrap_err();
    assert!(e.to_string().contains("bad.msh:14:") && e.to_string().contains("`one`"), "{e}");
    std::fs::write(dir.join("old.msh"), "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n").unwrap();
    let e = discretise(&Geometry::Gmsh { file: "old.msh".into() }, 1.0, CellKind::Hexahedra, &dir).unwrap_err();
    assert!(e.to_string().contains("old.msh:2:") && e.to_string().contains("4.1"), "{e}");
    let e = discretise(&Geometry::Gmsh { file: "missing.msh".into() }, 1.0, CellKind::Hexahedra, &dir).unwrap_err();
    assert!(e.to_string().contains("missing.msh") && e.to_string().contains("cannot read"), "{e}");
}

#[test]
fn lattice_sphere_is_exact_in_mass_and_made_of_cubes() {
    let r: f64 = 7.9375e-3 / 2.0;
    let exact = 4.0 / 3.0 * PI * r.powi(3);
    for quarter in [false, true] {
        let g = Geometry::Sphere { center: [0.0, 0.0, 5e-3], radius: r, quarter, lattice: true };
        let (v, c) = volume(&g, 0.7e-3, CellKind::Hexahedra);
        let share = if quarter { 4.0 } else { 1.0 };
        // The tabulated density makes the campaign's sphere weigh 3.324 g (METHOD 1).
        let mass = share * v * 12695.0;
        assert!(((share * v - exact) / exact).abs() < 1e-12, "quarter={quarter}: volume {v}");
        assert!((mass - 3.324e-3).abs() / 3.324e-3 < 0.005, "sphere mass {mass}");
        let h = c.point_thickness[0];
        assert!(c.point_thickness.iter().all(|t| (t - h).abs() < 1e-15), "every cell a cube");
        let centre = Vector3::new(0.0, 0.0, 5e-3);
        // The staircase surface stays within one cell diagonal of the sphere.
        assert!(c.node_positions.iter().all(|p| (p - centre).norm() <= r + 3f64.sqrt() * h));
        if quarter {
            assert!(c.node_positions.iter().all(|p| p.x >= -1e-15 && p.y >= -1e-15));
        }
    }
}

/// A mesh that never ends (a device, a pipe) or is larger than any mesh is refused by name
/// before it is read: `/dev/zero` was read for ever, `/dev/urandom` to gigabytes.
#[test]
fn unbounded_gmsh_files_are_refused_before_reading() {
    let dir = std::env::temp_dir().join(format!("otm-gmsh-unbounded-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for device in ["/dev/zero", "/dev/urandom"] {
        let e = discretise(&Geometry::Gmsh { file: device.into() }, 1.0, CellKind::Hexahedra, &dir).unwrap_err();
        assert!(e.to_string().contains(device) && e.to_string().contains("not a regular file"), "{e}");
    }
    let fifo = dir.join("pipe.msh");
    let _ = std::fs::remove_file(&fifo);
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let e = discretise(&Geometry::Gmsh { file: "pipe.msh".into() }, 1.0, CellKind::Hexahedra, &dir).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
    // A sparse file: no disk used, and its size alone refuses it.
    let huge = std::fs::File::create(dir.join("huge.msh")).unwrap();
    huge.set_len(otm_var::kinematics::discretisation::gmsh::MAX_MESH_BYTES + 1).unwrap();
    let e = discretise(&Geometry::Gmsh { file: "huge.msh".into() }, 1.0, CellKind::Hexahedra, &dir).unwrap_err();
    assert!(e.to_string().contains("huge.msh") && e.to_string().contains("larger than any mesh"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
