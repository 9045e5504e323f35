//! The element walk of the XML files read back by hand (the `.pvd` collection, the outline of a
//! `.vti` before vtkio decodes it), with quick-xml: each reader says what it expects where, and
//! the walk keeps the open elements, byte offsets and attribute errors in one place.

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

/// What [`walk`] shows its visitor.
pub(super) enum Item<'e, 'a> {
    /// An element's start tag, or an empty element (`empty`).
    Element {
        element: &'e BytesStart<'a>,
        empty: bool,
    },
    /// Text between tags, as in the file (not unescaped).
    Text(&'e [u8]),
    CData,
}

/// A fault: the byte offset it is at, and what it is.
pub(super) type Fault = (usize, String);

/// Walk the XML document `bytes`: `visit(at, open, item)` for each start or empty element, text
/// and CDATA section, `at` its byte offset and `open` the names of the elements around it,
/// outermost first (declarations, comments and processing instructions are skipped). Returns the
/// elements still open at the end, which is a truncated document unless empty. A document that
/// is not well-formed, or the visitor's first error, stops the walk.
pub(super) fn walk(
    bytes: &[u8],
    mut visit: impl FnMut(usize, &[String], Item) -> Result<(), Fault>,
) -> Result<Vec<String>, Fault> {
    let mut reader = Reader::from_reader(bytes);
    let mut open: Vec<String> = Vec::new();
    loop {
        let at = reader.buffer_position() as usize;
        let event = reader.read_event().map_err(|e| {
            (
                reader.error_position() as usize,
                format!("not well-formed XML: {e}"),
            )
        })?;
        match &event {
            Event::Start(e) | Event::Empty(e) => {
                let empty = matches!(event, Event::Empty(_));
                visit(at, &open, Item::Element { element: e, empty })?;
                if !empty {
                    open.push(String::from_utf8_lossy(e.name().as_ref()).into_owned());
                }
            }
            Event::End(_) => {
                open.pop();
            }
            Event::Text(t) => visit(at, &open, Item::Text(t.as_ref()))?,
            Event::CData(_) => visit(at, &open, Item::CData)?,
            Event::Eof => return Ok(open),
            _ => {}
        }
    }
}

/// The element's name.
pub(super) fn name(element: &BytesStart) -> String {
    String::from_utf8_lossy(element.name().as_ref()).into_owned()
}

/// The unescaped value of attribute `key` of `element`, if it has one; a malformed attribute is
/// an error naming the element.
pub(super) fn attribute(element: &BytesStart, key: &str) -> Result<Option<String>, String> {
    match element.try_get_attribute(key) {
        Ok(Some(a)) => a
            .unescape_value()
            .map(|v| Some(v.into_owned()))
            .map_err(|e| format!("<{}>: attribute `{key}`: {e}", name(element))),
        Ok(None) => Ok(None),
        Err(e) => Err(format!("<{}>: bad attribute: {e}", name(element))),
    }
}
