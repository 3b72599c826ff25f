//! The `magcal` binary: parse the command line and hand over to [`magcal::cli`].

use std::process::ExitCode;

fn main() -> ExitCode {
    magcal::cli::main()
}
