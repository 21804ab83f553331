//! Helpers for tests and benchmarks that read the shared scene data.
use std::path::PathBuf;

pub mod xml;

/// The shared data folder: `$COVTRACE_SHARED`, else `../shared` beside the repository.
/// None (and a message on stderr naming `why`) when it is absent, so tests can skip.
pub fn shared_dir(why: &str) -> Option<PathBuf> {
    let dir = match std::env::var_os("COVTRACE_SHARED") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"),
    };
    if dir.join("scenes").is_dir() {
        Some(dir)
    } else {
        eprintln!("SKIPPED ({}): shared data folder {} not found; set COVTRACE_SHARED", why, dir.display());
        None
    }
}

// ---- Statistics for render comparisons -------------------------------------------------------

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, 9 terms; about 15 significant digits).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1-x) = π / sin(πx).
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut s = C[0];
    for (i, c) in C.iter().enumerate().skip(1) {
        s += c / (x + i as f64);
    }
    let t = x + G + 0.5;
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// Continued fraction of the incomplete beta function (modified Lentz), valid for
/// x < (a + 1) / (a + b + 2).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut c = 1.0;
    let mut d = 1.0 - (a + b) * x / (a + 1.0);
    d = 1.0 / if d.abs() < TINY { TINY } else { d };
    let mut f = d;
    for m in 1..10_000 {
        let m = m as f64;
        // Even step: d_{2m} = m (b - m) x / ((a + 2m - 1)(a + 2m)).
        let num = m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m));
        for num in [num, -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0))] {
            d = 1.0 + num * d;
            d = 1.0 / if d.abs() < TINY { TINY } else { d };
            c = 1.0 + num / c;
            if c.abs() < TINY {
                c = TINY;
            }
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    f
}

/// Regularised incomplete beta function I_x(a, b), a, b > 0, 0 <= x <= 1.
pub fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_cf(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_cf(b, a, 1.0 - x) / b
    }
}

/// Regularised upper incomplete gamma function Q(a, x) = Γ(a, x) / Γ(a).
pub fn upper_incomplete_gamma(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let ln_front = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        // Series for the lower function P(a, x) = e^-x x^a / Γ(a+1) Σ x^n / ((a+1)...(a+n)).
        let (mut term, mut sum, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        1.0 - sum * ln_front.exp()
    } else {
        // Continued fraction (modified Lentz) for Q(a, x).
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            d = 1.0 / if d.abs() < TINY { TINY } else { d };
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            let del = c * d;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        ln_front.exp() * h
    }
}

/// Two-sided tail probability P(|Z| >= |z|) of a standard normal variable.
pub fn normal_two_sided_p(z: f64) -> f64 {
    // erfc(|z| / √2) = Q(1/2, z² / 2).
    upper_incomplete_gamma(0.5, 0.5 * z * z)
}

/// Two-sided tail probability P(|T| >= |t|) of Student's t distribution with `dof` degrees of
/// freedom (any real dof > 0; the normal limit beyond 1e7).
pub fn student_t_two_sided_p(t: f64, dof: f64) -> f64 {
    if !t.is_finite() {
        return if t.is_nan() { f64::NAN } else { 0.0 };
    }
    if dof > 1e7 {
        return normal_two_sided_p(t);
    }
    incomplete_beta(0.5 * dof, 0.5, dof / (dof + t * t))
}

/// One mean with the variance of that mean and the degrees of freedom of the variance estimate.
#[derive(Clone, Copy, Debug)]
pub struct MeanEstimate {
    pub mean: f64,
    pub var_of_mean: f64,
    pub dof: f64,
}

/// Welch's unequal-variance t-test of H0 "same expectation": the two-sided p-value, with the
/// Welch–Satterthwaite degrees of freedom. `min_var` floors the variance of the difference
/// (two deterministic, equal-but-for-rounding values would otherwise be infinitely significant).
pub fn welch_p_value(a: MeanEstimate, b: MeanEstimate, min_var: f64) -> f64 {
    let v = a.var_of_mean + b.var_of_mean;
    let diff = a.mean - b.mean;
    if v <= min_var {
        return student_t_two_sided_p(diff / min_var.sqrt(), f64::INFINITY);
    }
    let dof = v * v / (a.var_of_mean * a.var_of_mean / a.dof + b.var_of_mean * b.var_of_mean / b.dof);
    student_t_two_sided_p(diff / v.sqrt(), dof)
}

/// Šidák's per-test significance level that keeps the family-wise level `alpha` over `tests`
/// independent tests: 1 - (1 - alpha)^(1/tests).
pub fn sidak_level(alpha: f64, tests: usize) -> f64 {
    // -expm1(ln(1 - alpha) / n), accurate when the result is tiny.
    -((1.0 - alpha).ln() / tests.max(1) as f64).exp_m1()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn ln_gamma_matches_factorials_and_sqrt_pi() {
        let mut f = 1.0f64;
        for n in 1..30 {
            assert!(close(ln_gamma(n as f64), f.ln(), 1e-13) || (f.ln().abs() < 1e-12 && ln_gamma(n as f64).abs() < 1e-12));
            f *= n as f64;
        }
        assert!(close(ln_gamma(0.5), std::f64::consts::PI.sqrt().ln(), 1e-13));
        assert!(close(ln_gamma(0.25), 3.625_609_908_221_908_f64.ln(), 1e-13));
    }

    #[test]
    fn student_t_matches_closed_forms() {
        // dof 1 (Cauchy): p = 1 - 2 atan(t) / π; dof 2: p = 1 - t / sqrt(2 + t²).
        for &t in &[0.0, 0.1, 0.5, 1.0, 2.0, 5.0, 30.0, 1e3] {
            let p1 = 1.0 - 2.0 * f64::atan(t) / std::f64::consts::PI;
            let p2 = 1.0 - t / (2.0 + t * t).sqrt();
            assert!(close(student_t_two_sided_p(t, 1.0), p1, 1e-10), "t={} dof 1", t);
            assert!(close(student_t_two_sided_p(-t, 2.0), p2, 1e-10), "t={} dof 2", t);
        }
        // Table values (two-sided): t_{0.975, 10} = 2.228139, t_{0.995, 30} = 2.749996.
        assert!(close(student_t_two_sided_p(2.228_139, 10.0), 0.05, 1e-5));
        assert!(close(student_t_two_sided_p(2.749_996, 30.0), 0.01, 1e-5));
    }

    #[test]
    fn normal_tails_match_tables() {
        assert!(close(normal_two_sided_p(1.959_963_985), 0.05, 1e-8));
        assert!(close(normal_two_sided_p(3.290_526_731), 1e-3, 1e-8));
        assert!(close(normal_two_sided_p(5.326_723_886), 1e-7, 1e-7));
        assert!(close(normal_two_sided_p(0.0), 1.0, 1e-14));
        // Student's t tends to the normal, with the first-order excess 2 φ(z) (z³ + z) / (4 dof).
        let (z, dof) = (3.0f64, 1e6);
        let phi = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let excess = student_t_two_sided_p(z, dof) - normal_two_sided_p(z);
        assert!(close(excess, 2.0 * phi * (z * z * z + z) / (4.0 * dof), 1e-2), "excess {}", excess);
    }

    #[test]
    fn sidak_level_is_the_inverse_of_the_family_wise_rate() {
        let a = sidak_level(0.01, 10_000);
        assert!(close(1.0 - (1.0 - a).powi(10_000), 0.01, 1e-9));
        assert!(close(sidak_level(0.05, 1), 0.05, 1e-12));
    }

    #[test]
    fn welch_rejects_a_shift_and_accepts_equal_means() {
        let a = MeanEstimate { mean: 1.0, var_of_mean: 0.01, dof: 15.0 };
        let same = MeanEstimate { mean: 1.0, var_of_mean: 0.0001, dof: 1e5 };
        assert!(close(welch_p_value(a, same, 0.0), 1.0, 1e-12));
        // A difference of 0.5 with standard error sqrt(0.0101) ≈ 0.1005: t ≈ 4.975, dof ≈ 15.3.
        let shifted = MeanEstimate { mean: 1.5, ..same };
        let p = welch_p_value(a, shifted, 0.0);
        let v: f64 = 0.0101;
        let dof = v * v / (1e-4 / 15.0 + 1e-8 / 1e5);
        assert!(close(p, student_t_two_sided_p(0.5 / v.sqrt(), dof), 1e-12) && p < 1e-3 && p > 1e-5);
    }
}
