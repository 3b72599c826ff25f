//! The `magcal` binary: parse the command line and hand over to [`magcal::cli`].

use std::process::ExitCode;

/// The global allocator of the binary (feature `mimalloc`, on by default): after a job of
/// 10⁶ samples it returns the freed memory to the system, which glibc's malloc, holding
/// per-thread arenas, does not (figures in `docs/capacity.md`).
#[cfg(feature = "mimalloc")]
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    magcal::cli::main()
}
