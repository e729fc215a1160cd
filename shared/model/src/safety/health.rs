//! The online health checks: running J2, the tracking indicator, the AMBC's parameter growth.

use super::envelope::{Limit, Trip};
use crate::config::HealthSection;

/// Two sums over the last `n` ticks, updated in O(1) from a preallocated ring.
#[derive(Debug, Clone)]
struct Window {
    values: Vec<[f64; 2]>,
    sums: [f64; 2],
    next: usize,
    full: bool,
}

impl Window {
    fn new(n: usize) -> Self {
        Window {
            values: vec![[0.0; 2]; n.max(1)],
            sums: [0.0; 2],
            next: 0,
            full: false,
        }
    }

    #[inline]
    fn push(&mut self, v: [f64; 2]) {
        let old = self.values[self.next];
        for ((sum, x), o) in self.sums.iter_mut().zip(&v).zip(&old) {
            *sum += x - o;
        }
        self.values[self.next] = v;
        self.next += 1;
        if self.next == self.values.len() {
            self.next = 0;
            self.full = true;
            // Re-sum once per window, so rounding does not accumulate over a long test.
            self.sums = [0.0; 2];
            for v in &self.values {
                for (sum, x) in self.sums.iter_mut().zip(v) {
                    *sum += x;
                }
            }
        }
    }
}

/// The online health checks the controller runs every tick; each can be switched off.
#[derive(Debug, Clone)]
pub struct Health {
    s: HealthSection,
    a_ini: [f64; 4],
    j2: Window,
    ti: Window,
    last: Option<(f64, f64)>,
}

impl Health {
    /// The checks of a section at tick rate `fs_hz`; `a_ini` is what AMBC parameter growth is measured
    /// against.
    pub fn new(s: &HealthSection, fs_hz: f64, a_ini: [f64; 4]) -> Self {
        let n = (s.window_s * fs_hz).round().max(1.0) as usize;
        Health {
            s: s.clone(),
            a_ini,
            j2: Window::new(n),
            ti: Window::new(n),
            last: None,
        }
    }

    /// The running J2 over the window, %, once the window is full and the target moves enough.
    pub fn running_j2_pct(&self) -> Option<f64> {
        let [err2, target2] = self.j2.sums;
        (self.j2.full && self.target_moves()).then(|| 100.0 * (err2 / target2).sqrt())
    }

    /// The normalised tracking indicator over the window, in [-1, 1]: the signed area of the loop of
    /// measured against target force over the total area swept; negative when the measured force lags
    /// the target (the rig then feeds energy into the hybrid structure).
    pub fn tracking_indicator(&self) -> Option<f64> {
        let [area, swept] = self.ti.sums;
        (self.ti.full && swept > 0.0 && self.target_moves()).then(|| area / swept)
    }

    /// Whether the rms of x_t over the window reaches `min_rms_mm` (below it, noise only).
    fn target_moves(&self) -> bool {
        let n = self.j2.values.len() as f64;
        (self.j2.sums[1] / n).sqrt() >= self.s.min_rms_mm
    }

    /// One tick: target and measured displacement [x_t, x_p], target and measured force [f_t, f_m],
    /// the compensator's parameters A (their growth is checked only for an adaptive compensator).
    #[inline]
    pub fn step(
        &mut self,
        k: u64,
        [x_t, x_p]: [f64; 2],
        [f_t, f_m]: [f64; 2],
        a: &[f64; 4],
        adaptive: bool,
    ) -> Result<(), Trip> {
        let trip = |limit, value, bound| Trip {
            limit,
            tick: k,
            value,
            bound,
        };
        if adaptive && self.s.ambc_growth > 0.0 {
            for (ai, a0) in a.iter().zip(&self.a_ini) {
                let growth = ai.abs() / a0.abs().max(f64::MIN_POSITIVE);
                if !growth.is_finite() || growth > self.s.ambc_growth {
                    return Err(trip(Limit::AmbcParameters, growth, self.s.ambc_growth));
                }
            }
        }
        self.j2.push([(x_p - x_t).powi(2), x_t * x_t]);
        if let Some((ft0, fm0)) = self.last {
            let (dt, dm) = (f_t - ft0, f_m - fm0);
            self.ti
                .push([f_m * dt - f_t * dm, (f_m * dt).abs() + (f_t * dm).abs()]);
        }
        self.last = Some((f_t, f_m));
        if self.s.running_j2_pct > 0.0
            && let Some(j2) = self.running_j2_pct()
            && j2 > self.s.running_j2_pct
        {
            return Err(trip(Limit::RunningJ2, j2, self.s.running_j2_pct));
        }
        if self.s.tracking_indicator_min < 0.0
            && let Some(ti) = self.tracking_indicator()
            && ti < self.s.tracking_indicator_min
        {
            return Err(trip(
                Limit::TrackingIndicator,
                ti,
                self.s.tracking_indicator_min,
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    fn health(s: HealthSection) -> Health {
        Health::new(&s, 4096.0, [1.0, 0.02, 8e-5, 2e-7])
    }

    #[test]
    fn running_j2_trips_on_poor_tracking_and_not_on_good() {
        let s = HealthSection {
            running_j2_pct: 20.0,
            ..HealthSection::default()
        };
        let a = [1.0, 0.02, 8e-5, 2e-7];
        let mut h = health(s.clone());
        for k in 0..4096 * 3 {
            let x = (k as f64 * 0.01).sin();
            h.step(k, [x, 0.99 * x], [x, x], &a, true).unwrap();
        }
        assert!((h.running_j2_pct().unwrap() - 1.0).abs() < 0.01);
        let mut h = health(s);
        let tripped = (0..4096 * 3).find_map(|k| {
            let x = (k as f64 * 0.01).sin();
            h.step(k, [x, 0.5 * x], [x, x], &a, true).err()
        });
        assert_eq!(tripped.unwrap().limit, Limit::RunningJ2);
    }

    #[test]
    fn tracking_indicator_is_negative_for_a_lagging_force_and_trips() {
        let s = HealthSection {
            tracking_indicator_min: -0.3,
            ..HealthSection::default()
        };
        let a = [1.0, 0.02, 8e-5, 2e-7];
        let w = 2.0 * std::f64::consts::PI * 2.0 / 4096.0;
        let mut lead = health(s.clone());
        for k in 0..4096 * 2 {
            let t = k as f64 * w;
            lead.step(k, [t.sin(); 2], [t.sin(), (t + 0.1).sin()], &a, false)
                .unwrap();
        }
        assert!(lead.tracking_indicator().unwrap() > 0.0);
        let mut lag = health(s);
        let tripped = (0..4096 * 2).find_map(|k| {
            let t = k as f64 * w;
            lag.step(k, [t.sin(); 2], [t.sin(), (t - 0.8).sin()], &a, false)
                .err()
        });
        assert_eq!(tripped.unwrap().limit, Limit::TrackingIndicator);
    }

    #[test]
    fn ambc_growth_trips_only_for_an_adaptive_compensator() {
        let mut h = health(HealthSection::default());
        let grown = [1.0, 0.02 * 100.0, 8e-5, 2e-7];
        assert!(h.step(0, [0.0; 2], [0.0; 2], &grown, false).is_ok());
        let t = h.step(1, [0.0; 2], [0.0; 2], &grown, true).unwrap_err();
        assert_eq!(t.limit, Limit::AmbcParameters);
    }
}
