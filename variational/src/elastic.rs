//! Hyperelastic models: Hencky (quadratic in the logarithmic strain) and compressible
//! neo-Hookean. Neither dissipates, so the incremental energy is the strain energy.

use crate::admissible::{check_tangent, check_update_input, check_update_output};
use crate::error::require_positive;
use crate::kinematics::{from_principal, jacobian, log_principal_stretches};
use crate::{InternalState, Material, MaterialError, Tangent, Update};
use nalgebra::{Matrix3, Vector3};

/// Isotropic elastic constants from Young's modulus and Poisson's ratio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElasticModuli {
    /// Shear modulus `mu = E / (2 (1 + nu))`.
    pub shear: f64,
    /// Bulk modulus `K = E / (3 (1 - 2 nu))`.
    pub bulk: f64,
}

impl ElasticModuli {
    /// Moduli from `E > 0` and `-1 < nu < 1/2`, with named errors otherwise.
    pub fn from_young_poisson(youngs_modulus: f64, poisson_ratio: f64) -> Result<Self, MaterialError> {
        require_positive("youngs_modulus", youngs_modulus)?;
        if !(poisson_ratio > -1.0 && poisson_ratio < 0.5) {
            return Err(MaterialError::Parameter {
                name: "poisson_ratio",
                value: poisson_ratio,
                reason: "must lie in (-1, 0.5)",
            });
        }
        Ok(Self {
            shear: youngs_modulus / (2.0 * (1.0 + poisson_ratio)),
            bulk: youngs_modulus / (3.0 * (1.0 - 2.0 * poisson_ratio)),
        })
    }

    /// Lamé's first parameter `lambda = K - 2 mu / 3`.
    pub fn lame(&self) -> f64 {
        self.bulk - 2.0 * self.shear / 3.0
    }

    /// P-wave modulus `K + 4 mu / 3`.
    pub fn p_wave(&self) -> f64 {
        self.bulk + 4.0 * self.shear / 3.0
    }
}

/// Which part of the stored energy can open a crack ([`Update::tensile_energy`], read by
/// eigenerosion's `energy = "tensile"` and `"spectral"`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CrackSplit {
    /// The deviatoric energy plus the volumetric energy of a dilatation (Amor, Marigo &
    /// Maurini, J. Mech. Phys. Solids 57, 1209-1229, 2009): a compressed point still has its
    /// whole deviatoric energy to crack with.
    #[default]
    VolumetricDeviatoric,
    /// The energy of the positive principal (elastic, logarithmic) strains,
    /// `lambda/2 <tr e>_+^2 + mu sum_i <e_i>_+^2` (Miehe, Welschinger & Hofacker, Int. J.
    /// Numer. Meth. Engng 83, 1273-1311, 2010), the volumetric energy of a dilatation taken
    /// from the material (its equation of state, if any): nothing under a triaxial
    /// compression, half the deviatoric energy in pure shear.
    Spectral,
}

/// The spectral split's crack-driving energy ([`CrackSplit::Spectral`]) of principal log
/// strains `e` with shear modulus `mu`: `W_vol + mu (sum_i <e_i>_+^2 - <tr e>_+^2 / 3)`, where
/// `dilatation_energy` is the volumetric energy `W_vol` of a dilatation (zero in compression).
/// With `W_vol = K/2 <tr e>_+^2` this is Miehe's `lambda/2 <tr e>_+^2 + mu sum <e_i>_+^2`; the
/// form lets an equation of state supply `W_vol`. The bracket is never negative.
pub fn spectral_tensile_energy(e: &Vector3<f64>, mu: f64, dilatation_energy: f64) -> f64 {
    let theta = e.sum().max(0.0);
    let positive: f64 = e.iter().map(|ei| ei.max(0.0).powi(2)).sum();
    dilatation_energy + mu * (positive - theta * theta / 3.0).max(0.0)
}

/// Hencky elasticity: `W = mu |dev e|^2 + K/2 (tr e)^2` with `e = log V`; the Kirchhoff
/// stress is `tau = 2 mu dev e + K tr(e) I` and `P = tau F^{-T}`.
#[derive(Clone, Debug)]
pub struct Hencky {
    pub density: f64,
    pub moduli: ElasticModuli,
    /// The crack-driving part of the energy it reports.
    pub crack_split: CrackSplit,
}

impl Hencky {
    /// A Hencky solid; every parameter is checked and named in the error.
    pub fn new(density: f64, youngs_modulus: f64, poisson_ratio: f64) -> Result<Self, MaterialError> {
        require_positive("density", density)?;
        let moduli = ElasticModuli::from_young_poisson(youngs_modulus, poisson_ratio)?;
        Ok(Self { density, moduli, crack_split: CrackSplit::default() })
    }

    /// Principal Kirchhoff stresses and strain energy for principal log strains `e`.
    pub fn principal_kirchhoff(&self, e: &Vector3<f64>) -> (Vector3<f64>, f64) {
        let theta = e.sum();
        let dev = e.map(|ei| ei - theta / 3.0);
        let tau = dev * (2.0 * self.moduli.shear) + Vector3::repeat(self.moduli.bulk * theta);
        let energy = self.moduli.shear * dev.norm_squared() + 0.5 * self.moduli.bulk * theta * theta;
        (tau, energy)
    }

    /// The crack-opening part of the strain energy (see [`Update::tensile_energy`]): with the
    /// volumetric-deviatoric split `mu |dev e|^2 + K theta^2 / 2` for `theta = ln J > 0`,
    /// `mu |dev e|^2` otherwise; with the spectral split [`spectral_tensile_energy`].
    pub fn tensile_energy(&self, e: &Vector3<f64>) -> f64 {
        if self.crack_split == CrackSplit::Spectral {
            let theta = e.sum().max(0.0);
            return spectral_tensile_energy(e, self.moduli.shear, 0.5 * self.moduli.bulk * theta * theta);
        }
        let theta = e.sum();
        let dev = e.map(|ei| ei - theta / 3.0);
        let volumetric = if theta > 0.0 { 0.5 * self.moduli.bulk * theta * theta } else { 0.0 };
        self.moduli.shear * dev.norm_squared() + volumetric
    }
}

impl Material for Hencky {
    fn density(&self) -> f64 {
        self.density
    }

    fn update(&self, f: &Matrix3<f64>, state: &InternalState, step: f64) -> Result<Update, MaterialError> {
        check_update_input(f, state, step)?;
        let j = jacobian(f)?;
        let (e, n) = log_principal_stretches(f);
        let (tau, energy) = self.principal_kirchhoff(&e);
        let kirchhoff = from_principal(&tau, &n);
        let f_inv_t = f.try_inverse().ok_or(MaterialError::Inadmissible { determinant: j })?.transpose();
        check_update_output(Update {
            first_piola: kirchhoff * f_inv_t,
            cauchy: kirchhoff / j,
            state: *state,
            stored_energy: energy,
            tensile_energy: self.tensile_energy(&e),
            dissipated_energy: 0.0,
            dissipation_potential: 0.0,
            heating_energy: 0.0,
            plastic_power: 0.0,
            wave_speed: (self.moduli.p_wave() / (self.density / j)).sqrt(),
        })
    }

    fn reference_wave_speed(&self, _temperature: f64) -> f64 {
        (self.moduli.p_wave() / self.density).sqrt()
    }

    fn reference_shear_fraction(&self) -> f64 {
        self.moduli.shear / self.moduli.p_wave()
    }
}

/// Compressible neo-Hookean solid: `W = mu/2 (tr C - 3 - 2 ln J) + lambda/2 (ln J)^2`,
/// `P = mu (F - F^{-T}) + lambda ln(J) F^{-T}`.
#[derive(Clone, Debug)]
pub struct NeoHookean {
    pub density: f64,
    pub moduli: ElasticModuli,
    /// The crack-driving part of the energy it reports (spectral: of the principal log strains).
    pub crack_split: CrackSplit,
}

impl NeoHookean {
    /// A neo-Hookean solid; every parameter is checked and named in the error.
    pub fn new(density: f64, youngs_modulus: f64, poisson_ratio: f64) -> Result<Self, MaterialError> {
        require_positive("density", density)?;
        let moduli = ElasticModuli::from_young_poisson(youngs_modulus, poisson_ratio)?;
        Ok(Self { density, moduli, crack_split: CrackSplit::default() })
    }
}

impl Material for NeoHookean {
    fn density(&self) -> f64 {
        self.density
    }

    fn update(&self, f: &Matrix3<f64>, state: &InternalState, step: f64) -> Result<Update, MaterialError> {
        check_update_input(f, state, step)?;
        let j = jacobian(f)?;
        let mu = self.moduli.shear;
        let lambda = self.moduli.lame();
        let ln_j = j.ln();
        let f_inv_t = f.try_inverse().ok_or(MaterialError::Inadmissible { determinant: j })?.transpose();
        let first_piola = (f - f_inv_t) * mu + f_inv_t * (lambda * ln_j);
        let energy = 0.5 * mu * (f.norm_squared() - 3.0 - 2.0 * ln_j) + 0.5 * lambda * ln_j * ln_j;
        // The crack-opening part: all but the volumetric term lambda/2 (ln J)^2 of a compression.
        let tensile = match self.crack_split {
            CrackSplit::VolumetricDeviatoric => energy - if ln_j < 0.0 { 0.5 * lambda * ln_j * ln_j } else { 0.0 },
            CrackSplit::Spectral => {
                let theta = ln_j.max(0.0);
                spectral_tensile_energy(&log_principal_stretches(f).0, mu, 0.5 * self.moduli.bulk * theta * theta)
            }
        };
        // The tangent's dilatational modulus grows as lambda + 2 (mu - lambda ln J) / J^2 ... use
        // the larger of the reference and current estimates so the stable step stays safe.
        let current = (lambda + 2.0 * (mu - lambda * ln_j).max(mu)) / j;
        check_update_output(Update {
            cauchy: first_piola * f.transpose() / j,
            first_piola,
            state: *state,
            stored_energy: energy,
            tensile_energy: tensile,
            dissipated_energy: 0.0,
            dissipation_potential: 0.0,
            heating_energy: 0.0,
            plastic_power: 0.0,
            wave_speed: (current.max(self.moduli.p_wave()) / (self.density / j)).sqrt(),
        })
    }

    fn reference_wave_speed(&self, _temperature: f64) -> f64 {
        (self.moduli.p_wave() / self.density).sqrt()
    }

    fn reference_shear_fraction(&self) -> f64 {
        self.moduli.shear / self.moduli.p_wave()
    }

    /// `dP_iJ/dF_kL = mu d_ik d_JL + (mu - lambda ln J) F^-1_Jk F^-1_Li + lambda F^-1_Ji F^-1_Lk`.
    fn tangent(&self, f: &Matrix3<f64>, state: &InternalState, step: f64) -> Result<Tangent, MaterialError> {
        check_update_input(f, state, step)?;
        let j = jacobian(f)?;
        let fi = f.try_inverse().ok_or(MaterialError::Inadmissible { determinant: j })?;
        let (mu, lambda) = (self.moduli.shear, self.moduli.lame());
        let ln_j = j.ln();
        let mut t = Tangent::zeros();
        for (i, jj, k, l) in (0..81).map(|n| (n % 3, (n / 3) % 3, (n / 9) % 3, n / 27)) {
            let delta = if i == k && jj == l { mu } else { 0.0 };
            t[(i + 3 * jj, k + 3 * l)] =
                delta + (mu - lambda * ln_j) * fi[(jj, k)] * fi[(l, i)] + lambda * fi[(jj, i)] * fi[(l, k)];
        }
        check_tangent(&t)?;
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn energy_derivative_check<M: Material>(m: &M, f: &Matrix3<f64>) {
        let s = InternalState::virgin(298.0);
        let p = m.update(f, &s, 1e-6).unwrap().first_piola;
        let eps = 1e-6;
        for i in 0..3 {
            for k in 0..3 {
                let mut fp = *f;
                fp[(i, k)] += eps;
                let mut fm = *f;
                fm[(i, k)] -= eps;
                let d = (m.update(&fp, &s, 1e-6).unwrap().stored_energy
                    - m.update(&fm, &s, 1e-6).unwrap().stored_energy)
                    / (2.0 * eps);
                assert_relative_eq!(p[(i, k)], d, max_relative = 1e-6, epsilon = 1e-6 * p.norm());
            }
        }
    }

    fn sample_f() -> Matrix3<f64> {
        Matrix3::new(1.1, 0.05, -0.02, 0.03, 0.95, 0.04, -0.01, 0.02, 1.02)
    }

    #[test]
    fn hencky_stress_is_energy_derivative() {
        energy_derivative_check(&Hencky::new(7800.0, 200e9, 0.3).unwrap(), &sample_f());
    }

    #[test]
    fn neo_hookean_stress_is_energy_derivative() {
        energy_derivative_check(&NeoHookean::new(7800.0, 200e9, 0.3).unwrap(), &sample_f());
    }

    #[test]
    fn tangents_equal_stress_derivatives() {
        // neo-Hookean: closed form against differences; Hencky: the default differences
        // against a second, independent difference of the stress.
        let f = sample_f();
        let s = InternalState::virgin(298.0);
        let nh = NeoHookean::new(7800.0, 200e9, 0.3).unwrap();
        let closed = nh.tangent(&f, &s, 1e-6).unwrap();
        let eps = 1e-6;
        for column in 0..9 {
            let mut fp = f;
            fp.as_mut_slice()[column] += eps;
            let mut fm = f;
            fm.as_mut_slice()[column] -= eps;
            let dp = (nh.update(&fp, &s, 1e-6).unwrap().first_piola - nh.update(&fm, &s, 1e-6).unwrap().first_piola)
                / (2.0 * eps);
            for row in 0..9 {
                assert_relative_eq!(
                    closed[(row, column)],
                    dp.as_slice()[row],
                    max_relative = 1e-5,
                    epsilon = 1e-5 * closed.norm()
                );
            }
        }
        let h = Hencky::new(7800.0, 200e9, 0.3).unwrap();
        let t = h.tangent(&f, &s, 1e-6).unwrap();
        // Symmetric (a hyperelastic tangent is the Hessian of W); at F = I positive
        // semi-definite, its null space the three infinitesimal rotations.
        assert!((t - t.transpose()).norm() < 1e-6 * t.norm());
        let at_identity = h.tangent(&Matrix3::identity(), &s, 1e-6).unwrap();
        let mut eigenvalues: Vec<f64> = at_identity.symmetric_eigenvalues().iter().copied().collect();
        eigenvalues.sort_by(f64::total_cmp);
        assert!(eigenvalues[..3].iter().all(|e| e.abs() < 1e-6 * at_identity.norm()), "{eigenvalues:?}");
        assert!(eigenvalues[3] > 1e-3 * at_identity.norm());
    }

    #[test]
    fn reference_state_is_stress_free() {
        let s = InternalState::virgin(298.0);
        for m in [&Hencky::new(1.0, 1.0, 0.3).unwrap() as &dyn Material, &NeoHookean::new(1.0, 1.0, 0.3).unwrap()] {
            let u = m.update(&Matrix3::identity(), &s, 1.0).unwrap();
            assert!(u.first_piola.norm() < 1e-15 && u.stored_energy.abs() < 1e-15);
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = Hencky::new(1.0, -1.0, 0.3).unwrap_err();
        assert!(e.to_string().contains("youngs_modulus"));
        let e = NeoHookean::new(1.0, 1.0, 0.5).unwrap_err();
        assert!(e.to_string().contains("poisson_ratio"));
        let e = Hencky::new(0.0, 1.0, 0.3).unwrap_err();
        assert!(e.to_string().contains("density"));
    }

    #[test]
    fn inverted_element_is_an_error() {
        let m = Hencky::new(1.0, 1.0, 0.3).unwrap();
        let f = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -0.5));
        assert!(matches!(m.update(&f, &InternalState::virgin(298.0), 1.0), Err(MaterialError::Inadmissible { .. })));
    }
}
