//! Turning columns into drawable polylines: gaps at non-finite values, min/max decimation,
//! log transform, axis ranges and tick labels. Pure functions, tested directly.

/// Splits `(t, y)` into runs of finite points (NaN and ±inf break the line), after mapping each
/// y through `f` (`None` = gap). Each run is decimated to at most about `max_points` points by
/// keeping, in each of `max_points / 2` time buckets, the samples with the smallest and the
/// largest value (in time order), so peaks survive and every kept point is a data sample.
pub fn segments(
    t: &[f64],
    y: &[f64],
    f: impl Fn(f64) -> Option<f64>,
    max_points: usize,
) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for (tk, yk) in t.iter().zip(y) {
        match f(*yk) {
            Some(v) if v.is_finite() && tk.is_finite() => cur.push((*tk, v)),
            _ => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out.into_iter().map(|s| decimate(&s, max_points)).collect()
}

/// Min/max decimation of one run of points (see [`segments`]); the first and last points are
/// always kept.
pub fn decimate(pts: &[(f64, f64)], max_points: usize) -> Vec<(f64, f64)> {
    let max_points = max_points.max(4);
    if pts.len() <= max_points {
        return pts.to_vec();
    }
    let buckets = max_points / 2;
    let n = pts.len();
    let mut out = Vec::with_capacity(max_points + 2);
    out.push(pts[0]);
    for b in 0..buckets {
        let lo = 1 + b * (n - 2) / buckets;
        let hi = 1 + (b + 1) * (n - 2) / buckets;
        if lo >= hi {
            continue;
        }
        let chunk = &pts[lo..hi];
        let (mut imin, mut imax) = (0, 0);
        for (k, p) in chunk.iter().enumerate() {
            if p.1 < chunk[imin].1 {
                imin = k;
            }
            if p.1 > chunk[imax].1 {
                imax = k;
            }
        }
        let (a, b) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out.push(pts[n - 1]);
    out
}

/// The range spanned by the finite values of `it`, or `None` without any.
pub fn finite_range(it: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    let mut r: Option<(f64, f64)> = None;
    for v in it.into_iter().filter(|v| v.is_finite()) {
        r = Some(match r {
            None => (v, v),
            Some((lo, hi)) => (lo.min(v), hi.max(v)),
        });
    }
    r
}

/// A padded axis range for data in `[lo, hi]` (5 % each side; a flat or missing range is
/// widened so that the axis is never empty).
pub fn padded(r: Option<(f64, f64)>) -> (f64, f64) {
    let (lo, hi) = r.unwrap_or((0.0, 1.0));
    if hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) {
        let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * 0.05;
    (lo - d, hi + d)
}

/// Like [`padded`], but always includes 0 (for quantities whose sign matters: margins, beta).
pub fn padded_with_zero(r: Option<(f64, f64)>) -> (f64, f64) {
    let r = r.map(|(lo, hi)| (lo.min(0.0), hi.max(0.0)));
    let (lo, hi) = padded(r.or(Some((0.0, 1.0))));
    // No padding below an axis that starts at zero.
    // Little room below an axis that starts at zero (enough to see a line drawn at 0).
    let lo = if r.is_some_and(|(l, _)| l >= 0.0) {
        -0.02 * hi
    } else {
        lo
    };
    (lo, hi)
}

/// The most decades a log axis spans; smaller values are drawn at the floor.
pub const MAX_DECADES: f64 = 30.0;

/// The floor of a log axis for positive data between `min_pos` and `max`: `min_pos`, but no
/// more than [`MAX_DECADES`] below `max`.
pub fn log_floor(min_pos: f64, max: f64) -> f64 {
    min_pos.max(max * 10f64.powf(-MAX_DECADES))
}

/// log10 of `v` for a log axis with floor `floor`: values at or below the floor (zero included)
/// sit on the floor; NaN and ±inf are gaps.
pub fn log10_floored(v: f64, floor: f64) -> Option<f64> {
    if !v.is_finite() {
        return None;
    }
    Some(v.max(floor).log10())
}

/// A log10 axis range in whole decades around `[lo, hi]` (log10 values), at least one decade.
pub fn decade_range(lo: f64, hi: f64) -> (f64, f64) {
    let (mut a, mut b) = (lo.floor(), hi.ceil());
    if b - a < 1.0 {
        a -= 0.5;
        b += 0.5;
        a = a.floor();
        b = b.ceil();
    }
    (a, b)
}

/// Tick label for the log10 value `e`: `10⁻⁵` for whole decades, else the plain value.
pub fn pow10_label(e: f64) -> String {
    if (e - e.round()).abs() < 1e-9 {
        let k = e.round() as i64;
        match k {
            0 => "1".into(),
            1 => "10".into(),
            _ => format!("10{}", superscript(k)),
        }
    } else {
        // Between decades: unlabelled (the grid line stays).
        String::new()
    }
}

fn superscript(k: i64) -> String {
    let digits = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::new();
    if k < 0 {
        s.push('⁻');
    }
    for c in k.unsigned_abs().to_string().chars() {
        s.push(digits[c.to_digit(10).unwrap_or(0) as usize]);
    }
    s
}

/// How a chart's y axis maps data values to axis units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YScale {
    Linear,
    /// log10; values at or below `floor` sit on the floor.
    Log10 {
        floor: f64,
    },
    /// Symmetric log: linear within ±`c`, `sign(v) (1 + log10(|v| / c))` outside.
    SymLog {
        c: f64,
    },
}

impl YScale {
    /// Axis units of data value `v`; `None` for a gap (NaN, ±inf).
    pub fn fwd(self, v: f64) -> Option<f64> {
        if !v.is_finite() {
            return None;
        }
        Some(match self {
            YScale::Linear => v,
            YScale::Log10 { floor } => v.max(floor).log10(),
            YScale::SymLog { c } => {
                if v.abs() <= c {
                    v / c
                } else {
                    v.signum() * (1.0 + (v.abs() / c).log10())
                }
            }
        })
    }
    /// Data value at axis units `y` (inverse of [`YScale::fwd`] above the floor).
    pub fn inv(self, y: f64) -> f64 {
        match self {
            YScale::Linear => y,
            YScale::Log10 { .. } => 10f64.powf(y),
            YScale::SymLog { c } => {
                if y.abs() <= 1.0 {
                    y * c
                } else {
                    y.signum() * c * 10f64.powf(y.abs() - 1.0)
                }
            }
        }
    }
    /// Tick label at axis units `y`.
    pub fn label(self, y: f64) -> String {
        match self {
            YScale::Linear => linear_label(y),
            YScale::Log10 { .. } => pow10_label(y),
            YScale::SymLog { .. } => {
                let v = self.inv(y);
                if v.abs() >= 1e4 && (y - y.round()).abs() < 1e-9 {
                    let e = v.abs().log10().round();
                    let s = pow10_label(e);
                    if v < 0.0 {
                        format!("-{s}")
                    } else {
                        s
                    }
                } else {
                    linear_label(v)
                }
            }
        }
    }
    pub fn is_log(self) -> bool {
        !matches!(self, YScale::Linear)
    }
}

/// The linear zone ±c of a symmetric log axis for data up to `max_abs`: three decades of log
/// scale above it (c = 10^(ceil(log10 max_abs) - 3)).
pub fn symlog_c(max_abs: f64) -> f64 {
    if !(max_abs.is_finite() && max_abs > 0.0) {
        return 1.0;
    }
    10f64.powf(max_abs.log10().ceil() - 3.0)
}

/// Tick label for a linear axis: compact, no float noise (`0.30000000000000004` → `0.3`).
pub fn linear_label(v: f64) -> String {
    if v.abs() < 1e-12 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{v:.1e}");
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_split_segments() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let y = [1.0, f64::NAN, 2.0, 3.0, f64::INFINITY, 4.0];
        let s = segments(&t, &y, Some, 100);
        assert_eq!(
            s,
            vec![
                vec![(0.0, 1.0)],
                vec![(2.0, 2.0), (3.0, 3.0)],
                vec![(5.0, 4.0)]
            ]
        );
    }

    #[test]
    fn decimation_keeps_extremes_and_ends_and_only_samples() {
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                (t, (t * 7.0).sin() + if k == 4321 { 5.0 } else { 0.0 })
            })
            .collect();
        let d = decimate(&pts, 500);
        assert!(d.len() <= 502, "{}", d.len());
        assert_eq!(d.first(), pts.first());
        assert_eq!(d.last(), pts.last());
        assert!(d.contains(&pts[4321]), "the spike survives");
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0), "time order");
        assert!(d.iter().all(|p| pts.contains(p)), "only data samples");
    }

    #[test]
    fn ranges_never_empty() {
        assert_eq!(finite_range([f64::NAN, f64::INFINITY]), None);
        let (lo, hi) = padded(None);
        assert!(lo < hi);
        let (lo, hi) = padded(Some((2.0, 2.0)));
        assert!(lo < 2.0 && hi > 2.0);
        let (lo, hi) = padded_with_zero(Some((0.1, 0.3)));
        assert!(lo < 0.0 && lo > -0.01);
        assert!(hi > 0.3);
        let (lo, _) = padded_with_zero(Some((-0.1, 0.3)));
        assert!(lo < -0.1);
    }

    #[test]
    fn log_axis() {
        assert_eq!(log10_floored(0.0, 1e-6), Some(-6.0));
        assert_eq!(log10_floored(f64::NAN, 1e-6), None);
        assert_eq!(decade_range(-23.4, 1.9), (-24.0, 2.0));
        assert_eq!(decade_range(0.1, 0.2), (0.0, 1.0));
        assert_eq!(decade_range(2.0, 2.0), (1.0, 3.0));
        assert_eq!(pow10_label(-5.0), "10⁻⁵");
        assert_eq!(pow10_label(12.0), "10¹²");
        assert_eq!(pow10_label(0.0), "1");
        assert!((log_floor(1e-40, 10.0) / 1e-29 - 1.0).abs() < 1e-12);
        assert_eq!(log_floor(1e-5, 10.0), 1e-5);
    }

    #[test]
    fn symlog_round_trip() {
        let s = YScale::SymLog { c: 0.01 };
        for v in [
            -5000.0, -3.2, -0.01, -0.004, 0.0, 0.007, 0.01, 1.0, 196.2, 8503.0,
        ] {
            let y = s.fwd(v).unwrap();
            assert!((s.inv(y) - v).abs() <= 1e-9 * v.abs().max(1.0), "{v}");
        }
        assert_eq!(s.fwd(1.0), Some(3.0));
        assert_eq!(s.fwd(-0.1), Some(-2.0));
        assert_eq!(s.label(3.0), "1");
        assert_eq!(YScale::SymLog { c: 1.0 }.label(6.0), "10⁵");
        assert_eq!(YScale::SymLog { c: 1.0 }.label(-4.0), "-1000");
        assert_eq!(symlog_c(8503.0), 10.0);
        assert_eq!(symlog_c(f64::NAN), 1.0);
        assert_eq!(YScale::Log10 { floor: 1e-3 }.fwd(0.0), Some(-3.0));
    }

    #[test]
    fn labels() {
        assert_eq!(linear_label(0.30000000000000004), "0.3");
        assert_eq!(linear_label(-0.0), "0");
        assert_eq!(linear_label(2500.0), "2500");
    }
}
