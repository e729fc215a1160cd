//! Structural matrices from files: dense CSV (one row a line) and Matrix Market (`.mtx`, coordinate
//! or array, real or integer, general or symmetric), the formats FE programs and scipy write.
//!
//! Hand-written rather than a crate: both formats are a few lines each, and every error has to name
//! the file, the line and the entry in one line, which the crates' readers do not.

use crate::error::InputError;
use nalgebra::DMatrix;
use std::path::Path;

/// Reads a matrix: Matrix Market when the file starts with `%%MatrixMarket`, dense CSV otherwise.
pub fn read(path: &Path) -> Result<DMatrix<f64>, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    parse(path, &text)
}

/// Parses matrix text; `path` only names the source in errors.
pub fn parse(path: &Path, text: &str) -> Result<DMatrix<f64>, InputError> {
    if text.trim_start().starts_with("%%MatrixMarket") {
        parse_mtx(path, text)
    } else {
        parse_csv(path, text)
    }
}

fn error(path: &Path, line: Option<usize>, message: impl Into<String>) -> InputError {
    InputError::Matrix {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

fn number(path: &Path, line: usize, field: &str) -> Result<f64, InputError> {
    let field = field.trim();
    let v: f64 = field
        .parse()
        .map_err(|_| error(path, Some(line), format!("{field:?} is not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(error(
            path,
            Some(line),
            format!("{v} is not a finite number"),
        ))
    }
}

/// Dense CSV: rows separated by lines, values by commas (or blanks); `#` starts a comment.
fn parse_csv(path: &Path, text: &str) -> Result<DMatrix<f64>, InputError> {
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = if line.contains(',') {
            line.split(',').collect()
        } else {
            line.split_whitespace().collect()
        };
        let row = fields
            .iter()
            .map(|f| number(path, i + 1, f))
            .collect::<Result<Vec<f64>, _>>()?;
        if let Some(first) = rows.first()
            && first.len() != row.len()
        {
            return Err(error(
                path,
                Some(i + 1),
                format!(
                    "row {} has {} values, row 1 has {}",
                    rows.len() + 1,
                    row.len(),
                    first.len()
                ),
            ));
        }
        rows.push(row);
    }
    let Some(first) = rows.first() else {
        return Err(error(path, None, "holds no values"));
    };
    let (n, m) = (rows.len(), first.len());
    Ok(DMatrix::from_fn(n, m, |r, c| rows[r][c]))
}

/// Matrix Market, 1-based indices; symmetric files give the lower triangle only.
fn parse_mtx(path: &Path, text: &str) -> Result<DMatrix<f64>, InputError> {
    let mut lines = text.lines().enumerate();
    let (_, header) = lines.next().unwrap_or((0, ""));
    let words: Vec<String> = header
        .split_whitespace()
        .map(|w| w.to_ascii_lowercase())
        .collect();
    if words.len() != 5 || words[1] != "matrix" {
        return Err(error(
            path,
            Some(1),
            format!("header {header:?} is not `%%MatrixMarket matrix <format> <field> <symmetry>`"),
        ));
    }
    let coordinate = match words[2].as_str() {
        "coordinate" => true,
        "array" => false,
        other => {
            return Err(error(
                path,
                Some(1),
                format!("format {other:?} is not coordinate or array"),
            ));
        }
    };
    if !matches!(words[3].as_str(), "real" | "integer" | "double") {
        return Err(error(
            path,
            Some(1),
            format!(
                "field {:?}: only real or integer matrices are structural",
                words[3]
            ),
        ));
    }
    let symmetric = match words[4].as_str() {
        "general" => false,
        "symmetric" => true,
        other => {
            return Err(error(
                path,
                Some(1),
                format!("symmetry {other:?} is not general or symmetric"),
            ));
        }
    };
    let mut data = lines.filter(|(_, l)| {
        let t = l.trim();
        !t.is_empty() && !t.starts_with('%')
    });
    let Some((size_line, size)) = data.next() else {
        return Err(error(path, None, "has no size line"));
    };
    let dims: Vec<&str> = size.split_whitespace().collect();
    let want = if coordinate { 3 } else { 2 };
    let parse_dim = |s: &str| -> Result<usize, InputError> {
        s.parse::<usize>().map_err(|_| {
            error(
                path,
                Some(size_line + 1),
                format!("size {s:?} is not a count"),
            )
        })
    };
    if dims.len() != want {
        return Err(error(
            path,
            Some(size_line + 1),
            format!("size line {size:?} needs {want} counts"),
        ));
    }
    let (rows, cols) = (parse_dim(dims[0])?, parse_dim(dims[1])?);
    if rows == 0 || cols == 0 || rows.saturating_mul(cols) > 100_000_000 {
        return Err(error(
            path,
            Some(size_line + 1),
            format!("size {rows} x {cols} is empty or too large for a dense model"),
        ));
    }
    if symmetric && rows != cols {
        return Err(error(
            path,
            Some(size_line + 1),
            format!("a symmetric matrix must be square, not {rows} x {cols}"),
        ));
    }
    let mut m = DMatrix::<f64>::zeros(rows, cols);
    if coordinate {
        let entries = parse_dim(dims[2])?;
        let mut seen = 0usize;
        for (i, l) in data {
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.len() != 3 {
                return Err(error(
                    path,
                    Some(i + 1),
                    format!("{l:?} is not `row column value`"),
                ));
            }
            let (r, c) = (parse_dim(f[0])?, parse_dim(f[1])?);
            if r == 0 || c == 0 || r > rows || c > cols {
                return Err(error(
                    path,
                    Some(i + 1),
                    format!(
                        "entry ({r}, {c}) is outside the {rows} x {cols} matrix (indices are 1-based)"
                    ),
                ));
            }
            if symmetric && c > r {
                return Err(error(
                    path,
                    Some(i + 1),
                    format!("entry ({r}, {c}) is above the diagonal of a symmetric file"),
                ));
            }
            let v = number(path, i + 1, f[2])?;
            m[(r - 1, c - 1)] += v;
            if symmetric && r != c {
                m[(c - 1, r - 1)] += v;
            }
            seen += 1;
        }
        if seen != entries {
            return Err(error(
                path,
                None,
                format!("the size line announces {entries} entries, the file holds {seen}"),
            ));
        }
    } else {
        // Column-major values; a symmetric array gives the lower triangle column by column.
        let mut slots = Vec::with_capacity(rows * cols);
        for c in 0..cols {
            for r in 0..rows {
                if !symmetric || r >= c {
                    slots.push((r, c));
                }
            }
        }
        let mut k = 0usize;
        for (i, l) in data {
            for f in l.split_whitespace() {
                let Some(&(r, c)) = slots.get(k) else {
                    return Err(error(
                        path,
                        Some(i + 1),
                        format!("more than the {} values of the size line", slots.len()),
                    ));
                };
                let v = number(path, i + 1, f)?;
                m[(r, c)] = v;
                m[(c, r)] = if symmetric { v } else { m[(c, r)] };
                k += 1;
            }
        }
        if k != slots.len() {
            return Err(error(
                path,
                None,
                format!("holds {k} values, the size line announces {}", slots.len()),
            ));
        }
    }
    Ok(m)
}

/// Writes `m` as a Matrix Market coordinate file (the lower triangle when `symmetric`), skipping zeros.
pub fn to_mtx(m: &DMatrix<f64>, symmetric: bool, comment: &str) -> String {
    let mut entries = Vec::new();
    for c in 0..m.ncols() {
        for r in 0..m.nrows() {
            let v = m[(r, c)];
            if v != 0.0 && (!symmetric || r >= c) {
                entries.push(format!("{} {} {v:e}", r + 1, c + 1));
            }
        }
    }
    let mut s = format!(
        "%%MatrixMarket matrix coordinate real {}\n",
        if symmetric { "symmetric" } else { "general" }
    );
    for line in comment.lines() {
        s.push_str(&format!("% {line}\n"));
    }
    s.push_str(&format!("{} {} {}\n", m.nrows(), m.ncols(), entries.len()));
    for e in entries {
        s.push_str(&e);
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> &'static Path {
        Path::new("m.mtx")
    }

    #[test]
    fn csv_and_mtx_give_the_same_matrix() {
        let csv = "# K\n2, -1, 0\n-1, 2, -1\n0, -1, 1\n";
        let mtx = "%%MatrixMarket matrix coordinate real symmetric\n% K\n3 3 5\n1 1 2\n2 1 -1\n2 2 2\n3 2 -1\n3 3 1\n";
        let arr = "%%MatrixMarket matrix array real general\n3 3\n2\n-1\n0\n-1\n2\n-1\n0\n-1\n1\n";
        let a = parse(p(), csv).unwrap();
        assert_eq!(a, parse(p(), mtx).unwrap());
        assert_eq!(a, parse(p(), arr).unwrap());
        assert_eq!(a[(2, 1)], -1.0);
        assert_eq!(a, parse(p(), &to_mtx(&a, true, "again")).unwrap());
        assert_eq!(a, parse(p(), &to_mtx(&a, false, "")).unwrap());
    }

    #[test]
    fn bad_files_name_the_line_and_entry() {
        let cases = [
            ("1, 2\n3\n", "row 2 has 1 values"),
            ("1, nan\n", "not a finite number"),
            ("1, x\n", "\"x\" is not a number"),
            ("", "holds no values"),
            (
                "%%MatrixMarket matrix coordinate real general\n2 2 1\n3 1 1.0\n",
                "entry (3, 1) is outside",
            ),
            (
                "%%MatrixMarket matrix coordinate real general\n2 2 2\n1 1 1.0\n",
                "announces 2 entries",
            ),
            (
                "%%MatrixMarket matrix coordinate complex general\n2 2 1\n1 1 1 0\n",
                "complex",
            ),
            (
                "%%MatrixMarket matrix coordinate real symmetric\n2 2 1\n1 2 1.0\n",
                "above the diagonal",
            ),
        ];
        for (text, want) in cases {
            let e = parse(p(), text).unwrap_err().to_string();
            assert!(
                e.contains(want) && e.contains("m.mtx") && !e.contains('\n'),
                "{text:?}: {e}"
            );
        }
    }

    proptest::proptest! {
        /// Any text is read or refused with one line, never a panic.
        #[test]
        fn never_panics(text in "(%%MatrixMarket matrix (coordinate|array) (real|integer) (general|symmetric)\n)?[0-9 .,eE+\\-\nna]{0,200}") {
            if let Err(e) = parse(p(), &text) {
                proptest::prop_assert!(!e.to_string().contains('\n'));
            }
        }
    }
}
