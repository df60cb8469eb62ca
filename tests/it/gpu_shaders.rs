//! Every WGSL file in shaders/ parses and validates with naga, and the GPU backend embeds
//! exactly those files (one per stage).

use std::path::Path;

#[test]
fn shaders_parse_and_validate() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("shaders/ exists") {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let name = path.file_stem().unwrap().to_str().unwrap();
        // Validate what the backend compiles: the file with its prepended helpers.
        let src = circmesh::gpu::SHADERS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, s)| s.to_string())
            .unwrap_or_else(|| panic!("{} is not embedded in gpu::SHADERS", path.display()));
        let own = std::fs::read_to_string(&path).unwrap();
        assert!(
            src.ends_with(&own),
            "{}: embedded source is stale",
            path.display()
        );
        let module = naga::front::wgsl::parse_str(&src)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&src)));
        let mut v = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        );
        v.validate(&module)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&src)));
        assert!(
            module
                .entry_points
                .iter()
                .any(|ep| ep.name == "main" && ep.stage == naga::ShaderStage::Compute),
            "{}: no compute entry point `main`",
            path.display()
        );
        names.push(path.file_stem().unwrap().to_str().unwrap().to_string());
    }
    names.sort();
    let mut embedded: Vec<String> = circmesh::gpu::SHADERS
        .iter()
        .map(|(n, _)| n.to_string())
        .collect();
    embedded.sort();
    assert_eq!(names, embedded, "shaders/ and gpu::SHADERS disagree");
    // cell_logits runs the dense kernel (relu = 0), so it has no file of its own.
    for stage in [
        "encode",
        "dense",
        "star_conv",
        "select",
        "offsets",
        "decode",
    ] {
        assert!(
            names.iter().any(|n| n == stage),
            "missing shaders/{stage}.wgsl"
        );
    }
}
