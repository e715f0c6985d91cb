//! Generates the Rust bindings of the AQWUA MAVLink dialect (`mavlink/aqwua.xml`, which
//! includes the upstream common set) into `OUT_DIR/aqwua.rs`.

use std::path::Path;
use std::process::ExitCode;

/// Declares the generated module; lints of the generated code are not the project's.
const MODULE_DECLARATION: &str =
    "/// Generated bindings of `mavlink/aqwua.xml` (common set + project messages).
#[allow(missing_docs, missing_debug_implementations, unexpected_cfgs, unused_imports, deprecated,
    non_camel_case_types, non_snake_case, clippy::all, clippy::pedantic, clippy::unwrap_used,
    clippy::expect_used, clippy::panic)]
pub mod aqwua;
";

fn main() -> ExitCode {
    let definitions = Path::new(env!("CARGO_MANIFEST_DIR")).join("mavlink");
    let Some(out_dir) = std::env::var_os("OUT_DIR") else {
        eprintln!("OUT_DIR is not set");
        return ExitCode::FAILURE;
    };
    let dialect = definitions.join("aqwua.xml");
    match mavlink_bindgen::generate(
        mavlink_bindgen::XmlDefinitions::Files(vec![dialect]),
        &out_dir,
    ) {
        Ok(bindings) => {
            // The generated file starts with inner attributes, so it must be a module file,
            // declared from a file in the same directory.
            let module = Path::new(&out_dir).join("aqwua_module.rs");
            if let Err(error) = std::fs::write(&module, MODULE_DECLARATION) {
                eprintln!("writing {} failed: {error}", module.display());
                return ExitCode::FAILURE;
            }
            mavlink_bindgen::emit_cargo_build_messages(&bindings);
            // Included definitions are not reported by the generator.
            for included in ["common.xml", "standard.xml", "minimal.xml"] {
                println!(
                    "cargo:rerun-if-changed={}",
                    definitions.join(included).display()
                );
            }
            println!("cargo:rerun-if-changed=build.rs");
            // Features the generated code tests for but this crate does not have.
            println!(
                "cargo::rustc-check-cfg=cfg(feature, values(\"serde\", \"arbitrary\", \"ts-rs\"))"
            );
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("generating the MAVLink dialect failed: {error}");
            ExitCode::FAILURE
        }
    }
}
