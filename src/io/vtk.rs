//! VTK XML output for ParaView: particle frames (`.vtu`) and a time collection (`.pvd`).
//!
//! Frames are VTK XML `UnstructuredGrid` files (format version 1.0) holding the particles as
//! points (`z = 0`) with one `VTK_VERTEX` cell per point, so ParaView can show them directly
//! (Points / Point Gaussian representation) and filters that need cells work too.
//!
//! Encoding: every `DataArray` is `format="binary"`, i.e. inline base64, little-endian, with
//! `header_type="UInt64"`: for each array, the 8-byte little-endian byte count of the raw data
//! followed by the raw data are base64-encoded *as one stream* (the layout VTK's own writer uses
//! for uncompressed inline binary data). No compression.
//!
//! The base64 is the standard alphabet with `=` padding (RFC 4648), from the `base64` crate.
//!
//! All files are written with [`write_atomic`], so ParaView (or a restart) never sees a
//! half-written frame or collection.

use super::atomic::write_atomic;
use base64::engine::{general_purpose::STANDARD as BASE64, Engine as _};
use std::io;
use std::path::{Path, PathBuf};

/// One point-data array of a frame. Every slice must have one value per point.
#[derive(Debug, Clone, Copy)]
pub enum PointData<'a> {
    /// A scalar field, written as `Float64` with 1 component.
    Scalar(&'a str, &'a [f64]),
    /// A 2-D vector field given by its x and y components; written as `Float64` with
    /// 3 components (z = 0) so ParaView treats it as a vector (glyphs, stream tracers).
    Vector(&'a str, &'a [f64], &'a [f64]),
    /// An integer field (particle kind, id, flags), written as `Int32` with 1 component.
    Int(&'a str, &'a [i32]),
}

impl PointData<'_> {
    /// The array's name.
    pub fn name(&self) -> &str {
        match self {
            PointData::Scalar(n, _) | PointData::Vector(n, _, _) | PointData::Int(n, _) => n,
        }
    }
}

/// VTK cell type id of a single-point cell.
const VTK_VERTEX: u8 = 1;

/// Escape a string for use inside a double-quoted XML attribute.
fn xml_escape_attr(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c => out.push(c),
        }
    }
    out
}

fn invalid(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg)
}

/// Append one `<DataArray>` element (inline base64 binary, UInt64 header) holding `raw`,
/// the little-endian bytes of the values.
fn push_data_array(out: &mut Vec<u8>, attrs: &str, raw: &[u8]) {
    out.extend_from_slice(b"        <DataArray ");
    out.extend_from_slice(attrs.as_bytes());
    out.extend_from_slice(b" format=\"binary\">\n          ");
    let mut block = Vec::with_capacity(8 + raw.len());
    block.extend_from_slice(&(raw.len() as u64).to_le_bytes());
    block.extend_from_slice(raw);
    out.extend_from_slice(BASE64.encode(&block).as_bytes());
    out.extend_from_slice(b"\n        </DataArray>\n");
}

fn f64_le_bytes(values: impl ExactSizeIterator<Item = f64>) -> Vec<u8> {
    let mut raw = Vec::with_capacity(values.len() * 8);
    for v in values {
        raw.extend_from_slice(&v.to_le_bytes());
    }
    raw
}

/// Check that all arrays have one value per point and that names are non-empty and unique.
fn validate(x: &[f64], y: &[f64], data: &[PointData]) -> io::Result<()> {
    let n = x.len();
    if y.len() != n {
        return Err(invalid(format!(
            "write_vtu: x has {n} points but y has {}",
            y.len()
        )));
    }
    for (i, d) in data.iter().enumerate() {
        let name = d.name();
        if name.is_empty() {
            return Err(invalid(format!(
                "write_vtu: point data #{i} has an empty name"
            )));
        }
        if data[..i].iter().any(|e| e.name() == name) {
            return Err(invalid(format!(
                "write_vtu: duplicate point data name {name:?}"
            )));
        }
        let lens: &[usize] = match d {
            PointData::Scalar(_, v) => &[v.len()],
            PointData::Vector(_, vx, vy) => &[vx.len(), vy.len()],
            PointData::Int(_, v) => &[v.len()],
        };
        if let Some(&bad) = lens.iter().find(|&&l| l != n) {
            return Err(invalid(format!(
                "write_vtu: point data {name:?} has {bad} values for {n} points"
            )));
        }
    }
    Ok(())
}

/// The complete `.vtu` file that [`write_vtu`] writes, as bytes (see the module docs for the
/// layout). Errors (`InvalidInput`) on arrays whose length differs from the number of points,
/// and on empty or duplicate array names.
pub fn render_vtu(x: &[f64], y: &[f64], data: &[PointData]) -> io::Result<Vec<u8>> {
    validate(x, y, data)?;
    let n = x.len();
    // Rough size: base64 of 24 B/point coordinates + cells + arrays, plus XML overhead.
    let per_point: usize = 24
        + 17
        + data
            .iter()
            .map(|d| match d {
                PointData::Scalar(..) => 8,
                PointData::Vector(..) => 24,
                PointData::Int(..) => 4,
            })
            .sum::<usize>();
    let mut out = Vec::with_capacity(n * per_point * 4 / 3 + 2048);

    out.extend_from_slice(b"<?xml version=\"1.0\"?>\n");
    out.extend_from_slice(
        b"<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" \
          header_type=\"UInt64\">\n",
    );
    out.extend_from_slice(b"  <UnstructuredGrid>\n");
    out.extend_from_slice(
        format!("    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n").as_bytes(),
    );

    // Point data; the first scalar / vector array is marked active for ParaView.
    out.extend_from_slice(b"      <PointData");
    if let Some(s) = data.iter().find(|d| matches!(d, PointData::Scalar(..))) {
        out.extend_from_slice(format!(" Scalars=\"{}\"", xml_escape_attr(s.name())).as_bytes());
    }
    if let Some(v) = data.iter().find(|d| matches!(d, PointData::Vector(..))) {
        out.extend_from_slice(format!(" Vectors=\"{}\"", xml_escape_attr(v.name())).as_bytes());
    }
    out.extend_from_slice(b">\n");
    for d in data {
        let name = xml_escape_attr(d.name());
        match d {
            PointData::Scalar(_, v) => {
                let attrs = format!("type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"1\"");
                push_data_array(&mut out, &attrs, &f64_le_bytes(v.iter().copied()));
            }
            PointData::Vector(_, vx, vy) => {
                let attrs = format!("type=\"Float64\" Name=\"{name}\" NumberOfComponents=\"3\"");
                let comps = vx.iter().zip(vy.iter()).flat_map(|(&a, &b)| [a, b, 0.0]);
                let mut raw = Vec::with_capacity(n * 24);
                for c in comps {
                    raw.extend_from_slice(&c.to_le_bytes());
                }
                push_data_array(&mut out, &attrs, &raw);
            }
            PointData::Int(_, v) => {
                let attrs = format!("type=\"Int32\" Name=\"{name}\" NumberOfComponents=\"1\"");
                let mut raw = Vec::with_capacity(n * 4);
                for i in v.iter() {
                    raw.extend_from_slice(&i.to_le_bytes());
                }
                push_data_array(&mut out, &attrs, &raw);
            }
        }
    }
    out.extend_from_slice(b"      </PointData>\n      <CellData>\n      </CellData>\n");

    // Points: x, y, 0 interleaved.
    out.extend_from_slice(b"      <Points>\n");
    let mut raw = Vec::with_capacity(n * 24);
    for (&px, &py) in x.iter().zip(y) {
        raw.extend_from_slice(&px.to_le_bytes());
        raw.extend_from_slice(&py.to_le_bytes());
        raw.extend_from_slice(&0.0f64.to_le_bytes());
    }
    push_data_array(
        &mut out,
        "type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\"",
        &raw,
    );
    out.extend_from_slice(b"      </Points>\n");

    // Cells: one vertex per point. connectivity = 0..n, offsets = 1..=n (end offsets).
    out.extend_from_slice(b"      <Cells>\n");
    let mut raw = Vec::with_capacity(n * 8);
    for i in 0..n as i64 {
        raw.extend_from_slice(&i.to_le_bytes());
    }
    push_data_array(&mut out, "type=\"Int64\" Name=\"connectivity\"", &raw);
    raw.clear();
    for i in 1..=n as i64 {
        raw.extend_from_slice(&i.to_le_bytes());
    }
    push_data_array(&mut out, "type=\"Int64\" Name=\"offsets\"", &raw);
    push_data_array(
        &mut out,
        "type=\"UInt8\" Name=\"types\"",
        &vec![VTK_VERTEX; n],
    );
    out.extend_from_slice(b"      </Cells>\n");

    out.extend_from_slice(b"    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    Ok(out)
}

/// Write a ParaView-readable VTK XML UnstructuredGrid (`.vtu`) of the points `(x[i], y[i], 0)`
/// with one `VTK_VERTEX` cell per point and the given point-data arrays. Inline base64 binary,
/// little-endian, `header_type="UInt64"` (see the module docs). Written atomically.
///
/// Errors: `InvalidInput` for length mismatches or empty/duplicate names (nothing is written),
/// otherwise those of [`write_atomic`].
pub fn write_vtu(path: &Path, x: &[f64], y: &[f64], data: &[PointData]) -> io::Result<()> {
    let bytes = render_vtu(x, y, data)?;
    write_atomic(path, &bytes)
}

/// The complete `.vti` file (VTK XML `ImageData`, format version 1.0) of scalar point
/// fields on a regular 2D grid of `nx` x `ny` points (z = 0) from `origin` every
/// `spacing`, values x fastest; the arrays encoded as in the `.vtu` frames (inline base64,
/// UInt64 headers). Errors (`InvalidInput`) on an array whose length is not nx ny, an
/// empty or duplicate name, or an empty grid.
pub fn render_vti(
    origin: [f64; 2],
    spacing: f64,
    (nx, ny): (usize, usize),
    fields: &[(&str, &[f64])],
) -> io::Result<Vec<u8>> {
    let n = nx * ny;
    if n == 0 {
        return Err(invalid("render_vti: the grid has no points".into()));
    }
    for (i, (name, v)) in fields.iter().enumerate() {
        if name.is_empty() || fields[..i].iter().any(|(m, _)| m == name) {
            return Err(invalid(format!(
                "render_vti: bad or duplicate name {name:?}"
            )));
        }
        if v.len() != n {
            return Err(invalid(format!(
                "render_vti: {name:?} has {} values for {n} points",
                v.len()
            )));
        }
    }
    let extent = format!("0 {} 0 {} 0 0", nx - 1, ny - 1);
    let mut out = Vec::new();
    out.extend_from_slice(
        format!(
            "<?xml version=\"1.0\"?>\n\
<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
  <ImageData WholeExtent=\"{extent}\" Origin=\"{:?} {:?} 0\" Spacing=\"{spacing:?} {spacing:?} {spacing:?}\">\n\
    <Piece Extent=\"{extent}\">\n      <PointData>\n",
            origin[0], origin[1]
        )
        .as_bytes(),
    );
    for (name, v) in fields {
        let attrs = format!(
            "type=\"Float64\" Name=\"{}\" NumberOfComponents=\"1\"",
            xml_escape_attr(name)
        );
        push_data_array(&mut out, &attrs, &f64_le_bytes(v.iter().copied()));
    }
    out.extend_from_slice(b"      </PointData>\n    </Piece>\n  </ImageData>\n</VTKFile>\n");
    Ok(out)
}

/// Write [`render_vti`]'s file to `path` atomically.
pub fn write_vti(
    path: &Path,
    origin: [f64; 2],
    spacing: f64,
    size: (usize, usize),
    fields: &[(&str, &[f64])],
) -> io::Result<()> {
    write_atomic(path, &render_vti(origin, spacing, size, fields)?)
}

/// A `.pvd` collection listing frames with their times, rewritten atomically after each frame,
/// so the file on disk always lists exactly the frames added so far.
///
/// For a restart, rebuild it with [`PvdWriter::with_entries`] from saved [`entries`]
/// (`Vec<(f64, String)>` serializes with serde as is), optionally dropping frames newer than
/// the checkpoint with [`PvdWriter::truncate_after`].
///
/// [`entries`]: PvdWriter::entries
#[derive(Debug, Clone, PartialEq)]
pub struct PvdWriter {
    path: PathBuf,
    entries: Vec<(f64, String)>,
}

impl PvdWriter {
    /// An empty collection that will be written to `path`. Nothing is written until
    /// [`add`](Self::add) or [`write`](Self::write).
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            entries: Vec::new(),
        }
    }

    /// A collection starting with `entries` (time, file relative to the `.pvd`), e.g. restored
    /// from a checkpoint. Nothing is written until [`add`](Self::add) or [`write`](Self::write).
    pub fn with_entries(path: impl Into<PathBuf>, entries: Vec<(f64, String)>) -> Self {
        Self {
            path: path.into(),
            entries,
        }
    }

    /// Append a frame at `time` whose file is `relative_file` (relative to the `.pvd`'s
    /// directory, as ParaView resolves it) and rewrite the collection atomically.
    ///
    /// Errors: `InvalidInput` for a non-finite time; on any error the entry is not kept, so
    /// [`entries`](Self::entries) always matches the last successfully written file.
    pub fn add(&mut self, time: f64, relative_file: &str) -> io::Result<()> {
        if !time.is_finite() {
            return Err(invalid(format!(
                "PvdWriter::add: non-finite time {time} for {relative_file:?}"
            )));
        }
        self.entries.push((time, relative_file.to_string()));
        if let Err(e) = self.write() {
            self.entries.pop();
            return Err(e);
        }
        Ok(())
    }

    /// The frames listed so far, in the order they were added.
    pub fn entries(&self) -> &[(f64, String)] {
        &self.entries
    }

    /// Where the collection is written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Drop the entries with time greater than `time` (in memory only; the next
    /// [`add`](Self::add) or [`write`](Self::write) updates the file). For restarts from a
    /// checkpoint taken at `time`.
    pub fn truncate_after(&mut self, time: f64) {
        self.entries.retain(|(t, _)| *t <= time);
    }

    /// The `.pvd` file contents. Times use Rust's shortest round-trip formatting.
    pub fn render(&self) -> String {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n\
<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for (t, file) in &self.entries {
            s.push_str(&format!(
                "    <DataSet timestep=\"{t}\" group=\"\" part=\"0\" file=\"{}\"/>\n",
                xml_escape_attr(file)
            ));
        }
        s.push_str("  </Collection>\n</VTKFile>\n");
        s
    }

    /// Rewrite the collection file atomically with the current entries.
    pub fn write(&self) -> io::Result<()> {
        write_atomic(&self.path, self.render().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::test_dir;
    use std::fs;

    // ---- minimal XML parser (checks well-formedness) and base64 decoder, test-only ----

    #[derive(Debug)]
    struct Element {
        name: String,
        attrs: Vec<(String, String)>,
        children: Vec<Element>,
        text: String,
    }

    impl Element {
        fn attr(&self, key: &str) -> Option<&str> {
            self.attrs
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
        }
        fn child(&self, name: &str) -> &Element {
            self.children
                .iter()
                .find(|c| c.name == name)
                .unwrap_or_else(|| panic!("<{}> has no <{name}>", self.name))
        }
        fn children_named<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Element> {
            self.children.iter().filter(move |c| c.name == name)
        }
    }

    fn unescape(s: &str) -> String {
        let mut out = String::new();
        let mut rest = s;
        while let Some(i) = rest.find('&') {
            out.push_str(&rest[..i]);
            let end = rest[i..].find(';').expect("unterminated entity") + i;
            let ent = &rest[i + 1..end];
            out.push(match ent {
                "amp" => '&',
                "lt" => '<',
                "gt" => '>',
                "quot" => '"',
                "apos" => '\'',
                _ if ent.starts_with('#') => {
                    char::from_u32(ent[1..].parse().expect("numeric entity")).unwrap()
                }
                _ => panic!("unknown entity &{ent};"),
            });
            rest = &rest[end + 1..];
        }
        out.push_str(rest);
        out
    }

    fn is_name_char(c: char) -> bool {
        c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ':')
    }

    /// Parse `doc` (an XML declaration, then exactly one root element, no comments/CDATA,
    /// which our writers never emit), panicking on anything that is not well-formed.
    fn parse_xml(doc: &str) -> Element {
        let mut s = doc;
        assert!(s.starts_with("<?xml "), "missing XML declaration");
        let end = s.find("?>").expect("unterminated declaration");
        s = &s[end + 2..];
        let mut stack: Vec<Element> = Vec::new();
        let mut root: Option<Element> = None;
        loop {
            let lt = s.find('<');
            let text = &s[..lt.unwrap_or(s.len())];
            assert!(!text.contains('>'), "stray '>' in text {text:?}");
            match stack.last_mut() {
                Some(top) => top.text.push_str(&unescape(text)),
                None => assert!(text.trim().is_empty(), "text outside root: {text:?}"),
            }
            let Some(lt) = lt else { break };
            s = &s[lt + 1..];
            let gt = s.find('>').expect("unterminated tag");
            let tag = &s[..gt];
            s = &s[gt + 1..];
            if let Some(name) = tag.strip_prefix('/') {
                let el = stack.pop().expect("close tag without open tag");
                assert_eq!(el.name, name.trim_end(), "mismatched close tag");
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None => {
                        assert!(root.is_none(), "two root elements");
                        root = Some(el);
                    }
                }
                continue;
            }
            let (body, self_closing) = match tag.strip_suffix('/') {
                Some(b) => (b, true),
                None => (tag, false),
            };
            let name_end = body.find(|c: char| !is_name_char(c)).unwrap_or(body.len());
            let name = &body[..name_end];
            assert!(!name.is_empty(), "empty tag name in <{tag}>");
            let mut rest = &body[name_end..];
            let mut attrs: Vec<(String, String)> = Vec::new();
            loop {
                let trimmed = rest.trim_start();
                if trimmed.is_empty() {
                    break;
                }
                assert!(
                    trimmed.len() < rest.len(),
                    "attributes need whitespace: <{tag}>"
                );
                let eq = trimmed.find('=').expect("attribute without '='");
                let key = &trimmed[..eq];
                assert!(
                    key.chars().all(is_name_char) && !key.is_empty(),
                    "key {key:?}"
                );
                let after = trimmed[eq + 1..].strip_prefix('"').expect("unquoted value");
                let close = after.find('"').expect("unterminated value");
                let raw = &after[..close];
                assert!(!raw.contains('<'), "'<' in attribute value");
                assert!(
                    attrs.iter().all(|(k, _)| k != key),
                    "duplicate attribute {key}"
                );
                attrs.push((key.to_string(), unescape(raw)));
                rest = &after[close + 1..];
            }
            let el = Element {
                name: name.to_string(),
                attrs,
                children: Vec::new(),
                text: String::new(),
            };
            if self_closing {
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None => {
                        assert!(root.is_none(), "two root elements");
                        root = Some(el);
                    }
                }
            } else {
                assert!(root.is_none(), "content after the root element");
                stack.push(el);
            }
        }
        assert!(stack.is_empty(), "unclosed elements: {:?}", stack.len());
        root.expect("no root element")
    }

    /// Strict decoder for padded standard base64 (ignores surrounding whitespace only).
    fn base64_decode(text: &str) -> Vec<u8> {
        BASE64
            .decode(text.trim())
            .expect("valid padded standard base64")
    }

    /// Decode a binary DataArray: check the UInt64 byte-count header and return the payload.
    fn payload(el: &Element) -> Vec<u8> {
        assert_eq!(el.name, "DataArray");
        assert_eq!(el.attr("format"), Some("binary"));
        let bytes = base64_decode(&el.text);
        assert!(bytes.len() >= 8, "missing header");
        let len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        assert_eq!(len, bytes.len() - 8, "header byte count != payload length");
        bytes[8..].to_vec()
    }

    fn as_f64(b: &[u8]) -> Vec<u64> {
        assert_eq!(b.len() % 8, 0);
        b.chunks(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    fn as_i64(b: &[u8]) -> Vec<i64> {
        b.chunks(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    fn piece(root: &Element) -> &Element {
        root.child("UnstructuredGrid").child("Piece")
    }

    fn point_array<'a>(root: &'a Element, name: &str) -> &'a Element {
        piece(root)
            .child("PointData")
            .children_named("DataArray")
            .find(|a| a.attr("Name") == Some(name))
            .unwrap_or_else(|| panic!("no point array {name}"))
    }

    // ---- tests ----

    /// Checks: the written .vtu is well-formed XML with the VTK UnstructuredGrid structure,
    /// NumberOfPoints/NumberOfCells are correct, and decoding the base64 gives the point
    /// coordinates (x, y, 0) and every point-data array back bit-for-bit (incl. -0.0, NaN,
    /// subnormals), with correct vertex cells.
    #[test]
    fn vtu_round_trips_bit_for_bit() {
        let dir = test_dir("vtu-roundtrip");
        let path = dir.join("frame_000001.vtu");
        let x = [0.0, -0.0, 0.1, 1.0e-310, -2.5e6];
        let y = [1.0 / 3.0, f64::NAN, -7.25, f64::MIN_POSITIVE, 42.0];
        let p = [101325.0, -1.0, 0.0, f64::INFINITY, 1e-300];
        let ux = [1.0, 2.0, 3.0, 4.0, 5.0];
        let uy = [-1.0, -2.0, -3.0, -4.0, -0.5];
        let kind = [0, 1, 2, -1, i32::MAX];
        write_vtu(
            &path,
            &x,
            &y,
            &[
                PointData::Scalar("pressure", &p),
                PointData::Vector("velocity", &ux, &uy),
                PointData::Int("kind", &kind),
            ],
        )
        .unwrap();

        let text = fs::read_to_string(&path).unwrap();
        let root = parse_xml(&text);
        assert_eq!(root.name, "VTKFile");
        assert_eq!(root.attr("type"), Some("UnstructuredGrid"));
        assert_eq!(root.attr("header_type"), Some("UInt64"));
        assert_eq!(root.attr("byte_order"), Some("LittleEndian"));
        let pc = piece(&root);
        assert_eq!(pc.attr("NumberOfPoints"), Some("5"));
        assert_eq!(pc.attr("NumberOfCells"), Some("5"));
        assert_eq!(pc.child("PointData").attr("Scalars"), Some("pressure"));
        assert_eq!(pc.child("PointData").attr("Vectors"), Some("velocity"));

        // Points: (x, y, 0) interleaved, bit-for-bit.
        let pts = pc.child("Points").child("DataArray");
        assert_eq!(pts.attr("type"), Some("Float64"));
        assert_eq!(pts.attr("NumberOfComponents"), Some("3"));
        let want: Vec<f64> = x.iter().zip(&y).flat_map(|(&a, &b)| [a, b, 0.0]).collect();
        assert_eq!(as_f64(&payload(pts)), bits(&want));

        // Scalar array bit-for-bit.
        let pa = point_array(&root, "pressure");
        assert_eq!(pa.attr("type"), Some("Float64"));
        assert_eq!(as_f64(&payload(pa)), bits(&p));

        // Vector array as 3 components with z = 0.
        let va = point_array(&root, "velocity");
        assert_eq!(va.attr("NumberOfComponents"), Some("3"));
        let want: Vec<f64> = ux
            .iter()
            .zip(&uy)
            .flat_map(|(&a, &b)| [a, b, 0.0])
            .collect();
        assert_eq!(as_f64(&payload(va)), bits(&want));

        // Int array.
        let ka = point_array(&root, "kind");
        assert_eq!(ka.attr("type"), Some("Int32"));
        let got: Vec<i32> = payload(ka)
            .chunks(4)
            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(got, kind);

        // Cells: one VTK_VERTEX per point.
        let cells = pc.child("Cells");
        let arr = |n: &str| {
            cells
                .children_named("DataArray")
                .find(|a| a.attr("Name") == Some(n))
                .unwrap()
        };
        assert_eq!(as_i64(&payload(arr("connectivity"))), vec![0, 1, 2, 3, 4]);
        assert_eq!(as_i64(&payload(arr("offsets"))), vec![1, 2, 3, 4, 5]);
        assert_eq!(payload(arr("types")), vec![1u8; 5]);
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: for 0..=4 points (every base64 padding case of header + payload) the file is
    /// well-formed, NumberOfPoints matches, and the coordinates decode exactly.
    #[test]
    fn vtu_point_counts_and_padding() {
        for n in 0..=4usize {
            let x: Vec<f64> = (0..n).map(|i| i as f64 * 0.5).collect();
            let y: Vec<f64> = (0..n).map(|i| -(i as f64)).collect();
            let ids: Vec<i32> = (0..n as i32).collect();
            let bytes = render_vtu(&x, &y, &[PointData::Int("id", &ids)]).unwrap();
            let root = parse_xml(std::str::from_utf8(&bytes).unwrap());
            let pc = piece(&root);
            assert_eq!(pc.attr("NumberOfPoints"), Some(n.to_string().as_str()));
            assert_eq!(pc.attr("NumberOfCells"), Some(n.to_string().as_str()));
            let pts = payload(pc.child("Points").child("DataArray"));
            assert_eq!(pts.len(), 24 * n);
            let want: Vec<f64> = x.iter().zip(&y).flat_map(|(&a, &b)| [a, b, 0.0]).collect();
            assert_eq!(as_f64(&pts), bits(&want));
            assert_eq!(payload(point_array(&root, "id")).len(), 4 * n);
        }
    }

    /// Checks: array names with XML special characters are escaped (file stays well-formed)
    /// and read back unchanged.
    #[test]
    fn vtu_escapes_names() {
        let name = "a<b & \"c\" 'd'>";
        let v = [1.0, 2.0];
        let bytes = render_vtu(&[0.0, 1.0], &[0.0, 0.0], &[PointData::Scalar(name, &v)]).unwrap();
        let root = parse_xml(std::str::from_utf8(&bytes).unwrap());
        assert_eq!(piece(&root).child("PointData").attr("Scalars"), Some(name));
        assert_eq!(as_f64(&payload(point_array(&root, name))), bits(&v));
    }

    /// Checks: length mismatches and empty / duplicate names are `InvalidInput` errors (not
    /// panics) and no file is created.
    #[test]
    fn vtu_rejects_bad_input_without_writing() {
        let dir = test_dir("vtu-bad");
        let path = dir.join("bad.vtu");
        let two = [1.0, 2.0];
        let three = [1.0, 2.0, 3.0];
        let i2 = [1, 2];
        let cases: Vec<(&[f64], &[f64], Vec<PointData>)> = vec![
            (&two, &three, vec![]),
            (&two, &two, vec![PointData::Scalar("p", &three)]),
            (&two, &two, vec![PointData::Vector("u", &two, &three)]),
            (&three, &three, vec![PointData::Int("k", &i2)]),
            (&two, &two, vec![PointData::Scalar("", &two)]),
            (
                &two,
                &two,
                vec![PointData::Scalar("p", &two), PointData::Int("p", &i2)],
            ),
        ];
        for (x, y, data) in cases {
            let err = write_vtu(&path, x, y, &data).unwrap_err();
            assert_eq!(err.kind(), io::ErrorKind::InvalidInput, "{err}");
        }
        assert!(fs::read_dir(&dir).unwrap().next().is_none());
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: the .pvd lists entries in the order added with their times (round-trip
    /// formatted) and files, is well-formed after every add, `with_entries` continues an
    /// existing list, `truncate_after` drops later frames, and a non-finite time is an error
    /// that leaves the entries unchanged.
    #[test]
    fn pvd_lists_entries_in_order() {
        let dir = test_dir("pvd");
        let path = dir.join("run.pvd");
        let mut pvd = PvdWriter::new(&path);
        let frames = [
            (0.0, "frames/f_000000.vtu"),
            (1.0e-7, "frames/f_000001.vtu"),
            (0.1, "frames/f_000002.vtu"),
            (2.5, "frames/f_000003.vtu"),
        ];
        for (k, &(t, f)) in frames.iter().enumerate() {
            pvd.add(t, f).unwrap();
            let root = parse_xml(&fs::read_to_string(&path).unwrap());
            assert_eq!(root.attr("type"), Some("Collection"));
            let sets: Vec<&Element> = root.child("Collection").children_named("DataSet").collect();
            assert_eq!(sets.len(), k + 1);
            for (ds, &(t, f)) in sets.iter().zip(&frames) {
                let ts: f64 = ds.attr("timestep").unwrap().parse().unwrap();
                assert_eq!(ts.to_bits(), f64::to_bits(t));
                assert_eq!(ds.attr("file"), Some(f));
            }
        }
        let want: Vec<(f64, String)> = frames.iter().map(|&(t, f)| (t, f.to_string())).collect();
        assert_eq!(pvd.entries(), want.as_slice());

        let err = pvd.add(f64::NAN, "nan.vtu").unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidInput);
        assert_eq!(pvd.entries().len(), 4);

        // Restart: restore, drop frames after t = 0.1, continue.
        let mut restored = PvdWriter::with_entries(&path, pvd.entries().to_vec());
        restored.truncate_after(0.1);
        restored.add(0.2, "frames/f_000002b.vtu").unwrap();
        let root = parse_xml(&fs::read_to_string(&path).unwrap());
        let files: Vec<&str> = root
            .child("Collection")
            .children_named("DataSet")
            .map(|d| d.attr("file").unwrap())
            .collect();
        assert_eq!(
            files,
            [
                "frames/f_000000.vtu",
                "frames/f_000001.vtu",
                "frames/f_000002.vtu",
                "frames/f_000002b.vtu"
            ]
        );

        // A failed write (directory gone) keeps entries consistent with the last good file.
        let mut orphan = PvdWriter::new(dir.join("missing").join("x.pvd"));
        assert!(orphan.add(0.0, "a.vtu").is_err());
        assert!(orphan.entries().is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Checks: the `.vti` is well-formed VTK ImageData with the extent, origin and spacing
    /// of the grid, and its arrays decode bit for bit (NaN included); a wrong length, a
    /// duplicate name and an empty grid are errors.
    #[test]
    fn vti_round_trips_bit_for_bit() {
        let omega = [0.5, -1.0, f64::NAN, 2.0, 0.0, -0.0];
        let phi = [1.0, 0.9, 0.0, 0.5, 1.0 / 3.0, 1e-300];
        let bytes = render_vti(
            [-1.5, 0.25],
            0.1,
            (3, 2),
            &[("omega", &omega), ("phi", &phi)],
        )
        .unwrap();
        let root = parse_xml(std::str::from_utf8(&bytes).unwrap());
        assert_eq!(root.attr("type"), Some("ImageData"));
        assert_eq!(root.attr("header_type"), Some("UInt64"));
        let img = root.child("ImageData");
        assert_eq!(img.attr("WholeExtent"), Some("0 2 0 1 0 0"));
        assert_eq!(img.attr("Origin"), Some("-1.5 0.25 0"));
        assert_eq!(img.attr("Spacing"), Some("0.1 0.1 0.1"));
        let pd = img.child("Piece").child("PointData");
        let arr = |n: &str| {
            pd.children_named("DataArray")
                .find(|a| a.attr("Name") == Some(n))
                .unwrap()
        };
        assert_eq!(as_f64(&payload(arr("omega"))), bits(&omega));
        assert_eq!(as_f64(&payload(arr("phi"))), bits(&phi));
        assert!(render_vti([0.0; 2], 1.0, (3, 2), &[("a", &omega[..5])]).is_err());
        assert!(render_vti([0.0; 2], 1.0, (3, 2), &[("a", &omega), ("a", &phi)]).is_err());
        assert!(render_vti([0.0; 2], 1.0, (0, 2), &[]).is_err());
    }
}
