//! Compiles `schemas/` with protox (no protoc needed): Rust types through
//! prost-build, and one self-contained FileDescriptorSet per message file,
//! which the MCAP writer stores as schema data.

use std::{env, fs, path::PathBuf};

/// Proto files under `schemas/`, each holding one top-level message.
const PROTOS: &[&str] = &["umbmark/WheelEncoders.proto", "umbmark/Calibration.proto"];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = PathBuf::from(env::var("OUT_DIR")?);
    println!("cargo:rerun-if-changed=schemas");

    for proto in PROTOS {
        let mut compiler = protox::Compiler::new(["schemas"])?;
        compiler.include_imports(true).include_source_info(false);
        compiler.open_file(proto)?;
        let stem = proto.trim_end_matches(".proto").replace('/', "_");
        fs::write(
            out_dir.join(format!("{stem}.fds")),
            compiler.encode_file_descriptor_set(),
        )?;
    }

    let all = protox::compile(PROTOS, ["schemas"])?;
    prost_build::Config::new().compile_fds(all)?;
    Ok(())
}
