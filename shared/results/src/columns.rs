//! The columns of a samples file, by name and count, this version's and the earlier ones'.

use rths_model::tick::virtual_test::Sample;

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

/// The position of `late` (the one integer column) in a row.
pub const LATE_COLUMN: usize = 19;

/// The values of tick `k`'s row in the order of [`SAMPLES_HEADER`] (`late` as a number): the one
/// place the order is written, for CSV and Parquet alike.
#[inline]
pub fn row_values(k: usize, fs_hz: f64, s: &Sample) -> [f64; SAMPLES_COLUMNS] {
    [
        k as f64 / fs_hz,
        s.ag,
        s.f_t,
        s.f_m,
        s.x_t,
        s.x_c,
        s.x_p,
        s.x_e,
        s.a[0],
        s.a[1],
        s.a[2],
        s.a[3],
        s.x1_ref,
        s.kc,
        s.force_correction,
        s.floors[0],
        s.floors[1],
        s.floors_ref[0],
        s.floors_ref[1],
        f64::from(s.late),
        s.f_r,
        s.z,
    ]
}

/// The time and sample of a row's values in the order of [`SAMPLES_HEADER`], or of a prefix of it
/// (an earlier version's row: the columns it lacks read as NaN, `late` as 0); the inverse of
/// [`row_values`] but for the sample's unrecorded fields (NaN).
pub fn sample_of_row(v: &[f64]) -> (f64, Sample) {
    let at = |j: usize| v.get(j).copied().unwrap_or(f64::NAN);
    let sample = Sample {
        ag: at(1),
        f_t: at(2),
        f_m: at(3),
        x_t: at(4),
        x_c: at(5),
        x_p: at(6),
        x_e: at(7),
        a: [at(8), at(9), at(10), at(11)],
        x1_ref: at(12),
        kc: at(13),
        force_correction: at(14),
        floors: [at(15), at(16)],
        floors_ref: [at(17), at(18)],
        late: v.get(LATE_COLUMN).map_or(0, |&c| c as u8),
        f_true: f64::NAN,
        f_r: at(20),
        z: at(21),
        f_r_ref: f64::NAN,
    };
    (at(0), sample)
}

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
