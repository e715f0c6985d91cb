//! The campaign's statistics (paper Section V): means with standard errors, chi-squared and
//! McNemar tests on solved fractions, paired t and F tests on energies, linear regressions.
//!
//! The test statistics are computed here; their p-values come from `statrs` distributions.
//! Every function returns `None` when its input cannot define the statistic (too few samples,
//! zero variance, an empty table), so that a report prints "n/a" instead of NaN.

use statrs::distribution::{ChiSquared, ContinuousCDF, FisherSnedecor, StudentsT};

/// Sample size, mean and standard error of the mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanSe {
    /// Number of samples.
    pub n: usize,
    /// Sample mean.
    pub mean: f64,
    /// Standard error `s / sqrt(n)`; `None` below two samples.
    pub standard_error: Option<f64>,
}

/// Mean and standard error of `values`; `None` when empty.
pub fn mean_se(values: &[f64]) -> Option<MeanSe> {
    let mean = mean(values)?;
    let standard_error = sample_variance(values).map(|v| (v / values.len() as f64).sqrt());
    Some(MeanSe {
        n: values.len(),
        mean,
        standard_error,
    })
}

/// Arithmetic mean; `None` when empty.
pub fn mean(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    Some(values.iter().sum::<f64>() / values.len() as f64)
}

/// Unbiased sample variance (divisor `n - 1`); `None` below two samples.
pub fn sample_variance(values: &[f64]) -> Option<f64> {
    if values.len() < 2 {
        return None;
    }
    let m = mean(values)?;
    Some(values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (values.len() - 1) as f64)
}

/// Median; `None` when empty.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut sorted: Vec<f64> = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => sorted.get(n / 2).copied(),
        _ => Some((sorted.get(n / 2 - 1)? + sorted.get(n / 2)?) / 2.0),
    }
}

/// A test statistic with its degrees of freedom and p-value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestResult {
    /// Value of the statistic.
    pub statistic: f64,
    /// Degrees of freedom (the first one for F).
    pub dof: f64,
    /// p-value (two-sided where the test has two sides).
    pub p_value: f64,
}

fn chi_squared_sf(statistic: f64, dof: f64) -> Option<f64> {
    Some(ChiSquared::new(dof).ok()?.sf(statistic))
}

/// Pearson chi-squared test of independence on the 2x2 table `[[a, b], [c, d]]` (rows: groups,
/// columns: solved / not solved), without continuity correction: with the paper's counts
/// (282 of 400 vs 199 of 400) it gives the paper's p ~ 2e-9. `None` if a margin is zero.
pub fn chi_squared_2x2(table: [[u64; 2]; 2]) -> Option<TestResult> {
    let [[a, b], [c, d]] = table.map(|row| row.map(|x| x as f64));
    let n = a + b + c + d;
    let margins = [a + b, c + d, a + c, b + d];
    if margins.contains(&0.0) {
        return None;
    }
    let statistic = n * (a * d - b * c).powi(2) / margins.iter().product::<f64>();
    Some(TestResult {
        statistic,
        dof: 1.0,
        p_value: chi_squared_sf(statistic, 1.0)?,
    })
}

/// McNemar test with Edwards' continuity correction on the discordant pairs: `only_first`
/// problems solved by the first vehicle alone, `only_second` by the second alone.
/// `None` without discordant pairs.
pub fn mcnemar(only_first: u64, only_second: u64) -> Option<TestResult> {
    let (b, c) = (only_first as f64, only_second as f64);
    if b + c == 0.0 {
        return None;
    }
    let statistic = ((b - c).abs() - 1.0).max(0.0).powi(2) / (b + c);
    Some(TestResult {
        statistic,
        dof: 1.0,
        p_value: chi_squared_sf(statistic, 1.0)?,
    })
}

/// Two-sided p-value of Student's t with `dof` degrees of freedom.
pub fn students_t_two_sided(t: f64, dof: f64) -> Option<f64> {
    let dist = StudentsT::new(0.0, 1.0, dof).ok()?;
    Some((2.0 * dist.sf(t.abs())).min(1.0))
}

/// Paired t-test of `first - second` against zero, two-sided. `None` for unequal lengths,
/// fewer than two pairs or identical pairs.
pub fn paired_t(first: &[f64], second: &[f64]) -> Option<TestResult> {
    if first.len() != second.len() {
        return None;
    }
    let differences: Vec<f64> = first.iter().zip(second).map(|(a, b)| a - b).collect();
    let summary = mean_se(&differences)?;
    let se = summary.standard_error.filter(|&se| se > 0.0)?;
    let statistic = summary.mean / se;
    let dof = (differences.len() - 1) as f64;
    Some(TestResult {
        statistic,
        dof,
        p_value: students_t_two_sided(statistic, dof)?,
    })
}

/// F-test for equal variances, `var(first) / var(second)`, two-sided. `None` below two samples
/// per group or with a zero variance.
pub fn f_test(first: &[f64], second: &[f64]) -> Option<TestResult> {
    let v1 = sample_variance(first)?;
    let v2 = sample_variance(second).filter(|&v| v > 0.0)?;
    let statistic = v1 / v2;
    let (d1, d2) = ((first.len() - 1) as f64, (second.len() - 1) as f64);
    let dist = FisherSnedecor::new(d1, d2).ok()?;
    let p_value = (2.0 * dist.cdf(statistic).min(dist.sf(statistic))).min(1.0);
    Some(TestResult {
        statistic,
        dof: d1,
        p_value,
    })
}

/// Least-squares line `y = intercept + slope x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Regression {
    /// Number of points.
    pub n: usize,
    /// Slope.
    pub slope: f64,
    /// Intercept.
    pub intercept: f64,
    /// Coefficient of determination; `None` when `y` is constant.
    pub r_squared: Option<f64>,
    /// Two-sided p-value of the slope (t with `n - 2` dof); `None` below three points or for
    /// an exact fit.
    pub slope_p_value: Option<f64>,
}

/// Ordinary least squares of `y` on `x`. `None` below two points, for unequal lengths or
/// when `x` is constant.
pub fn linear_regression(x: &[f64], y: &[f64]) -> Option<Regression> {
    if x.len() != y.len() || x.len() < 2 {
        return None;
    }
    let (mx, my) = (mean(x)?, mean(y)?);
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let syy: f64 = y.iter().map(|v| (v - my).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let residual: f64 = x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - intercept - slope * a).powi(2))
        .sum();
    let r_squared = (syy > 0.0).then(|| 1.0 - residual / syy);
    let dof = x.len() as f64 - 2.0;
    let slope_p_value = if dof >= 1.0 && residual > 0.0 {
        let se = (residual / dof / sxx).sqrt();
        students_t_two_sided(slope / se, dof)
    } else {
        None
    };
    Some(Regression {
        n: x.len(),
        slope,
        intercept,
        r_squared,
        slope_p_value,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_se_of_known_values() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, sample variance 32/7.
        let s = mean_se(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!(s.n, 8);
        assert!((s.mean - 5.0).abs() < 1e-12);
        let se = s.standard_error.unwrap();
        assert!((se - (32.0_f64 / 7.0 / 8.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_se(&[]), None);
        assert_eq!(mean_se(&[3.0]).unwrap().standard_error, None);
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn degenerate_inputs_give_none() {
        assert_eq!(chi_squared_2x2([[0, 0], [3, 4]]), None);
        assert_eq!(mcnemar(0, 0), None);
        assert_eq!(paired_t(&[1.0, 2.0], &[0.0, 1.0]), None, "zero variance");
        assert_eq!(paired_t(&[1.0], &[0.0]), None);
        assert_eq!(f_test(&[1.0, 2.0], &[3.0, 3.0]), None);
        assert_eq!(linear_regression(&[1.0, 1.0], &[2.0, 3.0]), None);
    }

    #[test]
    fn exact_line_has_unit_r_squared_and_no_p_value() {
        let x = [0.0, 1.0, 2.0, 3.0];
        let y: Vec<f64> = x.iter().map(|v| 1.0 + 2.0 * v).collect();
        let r = linear_regression(&x, &y).unwrap();
        assert!((r.slope - 2.0).abs() < 1e-12 && (r.intercept - 1.0).abs() < 1e-12);
        assert_eq!(r.r_squared, Some(1.0));
        assert_eq!(r.slope_p_value, None);
    }
}
