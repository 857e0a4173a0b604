//! `--settings FILE.toml`: any subcommand's flags from a TOML file (DESIGN §6). Each top-level
//! key `name = value` stands for the flag `--name value` (`_` and `-` alike); `true` is a bare
//! switch, `false` leaves it out, an array repeats the flag. A flag also given on the command
//! line wins over the file. clap then validates everything as if typed, so a misspelt key is an
//! "unexpected argument" error.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Context as _;

/// Returns `args` with every `--settings FILE` replaced by the flags the file holds.
pub fn expand(args: Vec<String>) -> anyhow::Result<Vec<String>> {
    let explicit: BTreeSet<String> = args
        .iter()
        .filter_map(|a| a.strip_prefix("--"))
        .map(|a| a.split('=').next().unwrap_or(a).replace('_', "-"))
        .collect();
    let mut out = Vec::with_capacity(args.len());
    let mut it = args.into_iter();
    while let Some(arg) = it.next() {
        let file = if arg == "--settings" {
            Some(it.next().context("--settings needs a file")?)
        } else {
            arg.strip_prefix("--settings=").map(str::to_string)
        };
        match file {
            Some(path) => out.extend(flags_from(Path::new(&path), &explicit)?),
            None => out.push(arg),
        }
    }
    Ok(out)
}

fn flags_from(path: &Path, explicit: &BTreeSet<String>) -> anyhow::Result<Vec<String>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading settings {}", path.display()))?;
    let table: toml::Table = text
        .parse()
        .with_context(|| format!("{} is not valid TOML", path.display()))?;
    let mut flags = Vec::new();
    for (key, value) in table {
        let name = key.replace('_', "-");
        if explicit.contains(&name) {
            continue;
        }
        let flag = format!("--{name}");
        let scalar = |v: &toml::Value| -> anyhow::Result<String> {
            match v {
                toml::Value::String(s) => Ok(s.clone()),
                toml::Value::Integer(i) => Ok(i.to_string()),
                toml::Value::Float(f) => Ok(f.to_string()),
                other => anyhow::bail!(
                    "{}: `{key}` must be a string, number, boolean or array of those, not {}",
                    path.display(),
                    other.type_str()
                ),
            }
        };
        match &value {
            toml::Value::Boolean(true) => flags.push(flag),
            toml::Value::Boolean(false) => {}
            toml::Value::Array(items) => {
                for item in items {
                    flags.push(flag.clone());
                    flags.push(scalar(item)?);
                }
            }
            v => {
                flags.push(flag);
                flags.push(scalar(v)?);
            }
        }
    }
    Ok(flags)
}
