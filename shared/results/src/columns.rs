//! The columns of a samples file, by name and count, this version's and the earlier ones'.

/// Header of `samples.csv`; units in the names. The columns after `force_correction_mm` were added
/// at the end, so that the earlier ones keep their bytes: the numerical substructure's and the
/// reference structure's displacements of the structure's DOFs 2 and 3 (NaN where the numerical
/// substructure has no such DOF), the clock's late code of the command before the measurement, and
/// the specimen's restoring force and hysteretic displacement (NaN where the rig does not model
/// them; z NaN for a linear specimen).
pub const SAMPLES_HEADER: &str = "time_s,ag_mm_s2,f_t_kn,f_m_kn,x_t_mm,x_c_mm,x_p_mm,x_e_mm,a0,a1,a2,a3,x1_ref_mm,kc_kn_per_mm,force_correction_mm,x2_mm,x3_mm,x2_ref_mm,x3_ref_mm,late,f_r_kn,z_mm";

/// Header of the `samples.csv` of the version before the specimen's columns (20 columns, read back
/// with `f_r_kn` and `z_mm` NaN); a prefix of [`SAMPLES_HEADER`].
pub const SAMPLES_HEADER_20: &str = "time_s,ag_mm_s2,f_t_kn,f_m_kn,x_t_mm,x_c_mm,x_p_mm,x_e_mm,a0,a1,a2,a3,x1_ref_mm,kc_kn_per_mm,force_correction_mm,x2_mm,x3_mm,x2_ref_mm,x3_ref_mm,late";

/// Header of the `samples.csv` of earlier versions (15 columns, read back with the new columns NaN
/// and `late` 0); a prefix of [`SAMPLES_HEADER`].
pub const SAMPLES_HEADER_15: &str = "time_s,ag_mm_s2,f_t_kn,f_m_kn,x_t_mm,x_c_mm,x_p_mm,x_e_mm,a0,a1,a2,a3,x1_ref_mm,kc_kn_per_mm,force_correction_mm";

/// Columns of a row under [`SAMPLES_HEADER`].
pub const SAMPLES_COLUMNS: usize = 22;

/// Columns of a row under `header`, if it is a header of `samples.csv` (this version's or an
/// earlier one).
pub fn samples_columns(header: &str) -> Option<usize> {
    match header {
        SAMPLES_HEADER => Some(SAMPLES_COLUMNS),
        SAMPLES_HEADER_20 => Some(20),
        SAMPLES_HEADER_15 => Some(15),
        _ => None,
    }
}
