//! Parsing and checking a case file, with every error turned into a [`CaseError`] that
//! names the dotted key, the value as written, what is allowed, and the line.
//!
//! The text is parsed twice: once into a spanned [`DeTable`], which gives every key's and
//! value's byte range (so errors can point at lines and quote the value as written), and
//! once by serde into [`Case`]. Serde errors carry only a message and a span; the span is
//! matched against the spanned tree to recover the dotted key.

use std::ops::Range;

use serde::de::DeserializeOwned;
use toml::de::{DeTable, DeValue};

use super::{
    BackendChoice, Case, CaseError, InitialPressure, InitialVelocity, Method, Preconditioner, Side,
    SurfaceWave,
};

/// Slack when checking that fluid rectangles lie inside the domain.
const INSIDE_TOLERANCE: f64 = 1e-12;

/// Parses `text` into a [`Case`] and checks it; `file` only names it in errors.
pub(super) fn parse(text: &str, file: &str) -> Result<Case, CaseError> {
    let source = Source::parse(text, file)?;
    source.check_shape()?;
    let case: Case = toml::from_str(text).map_err(|e| source.serde_error(&e))?;
    source.check_pairs()?;
    Checker {
        src: &source,
        case: &case,
    }
    .run()?;
    Ok(case)
}

/// What a node of the spanned tree holds, as far as error messages care.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// A table opened by a `[header]` (the value span is the header).
    HeaderTable,
    /// An inline table `{ ... }` or a dotted-key table.
    Table,
    /// A non-empty array whose elements are all tables: `[[header]]` sections (then
    /// `header` is true and the value span is the first header) or inline `[{..}, {..}]`.
    ArrayOfTables {
        header: bool,
    },
    /// An inline array with this many elements.
    Array(usize),
    Scalar,
}

/// One key (or array element) of the document and where it was written.
#[derive(Debug)]
struct Node {
    /// Dotted path: `resolution.dx`, `fluid[1].x`, `domain.x[0]`.
    path: String,
    /// Nesting depth of `path` (number of keys and indices).
    depth: usize,
    /// Span of the key; `None` for array elements.
    key: Option<Range<usize>>,
    /// Span of the value (for header tables: of the header).
    value: Range<usize>,
    kind: Kind,
}

/// The case text with the spans of every key in it.
struct Source<'a> {
    file: &'a str,
    text: &'a str,
    nodes: Vec<Node>,
}

impl<'a> Source<'a> {
    /// Parses the TOML syntax; a syntax error becomes a [`CaseError`] at its line.
    fn parse(text: &'a str, file: &'a str) -> Result<Self, CaseError> {
        let mut source = Source {
            file,
            text,
            nodes: Vec::new(),
        };
        match DeTable::parse(text) {
            Ok(root) => {
                index_table(root.get_ref(), "", 0, text, &mut source.nodes);
                Ok(source)
            }
            Err(e) => Err(source.syntax_error(&e)),
        }
    }

    fn node(&self, path: &str) -> Option<&Node> {
        self.nodes.iter().find(|n| n.path == path)
    }

    /// 1-based line of byte offset `at`.
    fn line_of(&self, at: usize) -> usize {
        let at = at.min(self.text.len());
        1 + self.text.as_bytes()[..at]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
    }

    /// The source text in `span`, on one line and shortened if long.
    fn snippet(&self, span: &Range<usize>) -> String {
        one_line(self.text.get(span.clone()).unwrap_or(""))
    }

    /// The value of a node as written, or a short description for tables.
    fn value_text(&self, node: &Node) -> String {
        match node.kind {
            Kind::HeaderTable => "(table)".to_owned(),
            Kind::ArrayOfTables { header: true } => "(array of tables)".to_owned(),
            _ => self.snippet(&node.value),
        }
    }

    /// The line of a node: that of its key, or for array elements of the element.
    fn node_line(&self, node: &Node) -> usize {
        self.line_of(node.key.as_ref().unwrap_or(&node.value).start)
    }

    /// An error at `key`: the line and the value as written come from the source when the
    /// key (or, for the line, its nearest written ancestor) is there; else `fallback`.
    fn error_at(&self, key: &str, fallback: String, allowed: String) -> CaseError {
        let mut line = None;
        let mut value = fallback;
        if let Some(node) = self.node(key) {
            line = Some(self.node_line(node));
            value = self.value_text(node);
        } else {
            let mut path = key;
            while let Some(parent) = parent_path(path) {
                if let Some(node) = self.node(parent) {
                    line = Some(self.node_line(node));
                    break;
                }
                path = parent;
            }
        }
        CaseError {
            file: self.file.to_owned(),
            line,
            key: key.to_owned(),
            value,
            allowed,
        }
    }

    /// A TOML syntax error: the key is guessed from the text of the line it is on.
    fn syntax_error(&self, e: &toml::de::Error) -> CaseError {
        let message = first_line(e.message());
        let Some(span) = e.span() else {
            return CaseError {
                file: self.file.to_owned(),
                line: None,
                key: String::new(),
                value: String::new(),
                allowed: format!("invalid TOML: {message}"),
            };
        };
        let line = self.line_of(span.start);
        let line_text = self.text.split('\n').nth(line - 1).unwrap_or("");
        let (key, value) = match key_on_line(line_text) {
            Some((key, value)) => (join(&table_at_line(self.text, line), &key), value),
            None => (String::new(), line_text.trim().to_owned()),
        };
        let value = one_line(&value);
        CaseError {
            file: self.file.to_owned(),
            line: Some(line),
            key,
            value,
            allowed: format!("invalid TOML: {message}"),
        }
    }

    /// Top-level tables must be tables and `fluid` an array of tables; checked before serde,
    /// whose messages for these are confusing (`invalid type: map, expected f64`).
    fn check_shape(&self) -> Result<(), CaseError> {
        const TABLES: [&str; 10] = [
            "domain",
            "physics",
            "resolution",
            "time",
            "solver",
            "shifting",
            "free_surface",
            "rhie_chow",
            "output",
            "checkpoint",
        ];
        for node in self.nodes.iter().filter(|n| n.depth == 1) {
            let table = matches!(node.kind, Kind::HeaderTable | Kind::Table);
            if TABLES.contains(&node.path.as_str()) && !table {
                return Err(self.error_at(
                    &node.path,
                    String::new(),
                    format!("must be a table: [{}]", node.path),
                ));
            }
            if node.path == "fluid" && !matches!(node.kind, Kind::ArrayOfTables { .. }) {
                let allowed = match node.kind {
                    Kind::Array(0) => "at least one [[fluid]] region is required",
                    _ => "must be an array of tables: one [[fluid]] per fluid rectangle",
                };
                return Err(self.error_at(&node.path, String::new(), allowed.to_owned()));
            }
        }
        Ok(())
    }

    /// Serde reads `[f64; 2]` from any array of at least two elements and ignores the
    /// rest; a third coordinate is a mistake worth reporting.
    fn check_pairs(&self) -> Result<(), CaseError> {
        for node in &self.nodes {
            let pair = matches!(
                node.path.as_str(),
                "domain.x" | "domain.y" | "physics.gravity"
            ) || (node.path.starts_with("fluid[")
                && (node.path.ends_with("].x") || node.path.ends_with("].y"))
                && node.depth == 3);
            if pair && node.kind != Kind::Array(2) {
                return Err(self.error_at(
                    &node.path,
                    String::new(),
                    "must be an array of 2 numbers".to_owned(),
                ));
            }
        }
        Ok(())
    }

    /// Turns a serde error into a [`CaseError`] naming the key it is about.
    fn serde_error(&self, e: &toml::de::Error) -> CaseError {
        let message = first_line(e.message());
        let span = e.span();

        if let Some(field) = backticked_after(message, "missing field ") {
            let table = span
                .as_ref()
                .and_then(|s| self.deepest(|n| n.value == *s && n.is_table()))
                .map(|n| n.path.as_str())
                .unwrap_or("");
            let key = join(table, &field);
            let allowed = match key.as_str() {
                "fluid" => "at least one [[fluid]] region is required".to_owned(),
                "domain" | "resolution" | "time" => format!("a [{key}] table is required"),
                _ => "a value is required".to_owned(),
            };
            let mut err = self.error_at(&key, "(missing)".to_owned(), allowed);
            err.value = "(missing)".to_owned();
            if table.is_empty() {
                err.line = None;
            }
            return err;
        }

        let node = span.as_ref().and_then(|s| self.node_at(s));
        let key = node.map(|n| n.path.clone()).unwrap_or_default();
        let value = match (node, &span) {
            (Some(n), _) => self.value_text(n),
            (None, Some(s)) => self.snippet(s),
            (None, None) => String::new(),
        };
        let line = span.as_ref().map(|s| self.line_of(s.start));

        let allowed = if message.starts_with("unknown field ") {
            match message.split_once(", expected ") {
                Some((_, expected)) => format!("one of: {}", backticked(expected).join(", ")),
                None => "no keys are allowed here".to_owned(),
            }
        } else if message.starts_with("unknown variant ") {
            let variants = message
                .split_once(", expected ")
                .map(|(_, e)| backticked(e))
                .unwrap_or_default();
            quoted_list(&variants)
        } else if message == "wanted string or table" {
            must_be("a string", &key)
        } else if let Some((_, expected)) = ["invalid type: ", "invalid value: ", "invalid length "]
            .iter()
            .find(|p| message.starts_with(*p))
            .and_then(|_| message.rsplit_once(", expected "))
        {
            must_be(expected, &key)
        } else {
            message.to_owned()
        };

        CaseError {
            file: self.file.to_owned(),
            line,
            key,
            value,
            allowed,
        }
    }

    /// The deepest node satisfying `pred`.
    fn deepest(&self, pred: impl Fn(&Node) -> bool) -> Option<&Node> {
        self.nodes
            .iter()
            .filter(|n| pred(n))
            .max_by_key(|n| n.depth)
    }

    /// The node a serde error span points at: the deepest one whose key or value span is
    /// exactly `span`, else the narrowest value containing its start.
    fn node_at(&self, span: &Range<usize>) -> Option<&Node> {
        self.deepest(|n| n.value == *span || n.key.as_ref() == Some(span))
            .or_else(|| {
                self.nodes
                    .iter()
                    .filter(|n| n.value.start <= span.start && span.start < n.value.end)
                    .min_by_key(|n| (n.value.len(), std::cmp::Reverse(n.depth)))
            })
    }
}

impl Node {
    fn is_table(&self) -> bool {
        matches!(self.kind, Kind::HeaderTable | Kind::Table)
    }
}

/// `s` on one line, shortened if long.
fn one_line(s: &str) -> String {
    const MAX: usize = 60;
    let mut line = s.split_whitespace().collect::<Vec<_>>().join(" ");
    if line.chars().count() > MAX {
        line = line.chars().take(MAX).collect::<String>() + "...";
    }
    line
}

fn index_table(table: &DeTable<'_>, prefix: &str, depth: usize, text: &str, out: &mut Vec<Node>) {
    for (key, value) in table.iter() {
        let path = join(prefix, key.get_ref());
        out.push(Node {
            path: path.clone(),
            depth: depth + 1,
            key: Some(key.span()),
            value: value.span(),
            kind: kind_of(value.get_ref(), &value.span(), text),
        });
        index_value(value.get_ref(), &path, depth + 1, text, out);
    }
}

fn index_value(value: &DeValue<'_>, path: &str, depth: usize, text: &str, out: &mut Vec<Node>) {
    match value {
        DeValue::Table(table) => index_table(table, path, depth, text, out),
        DeValue::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                let item_path = format!("{path}[{i}]");
                out.push(Node {
                    path: item_path.clone(),
                    depth: depth + 1,
                    key: None,
                    value: item.span(),
                    kind: kind_of(item.get_ref(), &item.span(), text),
                });
                index_value(item.get_ref(), &item_path, depth + 1, text, out);
            }
        }
        _ => {}
    }
}

fn kind_of(value: &DeValue<'_>, span: &Range<usize>, text: &str) -> Kind {
    let written = text.get(span.clone()).unwrap_or("").trim_start();
    match value {
        DeValue::Table(_) if written.starts_with('[') => Kind::HeaderTable,
        DeValue::Table(_) => Kind::Table,
        DeValue::Array(items)
            if !items.is_empty()
                && items
                    .iter()
                    .all(|i| matches!(i.get_ref(), DeValue::Table(_))) =>
        {
            Kind::ArrayOfTables {
                header: written.starts_with("[["),
            }
        }
        DeValue::Array(items) => Kind::Array(items.len()),
        _ => Kind::Scalar,
    }
}

/// `prefix.key`, quoting `key` when it is not a bare TOML key.
fn join(prefix: &str, key: &str) -> String {
    let bare = !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    let key = if bare {
        key.to_owned()
    } else {
        format!("{key:?}")
    };
    if prefix.is_empty() {
        key
    } else {
        format!("{prefix}.{key}")
    }
}

/// `a.b[2]` -> `a.b`, `a.b` -> `a`, `a` -> None. Quoted keys with dots may be cut wrongly;
/// this only picks a line to point at.
fn parent_path(path: &str) -> Option<&str> {
    let cut = path.rfind(['.', '['])?;
    Some(&path[..cut])
}

fn first_line(s: &str) -> &str {
    s.lines().next().unwrap_or("").trim()
}

/// The items written between backticks in `s`.
fn backticked(s: &str) -> Vec<String> {
    s.split('`').skip(1).step_by(2).map(str::to_owned).collect()
}

/// The first backticked item after `prefix` when `s` starts with it.
fn backticked_after(s: &str, prefix: &str) -> Option<String> {
    backticked(s.strip_prefix(prefix)?).into_iter().next()
}

fn quoted_list(items: &[String]) -> String {
    let quoted: Vec<String> = items.iter().map(|v| format!("{v:?}")).collect();
    format!("one of: {}", quoted.join(", "))
}

/// "must be ..." for a serde `expected` phrase, in case-file words.
fn must_be(expected: &str, key: &str) -> String {
    if let Some(variants) = enum_variants(key) {
        return quoted_list(&variants);
    }
    let what = match expected {
        "f64" | "f32" => "a number",
        "usize" | "u64" | "u32" | "u16" | "u8" => "a non-negative integer",
        "a boolean" => "true or false",
        "an array of length 2" => "an array of 2 numbers",
        "a sequence" => "an array",
        e if e.starts_with("struct ") || e == "a map" => "a table",
        e => e,
    };
    format!("must be {what}")
}

/// The variants of the enum stored at `key`, if it holds one.
fn enum_variants(key: &str) -> Option<Vec<String>> {
    match key {
        "domain.left" | "domain.right" | "domain.bottom" | "domain.top" => Some(variants::<Side>()),
        "physics.initial_velocity" => Some(variants::<InitialVelocity>()),
        "physics.initial_pressure" => Some(variants::<InitialPressure>()),
        "solver.preconditioner" => Some(variants::<Preconditioner>()),
        "solver.method" => Some(variants::<Method>()),
        "solver.backend" => Some(variants::<BackendChoice>()),
        _ => None,
    }
}

/// The serde names of an enum's variants, read from the error for an empty variant name
/// (so they cannot drift from the schema).
fn variants<T: DeserializeOwned>() -> Vec<String> {
    match toml::Value::String(String::new()).try_into::<T>() {
        Ok(_) => Vec::new(),
        Err(e) => e
            .message()
            .split_once(", expected ")
            .map(|(_, expected)| backticked(expected))
            .unwrap_or_default(),
    }
}

/// For a syntax error: the key and the value text on a `key = value` line.
fn key_on_line(line: &str) -> Option<(String, String)> {
    let line = line.trim();
    if line.starts_with('[') || line.starts_with('#') {
        return None;
    }
    let (key, value) = line.split_once('=')?;
    let key = key.trim();
    let plain = !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-. \"'".contains(c));
    if !plain {
        return None;
    }
    let key: Vec<&str> = key
        .split('.')
        .map(|k| k.trim().trim_matches(['"', '\'']))
        .collect();
    Some((key.join("."), value.trim().to_owned()))
}

/// For a syntax error: the table whose body holds `line` (1-based), from the headers above
/// it (`[[fluid]]` headers counted into `fluid[i]`). Best effort: ignores multi-line strings.
fn table_at_line(text: &str, line: usize) -> String {
    let mut table = String::new();
    let mut counts: Vec<(String, usize)> = Vec::new();
    for l in text.split('\n').take(line.saturating_sub(1)) {
        let l = l.trim();
        if let Some(rest) = l.strip_prefix("[[") {
            let name = rest.split("]]").next().unwrap_or("").trim().to_owned();
            let count = match counts.iter_mut().find(|(n, _)| *n == name) {
                Some((_, c)) => {
                    *c += 1;
                    *c
                }
                None => {
                    counts.push((name.clone(), 0));
                    0
                }
            };
            table = format!("{name}[{count}]");
        } else if let Some(rest) = l.strip_prefix('[') {
            table = rest.split(']').next().unwrap_or("").trim().to_owned();
        }
    }
    table
}

/// The range checks on a parsed case, in file order; the first failure is returned.
struct Checker<'s, 'a> {
    src: &'s Source<'a>,
    case: &'s Case,
}

type Check = Result<(), CaseError>;

fn pair(v: [f64; 2]) -> String {
    format!("[{:?}, {:?}]", v[0], v[1])
}

fn side_name(side: Side) -> String {
    toml::Value::try_from(side)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_else(|| format!("{side:?}"))
}

impl Checker<'_, '_> {
    fn ensure(&self, ok: bool, key: &str, fallback: String, allowed: impl Into<String>) -> Check {
        if ok {
            Ok(())
        } else {
            Err(self.src.error_at(key, fallback, allowed.into()))
        }
    }

    fn positive(&self, v: f64, key: &str, allowed: &str) -> Check {
        self.ensure(v > 0.0 && v.is_finite(), key, format!("{v:?}"), allowed)
    }

    /// `lo <(=) v <(=) hi` with the bounds open or closed as the interval text says.
    fn within(&self, v: f64, key: &str, lo: (f64, bool), hi: (f64, bool)) -> Check {
        let above = if lo.1 { v >= lo.0 } else { v > lo.0 };
        let below = if hi.1 { v <= hi.0 } else { v < hi.0 };
        let interval = format!(
            "{}{}, {}{}",
            if lo.1 { '[' } else { '(' },
            lo.0,
            hi.0,
            if hi.1 { ']' } else { ')' }
        );
        self.ensure(
            above && below,
            key,
            format!("{v:?}"),
            format!("must be in {interval}"),
        )
    }

    fn run(&self) -> Check {
        self.domain()?;
        self.fluid()?;
        self.physics()?;
        self.resolution()?;
        self.time()?;
        self.solver()?;
        self.shifting()?;
        self.free_surface()?;
        self.open_boundaries()?;
        self.bodies()?;
        self.zones()?;
        self.output()?;
        self.checkpoint()
    }

    /// Inlet only on the left, outlet only on the right, and `[inlet]` present with
    /// a positive speed when there is an inlet.
    fn open_boundaries(&self) -> Check {
        let d = &self.case.domain;
        for (name, side) in [("right", d.right), ("bottom", d.bottom), ("top", d.top)] {
            self.ensure(
                side != Side::Inlet,
                &format!("domain.{name}"),
                format!("{:?}", side_name(side)),
                "an inlet is only supported on the left side",
            )?;
        }
        for (name, side) in [("left", d.left), ("bottom", d.bottom), ("top", d.top)] {
            self.ensure(
                side != Side::Outlet,
                &format!("domain.{name}"),
                format!("{:?}", side_name(side)),
                "an outlet is only supported on the right side",
            )?;
        }
        if d.left == Side::Inlet {
            let Some(inlet) = &self.case.inlet else {
                return self.ensure(
                    false,
                    "inlet",
                    "(missing)".into(),
                    "an [inlet] table is required when domain.left = \"inlet\"",
                );
            };
            if inlet.profile.is_empty() {
                // 0 is still water behind open boundaries (the absorption layers' test).
                self.ensure(
                    inlet.velocity >= 0.0 && inlet.velocity.is_finite(),
                    "inlet.velocity",
                    format!("{:?}", inlet.velocity),
                    "must be a number >= 0 (flow along +x; 0: still water)",
                )?;
            }
            for (k, pt) in inlet.profile.iter().enumerate() {
                self.ensure(
                    pt[0].is_finite() && pt[1].is_finite() && pt[1] >= 0.0,
                    &format!("inlet.profile[{k}]"),
                    pair(*pt),
                    "each point is [y, u] with finite y and u >= 0",
                )?;
            }
            if let Some(b) = &inlet.blasius {
                self.positive(
                    b.development_length,
                    "inlet.blasius.development_length",
                    "must be a positive length (leading edge to inlet line)",
                )?;
                self.ensure(
                    inlet.profile.is_empty(),
                    "inlet.blasius",
                    "(given with inlet.profile)".into(),
                    "give either inlet.profile or inlet.blasius, not both",
                )?;
                self.ensure(
                    d.bottom == Side::Wall,
                    "inlet.blasius",
                    format!("domain.bottom = {:?}", side_name(d.bottom)),
                    "a Blasius layer needs a bed: domain.bottom = \"wall\"",
                )?;
                self.positive(
                    inlet.velocity,
                    "inlet.velocity",
                    "must be a positive number (the free-stream speed of the Blasius layer)",
                )?;
            }
            if let Some(a) = &inlet.absorption {
                self.absorption(a, "inlet.absorption")?;
                self.ensure(
                    a.velocity,
                    "inlet.absorption.velocity",
                    "false".into(),
                    "the inlet layer relaxes the velocity and nothing else (eq. 27); \
                     velocity = false is for the outlet layer",
                )?;
            }
        }
        let o = &self.case.outlet;
        self.ensure(
            o.buffer_supports >= 0.5 && o.buffer_supports <= 4.0,
            "outlet.buffer_supports",
            format!("{:?}", o.buffer_supports),
            "must be in [0.5, 4] kernel-support diameters",
        )?;
        if let Some(a) = &o.absorption {
            self.ensure(
                d.right == Side::Outlet,
                "outlet.absorption",
                format!("domain.right = {:?}", side_name(d.right)),
                "an outlet absorption layer needs domain.right = \"outlet\"",
            )?;
            self.ensure(
                self.case.free_surface.enabled,
                "outlet.absorption",
                "(free_surface.enabled = false)".into(),
                "the outlet layer relaxes the free-surface level: it needs free_surface.enabled",
            )?;
            self.absorption(a, "outlet.absorption")?;
        }
        // The two layers may meet but not overlap: each relaxes toward its own target.
        let inlet_len = self
            .case
            .inlet
            .as_ref()
            .and_then(|i| i.absorption.as_ref())
            .filter(|_| d.left == Side::Inlet)
            .map_or(0.0, |a| a.length);
        let outlet_len = o.absorption.as_ref().map_or(0.0, |a| a.length);
        self.ensure(
            inlet_len + outlet_len <= d.x[1] - d.x[0],
            "outlet.absorption.length",
            format!("{outlet_len:?}"),
            format!(
                "the inlet layer ({inlet_len}) and the outlet layer together must fit in the \
                 domain's length {}",
                d.x[1] - d.x[0]
            ),
        )
    }

    /// A layer's length >= 0 and finite, its exponent mu > 0.
    fn absorption(&self, a: &crate::config::schema::Absorption, key: &str) -> Check {
        self.ensure(
            a.length >= 0.0 && a.length.is_finite(),
            &format!("{key}.length"),
            format!("{:?}", a.length),
            "must be a length >= 0 (0: no layer)",
        )?;
        self.positive(
            a.exponent,
            &format!("{key}.exponent"),
            "must be a positive number (the paper: 3.5)",
        )
    }

    /// Bodies lie inside the domain, clear of its walls.
    fn bodies(&self) -> Check {
        let d = &self.case.domain;
        for (k, b) in self.case.bodies.iter().enumerate() {
            let crate::config::schema::Body::Circle { centre, diameter } = *b;
            self.positive(
                diameter,
                &format!("body[{k}].diameter"),
                "must be a positive number",
            )?;
            let r = 0.5 * diameter;
            self.ensure(
                centre[0] - r > d.x[0]
                    && centre[0] + r < d.x[1]
                    && centre[1] - r > d.y[0]
                    && centre[1] + r < d.y[1],
                &format!("body[{k}].centre"),
                pair(centre),
                format!(
                    "the circle of diameter {diameter} must lie inside the domain {} x {}",
                    pair(d.x),
                    pair(d.y)
                ),
            )?;
            // In the water: inside one fluid rectangle, with fluid above and below it
            // (a submergence H and a bed gap G greater than zero).
            let wet = self.case.fluid.iter().any(|f| {
                centre[0] - r >= f.x[0]
                    && centre[0] + r <= f.x[1]
                    && centre[1] - r > f.y[0]
                    && centre[1] + r < f.y[1]
            });
            self.ensure(
                wet,
                &format!("body[{k}].centre"),
                pair(centre),
                format!(
                    "the circle of diameter {diameter} must lie inside a [[fluid]] region, \
                     with water above and below it (submergence H > 0 and bed gap G > 0)"
                ),
            )?;
        }
        Ok(())
    }

    /// Refinement zones (`config::schema::Zone`): levels, nesting, overlaps, domain and
    /// bodies, with the margins derived in `src/zones.rs`; checked on the rectangles as
    /// moved to their lattices, and reported at the zone as written.
    fn zones(&self) -> Check {
        use crate::zones::{level_h, nest_margin, side_needs_margin, Layout};
        // Split and merged particles are born without the acceleration record the
        // velocity-Verlet step carries (`scheme::refine` interpolates u, v and p only).
        self.ensure(
            self.case.zones.is_empty()
                || self.case.time.integrator != crate::config::Integrator::Verlet,
            "time.integrator",
            "\"verlet\" (with [[zones]])".into(),
            "zones need integrator = \"paper\" for now: particles born by splitting and \
             merging carry no acceleration record",
        )?;
        let case = self.case;
        if case.zones.is_empty() {
            return Ok(());
        }
        for (k, z) in case.zones.iter().enumerate() {
            self.interval(z.x, &format!("zone[{k}].x"), " (a non-empty rectangle)")?;
            self.interval(z.y, &format!("zone[{k}].y"), " (a non-empty rectangle)")?;
            self.ensure(
                (1..=super::MAX_ZONE_LEVEL).contains(&z.level),
                &format!("zone[{k}].level"),
                z.level.to_string(),
                format!(
                    "must be in [1, {}] (level 0 is the particles of `resolution.dx` \
                     outside every zone)",
                    super::MAX_ZONE_LEVEL
                ),
            )?;
        }
        for (i, f) in case.fluid.iter().enumerate() {
            self.ensure(
                f.surface_wave.is_none(),
                &format!("fluid[{i}].surface_wave"),
                "(table)".into(),
                "a surface wave cannot be combined with [[zone]] refinement yet",
            )?;
        }
        let layout = Layout::of(case);
        let h0 = layout.h;
        let d = &case.domain;
        for r in &layout.rects {
            let k = r.index;
            let key = format!("zone[{k}].x");
            let m = nest_margin(h0, r.level);
            let snapped = format!(
                "(moved to its lattice: x = {}, y = {})",
                pair(r.x),
                pair(r.y)
            );
            // Two cells of the level below across: anything narrower holds no lattice.
            let below = case.resolution.dx / crate::zones::RATIO.powi(r.level as i32 - 1);
            self.ensure(
                r.x[1] - r.x[0] >= 2.0 * below - 1e-9 && r.y[1] - r.y[0] >= 2.0 * below - 1e-9,
                &key,
                pair(case.zones[k].x),
                format!(
                    "must be at least two spacings of level {} ({:?}) across in x and y {snapped}",
                    r.level - 1,
                    2.0 * below
                ),
            )?;
            let sides = [
                (d.left, r.x[0] - d.x[0], "left"),
                (d.right, d.x[1] - r.x[1], "right"),
                (d.bottom, r.y[0] - d.y[0], "bottom"),
                (d.top, d.y[1] - r.y[1], "top"),
            ];
            for (side, gap, name) in sides {
                let need = if side_needs_margin(side) { m } else { 0.0 };
                self.ensure(
                    gap >= need - INSIDE_TOLERANCE,
                    &key,
                    pair(case.zones[k].x),
                    format!(
                        "must lie inside the domain {} x {}, and at least {need:?} (4 h of \
                         level 0) from its {name} side, which is `{}` {snapped}: wall, \
                         inlet and outlet particles are laid at level 0, and through a \
                         periodic side a zone's particles would meet the level-0 particles \
                         of the opposite side; a zone that reached them would give \
                         particles neighbours two levels apart (zones at these sides are \
                         not supported yet)",
                        pair(d.x),
                        pair(d.y),
                        side_name(side)
                    ),
                )?;
            }
            if r.level >= 2 {
                let parents = layout
                    .rects
                    .iter()
                    .filter(|q| q.level + 1 == r.level && q.holds(r.x, r.y, m - INSIDE_TOLERANCE))
                    .count();
                self.ensure(
                    parents == 1,
                    &key,
                    pair(case.zones[k].x),
                    format!(
                        "a zone of level {} must lie inside a zone of level {}, at least \
                         {m:?} (4 h of level {}) inside its edges {snapped}",
                        r.level,
                        r.level - 1,
                        r.level - 1
                    ),
                )?;
            }
            if let Some(o) = layout
                .rects
                .iter()
                .find(|q| q.index < k && q.level == r.level && q.overlaps(r.x, r.y))
            {
                return self.ensure(
                    false,
                    &key,
                    pair(case.zones[k].x),
                    format!(
                        "overlaps `zone[{}]` of the same level {}: zones of one level must \
                         not overlap {snapped}",
                        o.index, r.level
                    ),
                );
            }
        }
        for (b, body) in case.bodies.iter().enumerate() {
            let crate::config::schema::Body::Circle { centre, diameter } = *body;
            let level = layout.body_level(body);
            let m = 2.0 * crate::kernel::SUPPORT * level_h(h0, level);
            let r = 0.5 * diameter;
            let (bx, by) = (
                [centre[0] - r, centre[0] + r],
                [centre[1] - r, centre[1] + r],
            );
            let inside = level == 0
                || layout
                    .rects
                    .iter()
                    .any(|q| q.level == level && q.holds(bx, by, m - INSIDE_TOLERANCE));
            let clear = layout.rects.iter().all(|q| {
                q.level != level + 1 || !q.overlaps([bx[0] - m, bx[1] + m], [by[0] - m, by[1] + m])
            });
            self.ensure(
                inside && clear,
                &format!("body[{b}].centre"),
                pair(centre),
                format!(
                    "the body takes the particle size of the zone level at its centre \
                     ({level}); it must lie inside that zone and clear of the finer zones \
                     by at least {m:?} (4 h of level {level})"
                ),
            )?;
        }
        Ok(())
    }

    fn interval(&self, v: [f64; 2], key: &str, what: &str) -> Check {
        self.ensure(
            v[0].is_finite() && v[1].is_finite() && v[0] < v[1],
            key,
            pair(v),
            format!("must be [min, max] with finite min < max{what}"),
        )
    }

    fn domain(&self) -> Check {
        let d = &self.case.domain;
        self.interval(d.x, "domain.x", "")?;
        self.interval(d.y, "domain.y", "")?;
        let sides = [
            ("left", d.left, "right", d.right),
            ("right", d.right, "left", d.left),
            ("bottom", d.bottom, "top", d.top),
            ("top", d.top, "bottom", d.bottom),
        ];
        for (name, side, other_name, other) in sides {
            if side == Side::Periodic && other != Side::Periodic {
                return self.ensure(
                    false,
                    &format!("domain.{name}"),
                    format!("{:?}", side_name(side)),
                    format!(
                        "periodic sides must be paired, but `domain.{other_name}` = {:?}; \
                         make both periodic or neither",
                        side_name(other)
                    ),
                );
            }
        }
        Ok(())
    }

    fn fluid(&self) -> Check {
        let case = self.case;
        self.ensure(
            !case.fluid.is_empty(),
            "fluid",
            "[]".to_owned(),
            "at least one [[fluid]] region is required",
        )?;
        let d = &case.domain;
        for (i, f) in case.fluid.iter().enumerate() {
            for (axis, v, dom) in [("x", f.x, d.x), ("y", f.y, d.y)] {
                let key = format!("fluid[{i}].{axis}");
                self.interval(v, &key, " (a non-empty rectangle)")?;
                self.ensure(
                    v[0] >= dom[0] - INSIDE_TOLERANCE && v[1] <= dom[1] + INSIDE_TOLERANCE,
                    &key,
                    pair(v),
                    format!("must lie inside `domain.{axis}` = {}", pair(dom)),
                )?;
            }
            if let Some(SurfaceWave {
                amplitude,
                wavenumber,
            }) = f.surface_wave
            {
                let height = f.y[1] - f.y[0];
                self.ensure(
                    amplitude.abs() < height,
                    &format!("fluid[{i}].surface_wave.amplitude"),
                    format!("{amplitude:?}"),
                    format!(
                        "must be smaller in magnitude than the rectangle height \
                         fluid[{i}].y[1] - fluid[{i}].y[0] = {height:?}"
                    ),
                )?;
                self.ensure(
                    wavenumber.is_finite(),
                    &format!("fluid[{i}].surface_wave.wavenumber"),
                    format!("{wavenumber:?}"),
                    "must be a finite number",
                )?;
            }
        }
        Ok(())
    }

    fn physics(&self) -> Check {
        let p = &self.case.physics;
        self.positive(p.re, "physics.re", "must be a positive number (nu = 1/Re)")?;
        self.ensure(
            p.gravity.iter().all(|g| g.is_finite()),
            "physics.gravity",
            pair(p.gravity),
            "must be two finite numbers",
        )?;
        self.positive(
            p.reference_velocity,
            "physics.reference_velocity",
            "must be a positive number",
        )
    }

    fn resolution(&self) -> Check {
        let r = &self.case.resolution;
        let d = &self.case.domain;
        self.positive(r.dx, "resolution.dx", "must be a positive number")?;
        let smallest = (d.x[1] - d.x[0]).min(d.y[1] - d.y[0]);
        self.ensure(
            r.dx <= smallest / 4.0,
            "resolution.dx",
            format!("{:?}", r.dx),
            format!(
                "must be at most a quarter of the smallest domain extent ({smallest:?} / 4 = {:?})",
                smallest / 4.0
            ),
        )?;
        let ok = (1.0..=3.0).contains(&r.h_over_dx);
        let why = if r.h_over_dx < 1.0 {
            "; below 1.0 the Wendland support 2h holds too few neighbours for the \
             correction matrix (eq. 4) to be invertible on a perturbed lattice"
        } else {
            ""
        };
        self.ensure(
            ok,
            "resolution.h_over_dx",
            format!("{:?}", r.h_over_dx),
            format!("must be in [1.0, 3.0]{why}"),
        )
    }

    fn time(&self) -> Check {
        let t = &self.case.time;
        self.positive(t.t_end, "time.t_end", "must be a positive number")?;
        self.within(t.cfl, "time.cfl", (0.0, false), (1.0, true))?;
        self.within(
            t.force_number,
            "time.force_number",
            (0.0, false),
            (1.0, true),
        )?;
        match t.dt {
            Some(dt) => self.positive(dt, "time.dt", "must be a positive number when given"),
            None => Ok(()),
        }
    }

    fn solver(&self) -> Check {
        let s = &self.case.solver;
        self.within(s.tolerance, "solver.tolerance", (0.0, false), (1.0, false))?;
        self.ensure(
            s.max_iterations >= 1,
            "solver.max_iterations",
            s.max_iterations.to_string(),
            "must be at least 1",
        )
    }

    fn shifting(&self) -> Check {
        let s = &self.case.shifting;
        self.within(
            s.coefficient,
            "shifting.coefficient",
            (0.0, true),
            (1.0, true),
        )?;
        self.within(
            s.free_surface_factor,
            "shifting.free_surface_factor",
            (0.0, true),
            (1.0, true),
        )
    }

    fn free_surface(&self) -> Check {
        let f = &self.case.free_surface;
        self.within(
            f.scan_radius,
            "free_surface.scan_radius",
            (0.0, false),
            (2.0, true),
        )?;
        self.within(
            f.eigenvalue_threshold,
            "free_surface.eigenvalue_threshold",
            (0.0, false),
            (1.0, false),
        )
    }

    fn output(&self) -> Check {
        let o = &self.case.output;
        let v = o.frame_interval;
        self.ensure(
            v >= 0.0 && v.is_finite(),
            "output.frame_interval",
            format!("{v:?}"),
            "must be a non-negative number (0: only the first and last frames)",
        )?;
        let [x0, x1] = self.case.domain.x;
        for (k, &x) in o.surface_probes.iter().enumerate() {
            let key = format!("output.surface_probes[{k}]");
            self.ensure(
                x.is_finite() && x > x0 && x < x1,
                &key,
                format!("{x:?}"),
                format!("must be an x inside the domain, between {x0} and {x1}"),
            )?;
            self.ensure(
                !o.surface_probes[..k].contains(&x),
                &key,
                format!("{x:?}"),
                "must differ from the probes before it (each x once)",
            )?;
        }
        if !o.surface_probes.is_empty() {
            self.ensure(
                self.case.free_surface.enabled,
                "output.surface_probes",
                format!("{:?}", o.surface_probes),
                "need a free surface: set `free_surface.enabled = true` or remove the probes",
            )?;
        }
        if let Some(g) = &o.vorticity_grid {
            for (axis, [a, b]) in [("x", g.x), ("y", g.y)] {
                self.ensure(
                    a.is_finite() && b.is_finite() && a <= b,
                    &format!("output.vorticity_grid.{axis}"),
                    format!("[{a:?}, {b:?}]"),
                    "must be [min, max] with min <= max, both finite",
                )?;
            }
            self.positive(
                g.spacing,
                "output.vorticity_grid.spacing",
                "must be a positive distance between grid points",
            )?;
            let points =
                ((g.x[1] - g.x[0]) / g.spacing + 1.0) * ((g.y[1] - g.y[0]) / g.spacing + 1.0);
            self.ensure(
                points <= crate::config::VorticityGrid::MAX_POINTS,
                "output.vorticity_grid.spacing",
                format!("{:?}", g.spacing),
                format!(
                    "gives {points:.3e} grid points; at most {:e} (a larger spacing or a smaller rectangle)",
                    crate::config::VorticityGrid::MAX_POINTS
                ),
            )?;
        }
        for (k, &t) in o.snapshot_times.iter().enumerate() {
            self.ensure(
                t.is_finite() && t >= 0.0,
                &format!("output.snapshot_times[{k}]"),
                format!("{t:?}"),
                "must be a non-negative time",
            )?;
        }
        if !o.snapshot_times.is_empty() {
            self.ensure(
                o.vorticity_grid.is_some(),
                "output.snapshot_times",
                format!("{:?}", o.snapshot_times),
                "need `output.vorticity_grid` (the pictures draw the vorticity on it)",
            )?;
        }
        Ok(())
    }

    fn checkpoint(&self) -> Check {
        let c = &self.case.checkpoint;
        let m = c.every_minutes;
        self.ensure(
            m >= 0.0 && m.is_finite(),
            "checkpoint.every_minutes",
            format!("{m:?}"),
            "must be a non-negative number of wall-clock minutes (0: none by time)",
        )?;
        self.ensure(
            c.keep >= 1,
            "checkpoint.keep",
            c.keep.to_string(),
            "must be at least 1 (the newest checkpoint)",
        )
    }
}
