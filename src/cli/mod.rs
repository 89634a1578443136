//! The command line: argument parsing, dispatch, and the error-to-exit-status policy.
//!
//! Exit status: 0 success; 2 bad input: arguments, configuration, input files, and a CAN
//! interface the user named that cannot be opened (`--bus vcan9` with no vcan9); 1 a failure at
//! run time: a bus error once open, a drive fault, a failed write of the run folder or its
//! MCAP log. `tests/cli_run.rs` checks both sides with the binary. Errors print as one line on stderr (plus indented detail lines for
//! configuration errors, one per key), never as a panic.
//!
//! Output goes through [`say!`] and [`say_raw!`]: when stdout is closed (`hilgate ... | head`)
//! the rest of the output is dropped instead of panicking, and the command still finishes
//! (a run still brings its drives to a safe state and finishes its logs).

/// `println!` that never panics: a closed or failing stdout drops the output.
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(&format!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that never panics.
macro_rules! say_raw {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(&format!($($arg)*))
    };
}

mod bench_cmd;
mod campaign_cmd;
mod can_cmd;
mod config_cmd;
mod doctor_cmd;
mod error;
mod kinematics;
mod mcap_cmd;
mod plot_cmd;
mod replay_cmd;
mod run_cmd;
mod soak_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use error::CliError;

/// Writes `text` to stdout; errors (a closed pipe) are ignored: see the module doc.
pub(crate) fn write_stdout(text: &str) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|()| out.flush());
}

/// hilgate: CANopen HIL gateway for a redundantly actuated 3-DOF parallel mechanism.
#[derive(Debug, Parser)]
#[command(name = "hilgate", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// More diagnostics on stderr: -v the start-up steps (info), -vv debug, -vvv trace.
    /// Without -v/-q, RUST_LOG chooses (e.g. RUST_LOG=debug); default: warnings and errors.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Errors only on stderr.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// Diagnostics on stderr as text lines or as one JSON object per line.
    #[arg(
        long,
        value_enum,
        default_value_t,
        global = true,
        value_name = "text|json"
    )]
    log_format: crate::diag::LogFormat,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check a configuration file.
    #[command(subcommand)]
    Config(config_cmd::ConfigCmd),
    /// Commissioning over CANopen: scan, SDO, NMT, dump (`--bus IFACE`).
    #[command(subcommand)]
    Can(can_cmd::CanCmd),
    /// Run the gateway: the embedded default is the in-process simulator in lockstep.
    Run(run_cmd::RunArgs),
    /// The paper's Table 1 experiment: the P1..P13 path, repeated, per controller.
    Campaign(campaign_cmd::CampaignArgs),
    /// Inverse and forward kinematics, for checking a calibration on site.
    #[command(subcommand)]
    Kinematics(kinematics::KinematicsCmd),
    /// Run logs (MCAP): info on a complete or truncated file, recovery of a truncated one.
    #[command(subcommand)]
    Mcap(mcap_cmd::McapCmd),
    /// Re-run the gateway on a run log's recorded inputs and compare its commands bit for
    /// bit (`--config`/`--controller`: what another one would have commanded), or play the
    /// recorded frames onto a bus (`--to IFACE`).
    Replay(replay_cmd::ReplayArgs),
    /// The paper's Figs. 4-12 of a run as SVG (docs/plots.md).
    Plot(plot_cmd::PlotArgs),
    /// Measurements: `bench logging` (cycle timing with and without MCAP logging), `bench
    /// latency` (the real-time thread's wake-up latency, no bus).
    #[command(subcommand)]
    Bench(bench_cmd::BenchCmd),
    /// Random faults (hil-sim's and the fault-injection bus's) in short lockstep runs for a
    /// wall-time budget, each checked: drives safe, the MCAP accounts for it (docs/soak.md).
    Soak(soak_cmd::SoakArgs),
    /// Is this machine ready for the gateway: each configured CAN interface (exists, is
    /// CAN, up, bit rate, restart-ms, controller state, txqueuelen, TX timestamps) and the
    /// host (real-time privileges, memlock, PREEMPT_RT, isolation, governor, clock source);
    /// each check with its fix (docs/deploy.md). Exit 0 when nothing fails, 1 otherwise.
    Doctor(doctor_cmd::DoctorArgs),
}

/// Parse the arguments, run the command, map the outcome to an exit status.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // clap prints help/version to stdout (exit 0) and usage errors to stderr (exit 2).
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let verbosity = crate::diag::Verbosity {
        verbose: cli.verbose,
        quiet: cli.quiet,
    };
    if let Err(e) = crate::diag::install(cli.log_format, verbosity) {
        eprintln!("hilgate: {e}");
        return ExitCode::from(2);
    }
    let result = match cli.command {
        Command::Can(cmd) => can_cmd::run(cmd),
        Command::Config(cmd) => config_cmd::run(cmd),
        Command::Kinematics(cmd) => kinematics::run(cmd),
        Command::Run(args) => run_cmd::run(args),
        Command::Campaign(args) => campaign_cmd::run(args),
        Command::Mcap(cmd) => mcap_cmd::run(cmd),
        Command::Replay(args) => replay_cmd::run(args),
        Command::Plot(args) => plot_cmd::run(args),
        Command::Bench(cmd) => bench_cmd::run(cmd),
        Command::Soak(args) => soak_cmd::run(args),
        Command::Doctor(args) => doctor_cmd::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let status = e.exit_status();
            tracing::error!("{e}");
            ExitCode::from(status)
        }
    }
}
