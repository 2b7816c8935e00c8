//! Compiles the repository's `proto/tpose/v1/tpose.proto` and `log.proto` with the vendored protoc (no system protoc needed) and
//! keeps the file descriptor set for server reflection.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut config = prost_build::Config::new();
    config.protoc_executable(protoc_bin_vendored::protoc_bin_path()?);
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    // The gRPC stubs only with the `grpc` feature: the messages alone need no tonic.
    let grpc = std::env::var_os("CARGO_FEATURE_GRPC").is_some();
    tonic_prost_build::configure()
        .build_client(grpc)
        .build_server(grpc)
        .file_descriptor_set_path(out.join("tpose_descriptor.bin"))
        .compile_with_config(
            config,
            &[
                "../proto/tpose/v1/tpose.proto",
                "../proto/tpose/v1/log.proto",
            ],
            &["../proto"],
        )?;
    println!("cargo:rerun-if-changed=../proto/tpose/v1/tpose.proto");
    println!("cargo:rerun-if-changed=../proto/tpose/v1/log.proto");
    Ok(())
}
