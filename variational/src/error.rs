//! Errors of material construction and of material-point updates.

/// What went wrong in a material: a bad parameter (named) or a failed update.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MaterialError {
    /// A parameter outside its admissible range.
    #[error("parameter `{name}` = {value}: {reason}")]
    Parameter { name: &'static str, value: f64, reason: &'static str },
    /// The deformation gradient is not admissible (det F <= 0 or non-finite).
    #[error("inadmissible deformation gradient: det F = {determinant}")]
    Inadmissible { determinant: f64 },
    /// A non-finite number in or out of an update (the state it was given, or an overflow).
    #[error("non-finite {what}: {value}")]
    NonFinite { what: &'static str, value: f64 },
    /// The local convex problem did not converge.
    #[error("constitutive update did not converge: {reason}")]
    NotConverged { reason: String },
}

/// `Ok(())` when `value` is finite and strictly positive, otherwise a named parameter error.
pub fn require_positive(name: &'static str, value: f64) -> Result<(), MaterialError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(MaterialError::Parameter { name, value, reason: "must be positive and finite" })
    }
}
