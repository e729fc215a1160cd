//! Traces the AMBC's adaptation over a long test: each second the adapted parameters A/A_ini, the
//! target's rms and the largest step gain μ = Σ dt·Γᵢ·x̃ᵢ²/(1 + x̃·x̃) of the gradient law (the
//! a-posteriori error contracts by 1 - μ: above 2 the discrete law overshoots and grows), and the
//! last ticks before a stop in detail. With `max_step_gain` set, μ is the step gain the law applies.
//!
//! `cargo run --release -p rths-model --example ambc_trace -- CONFIG [RECORD] [--force-tracking]`

use rths_model::config::Config;
use rths_model::control::compensator::a_ini;
use rths_model::numerics::filters::{BackwardDifferences, Butterworth4};
use rths_model::rig::Command;
use rths_model::tick::virtual_test::{VirtualTest, ground_motion};
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(config) = args.first() else {
        eprintln!("usage: ambc_trace CONFIG [RECORD] [--force-tracking]");
        std::process::exit(2);
    };
    let mut c = match Config::load(&PathBuf::from(config)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    if let Some(r) = args.get(1).filter(|a| !a.starts_with("--")) {
        c.ground_motion.record = std::fs::canonicalize(r).unwrap_or_else(|_| PathBuf::from(r));
    }
    if args.iter().any(|a| a == "--force-tracking") {
        c.enable_force_tracking(true);
    }
    let ag = match ground_motion(&c) {
        Ok(ag) => ag,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let fs = c.test.fs_hz;
    let dt = 1.0 / fs;
    let a0 = a_ini(&c.actuator);
    let dt_gamma = c.compensator.ambc.log10_gamma.map(|g| dt * 10f64.powf(g));
    let max_step_gain = c.compensator.ambc.max_step_gain;
    let mut filter = Butterworth4::new(c.compensator.ambc.filter_cutoff_hz, fs);
    let mut diff = BackwardDifferences::new(dt);
    let mut test = VirtualTest::new(&c);
    let _ = test.plant.rig_mut().arm();
    let per_s = fs as usize;
    let (mut mu_max, mut mu_sum, mut xt2, mut over2) = (0.0f64, 0.0, 0.0, 0usize);
    let mut mu_share = [0.0f64; 4];
    let mut last: std::collections::VecDeque<String> = Default::default();
    println!(
        "t_s,xt_rms_mm,mu_max,mu_mean,ticks_mu_over_2,r0,r1,r2,r3,share0,share1,share2,share3"
    );
    for (k, &g) in ag.iter().enumerate() {
        let reading = match test.plant.measure(k as u64) {
            Ok(r) => r,
            Err(e) => {
                println!("# stop at tick {k} ({:.4} s): {e:?}", k as f64 * dt);
                break;
            }
        };
        let xm = diff.push(filter.step(reading.measurement.x_p));
        let weighted: f64 = (0..4).map(|i| dt_gamma[i] * xm[i] * xm[i]).sum();
        let mut norm = 1.0 + xm.iter().map(|v| v * v).sum::<f64>();
        if max_step_gain > 0.0 {
            norm = norm.max(weighted / max_step_gain);
        }
        let terms: [f64; 4] = std::array::from_fn(|i| dt_gamma[i] * xm[i] * xm[i] / norm);
        let mu: f64 = terms.iter().sum();
        let t = test.substructure.tick(g, &reading);
        let cmd = match test.control.tick(k as u64, &t) {
            Ok(cmd) => cmd,
            Err(e) => {
                println!("# stop at tick {k} ({:.4} s): {e:?}", k as f64 * dt);
                break;
            }
        };
        mu_max = mu_max.max(mu);
        mu_sum += mu;
        if mu > 2.0 {
            over2 += 1;
        }
        for i in 0..4 {
            mu_share[i] = mu_share[i].max(terms[i]);
        }
        xt2 += cmd.x_t * cmd.x_t;
        last.push_back(format!(
            "{:.6},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4},mu={:.3},xm=[{:.4},{:.3},{:.1},{:.0}]",
            k as f64 * dt,
            cmd.x_t,
            cmd.x_c,
            cmd.a[0] / a0[0],
            cmd.a[1] / a0[1],
            cmd.a[2] / a0[2],
            cmd.a[3] / a0[3],
            mu,
            xm[0],
            xm[1],
            xm[2],
            xm[3]
        ));
        if last.len() > 60 {
            last.pop_front();
        }
        if (k + 1) % per_s == 0 {
            println!(
                "{},{:.4},{:.3},{:.4},{},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3},{:.3}",
                (k + 1) / per_s,
                (xt2 / per_s as f64).sqrt(),
                mu_max,
                mu_sum / per_s as f64,
                over2,
                cmd.a[0] / a0[0],
                cmd.a[1] / a0[1],
                cmd.a[2] / a0[2],
                cmd.a[3] / a0[3],
                mu_share[0],
                mu_share[1],
                mu_share[2],
                mu_share[3]
            );
            (mu_max, mu_sum, xt2, over2) = (0.0, 0.0, 0.0, 0);
            mu_share = [0.0; 4];
        }
        if let Err(e) = test.plant.apply(&Command {
            tick: k as u64,
            x_c: cmd.x_c,
            f_t: t.target.f_t,
        }) {
            println!("# stop at tick {k}: {e:?}");
            break;
        }
    }
    for l in last {
        println!("# {l}");
    }
}
