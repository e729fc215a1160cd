//! The coupling lead: the target force extrapolated a fraction of a tick ahead against the coupling
//! delay, f + L·Δf, with Δf the last tick's change, raw or low-passed.
//!
//! The raw change carries the measurement noise of x_e (through the target-force rule) and jumps
//! wherever the ground motion's slope does (every sample of a linearly interpolated record); the
//! compensators' differences turn both into command spikes. The change the lead needs is that of
//! the structure's response, a few Hz, so a low-pass well above it removes the noise and the jumps
//! and shifts the lead by a negligible fraction of a tick.

use crate::numerics::filters::Butterworth4;

/// f_t + L·Δf, Δf raw or through a 4th-order Butterworth low-pass.
#[derive(Debug, Clone)]
pub struct CouplingLead {
    lead_ticks: f64,
    last: f64,
    smoother: Option<Butterworth4>,
}

impl CouplingLead {
    /// No lead: the force passes unchanged.
    pub fn none() -> Self {
        CouplingLead {
            lead_ticks: 0.0,
            last: 0.0,
            smoother: None,
        }
    }

    /// The lead a config's `[substructure.coupling]` asks for (none when disabled).
    pub fn of_config(c: &crate::config::Config) -> Self {
        let coupling = &c.substructure.coupling;
        if coupling.enabled {
            Self::new(coupling.lead_ticks, coupling.lowpass_hz, c.test.fs_hz)
        } else {
            Self::none()
        }
    }

    /// A lead of `lead_ticks`, its change low-passed at `lowpass_hz` (0: raw) at rate `fs_hz`.
    pub fn new(lead_ticks: f64, lowpass_hz: f64, fs_hz: f64) -> Self {
        CouplingLead {
            lead_ticks,
            last: 0.0,
            smoother: (lowpass_hz > 0.0).then(|| Butterworth4::new(lowpass_hz, fs_hz)),
        }
    }

    /// The lead as a linear block from this tick's force to the force emitted.
    pub fn linear(&self) -> crate::numerics::block::LinearBlock {
        use crate::numerics::block::LinearBlock;
        use nalgebra::DMatrix;
        let one = || DMatrix::from_element(1, 1, 1.0);
        let mut change = LinearBlock::new(DMatrix::zeros(1, 1), one(), -one(), one());
        if let Some(lp) = &self.smoother {
            change = change.then(&lp.linear());
        }
        change
            .beside(&LinearBlock::identity(1))
            .outputs_as(&DMatrix::from_row_slice(1, 2, &[self.lead_ticks, 1.0]))
    }

    /// The force to emit for this tick's force `f`.
    #[inline]
    pub fn step(&mut self, f: f64) -> f64 {
        let mut change = f - self.last;
        self.last = f;
        if let Some(lp) = &mut self.smoother {
            change = lp.step(change);
        }
        f + self.lead_ticks * change
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::validate_lowpass;

    #[test]
    fn no_lead_passes_the_force_and_raw_lead_extrapolates_linearly() {
        let mut n = CouplingLead::none();
        let mut l = CouplingLead::new(0.5, 0.0, 4096.0);
        for k in 0..10 {
            let f = 2.0 * k as f64;
            assert_eq!(n.step(f), f);
            let got = l.step(f);
            if k > 0 {
                assert_eq!(got, f + 1.0); // half a tick of a ramp rising 2 per tick
            }
        }
    }

    #[test]
    fn smoothed_lead_extrapolates_a_ramp_and_smooths_a_kink() {
        // On a steady ramp the low-passed change settles to the ramp's own.
        let mut l = CouplingLead::new(1.0, 100.0, 4096.0);
        let mut out = 0.0;
        for k in 0..4096 {
            out = l.step(3.0 * k as f64);
        }
        assert!((out - 3.0 * 4096.0).abs() < 1e-6, "{out}");
        // A kink (slope 0 → 1) steps the raw lead by a whole tick's change; the smoothed lead's
        // step from one tick to the next stays far smaller.
        let mut raw = CouplingLead::new(1.0, 0.0, 4096.0);
        let mut smooth = CouplingLead::new(1.0, 100.0, 4096.0);
        let (mut worst_raw, mut worst_smooth) = (0.0f64, 0.0f64);
        let (mut pr, mut ps) = (0.0, 0.0);
        for k in 0..400 {
            let f = if k < 200 { 0.0 } else { (k - 200) as f64 };
            let (r, s) = (raw.step(f) - f, smooth.step(f) - f);
            worst_raw = worst_raw.max((r - pr).abs());
            worst_smooth = worst_smooth.max((s - ps).abs());
            (pr, ps) = (r, s);
        }
        assert_eq!(worst_raw, 1.0);
        assert!(worst_smooth < 0.1, "{worst_smooth}");
    }

    #[test]
    fn lowpass_above_nyquist_is_rejected() {
        assert!(validate_lowpass(3000.0, 4096.0).is_err());
        assert!(validate_lowpass(f64::NAN, 4096.0).is_err());
        assert!(validate_lowpass(0.0, 4096.0).is_ok());
    }
}
