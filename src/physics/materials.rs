//! Material cards of the case file turned into `variational` constitutive models.

use crate::case::{MaterialCard, MaterialModel, UpdateRoute};
use variational::{CrackSplit, Hencky, J2Parameters, J2Thermoviscoplastic, Material, MieGruneisen, NeoHookean};

/// The constitutive model of a material card, or why it cannot be built (the card was
/// validated: the J2 keys are present), reporting the crack-driving energy of `crack_split`.
pub fn build(card: &MaterialCard, crack_split: CrackSplit) -> Result<Box<dyn Material>, String> {
    let built: Box<dyn Material> = match card.model {
        MaterialModel::Hencky => {
            let mut m =
                Hencky::new(card.density, card.youngs_modulus, card.poisson_ratio).map_err(|e| e.to_string())?;
            m.crack_split = crack_split;
            Box::new(m)
        }
        MaterialModel::NeoHookean => {
            let mut m =
                NeoHookean::new(card.density, card.youngs_modulus, card.poisson_ratio).map_err(|e| e.to_string())?;
            m.crack_split = crack_split;
            Box::new(m)
        }
        MaterialModel::J2Thermoviscoplastic => {
            let mut m = j2(card)?;
            m.crack_split = crack_split;
            Box::new(m)
        }
    };
    Ok(built)
}

/// The materials' crack-driving split that a case's fracture energy reads.
pub fn crack_split(energy: crate::case::FractureEnergy) -> CrackSplit {
    match energy {
        crate::case::FractureEnergy::Spectral => CrackSplit::Spectral,
        _ => CrackSplit::VolumetricDeviatoric,
    }
}

/// The J2 thermo-viscoplastic model of a card.
pub fn j2(card: &MaterialCard) -> Result<J2Thermoviscoplastic, String> {
    let need = |name: &str, v: Option<f64>| v.ok_or_else(|| format!("model j2-thermoviscoplastic needs `{name}`"));
    let p = J2Parameters {
        density: card.density,
        youngs_modulus: card.youngs_modulus,
        poisson_ratio: card.poisson_ratio,
        yield_stress: need("yield_stress", card.yield_stress)?,
        reference_plastic_strain: need("reference_plastic_strain", card.reference_plastic_strain)?,
        hardening_exponent: need("hardening_exponent", card.hardening_exponent)?,
        reference_strain_rate: need("reference_strain_rate", card.reference_strain_rate)?,
        rate_sensitivity_exponent: need("rate_sensitivity_exponent", card.rate_sensitivity_exponent)?,
        specific_heat: need("specific_heat", card.specific_heat)?,
        reference_temperature: need("reference_temperature", card.reference_temperature)?,
        melting_temperature: need("melting_temperature", card.melting_temperature)?,
        thermal_softening_exponent: need("thermal_softening_exponent", card.thermal_softening_exponent)?,
        taylor_quinney: need("taylor_quinney", card.taylor_quinney)?,
        eos: card.eos.as_ref().map(|e| MieGruneisen { c0: e.c0, s: e.s, gamma0: e.gamma0 }),
    };
    let route = match card.update {
        UpdateRoute::Newton => variational::UpdateRoute::Newton,
        UpdateRoute::Clarabel => variational::UpdateRoute::Clarabel,
    };
    J2Thermoviscoplastic::new(p, route).map_err(|e| e.to_string())
}
