//! Number formatting as COLMAP's text writers produce it: C++ streams with `precision(17)`,
//! i.e. `printf("%.17g")`.

/// Formats `v` as C's `%.17g`: 17 significant digits, trailing zeros removed, scientific
/// notation (`1.5e-05`) when the exponent is below -4 or at least 17.
pub fn format_g17(v: f64) -> String {
    if v.is_nan() {
        return if v.is_sign_negative() { "-nan" } else { "nan" }.to_string();
    }
    if v.is_infinite() {
        return if v < 0.0 { "-inf" } else { "inf" }.to_string();
    }
    if v == 0.0 {
        return if v.is_sign_negative() { "-0" } else { "0" }.to_string();
    }
    // Rust's `{:e}` is correctly rounded, like glibc's printf, so both give the same digits.
    let sci = format!("{:.16e}", v);
    let (mantissa, exponent) = match sci.split_once('e') {
        Some(parts) => parts,
        None => return sci,
    };
    let exponent: i32 = exponent.parse().unwrap_or(0);
    let negative = mantissa.starts_with('-');
    let digits: String = mantissa.chars().filter(|c| c.is_ascii_digit()).collect();
    let mut out = String::with_capacity(24);
    if negative {
        out.push('-');
    }
    if !(-4..17).contains(&exponent) {
        let mut m = String::with_capacity(18);
        m.push_str(&digits[..1]);
        let rest = digits[1..].trim_end_matches('0');
        if !rest.is_empty() {
            m.push('.');
            m.push_str(rest);
        }
        out.push_str(&m);
        out.push('e');
        out.push(if exponent < 0 { '-' } else { '+' });
        let e = exponent.unsigned_abs();
        if e < 10 {
            out.push('0');
        }
        out.push_str(&e.to_string());
        return out;
    }
    let (int_part, frac_part) = if exponent >= 0 {
        let split = (exponent as usize + 1).min(digits.len());
        (digits[..split].to_string(), digits[split..].to_string())
    } else {
        let zeros = "0".repeat((-exponent - 1) as usize);
        ("0".to_string(), format!("{zeros}{digits}"))
    };
    out.push_str(&int_part);
    let frac = frac_part.trim_end_matches('0');
    if !frac.is_empty() {
        out.push('.');
        out.push_str(frac);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::format_g17;

    #[test]
    fn matches_colmap_text_on_values_from_colmap_files() {
        // Numbers as COLMAP 3.8 wrote them: parsed and formatted again, they must come out
        // identical.
        for s in [
            "1486.5275404204451",
            "708",
            "-0.15614296843887768",
            "0.93295753524454117",
            "943.92333984375",
            "2.0599949359893799",
            "3309.6363636363635",
            "4.7695532556006812",
            "-0.0021090912736697717",
        ] {
            assert_eq!(format_g17(s.parse().unwrap()), s);
        }
    }

    #[test]
    fn matches_printf_g17_on_edge_cases() {
        // Expected strings are Python's '%.17g' of each value.
        let cases: [(f64, &str); 7] = [
            (1e-5, "1.0000000000000001e-05"),
            (0.0001, "0.0001"),
            (1e17, "1e+17"),
            (1e16, "10000000000000000"),
            (0.1, "0.10000000000000001"),
            (-0.0, "-0"),
            (1.5e300, "1.5000000000000001e+300"),
        ];
        for (v, s) in cases {
            assert_eq!(format_g17(v), s, "formatting {v:e}");
        }
    }

    #[test]
    fn formatted_values_parse_back_exactly() {
        let mut x = 1.234_567_890_123_456_7e-12_f64;
        for _ in 0..200 {
            let s = format_g17(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
            let s = format_g17(-x);
            assert_eq!(s.parse::<f64>().unwrap(), -x, "{s}");
            x *= 1.37;
        }
    }
}
