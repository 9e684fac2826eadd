//! The case file's schema (shared/CASE_FORMAT.md): one type per section, read by serde with
//! `deny_unknown_fields`, with the defaults a section takes when a key is absent.

use crate::kinematics::discretisation::{CellKind, Geometry};
use crate::kinematics::neighbourhoods::SearchBackend;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    #[default]
    Explicit,
    Variational,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum TimeStepRule {
    #[default]
    Cfl,
    Energy,
    Fixed,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub name: String,
    pub end_time: f64,
    pub output_interval: f64,
    #[serde(default)]
    pub mode: Mode,
    /// Body force per unit mass (m/s^2), e.g. `[0, 0, -9.81]`.
    #[serde(default)]
    pub gravity: [f64; 3],
    /// A ballistic run ends once its outcome is settled (the projectile stopped and turned
    /// back, or left with a steady velocity); `false` runs to `end_time` (an energy budget
    /// over the whole time, the plate's settling).
    #[serde(default = "default_true")]
    pub stop_when_settled: bool,
    /// A ballistic run whose projectile has perforated (the exit settled) carries the rest of
    /// the run in this mode at `cfl_after_exit` and goes on to `end_time` (the plate's
    /// settling); only `"variational"` after an explicit run.
    #[serde(default)]
    pub mode_after_exit: Option<Mode>,
    /// The step after the switch, in units of the material points' stable step (8: 27 times
    /// the explicit default of 0.3, so that the steps stay above twenty explicit ones where the
    /// stable step shrinks).
    #[serde(default = "default_cfl_after_exit")]
    pub cfl_after_exit: f64,
    /// A ballistic run whose projectile has left with a steady velocity goes on until the
    /// hole has stopped changing (its gauge-pin area changes by less than 1% over 10 us), for
    /// at most this long after the exit (s); then `perforation_area` is measured on the plate
    /// at rest. 0 (the default): the run ends at the steady exit **(ours, #19)**.
    #[serde(default)]
    pub hole_settle_limit: f64,
}

fn default_cfl_after_exit() -> f64 {
    8.0
}

fn default_cfl() -> f64 {
    0.3
}
fn default_gamma() -> f64 {
    1.8
}
fn default_lme_tolerance() -> f64 {
    1e-6
}
fn default_one() -> u64 {
    1
}
fn default_newton_tolerance() -> f64 {
    1e-10
}
fn default_newton_iterations() -> u64 {
    25
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SolverSection {
    #[serde(default)]
    pub time_step: TimeStepRule,
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    pub dt: Option<f64>,
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    #[serde(default = "default_lme_tolerance")]
    pub lme_tolerance: f64,
    #[serde(default = "default_one")]
    pub reconnect_every: u64,
    #[serde(default = "default_newton_tolerance")]
    pub newton_tolerance: f64,
    #[serde(default = "default_newton_iterations")]
    pub max_newton_iterations: u64,
    #[serde(default)]
    pub threads: u64,
    /// Spatial index for neighbourhoods: "cell-list" (default) or "r-tree".
    #[serde(default)]
    pub search: SearchBackend,
    /// How nodal velocities are rebuilt after reconnection (see `VelocityTransfer`).
    #[serde(default)]
    pub velocity_transfer: VelocityTransfer,
    /// The variational mode's linear solver (see `LinearSolver`).
    #[serde(default)]
    pub linear_solver: LinearSolver,
    /// `velocity_transfer = "flip"`: the FLIP share of the material points' new velocities,
    /// the rest the interpolated (PIC) ones, `v_p = theta (v_p + N dv) + (1 - theta) N v`.
    #[serde(default = "default_one_f64")]
    pub flip_fraction: f64,
    /// `velocity_transfer = "apic"`: a reconnection also hands the nodes back the part of their
    /// velocities the material points' affine fields do not carry, `r_a = v_a - (APIC point to
    /// node on the functions being replaced)`, momentum-free and cut back so that the kinetic
    /// energy does not rise; a reconnection onto unchanged functions is then the identity
    /// **(ours)**. Default `false` (a study: see docs/CHOICES.md).
    #[serde(default)]
    pub keep_nodal_remainder: bool,
    /// `false`: the variational mode's steps drop the kinetic part of the action, each step
    /// the static equilibrium `f(x_{k+1}) = 0` at the step's prescribed motion (quasi-static
    /// loading), with a drag of `1e-5 M/h^2` on the step's nodal motion that holds the modes
    /// no material point sees (`integrators::newton::QUASI_STATIC_DRAG`) **(ours)**. Default
    /// `true`.
    #[serde(default = "default_true")]
    pub inertia: bool,
    /// The largest equivalent plastic strain increment a step should take at any unfailed
    /// material point: the next step is the last one times `max_plastic_increment / (its
    /// largest increment)`, between 0.1 and 2 times the last, never above the `cfl` step
    /// (the plastic-increment control of implicit codes) **(ours, #20)**. Absent: no control.
    #[serde(default)]
    pub max_plastic_increment: Option<f64>,
}

fn default_true() -> bool {
    true
}

fn default_one_f64() -> f64 {
    1.0
}

/// How the variational mode solves for the Newton increment **(ours, configurable)**.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolver {
    /// faer's sparse Cholesky with the symbolic analysis kept between reconnections, sparse LU
    /// when the tangent is not positive definite. Exact; its cost grows like N^2 in 3-D.
    Direct,
    /// Conjugate gradients on the tangent applied without assembling it, with the nodes' 3x3
    /// diagonal blocks as preconditioner, each Newton iteration solved to an Eisenstat-Walker
    /// forcing term. A dynamic step's tangent `M/h + c K` is dominated by the mass at moderate
    /// steps, so the iterations hardly grow with N and the cost grows like N. Where CG fails
    /// (an indefinite tangent, no convergence), that iteration is solved by the direct solver.
    /// The default: on the ballistic case at cfl 4, 30 times faster than the direct solver.
    #[default]
    Cg,
}

/// Nodal velocities after reconnection **(ours, configurable)**. All three conserve linear
/// momentum; they differ in what the material points' velocities are and in how the nodal
/// field is rebuilt from them.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityTransfer {
    /// METHOD 4 literally: `v_p = sum_a N_a v_a` (interpolated), then the mass-weighted
    /// average `v_a = sum_p m_p v_p N_a / m_a`. Damps every non-constant velocity field at
    /// each reconnection (rigid rotation included).
    Pic,
    /// Material points carry their velocity and receive the nodal increments,
    /// `v_p += sum_a N_a (v_a^{k+1} - v_a^k)`; then the mass-weighted average.
    Flip,
    /// `v_p` interpolated as in `pic`, then the consistent-mass L2 projection onto the new
    /// nodal basis (conjugate gradients): exact for rigid motions and linear fields.
    #[default]
    Projection,
    /// The affine particle-in-cell transfer (Jiang, Schroeder & Teran 2017, for general
    /// shape functions): node to point `v_p = sum_a N_a v_a`, `B_p = sum_a N_a v_a (x_a -
    /// x_p)^T`; point to node `m_a v_a = sum_p m_p N_a (v_p + B_p D_p^{-1} (x_a - x_p))`,
    /// `D_p = sum_a N_a (x_a - x_p) (x_a - x_p)^T` of the new functions. Linear and angular
    /// momentum exactly, affine fields exactly where the functions' second moments `D_p` are
    /// unchanged (rigid motions, frozen functions).
    Apic,
}

impl Default for SolverSection {
    fn default() -> Self {
        toml::Table::new().try_into().expect("defaults deserialise")
    }
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum MaterialModel {
    Hencky,
    NeoHookean,
    J2Thermoviscoplastic,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum UpdateRoute {
    #[default]
    Newton,
    Clarabel,
}

/// Mie-Grueneisen equation of state with a linear `Us = c0 + s up` Hugoniot.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EosCard {
    pub model: String,
    pub c0: f64,
    pub s: f64,
    pub gamma0: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialCard {
    pub name: String,
    pub model: MaterialModel,
    pub density: f64,
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    pub yield_stress: Option<f64>,
    pub reference_plastic_strain: Option<f64>,
    pub hardening_exponent: Option<f64>,
    pub reference_strain_rate: Option<f64>,
    pub rate_sensitivity_exponent: Option<f64>,
    pub specific_heat: Option<f64>,
    pub reference_temperature: Option<f64>,
    pub melting_temperature: Option<f64>,
    pub thermal_softening_exponent: Option<f64>,
    pub taylor_quinney: Option<f64>,
    pub eos: Option<EosCard>,
    #[serde(default)]
    pub update: UpdateRoute,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyCard {
    pub name: String,
    pub material: String,
    pub geometry: Geometry,
    pub spacing: f64,
    #[serde(default)]
    pub velocity: [f64; 3],
    #[serde(default)]
    pub angular_velocity: [f64; 3],
    /// Initial temperature (K); default 298 K.
    pub temperature: Option<f64>,
    /// Cells carrying the material points of structured kinds.
    #[serde(default)]
    pub cells: CellKind,
    /// Initial velocity gradient `L` (rows): the initial velocity is
    /// `v0 + omega x (x - c) + L (x - c)`, `c` the centre of mass (homogeneous loading
    /// states, expanding rings) **(ours)**.
    pub velocity_gradient: Option<[[f64; 3]; 3]>,
    /// Material points whose reference position lies in this box start failed (pre-cracks).
    pub initially_failed: Option<BoxRegion>,
}

/// An axis-aligned box `min <= x <= max`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxRegion {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl BoxRegion {
    pub fn contains(&self, x: &[f64; 3]) -> bool {
        (0..3).all(|i| x[i] >= self.min[i] && x[i] <= self.max[i])
    }
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlaneSelector {
    pub point: [f64; 3],
    pub normal: [f64; 3],
}

/// Region selector of a boundary condition: one coordinate bound or a plane, or (for `fix`
/// conditions) an axis-aligned box **(ours)**: a loaded patch, a rigid indenter.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Region {
    pub x_min: Option<f64>,
    pub x_max: Option<f64>,
    pub y_min: Option<f64>,
    pub y_max: Option<f64>,
    pub z_min: Option<f64>,
    pub z_max: Option<f64>,
    pub plane: Option<PlaneSelector>,
    /// The nodes in this box (within the tolerance of it).
    #[serde(rename = "box")]
    pub inside: Option<BoxRegion>,
    /// Distance within which a node counts as on the selector (default: 1e-6 of the body size).
    pub tolerance: Option<f64>,
}

impl Region {
    /// Whether a node at `x` is selected: within `tolerance` of the plane, or of the box.
    pub fn selects(&self, x: &[f64; 3], tolerance: f64) -> bool {
        if let Some(b) = &self.inside {
            return (0..3).all(|i| x[i] >= b.min[i] - tolerance && x[i] <= b.max[i] + tolerance);
        }
        let (point, normal) = self.plane().expect("validated: one selector");
        (0..3).map(|i| (x[i] - point[i]) * normal[i]).sum::<f64>().abs() <= tolerance
    }

    /// The selector as a plane `(point, unit normal)`; `None` for a box.
    pub fn plane(&self) -> Option<([f64; 3], [f64; 3])> {
        let axis = |i: usize, v: f64| {
            let mut p = [0.0; 3];
            let mut n = [0.0; 3];
            p[i] = v;
            n[i] = 1.0;
            (p, n)
        };
        let bounds = [self.x_min, self.x_max, self.y_min, self.y_max, self.z_min, self.z_max];
        if let Some((k, v)) = bounds.iter().enumerate().find_map(|(k, v)| v.map(|v| (k, v))) {
            return Some(axis(k / 2, v));
        }
        self.plane.as_ref().map(|p| {
            let norm = (p.normal[0].powi(2) + p.normal[1].powi(2) + p.normal[2].powi(2)).sqrt();
            (p.point, p.normal.map(|c| c / norm))
        })
    }
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Component {
    X,
    Y,
    Z,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoundaryCard {
    pub body: String,
    #[serde(rename = "where")]
    pub region: Region,
    #[serde(default)]
    pub fix: Vec<Component>,
    #[serde(default)]
    pub symmetry: bool,
    /// A rigid, fixed, frictionless wall on the selected plane (**ours**, beyond
    /// CASE_FORMAT): no node of the body may cross it, wherever it comes from (a Taylor rod's
    /// rim folding onto the anvil), not only the nodes on the plane at the start.
    #[serde(default)]
    pub wall: bool,
    /// Velocity the `fix`ed components are held at (default zero): loading by prescribed
    /// boundary velocity.
    pub velocity: Option<[f64; 3]>,
}

/// A rigid, frictionless sphere moving at a prescribed velocity and pressed into one body's
/// nodes by a penalty (**ours**, beyond CASE_FORMAT): the indenter of a quasi-static
/// indentation. Variational mode only.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct IndenterCard {
    /// The body it presses on (the others pass through it).
    pub body: String,
    /// Its centre at t = 0 (m).
    pub center: [f64; 3],
    pub radius: f64,
    /// Its prescribed velocity (m/s).
    #[serde(default)]
    pub velocity: [f64; 3],
    /// The penalty stiffness of a node inside it, in units of `E h` (the body's Young's
    /// modulus times its finest spacing, about a surface node's own stiffness).
    #[serde(default = "default_indenter_penalty")]
    pub penalty: f64,
}

fn default_indenter_penalty() -> f64 {
    100.0
}

#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactSection {
    /// Nodes of another body join a material point's neighbourhood within this distance (m).
    #[serde(default)]
    pub radius: f64,
    /// Instead of `radius`: nodes of another body join within the box of half-widths
    /// `reach h_{p,i}` about the point (`h_{p,i}` its spacing per axis). The cell of a point at
    /// a cell centre is the box of half-widths `h_{p,i} / 2`, so `reach = 0.6` makes contact
    /// when a node of the other body comes within a tenth of a spacing of the cell: at
    /// geometric touch, to a tenth of a spacing.
    pub reach: Option<f64>,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum FractureModel {
    #[default]
    None,
    Eigenerosion,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
/// The energy density that drives eigenerosion (METHOD.md section 6).
pub enum FractureEnergy {
    /// The stored (free) energy, compression included.
    #[default]
    #[serde(rename = "free")]
    Free,
    /// The stored energy plus the work dissipated so far.
    #[serde(rename = "free+dissipated")]
    FreePlusDissipated,
    /// The crack-opening part of the stored energy: deviatoric, and volumetric in dilatation
    /// only (`variational::Update::tensile_energy`).
    #[serde(rename = "tensile")]
    Tensile,
    /// The energy of the positive principal elastic strains (the spectral split:
    /// `variational::CrackSplit::Spectral`): none under a triaxial compression.
    #[serde(rename = "spectral")]
    Spectral,
}

#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FractureSection {
    #[serde(default)]
    pub model: FractureModel,
    pub epsilon: Option<f64>,
    pub constant: Option<f64>,
    #[serde(default)]
    pub energy: FractureEnergy,
    #[serde(default)]
    pub critical_energy_release_rate: BTreeMap<String, f64>,
}

/// Fields a VTK frame may carry.
pub const OUTPUT_FIELDS: [&str; 9] =
    ["velocity", "displacement", "stress", "plastic_strain", "temperature", "failed", "body", "volume", "energy"];

fn default_fields() -> Vec<String> {
    ["velocity", "stress", "plastic_strain", "temperature", "failed", "body"].map(String::from).to_vec()
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    pub directory: Option<String>,
    #[serde(default = "default_fields")]
    pub fields: Vec<String>,
    /// Simulated time between checkpoints (s); none by default (a checkpoint is still
    /// written on SIGINT/SIGTERM).
    pub checkpoint_interval: Option<f64>,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self { directory: None, fields: default_fields(), checkpoint_interval: None }
    }
}

/// A whole case, as written in the file (after overrides).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Case {
    pub run: RunSection,
    #[serde(default)]
    pub solver: SolverSection,
    pub materials: Vec<MaterialCard>,
    pub bodies: Vec<BodyCard>,
    #[serde(default)]
    pub boundary: Vec<BoundaryCard>,
    #[serde(default)]
    pub contact: ContactSection,
    #[serde(default)]
    pub indenters: Vec<IndenterCard>,
    #[serde(default)]
    pub fracture: FractureSection,
    #[serde(default)]
    pub output: OutputSection,
    /// Named resolution levels: tables of dotted-path overrides.
    #[serde(default)]
    pub levels: BTreeMap<String, toml::Table>,
}
