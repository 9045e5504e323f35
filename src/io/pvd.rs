//! The ParaView collection (.pvd) listing a run's snapshots with their simulated times:
//! rendered by hand (a fixed, byte-stable layout) and parsed with quick-xml.

use std::path::{Path, PathBuf};

use super::xml::{self, attribute, walk, Fault, Item};
use super::{invalid, malformed, read_text, write_atomic, OutputError};

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// A ParaView collection (.pvd) listing snapshots with their simulated time.
/// The file is rewritten atomically on every [`add`](Self::add), so it is a
/// valid collection after every snapshot.
#[derive(Debug, Clone)]
pub struct PvdCollection {
    path: PathBuf,
    entries: Vec<(f64, String)>,
}

impl PvdCollection {
    /// An empty collection that will be written to `path` (nothing is
    /// written until the first [`add`](Self::add)).
    pub fn new(path: PathBuf) -> Self {
        PvdCollection {
            path,
            entries: Vec::new(),
        }
    }

    /// Path of the .pvd file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Append a snapshot (`relative_file` is relative to the .pvd's
    /// directory) and rewrite the .pvd atomically. `time` must be finite.
    /// On error the entry is not kept.
    pub fn add(&mut self, time: f64, relative_file: &str) -> Result<(), OutputError> {
        if !time.is_finite() {
            return Err(invalid(
                &self.path,
                format!("non-finite snapshot time {time}"),
            ));
        }
        if relative_file.is_empty() {
            return Err(invalid(&self.path, "empty snapshot file name"));
        }
        self.entries.push((time, relative_file.to_string()));
        let result = write_atomic(&self.path, self.render().as_bytes());
        if result.is_err() {
            self.entries.pop();
        }
        result
    }

    /// Keep the first `n` entries (a resume drops snapshots written after its checkpoint) and
    /// rewrite the .pvd atomically if that removed any. Errors if there are fewer than `n`.
    pub(crate) fn truncate(&mut self, n: usize) -> Result<(), OutputError> {
        if self.entries.len() < n {
            return Err(malformed(
                &self.path,
                None,
                format!("{} snapshots listed, {n} expected", self.entries.len()),
            ));
        }
        if self.entries.len() > n {
            self.entries.truncate(n);
            write_atomic(&self.path, self.render().as_bytes())?;
        }
        Ok(())
    }

    /// All entries `(time, relative file)` in insertion order.
    pub fn entries(&self) -> &[(f64, String)] {
        &self.entries
    }

    fn render(&self) -> String {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n\
             <VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for (t, file) in &self.entries {
            // `{:?}` of f64 is the shortest string that round-trips, and
            // switches to exponent notation for very small/large magnitudes.
            s.push_str(&format!(
                "    <DataSet timestep=\"{t:?}\" group=\"\" part=\"0\" file=\"{}\"/>\n",
                xml_escape(file)
            ));
        }
        s.push_str("  </Collection>\n</VTKFile>\n");
        s
    }

    /// Parse an existing .pvd with quick-xml. The root must be `<VTKFile type="Collection">`
    /// holding one `<Collection>`; every `<DataSet>` in it needs a finite `timestep` and a
    /// non-empty `file` attribute (others are ignored). Every failure is
    /// [`OutputError::Malformed`] with the line. Further [`add`](Self::add)s rewrite the same file.
    pub fn load(path: &Path) -> Result<Self, OutputError> {
        let text = read_text(path)?;
        let entries = parse(&text).map_err(|(at, msg)| {
            let line = text.as_bytes()[..at.min(text.len())]
                .iter()
                .filter(|&&b| b == b'\n')
                .count()
                + 1;
            malformed(path, Some(line), msg)
        })?;
        Ok(PvdCollection {
            path: path.to_path_buf(),
            entries,
        })
    }
}

/// The entries of a .pvd's text, or the byte offset and cause of the first fault.
fn parse(text: &str) -> Result<Vec<(f64, String)>, Fault> {
    let mut entries = Vec::new();
    let mut root_seen = false;
    let mut collections = 0;
    let open = walk(text.as_bytes(), |at, stack, item| {
        let element = match item {
            Item::Element { element, .. } => element,
            Item::Text(raw) => {
                return match raw.iter().position(|b| !b.is_ascii_whitespace()) {
                    Some(k) => Err((at + k, "unexpected text between elements".into())),
                    None => Ok(()),
                }
            }
            Item::CData => return Err((at, "unexpected CDATA section".into())),
        };
        let name = xml::name(element);
        let attr = |key: &str| attribute(element, key).map_err(|m| (at, m));
        match (stack.len(), name.as_str()) {
            (0, "VTKFile") if !root_seen => {
                root_seen = true;
                let kind = attr("type")?;
                if kind.as_deref() != Some("Collection") {
                    return Err((
                        at,
                        format!(
                            "<VTKFile type=\"{}\">: not a collection (.pvd) file",
                            kind.unwrap_or_default()
                        ),
                    ));
                }
            }
            (0, _) => return Err((at, format!("<{name}>: expected one <VTKFile> root"))),
            (1, "Collection") => collections += 1,
            (2, "DataSet") if stack[1] == "Collection" => {
                let ts = attr("timestep")?
                    .ok_or_else(|| (at, "<DataSet> without `timestep` attribute".to_string()))?;
                let time: f64 = ts
                    .trim()
                    .parse()
                    .map_err(|_| (at, format!("<DataSet>: timestep `{ts}` is not a number")))?;
                if !time.is_finite() {
                    return Err((at, format!("<DataSet>: timestep `{ts}` is not finite")));
                }
                let file = attr("file")?
                    .ok_or_else(|| (at, "<DataSet> without `file` attribute".to_string()))?;
                if file.is_empty() {
                    return Err((at, "<DataSet>: empty `file` attribute".into()));
                }
                entries.push((time, file));
            }
            _ => {
                return Err((
                    at,
                    format!("unexpected <{name}> inside <{}>", stack.join("><")),
                ))
            }
        }
        Ok(())
    })?;
    if !root_seen {
        return Err((
            text.len(),
            "no <VTKFile type=\"Collection\"> element; not a .pvd file".into(),
        ));
    }
    if !open.is_empty() {
        return Err((
            text.len(),
            format!("truncated: <{}> is not closed", open.join("><")),
        ));
    }
    if collections != 1 {
        return Err((
            text.len(),
            format!("{collections} <Collection> elements, expected one"),
        ));
    }
    Ok(entries)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    #[test]
    fn pvd_add_and_load() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.pvd");
        let times = [0.0, 0.1 + 0.2, 1.0e-20 / 3.0];
        let mut pvd = PvdCollection::new(path.clone());
        assert!(!path.exists());
        for (i, t) in times.iter().enumerate() {
            pvd.add(*t, &format!("snap_{i:06}.vtu")).unwrap();
            // Valid after every add.
            let loaded = PvdCollection::load(&path).unwrap();
            assert_eq!(loaded.entries().len(), i + 1);
        }
        assert!(!dir.path().join("run.pvd.tmp").exists());
        assert_eq!(pvd.entries().len(), 3);
        for (i, (t, f)) in pvd.entries().iter().enumerate() {
            assert_eq!(t.to_bits(), times[i].to_bits());
            assert_eq!(f, &format!("snap_{i:06}.vtu"));
        }
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\""));
        assert!(text.contains(
            "<DataSet timestep=\"0.0\" group=\"\" part=\"0\" file=\"snap_000000.vtu\"/>"
        ));
        let loaded = PvdCollection::load(&path).unwrap();
        assert_eq!(loaded.entries(), pvd.entries());

        // Resume: add to loaded collection keeps old entries.
        let mut loaded = loaded;
        loaded.add(2.5, "dir/x&y.vtu").unwrap();
        let again = PvdCollection::load(&path).unwrap();
        assert_eq!(again.entries().len(), 4);
        assert_eq!(again.entries()[3], (2.5, "dir/x&y.vtu".to_string()));

        assert!(loaded.add(f64::NAN, "n.vtu").is_err());
        assert_eq!(loaded.entries().len(), 4);
    }

    #[test]
    fn pvd_load_tolerant_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hand.pvd");
        fs::write(
            &path,
            "<VTKFile type='Collection' version='0.1'>\n<Collection>\n\
             <DataSet part=\"0\" file='a.vtu' timestep = \"1e-3\" />\n\
             <DataSet timestep=\"2\"\n file=\"b.vtu\"></DataSet>\n\
             </Collection></VTKFile>",
        )
        .unwrap();
        let pvd = PvdCollection::load(&path).unwrap();
        assert_eq!(
            pvd.entries(),
            &[(1e-3, "a.vtu".to_string()), (2.0, "b.vtu".to_string())]
        );
        // Each refusal is Malformed and names the file and the line.
        let ok = "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\">\n  <Collection>\n    \
                  <DataSet timestep=\"0.5\" file=\"a.vtu\"/>\n  </Collection>\n</VTKFile>\n";
        assert_eq!(parse(ok).unwrap(), vec![(0.5, "a.vtu".to_string())]);
        for (text, line, what) in [
            (ok.replace("timestep=\"0.5\" ", ""), 4, "without `timestep`"),
            (ok.replace(" file=\"a.vtu\"", ""), 4, "without `file`"),
            (ok.replace("0.5", "x"), 4, "not a number"),
            (ok.replace("0.5", "NaN"), 4, "not finite"),
            (ok.replace("a.vtu", ""), 4, "empty `file`"),
            (
                ok.replace("Collection\"", "UnstructuredGrid\""),
                2,
                "not a collection",
            ),
            (
                ok.replace("</Collection>", "</Colection>"),
                5,
                "not well-formed",
            ),
            (ok.replace("<DataSet", "<Data"), 4, "unexpected <Data>"),
            (
                ok.replace("  </Collection>\n</VTKFile>\n", ""),
                5,
                "truncated",
            ),
            (ok[..40].to_string(), 2, "not well-formed"),
            (
                ok.replace("<VTKFile", "stray <VTKFile"),
                2,
                "unexpected text",
            ),
            (
                "<Collection><DataSet timestep=\"1\" file=\"a.vtu\"/></Collection>".into(),
                1,
                "<VTKFile> root",
            ),
            (String::new(), 1, "not a .pvd"),
        ] {
            fs::write(&path, &text).unwrap();
            let err = PvdCollection::load(&path).unwrap_err();
            assert!(matches!(err, OutputError::Malformed { .. }), "{err:?}");
            let msg = err.to_string();
            assert!(
                msg.contains(&format!("hand.pvd, line {line}: ")) && msg.contains(what),
                "{text:?}: {msg}"
            );
        }
        fs::write(&path, [0xff, 0xfe, b'<']).unwrap();
        assert!(PvdCollection::load(&path)
            .unwrap_err()
            .to_string()
            .contains("UTF-8"));
        assert!(matches!(
            PvdCollection::load(&dir.path().join("missing.pvd")),
            Err(OutputError::Malformed { .. })
        ));
    }
}
