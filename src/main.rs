fn main() -> std::process::ExitCode {
    sphgpu::cli::main()
}
