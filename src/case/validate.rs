//! The validation pass over a parsed case: physics and cross-references, the first failure
//! reported with its key path.

use super::keys::{at, key, positive, Invalid, Segment};
use super::schema::*;
use crate::kinematics::discretisation::Geometry;

/// The largest initial speed (m/s, and angular speed in rad/s) a body may be given: 100 km/s,
/// beyond the hypervelocity range (about 10 km/s) where these material models still apply.
pub const MAX_SPEED: f64 = 1e5;

/// The shortest output or checkpoint interval, as a fraction of the end time.
pub const MIN_INTERVAL_FRACTION: f64 = 1e-9;

/// Every number of a geometry, for the finiteness check.
fn geometry_numbers(g: &Geometry) -> Vec<f64> {
    match g {
        Geometry::Box { min, max } => min.iter().chain(max).copied().collect(),
        Geometry::Sphere { center, radius, .. } => center.iter().copied().chain([*radius]).collect(),
        Geometry::Cylinder { base, axis, radius, length } => {
            base.iter().chain(axis).copied().chain([*radius, *length]).collect()
        }
        Geometry::Plate { center, half_width, thickness, fine_radius, coarsening, .. } => {
            center.iter().copied().chain([*half_width, *thickness, *fine_radius, *coarsening]).collect()
        }
        Geometry::Gmsh { .. } => Vec::new(),
    }
}

impl Case {
    /// Physics and cross-reference checks; the first failure with its key path.
    pub fn validate(&self) -> Result<(), Invalid> {
        positive(key(&["run", "end_time"]), self.run.end_time)?;
        positive(key(&["run", "output_interval"]), self.run.output_interval)?;
        // Below a billionth of the run no interval can be kept: more frames than any run has
        // steps, and, below the resolution of the time itself, a next output time that never
        // moves on.
        let resolution = self.run.end_time * MIN_INTERVAL_FRACTION;
        if self.run.output_interval < resolution {
            return Err((
                key(&["run", "output_interval"]),
                format!(
                    "{:e} s is below the time resolution of the run ({MIN_INTERVAL_FRACTION:e} of run.end_time = {resolution:e} s)",
                    self.run.output_interval
                ),
            ));
        }
        if self.run.name.is_empty() || self.run.name.contains(['/', '\\']) {
            return Err((key(&["run", "name"]), "must be a non-empty name without path separators".into()));
        }
        if let Some(after) = self.run.mode_after_exit {
            if after != Mode::Variational || self.run.mode != Mode::Explicit {
                return Err((
                    key(&["run", "mode_after_exit"]),
                    "only \"variational\" after an explicit run is supported".into(),
                ));
            }
            positive(key(&["run", "cfl_after_exit"]), self.run.cfl_after_exit)?;
            if let Some(i) = self.boundary.iter().position(|bc| bc.wall) {
                return Err((
                    at("boundary", i, "wall"),
                    "rigid walls are explicit-only: run.mode_after_exit = \"variational\" cannot carry them".into(),
                ));
            }
        }
        if !(self.run.hole_settle_limit >= 0.0 && self.run.hole_settle_limit.is_finite()) {
            return Err((
                key(&["run", "hole_settle_limit"]),
                format!("must be a time of zero or more, got {}", self.run.hole_settle_limit),
            ));
        }
        let s = &self.solver;
        positive(key(&["solver", "cfl"]), s.cfl)?;
        if s.keep_nodal_remainder && s.velocity_transfer != VelocityTransfer::Apic {
            return Err((
                key(&["solver", "keep_nodal_remainder"]),
                "applies to velocity_transfer = \"apic\" only (the remainder is what APIC's affine fields do not carry)".into(),
            ));
        }
        if !(0.0..=1.0).contains(&s.flip_fraction) {
            return Err((key(&["solver", "flip_fraction"]), format!("must be within [0, 1], got {}", s.flip_fraction)));
        }
        // The variational mode is implicit: its steps may exceed the explicit stable step.
        if s.cfl > 1.0 && self.run.mode == Mode::Explicit {
            return Err((
                key(&["solver", "cfl"]),
                format!("must not exceed 1 in explicit mode (the stable step), got {}", s.cfl),
            ));
        }
        if s.time_step == TimeStepRule::Fixed {
            match s.dt {
                Some(dt) => positive(key(&["solver", "dt"]), dt)?,
                None => return Err((key(&["solver", "time_step"]), "time_step = \"fixed\" needs solver.dt".into())),
            }
        }
        if !s.inertia && (self.run.mode != Mode::Variational || s.time_step != TimeStepRule::Fixed) {
            return Err((
                key(&["solver", "inertia"]),
                "quasi-static steps (inertia = false) need run.mode = \"variational\" and solver.time_step = \"fixed\""
                    .into(),
            ));
        }
        positive(key(&["solver", "gamma"]), s.gamma)?;
        if !(s.lme_tolerance > 0.0 && s.lme_tolerance < 1.0) {
            return Err((key(&["solver", "lme_tolerance"]), format!("must lie in (0, 1), got {}", s.lme_tolerance)));
        }
        positive(key(&["solver", "newton_tolerance"]), s.newton_tolerance)?;
        if let Some(increment) = s.max_plastic_increment {
            positive(key(&["solver", "max_plastic_increment"]), increment)?;
        }
        if self.materials.is_empty() {
            return Err((key(&["materials"]), "at least one [[materials]] entry is needed".into()));
        }
        for (i, m) in self.materials.iter().enumerate() {
            if self.materials[..i].iter().any(|o| o.name == m.name) {
                return Err((at("materials", i, "name"), format!("duplicate material name `{}`", m.name)));
            }
            positive(at("materials", i, "density"), m.density)?;
            positive(at("materials", i, "youngs_modulus"), m.youngs_modulus)?;
            if !(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
                return Err((
                    at("materials", i, "poisson_ratio"),
                    format!("must lie in (-1, 0.5), got {}", m.poisson_ratio),
                ));
            }
            if m.model == MaterialModel::J2Thermoviscoplastic {
                let required = [
                    ("yield_stress", m.yield_stress),
                    ("reference_plastic_strain", m.reference_plastic_strain),
                    ("hardening_exponent", m.hardening_exponent),
                    ("reference_strain_rate", m.reference_strain_rate),
                    ("rate_sensitivity_exponent", m.rate_sensitivity_exponent),
                    ("specific_heat", m.specific_heat),
                    ("reference_temperature", m.reference_temperature),
                    ("melting_temperature", m.melting_temperature),
                    ("thermal_softening_exponent", m.thermal_softening_exponent),
                    ("taylor_quinney", m.taylor_quinney),
                ];
                for (name, value) in required {
                    match value {
                        None => {
                            return Err((
                                vec![Segment::Key("materials".into()), Segment::Index(i)],
                                format!("model j2-thermoviscoplastic needs `{name}`"),
                            ))
                        }
                        Some(v) => positive(at("materials", i, name), v)?,
                    }
                }
                if m.melting_temperature <= m.reference_temperature {
                    return Err((
                        at("materials", i, "melting_temperature"),
                        "must exceed reference_temperature".into(),
                    ));
                }
                if m.taylor_quinney.is_some_and(|b| b > 1.0) {
                    return Err((at("materials", i, "taylor_quinney"), "must not exceed 1".into()));
                }
            }
            if let Some(eos) = &m.eos {
                let p = |f: &str| {
                    vec![
                        Segment::Key("materials".into()),
                        Segment::Index(i),
                        Segment::Key("eos".into()),
                        Segment::Key(f.into()),
                    ]
                };
                if eos.model != "mie-gruneisen" {
                    return Err((p("model"), format!("unknown EOS model `{}` (known: mie-gruneisen)", eos.model)));
                }
                positive(p("c0"), eos.c0)?;
                positive(p("s"), eos.s)?;
                positive(p("gamma0"), eos.gamma0)?;
            }
        }
        if self.bodies.is_empty() {
            return Err((key(&["bodies"]), "at least one [[bodies]] entry is needed".into()));
        }
        for (i, b) in self.bodies.iter().enumerate() {
            if b.name.is_empty() || b.name.chars().any(|c| c == ',' || c == '"' || c.is_control()) {
                return Err((
                    at("bodies", i, "name"),
                    format!("`{}` must be a plain name: not empty, no commas, quotes or control characters (it heads rows of bodies.csv)", b.name.escape_debug()),
                ));
            }
            for (field, v) in [("velocity", b.velocity), ("angular_velocity", b.angular_velocity)] {
                if !v.iter().all(|c| c.is_finite() && c.abs() <= MAX_SPEED) {
                    return Err((
                        at("bodies", i, field),
                        format!("must be finite, each component at most {MAX_SPEED:e} in size (far beyond any impact the models here describe), got {v:?}"),
                    ));
                }
            }
            if let Some(bad) = geometry_numbers(&b.geometry).into_iter().find(|x| !x.is_finite()) {
                return Err((at("bodies", i, "geometry"), format!("every number must be finite, got {bad}")));
            }
            if self.bodies[..i].iter().any(|o| o.name == b.name) {
                return Err((at("bodies", i, "name"), format!("duplicate body name `{}`", b.name)));
            }
            if !self.materials.iter().any(|m| m.name == b.material) {
                return Err((at("bodies", i, "material"), format!("no material named `{}`", b.material)));
            }
            positive(at("bodies", i, "spacing"), b.spacing)?;
            if let Some(t) = b.temperature {
                positive(at("bodies", i, "temperature"), t)?;
            }
            if let Some(l) = &b.velocity_gradient {
                if !l.iter().flatten().all(|c| c.is_finite()) {
                    return Err((at("bodies", i, "velocity_gradient"), "must be finite".into()));
                }
            }
            if let Some(r) = &b.initially_failed {
                if (0..3).any(|k| !(r.min[k] <= r.max[k])) {
                    return Err((at("bodies", i, "initially_failed"), "needs min <= max in every component".into()));
                }
            }
            if let Some(cells) = crate::kinematics::discretisation::estimated_cells(&b.geometry, b.spacing) {
                if cells > crate::kinematics::discretisation::MAX_CELLS {
                    return Err((
                        at("bodies", i, "spacing"),
                        format!(
                            "would create about {cells:.2e} material points (limit {:.1e}): increase the spacing",
                            crate::kinematics::discretisation::MAX_CELLS
                        ),
                    ));
                }
            }
        }
        for (i, bc) in self.boundary.iter().enumerate() {
            if !self.bodies.iter().any(|b| b.name == bc.body) {
                return Err((at("boundary", i, "body"), format!("no body named `{}`", bc.body)));
            }
            let r = &bc.region;
            let count = [r.x_min, r.x_max, r.y_min, r.y_max, r.z_min, r.z_max].iter().filter(|v| v.is_some()).count()
                + r.plane.is_some() as usize
                + r.inside.is_some() as usize;
            if count != 1 {
                return Err((
                    at("boundary", i, "where"),
                    format!("needs exactly one selector (x_min, ..., z_max, plane or box), found {count}"),
                ));
            }
            if r.inside.is_some() && (bc.wall || bc.symmetry) {
                return Err((
                    at("boundary", i, "where"),
                    "a box selects nodes for `fix` only: walls and symmetry conditions need a plane".into(),
                ));
            }
            if let Some(b) = &r.inside {
                if (0..3).any(|k| !(b.min[k] <= b.max[k])) {
                    return Err((at("boundary", i, "where"), format!("box min {:?} exceeds max {:?}", b.min, b.max)));
                }
            }
            if let Some(p) = &r.plane {
                if p.normal.iter().all(|c| *c == 0.0) {
                    return Err((at("boundary", i, "where"), "plane normal must be non-zero".into()));
                }
            }
            if bc.wall && (bc.symmetry || !bc.fix.is_empty() || bc.velocity.is_some()) {
                return Err((
                    at("boundary", i, "wall"),
                    "a rigid wall takes no `fix`, `symmetry` or `velocity` (it is its own condition)".into(),
                ));
            }
            if bc.wall && self.run.mode != Mode::Explicit {
                return Err((
                    at("boundary", i, "wall"),
                    "rigid walls are explicit-only (the Newton step has no unilateral constraints); use --mode explicit"
                        .into(),
                ));
            }
            if bc.fix.is_empty() && !bc.symmetry && !bc.wall {
                return Err((
                    at("boundary", i, "fix"),
                    "a boundary condition needs `fix` components, `symmetry = true` or `wall = true`".into(),
                ));
            }
            if let Some(v) = bc.velocity {
                if bc.symmetry || bc.fix.is_empty() {
                    return Err((
                        at("boundary", i, "velocity"),
                        "a prescribed velocity needs `fix` components (and no `symmetry`)".into(),
                    ));
                }
                if !v.iter().all(|c| c.is_finite()) {
                    return Err((at("boundary", i, "velocity"), "must be finite".into()));
                }
            }
        }
        if let Some(c) = self.output.checkpoint_interval {
            positive(key(&["output", "checkpoint_interval"]), c)?;
            if c < self.run.end_time * MIN_INTERVAL_FRACTION {
                return Err((
                    key(&["output", "checkpoint_interval"]),
                    format!(
                        "{c:e} s is below the time resolution of the run ({MIN_INTERVAL_FRACTION:e} of run.end_time = {:e} s)",
                        self.run.end_time * MIN_INTERVAL_FRACTION
                    ),
                ));
            }
        }
        if let Some(reach) = self.contact.reach {
            let support = crate::kinematics::shape_functions::scaled_neighbourhood_radius(
                self.solver.gamma,
                self.solver.lme_tolerance,
            );
            if !(reach > 0.5 && reach <= support) {
                return Err((
                    key(&["contact", "reach"]),
                    format!(
                        "must be above 0.5 (the faces of a cell-centred point's cell) and at most the support, {support:.3} spacings (METHOD 5), got {reach}"
                    ),
                ));
            }
        }
        if !(self.contact.radius.is_finite() && self.contact.radius >= 0.0) {
            return Err((key(&["contact", "radius"]), format!("must be >= 0, got {}", self.contact.radius)));
        }
        if self.fracture.model == FractureModel::Eigenerosion {
            match self.fracture.epsilon {
                Some(e) => positive(key(&["fracture", "epsilon"]), e)?,
                None => return Err((key(&["fracture"]), "eigenerosion needs `epsilon`".into())),
            }
            if let Some(c) = self.fracture.constant {
                positive(key(&["fracture", "constant"]), c)?;
            }
            for (name, gc) in &self.fracture.critical_energy_release_rate {
                if !self.materials.iter().any(|m| &m.name == name) {
                    return Err((
                        key(&["fracture", "critical_energy_release_rate"]),
                        format!("no material named `{name}`"),
                    ));
                }
                positive(key(&["fracture", "critical_energy_release_rate"]), *gc)?;
            }
        }
        self.validate_indenters()?;
        for f in &self.output.fields {
            if !OUTPUT_FIELDS.contains(&f.as_str()) {
                return Err((
                    key(&["output", "fields"]),
                    format!("unknown field `{f}` (known: {})", OUTPUT_FIELDS.join(", ")),
                ));
            }
        }
        Ok(())
    }

    /// The rigid indenters: a body to press on, a positive radius and penalty, finite motion,
    /// and the variational mode (the penalty's stiffness would set the explicit step).
    fn validate_indenters(&self) -> Result<(), Invalid> {
        for (i, ind) in self.indenters.iter().enumerate() {
            if !self.bodies.iter().any(|b| b.name == ind.body) {
                return Err((at("indenters", i, "body"), format!("no body named `{}`", ind.body)));
            }
            positive(at("indenters", i, "radius"), ind.radius)?;
            positive(at("indenters", i, "penalty"), ind.penalty)?;
            for (field, v) in [("center", ind.center), ("velocity", ind.velocity)] {
                if !v.iter().all(|c| c.is_finite()) {
                    return Err((at("indenters", i, field), format!("must be finite, got {v:?}")));
                }
            }
            if self.run.mode != Mode::Variational || self.run.mode_after_exit.is_some() {
                return Err((
                    at("indenters", i, "body"),
                    "an indenter needs the variational mode (its penalty's stiffness would set the explicit step): use --mode variational".into(),
                ));
            }
        }
        Ok(())
    }
}
