//! `husky-sim` binary: parse the command line, call the library, map errors to
//! exit codes (0 success, 1 runtime failure, 2 bad input, 130 interrupted).

use clap::Parser;
use husky_sim::cli::{Cli, Command};
use husky_sim::commands;
use husky_sim::Error;

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(args) => commands::train::execute(&args),
        Command::Eval(args) => commands::eval::execute(&args),
        Command::Run(args) => commands::run::execute(&args),
        Command::Sweep(args) => commands::sweep::execute(&args),
        Command::Bench(args) => commands::bench::execute(&args),
        Command::Figures(args) => commands::figures::execute(&args),
    };
    if let Err(err) = result {
        eprintln!("husky-sim: error: {err}");
        let code = match err {
            Error::Interrupted => 130,
            Error::Runtime(_) | Error::Write { .. } => 1,
            _ => 2,
        };
        std::process::exit(code);
    }
}
