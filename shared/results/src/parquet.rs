//! `samples.parquet`: the samples of a run in Apache Parquet, the columns of `samples.csv` (same names,
//! same values to the bit) in a binary, compressed file that pandas, polars, Arrow and MATLAB's
//! `parquetread` read.
//!
//! Rows are gathered into row groups of [`ROW_GROUP_ROWS`] and each group is written as it fills, so
//! the writer holds one group (preallocated) whatever the test's length, plus the footer's few
//! hundred bytes a group. A write that fails leaves the row groups already on disk readable: the
//! file is cut back to the last whole group and closed with a footer naming those.

use crate::ResultsError;
use crate::columns::{LATE_COLUMN, SAMPLES_COLUMNS, SAMPLES_HEADER, SAMPLES_HEADER_20};
use crate::columns::{row_values, sample_of_row};
use parquet::basic::{Compression, Encoding};
use parquet::data_type::{DoubleType, Int32Type};
use parquet::errors::ParquetError;
use parquet::file::metadata::{FileMetaData, ParquetMetaData, ParquetMetaDataWriter};
use parquet::file::metadata::{RowGroupMetaData, RowGroupMetaDataPtr};
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{ColumnPath, SchemaDescriptor, Type, TypePtr};
use rths_model::tick::virtual_test::Sample;
use std::fs::File;
use std::io::{self, BufWriter, Seek, Write};
use std::path::Path;
use std::sync::Arc;

/// Rows of one row group: 16 s at 4096 Hz, 10 MiB of column buffers held while it fills.
pub const ROW_GROUP_ROWS: usize = 1 << 16;

/// Columns of a row: every one a DOUBLE but `late` (the 20th), an INT32.
const DOUBLES: usize = 21;

/// The schema position of `late`: the doubles before it, then it, then the specimen's columns.
const LATE: usize = LATE_COLUMN;

/// The schema: the columns of [`SAMPLES_HEADER`], in order.
fn schema() -> TypePtr {
    use parquet::basic::{Repetition, Type as Physical};
    let fields: Vec<TypePtr> = SAMPLES_HEADER
        .split(',')
        .enumerate()
        .map(|(i, name)| {
            let physical = if i == LATE {
                Physical::INT32
            } else {
                Physical::DOUBLE
            };
            Arc::new(
                Type::primitive_type_builder(name, physical)
                    .with_repetition(Repetition::REQUIRED)
                    .build()
                    .unwrap_or_else(|_| unreachable!("a plain required column")),
            )
        })
        .collect();
    Arc::new(
        Type::group_type_builder("samples")
            .with_fields(fields)
            .build()
            .unwrap_or_else(|_| unreachable!("a flat group of required columns")),
    )
}

fn io_error(e: ParquetError) -> io::Error {
    match e {
        ParquetError::External(inner) => match inner.downcast::<io::Error>() {
            Ok(e) => *e,
            Err(other) => io::Error::other(other),
        },
        other => io::Error::other(other),
    }
}

/// The writer of `samples.parquet`: one row group of rows in memory, the rest on disk.
pub struct ParquetRows {
    writer: Option<SerializedFileWriter<BufWriter<File>>>,
    /// The file again, to cut it back after a failed write.
    file: File,
    doubles: Vec<Vec<f64>>,
    late: Vec<i32>,
    filled: usize,
    /// The row groups wholly on disk, and where the last one ends.
    done: Vec<RowGroupMetaDataPtr>,
    done_end: u64,
    rows_done: u64,
}

impl ParquetRows {
    /// Creates `path` and writes its magic; the column buffers of one row group are allocated (and
    /// touched) here.
    pub fn create(path: &Path) -> io::Result<Self> {
        let file = File::create(path)?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            // No statistics and no page index: what the writer keeps of each row group for the
            // footer (and what the footer holds) stays small, and nothing is kept per page.
            .set_statistics_enabled(EnabledStatistics::None)
            .set_write_page_header_statistics(false)
            .set_offset_index_disabled(true)
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            // Doubles split byte by byte (the sign-and-exponent bytes together), then Snappy: a
            // third smaller than plain or dictionary pages for these signals, and constant columns
            // (a0-a3 without adaptation, NaN floors) shrink to nearly nothing.
            .set_dictionary_enabled(false)
            .set_encoding(Encoding::BYTE_STREAM_SPLIT)
            .set_column_encoding(ColumnPath::from("late"), Encoding::PLAIN)
            .set_created_by(format!("rths {}", env!("CARGO_PKG_VERSION")))
            .build();
        let sink = BufWriter::with_capacity(1 << 16, file.try_clone()?);
        let writer =
            SerializedFileWriter::new(sink, schema(), Arc::new(props)).map_err(io_error)?;
        Ok(ParquetRows {
            writer: Some(writer),
            file,
            doubles: vec![vec![0.0; ROW_GROUP_ROWS]; DOUBLES],
            late: vec![0; ROW_GROUP_ROWS],
            filled: 0,
            done: Vec::new(),
            done_end: 0,
            rows_done: 0,
        })
    }

    /// Adds the row of tick `k` (a row group is written when it fills).
    pub fn push(&mut self, k: usize, fs_hz: f64, s: &Sample) -> io::Result<()> {
        let i = self.filled;
        let row = row_values(k, fs_hz, s);
        let (doubles, late) = (
            row[..LATE_COLUMN].iter().chain(&row[LATE_COLUMN + 1..]),
            row[LATE_COLUMN],
        );
        for (col, &v) in self.doubles.iter_mut().zip(doubles) {
            col[i] = v;
        }
        self.late[i] = late as i32;
        self.filled += 1;
        if self.filled == ROW_GROUP_ROWS {
            self.write_group()?;
        }
        Ok(())
    }

    /// Writes the rows gathered as one row group and flushes it to the file.
    fn write_group(&mut self) -> io::Result<()> {
        let n = self.filled;
        if n == 0 {
            return Ok(());
        }
        let Some(writer) = self.writer.as_mut() else {
            return Err(io::Error::other("the samples file was closed"));
        };
        let mut group = writer.next_row_group().map_err(io_error)?;
        let mut c = 0;
        let mut double = 0;
        while let Some(mut col) = group.next_column().map_err(io_error)? {
            if c == LATE {
                col.typed::<Int32Type>()
                    .write_batch(&self.late[..n], None, None)
                    .map_err(io_error)?;
            } else {
                col.typed::<DoubleType>()
                    .write_batch(&self.doubles[double][..n], None, None)
                    .map_err(io_error)?;
                double += 1;
            }
            col.close().map_err(io_error)?;
            c += 1;
        }
        let meta = group.close().map_err(io_error)?;
        // Whole on disk only once flushed: then it survives a later failure.
        writer.flush()?;
        self.done_end = writer.bytes_written() as u64;
        self.done.push(meta);
        self.rows_done += n as u64;
        self.filled = 0;
        Ok(())
    }

    /// Flushes what was written to the file: rows go a whole row group at a time, but a disk that
    /// refuses even the file's first bytes is found at the first flush, as with CSV.
    pub fn flush(&mut self) -> io::Result<()> {
        match self.writer.as_mut() {
            Some(w) => w.flush(),
            None => Ok(()),
        }
    }

    /// Writes the last rows and the footer.
    pub fn finish(&mut self) -> io::Result<()> {
        self.write_group()?;
        if let Some(w) = self.writer.take() {
            w.close().map_err(io_error)?;
        }
        Ok(())
    }

    /// After a failed write: cuts the file back to its last whole row group and writes the footer of
    /// the groups before it; returns the rows kept, or none for what is not a regular file.
    pub fn keep_whole_row_groups(&mut self) -> io::Result<Option<u64>> {
        self.writer = None;
        if !self.file.metadata()?.is_file() {
            return Ok(None);
        }
        self.file.set_len(self.done_end)?;
        self.file.seek(io::SeekFrom::Start(self.done_end))?;
        let schema = Arc::new(SchemaDescriptor::new(schema()));
        let groups: Vec<RowGroupMetaData> = self.done.iter().map(|g| (**g).clone()).collect();
        let meta = ParquetMetaData::new(
            FileMetaData::new(
                1,
                self.rows_done as i64,
                Some(format!("rths {}", env!("CARGO_PKG_VERSION"))),
                None,
                schema,
                None,
            ),
            groups,
        );
        let mut out = BufWriter::new(&self.file);
        if self.done_end == 0 {
            // Not even the magic reached the disk.
            out.write_all(b"PAR1")?;
        }
        ParquetMetaDataWriter::new(&mut out, &meta)
            .finish()
            .map_err(io_error)?;
        out.flush()?;
        Ok(Some(self.rows_done))
    }
}

/// Reads a `samples.parquet` row group by row group (the memory of one group), handing each row's
/// time and sample to `f`.
pub fn for_each_row(path: &Path, mut f: impl FnMut(f64, &Sample)) -> Result<(), ResultsError> {
    use parquet::column::reader::get_typed_column_reader;
    let what = |source| ResultsError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(|source| ResultsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let reader = SerializedFileReader::new(file).map_err(what)?;
    let names: Vec<&str> = reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name())
        .collect();
    // This version's columns, or the earlier version's without the specimen's two.
    let doubles_here = if names == SAMPLES_HEADER.split(',').collect::<Vec<_>>() {
        DOUBLES
    } else if names == SAMPLES_HEADER_20.split(',').collect::<Vec<_>>() {
        DOUBLES - 2
    } else {
        return Err(ResultsError::NotSamplesParquet {
            path: path.to_path_buf(),
        });
    };
    let mut doubles: Vec<Vec<f64>> = vec![Vec::new(); doubles_here];
    let mut late: Vec<i32> = Vec::new();
    for g in 0..reader.num_row_groups() {
        let group = reader.get_row_group(g).map_err(what)?;
        let rows = group.metadata().num_rows() as usize;
        for (c, col) in doubles.iter_mut().enumerate() {
            col.clear();
            let at = if c < LATE { c } else { c + 1 };
            let mut r =
                get_typed_column_reader::<DoubleType>(group.get_column_reader(at).map_err(what)?);
            r.read_records(rows, None, None, col).map_err(what)?;
        }
        late.clear();
        let mut r =
            get_typed_column_reader::<Int32Type>(group.get_column_reader(LATE).map_err(what)?);
        r.read_records(rows, None, None, &mut late).map_err(what)?;
        if doubles.iter().any(|c| c.len() != rows) || late.len() != rows {
            return Err(ResultsError::ShortRowGroup {
                path: path.to_path_buf(),
                group: g,
                rows,
            });
        }
        let mut row = [f64::NAN; SAMPLES_COLUMNS];
        for i in 0..rows {
            // An earlier file's row is shorter: the specimen's columns read as NaN.
            let mut doubles_of_row = doubles.iter().map(|col| col[i]);
            let n = doubles.len() + 1;
            for (j, slot) in row.iter_mut().enumerate() {
                *slot = match j {
                    LATE_COLUMN => f64::from(late[i]),
                    j if j < n => doubles_of_row.next().unwrap_or(f64::NAN),
                    _ => f64::NAN,
                };
            }
            let (t, sample) = sample_of_row(&row[..n]);
            f(t, &sample);
        }
    }
    Ok(())
}
