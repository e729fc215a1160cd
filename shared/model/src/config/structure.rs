//! `[structure]`: the lab's building, as a shear building of any number of stories or as matrices
//! read from files (FE exports), with its damping rule, the ground-load (influence) vector, the
//! interface DOF where the physical specimen sits, and the modal truncation of large models.
//! Units: kN, mm, s.

use crate::config::HysteresisSection;
use crate::config::matrix_file;
use crate::error::InputError;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The reference structure's section of the config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct StructureSection {
    /// Shear building: floor masses m1..mN, kN·s²/mm.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mass_kn_s2_per_mm: Vec<f64>,
    /// Shear building: story stiffnesses k1..kN (story 1 with the wall in the paper's case), kN/mm.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stiffness_kn_per_mm: Vec<f64>,
    /// Matrix form: the mass matrix file (CSV or `.mtx`, relative to the config), kN·s²/mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_matrix_kn_s2_per_mm: Option<PathBuf>,
    /// Matrix form: the stiffness matrix file, kN/mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_matrix_kn_per_mm: Option<PathBuf>,
    /// Matrix form: the damping matrix file, kN·s/mm (else a damping rule below).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_matrix_kn_s_per_mm: Option<PathBuf>,
    /// Matrix form: the files' units, `kn-mm-s` (the keys' units, the default) or `si` (kg, N/m,
    /// N·s/m, as FE exports and the RTHS benchmark's cases give them; scaled by 1e-6 on reading).
    #[serde(default, skip_serializing_if = "MatrixUnits::is_default")]
    pub matrix_units: MatrixUnits,
    /// Modal damping ratios (0.0031 = 0.31 %) of the first modes; later modes take the last one.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub damping_ratio: Vec<f64>,
    /// Rayleigh damping C = α M + β K: α, 1/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rayleigh_alpha_per_s: Option<f64>,
    /// Rayleigh damping: β, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rayleigh_beta_s: Option<f64>,
    /// Matrix form: the influence vector ι file (N values, dimensionless); the ground load is
    /// p = -M ι ẍg, ι = 1 when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub influence_vector: Option<PathBuf>,
    /// The DOF (1-based) where the physical specimen acts, between it and the reaction frame.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub interface_dof: usize,
    /// Modal truncation: the numerical substructure and the reference keep the modes below this
    /// frequency, with a static correction for the rest (absent: the exact dense model), Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truncation_hz: Option<f64>,
    /// Bouc-Wen stories of a shear building (`[[structure.hysteresis]]`, docs/model.md §10a): each
    /// story listed carries the law on its drift in place of its linear spring (absent: all linear).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hysteresis: Vec<StoryHysteresis>,
    /// The matrix files' contents, read once when the config is loaded.
    #[serde(skip)]
    pub matrices: Option<Arc<LoadedMatrices>>,
}

/// One hysteretic story of a shear building: the Bouc-Wen law on its inter-story drift
/// d = x_j − x_(j−1), f = α·k_j·d + (1 − α)·k_j·z, with k_j the story's stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoryHysteresis {
    /// The story, 1-based as in `stiffness_kn_per_mm` (story j between floors j − 1 and j, floor 0
    /// the ground).
    pub story: usize,
    /// Post-yield to elastic stiffness ratio α (1: linear).
    pub alpha: f64,
    /// A, dimensionless.
    #[serde(default = "one_f64")]
    pub a: f64,
    /// β, mm^−n.
    pub beta_per_mm_n: f64,
    /// γ, mm^−n.
    pub gamma_per_mm_n: f64,
    /// The exponent n, dimensionless.
    pub n: f64,
}

fn one_f64() -> f64 {
    1.0
}

impl StoryHysteresis {
    /// The law's parameters as the specimen's section holds them.
    pub fn law(&self) -> HysteresisSection {
        HysteresisSection {
            alpha: self.alpha,
            a: self.a,
            beta_per_mm_n: self.beta_per_mm_n,
            gamma_per_mm_n: self.gamma_per_mm_n,
            n: self.n,
        }
    }
}

/// The units a structure's matrix files are written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MatrixUnits {
    /// kN·s²/mm, kN/mm, kN·s/mm: the project's units.
    #[default]
    KnMmS,
    /// kg, N/m, N·s/m.
    Si,
}

impl MatrixUnits {
    /// Whether these are the project's own units (then the key is not written out).
    pub fn is_default(&self) -> bool {
        *self == MatrixUnits::KnMmS
    }

    /// The factor to kN, mm, s of mass, stiffness and damping alike (1 kg = 1e-6 kN·s²/mm).
    pub fn factor(self) -> f64 {
        match self {
            MatrixUnits::KnMmS => 1.0,
            MatrixUnits::Si => 1e-6,
        }
    }
}

fn one() -> usize {
    1
}

fn is_one(v: &usize) -> bool {
    *v == 1
}

/// The matrices of the matrix form, as read.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedMatrices {
    /// M.
    pub m: DMatrix<f64>,
    /// K.
    pub k: DMatrix<f64>,
    /// C, when given as a file.
    pub c: Option<DMatrix<f64>>,
    /// ι, when given as a file.
    pub influence: Option<DVector<f64>>,
}

/// How C is made.
#[derive(Debug, Clone, PartialEq)]
pub enum Damping<'a> {
    /// Modal ratios of the first modes (later modes take the last).
    Modal(&'a [f64]),
    /// C = α M + β K.
    Rayleigh(f64, f64),
    /// C as given.
    Matrix(&'a DMatrix<f64>),
}

/// Relative tolerance of "symmetric": round-off of an FE export, not a modelling choice.
pub const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// The range of a story's mass or stiffness and of the largest entry of M, K or C, in kN, mm, s: a
/// gram is 1e-9 kN·s²/mm and 1 N/m 1e-6 kN/mm, so the bounds leave room for any structure while
/// keeping the dense algebra (determinants, inverses, products of M⁻¹ and K) within f64's range.
pub const MAGNITUDE_RANGE: (f64, f64) = (1e-20, 1e20);

/// The smallest diagonal entry of M relative to its largest: below it a DOF is massless for the
/// dense integration (M⁻¹ would be dominated by round-off), whatever the units.
pub const MASS_RATIO_MIN: f64 = 1e-12;

impl StructureSection {
    /// Whether the structure is given as matrix files.
    pub fn is_matrix_form(&self) -> bool {
        self.mass_matrix_kn_s2_per_mm.is_some() || self.stiffness_matrix_kn_per_mm.is_some()
    }

    /// Number of DOFs.
    pub fn dofs(&self) -> usize {
        match &self.matrices {
            Some(m) => m.m.nrows(),
            None => self.mass_kn_s2_per_mm.len(),
        }
    }

    /// The diagonal mass of DOF `i`, kN·s²/mm (call after [`StructureSection::load_files`]).
    pub fn mass_at(&self, i: usize) -> f64 {
        match &self.matrices {
            Some(m) => m.m[(i, i)],
            None => self.mass_kn_s2_per_mm[i],
        }
    }

    /// The interface DOF, 0-based.
    pub fn interface(&self) -> usize {
        self.interface_dof.saturating_sub(1)
    }

    /// The damping rule (call after [`StructureSection::validate`]).
    pub fn damping(&self) -> Damping<'_> {
        if let Some(c) = self.matrices.as_ref().and_then(|m| m.c.as_ref()) {
            Damping::Matrix(c)
        } else if self.damping_ratio.is_empty() {
            Damping::Rayleigh(
                self.rayleigh_alpha_per_s.unwrap_or(0.0),
                self.rayleigh_beta_s.unwrap_or(0.0),
            )
        } else {
            Damping::Modal(&self.damping_ratio)
        }
    }

    /// Makes the file paths absolute against `base` (the config's directory) and reads them.
    pub fn load_files(&mut self, base: &Path) -> Result<(), InputError> {
        if !self.is_matrix_form() && self.damping_matrix_kn_s_per_mm.is_none() {
            return Ok(());
        }
        let resolve = |p: &mut Option<PathBuf>| {
            if let Some(p) = p {
                *p = crate::config::absolute(&base.join(&*p));
            }
        };
        resolve(&mut self.mass_matrix_kn_s2_per_mm);
        resolve(&mut self.stiffness_matrix_kn_per_mm);
        resolve(&mut self.damping_matrix_kn_s_per_mm);
        resolve(&mut self.influence_vector);
        let need = |p: &Option<PathBuf>, key: &str| {
            p.clone().ok_or_else(|| {
                InputError::invalid(
                    format!("structure.{key}"),
                    "(missing)",
                    "the matrix form needs both mass_matrix_kn_s2_per_mm and stiffness_matrix_kn_per_mm",
                )
            })
        };
        let mp = need(&self.mass_matrix_kn_s2_per_mm, "mass_matrix_kn_s2_per_mm")?;
        let kp = need(
            &self.stiffness_matrix_kn_per_mm,
            "stiffness_matrix_kn_per_mm",
        )?;
        let scale = self.matrix_units.factor();
        let c = match &self.damping_matrix_kn_s_per_mm {
            Some(p) => Some(matrix_file::read(p)? * scale),
            None => None,
        };
        let influence = match &self.influence_vector {
            Some(p) => {
                let v = matrix_file::read(p)?;
                if v.ncols() != 1 && v.nrows() != 1 {
                    return Err(InputError::Matrix {
                        path: p.clone(),
                        line: None,
                        message: format!("is {} x {}, not a vector", v.nrows(), v.ncols()),
                    });
                }
                Some(DVector::from_iterator(v.len(), v.iter().copied()))
            }
            None => None,
        };
        self.matrices = Some(Arc::new(LoadedMatrices {
            m: matrix_file::read(&mp)? * scale,
            k: matrix_file::read(&kp)? * scale,
            c,
            influence,
        }));
        Ok(())
    }

    /// Checks the section and, for the matrix form, the model the files give: square and matching
    /// sizes, symmetric M and K, M positive definite, K restraining the structure, the damping rule,
    /// the interface DOF. The first problem is returned as one line naming the key or file.
    pub fn validate(&self) -> Result<(), InputError> {
        let arrays = !self.mass_kn_s2_per_mm.is_empty() || !self.stiffness_kn_per_mm.is_empty();
        if arrays && self.is_matrix_form() {
            return Err(InputError::invalid(
                "structure",
                "story arrays and matrix files",
                "give a shear building (mass_kn_s2_per_mm, stiffness_kn_per_mm) or matrix files, not both",
            ));
        }
        let n = if self.is_matrix_form() {
            self.validate_matrices()?
        } else {
            self.validate_arrays()?
        };
        self.validate_damping(n)?;
        if self.interface_dof == 0 || self.interface_dof > n {
            return Err(InputError::invalid(
                "structure.interface_dof",
                self.interface_dof,
                format!("must be a DOF of the structure, 1 to {n}"),
            ));
        }
        if let Some(f) = self.truncation_hz
            && !(f.is_finite() && f > 0.0)
        {
            return Err(InputError::invalid(
                "structure.truncation_hz",
                f,
                "must be a positive frequency",
            ));
        }
        self.validate_hysteresis(n)
    }

    /// The hysteretic stories: each law checked (naming `structure.hysteresis[i].key`), each story
    /// one of the building's, listed once, not the physical specimen's; a shear building only.
    fn validate_hysteresis(&self, n: usize) -> Result<(), InputError> {
        if self.hysteresis.is_empty() {
            return Ok(());
        }
        if self.is_matrix_form() {
            return Err(InputError::invalid(
                "structure.hysteresis",
                "(present)",
                "needs a shear building (mass_kn_s2_per_mm, stiffness_kn_per_mm): a structure from \
                 matrix files has no stories to carry the law",
            ));
        }
        for (i, h) in self.hysteresis.iter().enumerate() {
            let key = format!("structure.hysteresis[{i}]");
            if h.story == 0 || h.story > n {
                return Err(InputError::invalid(
                    format!("{key}.story"),
                    h.story,
                    format!("must be a story of the building, 1 to {n}"),
                ));
            }
            if h.story == self.interface_dof {
                return Err(InputError::invalid(
                    format!("{key}.story"),
                    h.story,
                    format!(
                        "is the interface story (structure.interface_dof = {}): the physical \
                         specimen is that story in the rig; give its hysteresis in \
                         [specimen.hysteresis]",
                        self.interface_dof
                    ),
                ));
            }
            if let Some(j) = self.hysteresis[..i].iter().position(|o| o.story == h.story) {
                return Err(InputError::invalid(
                    format!("{key}.story"),
                    h.story,
                    format!("is listed twice (also structure.hysteresis[{j}])"),
                ));
            }
            h.law().validate(&key)?;
        }
        Ok(())
    }

    /// The stories that are hysteretic (α < 1), in the order listed.
    pub fn hysteretic_stories(&self) -> impl Iterator<Item = &StoryHysteresis> {
        self.hysteresis.iter().filter(|h| !h.law().is_linear())
    }

    fn validate_arrays(&self) -> Result<usize, InputError> {
        let (m, k) = (&self.mass_kn_s2_per_mm, &self.stiffness_kn_per_mm);
        if m.len() < 2 {
            return Err(InputError::invalid(
                "structure.mass_kn_s2_per_mm",
                format!("{} values", m.len()),
                "a shear building needs at least 2 stories (or give matrix files)",
            ));
        }
        if m.len() > matrix_file::MAX_DOFS {
            return Err(InputError::invalid(
                "structure.mass_kn_s2_per_mm",
                format!("{} values", m.len()),
                format!(
                    "a structure has at most {} DOFs (the dense model's memory and eigen-decomposition, and the 4096 Hz tick)",
                    matrix_file::MAX_DOFS
                ),
            ));
        }
        if k.len() != m.len() {
            return Err(InputError::invalid(
                "structure.stiffness_kn_per_mm",
                format!("{} values", k.len()),
                format!("must have one per story, as mass_kn_s2_per_mm: {}", m.len()),
            ));
        }
        for (key, values) in [("mass_kn_s2_per_mm", m), ("stiffness_kn_per_mm", k)] {
            for (i, v) in values.iter().enumerate() {
                let key = format!("structure.{key}[{i}]");
                if !v.is_finite() {
                    return Err(InputError::invalid(key, v, "must be a finite number"));
                }
                if *v <= 0.0 {
                    return Err(InputError::invalid(key, v, "must be positive"));
                }
                let (lo, hi) = MAGNITUDE_RANGE;
                if !(lo..=hi).contains(v) {
                    return Err(InputError::invalid(
                        key,
                        format!("{v:e}"),
                        format!("must be between {lo:e} and {hi:e} (kN, mm, s)"),
                    ));
                }
            }
        }
        if self.influence_vector.is_some() {
            return Err(InputError::invalid(
                "structure.influence_vector",
                "(given)",
                "belongs to the matrix form; a shear building's ground load is M·1",
            ));
        }
        Ok(m.len())
    }

    fn validate_matrices(&self) -> Result<usize, InputError> {
        let Some(mats) = &self.matrices else {
            return Err(InputError::invalid(
                "structure.mass_matrix_kn_s2_per_mm",
                "(not read)",
                "the matrix files are read when the config is loaded from a file",
            ));
        };
        let path = |p: &Option<PathBuf>| p.clone().unwrap_or_default();
        let mp = path(&self.mass_matrix_kn_s2_per_mm);
        let kp = path(&self.stiffness_matrix_kn_per_mm);
        let err = |p: &Path, message: String| InputError::Matrix {
            path: p.to_path_buf(),
            line: None,
            message,
        };
        let n = mats.m.nrows();
        for (p, a) in [(&mp, &mats.m), (&kp, &mats.k)] {
            if a.nrows() != a.ncols() {
                return Err(err(
                    p,
                    format!("is {} x {}, not square", a.nrows(), a.ncols()),
                ));
            }
        }
        if n < 2 {
            return Err(err(
                &mp,
                format!("is {n} x {n}: a structure needs at least 2 DOFs"),
            ));
        }
        if mats.k.nrows() != n {
            return Err(err(
                &kp,
                format!("is {0} x {0}, the mass matrix is {n} x {n}", mats.k.nrows()),
            ));
        }
        if let Some(c) = &mats.c {
            let cp = path(&self.damping_matrix_kn_s_per_mm);
            if c.nrows() != n || c.ncols() != n {
                return Err(err(
                    &cp,
                    format!(
                        "is {} x {}, the mass matrix is {n} x {n}",
                        c.nrows(),
                        c.ncols()
                    ),
                ));
            }
            if !self.damping_ratio.is_empty()
                || self.rayleigh_alpha_per_s.is_some()
                || self.rayleigh_beta_s.is_some()
            {
                return Err(InputError::invalid(
                    "structure.damping_matrix_kn_s_per_mm",
                    cp.display(),
                    "give a damping matrix or a damping rule, not both",
                ));
            }
        }
        if let Some(v) = &mats.influence
            && v.len() != n
        {
            return Err(err(
                &path(&self.influence_vector),
                format!("holds {} values, the structure has {n} DOFs", v.len()),
            ));
        }
        let cp = path(&self.damping_matrix_kn_s_per_mm);
        let mut named = vec![(&mp, &mats.m, "M"), (&kp, &mats.k, "K")];
        if let Some(c) = &mats.c {
            named.push((&cp, c, "C"));
        }
        for &(p, a, name) in &named {
            if let Some(e) = asymmetry(a) {
                return Err(err(p, format!("{name} is not symmetric: {e}")));
            }
            let (lo, hi) = MAGNITUDE_RANGE;
            let largest = a.amax();
            // An all-zero C is an undamped structure; M and K are refused as zero by their pivots.
            if !(largest == 0.0 || (lo..=hi).contains(&largest)) {
                return Err(err(
                    p,
                    format!(
                        "{name}'s largest entry is {largest:e}, outside {lo:e} to {hi:e} (kN, mm, s): check the units"
                    ),
                ));
            }
        }
        let largest_mass = (0..n).map(|j| mats.m[(j, j)]).fold(0.0, f64::max);
        // A negative diagonal is left to the positive-definiteness check below, which says so.
        if let Some(j) = (0..n).find(|&j| {
            let m = mats.m[(j, j)];
            m >= 0.0 && m < MASS_RATIO_MIN * largest_mass
        }) {
            return Err(err(
                &mp,
                format!(
                    "entry ({0}, {0}) = {1:e} is below {MASS_RATIO_MIN:e} of the largest mass {largest_mass:e}: a massless DOF the dense integration cannot invert",
                    j + 1,
                    mats.m[(j, j)]
                ),
            ));
        }
        if let Some((i, pivot)) = first_bad_pivot(&mats.m) {
            return Err(err(
                &mp,
                format!(
                    "M is not positive definite: pivot {pivot:e} at DOF {}",
                    i + 1
                ),
            ));
        }
        if let Some((i, pivot)) = first_bad_pivot(&mats.k) {
            return Err(err(
                &kp,
                format!(
                    "K leaves the structure unrestrained or unstable (a zero or negative frequency): pivot {pivot:e} at DOF {}",
                    i + 1
                ),
            ));
        }
        if let Some(c) = &mats.c
            && let Some((j, pivot)) = first_bad_pivot_semidefinite(c)
        {
            return Err(err(
                &cp,
                format!(
                    "C is not positive semi-definite (it would feed energy into the structure): pivot {pivot:e} at DOF {}, entry ({0}, {0}) = {1}",
                    j + 1,
                    c[(j, j)]
                ),
            ));
        }
        let i = self.interface_dof.wrapping_sub(1);
        if i < n {
            for j in (0..n).filter(|&j| j != i) {
                if mats.m[(i, j)] != 0.0 {
                    return Err(err(
                        &mp,
                        format!(
                            "entry ({}, {}) = {}: the interface DOF's mass must be lumped (the specimen carries it)",
                            i + 1,
                            j + 1,
                            mats.m[(i, j)]
                        ),
                    ));
                }
            }
        }
        Ok(n)
    }

    fn validate_damping(&self, n: usize) -> Result<(), InputError> {
        let rayleigh = self.rayleigh_alpha_per_s.is_some() || self.rayleigh_beta_s.is_some();
        let matrix = self.damping_matrix_kn_s_per_mm.is_some();
        if matrix && !self.is_matrix_form() {
            return Err(InputError::invalid(
                "structure.damping_matrix_kn_s_per_mm",
                "(given)",
                "belongs to the matrix form",
            ));
        }
        if !self.damping_ratio.is_empty() && rayleigh {
            return Err(InputError::invalid(
                "structure.damping_ratio",
                format!("{} values", self.damping_ratio.len()),
                "give modal ratios or Rayleigh coefficients, not both",
            ));
        }
        if self.damping_ratio.is_empty() && !rayleigh && !matrix {
            return Err(InputError::invalid(
                "structure.damping_ratio",
                "(missing)",
                "give modal damping ratios, Rayleigh coefficients or a damping matrix",
            ));
        }
        if self.damping_ratio.len() > n {
            return Err(InputError::invalid(
                "structure.damping_ratio",
                format!("{} values", self.damping_ratio.len()),
                format!("more ratios than the structure's {n} modes"),
            ));
        }
        for (i, z) in self.damping_ratio.iter().enumerate() {
            if !(z.is_finite() && (0.0..1.0).contains(z)) {
                return Err(InputError::invalid(
                    format!("structure.damping_ratio[{i}]"),
                    z,
                    "must be a fraction in [0, 1)",
                ));
            }
        }
        for (key, v) in [
            ("rayleigh_alpha_per_s", self.rayleigh_alpha_per_s),
            ("rayleigh_beta_s", self.rayleigh_beta_s),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v >= 0.0)
            {
                return Err(InputError::invalid(
                    format!("structure.{key}"),
                    v,
                    "must be a finite, non-negative number",
                ));
            }
        }
        Ok(())
    }
}

/// The worst pair (i, j) with |a_ij - a_ji| beyond round-off, as text.
fn asymmetry(a: &DMatrix<f64>) -> Option<String> {
    let scale = a.amax();
    let n = a.nrows();
    for i in 0..n {
        for j in 0..i {
            let (u, l) = (a[(j, i)], a[(i, j)]);
            if (u - l).abs() > SYMMETRY_TOLERANCE * scale {
                return Some(format!(
                    "entry ({}, {}) = {u} but ({}, {}) = {l}",
                    j + 1,
                    i + 1,
                    i + 1,
                    j + 1
                ));
            }
        }
    }
    None
}

/// The first negative pivot of `a` beyond round-off, as (DOF, pivot): [`first_bad_pivot`] of `a`
/// shifted by 1e-9 of its largest entry, so that a semi-definite matrix (a zero row: an undamped DOF)
/// passes and an indefinite one does not. `None` for a zero matrix.
pub fn first_bad_pivot_semidefinite(a: &DMatrix<f64>) -> Option<(usize, f64)> {
    let shift = SYMMETRY_TOLERANCE * a.amax();
    if shift == 0.0 {
        return None;
    }
    let shifted = a + DMatrix::<f64>::identity(a.nrows(), a.ncols()) * shift;
    first_bad_pivot(&shifted).map(|(j, d)| (j, d - shift))
}

/// The first non-positive pivot of a Cholesky factorisation (relative to the diagonal entry, so a
/// singular K that round-off leaves barely positive is caught too), as (DOF, pivot).
pub fn first_bad_pivot(a: &DMatrix<f64>) -> Option<(usize, f64)> {
    let n = a.nrows();
    // The profile (first non-zero of each row) bounds the fill-in: a banded K costs O(N·b²).
    let first: Vec<usize> = (0..n)
        .map(|i| (0..=i).find(|&j| a[(i, j)] != 0.0).unwrap_or(i))
        .collect();
    let mut l = a.transpose(); // row i of the factor is column i here: contiguous in memory
    for j in 0..n {
        let col_j = l.column(j);
        let d = l[(j, j)] - (first[j]..j).map(|k| col_j[k] * col_j[k]).sum::<f64>();
        if !(d.is_finite() && d > 1e-10 * a[(j, j)].abs()) {
            return Some((j, d));
        }
        let s = d.sqrt();
        l[(j, j)] = s;
        for i in j + 1..n {
            if first[i] > j {
                continue;
            }
            let lo = first[i].max(first[j]);
            let v = l[(j, i)] - (lo..j).map(|k| l[(k, i)] * l[(k, j)]).sum::<f64>();
            l[(j, i)] = v / s;
        }
    }
    None
}
