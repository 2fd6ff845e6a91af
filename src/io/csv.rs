//! Append-only CSV time series (forces, energies, diagnostics) with a fixed header.
//!
//! Every row is formatted completely and handed to the OS in a single `write` on an unbuffered
//! file opened in append mode, so a killed run keeps every finished row, and at worst one
//! partial last line if it died inside that `write`; [`CsvLog::append`] drops such a partial
//! line before continuing. Durability across power loss needs [`CsvLog::sync`].
//!
//! Rows are a slice of numbers ([`CsvLog::row`]) or a `Serialize` struct whose field names
//! are the header ([`header_of`], [`CsvLog::record`]); the `csv` crate writes and reads them.
//!
//! Number format: shortest round-trip representations only, so `str::parse::<f64>` (and
//! numpy / pandas) read back the exact value. Integer-valued values below 1e15 in magnitude
//! print as integers (`12`, `-3`, `0`), other values with 1e-4 <= |v| < 1e15 in plain decimal
//! (Rust `{}`: `0.1`, `-2.75`), and the rest in exponent form (Rust `{:e}`: `1.2e-7`, `5e300`,
//! `NaN`, `inf`, `-inf`). The `csv` crate would write f64 fields its own way (`1.0`,
//! `0.00001`), so struct fields of type f64 take `#[serde(serialize_with = "real")]`
//! ([`real`]) to keep this format, and with it the logs of earlier runs, byte for byte.

use super::atomic::write_atomic;
use serde::{Serialize, Serializer};
use std::fmt::{self, Write as _};
use std::fs::{File, OpenOptions};
use std::io::{self, BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// An open CSV time series: a fixed header, then one row of numbers per [`row`](Self::row).
#[derive(Debug)]
pub struct CsvLog {
    /// Writes each row into its buffer; [`CsvLog::end_row`] hands it to the file at once.
    wtr: ::csv::Writer<File>,
    path: PathBuf,
    columns: usize,
    /// Reused cell buffer.
    cell: String,
}

/// Bytes of the writer's buffer: a row of `forces.csv` takes about 130 per body.
const ROW_BUFFER: usize = 64 * 1024;

fn invalid_input(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg)
}

fn invalid_data(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, msg)
}

fn csv_error(e: ::csv::Error) -> io::Error {
    match e.into_kind() {
        ::csv::ErrorKind::Io(e) => e,
        other => invalid_data(format!("CsvLog: {other:?}")),
    }
}

/// Check the column names and join them into the header line (without newline).
fn header_line<S: AsRef<str>>(header: &[S]) -> io::Result<String> {
    if header.is_empty() {
        return Err(invalid_input("CsvLog: header has no columns".into()));
    }
    let header: Vec<&str> = header.iter().map(AsRef::as_ref).collect();
    for name in &header {
        if name.is_empty() || name.contains([',', '"', '\n', '\r']) {
            return Err(invalid_input(format!(
                "CsvLog: column name {name:?} is empty or contains ',', '\"' or a line break"
            )));
        }
    }
    Ok(header.join(","))
}

/// An f64 in the module's number format (its `Display`).
struct Real(f64);

impl fmt::Display for Real {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        let a = v.abs();
        if a < 1e15 && (v.fract() == 0.0 || a >= 1e-4) {
            // Integers, and moderate magnitudes: plain decimal (NaN fails both comparisons).
            write!(f, "{v}")
        } else {
            write!(f, "{v:e}")
        }
    }
}

/// Serialize an f64 field in the module's number format:
/// `#[serde(serialize_with = "crate::io::csv::real")]` on the fields of a row struct.
pub fn real<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&Real(*v))
}

/// The column names of the row struct `T`: its field names, in order (as the `csv` crate
/// writes them for a header). `T::default()` stands in for a row.
///
/// Errors: `InvalidInput` when `T` does not serialize as a flat record of named fields.
pub fn header_of<T: Serialize + Default>() -> io::Result<Vec<String>> {
    let mut wtr = ::csv::Writer::from_writer(Vec::new());
    wtr.serialize(T::default())
        .map_err(|e| invalid_input(format!("CsvLog: no header from the row type: {e}")))?;
    let bytes = wtr
        .into_inner()
        .map_err(|e| invalid_input(format!("CsvLog: {e}")))?;
    let mut rdr = ::csv::Reader::from_reader(bytes.as_slice());
    let header = rdr.headers().map_err(csv_error)?;
    Ok(header.iter().map(String::from).collect())
}

/// Read the first line of `file` (from the start) without its line ending; also says whether
/// it ended with `\n`.
fn read_first_line(file: &mut File) -> io::Result<(String, bool)> {
    file.seek(SeekFrom::Start(0))?;
    let mut buf = Vec::new();
    BufReader::new(&mut *file).read_until(b'\n', &mut buf)?;
    let complete = buf.last() == Some(&b'\n');
    if complete {
        buf.pop();
    }
    if buf.last() == Some(&b'\r') {
        buf.pop();
    }
    let line = String::from_utf8(buf)
        .map_err(|_| invalid_data("CsvLog: header line is not UTF-8".into()))?;
    Ok((line, complete))
}

/// If `file` does not end with `\n`, cut it back to just after its last `\n` (drops a row that
/// a killed run left half-written). Requires the file to contain at least one `\n`.
fn drop_partial_last_line(file: &mut File) -> io::Result<()> {
    let len = file.seek(SeekFrom::End(0))?;
    if len == 0 {
        return Ok(());
    }
    let mut last = [0u8; 1];
    file.seek(SeekFrom::Start(len - 1))?;
    file.read_exact(&mut last)?;
    if last[0] == b'\n' {
        return Ok(());
    }
    // Scan backwards in chunks for the last newline.
    const CHUNK: u64 = 64 * 1024;
    let mut end = len;
    let mut buf = vec![0u8; CHUNK as usize];
    while end > 0 {
        let start = end.saturating_sub(CHUNK);
        let n = (end - start) as usize;
        file.seek(SeekFrom::Start(start))?;
        file.read_exact(&mut buf[..n])?;
        if let Some(i) = buf[..n].iter().rposition(|&b| b == b'\n') {
            return file.set_len(start + i as u64 + 1);
        }
        end = start;
    }
    Err(invalid_data("CsvLog: file has no complete line".into()))
}

impl CsvLog {
    /// Create (or truncate) `path` and write the header line.
    ///
    /// Errors: `InvalidInput` for an empty header or a column name that is empty or contains
    /// `,`, `"` or a line break; otherwise filesystem errors.
    pub fn create<S: AsRef<str>>(path: &Path, header: &[S]) -> io::Result<Self> {
        let line = header_line(header)?;
        let mut file = OpenOptions::new()
            .create(true)
            .truncate(true)
            .write(true)
            .open(path)?;
        file.write_all(format!("{line}\n").as_bytes())?;
        // Reopen in append mode so every later write goes to the end, whatever else happens.
        drop(file);
        Self::open_append(path, header.len())
    }

    /// Open an existing log at `path` to add rows after the ones already there, e.g. when a run
    /// is restarted. Its first line must equal `header` (joined with `,`); an empty file gets
    /// the header written. A half-written last row (a run killed inside a write) is removed.
    ///
    /// Errors: `NotFound` if the file does not exist, `InvalidData` if its header differs (the
    /// file is then left unchanged), `InvalidInput` for a bad `header` as in
    /// [`create`](Self::create).
    pub fn append<S: AsRef<str>>(path: &Path, header: &[S]) -> io::Result<Self> {
        let want = header_line(header)?;
        let mut file = OpenOptions::new().read(true).write(true).open(path)?;
        let (first, complete) = read_first_line(&mut file)?;
        if first.is_empty() && !complete && file.metadata()?.len() == 0 {
            file.write_all(format!("{want}\n").as_bytes())?;
        } else if first != want {
            return Err(invalid_data(format!(
                "CsvLog: {} has header {first:?}, expected {want:?}",
                path.display()
            )));
        } else if !complete {
            // Only the header, without its newline.
            file.seek(SeekFrom::End(0))?;
            file.write_all(b"\n")?;
        } else {
            drop_partial_last_line(&mut file)?;
        }
        drop(file);
        Self::open_append(path, header.len())
    }

    /// [`append`](Self::append) if `path` exists, otherwise [`create`](Self::create).
    pub fn open_or_create<S: AsRef<str>>(path: &Path, header: &[S]) -> io::Result<Self> {
        match Self::append(path, header) {
            Err(e) if e.kind() == io::ErrorKind::NotFound => Self::create(path, header),
            other => other,
        }
    }

    /// Like [`append`](Self::append), but first removes the rows whose value in column
    /// `time_column` is greater than `t_max` (rewriting the file atomically). For restarting
    /// from a checkpoint at `t_max` without duplicating rows the killed run wrote after it.
    ///
    /// Errors: as [`append`](Self::append); `InvalidInput` if `time_column` is out of range;
    /// `InvalidData` if a complete row does not have one parseable number per column.
    pub fn append_up_to<S: AsRef<str>>(
        path: &Path,
        header: &[S],
        time_column: usize,
        t_max: f64,
    ) -> io::Result<Self> {
        if time_column >= header.len() {
            return Err(invalid_input(format!(
                "CsvLog: time column {time_column} out of range for {} columns",
                header.len()
            )));
        }
        // Validates the header and removes a partial last line.
        drop(Self::append(path, header)?);
        let text = std::fs::read_to_string(path)?;
        let mut rdr = ::csv::ReaderBuilder::new()
            .flexible(true)
            .trim(::csv::Trim::All)
            .from_reader(text.as_bytes());
        // Past the header line, which `append` checked.
        rdr.headers().map_err(csv_error)?;
        let start = rdr.position().byte() as usize;
        // The header line, then the rows kept, each as it was written.
        let mut kept = String::with_capacity(text.len());
        kept.push_str(&text[..start]);
        let mut dropped = false;
        let mut record = ::csv::StringRecord::new();
        for k in 0.. {
            let bad = || {
                invalid_data(format!(
                    "CsvLog: {} row {} is malformed",
                    path.display(),
                    k + 1
                ))
            };
            let begin = rdr.position().byte() as usize;
            if !rdr.read_record(&mut record).map_err(|_| bad())? {
                break;
            }
            let end = rdr.position().byte() as usize;
            if record.len() != header.len() {
                return Err(bad());
            }
            let t: f64 = record[time_column].parse().map_err(|_| bad())?;
            if t <= t_max {
                kept.push_str(&text[begin..end]);
            } else {
                dropped = true;
            }
        }
        if dropped {
            write_atomic(path, kept.as_bytes())?;
        }
        Self::open_append(path, header.len())
    }

    fn open_append(path: &Path, columns: usize) -> io::Result<Self> {
        let file = OpenOptions::new().append(true).open(path)?;
        let wtr = ::csv::WriterBuilder::new()
            .has_headers(false)
            .flexible(true)
            .buffer_capacity(ROW_BUFFER)
            .from_writer(file);
        Ok(Self {
            wtr,
            path: path.to_path_buf(),
            columns,
            cell: String::new(),
        })
    }

    /// Write one row of numbers. It reaches the OS (one `write` call) before this returns.
    ///
    /// Errors: `InvalidInput` if `values.len()` differs from the number of header columns
    /// (nothing is written); otherwise filesystem errors.
    pub fn row(&mut self, values: &[f64]) -> io::Result<()> {
        self.check_len(values.len())?;
        for &v in values {
            self.cell.clear();
            // Writing into a String cannot fail.
            let _ = write!(self.cell, "{}", Real(v));
            self.wtr.write_field(&self.cell).map_err(csv_error)?;
        }
        self.wtr.write_record(None::<&[u8]>).map_err(csv_error)?;
        self.end_row()
    }

    /// Write one row from a struct whose field names are the header ([`header_of`]; f64
    /// fields through [`real`]). It reaches the OS (one `write` call) before this returns.
    ///
    /// Errors: `InvalidInput` if the row does not have one value per header column
    /// (nothing is written); otherwise filesystem errors.
    pub fn record<T: Serialize>(&mut self, row: &T) -> io::Result<()> {
        // Serialized into a record first, to count its fields before anything is written.
        let mut cells = ::csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(Vec::new());
        cells.serialize(row).map_err(csv_error)?;
        let line = cells
            .into_inner()
            .map_err(|e| invalid_input(format!("CsvLog: {e}")))?;
        let mut rdr = ::csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_slice());
        let mut record = ::csv::ByteRecord::new();
        rdr.read_byte_record(&mut record).map_err(csv_error)?;
        self.check_len(record.len())?;
        self.wtr.write_byte_record(&record).map_err(csv_error)?;
        self.end_row()
    }

    fn check_len(&self, n: usize) -> io::Result<()> {
        if n == self.columns {
            return Ok(());
        }
        Err(invalid_input(format!(
            "CsvLog: row has {n} values but {} has {} columns",
            self.path.display(),
            self.columns
        )))
    }

    /// Hand the row in the writer's buffer to the file: one `write`, as a row is far below
    /// [`ROW_BUFFER`] (a longer one would go in several, and a kill between them leave a
    /// partial line that [`append`](Self::append) removes).
    fn end_row(&mut self) -> io::Result<()> {
        self.wtr.flush()
    }

    /// fsync the file, making all rows written so far durable across power loss.
    pub fn sync(&self) -> io::Result<()> {
        self.wtr.get_ref().sync_data()
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The number of columns every row must have.
    pub fn columns(&self) -> usize {
        self.columns
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_dir;
    use std::fs;

    /// Parse a CSV written by CsvLog into header and numeric rows.
    fn parse(text: &str) -> (Vec<String>, Vec<Vec<f64>>) {
        let mut rdr = ::csv::Reader::from_reader(text.as_bytes());
        let header = rdr.headers().unwrap().iter().map(String::from).collect();
        let rows = rdr
            .records()
            .map(|r| r.unwrap().iter().map(|c| c.parse().unwrap()).collect())
            .collect();
        (header, rows)
    }

    #[derive(Serialize, Default)]
    struct Sample {
        step: usize,
        #[serde(serialize_with = "real")]
        t: f64,
        #[serde(serialize_with = "real")]
        cd: f64,
    }

    /// Checks: a row struct gives its field names as the header and writes its fields in
    /// the module's number format (f64 through `real`: `2`, not `2.0`; `1e-5`, not
    /// `0.00001`), like `row` does; a struct with another number of fields is refused.
    #[test]
    fn struct_rows_match_number_rows() {
        let dir = test_dir("csv-struct");
        let header = header_of::<Sample>().unwrap();
        assert_eq!(header, ["step", "t", "cd"]);
        let (a, b) = (dir.join("a.csv"), dir.join("b.csv"));
        let mut rows = CsvLog::create(&a, &header).unwrap();
        let mut nums = CsvLog::create(&b, &header).unwrap();
        for (step, t, cd) in [(1, 2.0, 1e-5), (2, 0.25, f64::NAN), (3, 1e20, -0.0)] {
            rows.record(&Sample { step, t, cd }).unwrap();
            nums.row(&[step as f64, t, cd]).unwrap();
        }
        let text = fs::read_to_string(&a).unwrap();
        assert_eq!(text, fs::read_to_string(&b).unwrap());
        assert_eq!(text, "step,t,cd\n1,2,1e-5\n2,0.25,NaN\n3,1e20,-0\n");
        let mut short = CsvLog::create(&dir.join("c.csv"), &["step", "t", "cd", "cl"]).unwrap();
        let err = short.record(&Sample::default()).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert_eq!(
            fs::read_to_string(dir.join("c.csv")).unwrap(),
            "step,t,cd,cl\n"
        );
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: `create` writes the header, every row is on disk right after `row` returns
    /// (while the log is still open, as a killed run would leave it), integer values print
    /// without exponent, and all values parse back bit-for-bit.
    #[test]
    fn create_rows_flushed_and_round_trip() {
        let dir = test_dir("csv-create");
        let path = dir.join("forces.csv");
        let header = ["step", "t", "cd", "cl"];
        let mut log = CsvLog::create(&path, &header).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "step,t,cd,cl\n");
        let rows = [
            [0.0, 0.0, 1.0 / 3.0, -0.0],
            [1.0, 0.1, 1.2345678901234566e-7, f64::NAN],
            [1e15, 2.5e300, f64::INFINITY, -5e-324],
        ];
        for (k, r) in rows.iter().enumerate() {
            log.row(r).unwrap();
            let text = fs::read_to_string(&path).unwrap();
            assert_eq!(text.lines().count(), k + 2, "row {k} not flushed");
        }
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.contains("\n0,0,"), "integers without exponent: {text}");
        assert!(
            text.contains("\n1,0.1,1.2345678901234566e-7,NaN\n"),
            "{text}"
        );
        assert!(text.contains("\n1e15,2.5e300,inf,-5e-324\n"), "{text}");
        let (h, got) = parse(&text);
        assert_eq!(h, header);
        for (g, w) in got.iter().zip(&rows) {
            let gb: Vec<u64> = g.iter().map(|v| v.to_bits()).collect();
            let wb: Vec<u64> = w.iter().map(|v| v.to_bits()).collect();
            // NaN payload is not preserved by text; compare NaN-ness for it.
            for ((a, b), (x, y)) in gb.iter().zip(&wb).zip(g.iter().zip(w)) {
                if y.is_nan() {
                    assert!(x.is_nan());
                } else {
                    assert_eq!(a, b, "{x} vs {y}");
                }
            }
        }
        // `create` on an existing file truncates it.
        drop(log);
        let _log = CsvLog::create(&path, &header).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "step,t,cd,cl\n");
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: a row with the wrong number of values is an `InvalidInput` error (no panic)
    /// and writes nothing; the log stays usable afterwards.
    #[test]
    fn row_length_mismatch_is_error() {
        let dir = test_dir("csv-rowlen");
        let path = dir.join("log.csv");
        let mut log = CsvLog::create(&path, &["a", "b"]).unwrap();
        for bad in [&[][..], &[1.0][..], &[1.0, 2.0, 3.0][..]] {
            let err = log.row(bad).unwrap_err();
            assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        }
        assert_eq!(fs::read_to_string(&path).unwrap(), "a,b\n");
        log.row(&[1.0, 2.0]).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "a,b\n1,2\n");
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: `append` continues a file with the same header after its existing rows;
    /// a different header (other names, order or count) is an `InvalidData` error that leaves
    /// the file unchanged; a missing file is `NotFound`; bad header names are `InvalidInput`.
    #[test]
    fn append_checks_header() {
        let dir = test_dir("csv-append");
        let path = dir.join("energy.csv");
        {
            let mut log = CsvLog::create(&path, &["t", "ek"]).unwrap();
            log.row(&[0.0, 1.5]).unwrap();
        }
        for wrong in [
            &["t", "ep"][..],
            &["ek", "t"][..],
            &["t"][..],
            &["t", "ek", "x"][..],
        ] {
            let err = CsvLog::append(&path, wrong).unwrap_err();
            assert_eq!(err.kind(), io::ErrorKind::InvalidData, "{wrong:?}");
        }
        assert_eq!(fs::read_to_string(&path).unwrap(), "t,ek\n0,1.5\n");
        let mut log = CsvLog::append(&path, &["t", "ek"]).unwrap();
        log.row(&[0.5, 2.0]).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "t,ek\n0,1.5\n0.5,2\n");

        let err = CsvLog::append(&dir.join("none.csv"), &["t"]).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::NotFound);
        for bad in [
            &[][..],
            &["a,b"][..],
            &[""][..],
            &["q\""][..],
            &["x\ny"][..],
        ] {
            let err = CsvLog::create(&dir.join("bad.csv"), bad).unwrap_err();
            assert_eq!(err.kind(), io::ErrorKind::InvalidInput, "{bad:?}");
        }
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: `append` on a file whose last row was cut off by a kill drops that partial
    /// row, so new rows start on their own line; CRLF headers are accepted; an empty file
    /// gets the header; `open_or_create` creates a missing file.
    #[test]
    fn append_repairs_killed_write() {
        let dir = test_dir("csv-repair");
        let path = dir.join("log.csv");
        fs::write(&path, "t,v\n0,1\n1,2\n2,3.14").unwrap();
        let mut log = CsvLog::append(&path, &["t", "v"]).unwrap();
        log.row(&[2.0, 4.0]).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "t,v\n0,1\n1,2\n2,4\n");

        fs::write(&path, "t,v\r\n0,1\r\n").unwrap();
        drop(CsvLog::append(&path, &["t", "v"]).unwrap());

        fs::write(&path, "t,v").unwrap();
        CsvLog::append(&path, &["t", "v"])
            .unwrap()
            .row(&[0.0, 0.0])
            .unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "t,v\n0,0\n");

        fs::write(&path, "").unwrap();
        CsvLog::append(&path, &["t", "v"])
            .unwrap()
            .row(&[1.0, 1.0])
            .unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "t,v\n1,1\n");

        let fresh = dir.join("fresh.csv");
        CsvLog::open_or_create(&fresh, &["t"])
            .unwrap()
            .row(&[3.0])
            .unwrap();
        CsvLog::open_or_create(&fresh, &["t"])
            .unwrap()
            .row(&[4.0])
            .unwrap();
        assert_eq!(fs::read_to_string(&fresh).unwrap(), "t\n3\n4\n");
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: `append_up_to` removes rows later than the restart time (and a partial last
    /// row), keeps the rest, and continues appending; an out-of-range time column errors.
    #[test]
    fn append_up_to_drops_later_rows() {
        let dir = test_dir("csv-upto");
        let path = dir.join("log.csv");
        fs::write(&path, "step,t\n0,0\n1,0.1\n2,2e-1\n3,0.3\n4,0.4").unwrap();
        let mut log = CsvLog::append_up_to(&path, &["step", "t"], 1, 0.2).unwrap();
        log.row(&[3.0, 0.3]).unwrap();
        assert_eq!(
            fs::read_to_string(&path).unwrap(),
            "step,t\n0,0\n1,0.1\n2,2e-1\n3,0.3\n"
        );
        // Before the first row: the header alone is left.
        drop(CsvLog::append_up_to(&path, &["step", "t"], 1, -1.0).unwrap());
        assert_eq!(fs::read_to_string(&path).unwrap(), "step,t\n");
        let err = CsvLog::append_up_to(&path, &["step", "t"], 2, 0.0).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        fs::remove_dir_all(&dir).unwrap();
    }
}
