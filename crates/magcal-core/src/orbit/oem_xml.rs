//! A strict reader for CCSDS Orbit Ephemeris Messages in NDM/XML form (CCSDS 505.0, OEM
//! versions 2.0 and 3.0): the same content as the KVN form of [`super::oem`], read into the
//! same [`Oem`], and checked by the same rules (the metadata and every state go through the KVN
//! reader's checks).
//!
//! Structure: `<oem id="CCSDS_OEM_VERS" version="2.0|3.0">` (alone, or the only `<oem>` of an
//! `<ndm>`) with a `<header>` (`CREATION_DATE`, `ORIGINATOR`, optional `MESSAGE_ID`) and a
//! `<body>` of `<segment>`s, each a `<metadata>` (the KVN metadata keys as elements) and a
//! `<data>` of `<stateVector>`s (`EPOCH X Y Z X_DOT Y_DOT Z_DOT [X_DDOT Y_DDOT Z_DDOT]`, in that
//! order) and optional `<covarianceMatrix>` blocks, which are skipped like `COMMENT`s.
//! Namespaces are ignored; a `units` attribute must be the unit the KVN form implies (km, km/s,
//! km/s²). Every error names the line and the element.

use roxmltree::{Document, Node};

use super::OrbitError;
use super::oem::{self, Oem, OemSegment, RawMeta};

/// Whether `text` looks like XML (its first non-blank character is `<`).
pub fn looks_like_xml(text: &str) -> bool {
    text.trim_start_matches('\u{feff}')
        .trim_start()
        .starts_with('<')
}

/// Parses an OEM in NDM/XML form.
pub fn parse(text: &str) -> Result<Oem, OrbitError> {
    let doc = Document::parse(text).map_err(|e| {
        let pos = e.pos();
        OrbitError::parse(
            pos.row as usize,
            None,
            format!("not well-formed XML (column {}): {e}", pos.col),
        )
    })?;
    let reader = Reader { doc: &doc };
    let root = doc.root_element();
    let oem = match root.tag_name().name() {
        "oem" => root,
        "ndm" => {
            let oems: Vec<Node> = elements(root).filter(|n| name(n) == "oem").collect();
            match oems.as_slice() {
                [one] => *one,
                _ => {
                    return Err(reader.error(
                        root,
                        Some("oem"),
                        format!("an <ndm> must hold exactly one <oem>, found {}", oems.len()),
                    ));
                }
            }
        }
        other => {
            return Err(reader.error(
                root,
                Some(other),
                "the root element is neither <oem> nor <ndm>",
            ));
        }
    };
    reader.oem(oem)
}

/// The local name of an element.
fn name<'a>(node: &Node<'a, '_>) -> &'a str {
    node.tag_name().name()
}

/// The child elements of `node`, in order.
fn elements<'a, 'input>(node: Node<'a, 'input>) -> impl Iterator<Item = Node<'a, 'input>> {
    node.children().filter(Node::is_element)
}

/// The child elements of `node` other than `COMMENT`.
fn content<'a, 'input>(node: Node<'a, 'input>) -> impl Iterator<Item = Node<'a, 'input>> {
    elements(node).filter(|n| name(n) != "COMMENT")
}

struct Reader<'d, 'input> {
    doc: &'d Document<'input>,
}

impl<'d, 'input> Reader<'d, 'input> {
    /// The 1-based line of an element's start tag.
    fn line(&self, node: Node) -> usize {
        self.doc.text_pos_at(node.range().start).row as usize
    }

    fn error(&self, node: Node, key: Option<&str>, message: impl Into<String>) -> OrbitError {
        OrbitError::parse(self.line(node), key, message)
    }

    /// The one child element `key` of `parent`.
    fn child(&self, parent: Node<'d, 'input>, key: &str) -> Result<Node<'d, 'input>, OrbitError> {
        let mut found = elements(parent).filter(|n| name(n) == key);
        let first = found.next().ok_or_else(|| {
            self.error(
                parent,
                Some(key),
                format!("<{}> has no <{key}>", name(&parent)),
            )
        })?;
        if let Some(second) = found.next() {
            return Err(self.error(second, Some(key), format!("<{key}> appears twice")));
        }
        Ok(first)
    }

    /// The text of a simple element, trimmed; empty or nested content is an error.
    fn text(&self, node: Node<'d, 'input>) -> Result<&'d str, OrbitError> {
        if let Some(inner) = node.children().find(Node::is_element) {
            return Err(self.error(
                inner,
                Some(name(&node)),
                format!("<{}> holds an element <{}>", name(&node), name(&inner)),
            ));
        }
        let value = node.text().unwrap_or("").trim();
        if value.is_empty() {
            return Err(self.error(node, Some(name(&node)), "value is empty"));
        }
        Ok(value)
    }

    fn oem(&self, root: Node<'d, 'input>) -> Result<Oem, OrbitError> {
        let version = root
            .attribute("version")
            .ok_or_else(|| self.error(root, Some("version"), "<oem> has no version attribute"))?;
        if version != "2.0" && version != "3.0" {
            return Err(self.error(
                root,
                Some("version"),
                format!("unsupported OEM version {version:?} (2.0 and 3.0 are read)"),
            ));
        }
        for child in content(root) {
            if !matches!(name(&child), "header" | "body") {
                return Err(self.error(
                    child,
                    Some(name(&child)),
                    "unknown element in <oem> (expected <header> and <body>)",
                ));
            }
        }
        let header = self.child(root, "header")?;
        for child in content(header) {
            if !matches!(name(&child), "CREATION_DATE" | "ORIGINATOR" | "MESSAGE_ID") {
                return Err(self.error(child, Some(name(&child)), "unknown header element"));
            }
        }
        let optional = |key: &str| -> Result<Option<String>, OrbitError> {
            match elements(header).any(|n| name(&n) == key) {
                true => Ok(Some(self.text(self.child(header, key)?)?.to_string())),
                false => Ok(None),
            }
        };
        let creation_date = self.text(self.child(header, "CREATION_DATE")?)?.to_string();
        let originator = self.text(self.child(header, "ORIGINATOR")?)?.to_string();
        let message_id = optional("MESSAGE_ID")?;
        let body = self.child(root, "body")?;
        let mut segments = Vec::new();
        for child in content(body) {
            if name(&child) != "segment" {
                return Err(self.error(
                    child,
                    Some(name(&child)),
                    "unknown element in <body> (expected <segment>)",
                ));
            }
            segments.push(self.segment(child)?);
        }
        if segments.is_empty() {
            return Err(self.error(body, Some("segment"), "the OEM has no <segment>"));
        }
        Ok(Oem {
            version: version.to_string(),
            creation_date,
            originator,
            message_id,
            segments,
        })
    }

    fn segment(&self, node: Node<'d, 'input>) -> Result<OemSegment, OrbitError> {
        let meta = self.child(node, "metadata")?;
        let mut raw = RawMeta::default();
        for entry in content(meta) {
            let key = name(&entry);
            let line = self.line(entry);
            oem::check_meta_entry(&raw, key, line)?;
            raw.push(key, line, self.text(entry)?);
        }
        let stop = self.doc.text_pos_at(meta.range().end).row as usize;
        let mut segment = OemSegment {
            meta_line: self.line(meta),
            metadata: oem::build_metadata(&raw, stop)?,
            states: Vec::new(),
        };
        let data = self.child(node, "data")?;
        for child in content(data) {
            match name(&child) {
                "stateVector" => {
                    let line = self.state_line(child)?;
                    oem::data_line(&line, self.line(child), &mut segment)?;
                }
                "covarianceMatrix" => {}
                other => {
                    return Err(self.error(
                        child,
                        Some(other),
                        "unknown element in <data> (expected <stateVector> or <covarianceMatrix>)",
                    ));
                }
            }
        }
        if segment.states.is_empty() {
            return Err(self.error(
                data,
                Some("stateVector"),
                "the segment has no <stateVector>",
            ));
        }
        Ok(segment)
    }

    /// A `<stateVector>` as the KVN data line it stands for, after checking its elements,
    /// their order and their units.
    fn state_line(&self, node: Node<'d, 'input>) -> Result<String, OrbitError> {
        const ORDER: [(&str, &str); 10] = [
            ("EPOCH", ""),
            ("X", "km"),
            ("Y", "km"),
            ("Z", "km"),
            ("X_DOT", "km/s"),
            ("Y_DOT", "km/s"),
            ("Z_DOT", "km/s"),
            ("X_DDOT", "km/s**2"),
            ("Y_DDOT", "km/s**2"),
            ("Z_DDOT", "km/s**2"),
        ];
        let parts: Vec<Node> = content(node).collect();
        let mut values = Vec::with_capacity(parts.len());
        for (at, part) in parts.iter().enumerate() {
            let Some(&(expected, unit)) = ORDER.get(at) else {
                return Err(self.error(*part, Some(name(part)), "extra element in <stateVector>"));
            };
            if name(part) != expected {
                return Err(self.error(
                    *part,
                    Some(expected),
                    format!(
                        "<stateVector> has <{}> where <{expected}> belongs",
                        name(part)
                    ),
                ));
            }
            if let Some(given) = part.attribute("units")
                && !unit.is_empty()
                && !given.eq_ignore_ascii_case(unit)
                && !(unit.ends_with("**2") && given.eq_ignore_ascii_case("km/s^2"))
            {
                return Err(self.error(
                    *part,
                    Some(expected),
                    format!("units {given:?}, expected {unit:?}"),
                ));
            }
            let value = self.text(*part)?;
            if value.split_whitespace().nth(1).is_some() {
                return Err(self.error(
                    *part,
                    Some(expected),
                    format!("{value:?} is more than one value"),
                ));
            }
            values.push(value);
        }
        if values.len() != 7 && values.len() != 10 {
            let missing = ORDER.get(values.len()).map_or("X_DDOT", |(k, _)| *k);
            return Err(self.error(
                node,
                Some(missing),
                format!("<stateVector> has no <{missing}>"),
            ));
        }
        Ok(values.join(" "))
    }
}
