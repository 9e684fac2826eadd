//! The fits of a campaign (METHOD.md section 7): the convergence of the residual velocity with
//! resolution and the Recht-Ipson curve of residual against impact velocity.

use anyhow::{bail, Result};

/// Least-squares fit of `v_r - v_inf = C N^alpha` (METHOD 7): for each `alpha` the best
/// `(v_inf, C)` is linear least squares; `alpha` is found by golden-section search on the
/// residual over `[-4, -0.05]` after a coarse scan. Returns `(v_inf, C, alpha, rms residual)`.
pub fn fit_convergence(data: &[(f64, f64)]) -> Result<(f64, f64, f64, f64)> {
    if data.len() < 3 {
        bail!("a convergence fit needs at least three levels, got {}", data.len());
    }
    let solve = |alpha: f64| -> (f64, f64, f64) {
        // v = v_inf + C x, x = N^alpha.
        let n = data.len() as f64;
        let (sx, sv, sxx, sxv) = data.iter().fold((0.0, 0.0, 0.0, 0.0), |(sx, sv, sxx, sxv), (nn, v)| {
            let x = nn.powf(alpha);
            (sx + x, sv + v, sxx + x * x, sxv + x * v)
        });
        let det = n * sxx - sx * sx;
        let c = if det.abs() > 0.0 { (n * sxv - sx * sv) / det } else { 0.0 };
        let v_inf = (sv - c * sx) / n;
        let r2: f64 = data.iter().map(|(nn, v)| (v - v_inf - c * nn.powf(alpha)).powi(2)).sum();
        (v_inf, c, r2)
    };
    let (lo, hi) = (-4.0f64, -0.05f64);
    let scan = 400;
    let mut best = (lo, f64::INFINITY);
    for i in 0..=scan {
        let a = lo + (hi - lo) * i as f64 / scan as f64;
        let r = solve(a).2;
        if r < best.1 {
            best = (a, r);
        }
    }
    let step = (hi - lo) / scan as f64;
    let (mut a, mut b) = ((best.0 - step).max(lo), (best.0 + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..100 {
        let (c, d) = (b - g * (b - a), a + g * (b - a));
        if solve(c).2 < solve(d).2 {
            b = d;
        } else {
            a = c;
        }
    }
    let alpha = 0.5 * (a + b);
    let (v_inf, c, r2) = solve(alpha);
    Ok((v_inf, c, alpha, (r2 / data.len() as f64).sqrt()))
}

/// The Recht-Ipson curve `v_r = a (v_i^p - v_bl^p)^(1/p)` above `v_bl`, 0 below.
pub fn recht_ipson(v_i: f64, a: f64, p: f64, v_bl: f64) -> f64 {
    if v_i <= v_bl {
        0.0
    } else {
        a * (v_i.powf(p) - v_bl.powf(p)).powf(1.0 / p)
    }
}

/// Least-squares fit of `a`, `p`, `v_bl` to `(v_i, v_r)` (every run, stopped ones with
/// `v_r = 0`): `a` in closed form for each `(p, v_bl)`, a scan over `p in [1, 6]` and `v_bl`
/// between 0 and the slowest perforating speed, refined by a finer scan about the best.
/// Returns `(a, p, v_bl, rms residual)`.
pub fn fit_recht_ipson(data: &[(f64, f64)]) -> Result<(f64, f64, f64, f64)> {
    if let Some((v, r)) = data.iter().find(|(v, r)| !(v.is_finite() && r.is_finite() && *v > 0.0 && *r >= 0.0)) {
        bail!("a run has impact speed {v} and residual velocity {r}: both must be finite, the speed positive");
    }
    let distinct = |speeds: &mut Vec<f64>| {
        speeds.sort_by(f64::total_cmp);
        speeds.dedup();
        speeds.len()
    };
    let mut perforating: Vec<f64> = data.iter().filter(|(_, r)| *r > 0.0).map(|(v, _)| *v).collect();
    if distinct(&mut perforating) < 2 {
        bail!("a Recht-Ipson fit needs perforating runs at two speeds at least, got {}", perforating.len());
    }
    let mut speeds: Vec<f64> = data.iter().map(|(v, _)| *v).collect();
    if distinct(&mut speeds) < 3 {
        bail!("a Recht-Ipson fit (three parameters) needs runs at three speeds at least, got {}", speeds.len());
    }
    let slowest = perforating.iter().copied().fold(f64::INFINITY, f64::min);
    let solve = |p: f64, v_bl: f64| -> (f64, f64) {
        let (sgg, sgv) = data.iter().fold((0.0, 0.0), |(sgg, sgv), (v, r)| {
            let g = recht_ipson(*v, 1.0, p, v_bl);
            (sgg + g * g, sgv + g * r)
        });
        let a = if sgg > 0.0 { sgv / sgg } else { 0.0 };
        let r2 = data.iter().map(|(v, r)| (r - recht_ipson(*v, a, p, v_bl)).powi(2)).sum();
        (a, r2)
    };
    let mut best = (1.0, 0.0, f64::INFINITY);
    let (mut p_lo, mut p_hi, mut v_lo, mut v_hi) = (1.0, 6.0, 0.0, slowest * (1.0 - 1e-9));
    for _ in 0..4 {
        for i in 0..=100 {
            let p = p_lo + (p_hi - p_lo) * i as f64 / 100.0;
            for j in 0..=100 {
                let v_bl = v_lo + (v_hi - v_lo) * j as f64 / 100.0;
                let r2 = solve(p, v_bl).1;
                if r2 < best.2 {
                    best = (p, v_bl, r2);
                }
            }
        }
        let (dp, dv) = ((p_hi - p_lo) / 50.0, (v_hi - v_lo) / 50.0);
        p_lo = (best.0 - dp).max(1.0);
        p_hi = (best.0 + dp).min(6.0);
        v_lo = (best.1 - dv).max(0.0);
        v_hi = (best.1 + dv).min(slowest * (1.0 - 1e-9));
    }
    let (p, v_bl, r2) = best;
    let a = solve(p, v_bl).0;
    Ok((a, p, v_bl, (r2 / data.len() as f64).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn convergence_fit_recovers_a_power_law() {
        let data: Vec<(f64, f64)> =
            [1e3f64, 8e3, 6.4e4, 5.1e5].iter().map(|n| (*n, 250.0 + 900.0 * n.powf(-0.4))).collect();
        let (v_inf, c, alpha, rms) = fit_convergence(&data).unwrap();
        assert!((v_inf - 250.0).abs() < 1e-3, "v_inf {v_inf}");
        assert!((alpha + 0.4).abs() < 1e-4, "alpha {alpha}");
        assert!((c - 900.0).abs() < 0.5, "C {c}");
        assert!(rms < 1e-3);
    }

    #[test]
    fn recht_ipson_fit_recovers_its_parameters() {
        let (a, p, v_bl) = (0.8, 2.0, 180.0);
        let data: Vec<(f64, f64)> = [120.0, 150.0, 200.0, 250.0, 300.0, 350.0, 400.0]
            .iter()
            .map(|v| (*v, recht_ipson(*v, a, p, v_bl)))
            .collect();
        let (fa, fp, fv, rms) = fit_recht_ipson(&data).unwrap();
        assert!((fa - a).abs() < 1e-2 && (fp - p).abs() < 0.05 && (fv - v_bl).abs() < 1.0, "{fa} {fp} {fv}");
        assert!(rms < 0.5, "rms {rms}");
    }
}
