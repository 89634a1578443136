//! `hilgate mcap info|recover`: run logs (MCAP, docs/mcap.md) from the command line.
//!
//! `info` reads a complete file through its summary and a truncated one (a killed run) by a
//! scan, and says which. `recover` rewrites a truncated file as a valid one. A missing file,
//! a file that is not MCAP, or an output that is the input is bad input (exit status 2).

use std::path::PathBuf;

use clap::Subcommand;
use runlog::{Info, ReadError, RecoverError};
use serde_json::json;

use super::CliError;

#[derive(Debug, Subcommand)]
pub(crate) enum McapCmd {
    /// Topics, message counts, duration and metadata of a run log (complete or truncated).
    Info {
        /// The MCAP file.
        file: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Rewrite a truncated run log (a killed run) as a valid MCAP file with a summary,
    /// keeping every whole chunk.
    Recover {
        /// The truncated MCAP file (read only).
        input: PathBuf,
        /// The file to write (created or replaced; not the input).
        output: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

pub(crate) fn run(cmd: McapCmd) -> Result<(), CliError> {
    match cmd {
        McapCmd::Info { file, json } => {
            let info = runlog::info(&file).map_err(read_error)?;
            if json {
                print_json(&info_json(&info))
            } else {
                print_info(&info)
            }
            Ok(())
        }
        McapCmd::Recover {
            input,
            output,
            json,
        } => {
            let stats = runlog::recover(&input, &output).map_err(recover_error)?;
            if json {
                let (input, output) = (input.display().to_string(), output.display().to_string());
                print_json(&json!({ "input": input, "output": output, "kept": stats }));
            } else {
                print_recover(&input, &output, &stats);
            }
            Ok(())
        }
    }
}

fn read_error(e: ReadError) -> CliError {
    match e {
        // The user named the file: missing, unreadable or not MCAP is their input.
        ReadError::Open { .. } | ReadError::NotMcap { .. } => CliError::bad_input(e.to_string()),
        _ => CliError::failure(e.to_string()),
    }
}

fn recover_error(e: RecoverError) -> CliError {
    match e {
        RecoverError::Read(e) => read_error(e),
        RecoverError::SameFile { .. } | RecoverError::Create { .. } => {
            CliError::bad_input(e.to_string())
        }
        _ => CliError::failure(e.to_string()),
    }
}

fn print_json(v: &serde_json::Value) {
    say!("{v}");
}

fn info_json(info: &Info) -> serde_json::Value {
    let mut v = serde_json::to_value(info).unwrap_or_default();
    v["duration_s"] = json!(info.duration().as_secs_f64());
    v
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn print_info(info: &Info) {
    let state = match &info.truncated {
        None => "complete".to_owned(),
        Some(t) => format!(
            "TRUNCATED: readable up to byte {}: {}",
            t.valid_up_to, t.reason
        ),
    };
    say!(
        "file      {} ({} bytes, {state})",
        info.path.display(),
        info.file_size
    );
    if !info.library.is_empty() {
        say!("library   {}", info.library);
    }
    let range = match info.log_time_range_ns {
        Some((a, b)) => format!(", {:.6} s to {:.6} s", seconds(a), seconds(b)),
        None => String::new(),
    };
    say!(
        "messages  {} in {} chunks, duration {:.6} s{range}",
        info.message_count,
        info.chunk_count,
        info.duration().as_secs_f64()
    );
    let width = info.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
    let swidth = info
        .topics
        .iter()
        .map(|t| t.schema_name.len())
        .max()
        .unwrap_or(0);
    say!("topics    {}", info.topics.len());
    for t in &info.topics {
        say!(
            "  {:width$}  {:swidth$}  {:>9}",
            t.topic,
            t.schema_name,
            t.message_count
        );
    }
    say!("metadata  {}", info.metadata.len());
    for m in &info.metadata {
        let entries = m
            .entries
            .iter()
            .map(|(k, v)| {
                if v.contains('\n') || v.len() > 60 {
                    format!("{k} ({} bytes)", v.len())
                } else {
                    format!("{k}={v}")
                }
            })
            .collect::<Vec<_>>()
            .join(", ");
        say!("  {}: {entries}", m.name);
    }
    if info.attachment_count > 0 {
        say!("attachments {}", info.attachment_count);
    }
}

fn print_recover(input: &std::path::Path, output: &std::path::Path, s: &runlog::RecoverStats) {
    match &s.truncated {
        Some(t) => say!(
            "{}: read {} of {} bytes: {}",
            input.display(),
            t.valid_up_to,
            s.input_bytes,
            t.reason
        ),
        None => say!(
            "{}: the data section was whole ({} bytes)",
            input.display(),
            s.input_bytes
        ),
    }
    say!(
        "kept {} messages in {} whole chunks, {} schemas, {} channels, {} metadata, {} attachments",
        s.messages,
        s.chunks,
        s.schemas,
        s.channels,
        s.metadata,
        s.attachments
    );
    if s.orphan_messages > 0 {
        say!(
            "skipped {} messages of undeclared channels",
            s.orphan_messages
        );
    }
    say!(
        "wrote {} ({} bytes, with summary)",
        output.display(),
        s.output_bytes
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scratch directory per test, removed at the end of the test.
    struct Scratch(PathBuf);
    impl Scratch {
        fn new(tag: &str) -> Scratch {
            let dir =
                std::env::temp_dir().join(format!("hilgate-mcap-cmd-{}-{tag}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            Scratch(dir)
        }
        fn path(&self, name: &str) -> PathBuf {
            self.0.join(name)
        }
    }
    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn status(r: Result<(), CliError>) -> u8 {
        r.map_or_else(|e| e.exit_status(), |()| 0)
    }

    #[test]
    fn bad_input_is_exit_status_2() {
        let dir = Scratch::new("bad");
        let temp = |name| dir.path(name);
        let missing = temp("missing.mcap");
        assert_eq!(
            status(run(McapCmd::Info {
                file: missing.clone(),
                json: false
            })),
            2
        );
        let text = temp("text.mcap");
        std::fs::write(&text, "not mcap").unwrap();
        let e = run(McapCmd::Info {
            file: text.clone(),
            json: true,
        })
        .unwrap_err();
        assert_eq!(e.exit_status(), 2);
        assert!(e.to_string().contains("not an MCAP file"), "{e}");
        let out = temp("out.mcap");
        let cmd = McapCmd::Recover {
            input: text.clone(),
            output: out.clone(),
            json: false,
        };
        assert_eq!(status(run(cmd)), 2);
        let log = temp("same.mcap");
        let (_p, logger) = runlog::RunLogger::create(&log, &Default::default()).unwrap();
        logger.finish().unwrap();
        let cmd = McapCmd::Recover {
            input: log.clone(),
            output: log.clone(),
            json: false,
        };
        let e = run(cmd).unwrap_err();
        assert_eq!(e.exit_status(), 2);
        assert!(e.to_string().contains("is the input"), "{e}");
    }

    #[test]
    fn info_and_recover_run_on_a_log() {
        let dir = Scratch::new("ok");
        let temp = |name| dir.path(name);
        let path = temp("run.mcap");
        let (mut p, logger) = runlog::RunLogger::create(&path, &Default::default()).unwrap();
        assert!(p.push(runlog::Record::event(2000, runlog::Level::Info, 1, "hello")));
        logger.finish().unwrap();
        assert_eq!(
            status(run(McapCmd::Info {
                file: path.clone(),
                json: false
            })),
            0
        );
        assert_eq!(
            status(run(McapCmd::Info {
                file: path.clone(),
                json: true
            })),
            0
        );
        let out = temp("copy.mcap");
        let cmd = McapCmd::Recover {
            input: path.clone(),
            output: out.clone(),
            json: false,
        };
        assert_eq!(status(run(cmd)), 0);
        assert_eq!(runlog::info(&out).unwrap().message_count, 2);
    }
}
