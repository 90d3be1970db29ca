//! [`Number`]: how a message shows a number it echoes back. `f64`'s `Display` writes every digit
//! (a clearance of 1e300 becomes three hundred of them); a `Number` is written as `Display` writes
//! it from 1e-4 up to 1e9 in magnitude (and 0, NaN, infinities), in scientific notation outside.

use std::fmt;

/// A number in a message (see the module doc). Precision flags are passed on: `{:.3}` of
/// `Number(1e300)` is `1.000e300`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Number(pub f64);

impl fmt::Display for Number {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if !self.0.is_finite() || a == 0.0 || (1e-4..1e9).contains(&a) {
            fmt::Display::fmt(&self.0, f)
        } else {
            fmt::LowerExp::fmt(&self.0, f)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Number;

    #[test]
    fn numbers_of_ordinary_size_read_as_display_writes_them_and_others_in_scientific_notation() {
        for (v, text) in [
            (0.0, "0"),
            (-1.0, "-1"),
            (0.01, "0.01"),
            (6.283185307179586, "6.283185307179586"),
            (86400.5, "86400.5"),
            (1e300, "1e300"),
            (-2.5e-12, "-2.5e-12"),
            (f64::NAN, "NaN"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(Number(v).to_string(), text);
        }
        assert_eq!(format!("{:.3}", Number(1e300)), "1.000e300");
        assert_eq!(format!("{:.3}", Number(0.25)), "0.250");
        // Every finite value reads back exactly.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..10_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = f64::from_bits(state);
            if v.is_finite() {
                let text = Number(v).to_string();
                assert_eq!(text.parse::<f64>().unwrap(), v, "{text}");
                assert!(text.len() <= 24, "{text}");
            }
        }
    }
}
