//! Structural matrices from files: dense CSV (one row a line) and Matrix Market (`.mtx`, coordinate
//! or array, real or integer, general or symmetric), the formats FE programs and scipy write.
//!
//! Hand-written rather than a crate: both formats are a few lines each, and every error has to name
//! the file, the line and the entry in one line, which the crates' readers do not.

use crate::error::InputError;
use nalgebra::DMatrix;
use std::path::Path;

/// The largest matrix file read: a dense 2,500-DOF matrix written out in full is some 100 MiB of
/// text; anything beyond this bound is not a structure the dense model can take.
pub const MAX_MATRIX_BYTES: u64 = 512 << 20;

/// The most DOFs a structure may have (a matrix's rows and columns, a shear building's stories).
/// The model is dense: M, C, K and their eigen-decomposition take O(N²) memory and O(N³) work before
/// arming (a 3,000-DOF model took `check-model` over 5 minutes and 4 GB, 10,000 DOFs over 6 GB), and
/// one 4096 Hz tick integrates at most a few hundred modes. 2,500 keeps the shipped 2,000-DOF model;
/// larger FE models are condensed to the DOFs that matter before a hybrid test.
pub const MAX_DOFS: usize = 2500;

/// Reads a matrix: Matrix Market when the file starts with `%%MatrixMarket`, dense CSV otherwise. The
/// file must be a regular file (a FIFO would hang the read, a device never end) of at most
/// [`MAX_MATRIX_BYTES`].
pub fn read(path: &Path) -> Result<DMatrix<f64>, InputError> {
    use crate::config::input_file::{Refused, read_text};
    let text = read_text(path, MAX_MATRIX_BYTES).map_err(|r| match r {
        Refused::Io(message) => InputError::Io {
            path: path.to_path_buf(),
            message,
        },
        Refused::NotRegular => error(
            path,
            None,
            "is not a regular file (a FIFO, device or directory is no matrix)",
        ),
        Refused::TooLarge(bytes) => error(
            path,
            None,
            format!(
                "{} MiB is too large for a matrix file (at most {} MiB)",
                bytes >> 20,
                MAX_MATRIX_BYTES >> 20
            ),
        ),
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
    let v: f64 = field.parse().map_err(|_| {
        error(
            path,
            Some(line),
            format!("{:?} is not a number", quoted(field)),
        )
    })?;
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

/// A field quoted in an error: its first 40 characters, so that a bad field of a megabyte does not
/// become a megabyte of message.
fn quoted(s: &str) -> String {
    match s.char_indices().nth(40) {
        Some((end, _)) => format!("{}…", &s[..end]),
        None => s.to_string(),
    }
}

/// The refusal of a dimension beyond [`MAX_DOFS`].
fn too_many(path: &Path, line: Option<usize>, what: String) -> InputError {
    error(
        path,
        line,
        format!(
            "{what}: a structure has at most {MAX_DOFS} DOFs (the dense model's memory and \
             eigen-decomposition, and the 4096 Hz tick; condense the model first)"
        ),
    )
}

/// Dense CSV: rows separated by lines, values by commas (or blanks); `#` starts a comment.
fn parse_csv(path: &Path, text: &str) -> Result<DMatrix<f64>, InputError> {
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        if rows.len() == MAX_DOFS {
            return Err(too_many(
                path,
                Some(i + 1),
                format!("more than {MAX_DOFS} rows"),
            ));
        }
        // Field by field, stopping past the bound: a line of a million values is never split whole.
        let fields: Box<dyn Iterator<Item = &str>> = if line.contains(',') {
            Box::new(line.split(','))
        } else {
            Box::new(line.split_whitespace())
        };
        let mut row = Vec::new();
        for f in fields {
            if row.len() == MAX_DOFS {
                return Err(too_many(
                    path,
                    Some(i + 1),
                    format!("more than {MAX_DOFS} values in a row"),
                ));
            }
            row.push(number(path, i + 1, f)?);
        }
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
    if rows == 0 || cols == 0 {
        return Err(error(
            path,
            Some(size_line + 1),
            format!("size {rows} x {cols} is empty"),
        ));
    }
    if rows > MAX_DOFS || cols > MAX_DOFS {
        return Err(too_many(
            path,
            Some(size_line + 1),
            format!("size {rows} x {cols}"),
        ));
    }
    if symmetric && rows != cols {
        return Err(error(
            path,
            Some(size_line + 1),
            format!("a symmetric matrix must be square, not {rows} x {cols}"),
        ));
    }
    // What the file holds, counted before the matrix is allocated: a header announcing more than
    // that is refused without the memory it asks for.
    let announced = if coordinate {
        parse_dim(dims[2])?
    } else if symmetric {
        rows * (rows + 1) / 2
    } else {
        rows * cols
    };
    let present = if coordinate {
        data.clone().count()
    } else {
        data.clone()
            .map(|(_, l)| l.split_whitespace().count())
            .sum()
    };
    if announced > present {
        return Err(error(
            path,
            Some(size_line + 1),
            format!(
                "the size line announces {announced} {}, the file holds {present}",
                if coordinate { "entries" } else { "values" }
            ),
        ));
    }
    let mut m = DMatrix::<f64>::zeros(rows, cols);
    if coordinate {
        let entries = announced;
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
        let (mut r, mut c) = (0usize, 0usize);
        let mut k = 0usize;
        for (i, l) in data {
            for f in l.split_whitespace() {
                if c == cols {
                    return Err(error(
                        path,
                        Some(i + 1),
                        format!("more than the {announced} values of the size line"),
                    ));
                }
                let v = number(path, i + 1, f)?;
                m[(r, c)] = v;
                if symmetric {
                    m[(c, r)] = v;
                }
                k += 1;
                r += 1;
                if r == rows {
                    c += 1;
                    r = if symmetric { c } else { 0 };
                }
            }
        }
        if k != announced {
            return Err(error(
                path,
                None,
                format!("holds {k} values, the size line announces {announced}"),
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

    #[test]
    fn dimensions_beyond_the_bound_and_headers_beyond_the_values_are_refused_before_allocating() {
        let cases = [
            (
                "%%MatrixMarket matrix array real general\n10000 10000\n",
                "at most 2500 DOFs",
            ),
            (
                "%%MatrixMarket matrix coordinate real general\n3000 3000 1\n1 1 1\n",
                "size 3000 x 3000",
            ),
            (
                "%%MatrixMarket matrix array real general\n2000 2000\n1\n2\n",
                "announces 4000000 values, the file holds 2",
            ),
            (
                "%%MatrixMarket matrix coordinate real general\n2000 2000 4000000\n1 1 1\n",
                "announces 4000000 entries, the file holds 1",
            ),
        ];
        for (text, want) in cases {
            let e = parse(p(), text).unwrap_err().to_string();
            assert!(e.contains(want) && !e.contains('\n'), "{text:?}: {e}");
        }
        let wide = vec!["1"; MAX_DOFS + 1].join(",");
        let e = parse(p(), &wide).unwrap_err().to_string();
        assert!(e.contains("more than 2500 values in a row"), "{e}");
        let tall = "1\n".repeat(MAX_DOFS + 1);
        let e = parse(p(), &tall).unwrap_err().to_string();
        assert!(e.contains("more than 2500 rows"), "{e}");
        // A field of a megabyte is quoted by its start, not whole.
        let e = parse(p(), &"x".repeat(1 << 20)).unwrap_err().to_string();
        assert!(e.len() < 200, "{} bytes", e.len());
        // A symmetric array's lower triangle still reads.
        let sym = "%%MatrixMarket matrix array real symmetric\n2 2\n2\n-1\n3\n";
        assert_eq!(
            parse(p(), sym).unwrap(),
            DMatrix::from_row_slice(2, 2, &[2.0, -1.0, -1.0, 3.0])
        );
    }

    #[test]
    fn a_fifo_or_a_device_is_refused_without_reading() {
        let e = read(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(
            e.contains("/dev/zero") && e.contains("not a regular file"),
            "{e}"
        );
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("k.mtx");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo touches no memory of ours.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read(&fifo).unwrap_err().to_string();
        assert!(
            e.contains("k.mtx") && e.contains("not a regular file"),
            "{e}"
        );
        let huge = dir.path().join("huge.csv");
        std::fs::File::create(&huge)
            .unwrap()
            .set_len(MAX_MATRIX_BYTES + 1)
            .unwrap();
        let e = read(&huge).unwrap_err().to_string();
        assert!(e.contains("too large") && e.contains("512 MiB"), "{e}");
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
