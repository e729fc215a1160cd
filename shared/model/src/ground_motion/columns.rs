//! A record's column of numbers held compactly and exactly: the samples of a long record take 4 bytes
//! each (the accelerations) or none (evenly spaced times) instead of 8, and read back to the bit as
//! the f64 they were parsed into.
//!
//! A number written with d decimals, m·10^-d with |m| < 2^31, is held as m: m as f64 / 10^d is the
//! correctly rounded value of the decimal (both operands are exact for d ≤ 22), which is what parsing
//! its text gave. Every value is checked as it is pushed; one that is not such a decimal turns the
//! column into plain f64 values, so nothing is ever read back differently.

/// The largest number of decimals held (10^d exact in f64 up to 22; records have a few).
const MAX_DECIMALS: u32 = 18;

/// 10^d for d ≤ 22, exact.
fn pow10(d: u32) -> f64 {
    10f64.powi(d as i32)
}

/// The mantissa of `v` with `d` decimals if m / 10^d gives back `v` to the bit.
fn mantissa(v: f64, d: u32) -> Option<i64> {
    let p = pow10(d);
    let m = (v * p).round();
    if m.is_nan() || m.abs() >= 2f64.powi(53) {
        return None;
    }
    // Checked as it will be read: from the integer (a -0.0 rounds to the integer 0, read as +0.0).
    let m = m as i64;
    ((m as f64 / p).to_bits() == v.to_bits()).then_some(m)
}

/// The fewest decimals, from `from` on, with which `v` is a decimal, and its mantissa.
fn decimal(v: f64, from: u32) -> Option<(u32, i64)> {
    (from..=MAX_DECIMALS).find_map(|d| mantissa(v, d).map(|m| (d, m)))
}

/// How the raw values are held.
#[derive(Debug, Clone, PartialEq)]
enum Values {
    /// Evenly spaced decimals (start + i·step)·10^-decimals: a record's times, in no memory.
    Steps {
        start: i64,
        step: i64,
        decimals: u32,
        len: usize,
    },
    /// i·dt: the times of a record given by its time step.
    Multiples { dt: f64, len: usize },
    /// Decimals m_i·10^-decimals, m_i in 32 bits.
    Decimals { m: Vec<i32>, decimals: u32 },
    /// Anything else.
    Floats(Vec<f64>),
}

/// A column of numbers, each read back as fl(raw · scale), raw exactly as pushed.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    values: Values,
    scale: f64,
}

impl Column {
    /// An empty column whose values read back multiplied by `scale` (1 for none).
    pub fn new(scale: f64) -> Self {
        Column {
            values: Values::Steps {
                start: 0,
                step: 0,
                decimals: 0,
                len: 0,
            },
            scale,
        }
    }

    /// The column i·dt, i < len (a time step's times), scaled by 1.
    pub fn multiples(dt: f64, len: usize) -> Self {
        Column {
            values: Values::Multiples { dt, len },
            scale: 1.0,
        }
    }

    /// A column of `values` as given (scale 1), held compactly where they allow.
    pub fn of(values: &[f64]) -> Self {
        let mut c = Column::new(1.0);
        for &v in values {
            c.push(v);
        }
        c
    }

    /// Values held.
    pub fn len(&self) -> usize {
        match &self.values {
            Values::Steps { len, .. } | Values::Multiples { len, .. } => *len,
            Values::Decimals { m, .. } => m.len(),
            Values::Floats(v) => v.len(),
        }
    }

    /// Whether it holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes the values take on the heap (their capacity).
    pub fn heap_bytes(&self) -> usize {
        match &self.values {
            Values::Steps { .. } | Values::Multiples { .. } => 0,
            Values::Decimals { m, .. } => 4 * m.capacity(),
            Values::Floats(v) => 8 * v.capacity(),
        }
    }

    /// The raw value `i` (before the scale).
    #[inline]
    fn raw(&self, i: usize) -> f64 {
        match &self.values {
            Values::Steps {
                start,
                step,
                decimals,
                ..
            } => (start + i as i64 * step) as f64 / pow10(*decimals),
            Values::Multiples { dt, .. } => i as f64 * dt,
            Values::Decimals { m, decimals } => f64::from(m[i]) / pow10(*decimals),
            Values::Floats(v) => v[i],
        }
    }

    /// Value `i`; panics past the end, as indexing does.
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        assert!(i < self.len(), "index {i} past a column of {}", self.len());
        self.raw(i) * self.scale
    }

    /// The last value, if any.
    pub fn last(&self) -> Option<f64> {
        self.len().checked_sub(1).map(|i| self.get(i))
    }

    /// Every value, in order.
    pub fn iter(&self) -> impl Iterator<Item = f64> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }

    /// Every value in a vector (for what needs them all at once: a spline's equations).
    pub fn to_vec(&self) -> Vec<f64> {
        self.iter().collect()
    }

    /// Appends the raw value `v` (it reads back as fl(v · scale)).
    pub fn push(&mut self, v: f64) {
        match &mut self.values {
            Values::Steps {
                start,
                step,
                decimals,
                len,
            } => {
                let d = *decimals;
                let next = match *len {
                    0 => decimal(v, 0).map(|(d, m)| (m, 0, d)),
                    1 => decimal(v, d).and_then(|(d2, m)| {
                        let s = start.checked_mul(10i64.pow(d2 - d))?;
                        // The first value with more decimals must stay an exact f64 mantissa, as
                        // every later one is (`mantissa`), or it reads back rounded.
                        (s.unsigned_abs() < 1 << 53).then_some(())?;
                        Some((s, m.checked_sub(s)?, d2))
                    }),
                    n => mantissa(v, d)
                        .filter(|&m| {
                            Some(m)
                                == step
                                    .checked_mul(n as i64)
                                    .and_then(|x| start.checked_add(x))
                        })
                        .map(|_| (*start, *step, d)),
                };
                match next {
                    Some((s, st, d)) => {
                        *start = s;
                        *step = st;
                        *decimals = d;
                        *len += 1;
                    }
                    None => {
                        self.spill_to_decimals();
                        self.push(v);
                    }
                }
            }
            Values::Multiples { .. } => {
                let mut all = self.raw_vec();
                all.push(v);
                self.values = Values::Floats(all);
            }
            Values::Decimals { m, decimals } => match decimal(v, *decimals) {
                Some((d, mv)) if d == *decimals && i32::try_from(mv).is_ok() => {
                    m.push(mv as i32);
                }
                Some((d, mv)) => {
                    // More decimals: every mantissa scaled up, if all still fit.
                    let k = 10i64.pow(d - *decimals);
                    let scaled: Option<Vec<i32>> = m
                        .iter()
                        .map(|&x| {
                            i64::from(x)
                                .checked_mul(k)
                                .and_then(|y| i32::try_from(y).ok())
                        })
                        .chain(std::iter::once(i32::try_from(mv).ok()))
                        .collect();
                    match scaled {
                        Some(s) => {
                            *m = s;
                            *decimals = d;
                        }
                        None => self.spill_to_floats(v),
                    }
                }
                None => self.spill_to_floats(v),
            },
            Values::Floats(f) => f.push(v),
        }
    }

    /// The raw values so far.
    fn raw_vec(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.raw(i)).collect()
    }

    /// Evenly spaced values so far as decimals each (or floats when they do not fit 32 bits).
    fn spill_to_decimals(&mut self) {
        let decimals = match self.values {
            Values::Steps { decimals, .. } => decimals,
            _ => 0,
        };
        let raw = self.raw_vec();
        let m: Option<Vec<i32>> = raw
            .iter()
            .map(|&v| mantissa(v, decimals).and_then(|x| i32::try_from(x).ok()))
            .collect();
        self.values = match m {
            Some(m) => Values::Decimals { m, decimals },
            None => Values::Floats(raw),
        };
    }

    /// The values so far and `v` as plain floats.
    fn spill_to_floats(&mut self, v: f64) {
        let mut all = self.raw_vec();
        all.push(v);
        self.values = Values::Floats(all);
    }

    /// Gives back the spare capacity of a column grown by doubling.
    pub fn shrink_to_fit(&mut self) {
        match &mut self.values {
            Values::Decimals { m, .. } => m.shrink_to_fit(),
            Values::Floats(v) => v.shrink_to_fit(),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use proptest::prelude::*;

    fn parsed(texts: &[&str]) -> Vec<f64> {
        texts
            .iter()
            .map(|t| t.parse().unwrap_or(f64::NAN))
            .collect()
    }

    fn bits(c: &Column) -> Vec<u64> {
        c.iter().map(f64::to_bits).collect()
    }

    #[test]
    fn evenly_spaced_decimal_times_take_no_memory_and_read_back_to_the_bit() {
        let texts: Vec<String> = (0..5000)
            .map(|i| format!("{:.2}", i as f64 * 0.02))
            .collect();
        let t = parsed(&texts.iter().map(String::as_str).collect::<Vec<_>>());
        let c = Column::of(&t);
        assert_eq!(c.heap_bytes(), 0);
        assert_eq!(bits(&c), t.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
    }

    #[test]
    fn decimals_take_four_bytes_and_scale_as_a_multiplication_would() {
        let t = parsed(&["0", "-0.0063", "0.125", "1.5", "-0.3", "2e-4", "12"]);
        let mut c = Column::new(1000.0);
        for &v in &t {
            c.push(v);
        }
        assert!(matches!(c.values, Values::Decimals { .. }), "{c:?}");
        let want: Vec<u64> = t.iter().map(|v| (v * 1000.0).to_bits()).collect();
        assert_eq!(bits(&c), want);
    }

    #[test]
    fn values_that_are_no_short_decimal_fall_back_to_floats_exactly() {
        let t = vec![0.0, 0.1, std::f64::consts::PI, -0.0, 1e300, 5e-324, 0.2];
        let c = Column::of(&t);
        assert!(matches!(c.values, Values::Floats(_)), "{c:?}");
        assert_eq!(bits(&c), t.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        // A negative zero is not the decimal 0 to the bit.
        let c = Column::of(&[0.5, -0.0]);
        assert_eq!(c.get(1).to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn an_uneven_step_or_a_large_mantissa_keeps_every_value() {
        let t = parsed(&["0", "0.01", "0.02", "0.035", "0.04", "123456789.5", "0.001"]);
        let c = Column::of(&t);
        assert_eq!(bits(&c), t.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        let m = Column::multiples(0.01, 4);
        assert_eq!(m.to_vec(), vec![0.0, 0.01, 0.02, 0.03]);
    }

    #[test]
    fn a_first_value_that_needs_more_decimals_past_2_pow_53_reads_back_to_the_bit() {
        // 16 significant digits, then a value with two more decimals: rescaled, the first mantissa
        // would leave f64's exact integers.
        for (values, scale) in [
            ([62106523573158.79, 0.0001], 1000.0),
            ([7215673813118.415, -0.5401], 1.0),
        ] {
            let mut c = Column::new(scale);
            for v in values {
                c.push(v);
            }
            let want: Vec<u64> = values.iter().map(|v| (v * scale).to_bits()).collect();
            assert_eq!(bits(&c), want, "{values:?} × {scale}");
        }
    }

    proptest::proptest! {
        /// Whatever is pushed reads back to the bit.
        #[test]
        fn any_values_read_back_to_the_bit(
            values in proptest::collection::vec(prop_oneof![
                (-100_000i64..100_000, 0u32..6).prop_map(|(m, d)| m as f64 / 10f64.powi(d as i32)),
                proptest::num::f64::NORMAL,
            ], 0..60),
            scale in prop_oneof![Just(1.0), Just(9806.65), Just(1000.0)],
        ) {
            let mut c = Column::new(scale);
            for &v in &values {
                c.push(v);
            }
            let want: Vec<u64> = values.iter().map(|v| (v * scale).to_bits()).collect();
            prop_assert_eq!(bits(&c), want);
        }
    }
}
