//! J2 thermo-viscoplasticity by a variational constitutive update (METHOD.md section 2;
//! Ortiz & Stainier 1999, Yang, Stainier & Ortiz 2006).
//!
//! Kinematics `F = F^e F^p`, `det F^p = 1`; Hencky elasticity in the logarithmic elastic strain
//! `e = log V^e` with shear and bulk moduli falling linearly to zero at the melting
//! temperature: `mu(T) = mu_0 theta(T)`, `K(T) = K_0 theta(T)`, `theta = 1 - (T - T0)/(Tm - T0)`;
//! or, with an equation of state, the Mie-Grueneisen pressure instead of `K(T) tr e`.
//!
//! Flow stress: `g(eps_p, epsdot) = sigma_c(eps_p, T) (1 + epsdot/epsdot_0)^(1/m)` with
//! `sigma_c = Y(T) (1 + eps_p/eps_p0)^(1/n)`, `Y(T) = sigma_y theta(T)^l`.
//!
//! The update minimises over the increment `d >= 0` (and the flow direction) the incremental
//! potential `W_k = W^e(e^tr - d sqrt(3/2) N) + int_0^d g(eps_p + s, s/h) ds`. Radial return on the
//! log strains reduces it to the convex scalar equation `G(d) = q^tr - 3 mu d - g(eps_p + d, d/h)
//! = 0` (`q^tr` the trial von Mises Kirchhoff stress), solved by a Newton iteration safeguarded by
//! the bracket `[0, q^tr / 3 mu]`. The same problem in general form (a deviatoric plastic strain
//! increment and a second-order cone) is solved by Clarabel in [`crate::conic`]; both agree.
//!
//! Heating is staggered: the mechanical update runs at the temperature of `t_k`, then
//! `rho c dT = beta D` with `D` the work dissipated over the step.

use crate::admissible::{check_tangent, check_update_input, check_update_output};
use crate::eos::MieGruneisen;
use crate::error::require_positive;
use crate::kinematics::{from_principal, jacobian};
use crate::{InternalState, Material, MaterialError, Update};
use nalgebra::{Matrix3, Vector3};
use std::sync::LazyLock;

/// 4- and 8-point Gauss-Legendre points and weights on [-1, 1] (the dissipation integral's rules).
static GAUSS_4: LazyLock<(Vec<f64>, Vec<f64>)> = LazyLock::new(|| crate::kinematics::gauss_legendre(4));
static GAUSS_8: LazyLock<(Vec<f64>, Vec<f64>)> = LazyLock::new(|| crate::kinematics::gauss_legendre(8));

/// The dissipation integral takes its 4-point closed-form-rate rule when
/// `eps_p + eps_p0 > SMOOTH_HARDENING_RATIO * increment` (hardening smooth over the increment).
const SMOOTH_HARDENING_RATIO: f64 = 10.0;

/// Parameters of the J2 thermo-viscoplastic model (METHOD.md section 2 names).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct J2Parameters {
    pub density: f64,
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    pub yield_stress: f64,
    pub reference_plastic_strain: f64,
    pub hardening_exponent: f64,
    pub reference_strain_rate: f64,
    pub rate_sensitivity_exponent: f64,
    pub specific_heat: f64,
    pub reference_temperature: f64,
    pub melting_temperature: f64,
    pub thermal_softening_exponent: f64,
    pub taylor_quinney: f64,
    pub eos: Option<MieGruneisen>,
}

/// Which solver minimises the incremental potential.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpdateRoute {
    /// Safeguarded scalar Newton on the radial-return equation.
    #[default]
    Newton,
    /// The general form (deviatoric plastic strain increment, second-order cone) by Clarabel.
    Clarabel,
}

/// The J2 thermo-viscoplastic material.
#[derive(Clone, Debug)]
pub struct J2Thermoviscoplastic {
    pub p: J2Parameters,
    shear0: f64,
    bulk0: f64,
    pub route: UpdateRoute,
    /// The crack-driving part of the energy it reports (spectral: of the elastic log strains,
    /// the volumetric energy of a dilatation from the equation of state if there is one).
    pub crack_split: crate::CrackSplit,
}

/// `g(d) = Y(T) (1 + (eps_p + d)/eps_p0)^(1/n) (1 + d/(h epsdot_0))^(1/m)` for one update.
#[derive(Clone, Copy, Debug)]
pub struct FlowLaw {
    softened_yield: f64,
    plastic_strain: f64,
    reference_plastic_strain: f64,
    inverse_n: f64,
    inverse_m: f64,
    inverse_reference_increment: f64,
}

impl FlowLaw {
    /// `sigma_c(eps_p + d)` (no rate factor).
    pub fn hardening(&self, increment: f64) -> f64 {
        self.softened_yield
            * (1.0 + (self.plastic_strain + increment) / self.reference_plastic_strain).powf(self.inverse_n)
    }

    /// The plastic work of the increment `d` over the step: the flow stress at the step's rate
    /// `d/h` (the rate factor is constant over a step of constant rate) times the hardening
    /// integrated over the increment,
    /// `W_p = (1 + d/(h epsdot_0))^(1/m) int_0^d sigma_c(eps_p + s) ds`,
    /// `int_0^d sigma_c = Y eps_p0 n/(n+1) B_0^k ((1 + d/(eps_p0 B_0))^k - 1)`,
    /// `B_0 = 1 + eps_p/eps_p0`, `k = (n+1)/n` (written with `exp_m1` and `ln_1p`, exact for
    /// small increments).
    pub fn work(&self, increment: f64) -> f64 {
        if increment <= 0.0 {
            return 0.0;
        }
        let k = 1.0 + self.inverse_n;
        let base = 1.0 + self.plastic_strain / self.reference_plastic_strain;
        let hardening_integral = self.softened_yield * self.reference_plastic_strain / k
            * base.powf(k)
            * (k * (increment / (self.reference_plastic_strain * base)).ln_1p()).exp_m1();
        let rate = (1.0 + increment * self.inverse_reference_increment).powf(self.inverse_m);
        rate * hardening_integral
    }

    /// `(g(d), g'(d))`, both power laws through one exponential:
    /// `g = Y exp(ln(1 + (eps_p + d)/eps_p0)/n + ln(1 + d/(h epsdot_0))/m)`,
    /// `g' = g (1/(n (eps_p0 + eps_p + d)) + 1/(m (h epsdot_0 + d)))`.
    pub fn stress(&self, increment: f64) -> (f64, f64) {
        let hardening_base = 1.0 + (self.plastic_strain + increment) / self.reference_plastic_strain;
        let rate = 1.0 + increment * self.inverse_reference_increment;
        let g = self.softened_yield * (self.inverse_n * hardening_base.ln() + self.inverse_m * rate.ln()).exp();
        let slope = self.inverse_n / (self.reference_plastic_strain * hardening_base)
            + self.inverse_m * self.inverse_reference_increment / rate;
        (g, g * slope)
    }
}

/// Principal quantities of an update that its tangent needs.
struct Principal {
    /// Eigenvalues `x_i` of the trial `b^e` and their directions (columns).
    stretches_squared: Vector3<f64>,
    directions: Matrix3<f64>,
    dev_trial: Vector3<f64>,
    increment: f64,
    /// `dg/dd` at the converged increment.
    slope: f64,
    /// Principal Kirchhoff stresses after the return.
    tau: Vector3<f64>,
}

/// The trial state and the converged increment of one radial return.
#[derive(Clone, Copy, Debug)]
pub struct Return {
    /// Plastic increment `d` (equivalent plastic strain over the step).
    pub increment: f64,
    /// Flow stress at the converged increment (von Mises Kirchhoff stress after return).
    pub flow_stress: f64,
    /// `dg/dd` at the converged increment (0 when elastic).
    pub slope: f64,
    pub iterations: usize,
}

fn positive_below(name: &'static str, value: f64, limit: f64, reason: &'static str) -> Result<(), MaterialError> {
    if value.is_finite() && value > 0.0 && value <= limit {
        Ok(())
    } else {
        Err(MaterialError::Parameter { name, value, reason })
    }
}

impl J2Thermoviscoplastic {
    /// Build, checking every parameter (each error names it).
    pub fn new(p: J2Parameters, route: UpdateRoute) -> Result<Self, MaterialError> {
        require_positive("density", p.density)?;
        let moduli = crate::elastic::ElasticModuli::from_young_poisson(p.youngs_modulus, p.poisson_ratio)?;
        for (name, v) in [
            ("yield_stress", p.yield_stress),
            ("reference_plastic_strain", p.reference_plastic_strain),
            ("hardening_exponent", p.hardening_exponent),
            ("reference_strain_rate", p.reference_strain_rate),
            ("rate_sensitivity_exponent", p.rate_sensitivity_exponent),
            ("specific_heat", p.specific_heat),
            ("reference_temperature", p.reference_temperature),
            ("thermal_softening_exponent", p.thermal_softening_exponent),
        ] {
            require_positive(name, v)?;
        }
        if !(p.melting_temperature > p.reference_temperature) {
            return Err(MaterialError::Parameter {
                name: "melting_temperature",
                value: p.melting_temperature,
                reason: "must exceed reference_temperature",
            });
        }
        positive_below("taylor_quinney", p.taylor_quinney, 1.0, "must lie in (0, 1]")?;
        if let Some(eos) = p.eos {
            require_positive("eos.c0", eos.c0)?;
            require_positive("eos.s", eos.s)?;
            require_positive("eos.gamma0", eos.gamma0)?;
        }
        Ok(Self { p, shear0: moduli.shear, bulk0: moduli.bulk, route, crack_split: crate::CrackSplit::default() })
    }

    /// `theta(T) = 1 - (T - T0)/(Tm - T0)`, clamped to [0, 1].
    pub fn homologous_factor(&self, temperature: f64) -> f64 {
        (1.0 - (temperature - self.p.reference_temperature)
            / (self.p.melting_temperature - self.p.reference_temperature))
            .clamp(0.0, 1.0)
    }

    /// Shear and bulk moduli at `T`.
    pub fn moduli(&self, temperature: f64) -> (f64, f64) {
        let t = self.homologous_factor(temperature);
        (self.shear0 * t, self.bulk0 * t)
    }

    /// `sigma_c(eps_p, T) = sigma_y theta^l (1 + eps_p/eps_p0)^(1/n)`.
    pub fn hardening_stress(&self, plastic_strain: f64, temperature: f64) -> f64 {
        let p = &self.p;
        p.yield_stress
            * self.homologous_factor(temperature).powf(p.thermal_softening_exponent)
            * (1.0 + plastic_strain / p.reference_plastic_strain).powf(1.0 / p.hardening_exponent)
    }

    /// Flow stress `g = sigma_c(eps_p, T) (1 + epsdot/epsdot_0)^(1/m)` and `dg/d(increment)` at
    /// increment `d` over the step `h` (`eps_p + d`, rate `d/h`).
    pub fn flow_stress(&self, plastic_strain: f64, increment: f64, step: f64, temperature: f64) -> (f64, f64) {
        self.flow_law(plastic_strain, step, temperature).stress(increment)
    }

    /// The flow law of one update (state, step and temperature fixed), its constants hoisted.
    pub fn flow_law(&self, plastic_strain: f64, step: f64, temperature: f64) -> FlowLaw {
        let p = &self.p;
        FlowLaw {
            softened_yield: p.yield_stress * self.homologous_factor(temperature).powf(p.thermal_softening_exponent),
            plastic_strain,
            reference_plastic_strain: p.reference_plastic_strain,
            inverse_n: 1.0 / p.hardening_exponent,
            inverse_m: 1.0 / p.rate_sensitivity_exponent,
            inverse_reference_increment: 1.0 / (step * p.reference_strain_rate),
        }
    }

    /// Work dissipated by the increment: `int_0^d g(eps_p + s, s/h) ds`. Both power laws
    /// rise steeply from `s = 0` (`(1 + s/c)^(1/k)` with small `c`): the substitution
    /// `s = d u^4` smooths them and 8-point Gauss-Legendre in `u` integrates the rest to better
    /// than 1e-7 relative (6 points do not: the `P = dW_k/dF` test at 1e-6 fails with them).
    pub fn dissipation(&self, plastic_strain: f64, increment: f64, step: f64, temperature: f64) -> f64 {
        self.dissipation_with(&self.flow_law(plastic_strain, step, temperature), plastic_strain, increment)
    }

    /// [`Self::dissipation`] with the step's flow law already built.
    fn dissipation_with(&self, law: &FlowLaw, plastic_strain: f64, increment: f64) -> f64 {
        if increment <= 0.0 {
            return 0.0;
        }
        if plastic_strain + self.p.reference_plastic_strain > SMOOTH_HARDENING_RATIO * increment {
            // The hardening factor is smooth over the increment: integrate the rate factor in
            // closed form through its potential Phi(s) = int_0^s (1 + r/a)^(1/m) dr
            // = a/k ((1 + s/a)^k - 1), k = (m + 1)/m, and the hardening in t = Phi(s)/Phi(d)
            // by 4-point Gauss-Legendre.
            let a = 1.0 / law.inverse_reference_increment;
            let k = 1.0 + law.inverse_m;
            let phi = a / k * ((1.0 + increment / a).powf(k) - 1.0);
            let (points, weights) = &*GAUSS_4;
            let mut mean = 0.0;
            for (x, w) in points.iter().zip(weights) {
                let t = 0.5 * (1.0 + x);
                let s = a * ((1.0 + t * phi * k / a).powf(1.0 / k) - 1.0);
                mean += 0.5 * w * law.hardening(s);
            }
            return phi * mean;
        }
        let (points, weights) = &*GAUSS_8;
        let mut sum = 0.0;
        for (x, w) in points.iter().zip(weights) {
            let u = 0.5 * (1.0 + x);
            let u3 = u * u * u;
            sum += 0.5 * w * 4.0 * u3 * increment * law.stress(increment * u3 * u).0;
        }
        sum
    }

    /// Radial return: solve `q^tr - 3 mu d = g(eps_p + d, d/h)` for `d >= 0` by Newton
    /// safeguarded with the bracket `[0, q^tr / 3 mu]` (bisection when Newton leaves it).
    pub fn radial_return(
        &self,
        trial: f64,
        shear: f64,
        plastic_strain: f64,
        step: f64,
        temperature: f64,
    ) -> Result<Return, MaterialError> {
        self.radial_return_with(&self.flow_law(plastic_strain, step, temperature), trial, shear)
    }

    /// [`Self::radial_return`] with the step's flow law already built.
    fn radial_return_with(&self, law: &FlowLaw, trial: f64, shear: f64) -> Result<Return, MaterialError> {
        if !(trial.is_finite() && shear.is_finite()) {
            // An absurd (finite) deformation overflows the trial strain or stress.
            return Err(MaterialError::NonFinite { what: "trial equivalent stress", value: trial });
        }
        let plastic_strain = law.plastic_strain;
        let yield_now = law.hardening(0.0);
        if trial <= yield_now || shear <= 0.0 {
            return Ok(Return { increment: 0.0, flow_stress: trial, slope: 0.0, iterations: 0 });
        }
        let residual = |d: f64| {
            let (g, dg) = law.stress(d);
            (trial - 3.0 * shear * d - g, -3.0 * shear - dg)
        };
        let (mut lo, mut hi) = (0.0, trial / (3.0 * shear));
        // Start from the rate-independent elastic-perfectly-plastic estimate.
        let mut d = ((trial - yield_now) / (3.0 * shear)).clamp(0.0, hi);
        for iteration in 1..=100 {
            let (r, dr) = residual(d);
            if r > 0.0 {
                lo = d;
            } else {
                hi = d;
            }
            let scale = trial.abs().max(f64::MIN_POSITIVE);
            if r.abs() <= 1e-13 * scale || hi - lo <= 1e-15 * (hi.abs() + 1e-300) {
                let flow = trial - 3.0 * shear * d;
                return Ok(Return { increment: d, flow_stress: flow, slope: -dr - 3.0 * shear, iterations: iteration });
            }
            let newton = d - r / dr;
            d = if newton > lo && newton < hi && newton.is_finite() { newton } else { 0.5 * (lo + hi) };
        }
        Err(MaterialError::NotConverged {
            reason: format!("radial return: q_trial = {trial:e}, eps_p = {plastic_strain:e}"),
        })
    }

    /// Elastic trial: principal log strains and directions of `F (F^p)^{-1}`.
    /// Principal log strains, their directions and the eigenvalues of the trial
    /// `b^e = F^e F^e^T`, `F^e = F (F^p)^{-1}`, and `(F^p)^{-1}`.
    #[allow(clippy::type_complexity)]
    fn trial(
        &self,
        f: &Matrix3<f64>,
        state: &InternalState,
    ) -> Result<(Vector3<f64>, Matrix3<f64>, Matrix3<f64>, Vector3<f64>), MaterialError> {
        let fp_inv = state.plastic_deformation.try_inverse().ok_or(MaterialError::Inadmissible { determinant: 0.0 })?;
        let fe = f * fp_inv;
        let (x, directions) = crate::kinematics::symmetric_eigen3(&(fe * fe.transpose()));
        Ok((x.map(|l2| 0.5 * l2.max(f64::MIN_POSITIVE).ln()), directions, fp_inv, x))
    }

    /// The update with the Newton or Clarabel route for the plastic increment (none when
    /// `frozen`: the elastic response of the state), and on request the closed-form
    /// consistent tangent (see [`Material::tangent`] below for the formulas).
    fn update_with(
        &self,
        f: &Matrix3<f64>,
        state: &InternalState,
        step: f64,
        tangent_out: Option<&mut crate::Tangent>,
        frozen: bool,
    ) -> Result<Update, MaterialError> {
        check_update_input(f, state, step)?;
        if step <= 0.0 {
            // The flow law is a law of the rate d/h.
            return Err(MaterialError::NonFinite { what: "plastic strain rate (time step 0)", value: step });
        }
        let j = jacobian(f)?;
        let temperature = state.temperature;
        let (shear, bulk) = self.moduli(temperature);
        let (e_trial, directions, fp_inv, stretches_squared) = self.trial(f, state)?;
        let theta = e_trial.sum();
        let dev_trial = e_trial.map(|e| e - theta / 3.0);
        let dev_norm = dev_trial.norm();
        let q_trial = (1.5f64).sqrt() * 2.0 * shear * dev_norm;
        let law = self.flow_law(state.plastic_strain, step, temperature);
        let (increment, newton_slope) = match self.route {
            _ if frozen => (0.0, None),
            UpdateRoute::Newton => {
                let r = self.radial_return_with(&law, q_trial, shear)?;
                (r.increment, Some(r.slope))
            }
            UpdateRoute::Clarabel => (
                crate::conic::plastic_increment(
                    &dev_trial,
                    shear,
                    self.hardening_stress(state.plastic_strain, temperature),
                    |d| self.flow_stress(state.plastic_strain, d, step, temperature),
                )?,
                None,
            ),
        };
        // Return along the flow direction N = dev e / |dev e| (sqrt(3/2) d of log strain).
        let direction = if dev_norm > 0.0 { dev_trial / dev_norm } else { Vector3::zeros() };
        let plastic_log = direction * ((1.5f64).sqrt() * increment);
        let dev_e = dev_trial - plastic_log;
        // Volumetric response: Hencky K(T) tr e, or the equation of state.
        let thermal_energy = self.p.density * self.p.specific_heat * (temperature - self.p.reference_temperature);
        let (volumetric_kirchhoff, volumetric_energy, volumetric_modulus) = match &self.p.eos {
            Some(eos) => (
                -eos.pressure(self.p.density, j, thermal_energy) * j,
                eos.energy(self.p.density, j, thermal_energy),
                (-eos.pressure_slope(self.p.density, j) * j).max(0.0),
            ),
            None => (bulk * theta, 0.5 * bulk * theta * theta, bulk),
        };
        let tau_principal = dev_e * (2.0 * shear) + Vector3::repeat(volumetric_kirchhoff);
        let kirchhoff = from_principal(&tau_principal, &directions);
        let f_inv_t = f.try_inverse().ok_or(MaterialError::Inadmissible { determinant: j })?.transpose();
        // The return is in the spatial frame of b^e = V^e V^e (N coaxial with V^e_tr), and the
        // elastic rotation R^e = (V^e_tr)^-1 F^e_tr is kept: F^e_{k+1} = exp(-sqrt(3/2) d N)
        // V^e_tr R^e, hence F^p_{k+1} = R^eT exp(sqrt(3/2) d N) R^e F^p_k, written without the
        // polar decomposition as F^eT_tr (V^e_tr)^-2 exp(sqrt(3/2) d N) F^e_tr. Applying the
        // spatial increment to F^p directly (no R^e) is wrong once the material has rotated:
        // the next step's trial strain then carries a spurious elastic strain whose energy was
        // never stored, and the return dissipates it (energy out of nothing in shear bands).
        let fe_trial = f * fp_inv;
        let rotated_increment = Vector3::from_fn(|i, _| plastic_log[i].exp() / stretches_squared[i]);
        let fp_increment = fe_trial.transpose() * from_principal(&rotated_increment, &directions) * fe_trial;
        // The potential's dissipation term enters W_k (Newton's functional, the discrete
        // energy); the plastic work is what is dissipated and heats.
        let potential = self.dissipation_with(&law, state.plastic_strain, increment);
        let dissipated = law.work(increment);
        let heat = self.p.taylor_quinney * dissipated / (self.p.density * self.p.specific_heat);
        // Heat beyond the melting temperature melts the material instead of heating it: the latent
        // heat of fusion (aluminium 397 kJ/kg, iron 247 kJ/kg: 440-520 K of the heat capacities
        // here) holds far more than one step's excess (at most 115 K was seen), so the temperature
        // stops at `Tm`, where the solver fails the point. The dissipated energy is booked in full.
        let melting = self.p.melting_temperature.max(temperature);
        let new_state = InternalState {
            plastic_deformation: fp_increment * state.plastic_deformation,
            plastic_strain: state.plastic_strain + increment,
            temperature: (temperature + heat).min(melting),
        };
        let stored = shear * dev_e.norm_squared() + volumetric_energy;
        let heating_energy = if new_state.temperature != temperature {
            let (shear_heated, bulk_heated) = self.moduli(new_state.temperature);
            let thermal_heated =
                self.p.density * self.p.specific_heat * (new_state.temperature - self.p.reference_temperature);
            let volumetric_heated = match &self.p.eos {
                Some(eos) => eos.energy(self.p.density, j, thermal_heated),
                None => 0.5 * bulk_heated * theta * theta,
            };
            shear_heated * dev_e.norm_squared() + volumetric_heated - stored
        } else {
            0.0
        };
        let dilatation_energy = if j > 1.0 { volumetric_energy.max(0.0) } else { 0.0 };
        let tensile = match self.crack_split {
            crate::CrackSplit::VolumetricDeviatoric => shear * dev_e.norm_squared() + dilatation_energy,
            crate::CrackSplit::Spectral => {
                crate::elastic::spectral_tensile_energy(&dev_e.add_scalar(theta / 3.0), shear, dilatation_energy)
            }
        };
        let p_wave = volumetric_modulus.max(bulk) + 4.0 * shear / 3.0;
        if let Some(out) = tangent_out {
            // kappa = d tau_vol / d ln J.
            let kappa = match &self.p.eos {
                Some(eos) => {
                    let p = eos.pressure(self.p.density, j, thermal_energy);
                    -j * (p + j * eos.pressure_slope(self.p.density, j))
                }
                None => bulk,
            };
            let slope = match newton_slope {
                _ if increment <= 0.0 => 0.0,
                Some(slope) => slope,
                None => self.flow_stress(state.plastic_strain, increment, step, temperature).1,
            };
            let principal =
                Principal { stretches_squared, directions, dev_trial, increment, slope, tau: tau_principal };
            // Written in place: the 9x9 tangent is 648 bytes, and moving it through the
            // returns cost a tenth of the update.
            self.tangent_from(f, &(fp_inv * fp_inv.transpose()), &principal, &kirchhoff, &f_inv_t, shear, kappa, out);
            check_tangent(out)?;
        }
        let update = Update {
            first_piola: kirchhoff * f_inv_t,
            cauchy: kirchhoff / j,
            state: new_state,
            stored_energy: stored,
            tensile_energy: tensile,
            dissipated_energy: dissipated,
            dissipation_potential: potential,
            heating_energy,
            plastic_power: dissipated / step,
            wave_speed: (p_wave.max(f64::MIN_POSITIVE) / (self.p.density / j)).sqrt(),
        };
        check_update_output(update)
    }

    /// The consistent tangent from the principal quantities of an update.
    #[allow(clippy::too_many_arguments)]
    fn tangent_from(
        &self,
        f: &Matrix3<f64>,
        cp_inv: &Matrix3<f64>,
        pr: &Principal,
        tau: &Matrix3<f64>,
        f_inv_t: &Matrix3<f64>,
        shear: f64,
        kappa: f64,
        tangent: &mut crate::Tangent,
    ) {
        let (x, q) = (pr.stretches_squared, pr.directions);
        let dev_norm = pr.dev_trial.norm();
        let ones = Matrix3::from_element(1.0);
        let dev_projector = Matrix3::identity() - ones / 3.0;
        let mut moduli = dev_projector * (2.0 * shear) + ones * kappa;
        if pr.increment > 0.0 {
            let direction = pr.dev_trial / dev_norm;
            let nn = direction * direction.transpose();
            moduli -= nn * (6.0 * shear * shear / (3.0 * shear + pr.slope));
            moduli -= (dev_projector - nn) * (6.0f64.sqrt() * shear * pr.increment / dev_norm);
        }
        let a = cp_inv * f.transpose();
        let scale = x.max();
        let mut shear_coefficient = Matrix3::zeros();
        for i in 0..3 {
            for k in 0..3 {
                if i != k {
                    shear_coefficient[(i, k)] = if (x[i] - x[k]).abs() > 1e-10 * scale {
                        (pr.tau[i] - pr.tau[k]) / (x[i] - x[k])
                    } else {
                        (moduli[(i, i)] - moduli[(i, k)]) / (2.0 * x[i])
                    };
                }
            }
        }
        // Column (k, L) is dF = e_k e_L^T: then Q^T (dF A + A^T dF^T) Q = u v^T + v u^T with
        // u = Q^T e_k, v = Q^T A^T e_L, and tau F^-T dF^T F^-T = (tau F^-T e_L)(F^-1 e_k)^T.
        let qt_a_t = q.transpose() * a.transpose();
        let qt_f_inv_t = q.transpose() * f_inv_t;
        let tau_f_inv_t = tau * f_inv_t;
        let f_inv = f_inv_t.transpose();
        for column in 0..9 {
            let (k, l) = (column % 3, column / 3);
            let u = q.row(k).transpose();
            let v = qt_a_t.column(l);
            let mut dtau = Matrix3::zeros();
            for i in 0..3 {
                let mut diagonal = 0.0;
                for m in 0..3 {
                    diagonal += moduli[(i, m)] * (2.0 * u[m] * v[m]) / (2.0 * x[m]);
                }
                dtau[(i, i)] = diagonal;
                for m in 0..3 {
                    if i != m {
                        dtau[(i, m)] = shear_coefficient[(i, m)] * (u[i] * v[m] + v[i] * u[m]);
                    }
                }
            }
            let dp = q * (dtau * qt_f_inv_t) - tau_f_inv_t.column(l) * f_inv.column(k).transpose();
            tangent.column_mut(column).copy_from_slice(dp.as_slice());
        }
    }
}

impl Material for J2Thermoviscoplastic {
    fn density(&self) -> f64 {
        self.p.density
    }

    fn update(&self, f: &Matrix3<f64>, state: &InternalState, step: f64) -> Result<Update, MaterialError> {
        self.update_with(f, state, step, None, false)
    }

    /// Closed-form consistent tangent. With `b = F C_p^{-1} F^T = sum x_i n_i n_i^T`,
    /// `e_i = ln(x_i)/2` and the algorithmic moduli `D_ij = d tau_i / d e_j` of the return,
    /// `D = 2 mu I_dev + kappa 1 1^T` (elastic) or
    /// `D = 2 mu I_dev - 6 mu^2/(3 mu + g') N N^T - sqrt(6) mu d (I_dev - N N^T)/|dev e^tr| + kappa 1 1^T`
    /// (plastic, `g' = dg/dd`); then in the principal frame `d tau_ii = sum_j D_ij db_jj/(2 x_j)`,
    /// `d tau_ij = (tau_i - tau_j)/(x_i - x_j) db_ij` (its limit `(D_ii - D_ij)/(2 x_i)` for
    /// equal `x`), and `dP = d tau F^{-T} - tau F^{-T} dF^T F^{-T}`.
    fn tangent(&self, f: &Matrix3<f64>, state: &InternalState, step: f64) -> Result<crate::Tangent, MaterialError> {
        let mut tangent = crate::Tangent::zeros();
        self.update_with(f, state, step, Some(&mut tangent), false)?;
        Ok(tangent)
    }

    fn update_with_tangent(
        &self,
        f: &Matrix3<f64>,
        state: &InternalState,
        step: f64,
        tangent: &mut crate::Tangent,
    ) -> Result<Update, MaterialError> {
        self.update_with(f, state, step, Some(tangent), false)
    }

    fn frozen_response(&self, f: &Matrix3<f64>, state: &InternalState, step: f64) -> Result<Update, MaterialError> {
        let mut response = self.update_with(f, state, step, None, true)?;
        response.state = *state;
        Ok(response)
    }

    fn melting_temperature(&self) -> Option<f64> {
        Some(self.p.melting_temperature)
    }

    fn reference_wave_speed(&self, temperature: f64) -> f64 {
        let (shear, bulk) = self.moduli(temperature);
        let bulk = self.p.eos.map(|e| self.p.density * e.c0 * e.c0).unwrap_or(bulk);
        ((bulk + 4.0 * shear / 3.0) / self.p.density).sqrt()
    }

    fn reference_shear_fraction(&self) -> f64 {
        self.shear0 / (self.p.eos.map(|e| self.p.density * e.c0 * e.c0).unwrap_or(self.bulk0) + 4.0 * self.shear0 / 3.0)
    }
}
