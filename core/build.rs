//! Compiles `proto/spirit/v1/*.proto` with protox (a pure-Rust protobuf compiler: no `protoc` on
//! the build machine) into prost types, and writes the descriptor set to `OUT_DIR` for MCAP
//! schemas and WebSocket channel advertisements.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "proto/spirit/v1/spirit.proto";
    println!("cargo:rerun-if-changed={proto}");
    let fds = protox::compile([proto], ["proto"])?;
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(
        out.join("spirit_v1_descriptor.bin"),
        prost::Message::encode_to_vec(&fds),
    )?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}
