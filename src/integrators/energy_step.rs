//! Energy-conserving variable time steps (METHOD.md section 4, Kane, Marsden, Ortiz & West):
//! the step size `h_k` is an unknown fixed by the discrete energy equation
//! `E_k(h_k) = E_{k-1}`, `E_k = |x_{k+1} - x_k|^2_M / (2 h_k^2) + U_q`.
//!
//! For the midpoint rule the root is well posed: on a linear system `E_k(h)` is
//! `cos^2(omega h / 2)` times the mode's energy, monotone in `h`, and `h_k = h_{k-1}` solves
//! it exactly; nonlinearity moves the root a little. For the trapezoidal rule (the explicit
//! scheme) `E_k(h) - H_k` is `c_k h^2 + ...` with `c_k` changing sign with the phase of the
//! motion (kinetic against potential energy), so near those phases the equation has no root
//! in the admissible range: the largest admissible step is then taken and the defect
//! recorded, as METHOD.md prescribes.

/// Relative accuracy of the energy root (per step, relative to the energy scale).
pub const ENERGY_TOLERANCE: f64 = 1e-11;
/// The energy-conserving step stays within `[ENERGY_STEP_FLOOR h_cfl, ENERGY_STEP_CEILING
/// h_cfl]`, `h_cfl` the step of the `cfl` rule: below it a step could collapse (the
/// trapezoidal energy equation has roots that shrink towards zero near its phase changes);
/// above `h_cfl` because the root of a step that must conserve the energy of a slightly
/// longer previous step lies just beyond it (explicit steps also stay below the stable step,
/// `h_cfl / cfl`) **(ours)**.
pub const ENERGY_STEP_FLOOR: f64 = 0.25;
pub const ENERGY_STEP_CEILING: f64 = 1.25;
/// Secant iterations from the previous step before the admissible range is scanned.
const SECANT_ITERATIONS: usize = 8;
/// Samples of the admissible range when the secant does not find a root.
const SCAN_SAMPLES: usize = 9;
/// Regula-falsi (Illinois) iterations in a bracket.
const BRACKET_ITERATIONS: usize = 60;

/// The step the energy equation chose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyStep {
    pub h: f64,
    /// `E_k(h) - E_{k-1}` at the chosen step (within the tolerance when a root was found).
    pub defect: f64,
    pub root_found: bool,
    /// Evaluations of the step (kernels) spent.
    pub evaluations: usize,
}

/// Solve `defect(h) = 0` for `h` in `range`, starting from `start` (the previous step). The
/// closure runs the step kernel at `h` and returns the energy defect and the kernel; the
/// kernel of the chosen step is returned with it. Among several roots the one found from
/// `start` (secant) or, failing that, the bracketed root nearest `start` is taken; without a
/// root, the largest admissible step `range.1`.
pub fn solve<K, E>(
    start: f64,
    range: (f64, f64),
    tolerance: f64,
    mut defect_at: impl FnMut(f64) -> Result<(f64, K), E>,
) -> Result<(EnergyStep, K), E> {
    let (lo, hi) = range;
    // Every evaluation (h, defect): the scan looks for sign changes among them.
    let mut samples: Vec<(f64, f64)> = Vec::new();
    let mut eval = |h: f64, samples: &mut Vec<(f64, f64)>| -> Result<(f64, K), E> {
        let (g, kernel) = defect_at(h)?;
        samples.push((h, g));
        Ok((g, kernel))
    };
    let done =
        |h: f64, defect: f64, root_found: bool, evaluations: usize| EnergyStep { h, defect, root_found, evaluations };

    // Secant from the previous step: one or two evaluations in the common case.
    // Not `clamp`: it panics on a NaN or inverted range, and a non-finite step is reported by
    // the kernel it is given to.
    let h0 = start.max(lo).min(hi);
    let (g0, k0) = eval(h0, &mut samples)?;
    if g0.abs() <= tolerance {
        return Ok((done(h0, g0, true, samples.len()), k0));
    }
    drop(k0);
    let h1 = if h0 * (1.0 - 1e-3) >= lo { h0 * (1.0 - 1e-3) } else { (h0 * (1.0 + 1e-3)).min(hi) };
    let (g1, k1) = eval(h1, &mut samples)?;
    let (mut a, mut b) = ((h0, g0), (h1, g1));
    let mut last = Some((h1, k1));
    for _ in 0..SECANT_ITERATIONS {
        if b.1.abs() <= tolerance {
            let (_, k) = last.take().expect("kernel of the last evaluation");
            return Ok((done(b.0, b.1, true, samples.len()), k));
        }
        if a.1 * b.1 < 0.0 || b.1 == a.1 {
            break;
        }
        let h = b.0 - b.1 * (b.0 - a.0) / (b.1 - a.1);
        if !(h.is_finite() && h >= lo && h <= hi) {
            break;
        }
        let (g, k) = eval(h, &mut samples)?;
        last = Some((h, k));
        (a, b) = (b, (h, g));
    }
    if b.1.abs() <= tolerance {
        let (_, k) = last.take().expect("kernel of the last evaluation");
        return Ok((done(b.0, b.1, true, samples.len()), k));
    }
    drop(last);

    // Scan the admissible range for sign changes; take the bracket nearest the start.
    let bracket = |samples: &[(f64, f64)]| {
        let mut sorted = samples.to_vec();
        sorted.sort_by(|x, y| x.0.total_cmp(&y.0));
        sorted
            .windows(2)
            .filter(|w| w[0].1 * w[1].1 < 0.0)
            .map(|w| (w[0], w[1]))
            .min_by(|x, y| (0.5 * (x.0 .0 + x.1 .0) - h0).abs().total_cmp(&(0.5 * (y.0 .0 + y.1 .0) - h0).abs()))
    };
    let mut at_hi = None;
    if bracket(&samples).is_none() {
        for j in 0..SCAN_SAMPLES {
            let h = lo + (hi - lo) * j as f64 / (SCAN_SAMPLES - 1) as f64;
            at_hi = Some(eval(h, &mut samples)?);
        }
    }
    let Some((mut left, mut right)) = bracket(&samples) else {
        // No root: the largest admissible step (the scan's last sample), and its defect.
        let (g, k) = match at_hi {
            Some(last) => last,
            None => eval(hi, &mut samples)?,
        };
        return Ok((done(hi, g, false, samples.len()), k));
    };

    // Illinois regula falsi in the bracket.
    let mut side = 0i8;
    let mut best: Option<(f64, f64, K)> = None;
    for _ in 0..BRACKET_ITERATIONS {
        let h = (left.0 * right.1 - right.0 * left.1) / (right.1 - left.1);
        let h = if h > left.0 && h < right.0 { h } else { 0.5 * (left.0 + right.0) };
        let (g, k) = eval(h, &mut samples)?;
        if g.abs() <= tolerance {
            return Ok((done(h, g, true, samples.len()), k));
        }
        if best.as_ref().is_none_or(|b| g.abs() < b.1.abs()) {
            best = Some((h, g, k));
        }
        if g * left.1 < 0.0 {
            right = (h, g);
            if side == -1 {
                left.1 *= 0.5;
            }
            side = -1;
        } else {
            left = (h, g);
            if side == 1 {
                right.1 *= 0.5;
            }
            side = 1;
        }
        if right.0 - left.0 <= 1e-14 * right.0 {
            break;
        }
    }
    // The defect jumps across the bracket (the kernel is not continuous in h there).
    let (h, g, k) = best.expect("at least one bracket iteration");
    Ok((done(h, g, false, samples.len()), k))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(start: f64, range: (f64, f64), f: impl Fn(f64) -> f64) -> EnergyStep {
        solve::<(), ()>(start, range, 1e-13, |h| Ok((f(h), ()))).unwrap().0
    }

    #[test]
    fn finds_the_root_nearest_the_previous_step() {
        // Roots at 0.3, 0.6 and 0.9: from 0.55 the secant finds 0.6.
        let f = |h: f64| (h - 0.3) * (h - 0.6) * (h - 0.9);
        let s = run(0.55, (0.25, 1.0), f);
        assert!(s.root_found && (s.h - 0.6).abs() < 1e-10, "{s:?}");
        assert!(s.evaluations <= 8, "{s:?}");
        // A root the secant cannot reach from the start (flat there) is bracketed by the scan.
        let g = |h: f64| if h < 0.7 { 0.1 } else { 0.1 - 2.0 * (h - 0.7) };
        let s = run(0.3, (0.25, 1.0), g);
        assert!(s.root_found && (s.h - 0.75).abs() < 1e-10, "{s:?}");
    }

    #[test]
    fn without_a_root_takes_the_largest_admissible_step_and_reports_the_defect() {
        let s = run(0.5, (0.25, 1.0), |h| 1.0 + h * h);
        assert!(!s.root_found);
        assert_eq!(s.h, 1.0);
        assert!((s.defect - 2.0).abs() < 1e-15);
    }
}
