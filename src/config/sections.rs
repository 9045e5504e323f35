//! Sorting out the keys of one `[section]`: a tag key (like `time.scheme`) chooses a variant, and
//! each variant takes its own keys. A key of another variant is ignored with a note, so that
//! `--set time.scheme=explicit` just works on a file written for the semi-implicit scheme; a key
//! no variant has is refused, naming the keys that exist. Messages point at the key's line in the
//! scene file, or say that it came from `--set`.

use crate::bad_input;
use crate::error::Result;
use serde::de::{DeserializeOwned, Visitor};
use std::cell::RefCell;
use toml::{Table, Value};

/// Where the scene text came from, to point at a key in messages.
pub(crate) struct Source<'a> {
    /// The file's name, or what stands for it.
    pub origin: &'a str,
    pub text: &'a str,
    /// Dotted keys given with `--set`.
    pub overridden: &'a [String],
}

impl Source<'_> {
    /// ` (line N of FILE)`, ` (from --set)`, or nothing when the key cannot be found.
    pub(crate) fn locate(&self, key: &str) -> String {
        // A key inside a table value given with --set came from --set too.
        if self.overridden.iter().any(|k| {
            key == k
                || key
                    .strip_prefix(k.as_str())
                    .is_some_and(|r| r.starts_with('.'))
        }) {
            return " (from --set)".to_string();
        }
        let (section, leaf) = match key.rsplit_once('.') {
            Some((s, l)) => (s, l),
            None => ("", key),
        };
        let leaf = leaf.split('[').next().unwrap_or(leaf);
        let section = section.split('[').next().unwrap_or(section);
        let mut current = "";
        for (no, line) in self.text.lines().enumerate() {
            let line = line.trim();
            if let Some(header) = line.strip_prefix('[') {
                current = header.trim_matches(|c| c == '[' || c == ']').trim();
                continue;
            }
            let Some(rest) = line.strip_prefix(leaf) else {
                continue;
            };
            if current == section && rest.trim_start().starts_with('=') {
                return format!(" (line {} of {})", no + 1, self.origin);
            }
        }
        // A key of an inline table (`mobility = { kind = ... }`) is on its parent's line.
        match key.rsplit_once('.') {
            Some((parent, _)) if parent.contains('.') => self.locate(parent),
            _ => String::new(),
        }
    }
}

/// One variant of a tagged section: the tag's value and the keys it takes.
pub(crate) struct Variant {
    pub tag: &'static str,
    pub keys: Vec<&'static str>,
}

impl Variant {
    pub fn new(tag: &'static str, keys: &[&'static str]) -> Variant {
        Variant {
            tag,
            keys: keys.to_vec(),
        }
    }
}

/// The layout of a section: its name, its tag key (if it has variants) and the keys every
/// variant takes.
pub(crate) struct Layout<'a> {
    pub section: &'a str,
    pub tag: Option<&'a str>,
    pub common: &'a [&'a str],
    pub variants: &'a [Variant],
}

/// A section whose keys are sorted out: the chosen variant and the keys that belong to it.
pub(crate) struct Sorted {
    pub variant: usize,
    pub table: Table,
}

/// Split `table` by `layout`: returns the chosen variant (0 if untagged) and the keys it takes
/// (without the tag); keys of other variants go to `notes`; an unknown key is an error.
pub(crate) fn sort(
    mut table: Table,
    layout: &Layout,
    src: &Source,
    notes: &mut Vec<String>,
) -> Result<Sorted> {
    record(layout);
    let s = layout.section;
    let dotted = |k: &str| {
        if s.is_empty() {
            k.to_string()
        } else {
            format!("{s}.{k}")
        }
    };
    let tags: Vec<String> = layout
        .variants
        .iter()
        .map(|v| format!("\"{}\"", v.tag))
        .collect();
    let variant = match layout.tag {
        None => 0,
        Some(tag) => {
            let key = dotted(tag);
            let value = table
                .remove(tag)
                .ok_or_else(|| bad_input!("key `{key}` is required: one of {}", tags.join(", ")))?;
            let name = value.as_str().ok_or_else(|| {
                bad_input!(
                    "key `{key}`{} = {value}: expected one of {}",
                    src.locate(&key),
                    tags.join(", ")
                )
            })?;
            layout
                .variants
                .iter()
                .position(|v| v.tag == name)
                .ok_or_else(|| {
                    bad_input!(
                        "key `{key}`{} = \"{name}\": expected one of {}",
                        src.locate(&key),
                        tags.join(", ")
                    )
                })?
        }
    };
    let chosen = &layout.variants[variant];
    let own = |k: &str| layout.common.contains(&k) || chosen.keys.contains(&k);
    let mut kept = Table::new();
    for (k, v) in table {
        if own(&k) {
            kept.insert(k, v);
            continue;
        }
        let key = dotted(&k);
        let owners: Vec<&str> = layout
            .variants
            .iter()
            .filter(|o| o.keys.contains(&k.as_str()))
            .map(|o| o.tag)
            .collect();
        match (layout.tag, owners.is_empty()) {
            (Some(tag), false) => notes.push(format!(
                "key `{key}`{} belongs to {} = {}, not \"{}\"; ignored",
                src.locate(&key),
                dotted(tag),
                owners
                    .iter()
                    .map(|o| format!("\"{o}\""))
                    .collect::<Vec<_>>()
                    .join(" or "),
                chosen.tag
            )),
            _ => {
                let mut valid: Vec<&str> = layout.tag.into_iter().collect();
                valid.extend(layout.common);
                valid.extend(&chosen.keys);
                let which = match layout.tag {
                    Some(tag) => format!(" for {} = \"{}\"", dotted(tag), chosen.tag),
                    None => String::new(),
                };
                let place = if s.is_empty() {
                    "at the top level".to_string()
                } else {
                    format!("in [{s}]")
                };
                return Err(bad_input!(
                    "unknown key `{key}`{}; the keys {place}{which} are: {}",
                    src.locate(&key),
                    valid.join(", ")
                ));
            }
        }
    }
    Ok(Sorted {
        variant,
        table: kept,
    })
}

/// A layout as [`sort`] was given it, owned: what [`recording`] returns.
pub(crate) struct RecordedLayout {
    pub section: String,
    pub tag: Option<String>,
    pub common: Vec<String>,
    /// Each variant's tag and keys.
    pub variants: Vec<(String, Vec<String>)>,
}

thread_local! {
    /// While [`recording`] runs on this thread: the layouts [`sort`] has been given.
    static RECORDED: RefCell<Option<Vec<RecordedLayout>>> = const { RefCell::new(None) };
}

fn record(layout: &Layout) {
    RECORDED.with(|r| {
        if let Some(list) = r.borrow_mut().as_mut() {
            list.push(RecordedLayout {
                section: layout.section.to_string(),
                tag: layout.tag.map(str::to_string),
                common: layout.common.iter().map(|k| k.to_string()).collect(),
                variants: layout
                    .variants
                    .iter()
                    .map(|v| {
                        (
                            v.tag.to_string(),
                            v.keys.iter().map(|k| k.to_string()).collect(),
                        )
                    })
                    .collect(),
            });
        }
    });
}

/// Runs `f` and returns every layout [`sort`] was given meanwhile (on this thread): the keys the
/// parser accepts, as the parser itself sorts them (`config::accepted_keys`).
pub(crate) fn recording(f: impl FnOnce()) -> Vec<RecordedLayout> {
    RECORDED.with(|r| *r.borrow_mut() = Some(Vec::new()));
    f();
    RECORDED.with(|r| r.borrow_mut().take().unwrap_or_default())
}

/// Deserialise `table` (keys already sorted out) into `T`; errors name the key and its line.
/// `context` says which variant requires a missing key.
pub(crate) fn de<T: DeserializeOwned>(
    table: Table,
    section: &str,
    context: &str,
    src: &Source,
) -> Result<T> {
    serde_path_to_error::deserialize(Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string().trim().to_string();
        let key = |leaf: &str| {
            if leaf.is_empty() || leaf == "." {
                section.to_string()
            } else {
                format!("{section}.{leaf}")
            }
        };
        match inner
            .strip_prefix("missing field `")
            .and_then(|r| r.strip_suffix('`'))
        {
            Some(field) => {
                let key = key(&if path == "." {
                    field.to_string()
                } else {
                    format!("{path}.{field}")
                });
                bad_input!("key `{key}` is required{context}")
            }
            None => {
                let key = key(&path);
                bad_input!("key `{key}`{}: {inner}", src.locate(&key))
            }
        }
    })
}

/// The keys a struct takes, read from its derived `Deserialize`, so each variant's list of keys
/// is its struct definition and nothing else.
pub(crate) fn fields_of<T: DeserializeOwned>() -> &'static [&'static str] {
    let mut fields = None;
    let _ = T::deserialize(FieldProbe(&mut fields));
    fields.unwrap_or(&[])
}

/// A deserializer that answers nothing, but remembers the field list a struct asks for.
struct FieldProbe<'a>(&'a mut Option<&'static [&'static str]>);

impl<'de> serde::Deserializer<'de> for FieldProbe<'_> {
    type Error = serde::de::value::Error;

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> std::result::Result<V::Value, Self::Error> {
        Err(serde::de::Error::custom("field probe"))
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> std::result::Result<V::Value, Self::Error> {
        *self.0 = Some(fields);
        Err(serde::de::Error::custom("field probe"))
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct Two {
        alpha: f64,
        #[serde(default)]
        beta: Option<u8>,
    }

    #[test]
    fn fields_come_from_the_struct() {
        assert_eq!(fields_of::<Two>(), ["alpha", "beta"]);
    }

    #[test]
    fn locate_finds_the_line_of_a_key_in_its_section() {
        let text = "name = \"x\"\n[time]\ndt = 1\n[output]\ndt = 2\nevery = 3\n";
        let set = vec!["time.t_end".to_string()];
        let src = Source {
            origin: "f.toml",
            text,
            overridden: &set,
        };
        assert_eq!(src.locate("output.dt"), " (line 5 of f.toml)");
        assert_eq!(src.locate("time.dt"), " (line 3 of f.toml)");
        assert_eq!(src.locate("name"), " (line 1 of f.toml)");
        assert_eq!(src.locate("time.t_end"), " (from --set)");
        assert_eq!(src.locate("time.order"), "");
        let text = "[model]\nmobility = { kind = \"degenerate\", m0 = 1 }\n";
        let set = vec!["time.x".to_string()];
        let src = Source {
            origin: "m.toml",
            text,
            overridden: &set,
        };
        assert_eq!(src.locate("model.mobility.m0"), " (line 2 of m.toml)");
        let set = vec!["model.mobility".to_string()];
        let src = Source {
            origin: "m.toml",
            text,
            overridden: &set,
        };
        assert_eq!(src.locate("model.mobility.m0"), " (from --set)");
    }
}
