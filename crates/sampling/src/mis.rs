//! Multiple importance sampling weights (Veach 1997, §9.2).

/// Power heuristic with β = 2 for one sample from each of two techniques.
#[inline]
pub fn power_heuristic(pdf_a: f32, pdf_b: f32) -> f32 {
    // Ratio form 1 / (1 + (b/a)²): no overflow or underflow of the squares.
    if !(pdf_a > 0.0) {
        return 0.0;
    }
    if pdf_a.is_infinite() {
        return 1.0;
    }
    let r = pdf_b / pdf_a;
    1.0 / (1.0 + r * r)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn weights_sum_to_one_and_survive_extremes() {
        for (a, b) in [
            (1.0, 1.0),
            (0.3, 7.0),
            (1e-30, 1e-30),
            (1e30, 1e-30),
            (0.0, 2.0),
        ] {
            let s = power_heuristic(a, b) + power_heuristic(b, a);
            assert!((s - 1.0).abs() < 1e-6, "{a} {b} {s}");
        }
        assert_eq!(power_heuristic(0.0, 0.0), 0.0);
    }
}
