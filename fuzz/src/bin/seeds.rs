//! `seeds REPO OUT`: writes each target's seed corpus into `OUT/<target>/`, taken at run time
//! from the repository's own examples (README hex dumps and TOML blocks, the example files),
//! so the seeds follow the wire format and the file formats as they change.

use std::fs;
use std::path::{Path, PathBuf};

use ilc_core::law::grammar;
use ilc_proto::{encode, Message};
use ilc_server::config::{ServerConfig, DEFAULT_CONFIG};
// The libraries are built with coverage instrumentation, whose hooks libFuzzer defines.
use libfuzzer_sys as _;

fn main() {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [repo, out] = &args[..] else {
        eprintln!("usage: seeds REPO OUT");
        std::process::exit(2);
    };
    if let Err(e) = write_all(repo, out) {
        eprintln!("seeds: {e}");
        std::process::exit(1);
    }
}

/// Every target's seeds; an example that yields none is an error, since a README edit that
/// moved it would otherwise leave a target without seeds unnoticed.
fn write_all(repo: &Path, out: &Path) -> Result<(), String> {
    let read = |p: &str| fs::read_to_string(repo.join(p)).map_err(|e| format!("{p}: {e}"));

    let server_example = read("server/ilc-server.example.toml")?;
    let mut server = vec![server_example.clone(), DEFAULT_CONFIG.to_string()];
    for doc in ["README.md", "server/README.md", "core/README.md"] {
        server.extend(fenced(&read(doc)?, "toml"));
    }

    let mut axis_files = fenced(&read("client/README.md")?, "toml");
    axis_files.extend(fenced(&module_doc(&read("client/src/axis.rs")?), "toml"));

    let mut scenarios = Vec::new();
    let dir = repo.join("repro/scenarios");
    for entry in fs::read_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))? {
        let path = entry.map_err(|e| e.to_string())?.path();
        if path.extension().is_some_and(|x| x == "toml") {
            scenarios.push(fs::read_to_string(&path).map_err(|e| e.to_string())?);
        }
    }

    let lines: Vec<Vec<u8>> = number_spans(&read("plant-sim/README.md")?)
        .into_iter()
        .map(|span| {
            let n = span.split_whitespace().count() as u8;
            [vec![n], span.into_bytes()].concat()
        })
        .collect();

    let create_axis = create_axis_payloads(&server_example, &axis_files)?;
    let mut decode: Vec<Vec<u8>> = fenced(&read("proto/README.md")?, "text")
        .iter()
        .filter_map(|b| hex_bytes(b))
        .collect();
    if decode.is_empty() {
        return Err("proto/README.md has no hex dump".into());
    }
    decode.extend(create_axis.iter().cloned());

    let bytes = |v: Vec<String>| v.into_iter().map(String::into_bytes).collect::<Vec<_>>();
    for (target, seeds) in [
        ("decode", decode),
        ("create_axis", create_axis),
        ("server_config", bytes(server)),
        ("axis_file", bytes(axis_files)),
        ("scenario", bytes(scenarios)),
        ("line_protocol", lines),
    ] {
        if seeds.is_empty() {
            return Err(format!("no seeds found for {target}"));
        }
        let dir = out.join(target);
        fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        for (i, seed) in seeds.iter().enumerate() {
            let path = dir.join(format!("example-{i:02}"));
            fs::write(&path, seed).map_err(|e| format!("{}: {e}", path.display()))?;
        }
        println!("{target}: {} seeds", seeds.len());
    }
    Ok(())
}

/// `CreateAxis` payloads: the example server file's axes, each again with every law preset,
/// and the axis files the client documents.
fn create_axis_payloads(server_toml: &str, axis_files: &[String]) -> Result<Vec<Vec<u8>>, String> {
    let config = ServerConfig::parse(server_toml, Path::new("."))?;
    let mut axes = Vec::new();
    for axis in config.axes {
        for preset in grammar::PRESETS {
            if let Ok(law) = grammar::preset(preset) {
                let mut with = axis.clone();
                with.law = law;
                axes.push(with);
            }
        }
        axes.push(axis);
    }
    for text in axis_files {
        let built = ilc_client::axis::parse_file(text, Path::new("."))
            .map_err(|e| e.to_string())
            .and_then(|p| ilc_client::axis::build_config(&p).map_err(|e| e.to_string()));
        if let Ok(axis) = built {
            axes.push(axis);
        }
    }
    axes.into_iter()
        .map(|a| encode(&Message::CreateAxis(a)).map_err(|e| e.to_string()))
        .collect()
}

/// The bodies of the fenced blocks of language `lang`, indented ones (in lists) too.
fn fenced(markdown: &str, lang: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in markdown.lines() {
        let trimmed = line.trim_start();
        match &mut current {
            None if trimmed == format!("```{lang}") => current = Some(String::new()),
            Some(_) if trimmed == "```" => blocks.extend(current.take()),
            Some(body) => {
                body.push_str(trimmed);
                body.push('\n');
            }
            None => {}
        }
    }
    blocks
}

/// A Rust file's `//!` module documentation as markdown.
fn module_doc(source: &str) -> String {
    source
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(|l| l.strip_prefix(' ').unwrap_or(l))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A block that is nothing but two-digit hex bytes, as bytes.
fn hex_bytes(block: &str) -> Option<Vec<u8>> {
    let words: Vec<&str> = block.split_whitespace().collect();
    if words.is_empty() || words.iter().any(|w| w.len() != 2) {
        return None;
    }
    words
        .iter()
        .map(|w| u8::from_str_radix(w, 16).ok())
        .collect()
}

/// Inline code spans, outside fenced blocks, that are only numbers: the line protocol's
/// examples.
fn number_spans(markdown: &str) -> Vec<String> {
    let mut in_fence = false;
    let mut spans = Vec::new();
    for line in markdown.lines() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence {
            continue;
        }
        spans.extend(line.split('`').skip(1).step_by(2).filter_map(|span| {
            let mut words = span.split_whitespace().peekable();
            let numbers = words.peek().is_some() && words.all(|w| w.parse::<f64>().is_ok());
            numbers.then(|| span.to_string())
        }));
    }
    spans
}
