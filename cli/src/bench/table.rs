//! Plain-text tables for the bench's output: the first column left-aligned, the others
//! right-aligned, every column as wide as its widest cell; missing figures print as "n/a".

/// A table with a header row.
#[derive(Debug, Clone, Default)]
pub struct Table {
    headers: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new(headers: &[&str]) -> Table {
        Table {
            headers: headers.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Adds a row; missing cells are blank, extra ones are an error of the caller.
    pub fn row(&mut self, cells: Vec<String>) {
        debug_assert!(cells.len() <= self.headers.len(), "{cells:?}");
        self.rows.push(cells);
    }

    /// The table, each line indented by two spaces and ending with a newline.
    pub fn render(&self) -> String {
        let n = self.headers.len();
        let mut width: Vec<usize> = self.headers.iter().map(|h| h.chars().count()).collect();
        for r in &self.rows {
            for (i, c) in r.iter().enumerate().take(n) {
                width[i] = width[i].max(c.chars().count());
            }
        }
        let line = |cells: &[String]| {
            let mut s = String::from(" ");
            for (i, w) in width.iter().enumerate() {
                let c = cells.get(i).map(String::as_str).unwrap_or("");
                if i == 0 {
                    s.push_str(&format!(" {c:<w$}"));
                } else {
                    s.push_str(&format!("  {c:>w$}"));
                }
            }
            s.trim_end().to_string() + "\n"
        };
        let mut out = line(&self.headers);
        for r in &self.rows {
            out.push_str(&line(r));
        }
        out
    }
}

/// `x` with `prec` decimals, or "n/a".
pub fn num(x: Option<f64>, prec: usize) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{v:.prec$}"),
        _ => "n/a".into(),
    }
}

/// About three significant digits, no exponent (ticks per second from 0.5 to 50 000).
pub fn sig(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => {
            let a = v.abs();
            let prec = if a >= 100.0 {
                0
            } else if a >= 10.0 {
                1
            } else if a >= 1.0 {
                2
            } else {
                3
            };
            format!("{v:.prec$}")
        }
        _ => "n/a".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_align_and_missing_values_print_as_na() {
        let mut t = Table::new(&["scenario", "agents", "ticks/s"]);
        t.row(vec!["paper".into(), "4".into(), sig(Some(1234.56))]);
        t.row(vec!["lattice64".into(), "64".into(), sig(None)]);
        t.row(vec!["short".into()]);
        assert_eq!(
            t.render(),
            "  scenario   agents  ticks/s\n\
             \x20 paper           4     1235\n\
             \x20 lattice64      64      n/a\n\
             \x20 short\n"
        );
    }

    #[test]
    fn numbers_keep_about_three_digits() {
        assert_eq!(sig(Some(20512.3)), "20512");
        assert_eq!(sig(Some(48.26)), "48.3");
        assert_eq!(sig(Some(2.4681)), "2.47");
        assert_eq!(sig(Some(0.1234)), "0.123");
        assert_eq!(sig(Some(f64::NAN)), "n/a");
        assert_eq!(num(Some(2.0), 1), "2.0");
        assert_eq!(num(Some(f64::INFINITY), 1), "n/a");
        assert_eq!(num(None, 3), "n/a");
    }
}
