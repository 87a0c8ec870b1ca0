//! The `nge` binary: parses the command line and reports errors; the work is in `nge::cli`.

fn main() {
    std::process::exit(nge::cli::main());
}
