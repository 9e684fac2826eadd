//! otm-var: the Optimal Transportation Meshfree (OTM) method for impact mechanics.
//!
//! One module per concept of the method (see ARCHITECTURE.md): `discretisation` (nodes and
//! material points), `neighbourhoods` (range search, both directions), `shape_functions`
//! (local max-ent), `case` (the input contract), `io` (files), `inspect` (research tools),
//! `cli` (the binary's commands).

pub mod case;
pub mod cli;
pub mod discretisation;
pub mod inspect;
pub mod io;
pub mod neighbourhoods;
pub mod shape_functions;
