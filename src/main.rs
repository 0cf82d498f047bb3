fn main() -> std::process::ExitCode {
    ilcsweep::cli::main()
}
