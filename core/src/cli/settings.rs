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
    flags_from_text(path, &text, explicit)
}

/// The flags a settings file's `text` stands for (`path` names it in errors).
fn flags_from_text(
    path: &Path,
    text: &str,
    explicit: &BTreeSet<String>,
) -> anyhow::Result<Vec<String>> {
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

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use clap::Parser as _;

    use super::*;

    /// Mutations of the shipped settings file, expanded and then parsed by the real `spirit
    /// demo` arguments: an error or a valid command line, never a panic or a hang (issue #15,
    /// item 17; `SPIRIT_FUZZ_SECS` per target, default 3 s).
    #[test]
    fn fuzz_settings_files_into_the_demo_arguments() {
        let shipped = include_str!("../../../config/demo-failures.toml");
        let path = Path::new("fuzz.toml");
        let report = spirit_core::fuzz::fuzz(
            "settings",
            &[shipped.as_bytes().to_vec()],
            7,
            spirit_core::fuzz::budget_from_env(Duration::from_secs(3)),
            u64::MAX,
            Duration::from_secs(2),
            |bytes| {
                let text = String::from_utf8_lossy(bytes);
                let Ok(flags) = flags_from_text(path, &text, &BTreeSet::new()) else {
                    return Ok(false);
                };
                let argv = ["spirit".to_string(), "demo".to_string()]
                    .into_iter()
                    .chain(flags);
                Ok(crate::cli::Cli::try_parse_from(argv).is_ok())
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(report.cases > 100, "{report:?}");
        println!("settings: {report:?}");
    }

    #[test]
    fn the_shipped_file_expands_to_its_flags() {
        let text = include_str!("../../../config/demo-failures.toml");
        let flags = flags_from_text(Path::new("f.toml"), text, &BTreeSet::new()).expect("valid");
        assert!(
            flags.windows(2).any(|w| w == ["--scenario", "failures"]),
            "{flags:?}"
        );
        let explicit = BTreeSet::from(["seed".to_string()]);
        let flags = flags_from_text(Path::new("f.toml"), text, &explicit).expect("valid");
        assert!(
            !flags.contains(&"--seed".to_string()),
            "the command line wins"
        );
    }
}
