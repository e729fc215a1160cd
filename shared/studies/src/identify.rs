//! Identification of the rig (Eq 11): an open-loop chirp from 0.1 to 20 Hz, and a 3-pole, no-zero
//! model fitted to the measured frequency response, or refined in the time domain (output error).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x1};
use rths_model::config::Config;
use rths_model::evaluation::metrics::nrmse_pct;
use rths_model::numerics::lti::Discrete;
use rths_model::numerics::transfer::TransferFunction;
use rths_model::rig::{Command, Reading, Rig, RigFault, VirtualRig};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

/// The chirp experiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chirp {
    /// Start frequency, Hz.
    pub f0_hz: f64,
    /// End frequency, Hz.
    pub f1_hz: f64,
    /// Length, s.
    pub duration_s: f64,
    /// Amplitude of the command, mm.
    pub amplitude_mm: f64,
}

impl Default for Chirp {
    fn default() -> Self {
        Chirp {
            f0_hz: 0.1,
            f1_hz: 20.0,
            duration_s: 60.0,
            amplitude_mm: 1.0,
        }
    }
}

/// What an identification found.
#[derive(Debug, Clone)]
pub struct Identified {
    /// gain / (s³ + d2 s² + d1 s + d0).
    pub model: TransferFunction,
    /// Time-domain fit of the model's simulated response to the measured one, % (100 is perfect).
    pub fit_pct: f64,
}

/// Linear chirp command at each tick.
pub fn chirp_signal(c: &Chirp, fs_hz: f64) -> Vec<f64> {
    let n = (c.duration_s * fs_hz) as usize;
    let rate = (c.f1_hz - c.f0_hz) / c.duration_s;
    (0..n)
        .map(|k| {
            let t = k as f64 / fs_hz;
            c.amplitude_mm * (2.0 * std::f64::consts::PI * (c.f0_hz * t + 0.5 * rate * t * t)).sin()
        })
        .collect()
}

/// Drives the config's virtual rig open loop with `input` and returns its measured piston
/// displacement.
pub fn drive_rig(config: &Config, input: &[f64]) -> Vec<f64> {
    let mut rig = VirtualRig::new(config);
    input
        .iter()
        .map(|&x_c| {
            let y = rig.measure().x_p;
            rig.apply(x_c);
            y
        })
        .collect()
}

/// Drives any rig (a lab's actuator behind the UDP bridge too) open loop with `input`: armed first,
/// one command a tick, disarmed at the end whatever happened; its measured piston displacement.
pub fn drive(rig: &mut dyn Rig, input: &[f64]) -> Result<Vec<f64>, RigFault> {
    Ok(drive_readings(rig, input)?
        .iter()
        .map(|r| r.measurement.x_p)
        .collect())
}

/// [`drive`], every reading of each tick kept (the specimen's displacement and force too).
pub fn drive_readings(rig: &mut dyn Rig, input: &[f64]) -> Result<Vec<Reading>, RigFault> {
    let mut each = || -> Result<Vec<Reading>, RigFault> {
        rig.arm()?;
        let mut out = Vec::with_capacity(input.len());
        for (k, &x_c) in input.iter().enumerate() {
            let tick = k as u64;
            out.push(rig.measure(tick)?);
            rig.apply(&Command {
                tick,
                x_c,
                f_t: 0.0,
            })?;
        }
        Ok(out)
    };
    let out = each();
    rig.disarm();
    out
}

/// Fits gain/(s³ + d2 s² + d1 s + d0) to the response of `output` to `input` between `f_lo` and
/// `f_hi`: linear least squares on the spectra (Levy), re-weighted a few times by the previous
/// denominator (Sanathanan-Koerner) so that no frequency range dominates.
pub fn fit_three_poles(
    input: &[f64],
    output: &[f64],
    fs_hz: f64,
    f_lo: f64,
    f_hi: f64,
) -> TransferFunction {
    let n = input.len().min(output.len());
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let spectrum = |x: &[f64]| {
        let mut b: Vec<Complex<f64>> = x[..n].iter().map(|&v| Complex::new(v, 0.0)).collect();
        fft.process(&mut b);
        b
    };
    let (u, y) = (spectrum(input), spectrum(output));
    let bins: Vec<(f64, Complex<f64>)> = (1..n / 2)
        .map(|k| (k as f64 * fs_hz / n as f64, k))
        .filter(|(f, _)| (f_lo..=f_hi).contains(f))
        .map(|(f, k)| (2.0 * std::f64::consts::PI * f, y[k] / u[k]))
        .collect();
    let mut theta = [1.0, 1.0, 1.0, 1.0];
    let mut weights = vec![1.0; bins.len()];
    for _ in 0..6 {
        // Unknowns [b0, d0, d1, d2]: G (d0 + d1 s + d2 s²) - b0 = -G s³.
        let mut a = DMatrix::<f64>::zeros(2 * bins.len(), 4);
        let mut b = DVector::<f64>::zeros(2 * bins.len());
        for (i, ((w, g), wt)) in bins.iter().zip(&weights).enumerate() {
            let s = Complex::new(0.0, *w);
            let cols = [Complex::new(-1.0, 0.0), *g, *g * s, *g * s * s];
            let rhs = -*g * s * s * s;
            for (j, c) in cols.iter().enumerate() {
                a[(2 * i, j)] = c.re * wt;
                a[(2 * i + 1, j)] = c.im * wt;
            }
            b[2 * i] = rhs.re * wt;
            b[2 * i + 1] = rhs.im * wt;
        }
        // Scale the columns so the normal equations stay well conditioned (s³ spans 1e-3..1e7).
        let scale: Vec<f64> = (0..4).map(|j| a.column(j).norm().max(1e-300)).collect();
        for (j, sc) in scale.iter().enumerate() {
            a.column_mut(j).scale_mut(1.0 / sc);
        }
        let Some(x) = a.svd(true, true).solve(&b, 1e-14).ok() else {
            break;
        };
        theta = std::array::from_fn(|j| x[j] / scale[j]);
        weights = bins
            .iter()
            .map(|(w, _)| {
                let s = Complex::new(0.0, *w);
                1.0 / (s * s * s + s * s * theta[3] + s * theta[2] + theta[1]).norm()
            })
            .collect();
    }
    TransferFunction::new(vec![theta[0]], vec![1.0, theta[3], theta[2], theta[1]])
}

/// The response of a fitted model to `input`, simulated like the rig (RK4, input held per tick).
pub fn simulate_model(model: &TransferFunction, input: &[f64], fs_hz: f64) -> Vec<f64> {
    let m = model.monic();
    let (d2, d1, d0, g) = (m.den[1], m.den[2], m.den[3], m.num[0]);
    // Controllable canonical form: y = g x1.
    let a = Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -d0, -d1, -d2);
    let b = Matrix3x1::new(0.0, 0.0, 1.0);
    let step = Discrete::new(&a, &b, 1.0 / fs_hz, rths_model::config::Integrator::Rk4);
    let mut x = nalgebra::Vector3::zeros();
    input
        .iter()
        .map(|&u| {
            let y = g * x[0];
            step.step(&mut x, &nalgebra::Vector1::new(u));
            y
        })
        .collect()
}

/// Identifies the config's virtual rig with a chirp: the fitted model and its time-domain fit.
pub fn identify(config: &Config, chirp: &Chirp) -> Identified {
    let fs = config.test.fs_hz;
    let input = chirp_signal(chirp, fs);
    let output = drive_rig(config, &input);
    fit(&input, &output, fs, chirp)
}

/// Identifies `rig` (whatever it is) with a chirp at the config's tick rate.
pub fn identify_rig(
    config: &Config,
    chirp: &Chirp,
    rig: &mut dyn Rig,
) -> Result<Identified, RigFault> {
    let fs = config.test.fs_hz;
    let input = chirp_signal(chirp, fs);
    let output = drive(rig, &input)?;
    Ok(fit(&input, &output, fs, chirp))
}

/// Identifies `rig` with a chirp and gives both fits: the frequency-domain one of [`identify_rig`] and
/// its output-error refinement ([`refine_three_poles_output_error`], None when it cannot start).
pub fn identify_rig_both(
    config: &Config,
    chirp: &Chirp,
    rig: &mut dyn Rig,
) -> Result<(Identified, Option<Identified>), RigFault> {
    let (first, refined, _) = identify_rig_specimen(config, chirp, rig, true)?;
    Ok((first, refined))
}

/// Identifies `rig` with a chirp: the frequency-domain fit, its output-error refinement when
/// `output_error` (None when it cannot start), and the specimen's tangent stiffness over the same
/// chirp ([`tangent_stiffness`]).
pub fn identify_rig_specimen(
    config: &Config,
    chirp: &Chirp,
    rig: &mut dyn Rig,
    output_error: bool,
) -> Result<(Identified, Option<Identified>, TangentStiffness), RigFault> {
    let fs = config.test.fs_hz;
    let input = chirp_signal(chirp, fs);
    let readings = drive_readings(rig, &input)?;
    let output: Vec<f64> = readings.iter().map(|r| r.measurement.x_p).collect();
    let first = fit(&input, &output, fs, chirp);
    let refined = if output_error {
        refine_three_poles_output_error(&input, &output, fs, &first.model).map(|m| Identified {
            fit_pct: fit_pct(&m, &input, &output, fs),
            model: m,
        })
    } else {
        None
    };
    Ok((first, refined, tangent_stiffness(&readings)))
}

/// The specimen's stiffness as an identification chirp saw it: the slope of its force against its
/// displacement x_e while loading (|x_e| growing), over the small-amplitude part of the record
/// (|x_e| up to a quarter of its peak) and the large-amplitude part (half its peak and beyond). A
/// linear specimen shows its k_e in both, a softer spring its lower stiffness in both; a yielding one
/// far less at large amplitude than its k_e (near α·k_e once well past yield). The chirp must drive
/// the specimen past its yield to show it: behind the paper's compliance spring 1 mm of command
/// moves it 0.05 mm, below the 0.08 mm yield of configs/hysteretic.toml (3 mm is well past).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TangentStiffness {
    /// The slope over the small-amplitude part, kN/mm (NaN without enough points).
    pub small_kn_per_mm: f64,
    /// The slope over the large-amplitude part, kN/mm (NaN without enough points).
    pub large_kn_per_mm: f64,
    /// The peak |x_e|, mm.
    pub peak_x_e_mm: f64,
    /// The force the slopes are of: `f_r` (the specimen's restoring force, where the rig models it)
    /// or `f_m` (the load cell, whose reading holds the specimen's inertia and damping too).
    pub force: &'static str,
}

/// The [`TangentStiffness`] of a record's readings: within each stretch of loading ticks of a part,
/// the force and x_e less their means, so that a loop's shift between stretches is no slope.
pub fn tangent_stiffness(readings: &[Reading]) -> TangentStiffness {
    let x: Vec<f64> = readings.iter().map(|r| r.measurement.x_e).collect();
    let by_f_r = !readings.is_empty() && readings.iter().all(|r| r.f_r.is_finite());
    let f: Vec<f64> = readings
        .iter()
        .map(|r| if by_f_r { r.f_r } else { r.measurement.f_m })
        .collect();
    let peak = x
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0, |m: f64, v| m.max(v.abs()));
    // The direction of travel over ±16 ticks: the sensor noise does not flip it between samples.
    let m = 16;
    let loading = |k: usize| {
        k >= m && k + m < x.len() && x[k] * (x[k + m] - x[k - m]) > 0.0 && f[k].is_finite()
    };
    let slope = |part: &dyn Fn(f64) -> bool| {
        let (mut sxy, mut sxx) = (0.0, 0.0);
        let mut stretch: Vec<usize> = Vec::new();
        let mut flush = |stretch: &mut Vec<usize>| {
            if stretch.len() >= 3 {
                let n = stretch.len() as f64;
                let xm = stretch.iter().map(|&k| x[k]).sum::<f64>() / n;
                let fm = stretch.iter().map(|&k| f[k]).sum::<f64>() / n;
                for &k in stretch.iter() {
                    sxy += (x[k] - xm) * (f[k] - fm);
                    sxx += (x[k] - xm).powi(2);
                }
            }
            stretch.clear();
        };
        for (k, xk) in x.iter().enumerate() {
            if loading(k) && part(xk.abs()) {
                stretch.push(k);
            } else {
                flush(&mut stretch);
            }
        }
        flush(&mut stretch);
        if sxx > 0.0 { sxy / sxx } else { f64::NAN }
    };
    TangentStiffness {
        small_kn_per_mm: slope(&|a| a <= 0.25 * peak),
        large_kn_per_mm: slope(&|a| a >= 0.5 * peak),
        peak_x_e_mm: peak,
        force: if by_f_r { "f_r" } else { "f_m" },
    }
}

/// Which fit an identification's model is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fit {
    /// The 3-pole model fitted to the measured frequency response ([`fit_three_poles`]).
    FrequencyDomain,
    /// Its time-domain refinement ([`refine_three_poles_output_error`]).
    OutputError,
}

impl Fit {
    /// Its name in identified.toml's comment and on the console.
    pub fn name(self) -> &'static str {
        match self {
            Fit::FrequencyDomain => "the frequency-domain fit",
            Fit::OutputError => "the output-error refinement",
        }
    }
}

/// The model to keep of the two fits of [`identify_rig_both`]: the refinement when it fits the
/// record better (in the time domain), the frequency-domain fit otherwise; with which it is and the
/// other one, if any.
pub fn better_fit(
    first: Identified,
    refined: Option<Identified>,
) -> (Identified, Fit, Option<(Identified, Fit)>) {
    match refined {
        Some(r) if r.fit_pct > first.fit_pct => {
            (r, Fit::OutputError, Some((first, Fit::FrequencyDomain)))
        }
        Some(r) => (first, Fit::FrequencyDomain, Some((r, Fit::OutputError))),
        None => (first, Fit::FrequencyDomain, None),
    }
}

/// The 3-pole model of a chirp's response and its time-domain fit.
fn fit(input: &[f64], output: &[f64], fs: f64, chirp: &Chirp) -> Identified {
    let model = fit_three_poles(input, output, fs, chirp.f0_hz, chirp.f1_hz);
    Identified {
        fit_pct: fit_pct(&model, input, output, fs),
        model,
    }
}

/// The time-domain fit of `model`'s simulated response to the measured `output`, %.
fn fit_pct(model: &TransferFunction, input: &[f64], output: &[f64], fs: f64) -> f64 {
    let predicted = simulate_model(model, input, fs);
    let mean = output.iter().sum::<f64>() / output.len() as f64;
    let centred: Vec<f64> = output.iter().map(|y| y - mean).collect();
    let shifted: Vec<f64> = predicted.iter().map(|y| y - mean).collect();
    100.0 - nrmse_pct(&shifted, &centred)
}

/// The `[compensator.iff]` section of an identification, as TOML with its fit, which fit it is (and
/// the other one's fit, if any) and its IFF taps in a comment, ready to paste into a config.
pub fn identified_toml(
    found: &Identified,
    fit: Fit,
    other: Option<&(Identified, Fit)>,
    chirp: &Chirp,
    config: &Config,
) -> String {
    let m = found.model.monic();
    let taps = rths_model::control::compensator::Iff::new(&m, config.dt()).taps();
    let against = other.map_or(String::new(), |(o, f)| {
        format!("; {}: {:.3} %", f.name(), o.fit_pct)
    });
    format!(
        "# Identified by rths identify: chirp 0.1-20 Hz, {} s, {} mm; fit {:.3} % (paper: 99.97 %)\n\
         # The model: {}{against}\n\
         # IFF taps at {} Hz: 1e4*[{:.4}, {:.4}, {:.4}, {:.4}]\n[compensator.iff]\nmodel_gain = {:.6e}\nmodel_denominator = [1.0, {:.6e}, {:.6e}, {:.6e}]\n",
        chirp.duration_s,
        chirp.amplitude_mm,
        found.fit_pct,
        fit.name(),
        config.test.fs_hz,
        taps[0] / 1e4,
        taps[1] / 1e4,
        taps[2] / 1e4,
        taps[3] / 1e4,
        m.num[0],
        m.den[1],
        m.den[2],
        m.den[3]
    )
}

/// Refines a 3-pole, no-zero model gain/(s³ + d2 s² + d1 s + d0) in the time domain (output error,
/// as MATLAB's `tfest` does after its initial estimate): minimises Σ (y − ŷ)² over the record, ŷ the
/// model's simulated response to `input` from rest ([`simulate_model`]), by Levenberg-Marquardt on
/// the coefficients relative to `initial`'s, with forward-difference sensitivities.
///
/// None when `initial` is not 3-pole, no-zero, or has a zero coefficient (it sets the scale).
pub fn refine_three_poles_output_error(
    input: &[f64],
    output: &[f64],
    fs_hz: f64,
    initial: &TransferFunction,
) -> Option<TransferFunction> {
    let m0 = initial.monic();
    if m0.den.len() != 4 || m0.num.iter().rev().skip(1).any(|&c| c != 0.0) {
        return None;
    }
    let theta0 = [*m0.num.last()?, m0.den[1], m0.den[2], m0.den[3]];
    if theta0.iter().any(|&c| c == 0.0 || !c.is_finite()) {
        return None;
    }
    let n = input.len().min(output.len());
    let (input, output) = (&input[..n], &output[..n]);
    let model = |p: &[f64; 4]| {
        TransferFunction::new(
            vec![p[0] * theta0[0]],
            vec![1.0, p[1] * theta0[1], p[2] * theta0[2], p[3] * theta0[3]],
        )
    };
    let response = |p: &[f64; 4]| simulate_model(&model(p), input, fs_hz);
    let cost = |yhat: &[f64]| -> f64 {
        let c: f64 = yhat
            .iter()
            .zip(output)
            .map(|(a, b)| (a - b) * (a - b))
            .sum();
        if c.is_finite() { c } else { f64::INFINITY }
    };
    let mut p = [1.0; 4];
    let mut yhat = response(&p);
    let mut current = cost(&yhat);
    let mut lambda = 1e-3;
    const STEP: f64 = 1e-6;
    for _ in 0..100 {
        // Normal equations JᵀJ δ = −Jᵀr, accumulated without storing J.
        let columns: Vec<Vec<f64>> = (0..4)
            .map(|j| {
                let mut q = p;
                q[j] += STEP;
                response(&q)
                    .iter()
                    .zip(&yhat)
                    .map(|(a, b)| (a - b) / STEP)
                    .collect()
            })
            .collect();
        let mut jtj = nalgebra::Matrix4::<f64>::zeros();
        let mut jtr = nalgebra::Vector4::<f64>::zeros();
        for k in 0..n {
            let r = yhat[k] - output[k];
            for a in 0..4 {
                jtr[a] += columns[a][k] * r;
                for b in 0..4 {
                    jtj[(a, b)] += columns[a][k] * columns[b][k];
                }
            }
        }
        let mut improved = false;
        for _ in 0..12 {
            let mut damped = jtj;
            for a in 0..4 {
                damped[(a, a)] += lambda * jtj[(a, a)].max(1e-300);
            }
            let Some(delta) = damped.lu().solve(&(-jtr)) else {
                lambda *= 4.0;
                continue;
            };
            let trial: [f64; 4] = std::array::from_fn(|j| p[j] + delta[j]);
            let y_trial = response(&trial);
            let c = cost(&y_trial);
            if c < current {
                let gain = (current - c) / current.max(1e-300);
                (p, yhat, current) = (trial, y_trial, c);
                lambda = (lambda / 3.0).max(1e-12);
                improved = gain > 1e-12;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    Some(model(&p))
}

/// The time-domain 3-pole fit of a record: the frequency-domain fit between `f_lo` and `f_hi`
/// ([`fit_three_poles`]) refined by output error ([`refine_three_poles_output_error`]).
pub fn fit_three_poles_output_error(
    input: &[f64],
    output: &[f64],
    fs_hz: f64,
    f_lo: f64,
    f_hi: f64,
) -> Option<TransferFunction> {
    let initial = fit_three_poles(input, output, fs_hz, f_lo, f_hi);
    refine_three_poles_output_error(input, output, fs_hz, &initial)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> Config {
        Config::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{name}")),
        )
        .unwrap()
    }

    #[test]
    fn the_tangent_stiffness_of_a_softer_spring_is_its_stiffness_at_every_amplitude() {
        // A linear 5 kN/mm spring under a growing sine, through the load cell (no f_r): a lab's rig.
        let readings: Vec<Reading> = (0..20_000)
            .map(|k| {
                let t = f64::from(k) / 4096.0;
                let x = 0.02 * t * (2.0 * std::f64::consts::PI * 2.0 * t).sin();
                let mut r = Reading::default();
                r.measurement.x_e = x;
                r.measurement.f_m = 5.0 * x + 0.3;
                r.f_r = f64::NAN;
                r
            })
            .collect();
        let t = tangent_stiffness(&readings);
        assert_eq!(t.force, "f_m");
        assert!((t.small_kn_per_mm - 5.0).abs() < 1e-6, "{t:?}");
        assert!((t.large_kn_per_mm - 5.0).abs() < 1e-6, "{t:?}");
        // Softening with amplitude (a yielding law's shape): the large-amplitude slope is lower.
        let soft: Vec<Reading> = readings
            .iter()
            .map(|r| {
                let mut r = *r;
                let x = r.measurement.x_e;
                r.f_r = 5.0 * 0.1 * (x / 0.1).tanh();
                r
            })
            .collect();
        let t = tangent_stiffness(&soft);
        assert_eq!(t.force, "f_r");
        assert!(t.large_kn_per_mm < 0.8 * t.small_kn_per_mm, "{t:?}");
    }

    #[test]
    fn the_better_fit_is_kept_and_identified_toml_names_it_beside_the_other() {
        let model = |g: f64| Identified {
            model: TransferFunction::new(vec![g], vec![1.0, 436.7, 1.083e5, 4.875e6]),
            fit_pct: 0.0,
        };
        let (mut freq, mut oe) = (model(4.875e6), model(4.9e6));
        (freq.fit_pct, oe.fit_pct) = (99.206, 99.977);
        let (kept, fit, other) = better_fit(freq.clone(), Some(oe.clone()));
        assert_eq!((kept.fit_pct, fit), (99.977, Fit::OutputError));
        let c = shipped("paper.toml");
        let text = identified_toml(&kept, fit, other.as_ref(), &Chirp::default(), &c);
        assert!(text.contains("fit 99.977 %"), "{text}");
        assert!(
            text.contains(
                "# The model: the output-error refinement; the frequency-domain fit: 99.206 %"
            ),
            "{text}"
        );
        assert!(text.contains("model_gain = 4.900000e6"), "{text}");
        // A refinement that fits worse is not kept; none at all leaves the frequency-domain fit.
        oe.fit_pct = 98.0;
        let (kept, fit, _) = better_fit(freq.clone(), Some(oe));
        assert_eq!((kept.fit_pct, fit), (99.206, Fit::FrequencyDomain));
        let (kept, fit, other) = better_fit(freq, None);
        assert_eq!((kept.fit_pct, fit), (99.206, Fit::FrequencyDomain));
        assert!(other.is_none());
        let text = identified_toml(&kept, fit, None, &Chirp::default(), &c);
        assert!(
            text.contains("# The model: the frequency-domain fit\n"),
            "{text}"
        );
    }

    #[test]
    fn the_output_error_refinement_fits_both_plants_better_than_the_frequency_fit() {
        let chirp = Chirp {
            duration_s: 30.0,
            ..Chirp::default()
        };
        for (name, at_least) in [("paper.toml", 99.9), ("benchmark-case1.toml", 96.0)] {
            let c = shipped(name);
            let mut rig = rths_model::tick::virtual_rig(&c);
            let (first, refined) = identify_rig_both(&c, &chirp, rig.as_mut()).unwrap();
            let refined = refined.unwrap();
            eprintln!(
                "{name}: frequency fit {:.3} %, output error {:.3} %",
                first.fit_pct, refined.fit_pct
            );
            assert!(refined.fit_pct >= first.fit_pct, "{name}");
            assert!(refined.fit_pct > at_least, "{name}: {}", refined.fit_pct);
        }
    }

    #[test]
    fn a_known_third_order_model_is_recovered() {
        let truth = TransferFunction::new(vec![4.875e6], vec![1.0, 436.7, 1.083e5, 4.875e6]);
        let fs = 4096.0;
        let input = chirp_signal(
            &Chirp {
                duration_s: 30.0,
                ..Chirp::default()
            },
            fs,
        );
        let output = simulate_model(&truth, &input, fs);
        let fitted = fit_three_poles(&input, &output, fs, 0.1, 20.0);
        for f in [0.5, 2.0, 8.0, 15.0] {
            let (a, b) = (fitted.at_hz(f), truth.at_hz(f));
            assert!(
                (a / b - 1.0).norm() < 0.02,
                "{f} Hz: {a} vs {b}; fitted {fitted:?}"
            );
        }
    }

    /// Each pole of `truth` has a pole of `fitted` within `tol` of its modulus.
    fn poles_within(fitted: &TransferFunction, truth: &TransferFunction, tol: f64) -> bool {
        truth.poles().iter().all(|p| {
            fitted
                .poles()
                .iter()
                .any(|q| (q - p).norm() < tol * p.norm())
        })
    }

    #[test]
    fn the_output_error_fit_recovers_a_known_three_pole_system_from_a_noisy_record() {
        use rand::{RngExt, SeedableRng};
        // The bare actuator of docs/model.md (Eq 18): a real pole at −66 and a pair at −179.5 ± 210j.
        let truth = TransferFunction::new(vec![5.035e6], vec![1.0, 425.0, 1.0e5, 5.035e6]);
        let fs = 4096.0;
        let input = chirp_signal(
            &Chirp {
                duration_s: 20.0,
                ..Chirp::default()
            },
            fs,
        );
        // The record: the truth stepped exactly (zero-order hold, not the fit's RK4) plus 1 % noise.
        let m = truth.monic();
        let a = Matrix3::new(
            0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -m.den[3], -m.den[2], -m.den[1],
        );
        let b = Matrix3x1::new(0.0, 0.0, 1.0);
        let step = Discrete::new(&a, &b, 1.0 / fs, rths_model::config::Integrator::Zoh);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        // Uniform on ±a has rms a/√3: 0.0122 gives 0.00707 mm, 1 % of the 0.707 mm rms chirp.
        let a_noise = 0.0122;
        let mut x = nalgebra::Vector3::zeros();
        let output: Vec<f64> = input
            .iter()
            .map(|&u| {
                let y = m.num[0] * x[0] + a_noise * (2.0 * rng.random::<f64>() - 1.0);
                step.step(&mut x, &nalgebra::Vector1::new(u));
                y
            })
            .collect();
        // From a start 20-30 % off in every coefficient, the poles come back within 1 %.
        let start = TransferFunction::new(vec![6.0e6], vec![1.0, 320.0, 1.3e5, 6.2e6]);
        assert!(!poles_within(&start, &truth, 0.05));
        let refined = refine_three_poles_output_error(&input, &output, fs, &start).unwrap();
        assert!(
            poles_within(&refined, &truth, 0.01),
            "{:?} vs {:?}",
            refined.poles(),
            truth.poles()
        );
        // Started from the frequency-domain fit, likewise.
        let fitted = fit_three_poles_output_error(&input, &output, fs, 0.1, 20.0).unwrap();
        assert!(poles_within(&fitted, &truth, 0.01), "{:?}", fitted.poles());
        // A model with a zero is not what this fits.
        let zero = TransferFunction::new(vec![1.0, 2.0], vec![1.0, 3.0, 3.0, 1.0]);
        assert!(refine_three_poles_output_error(&input, &output, fs, &zero).is_none());
    }
}
