//! Per-arm rows of a streamed study, chunk by chunk: CSV fragments (trials.csv without its
//! header) or Parquet files (zstd), and their assembly into `trials.csv` or one
//! `trials.parquet` (one row group per chunk, copied without re-encoding).
//!
//! Both formats have the same columns (docs/config.md, "Outputs of `run`"): `point` (sweeps),
//! `arm`, `trial` (from 1), the trial's initial state, the nine metrics (empty in CSV and null
//! in Parquet when the arm diverged), `diverged` (0/1 in CSV, a boolean in Parquet) and, with
//! `--rows-plant`, the arm's plant.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use parquet::basic::{Compression, ZstdLevel};
use parquet::column::writer::{ColumnCloseResult, ColumnWriter};
use parquet::file::metadata::ParquetMetaDataReader;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::parser::parse_message_type;
use parquet::schema::types::Type;

use crate::engine::ArmRecord;
use crate::output::run_files::{
    plant_values, trials_header_plant, write_arm_rows_plant, PLANT_COLUMNS,
};
use crate::physics::metric::{metric_values, METRIC_NAMES};
use crate::physics::model::ArmParams;

/// The arm's plant for `--rows-plant`: `plant(point, arm)`.
pub type PlantOf<'a> = &'a (dyn Fn(usize, u64) -> ArmParams<f64> + Sync);

/// How a chunk's rows are laid out.
#[derive(Clone, Copy)]
pub struct RowsLayout<'a> {
    /// A leading `point` column (sweeps).
    pub with_point: bool,
    pub plant: Option<PlantOf<'a>>,
}

/// A chunk's rows as CSV without the header.
pub fn csv_chunk(records: &[(usize, ArmRecord)], layout: RowsLayout) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::with_capacity(records.len() * 800));
    for (p, r) in records {
        let plant = layout.plant.map(|f| f(*p, r.arm));
        let point = layout.with_point.then_some(*p as u64);
        write_arm_rows_plant(&mut w, point, r.arm, r, plant.as_ref())?;
    }
    Ok(w.into_inner()?)
}

/// The header line of trials.csv.
pub fn csv_header(layout: RowsLayout) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(trials_header_plant(
        layout.with_point,
        layout.plant.is_some(),
    ))?;
    Ok(w.into_inner()?)
}

/// The Parquet schema of the rows.
fn schema(layout: RowsLayout) -> anyhow::Result<Arc<Type>> {
    let mut cols = Vec::new();
    if layout.with_point {
        cols.push("required int64 point;".to_string());
    }
    cols.push("required int64 arm;".into());
    cols.push("required int32 trial;".into());
    for s in ["q1_0", "q2_0", "qd1_0", "qd2_0"] {
        cols.push(format!("required double {s};"));
    }
    for m in METRIC_NAMES {
        cols.push(format!("optional double {m};"));
    }
    cols.push("required boolean diverged;".into());
    if layout.plant.is_some() {
        for c in PLANT_COLUMNS {
            cols.push(format!("required double {c};"));
        }
    }
    let text = format!("message trials {{ {} }}", cols.join(" "));
    Ok(Arc::new(parse_message_type(&text)?))
}

fn properties() -> Arc<WriterProperties> {
    Arc::new(
        WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).expect("level 3")))
            .set_created_by("ilcsweep (parquet-rs)".into())
            .build(),
    )
}

/// One column's values over every row: integers, doubles with their definition levels (0 for
/// null), or booleans.
enum Col {
    I64(Vec<i64>),
    I32(Vec<i32>),
    F64(Vec<f64>, Option<Vec<i16>>),
    Bool(Vec<bool>),
}

/// The columns of a chunk's rows, in schema order.
fn columns(records: &[(usize, ArmRecord)], layout: RowsLayout) -> Vec<Col> {
    let n: usize = records.iter().map(|(_, r)| r.outcomes.len()).sum();
    let mut point = Vec::with_capacity(n);
    let mut arm = Vec::with_capacity(n);
    let mut trial = Vec::with_capacity(n);
    let mut x0: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut met: Vec<(Vec<f64>, Vec<i16>)> =
        vec![(Vec::with_capacity(n), Vec::with_capacity(n)); METRIC_NAMES.len()];
    let mut div = Vec::with_capacity(n);
    let mut plant: Vec<Vec<f64>> = vec![Vec::new(); PLANT_COLUMNS.len()];
    for (p, r) in records {
        let pv = layout.plant.map(|f| plant_values(&f(*p, r.arm)));
        for (j, o) in r.outcomes.iter().enumerate() {
            point.push(*p as i64);
            arm.push(r.arm as i64);
            trial.push(j as i32 + 1);
            for k in 0..4 {
                x0[k].push(r.x0[j][k]);
            }
            match o.metrics() {
                Some(m) => {
                    for (c, v) in met.iter_mut().zip(metric_values(m)) {
                        c.0.push(v);
                        c.1.push(1);
                    }
                }
                None => met.iter_mut().for_each(|c| c.1.push(0)),
            }
            div.push(o.metrics().is_none());
            if let Some(pv) = &pv {
                for (c, v) in plant.iter_mut().zip(pv) {
                    c.push(*v);
                }
            }
        }
    }
    let mut cols = Vec::new();
    if layout.with_point {
        cols.push(Col::I64(point));
    }
    cols.push(Col::I64(arm));
    cols.push(Col::I32(trial));
    cols.extend(x0.into_iter().map(|v| Col::F64(v, None)));
    cols.extend(met.into_iter().map(|(v, d)| Col::F64(v, Some(d))));
    cols.push(Col::Bool(div));
    if layout.plant.is_some() {
        cols.extend(plant.into_iter().map(|v| Col::F64(v, None)));
    }
    cols
}

/// A chunk's rows as one Parquet file (one row group).
pub fn parquet_chunk(
    records: &[(usize, ArmRecord)],
    layout: RowsLayout,
) -> anyhow::Result<Vec<u8>> {
    let mut w = SerializedFileWriter::new(Vec::new(), schema(layout)?, properties())?;
    let mut rg = w.next_row_group()?;
    let mut cols = columns(records, layout).into_iter();
    while let Some(mut cw) = rg.next_column()? {
        let col = cols.next().context("parquet: more columns than values")?;
        match (cw.untyped(), col) {
            (ColumnWriter::Int64ColumnWriter(t), Col::I64(v)) => {
                t.write_batch(&v, None, None)?;
            }
            (ColumnWriter::Int32ColumnWriter(t), Col::I32(v)) => {
                t.write_batch(&v, None, None)?;
            }
            (ColumnWriter::DoubleColumnWriter(t), Col::F64(v, d)) => {
                t.write_batch(&v, d.as_deref(), None)?;
            }
            (ColumnWriter::BoolColumnWriter(t), Col::Bool(v)) => {
                t.write_batch(&v, None, None)?;
            }
            _ => anyhow::bail!("parquet: a column's type does not match its schema"),
        }
        cw.close()?;
    }
    rg.close()?;
    Ok(w.into_inner()?)
}

/// The chunks' rows files in order, each read and verified by the caller (its bytes, or why it
/// cannot be trusted).
pub type Parts<'a> = &'a mut dyn Iterator<Item = anyhow::Result<Vec<u8>>>;

/// Writes `dest` (atomically: a temporary name, then a rename) as trials.csv: the header, then
/// the chunk fragments in order. Nothing is left at the temporary name when it fails.
pub fn assemble_csv(dest: &Path, header: &[u8], parts: Parts) -> anyhow::Result<()> {
    let tmp = partial(dest);
    let written = (|| {
        let mut out =
            File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
        let mut put = |b: &[u8]| {
            out.write_all(b)
                .with_context(|| format!("cannot write {}", tmp.display()))
        };
        put(header)?;
        for p in parts {
            put(&p?)?;
        }
        out.sync_all()
            .with_context(|| format!("cannot write {}", tmp.display()))
    })();
    finish_partial(&tmp, dest, written)
}

/// Renames the temporary `tmp` to `dest` once it is `written`; removes it otherwise.
fn finish_partial(tmp: &Path, dest: &Path, written: anyhow::Result<()>) -> anyhow::Result<()> {
    if let Err(e) = written {
        let _ = std::fs::remove_file(tmp);
        return Err(e);
    }
    std::fs::rename(tmp, dest).with_context(|| format!("cannot write {}", dest.display()))
}

/// Decodes every column of the Parquet file `bytes` and returns its rows, refusing a file one of
/// whose columns does not hold every row of its row group.
pub fn parquet_rows(bytes: &[u8]) -> anyhow::Result<u64> {
    use parquet::column::reader::ColumnReader;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let reader = SerializedFileReader::new(bytes::Bytes::copy_from_slice(bytes))?;
    let mut total = 0;
    for g in 0..reader.num_row_groups() {
        let rg = reader.get_row_group(g)?;
        let n = rg.metadata().num_rows() as usize;
        for c in 0..rg.num_columns() {
            let mut defs = Vec::with_capacity(n);
            let got = match rg.get_column_reader(c)? {
                ColumnReader::Int64ColumnReader(mut r) => {
                    r.read_records(n, Some(&mut defs), None, &mut Vec::with_capacity(n))?
                }
                ColumnReader::Int32ColumnReader(mut r) => {
                    r.read_records(n, Some(&mut defs), None, &mut Vec::with_capacity(n))?
                }
                ColumnReader::DoubleColumnReader(mut r) => {
                    r.read_records(n, Some(&mut defs), None, &mut Vec::with_capacity(n))?
                }
                ColumnReader::BoolColumnReader(mut r) => {
                    r.read_records(n, Some(&mut defs), None, &mut Vec::with_capacity(n))?
                }
                _ => anyhow::bail!("column {c} has a type the rows do not have"),
            };
            if got.0 != n {
                anyhow::bail!("column {c} holds {} of its {n} rows", got.0);
            }
        }
        total += n as u64;
    }
    Ok(total)
}

/// Writes `dest` as one Parquet file holding every row group of `parts` in order, copied
/// without re-encoding. With no parts, an empty file of the layout's schema. Nothing is left at
/// the temporary name when it fails.
pub fn assemble_parquet(dest: &Path, layout: RowsLayout, parts: Parts) -> anyhow::Result<()> {
    let tmp = partial(dest);
    let written = (|| {
        let out = File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
        copy_row_groups(out, layout, parts, &tmp)
    })();
    finish_partial(&tmp, dest, written)
}

/// Appends the row groups of every part to a Parquet writer on `out` (the file `tmp`).
fn copy_row_groups(out: File, layout: RowsLayout, parts: Parts, tmp: &Path) -> anyhow::Result<()> {
    let mut w = SerializedFileWriter::new(out, schema(layout)?, properties())?;
    for p in parts {
        let input = bytes::Bytes::from(p?);
        let meta = ParquetMetaDataReader::new()
            .parse_and_finish(&input)
            .context("a chunk's rows: cannot read its Parquet footer")?;
        for rg in meta.row_groups() {
            let mut rg_out = w.next_row_group()?;
            for column in rg.columns() {
                let result = ColumnCloseResult {
                    bytes_written: column.compressed_size() as _,
                    rows_written: rg.num_rows() as _,
                    metadata: column.clone(),
                    bloom_filter: None,
                    column_index: None,
                    offset_index: None,
                };
                rg_out.append_column(&input, result)?;
            }
            rg_out.close()?;
        }
    }
    let f = w.into_inner()?;
    f.sync_all()
        .with_context(|| format!("cannot write {}", tmp.display()))
}

fn partial(dest: &Path) -> PathBuf {
    let mut s = dest.as_os_str().to_owned();
    s.push(".partial");
    s.into()
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector4;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::record::RowAccessor;

    use super::*;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};

    const M7: [f64; 9] = [0.5, 0.25, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5];
    const M9: [f64; 9] = [0.125, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];

    fn done(v: [f64; 9]) -> TrialOutcome {
        TrialOutcome::Done(TrialMetrics {
            sup: [v[0], v[1]],
            rms: [v[2], v[3]],
            tail: [v[4], v[5]],
            end: [v[6], v[7]],
            t_track: v[8],
        })
    }

    /// Arm 7 of point 3 (a finished trial, then a diverged one) and arm 9 of point 4.
    fn records() -> Vec<(usize, ArmRecord)> {
        vec![
            (
                3,
                ArmRecord {
                    arm: 7,
                    x0: vec![
                        Vector4::new(0.5, -0.25, 0.0, 2.0),
                        Vector4::new(1.5, 0.0, 0.0, 0.0),
                    ],
                    outcomes: vec![done(M7), TrialOutcome::Diverged],
                },
            ),
            (
                4,
                ArmRecord {
                    arm: 9,
                    x0: vec![Vector4::new(0.0, 0.0, 0.0, -1.0)],
                    outcomes: vec![done(M9)],
                },
            ),
        ]
    }

    fn text(bytes: anyhow::Result<Vec<u8>>) -> String {
        String::from_utf8(bytes.unwrap()).unwrap()
    }

    const POINTED: RowsLayout = RowsLayout {
        with_point: true,
        plant: None,
    };

    #[test]
    fn csv_rows_follow_the_header_and_leave_a_diverged_trial_s_metrics_empty() {
        assert_eq!(
            text(csv_header(POINTED)),
            "point,arm,trial,q1_0,q2_0,qd1_0,qd2_0,sup1,sup2,rms1,rms2,tail1,tail2,end1,end2,\
             t_track,diverged\n"
        );
        assert_eq!(
            text(csv_chunk(&records(), POINTED)),
            "3,7,1,0.5,-0.25,0,2,0.5,0.25,1.5,2.5,3.5,4.5,5.5,6.5,7.5,0\n\
             3,7,2,1.5,0,0,0,,,,,,,,,,1\n\
             4,9,1,0,0,0,-1,0.125,1,2,3,4,5,6,7,8,0\n"
        );
        // A run's rows: no point column; with --rows-plant, the arm's plant last.
        let plant: PlantOf = &|p: usize, a: u64| ArmParams {
            m1: p as f64,
            m2: a as f64,
            ..ArmParams::PAPER
        };
        let layout = RowsLayout {
            with_point: false,
            plant: Some(plant),
        };
        let header = text(csv_header(layout));
        assert!(header.starts_with("arm,trial,q1_0,"), "{header}");
        assert!(header.ends_with(",diverged,plant_m1,plant_m2,plant_l1,plant_l2,plant_lc1,plant_lc2,plant_i1,plant_i2,plant_g\n"));
        let rows = text(csv_chunk(&records()[1..], layout));
        assert_eq!(
            rows,
            "9,1,0,0,0,-1,0.125,1,2,3,4,5,6,7,8,0,4,9,0.5,0.5,0.25,0.25,0.1,0.1,9.81\n"
        );
    }

    /// Parts that are these bytes, in order.
    fn ok_parts(parts: &[Vec<u8>]) -> impl Iterator<Item = anyhow::Result<Vec<u8>>> + '_ {
        parts.iter().map(|p| Ok(p.clone()))
    }

    #[test]
    fn csv_chunks_assemble_after_the_header_in_the_order_given() {
        let d = tempfile::tempdir().unwrap();
        let parts = [b"b\n".to_vec(), b"c\nd\n".to_vec()];
        let dest = d.path().join("trials.csv");
        assemble_csv(&dest, b"h\n", &mut ok_parts(&parts)).unwrap();
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "h\nb\nc\nd\n");
        let swapped = [parts[1].clone(), parts[0].clone()];
        assemble_csv(&dest, b"h\n", &mut ok_parts(&swapped)).unwrap();
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "h\nc\nd\nb\n");
        assert!(!d.path().join("trials.csv.partial").exists());
        let mut bad = [
            Ok(b"x\n".to_vec()),
            Err(anyhow::anyhow!("000001.rows.csv: damaged")),
        ]
        .into_iter();
        let err = format!("{:#}", assemble_csv(&dest, b"h\n", &mut bad).unwrap_err());
        assert_eq!(err, "000001.rows.csv: damaged");
        // The old file stays whole, and no temporary is left.
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "h\nc\nd\nb\n");
        assert!(!d.path().join("trials.csv.partial").exists());
    }

    #[test]
    fn parquet_rows_decodes_every_column_and_refuses_a_damaged_file() {
        let recs = records();
        let bytes = parquet_chunk(&recs, POINTED).unwrap();
        let n: usize = recs.iter().map(|(_, r)| r.outcomes.len()).sum();
        assert_eq!(parquet_rows(&bytes).unwrap(), n as u64);
        // A flipped bit in the pages, or a truncated file, does not decode to the rows.
        let mut refused = 0;
        for at in (4..bytes.len() - 8).step_by(7) {
            let mut b = bytes.clone();
            b[at] ^= 0x10;
            if parquet_rows(&b).map_or(true, |r| r != n as u64) {
                refused += 1;
            }
        }
        assert!(refused > 0, "no flipped bit was caught by decoding");
        assert!(parquet_rows(&bytes[..bytes.len() / 2]).is_err());
    }

    #[test]
    fn parquet_chunks_assemble_into_one_file_of_their_row_groups_in_order() {
        let d = tempfile::tempdir().unwrap();
        let recs = records();
        let parts: Vec<Vec<u8>> = [&recs[..1], &recs[1..]]
            .iter()
            .map(|r| parquet_chunk(r, POINTED).unwrap())
            .collect();
        let dest = d.path().join("trials.parquet");
        assemble_parquet(&dest, POINTED, &mut ok_parts(&parts)).unwrap();
        let r = SerializedFileReader::new(File::open(&dest).unwrap()).unwrap();
        assert_eq!(r.metadata().num_row_groups(), 2);
        let rows: Vec<_> = r.get_row_iter(None).unwrap().map(|x| x.unwrap()).collect();
        // point, arm, trial, q1_0..qd2_0 (3..7), the nine metrics (7..16), diverged (16).
        let keys: Vec<(i64, i64, i32, bool)> = rows
            .iter()
            .map(|r| {
                let k = (r.get_long(0), r.get_long(1), r.get_int(2), r.get_bool(16));
                (k.0.unwrap(), k.1.unwrap(), k.2.unwrap(), k.3.unwrap())
            })
            .collect();
        assert_eq!(keys, [(3, 7, 1, false), (3, 7, 2, true), (4, 9, 1, false)]);
        let doubles = |row: usize, cols: std::ops::Range<usize>| -> Vec<f64> {
            cols.map(|c| rows[row].get_double(c).unwrap()).collect()
        };
        assert_eq!(doubles(0, 3..7), [0.5, -0.25, 0.0, 2.0]);
        assert_eq!(doubles(1, 3..7), [1.5, 0.0, 0.0, 0.0]);
        assert_eq!(doubles(0, 7..16), M7);
        assert_eq!(doubles(2, 7..16), M9);
        assert!(
            (7..16).all(|c| rows[1].get_double(c).is_err()),
            "a diverged trial's metrics are null"
        );
        assert!(!d.path().join("trials.parquet.partial").exists());
    }

    #[test]
    fn parquet_of_no_chunks_is_empty_with_the_csv_s_columns() {
        let d = tempfile::tempdir().unwrap();
        let plant: PlantOf = &|_: usize, _: u64| ArmParams::PAPER;
        let layout = RowsLayout {
            with_point: false,
            plant: Some(plant),
        };
        let dest = d.path().join("trials.parquet");
        assemble_parquet(&dest, layout, &mut std::iter::empty()).unwrap();
        let r = SerializedFileReader::new(File::open(&dest).unwrap()).unwrap();
        let meta = r.metadata().file_metadata();
        assert_eq!(meta.num_rows(), 0);
        let names: Vec<&str> = meta
            .schema_descr()
            .columns()
            .iter()
            .map(|c| c.name())
            .collect();
        assert_eq!(names.len(), 2 + 4 + 9 + 1 + 9);
        assert_eq!(format!("{}\n", names.join(",")), text(csv_header(layout)));
    }
}
