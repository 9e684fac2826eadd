//! Homogeneous loading paths for one material point: what a researcher uses to check a
//! material card. Uniaxial stress (the lateral stretch is solved so that the lateral Cauchy
//! stress vanishes) and simple shear, at a constant logarithmic (or shear) strain rate,
//! isothermal (the temperature is held) or adiabatic (the heating of the update is kept).

use crate::{InternalState, Material, MaterialError};
use nalgebra::Matrix3;

/// A homogeneous deformation path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoadPath {
    /// `F = diag(lambda, lambda_t, lambda_t)`, `ln lambda = strain`, lateral stress zero.
    UniaxialStress,
    /// `F = I + gamma e_1 (x) e_2`, `gamma = strain`.
    SimpleShear,
}

/// One state along a path (energies per unit reference volume).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    /// Logarithmic axial strain (uniaxial) or shear strain gamma (shear).
    pub strain: f64,
    /// Cauchy stress along the loading axis (sigma_11) or the shear stress sigma_12.
    pub stress: f64,
    pub plastic_strain: f64,
    pub temperature: f64,
    pub stored_energy: f64,
    pub dissipated_energy: f64,
    /// Lateral Cauchy stress left by the uniaxial solve (0 for shear).
    pub lateral_stress: f64,
    /// `det F`: the flow law is written for the Kirchhoff stress `J sigma`.
    pub jacobian: f64,
    /// Von Mises equivalent of the Cauchy stress, `sqrt(3/2) |dev sigma|`: with `jacobian`, the
    /// stress conjugate to the equivalent plastic strain on any path.
    pub equivalent_stress: f64,
}

fn deformation(path: LoadPath, strain: f64, lateral: f64) -> Matrix3<f64> {
    match path {
        LoadPath::UniaxialStress => Matrix3::from_diagonal(&nalgebra::Vector3::new(strain.exp(), lateral, lateral)),
        LoadPath::SimpleShear => {
            let mut f = Matrix3::identity();
            f[(0, 1)] = strain;
            f
        }
    }
}

/// Drive `material` from `state` along `path` at `rate` (1/s) to `to`, in `increments` steps.
pub fn drive(
    material: &dyn Material,
    path: LoadPath,
    initial: InternalState,
    rate: f64,
    to: f64,
    increments: usize,
    adiabatic: bool,
) -> Result<Vec<PathPoint>, MaterialError> {
    let n = increments.max(1);
    let h = (to / rate).abs() / n as f64;
    let mut state = initial;
    let mut lateral = 1.0;
    let mut dissipated = 0.0;
    let mut out = vec![PathPoint {
        strain: 0.0,
        stress: 0.0,
        plastic_strain: state.plastic_strain,
        temperature: state.temperature,
        stored_energy: 0.0,
        dissipated_energy: 0.0,
        lateral_stress: 0.0,
        jacobian: 1.0,
        equivalent_stress: 0.0,
    }];
    for k in 1..=n {
        let strain = to * k as f64 / n as f64;
        if path == LoadPath::UniaxialStress {
            // Newton (secant slope by differences) on the lateral stretch: sigma_22 = 0.
            for _ in 0..50 {
                let s = material.update(&deformation(path, strain, lateral), &state, h)?.cauchy[(1, 1)];
                let dl = 1e-7 * lateral;
                let s2 = material.update(&deformation(path, strain, lateral + dl), &state, h)?.cauchy[(1, 1)];
                let slope = (s2 - s) / dl;
                if slope == 0.0 || !slope.is_finite() {
                    break;
                }
                let next = lateral - s / slope;
                let done = (next - lateral).abs() <= 1e-14 * lateral;
                lateral = next;
                if done {
                    break;
                }
            }
        }
        let f = deformation(path, strain, lateral);
        let u = material.update(&f, &state, h)?;
        dissipated += u.dissipated_energy;
        state = u.state;
        if !adiabatic {
            state.temperature = initial.temperature;
        }
        let (i, j) = match path {
            LoadPath::UniaxialStress => (0, 0),
            LoadPath::SimpleShear => (0, 1),
        };
        out.push(PathPoint {
            strain,
            stress: u.cauchy[(i, j)],
            plastic_strain: state.plastic_strain,
            temperature: state.temperature,
            stored_energy: u.stored_energy,
            dissipated_energy: dissipated,
            lateral_stress: if path == LoadPath::UniaxialStress { u.cauchy[(1, 1)] } else { 0.0 },
            jacobian: f.determinant(),
            equivalent_stress: {
                let deviator = u.cauchy - Matrix3::identity() * (u.cauchy.trace() / 3.0);
                (1.5f64).sqrt() * deviator.norm()
            },
        });
    }
    Ok(out)
}
