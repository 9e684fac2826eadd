//! The physics a case adds to the discretisation: nodal boundary conditions, rigid walls and
//! rigid indenters,
//! eigenerosion (METHOD.md section 6), and the material cards turned into models of the
//! `variational` crate (section 2). Seizing contact needs no module of its own: it is the
//! shared neighbourhoods of `action::interpolation` and the averaging of the velocity transfer
//! (section 5).

pub mod boundary;
pub mod fracture;
pub mod indenter;
pub mod materials;
