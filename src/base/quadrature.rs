//! Gauss–Legendre quadrature: the k nodes xᵢ and weights wᵢ on [−1, 1] with ∫ f ≈ Σ wᵢ f(xᵢ), exact for
//! polynomials of degree ≤ 2k − 1 (Abramowitz & Stegun 1964, 25.4.29). The nodes are the roots of the
//! Legendre polynomial Pₖ, found by Newton's method from Tricomi's first guesses
//! xᵢ ≈ cos(π (i + 3/4) / (k + 1/2)), with Pₖ by the three-term recurrence
//! n Pₙ = (2n − 1) x Pₙ₋₁ − (n − 1) Pₙ₋₂ and its derivative Pₖ' = k (x Pₖ − Pₖ₋₁) / (x² − 1); the weights
//! are wᵢ = 2 / ((1 − xᵢ²) Pₖ'(xᵢ)²).

use std::f64::consts::PI;

/// The `k` Gauss–Legendre nodes and weights on [−1, 1] (see the module doc).
pub fn gauss_legendre(k: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut nodes, mut weights) = (Vec::with_capacity(k), Vec::with_capacity(k));
    for i in 0..k {
        let mut z = (PI * (i as f64 + 0.75) / (k as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for n in 2..=k {
                let p2 = ((2 * n - 1) as f64 * z * p1 - (n - 1) as f64 * p0) / n as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = k as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        nodes.push(z);
        weights.push(2.0 / ((1.0 - z * z) * dp * dp));
    }
    (nodes, weights)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_integrates_polynomials_up_to_degree_2k_minus_1_exactly() {
        for k in [1, 2, 5, 16, 80] {
            let (x, w) = gauss_legendre(k);
            for degree in 0..2 * k {
                let sum: f64 = x
                    .iter()
                    .zip(&w)
                    .map(|(x, w)| w * x.powi(degree as i32))
                    .sum();
                // ∫₋₁¹ xⁿ dx = 2/(n + 1) for even n, 0 for odd n.
                let exact = if degree % 2 == 0 {
                    2.0 / (degree as f64 + 1.0)
                } else {
                    0.0
                };
                assert!((sum - exact).abs() < 1e-12, "k {k}, degree {degree}: {sum}");
            }
        }
    }
}
