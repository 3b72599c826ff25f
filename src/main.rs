//! The `magcal` binary: parse the command line and hand over to [`magcal::cli`].

use std::process::ExitCode;

/// The global allocator of the binary (feature `mimalloc`, on by default): after a job of
/// 10⁶ samples it returns the freed memory to the system, which glibc's malloc, holding
/// per-thread arenas, does not (figures in `docs/capacity.md`).
#[cfg(feature = "mimalloc")]
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// mimalloc's `mi_option_purge_delay` (the 16th option of `mi_option_e` in the v3
/// `mimalloc.h` that `libmimalloc-sys` builds; the crate names no constant for it).
#[cfg(feature = "mimalloc")]
const MI_OPTION_PURGE_DELAY: libmimalloc_sys::mi_option_t = 15;

fn main() -> ExitCode {
    // The one-shot commands keep the memory they free for their next allocations instead of
    // returning it to the system a moment later and faulting fresh pages in again (on a
    // 10⁶-sample pipeline the page faults cost more system time than the work on them). The
    // service keeps mimalloc's purging, so that its memory goes back after a job. An explicit
    // MIMALLOC_PURGE_DELAY wins.
    #[cfg(feature = "mimalloc")]
    if std::env::args_os().nth(1).is_some_and(|c| c != "serve")
        && std::env::var_os("MIMALLOC_PURGE_DELAY").is_none()
    {
        // SAFETY: called before any other thread exists; the option is a plain integer.
        unsafe { libmimalloc_sys::mi_option_set(MI_OPTION_PURGE_DELAY, -1) };
    }
    magcal::cli::main()
}
