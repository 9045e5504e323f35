//! The keys reference, `docs/keys.md`, against the keys the scene parser accepts
//! (`sphch::config::accepted_keys`, built from the parser's own layouts): every accepted key has
//! a row, every row is an accepted key, and each row's variant column names exactly the variants
//! that take the key.

use std::collections::{BTreeMap, BTreeSet};

/// The keys reference as it is in the repository.
fn reference() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/keys.md");
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The cells of a Markdown table row, split at pipes that are not escaped (`\|`).
fn cells(line: &str) -> Vec<String> {
    let inner = line.trim().trim_start_matches('|').trim_end_matches('|');
    let mut out = vec![String::new()];
    let mut chars = inner.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\\' if chars.peek() == Some(&'|') => {
                out.last_mut().unwrap().push('|');
                chars.next();
            }
            '|' => out.push(String::new()),
            c => out.last_mut().unwrap().push(c),
        }
    }
    out.into_iter().map(|c| c.trim().to_string()).collect()
}

/// A variant cell: `all`, or conditions `KEY = "v1" or "v2"` separated by `;`; anything from the
/// first ` (` on is a note. Returns the conditions as `KEY = "v"`, one per value, or `all`.
fn variants(cell: &str) -> Result<BTreeSet<String>, String> {
    let text = cell.replace('`', "");
    let text = text.split(" (").next().unwrap_or("").trim();
    if text == "all" {
        return Ok(BTreeSet::from(["all".to_string()]));
    }
    let mut out = BTreeSet::new();
    for part in text.split(';') {
        let (key, values) = part
            .split_once(" = ")
            .ok_or_else(|| format!("cannot read the variant `{cell}`"))?;
        let quoted: Vec<&str> = values.split('"').skip(1).step_by(2).collect();
        if quoted.is_empty() {
            return Err(format!("no quoted value in the variant `{cell}`"));
        }
        for v in quoted {
            out.insert(format!("{} = \"{v}\"", key.trim()));
        }
    }
    Ok(out)
}

/// The reference table of `text`: key → variants, the union over the key's rows.
fn table(text: &str) -> Result<BTreeMap<String, BTreeSet<String>>, Vec<String>> {
    let mut rows = BTreeMap::<String, BTreeSet<String>>::new();
    let mut errors = Vec::new();
    let mut columns: Option<(usize, usize)> = None;
    let mut tables = 0;
    for (no, line) in text.lines().enumerate() {
        if !line.trim_start().starts_with('|') {
            columns = None;
            continue;
        }
        let c = cells(line);
        match columns {
            None => {
                let key = c.iter().position(|h| h == "key");
                let variant = c.iter().position(|h| h == "variant");
                if let (Some(k), Some(v)) = (key, variant) {
                    columns = Some((k, v));
                    tables += 1;
                }
            }
            Some(_) if c.iter().all(|x| x.chars().all(|ch| "-: ".contains(ch))) => {}
            Some((k, v)) => {
                let (Some(key), Some(variant)) = (c.get(k), c.get(v)) else {
                    errors.push(format!("line {}: too few cells", no + 1));
                    continue;
                };
                let key = key.trim_matches('`').to_string();
                match variants(variant) {
                    Ok(set) => rows.entry(key).or_default().extend(set),
                    Err(e) => errors.push(format!("line {} (`{key}`): {e}", no + 1)),
                }
            }
        }
    }
    if tables != 1 {
        errors.push(format!(
            "expected one table with `key` and `variant` columns, found {tables}"
        ));
    }
    if errors.is_empty() {
        Ok(rows)
    } else {
        Err(errors)
    }
}

/// What is wrong with the reference `text`, each problem naming its key.
fn problems(text: &str) -> Vec<String> {
    let doc = match table(text) {
        Ok(t) => t,
        Err(e) => return e,
    };
    let mut code = BTreeMap::<String, BTreeSet<String>>::new();
    for (key, variant) in sphch::config::accepted_keys() {
        code.entry(key).or_default().insert(variant);
    }
    let mut out = Vec::new();
    for (key, want) in &code {
        match doc.get(key) {
            None => out.push(format!(
                "`{key}` is accepted by the parser ({}) but missing from docs/keys.md",
                want.iter().cloned().collect::<Vec<_>>().join("; ")
            )),
            Some(have) if have != want => out.push(format!(
                "`{key}`: docs/keys.md says {}, the parser takes it for {}",
                have.iter().cloned().collect::<Vec<_>>().join("; "),
                want.iter().cloned().collect::<Vec<_>>().join("; ")
            )),
            Some(_) => {}
        }
    }
    for key in doc.keys().filter(|k| !code.contains_key(*k)) {
        out.push(format!(
            "docs/keys.md lists `{key}`, which the parser does not accept"
        ));
    }
    out
}

#[test]
fn the_keys_reference_lists_exactly_the_accepted_keys() {
    let code = sphch::config::accepted_keys();
    // The parser's layouts were recorded: a sample from each section.
    for key in [
        "name",
        "domain.particles",
        "kernel.support_radius",
        "model.omega",
        "model.chi_pn",
        "model.mobility.m0",
        "initial.phi",
        "initial.layers[k].y_max",
        "time.scheme",
        "time.stabilization",
        "solver.tol",
        "output.interface_level",
    ] {
        assert!(code.iter().any(|(k, _)| k == key), "{key}: {code:?}");
    }
    let p = problems(&reference());
    assert!(p.is_empty(), "docs/keys.md:\n  {}", p.join("\n  "));
}

/// A table with a row missing, a row the parser does not know and a wrong variant is caught,
/// each by its key.
#[test]
fn a_wrong_reference_is_caught() {
    fn row(lines: &[String], key: &str) -> usize {
        lines
            .iter()
            .position(|l| l.starts_with(&format!("| `{key}` |")))
            .unwrap_or_else(|| panic!("no row for {key}"))
    }
    let text = reference();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let scheme = row(&lines, "time.scheme");
    lines.remove(scheme);
    let order = row(&lines, "time.order");
    let bogus = lines[order].replace("`time.order`", "`time.bogus`");
    lines.insert(order, bogus);
    let kappa = row(&lines, "model.kappa");
    lines[kappa] = lines[kappa].replace("\"double_well\"", "\"no_such_energy\"");
    let p = problems(&lines.join("\n")).join("\n");
    assert!(p.contains("`time.scheme` is accepted by the parser"), "{p}");
    assert!(p.contains("lists `time.bogus`"), "{p}");
    assert!(p.contains("`model.kappa`: docs/keys.md says"), "{p}");
}
