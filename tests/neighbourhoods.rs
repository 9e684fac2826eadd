//! Neighbourhoods equal a brute-force search, for both spatial indices, with two bodies in
//! contact range; the node -> pair transpose lists exactly the same pairs.

use nalgebra::Vector3;
use otm_var::kinematics::neighbourhoods::{NeighbourQuery, Neighbourhoods, SearchBackend};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn brute_force(q: &NeighbourQuery) -> Vec<Vec<u32>> {
    (0..q.point_position.len())
        .map(|p| {
            (0..q.node_position.len() as u32)
                .filter(|&a| {
                    let offset = q.node_position[a as usize] - q.point_position[p];
                    if q.node_body[a as usize] == q.point_body[p] {
                        offset.component_div(&q.support[p]).norm() <= 1.0
                    } else {
                        offset.norm() <= q.contact_radius
                    }
                })
                .collect()
        })
        .collect()
}

#[test]
fn both_backends_equal_brute_force() {
    let mut rng = StdRng::seed_from_u64(11);
    for trial in 0..4 {
        let n_nodes = 3000;
        let n_points = 2000;
        let node_position: Vec<Vector3<f64>> =
            (0..n_nodes).map(|_| Vector3::from_fn(|_, _| rng.random_range(0.0..1.0))).collect();
        // Two bodies split by the plane x = 0.5, so contact pairs exist across it.
        let node_body: Vec<u32> = node_position.iter().map(|x| (x.x > 0.5) as u32).collect();
        let point_position: Vec<Vector3<f64>> =
            (0..n_points).map(|_| Vector3::from_fn(|_, _| rng.random_range(-0.05..1.05))).collect();
        let point_body: Vec<u32> = point_position.iter().map(|x| (x.x > 0.5) as u32).collect();
        // Graded radii, as a graded plate gives.
        // Graded radii, as a graded plate gives; anisotropic (thin in z) in odd trials.
        let support: Vec<Vector3<f64>> = point_position
            .iter()
            .map(|x| {
                let r = 0.05 + 0.1 * x.y * (trial as f64 + 1.0) / 4.0;
                Vector3::new(r, r, if trial % 2 == 1 { 0.3 * r } else { r })
            })
            .collect();
        let q = NeighbourQuery {
            node_position: &node_position,
            node_body: &node_body,
            point_position: &point_position,
            point_body: &point_body,
            support: &support,
            contact_radius: 0.03 * trial as f64,
            contact_axes: None,
        };
        let expected = brute_force(&q);
        for backend in [SearchBackend::CellList, SearchBackend::RTree] {
            let h = Neighbourhoods::build(&q, backend);
            for (p, expected_nodes) in expected.iter().enumerate() {
                let mut found = h.nodes_of(p).to_vec();
                found.sort_unstable();
                assert_eq!(&found, expected_nodes, "{backend:?} trial {trial} point {p}");
            }
            // Transpose: node a's pairs are exactly the pairs naming a, in increasing order.
            let transpose = h.node_pairs(n_nodes);
            for a in 0..n_nodes {
                let pairs = transpose.of(a);
                assert!(pairs.windows(2).all(|w| w[0] < w[1]));
                assert!(pairs.iter().all(|&k| h.pair_node[k as usize] == a as u32));
                assert_eq!(pairs.len(), h.pair_node.iter().filter(|&&b| b == a as u32).count());
            }
        }
        if trial > 0 {
            let contact_pairs: usize = (0..n_points)
                .map(|p| expected[p].iter().filter(|&&a| node_body[a as usize] != point_body[p]).count())
                .sum();
            assert!(contact_pairs > 0, "the test must exercise contact pairs");
        }
    }
}

#[test]
fn thread_count_does_not_change_neighbourhoods() {
    let mut rng = StdRng::seed_from_u64(5);
    let node_position: Vec<Vector3<f64>> =
        (0..5000).map(|_| Vector3::from_fn(|_, _| rng.random_range(0.0..1.0))).collect();
    let node_body = vec![0; 5000];
    let point_position: Vec<Vector3<f64>> =
        (0..4000).map(|_| Vector3::from_fn(|_, _| rng.random_range(0.0..1.0))).collect();
    let point_body = vec![0; 4000];
    let support = vec![Vector3::repeat(0.08); 4000];
    let q = NeighbourQuery {
        node_position: &node_position,
        node_body: &node_body,
        point_position: &point_position,
        point_body: &point_body,
        support: &support,
        contact_radius: 0.0,
        contact_axes: None,
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| Neighbourhoods::build(&q, SearchBackend::CellList));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| Neighbourhoods::build(&q, SearchBackend::CellList));
    assert_eq!(one, two);
}

/// A cloud whose bounding box is mostly empty (a far cluster, as a graded plate's coarse rim
/// or a flying fragment makes): the cell list takes its sparse path (rows and bisection, the
/// dense grid would have 1.3 M cells for 3 050 nodes) and must still equal the brute force.
#[test]
fn sparse_cell_list_equals_brute_force() {
    let mut rng = StdRng::seed_from_u64(23);
    let mut node_position: Vec<Vector3<f64>> =
        (0..3000).map(|_| Vector3::from_fn(|_, _| rng.random_range(0.0..1.0))).collect();
    node_position.extend((0..50).map(|_| Vector3::from_fn(|_, _| rng.random_range(40.0..41.0))));
    let node_body = vec![0; node_position.len()];
    let mut point_position: Vec<Vector3<f64>> =
        (0..2000).map(|_| Vector3::from_fn(|_, _| rng.random_range(0.0..1.0))).collect();
    point_position.extend((0..20).map(|_| Vector3::from_fn(|_, _| rng.random_range(40.2..40.8))));
    let point_body = vec![0; point_position.len()];
    // Needle supports along x, as the graded plates' rims have.
    let support: Vec<Vector3<f64>> = point_position
        .iter()
        .map(|x| if x.x > 10.0 { Vector3::repeat(0.6) } else { Vector3::new(0.3, 0.06, 0.06) })
        .collect();
    let q = NeighbourQuery {
        node_position: &node_position,
        node_body: &node_body,
        point_position: &point_position,
        point_body: &point_body,
        support: &support,
        contact_radius: 0.0,
        contact_axes: None,
    };
    let expected = brute_force(&q);
    let h = Neighbourhoods::build(&q, SearchBackend::CellList);
    for (p, expected_nodes) in expected.iter().enumerate() {
        let mut found = h.nodes_of(p).to_vec();
        found.sort_unstable();
        assert_eq!(&found, expected_nodes, "point {p}");
    }
    assert!(expected.iter().skip(2000).all(|n| n.len() >= 4), "the far cluster's points must have neighbours");
}

/// Adding another neighbourhood's nodes to some points keeps every other point's pairs, the
/// order of the nodes already there, adds each new node once, and gives scatter chunks that
/// cover the nodes touched.
#[test]
fn nodes_of_a_previous_neighbourhood_join_the_chosen_points_once() {
    let current =
        Neighbourhoods { point_offsets: vec![0, 2, 3, 5], pair_node: vec![4, 1, 2, 0, 3], chunks: Vec::new() };
    let previous =
        Neighbourhoods { point_offsets: vec![0, 1, 3, 6], pair_node: vec![9, 2, 7, 3, 8, 0], chunks: Vec::new() };
    let joined = current.with_nodes_of(&previous, &[0, 2]);
    assert_eq!(joined.nodes_of(0), &[4, 1, 9]);
    assert_eq!(joined.nodes_of(1), &[2]);
    assert_eq!(joined.nodes_of(2), &[0, 3, 8]);
    assert_eq!(joined.point_offsets, vec![0, 3, 4, 7]);
    assert_eq!(joined.chunks.len(), 1);
    assert_eq!(joined.chunks[0].points, 0..3);
    assert_eq!(joined.chunks[0].nodes, 0..10);
}

/// Verlet lists over a cloud in motion (random walks of points and nodes, 60 steps, with
/// contact by radius and by box): at every step exactly the neighbourhoods of a full search
/// (as sorted lists), while built again only when the motion used up the skin.
#[test]
fn verlet_lists_equal_a_full_search_while_the_cloud_moves() {
    use otm_var::kinematics::verlet_lists::VerletLists;
    let mut rng = StdRng::seed_from_u64(5);
    for contact_box in [false, true] {
        let mut node_position: Vec<Vector3<f64>> =
            (0..2000).map(|_| Vector3::from_fn(|_, _| rng.random_range(0.0..1.0))).collect();
        let node_body: Vec<u32> = node_position.iter().map(|x| (x.x > 0.5) as u32).collect();
        let mut point_position: Vec<Vector3<f64>> =
            (0..1500).map(|_| Vector3::from_fn(|_, _| rng.random_range(0.0..1.0))).collect();
        let point_body: Vec<u32> = point_position.iter().map(|x| (x.x > 0.5) as u32).collect();
        let support: Vec<Vector3<f64>> =
            point_position.iter().map(|x| Vector3::new(0.08, 0.08, 0.04 + 0.04 * x.y)).collect();
        let contact_axes: Vec<Vector3<f64>> = support.iter().map(|s| s * 0.5).collect();
        let mut lists = VerletLists::new(0.02);
        for step in 0..60 {
            let q = NeighbourQuery {
                node_position: &node_position,
                node_body: &node_body,
                point_position: &point_position,
                point_body: &point_body,
                support: &support,
                contact_radius: 0.05,
                contact_axes: contact_box.then_some(contact_axes.as_slice()),
            };
            let expected = Neighbourhoods::build(&q, SearchBackend::CellList).sorted_by_node();
            let found = lists.neighbourhoods(&q, SearchBackend::CellList);
            assert_eq!(found.point_offsets, expected.point_offsets, "step {step}");
            assert_eq!(found.pair_node, expected.pair_node, "step {step}");
            for x in node_position.iter_mut().chain(point_position.iter_mut()) {
                *x += Vector3::from_fn(|_, _| rng.random_range(-0.002..0.002));
            }
        }
        // Each step moves a point and a node by at most 0.0035 each: a build every ~3 steps at
        // worst, far fewer in practice.
        assert!(lists.builds > 1 && lists.builds < 30, "{} builds in 60 steps", lists.builds);
    }
}
