//! Admissibility of a material-point update: finite inputs in range, and finite results. A
//! non-finite number is a failure upstream (or an overflow inside the update), reported as a
//! [`MaterialError::NonFinite`] naming the quantity, never propagated and never a panic.

use crate::MaterialError;

/// The inputs of an update are admissible: a finite deformation gradient, a finite
/// non-negative step and a finite internal state (positive temperature, non-negative plastic
/// strain, finite `F^p`). A non-finite input is a failure upstream, reported as an error here
/// rather than propagated (or, in a comparison such as `f64::clamp`, panicking).
pub fn check_update_input(
    f: &nalgebra::Matrix3<f64>,
    state: &crate::InternalState,
    step: f64,
) -> Result<(), MaterialError> {
    let bad = |what: &'static str, value: f64| Err(MaterialError::NonFinite { what, value });
    if let Some(&x) = f.iter().find(|x| !x.is_finite()) {
        return bad("deformation gradient", x);
    }
    if !(step.is_finite() && step >= 0.0) {
        return bad("time step", step);
    }
    if !(state.temperature.is_finite() && state.temperature > 0.0) {
        return bad("temperature", state.temperature);
    }
    if !(state.plastic_strain.is_finite() && state.plastic_strain >= 0.0) {
        return bad("plastic strain", state.plastic_strain);
    }
    if let Some(&x) = state.plastic_deformation.iter().find(|x| !x.is_finite()) {
        return bad("plastic deformation gradient", x);
    }
    Ok(())
}

/// The update, if every number it reports is finite; otherwise the first that is not (an
/// overflow inside the update, e.g. the exponential of an absurd log strain).
pub fn check_update_output(u: crate::Update) -> Result<crate::Update, MaterialError> {
    let bad = |what: &'static str, value: f64| Err(MaterialError::NonFinite { what, value });
    for (what, m) in [
        ("first Piola stress", &u.first_piola),
        ("Cauchy stress", &u.cauchy),
        ("plastic deformation gradient", &u.state.plastic_deformation),
    ] {
        if let Some(&x) = m.iter().find(|x| !x.is_finite()) {
            return bad(what, x);
        }
    }
    for (what, x) in [
        ("stored energy", u.stored_energy),
        ("tensile energy", u.tensile_energy),
        ("dissipated energy", u.dissipated_energy),
        ("dissipation potential", u.dissipation_potential),
        ("heating energy", u.heating_energy),
        ("plastic power", u.plastic_power),
        ("wave speed", u.wave_speed),
        ("temperature", u.state.temperature),
        ("plastic strain", u.state.plastic_strain),
    ] {
        if !x.is_finite() {
            return bad(what, x);
        }
    }
    Ok(u)
}

/// `Ok(())` if every entry of the tangent is finite.
pub fn check_tangent(t: &crate::Tangent) -> Result<(), MaterialError> {
    match t.iter().find(|x| !x.is_finite()) {
        Some(&value) => Err(MaterialError::NonFinite { what: "consistent tangent", value }),
        None => Ok(()),
    }
}
