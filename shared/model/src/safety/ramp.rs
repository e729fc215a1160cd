//! The ramp of the command to a safe hold.

/// A linear ramp of the command from where it is to a hold position, then the hold.
#[derive(Debug, Clone, Copy)]
pub struct Ramp {
    from: f64,
    to: f64,
    ticks: u64,
    k: u64,
}

impl Ramp {
    /// From the last command `from` to the hold `to` over `ticks` ticks.
    pub fn new(from: f64, to: f64, ticks: u64) -> Self {
        Ramp {
            from,
            to,
            ticks: ticks.max(1),
            k: 0,
        }
    }

    /// The next command, and whether the ramp has reached the hold.
    #[inline]
    pub fn step(&mut self) -> (f64, bool) {
        self.k = (self.k + 1).min(self.ticks);
        let s = self.k as f64 / self.ticks as f64;
        (self.from + (self.to - self.from) * s, self.k == self.ticks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn ramp_reaches_the_hold_and_stays() {
        let mut r = Ramp::new(2.0, 1.0, 4);
        let steps: Vec<(f64, bool)> = (0..6).map(|_| r.step()).collect();
        assert_eq!(steps[0], (1.75, false));
        assert_eq!(steps[3], (1.0, true));
        assert_eq!(steps[5], (1.0, true));
    }
}
