//! Numbers, angles and lists as the messages print them.

use std::f64::consts::PI;
use std::fmt::Display;

/// The longest list a message gives in full.
const LISTED: usize = 6;
/// How many items of a longer list a message shows.
const SHOWN: usize = 3;

/// `items` joined by `sep`, as a message lists ids, components or a cycle: in full up to
/// [`LISTED`] items; a longer list (they grow with the team: a 3,150-agent file once printed a
/// 20 KB warning) shows the first [`SHOWN`] and says how many more: `1, 2, 3 and 97 more`.
pub(super) fn capped<T: Display>(items: &[T], sep: &str) -> String {
    let shown = if items.len() > LISTED {
        SHOWN
    } else {
        items.len()
    };
    let mut out = items[..shown]
        .iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(sep);
    if shown < items.len() {
        out.push_str(&format!(" and {} more", items.len() - shown));
    }
    out
}

/// Obstacle `z` (an index into the file's `obstacles`) in a message: `obstacle 1 (obstacles[0])`.
/// Messages count obstacles from 1, as agents and the paper's O_1..O_Z do, and give the file
/// path too.
pub(super) fn obstacle(z: usize) -> String {
    format!("obstacle {} (obstacles[{z}])", z + 1)
}

/// A number for a message: up to 6 decimals, trailing zeros trimmed; exponent form for very
/// small or large magnitudes.
pub(super) fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".to_string();
    }
    if v.abs() < 1e-4 || v.abs() >= 1e9 {
        return format!("{v:e}");
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

pub(super) fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", ")
    )
}

/// An angle for a message: `0.785398 rad (pi/4)`, or `0.3 rad` when it is no simple multiple
/// of pi.
pub(super) fn angle(v: f64) -> String {
    match pi_multiple(v) {
        Some(p) => format!("{} rad ({p})", num(v)),
        None => format!("{} rad", num(v)),
    }
}

/// `v` as `m pi / n` with n <= 48 when it is one (within 1e-9): `pi/4`, `-5pi/24`, `2pi`.
pub(super) fn pi_multiple(v: f64) -> Option<String> {
    if !v.is_finite() || v == 0.0 || v.abs() > 1e3 {
        return None;
    }
    for n in 1..=48i64 {
        let m = v * n as f64 / PI;
        let mr = m.round();
        if (m - mr).abs() < 1e-9 && mr != 0.0 {
            let m = mr as i64;
            let sign = if m < 0 { "-" } else { "" };
            let coef = if m.abs() == 1 {
                String::new()
            } else {
                m.abs().to_string()
            };
            let div = if n == 1 {
                String::new()
            } else {
                format!("/{n}")
            };
            return Some(format!("{sign}{coef}pi{div}"));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_pi_multiples() {
        assert_eq!(num(0.5), "0.5");
        assert_eq!(num(5.0), "5");
        assert_eq!(num(-0.25), "-0.25");
        assert_eq!(num(PI / 4.0), "0.785398");
        assert_eq!(num(1e-12), "1e-12");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(pi_multiple(PI / 4.0).as_deref(), Some("pi/4"));
        assert_eq!(pi_multiple(-5.0 * PI / 24.0).as_deref(), Some("-5pi/24"));
        assert_eq!(pi_multiple(2.0 * PI).as_deref(), Some("2pi"));
        assert_eq!(pi_multiple(-PI).as_deref(), Some("-pi"));
        assert_eq!(pi_multiple(0.3), None);
        assert_eq!(pi_multiple(0.0), None);
        assert_eq!(angle(PI / 4.0), "0.785398 rad (pi/4)");
        // The printed paper's roll residual, summed as floating point.
        let r = -PI / 12.0 + 5.0 * PI / 24.0 + PI / 8.0;
        assert_eq!(angle(r), "0.785398 rad (pi/4)");
    }

    #[test]
    fn long_lists_show_the_first_three_and_how_many_more() {
        assert_eq!(capped::<u32>(&[], ", "), "");
        assert_eq!(capped(&[7], ", "), "7");
        assert_eq!(capped(&[1, 2, 3, 4, 5, 6], ", "), "1, 2, 3, 4, 5, 6");
        assert_eq!(capped(&[1, 2, 3, 4, 5, 6, 7], ", "), "1, 2, 3 and 4 more");
        let ids: Vec<u32> = (1..=100).collect();
        assert_eq!(capped(&ids, "-"), "1-2-3 and 97 more");
        assert_eq!(capped(&["{1, 2}", "{3}"], ", "), "{1, 2}, {3}");
        // However long the list, the text is not.
        let ids: Vec<u32> = (1_000_000..1_100_000).collect();
        assert_eq!(
            capped(&ids, ", "),
            "1000000, 1000001, 1000002 and 99997 more"
        );
    }

    #[test]
    fn obstacles_count_from_1_and_give_the_file_path() {
        assert_eq!(obstacle(0), "obstacle 1 (obstacles[0])");
        assert_eq!(obstacle(11), "obstacle 12 (obstacles[11])");
    }
}
