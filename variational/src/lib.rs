//! Variational constitutive updates for finite-deformation solids.
//!
//! Every model is an energy first: a material-point update receives the new deformation
//! gradient `F_{k+1}`, the internal state at `t_k` and the step `h`, and returns the first
//! Piola stress `P = dW_k/dF`, the Cauchy stress, the new internal state and the incremental
//! energy `W_k(F_{k+1})` split into stored (free) energy and dissipated work
//! (Ortiz & Stainier 1999). Elastic models dissipate nothing and `W_k` is the strain energy.
//!
//! The crate stands alone: it knows nothing of nodes, shape functions or time integration.

// `!(x > y)` is how NaN is rejected along with out-of-range values: keep it.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod admissible;
pub mod conic;
pub mod elastic;
pub mod eos;
pub mod error;
pub mod j2;
pub mod kinematics;
pub mod paths;

pub use elastic::{CrackSplit, Hencky, NeoHookean};
pub use eos::MieGruneisen;
pub use error::MaterialError;
pub use j2::{J2Parameters, J2Thermoviscoplastic, UpdateRoute};

use nalgebra::{Matrix3, SMatrix};

/// Consistent tangent `dP/dF` as a 9 x 9 matrix on column-major `vec(F)`:
/// entry `(i + 3 J, k + 3 L)` is `dP_iJ / dF_kL`.
pub type Tangent = SMatrix<f64, 9, 9>;

/// Internal variables a material point carries between steps (all models share one layout,
/// so that the solver can store them as flat arrays; elastic models leave them untouched).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InternalState {
    /// Plastic part of the deformation gradient, `F = F^e F^p`, `det F^p = 1`.
    pub plastic_deformation: Matrix3<f64>,
    /// Equivalent (accumulated) plastic strain `eps_p`.
    pub plastic_strain: f64,
    /// Absolute temperature `T` (K).
    pub temperature: f64,
}

impl InternalState {
    /// The virgin state at temperature `T`: `F^p = I`, `eps_p = 0`.
    pub fn virgin(temperature: f64) -> Self {
        Self { plastic_deformation: Matrix3::identity(), plastic_strain: 0.0, temperature }
    }
}

/// Result of one material-point update, per unit reference volume.
#[derive(Clone, Debug)]
pub struct Update {
    /// First Piola-Kirchhoff stress `P = dW_k/dF`.
    pub first_piola: Matrix3<f64>,
    /// Cauchy stress `sigma = P F^T / det F`.
    pub cauchy: Matrix3<f64>,
    /// Internal state at `t_{k+1}` (commit only once the step is accepted).
    pub state: InternalState,
    /// Stored (free) energy density at `t_{k+1}`.
    pub stored_energy: f64,
    /// The part of the stored energy that can open a crack: the deviatoric elastic energy plus
    /// the volumetric energy of a dilatation (`J > 1`); the volumetric energy of a compression
    /// is excluded, as a crack does not relieve it (the volumetric-deviatoric split of Amor,
    /// Marigo & Maurini, J. Mech. Phys. Solids 57, 1209-1229, 2009); or, with the material's
    /// [`CrackSplit::Spectral`], the energy of its positive principal elastic strains.
    /// Eigenerosion's `energy = "tensile"` and `"spectral"` read it.
    pub tensile_energy: f64,
    /// Work dissipated over the step, per unit reference volume: the plastic work, booked as
    /// dissipated energy and (its Taylor-Quinney share) as heat.
    pub dissipated_energy: f64,
    /// The step's dissipation term of the incremental potential `W_k` (J2: `int_0^d g(s) ds`
    /// with the rate `s/h` along the increment), per unit reference volume: what the discrete
    /// action and Newton's functional contain. It differs from the work (rate-dependent flow
    /// is not a potential of the rate alone), and is never booked as energy.
    pub dissipation_potential: f64,
    /// The change of the stored energy by the step's heating at the end-of-step deformation,
    /// `W(F_{k+1}, T_{k+1}) - W(F_{k+1}, T_k)`, per unit reference volume (J2: the moduli's
    /// thermal softening and the equation of state's thermal pressure; the update itself runs
    /// at `T_k`, heating is staggered). Zero for isothermal materials.
    pub heating_energy: f64,
    /// Plastic power per unit reference volume (dissipated work / h).
    pub plastic_power: f64,
    /// Current dilatational wave speed `sqrt((K + 4G/3) / rho)` (m/s) for the stable step.
    pub wave_speed: f64,
}

/// A material-point constitutive update derived from an incremental energy `W_k(F)`.
pub trait Material: Send + Sync + std::fmt::Debug {
    /// Mass density in the reference configuration (kg/m^3).
    fn density(&self) -> f64;

    /// The state a material point starts from at temperature `T`.
    fn initial_state(&self, temperature: f64) -> InternalState {
        InternalState::virgin(temperature)
    }

    /// Minimise the incremental energy at `F_{k+1}` from `state` over a step `h`.
    fn update(
        &self,
        deformation_gradient: &Matrix3<f64>,
        state: &InternalState,
        step: f64,
    ) -> Result<Update, MaterialError>;

    /// The response at `F` with the internal variables of `state` held (no flow, no heating,
    /// nothing dissipated): the stress and stored energy of a state between updates. The
    /// variational mode commits the internal variables of the update at its quadrature point
    /// and the stress and energy at the end of the step from them. Models without internal
    /// variables (the elastic ones) need not override it: their update is that response.
    fn frozen_response(
        &self,
        deformation_gradient: &Matrix3<f64>,
        state: &InternalState,
        step: f64,
    ) -> Result<Update, MaterialError> {
        self.update(deformation_gradient, state, step)
    }

    /// Dilatational wave speed in the undeformed state at temperature `T`.
    fn reference_wave_speed(&self, temperature: f64) -> f64;

    /// The shear modulus over the dilatational one, `mu / (rho c^2)`, of the undeformed,
    /// unsoftened material (its largest value: thermal softening lowers it). The default,
    /// 1/2, is the largest a non-negative Poisson ratio gives.
    fn reference_shear_fraction(&self) -> f64 {
        0.5
    }

    /// The temperature at which the model has no strength left (K), if it has one.
    fn melting_temperature(&self) -> Option<f64> {
        None
    }

    /// The consistent tangent `d^2 W_k / dF^2 = dP/dF` at `F_{k+1}` from `state` (for the
    /// implicit mode). The default differentiates [`Material::update`] by central differences
    /// (step `1e-7 |F|`, accurate to about 1e-8 relative); models override it with the
    /// closed form.
    fn tangent(
        &self,
        deformation_gradient: &Matrix3<f64>,
        state: &InternalState,
        step: f64,
    ) -> Result<Tangent, MaterialError> {
        let eps = 1e-7 * deformation_gradient.norm().max(1.0);
        let mut tangent = Tangent::zeros();
        for column in 0..9 {
            let mut plus = *deformation_gradient;
            plus.as_mut_slice()[column] += eps;
            let mut minus = *deformation_gradient;
            minus.as_mut_slice()[column] -= eps;
            let dp = (self.update(&plus, state, step)?.first_piola - self.update(&minus, state, step)?.first_piola)
                / (2.0 * eps);
            tangent.column_mut(column).copy_from_slice(dp.as_slice());
        }
        match tangent.iter().find(|x| !x.is_finite()) {
            Some(&value) => Err(MaterialError::NonFinite { what: "consistent tangent", value }),
            None => Ok(tangent),
        }
    }

    /// Update and tangent together, the tangent written into `tangent` (a 9x9 matrix is
    /// worth not moving: the caller owns its storage, e.g. one slot per material point).
    /// Models that share work between the two override this.
    fn update_with_tangent(
        &self,
        deformation_gradient: &Matrix3<f64>,
        state: &InternalState,
        step: f64,
        tangent: &mut Tangent,
    ) -> Result<Update, MaterialError> {
        *tangent = self.tangent(deformation_gradient, state, step)?;
        self.update(deformation_gradient, state, step)
    }
}
