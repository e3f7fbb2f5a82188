//! Generates the message structs from `msgs/v2x_msgs/msg/*.msg` and the vendored common
//! interfaces in `vendor/<package>/msg/*.msg`, into `$OUT_DIR/<package>.rs` and
//! `$OUT_DIR/index.rs`.

use std::path::{Path, PathBuf};
use std::{env, fs, process};

use v2x_msgs_codegen::{generate_index, generate_package, CodegenError, ModulePaths, Registry};

fn run() -> Result<(), CodegenError> {
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let out_dir = PathBuf::from(env::var_os("OUT_DIR").expect("set by cargo"));
    let v2x_dir = manifest.join("../v2x_msgs/msg");
    let vendor_dir = manifest.join("vendor");

    let mut registry = Registry::new();
    let mut inputs = registry.add_package_dir("v2x_msgs", &v2x_dir)?;
    inputs.extend(registry.add_tree(&vendor_dir)?);
    // Cargo scans a directory recursively, so an added or removed .msg re-runs this too.
    for path in [&v2x_dir, &vendor_dir].into_iter().chain(inputs.iter()) {
        println!("cargo:rerun-if-changed={}", path.display());
    }

    let paths = ModulePaths::new(&registry, [("v2x_msgs", "crate::msg")]);
    for pkg in registry.packages() {
        write(
            &out_dir.join(format!("{pkg}.rs")),
            &generate_package(&registry, pkg, &paths)?,
        )?;
    }
    write(
        &out_dir.join("index.rs"),
        &generate_index(&registry, &paths)?,
    )?;

    // One module per package: `msg` for v2x_msgs, `<package>` for the vendored ones.
    let mut modules = String::new();
    for pkg in registry.packages() {
        let module = if pkg == "v2x_msgs" { "msg" } else { pkg };
        modules.push_str(&format!(
            "/// Messages of the ROS package `{pkg}`.\n#[allow(missing_docs)]\npub mod {module} \
             {{\n    include!(concat!(env!(\"OUT_DIR\"), \"/{pkg}.rs\"));\n}}\n\n"
        ));
    }
    write(&out_dir.join("modules.rs"), &modules)
}

fn write(path: &Path, text: &str) -> Result<(), CodegenError> {
    fs::write(path, text).map_err(|source| CodegenError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn main() {
    if let Err(e) = run() {
        eprintln!("v2x-msgs: cannot generate the message types: {e}");
        process::exit(1);
    }
}
