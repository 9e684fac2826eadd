//! Local max-ent (LME) shape functions (Arroyo & Ortiz 2006), METHOD.md section 3.
//!
//! At a point `x` with neighbour nodes `x_a`,
//! `N_a(x) = exp(-beta |x - x_a|^2 + lambda* . (x - x_a)) / Z(x, lambda*)`,
//! `lambda* = argmin_lambda log Z(x, lambda)`, and `grad N_a = -N_a J^{-1} (x - x_a)` with
//! `J = sum_a N_a (x - x_a)(x - x_a)^T - r r^T`, `r = sum_a N_a (x - x_a)`.
//!
//! We work in coordinates scaled by the local nodal spacing `h`: `y_a = (x - x_a)/h`,
//! `beta h^2 = gamma`, `mu = lambda h`. The spacing may differ along each axis (graded plates
//! have thin, wide cells): `y_a = H^{-1} (x - x_a)`, `H = diag(h_1, ..., h_D)`, which is LME
//! with the metric `beta = gamma H^{-2}` **(ours)**; it reduces to the isotropic functions
//! when the `h_i` are equal. The dual `log Z` is convex in `mu`; it is minimised by
//! Newton with an Armijo backtracking line search that also *extends* steps when the function
//! behaves linearly (the exponential tail met at and near a face of the nodes' convex hull,
//! where `lambda*` runs off to infinity and plain Newton gains only a constant per iteration),
//! and a Levenberg shift when `J` is numerically singular.

use nalgebra::{SMatrix, SVector};

/// Largest change of any exponent `mu . y_a` in one Newton step.
const MAX_EXPONENT_CHANGE: f64 = 20.0;

/// Settings of one LME evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmeSettings {
    /// Locality `gamma = beta h^2` (larger is more local).
    pub gamma: f64,
    /// Converged when `|r| <= newton_tolerance * h`.
    pub newton_tolerance: f64,
    /// Newton iterations before giving up.
    pub max_iterations: usize,
}

impl Default for LmeSettings {
    fn default() -> Self {
        Self { gamma: 1.8, newton_tolerance: 1e-11, max_iterations: 100 }
    }
}

/// Support radius of the LME functions: beyond it `exp(-gamma (r/h)^2) < tol0`,
/// `r_c = h sqrt(-ln(tol0) / gamma)`.
pub fn support_radius(spacing: f64, gamma: f64, cutoff_tolerance: f64) -> f64 {
    spacing * scaled_support_radius(gamma, cutoff_tolerance)
}

/// The neighbourhood radius in units of the nodal spacing:
/// `max(sqrt(-ln(tol0) / gamma), MIN_SUPPORT_SPACINGS)`.
pub fn scaled_support_radius(gamma: f64, cutoff_tolerance: f64) -> f64 {
    (-cutoff_tolerance.ln() / gamma).sqrt()
}

/// Neighbourhoods never shrink below this many nodal spacings, whatever gamma: at large gamma
/// the cut-off radius alone (1.3 h at gamma = 8) can leave a point of a jittered or deformed
/// cloud outside the convex hull of its neighbours, where LME does not exist **(ours)**.
pub const MIN_SUPPORT_SPACINGS: f64 = 2.0;

/// Radius of a material point's own-body neighbourhood:
/// `max(support_radius(h, gamma, tol0), MIN_SUPPORT_SPACINGS h)`.
pub fn neighbourhood_radius(spacing: f64, gamma: f64, cutoff_tolerance: f64) -> f64 {
    spacing * scaled_neighbourhood_radius(gamma, cutoff_tolerance)
}

/// [`neighbourhood_radius`] in units of the spacing (the same along every axis of an
/// anisotropic spacing).
pub fn scaled_neighbourhood_radius(gamma: f64, cutoff_tolerance: f64) -> f64 {
    scaled_support_radius(gamma, cutoff_tolerance).max(MIN_SUPPORT_SPACINGS)
}

/// Why an LME evaluation failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LmeError {
    #[error("no neighbour nodes: the material point left every neighbourhood")]
    NoNodes,
    #[error("max-ent Newton did not converge: |r|/h = {residual:.3e} after {iterations} iterations (the point is probably outside the convex hull of its nodes)")]
    NotConverged { residual: f64, iterations: usize },
}

/// Outcome of a successful evaluation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmeReport {
    /// Newton iterations taken.
    pub iterations: usize,
    /// Final `|r| / h`.
    pub residual: f64,
}

/// The dual at one `mu` (scaled coordinates): `log Z`, `r = sum N_a y_a`, the Hessian
/// `J = sum N_a (y_a - r)(y_a - r)^T` and `1 / z`, with `N_a = w_a / z` for the weights `w_a`
/// written to the caller's buffer.
struct Dual<const D: usize> {
    log_z: f64,
    residual: SVector<f64, D>,
    hessian: SMatrix<f64, D, D>,
    inv_z: f64,
}

/// The neighbourhood of one evaluation in scaled coordinates: the offsets `y_a`, the exponents'
/// `mu`-free part `-gamma |y_a|^2` and `max_a |y_a|`.
struct Scaled<'a, const D: usize> {
    y: &'a [SVector<f64, D>],
    base: &'a [f64],
    y_max: f64,
}

/// Below this `|r - c|^2 / tr J` the Hessian summed about the centre `c` is kept; above it the
/// cancellation in `M - (r - c)(r - c)^T` could matter and `J` is summed again about `r`.
const CENTRED_ENOUGH: f64 = 1e-2;

/// Below this `z` the weights are summed again with the largest exponent as the shift: far
/// below it, the weights of the farthest nodes would be subnormal numbers (a nodal mass of
/// 2e-319 kg, whose inverse overflows, came of one).
const SMALLEST_SUM: f64 = 1e-20;

/// One pass over the nodes: the weights `w_a = exp(-gamma |y_a|^2 + mu . y_a - s)` (into
/// `weights`), `z = sum w_a`, and the first and second moments about the centre `c` (the last
/// iterate's residual, near the new one: no cancellation), from which `r` and `J` follow. The
/// shift `s = |mu| max |y_a|` bounds every exponent (so no weight overflows) without a pass
/// of its own; should the bound be far above the largest exponent (`z < SMALLEST_SUM`), the
/// pass is repeated with the largest exponent as the shift.
fn dual<const D: usize>(n: &Scaled<D>, mu: &SVector<f64, D>, centre: &SVector<f64, D>, weights: &mut [f64]) -> Dual<D> {
    let mut shift = mu.norm() * n.y_max;
    let mut z = moments(n, mu, centre, shift, weights);
    if !(z.0 > SMALLEST_SUM && z.0.is_finite()) {
        shift = n.y.iter().zip(n.base).map(|(ya, b)| b + mu.dot(ya)).fold(f64::NEG_INFINITY, f64::max);
        z = moments(n, mu, centre, shift, weights);
    }
    let (z, first, second) = z;
    let inv_z = 1.0 / z;
    let m = first * inv_z;
    let residual = centre + m;
    let mut hessian = second * inv_z - m * m.transpose();
    if m.norm_squared() > CENTRED_ENOUGH * hessian.trace().abs() {
        hessian = SMatrix::zeros();
        for (ya, &w) in n.y.iter().zip(weights.iter()) {
            let d = ya - residual;
            hessian += (d * (w * inv_z)) * d.transpose();
        }
    }
    Dual { log_z: shift + z.ln(), residual, hessian, inv_z }
}

/// `z`, `sum w_a (y_a - c)` and `sum w_a (y_a - c)(y_a - c)^T` at shift `s`.
fn moments<const D: usize>(
    n: &Scaled<D>,
    mu: &SVector<f64, D>,
    centre: &SVector<f64, D>,
    shift: f64,
    weights: &mut [f64],
) -> (f64, SVector<f64, D>, SMatrix<f64, D, D>) {
    let mut z = 0.0;
    let mut first = SVector::<f64, D>::zeros();
    let mut second = SMatrix::<f64, D, D>::zeros();
    // Three loops: the exponents, their exponentials (vectorised), then the moments.
    for ((ya, b), w) in n.y.iter().zip(n.base).zip(weights.iter_mut()) {
        *w = b + mu.dot(ya) - shift;
    }
    exp_in_place(weights);
    for (ya, &w) in n.y.iter().zip(weights.iter()) {
        z += w;
        let d = ya - centre;
        let wd = d * w;
        first += wd;
        // The upper triangle, mirrored below: J is exactly symmetric.
        for c in 0..D {
            for r in 0..=c {
                second[(r, c)] += wd[r] * d[c];
            }
        }
    }
    for c in 0..D {
        for r in c + 1..D {
            second[(r, c)] = second[(c, r)];
        }
    }
    (z, first, second)
}

/// `exp(x)` by `2^k exp(r)`, `k = round(x / ln 2)`, `r = x - k ln 2` in two parts (Cody & Waite)
/// and the Taylor polynomial of degree 13 (`|r| <= ln(2)/2`: truncation below 2e-17); 0 below
/// -708 (where `2^k` would be subnormal: a max-ent weight that small is no weight), infinite
/// above 709. Measured
/// against libm over [-745, 709]: relative difference <= 2.3e-16. Only IEEE additions and
/// multiplications, no fused ones, so every CPU and every vector width gives the same bits
/// (libm's `exp` picks an FMA path at run time) **(ours)**.
#[inline(always)]
fn exp_portable(x: f64) -> f64 {
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const SHIFTER: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer
    const INVERSE_FACTORIALS: [f64; 12] = [
        1.0 / 6_227_020_800.0,
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
    ];
    let clamped = x.clamp(-708.0, 709.0);
    let shifted = clamped * std::f64::consts::LOG2_E + SHIFTER;
    let k = shifted - SHIFTER;
    let exponent = shifted.to_bits() as i64 - SHIFTER.to_bits() as i64;
    let r = (clamped - k * LN2_HI) - k * LN2_LO;
    let mut p = INVERSE_FACTORIALS[0];
    for c in &INVERSE_FACTORIALS[1..] {
        p = p * r + c;
    }
    p = p * r + 1.0;
    p = p * r + 1.0;
    let value = p * f64::from_bits(((exponent + 1023) << 52) as u64);
    if x < -708.0 {
        0.0
    } else if x > 709.0 {
        f64::INFINITY
    } else {
        value
    }
}

/// `x <- exp(x)` over a slice, four lanes at a time where the CPU has AVX2 (the same bits as
/// the two-lane baseline: see [`exp_portable`]).
fn exp_in_place(x: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { exp_in_place_avx2(x) };
        return;
    }
    x.iter_mut().for_each(|v| *v = exp_portable(*v));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn exp_in_place_avx2(x: &mut [f64]) {
    x.iter_mut().for_each(|v| *v = exp_portable(*v));
}

/// Inverse of a symmetric positive semi-definite `J`, shifted by a multiple of its trace when
/// it is numerically singular (Levenberg regularisation).
fn regularised_inverse<const D: usize>(j: &SMatrix<f64, D, D>) -> SMatrix<f64, D, D> {
    let scale = j.trace().abs().max(f64::MIN_POSITIVE);
    let mut shift = 0.0;
    for _ in 0..12 {
        if let Some(inverse) = ldlt_inverse(&(j + SMatrix::<f64, D, D>::identity() * shift), 1e-14 * scale) {
            return inverse;
        }
        shift = if shift == 0.0 { 1e-12 * scale } else { shift * 100.0 };
    }
    SMatrix::<f64, D, D>::identity() / scale
}

/// `A^{-1}` of a symmetric matrix from its `L D L^T` factors, written out for the small
/// sizes (nalgebra's Cholesky inverse cost more than the dual's pass over the nodes, and its
/// cofactor inverse loses the small eigenvalues of a nearly singular `J`); `None` unless
/// every pivot exceeds `smallest` (a factorisation that "succeeds" with a negligible pivot
/// still gives garbage).
pub(crate) fn ldlt_inverse<const D: usize>(a: &SMatrix<f64, D, D>, smallest: f64) -> Option<SMatrix<f64, D, D>> {
    let mut l = SMatrix::<f64, D, D>::identity();
    let mut d = SVector::<f64, D>::zeros();
    for i in 0..D {
        let mut di = a[(i, i)];
        for k in 0..i {
            di -= l[(i, k)] * l[(i, k)] * d[k];
        }
        if !(di > smallest) {
            return None;
        }
        d[i] = di;
        for r in i + 1..D {
            let mut v = a[(r, i)];
            for k in 0..i {
                v -= l[(r, k)] * l[(i, k)] * d[k];
            }
            l[(r, i)] = v / di;
        }
    }
    // L^{-1} by forward substitution (unit lower triangular), then A^{-1} = L^{-T} D^{-1} L^{-1}.
    let mut l_inv = SMatrix::<f64, D, D>::identity();
    for c in 0..D {
        for r in c + 1..D {
            let mut v = -l[(r, c)];
            for k in c + 1..r {
                v -= l[(r, k)] * l_inv[(k, c)];
            }
            l_inv[(r, c)] = v;
        }
    }
    let mut inverse = SMatrix::<f64, D, D>::zeros();
    for r in 0..D {
        for c in 0..=r {
            let v: f64 = (r.max(c)..D).map(|k| l_inv[(k, r)] * l_inv[(k, c)] / d[k]).sum();
            inverse[(r, c)] = v;
            inverse[(c, r)] = v;
        }
    }
    Some(inverse)
}

/// Reusable buffers of [`evaluate`] (one per thread).
#[derive(Clone, Debug, Default)]
pub struct LmeScratch<const D: usize> {
    offsets: Vec<SVector<f64, D>>,
    base: Vec<f64>,
    current: Vec<f64>,
    trial: Vec<f64>,
    extended: Vec<f64>,
}

/// LME values and gradients at `x` from the neighbour nodes `nodes`, with local spacing `h`
/// along each axis.
///
/// `multiplier` is the scaled Lagrange multiplier `lambda h`, used as a warm start and
/// overwritten with the converged value. `values` and `gradients` must have `nodes.len()`
/// entries.
#[allow(clippy::too_many_arguments)]
pub fn evaluate<const D: usize>(
    x: &SVector<f64, D>,
    nodes: &[SVector<f64, D>],
    spacing: &SVector<f64, D>,
    settings: &LmeSettings,
    multiplier: &mut SVector<f64, D>,
    values: &mut [f64],
    gradients: &mut [SVector<f64, D>],
    scratch: &mut LmeScratch<D>,
) -> Result<LmeReport, LmeError> {
    let warm = *multiplier != SVector::<f64, D>::zeros();
    match evaluate_from(x, nodes, spacing, settings, multiplier, values, gradients, scratch) {
        // A warm start from a multiplier near the hull's exponential tail can stall the line
        // search where a cold start converges (seen on distorted surface cells of the ball
        // map): retry once from zero before giving up.
        Err(_) if warm => {
            *multiplier = SVector::zeros();
            evaluate_from(x, nodes, spacing, settings, multiplier, values, gradients, scratch)
        }
        result => result,
    }
}

#[allow(clippy::too_many_arguments)]
fn evaluate_from<const D: usize>(
    x: &SVector<f64, D>,
    nodes: &[SVector<f64, D>],
    spacing: &SVector<f64, D>,
    settings: &LmeSettings,
    multiplier: &mut SVector<f64, D>,
    values: &mut [f64],
    gradients: &mut [SVector<f64, D>],
    scratch: &mut LmeScratch<D>,
) -> Result<LmeReport, LmeError> {
    assert_eq!(values.len(), nodes.len());
    assert_eq!(gradients.len(), nodes.len());
    if nodes.is_empty() {
        return Err(LmeError::NoNodes);
    }
    let inv_h = spacing.map(|h| 1.0 / h);
    let gamma = settings.gamma;
    let LmeScratch { offsets, base, current: current_weights, trial: trial_weights, extended: extended_weights } =
        scratch;
    offsets.clear();
    offsets.extend(nodes.iter().map(|xa| (x - xa).component_mul(&inv_h)));
    base.clear();
    base.extend(offsets.iter().map(|ya| -gamma * ya.norm_squared()));
    let y_max = offsets.iter().map(|ya| ya.norm_squared()).fold(0.0, f64::max).sqrt();
    for buffer in [&mut *current_weights, &mut *trial_weights, &mut *extended_weights] {
        buffer.resize(nodes.len(), 0.0);
    }
    let n = Scaled { y: offsets, base, y_max };
    let zero = SVector::<f64, D>::zeros();

    // A poor warm start (the neighbourhood changed a lot) that is worse than a cold one is
    // dropped; a good one is kept without looking further.
    let mut mu = *multiplier;
    let mut current = dual(&n, &mu, &zero, current_weights);
    if mu != zero && current.residual.norm() > 1e-2 {
        let cold = dual(&n, &zero, &zero, trial_weights);
        if cold.log_z < current.log_z {
            mu = zero;
            current = cold;
            std::mem::swap(current_weights, trial_weights);
        }
    }
    let mut iterations = 0;
    while !(current.residual.norm() <= settings.newton_tolerance) {
        if iterations == settings.max_iterations || !current.residual.norm().is_finite() {
            return Err(LmeError::NotConverged { residual: current.residual.norm(), iterations });
        }
        iterations += 1;
        let mut direction = -(regularised_inverse(&current.hessian) * current.residual);
        // Trust region: no step changes any exponent by more than MAX_EXPONENT_CHANGE. Where
        // J is nearly singular (large gamma: one node dominates) the raw Newton step is huge.
        // `|d| max |y_a|` bounds the change; only above the limit is it found exactly.
        if direction.norm() * y_max > MAX_EXPONENT_CHANGE {
            let exponent_change = n.y.iter().map(|ya| direction.dot(ya).abs()).fold(0.0, f64::max);
            if exponent_change > MAX_EXPONENT_CHANGE {
                direction *= MAX_EXPONENT_CHANGE / exponent_change;
            }
        }
        let slope = current.residual.dot(&direction);
        if slope >= 0.0 {
            return Err(LmeError::NotConverged { residual: current.residual.norm(), iterations });
        }
        // Armijo backtracking from the full Newton step.
        let mut alpha = 1.0;
        let mut trial;
        loop {
            trial = dual(&n, &(mu + direction * alpha), &current.residual, trial_weights);
            let armijo = trial.log_z <= current.log_z + 1e-4 * alpha * slope;
            // Near the minimum the decrease of log Z (|r|^2/2) drowns in its round-off: then a
            // step that does not raise log Z beyond round-off and reduces |r| is taken.
            let round_off = 1e-14 * current.log_z.abs().max(1.0);
            let flat = trial.log_z <= current.log_z + round_off && trial.residual.norm() < current.residual.norm();
            if armijo || flat {
                break;
            }
            if alpha < 1e-10 {
                return Err(LmeError::NotConverged { residual: current.residual.norm(), iterations });
            }
            alpha *= 0.5;
        }
        // Extension: a full step that achieved nearly its linear prediction means the dual is
        // in its exponential tail (the point is at or near the hull boundary); keep doubling
        // while the dual keeps falling.
        if alpha == 1.0 && current.log_z - trial.log_z > 0.75 * (-slope) {
            for _ in 0..40 {
                let candidate = dual(&n, &(mu + direction * (2.0 * alpha)), &current.residual, extended_weights);
                if candidate.log_z < trial.log_z {
                    alpha *= 2.0;
                    trial = candidate;
                    std::mem::swap(trial_weights, extended_weights);
                } else {
                    break;
                }
            }
        }
        mu += direction * alpha;
        current = trial;
        std::mem::swap(current_weights, trial_weights);
    }
    *multiplier = mu;

    // grad N_a = -N_a J^{-1}(x - x_a), in scaled variables -N_a H^{-1} Js^{-1} (y_a - r): the
    // `- r` (zero at exact convergence) keeps sum grad N_a = 0 and sum x_a (x) grad N_a = I
    // exact for the converged values whatever the residual left.
    let r = current.residual;
    let j_inv = SMatrix::<f64, D, D>::from_diagonal(&inv_h) * regularised_inverse(&current.hessian);
    for (((v, g), ya), &w) in values.iter_mut().zip(gradients.iter_mut()).zip(n.y).zip(current_weights.iter()) {
        *v = w * current.inv_z;
        *g = j_inv * (ya - r) * (-*v);
    }
    Ok(LmeReport { iterations, residual: current.residual.norm() })
}

/// Values, gradients and the Newton report of one evaluation.
pub type Evaluation<const D: usize> = (Vec<f64>, Vec<SVector<f64, D>>, LmeReport);

/// Convenience wrapper: cold start, freshly allocated outputs.
pub fn evaluate_cold<const D: usize>(
    x: &SVector<f64, D>,
    nodes: &[SVector<f64, D>],
    spacing: f64,
    settings: &LmeSettings,
) -> Result<Evaluation<D>, LmeError> {
    let spacing = SVector::<f64, D>::repeat(spacing);
    let mut values = vec![0.0; nodes.len()];
    let mut gradients = vec![SVector::zeros(); nodes.len()];
    let mut multiplier = SVector::zeros();
    let report = evaluate(
        x,
        nodes,
        &spacing,
        settings,
        &mut multiplier,
        &mut values,
        &mut gradients,
        &mut LmeScratch::default(),
    )?;
    Ok((values, gradients, report))
}

#[cfg(test)]
mod tests {
    use super::{exp_in_place, exp_portable};

    /// The portable exponential agrees with libm to a few ulps, and the vectorised slice
    /// version gives the same bits as the scalar one.
    #[test]
    fn portable_exp_matches_libm_and_is_the_same_in_every_lane() {
        let xs: Vec<f64> = (0..200_001).map(|i| -745.0 + 1454.0 * i as f64 / 200_000.0).collect();
        for &x in &xs {
            let (exact, ours) = (x.exp(), exp_portable(x));
            if x < -708.0 {
                assert_eq!(ours, 0.0);
            } else if x <= 709.0 {
                assert!(((ours - exact) / exact).abs() < 5e-16, "exp({x}) = {ours:e}, libm {exact:e}");
            }
        }
        assert_eq!(exp_portable(0.0), 1.0);
        assert!(exp_portable(f64::NAN).is_nan());
        assert_eq!(exp_portable(800.0), f64::INFINITY);
        let mut lanes = xs.clone();
        exp_in_place(&mut lanes);
        for (x, v) in xs.iter().zip(&lanes) {
            assert_eq!(v.to_bits(), exp_portable(*x).to_bits(), "exp({x})");
        }
    }
}
