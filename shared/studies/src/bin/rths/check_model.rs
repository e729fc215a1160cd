//! `rths check-model`: the model checks, and the Bode plot of Fig 6.

use crate::error::ToolError;
use rths_model::config::Config;
use rths_model::preflight::model_check::ModelCheck;
use std::path::PathBuf;

/// The options of `rths check-model`.
#[derive(clap::Args)]
pub struct Args {
    /// The test config (TOML).
    #[arg(long, default_value = "configs/paper.toml")]
    pub config: PathBuf,
    /// Also draw the Bode plot of Fig 6 (bode.png, bode.svg) into this directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Prints the checks of the config and draws the Bode plot if asked.
pub fn run(a: &Args) -> Result<(), ToolError> {
    let config = Config::load(&a.config)?;
    for w in config.warnings() {
        tracing::warn!("{w}");
    }
    if config.partition.is_displacement() {
        // The force-based checks (spring, Eq 10, the target-force rule) do not apply.
        out!("{}", displacement_report(&config));
    } else {
        out!("{}", ModelCheck::new(&config).report());
    }
    let started = std::time::Instant::now();
    let p = rths_model::preflight::stability::predict(&config);
    outln!(
        "\nThe hybrid loop, predicted before arming ({:?}, {} states, {:.2} s):\n  {}",
        config.compensator.kind,
        p.states,
        started.elapsed().as_secs_f64(),
        p.line()
    );
    if config.partition.is_displacement() {
        return Ok(());
    }
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).map_err(ToolError::io(format!("create {}", dir.display())))?;
        rths_studies::bode::draw_fig6(&config, &dir.join("bode")).map_err(ToolError::Figure)?;
        outln!("\nBode plot: {}", dir.join("bode.png").display());
    }
    Ok(())
}

/// The checks of a displacement-based config (docs/model.md §8): the reference, the partition, the
/// benchmark plant stepped against its transfer function, the compensators' model.
fn displacement_report(c: &Config) -> String {
    use rths_model::numerics::transfer::TransferFunction;
    use rths_model::silva2020::{DisplacementPlant, PlantParameters};
    use rths_model::structure::Structure;
    use rths_model::substructure::DisplacementSubstructure;
    use std::fmt::Write as _;
    let mut r = String::new();
    let s = Structure::from_section(&c.structure);
    let f: Vec<String> = s
        .natural_frequencies_hz()
        .iter()
        .map(|f| format!("{f:.3}"))
        .collect();
    let i = c.structure.interface();
    let _ = writeln!(
        r,
        "Displacement-based test. Reference structure: {} DOFs, specimen at DOF {}; natural frequencies [Hz]: {}",
        s.dofs(),
        i + 1,
        f.join(" ")
    );
    let ns = DisplacementSubstructure::new(c);
    let [me, ce, ke] = ns.specimen;
    let back = |a: &nalgebra::DMatrix<f64>, v: f64, full: &nalgebra::DMatrix<f64>| {
        let mut a = a.clone();
        a[(i, i)] += v;
        (a - full).amax() / full.amax()
    };
    let _ = writeln!(
        r,
        "Numerical substructure (MN, CN, KN) + specimen (me {me:e}, ce {ce:e}, ke {ke}) = reference M, C, K: \
         largest relative mismatch {:.1e}, {:.1e}, {:.1e}",
        back(&ns.mn, me, &s.m),
        back(&ns.cn, ce, &s.c),
        back(&ns.kn, ke, &s.k)
    );
    let p = PlantParameters::of_config(c);
    let plant = DisplacementPlant::new(&p, c.dt(), c.test.integrator);
    let tf = p.transfer_function();
    let iff = &c.compensator.iff;
    let model = TransferFunction::new(vec![iff.model_gain], iff.model_denominator.to_vec());
    let _ = writeln!(
        r,
        "\nBenchmark plant x/u (force limit {} kN): stepped at {} Hz, its transfer function, the IFF model",
        p.force_limit_kn, c.test.fs_hz
    );
    let _ = writeln!(
        r,
        "  f [Hz]   |stepped|  phase [°]      |TF|  phase [°]   |model|  phase [°]"
    );
    for f in [0.1, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0] {
        let (d, g, m) = (plant.response_at_hz(f), tf.at_hz(f), model.at_hz(f));
        let _ = writeln!(
            r,
            "  {f:6.2}  {:9.4}  {:9.2}  {:9.4}  {:9.2}  {:8.4}  {:9.2}",
            d.norm(),
            d.arg().to_degrees(),
            g.norm(),
            g.arg().to_degrees(),
            m.norm(),
            m.arg().to_degrees()
        );
    }
    let a = rths_model::control::compensator::a_ini_of(c);
    let _ = writeln!(
        r,
        "\nAMBC A_ini = [{:.6}, {:.4e}, {:.4e}, {:.4e}]",
        a[0], a[1], a[2], a[3]
    );
    r
}
