//! Material cards of the case file turned into `variational` constitutive models.

use crate::case::{MaterialCard, MaterialModel};
use variational::{Hencky, Material, NeoHookean};

/// The constitutive model of a material card, or why it cannot be built.
pub fn build(card: &MaterialCard) -> Result<Box<dyn Material>, String> {
    let built: Box<dyn Material> = match card.model {
        MaterialModel::Hencky => {
            Box::new(Hencky::new(card.density, card.youngs_modulus, card.poisson_ratio).map_err(|e| e.to_string())?)
        }
        MaterialModel::NeoHookean => {
            Box::new(NeoHookean::new(card.density, card.youngs_modulus, card.poisson_ratio).map_err(|e| e.to_string())?)
        }
        MaterialModel::J2Thermoviscoplastic => {
            return Err("model j2-thermoviscoplastic is not available in this version yet".into());
        }
    };
    Ok(built)
}
