//! The persistent state of a simulation, as flat arrays (structure of arrays) indexed by node
//! or by material point. Scratch memory of the step lives elsewhere (`action::Scratch`).
//!
//! Invariants: material-point masses never change (weak mass conservation); volumes follow
//! `V_p = det(F_p) V_p0`; `point_deformation_at_reconnection` and the shape functions belong to
//! the same configuration (the last reconnection), from which the step mapping starts.

use nalgebra::{Matrix3, Vector3};
use variational::InternalState;

/// `1 / m` of a lumped nodal mass, 0 for a node without mass. A mass below the smallest normal
/// number (2.2e-308 kg) counts as none: it is the sum of underflowed weights (max-ent weights
/// near 2^-1021 at a fine plate's fragments gave a node 4.8e-309 kg), its inverse overflows,
/// and the node's force, as tiny, has no precision left: such a node sent a point's
/// deformation gradient to NaN at 43.7 us of the fine 1.27 mm plate at 300 m/s **(ours)**.
pub fn inverse_mass(m: f64) -> f64 {
    if m >= f64::MIN_POSITIVE {
        1.0 / m
    } else {
        0.0
    }
}

/// Nodes: they carry the motion.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Nodes {
    pub position: Vec<Vector3<f64>>,
    pub reference_position: Vec<Vector3<f64>>,
    pub velocity: Vec<Vector3<f64>>,
    /// Lumped mass `m_a = sum_p m_p N_a(x_p)` (of the current shape functions).
    pub mass: Vec<f64>,
    /// Total force `-dU/dx_a + f_ext` at the current configuration with the current shape
    /// functions: the first half-kick of the next step uses it.
    pub force: Vec<Vector3<f64>>,
    /// External (body) force part of `force`, for the external work.
    pub external_force: Vec<Vector3<f64>>,
    pub body: Vec<u32>,
}

impl Nodes {
    pub fn len(&self) -> usize {
        self.position.len()
    }

    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

/// Material points: they carry mass, volume, deformation and all internal state.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MaterialPoints {
    pub position: Vec<Vector3<f64>>,
    pub reference_position: Vec<Vector3<f64>>,
    pub velocity: Vec<Vector3<f64>>,
    pub mass: Vec<f64>,
    pub reference_volume: Vec<f64>,
    pub volume: Vec<f64>,
    /// Deformation gradient `F_p` at `t_k`.
    pub deformation: Vec<Matrix3<f64>>,
    /// `F_p` at the last reconnection: the step mapping is relative to that configuration.
    pub deformation_at_reconnection: Vec<Matrix3<f64>>,
    /// Internal variables at `t_k` (committed only once a step is accepted).
    pub internal: Vec<InternalState>,
    pub cauchy_stress: Vec<Matrix3<f64>>,
    pub first_piola_stress: Vec<Matrix3<f64>>,
    /// Stored (free) energy per unit reference volume at `t_k`.
    pub stored_energy: Vec<f64>,
    /// Its crack-opening part (`variational::Update::tensile_energy`), per reference volume.
    pub tensile_energy: Vec<f64>,

    /// APIC (`velocity_transfer = "apic"`): the velocity moment `B_p = sum_a N_a v_a (x_a -
    /// x_p)^T` of the last node-to-point transfer; the point's affine velocity field is
    /// `v_p + B_p D_p^{-1} (x - x_p)`. Empty for the other transfers.
    pub velocity_moment: Vec<Matrix3<f64>>,
    /// APIC: the affine kinetic energy per unit mass `tr(B_p D_p^{-1} B_p^T)` on the shape
    /// functions `B_p` was taken on: the budget of the next reconnection's `C_p`. Empty for
    /// the other transfers.
    pub affine_energy: Vec<f64>,
    /// Work dissipated since t = 0, per unit reference volume.
    pub dissipated_energy: Vec<f64>,
    /// The stored energy the point had when it failed (eroded), per unit reference volume.
    pub eroded_energy: Vec<f64>,
    /// The dissipation terms of the incremental potentials so far (`Update::dissipation_potential`,
    /// and the stored energy of failure), per reference volume: the discrete action's account.
    pub dissipation_potential: Vec<f64>,
    pub wave_speed: Vec<f64>,
    /// Reference nodal spacing `h_p` along x, y, z (sets `beta = gamma H_p^{-2}`).
    pub spacing: Vec<Vector3<f64>>,
    /// Thickness of the material point's cell in the reference configuration: with
    /// `det F^(1/3)` the length of its stable step.
    pub thickness: Vec<f64>,
    /// LME multiplier (scaled), kept as the warm start of the next reconnection.
    pub multiplier: Vec<Vector3<f64>>,
    pub material: Vec<u16>,
    pub body: Vec<u32>,
    pub failed: Vec<bool>,
}

impl MaterialPoints {
    pub fn len(&self) -> usize {
        self.position.len()
    }

    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::inverse_mass;

    /// Every nodal mass has a finite inverse: the subnormal mass of a node whose weights
    /// underflowed (4.8e-309 kg, whose inverse overflows to infinity) counts as none.
    #[test]
    fn a_node_with_a_subnormal_mass_has_no_inverse_mass() {
        assert_eq!(inverse_mass(4.849404156330476e-309), 0.0);
        assert!((1.0 / 4.849404156330476e-309_f64).is_infinite(), "the inverse the explicit step used to take");
        assert_eq!(inverse_mass(0.0), 0.0);
        assert!(inverse_mass(f64::MIN_POSITIVE).is_finite() && inverse_mass(f64::MIN_POSITIVE) > 0.0);
        assert_eq!(inverse_mass(2.0), 0.5);
    }
}
