//! Kinematics of the discretisation (METHOD.md section 3): the initial nodes and material
//! points, the range search between them, and the local max-ent shape functions of one point.
//! Nothing here knows the case file, the materials or time.

pub mod discretisation;
pub mod neighbourhoods;
pub mod shape_functions;
pub mod verlet_lists;
