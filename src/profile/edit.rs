//! Profile text edited in place: values set by their dotted key (`inertia.link2_mass_kg`),
//! every comment, blank line and key order of the file kept (toml_edit).

/// `src` with each `section.key` set to its value; the comment after a replaced value stays.
/// A key the file lacks is added to its table (the table too, if absent).
pub fn set_values(src: &str, values: &[(&str, f64)]) -> Result<String, String> {
    let mut doc: toml_edit::DocumentMut = src
        .parse()
        .map_err(|e: toml_edit::TomlError| e.to_string())?;
    for &(name, v) in values {
        let (section, key) = name
            .split_once('.')
            .ok_or_else(|| format!("`{name}`: expected section.key"))?;
        if !v.is_finite() {
            return Err(format!("`{name}`: the value {v} is not finite"));
        }
        let table = doc
            .entry(section)
            .or_insert_with(toml_edit::table)
            .as_table_like_mut()
            .ok_or_else(|| format!("`{section}` is not a table"))?;
        match table.get_mut(key) {
            Some(item) if item.is_value() => {
                let old = item.as_value().expect("checked").decor().clone();
                let mut new = toml_edit::Value::from(v);
                *new.decor_mut() = old;
                *item = toml_edit::Item::Value(new);
            }
            _ => {
                table.insert(key, toml_edit::value(v));
            }
        }
    }
    Ok(doc.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_is_replaced_and_its_comment_kept() {
        let src = "# top\n[inertia]\nlink2_mass_kg = 0.57   # m2\n\n[friction]\nprismatic_viscous_n_s_per_m = 1200.0\n";
        let out = set_values(
            src,
            &[
                ("inertia.link2_mass_kg", 0.684),
                ("friction.revolute_coulomb_nm", 0.01),
            ],
        )
        .unwrap();
        assert!(out.contains("# top\n"), "{out}");
        assert!(out.contains("link2_mass_kg = 0.684   # m2"), "{out}");
        assert!(out.contains("revolute_coulomb_nm = 0.01"), "{out}");
        assert!(set_values(src, &[("nodot", 1.0)]).is_err());
    }
}
