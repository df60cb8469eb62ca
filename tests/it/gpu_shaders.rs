//! Every WGSL file in shaders/ parses and validates with naga, the GPU backend embeds exactly
//! those files (one per stage), and each kernel's interface as the Rust side declares it
//! (`detect::gpu::params`: the `Params` struct, the bindings) is the one naga reflects from
//! the shader. `CIRCMESH_SHADER_DIR` / `GpuOptions::shader_dir` replace kernels at run time.

use std::path::Path;

use circmesh::detect::gpu::params::{Access, KernelInterface, KERNELS};
use circmesh::detect::gpu::SHADERS;

fn embedded(name: &str) -> &'static str {
    SHADERS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| *s)
        .unwrap_or_else(|| panic!("{name} is not embedded in detect::gpu::SHADERS"))
}

/// `src` (the source of kernel `name`), parsed and validated (panics with naga's report).
fn reflect(name: &str, src: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    let info = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    (module, info)
}

#[test]
fn shaders_parse_and_validate() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut names = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("shaders/ exists") {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        // Validate what the backend compiles: the file with its prepended helpers.
        let own = std::fs::read_to_string(&path).unwrap();
        assert!(
            embedded(&name).ends_with(&own),
            "{}: embedded source is stale",
            path.display()
        );
        let (module, _) = reflect(&name, embedded(&name));
        assert!(
            module
                .entry_points
                .iter()
                .any(|ep| ep.name == "main" && ep.stage == naga::ShaderStage::Compute),
            "{}: no compute entry point `main`",
            path.display()
        );
        names.push(name);
    }
    names.sort();
    let mut embedded_names: Vec<String> = SHADERS.iter().map(|(n, _)| n.to_string()).collect();
    embedded_names.sort();
    assert_eq!(names, embedded_names, "shaders/ and SHADERS disagree");
    let mut kernel_names: Vec<String> = KERNELS.iter().map(|k| k.shader.to_string()).collect();
    kernel_names.sort();
    assert_eq!(names, kernel_names, "shaders/ and params::KERNELS disagree");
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

/// `(name, offset, scalar)` of every member of a WGSL struct, and its size.
fn wgsl_struct(
    module: &naga::Module,
    ty: naga::Handle<naga::Type>,
) -> (Vec<(String, usize, String)>, usize) {
    let naga::TypeInner::Struct { members, span } = &module.types[ty].inner else {
        panic!("{:?} is not a struct", module.types[ty].name);
    };
    let fields = members
        .iter()
        .map(|m| {
            let scalar = match module.types[m.ty].inner {
                naga::TypeInner::Scalar(naga::Scalar {
                    kind: naga::ScalarKind::Uint,
                    width: 4,
                }) => "u32",
                naga::TypeInner::Scalar(naga::Scalar {
                    kind: naga::ScalarKind::Float,
                    width: 4,
                }) => "f32",
                ref other => panic!("Params member {:?} has type {other:?}", m.name),
            };
            (
                m.name.clone().unwrap_or_default(),
                m.offset as usize,
                scalar.to_string(),
            )
        })
        .collect();
    (fields, *span as usize)
}

/// The interface naga reflects from `src` (a source of `kernel`'s shader), compared with the
/// Rust declaration; panics on the first difference.
fn check_kernel(kernel: &KernelInterface, src: &str) {
    let name = kernel.shader;
    let (module, info) = reflect(name, src);
    let (ep_index, _) = module
        .entry_points
        .iter()
        .enumerate()
        .find(|(_, ep)| ep.name == "main")
        .unwrap_or_else(|| panic!("{name}: no entry point main"));
    let uses = info.get_entry_point(ep_index);

    // Bindings the entry point uses (directly or through the functions it calls).
    let mut used: Vec<(u32, u32, String, Access)> = Vec::new();
    let mut params_ty = None;
    for (handle, var) in module.global_variables.iter() {
        let Some(rb) = &var.binding else { continue };
        if uses[handle].is_empty() {
            continue;
        }
        let access = match var.space {
            naga::AddressSpace::Uniform => {
                params_ty = Some(var.ty);
                Access::Uniform
            }
            naga::AddressSpace::Storage { access }
                if access.contains(naga::StorageAccess::STORE) =>
            {
                Access::ReadWrite
            }
            naga::AddressSpace::Storage { .. } => Access::Read,
            other => panic!("{name}: binding {} in address space {other:?}", rb.binding),
        };
        used.push((
            rb.group,
            rb.binding,
            var.name.clone().unwrap_or_default(),
            access,
        ));
    }
    used.sort_by_key(|u| (u.0, u.1));
    let declared: Vec<(u32, u32, String, Access)> = kernel
        .bindings
        .iter()
        .enumerate()
        .map(|(i, (n, a))| (0, i as u32, n.to_string(), *a))
        .collect();
    assert_eq!(
        used, declared,
        "{name}: (group, binding, name, access) used by the shader vs declared in params.rs"
    );

    // The Params struct: same members at the same offsets with the same scalars, same size.
    let params_ty = params_ty.unwrap_or_else(|| panic!("{name}: no uniform Params"));
    assert_eq!(
        module.types[params_ty].name.as_deref(),
        Some("Params"),
        "{name}"
    );
    let (wgsl_fields, wgsl_size) = wgsl_struct(&module, params_ty);
    let rust_fields: Vec<(String, usize, String)> = kernel
        .params_fields
        .iter()
        .map(|f| (f.name.to_string(), f.offset, f.ty.to_string()))
        .collect();
    assert_eq!(
        wgsl_fields, rust_fields,
        "{name}: Params members (name, offset, type) in WGSL vs Rust"
    );
    assert_eq!(wgsl_size, kernel.params_size, "{name}: size of Params");
}

#[test]
fn params_and_bindings_match_the_wgsl() {
    for kernel in KERNELS {
        check_kernel(kernel, embedded(kernel.shader));
    }
    // The declarations really are the structs' layouts (the macro takes them from the structs).
    use circmesh::detect::gpu::params::{DecodeParams, DenseParams, SelectParams};
    use std::mem::{offset_of, size_of};
    let dense = &circmesh::detect::gpu::params::DENSE;
    assert_eq!(dense.params_size, size_of::<DenseParams>());
    assert_eq!(dense.params_fields[4].offset, offset_of!(DenseParams, relu));
    let select = &circmesh::detect::gpu::params::SELECT;
    assert_eq!(select.params_fields[2].offset, offset_of!(SelectParams, lt));
    let decode = &circmesh::detect::gpu::params::DECODE;
    assert_eq!(decode.params_size, size_of::<DecodeParams>());
    assert_eq!(
        decode.params_fields[8].offset,
        offset_of!(DecodeParams, d_phi)
    );
}

/// Whether `check_kernel` rejects this pair of declaration and source.
fn rejected(kernel: &KernelInterface, src: &str) -> bool {
    std::panic::catch_unwind(|| check_kernel(kernel, src)).is_err()
}

/// What someone changing one side only would leave: each change fails the comparison.
#[test]
fn reflection_rejects_a_change_on_one_side() {
    use circmesh::detect::gpu::params::{ParamField, SELECT};
    let src = embedded("select");
    assert!(!rejected(&SELECT, src));

    // WGSL only: a field in the place of the padding (same size), a field more (size grows
    // to the next 16 bytes), a field of another type, one binding more.
    let renamed = src.replacen("    _p0: u32,", "    flags: u32,", 1);
    let added = src.replacen("    _p0: u32,", "    _p0: u32,\n    flags: u32,", 1);
    let retyped = src
        .replacen("    lt: f32,", "    lt: u32,", 1)
        .replace("l > prm.lt", "l > f32(prm.lt)");
    let extra_binding = src
        .replacen(
            "@compute",
            "@group(0) @binding(5) var<storage, read_write> seen: array<u32>;\n\n@compute",
            1,
        )
        .replacen(
            "let l = logits[gid];",
            "let l = logits[gid];\n    seen[gid] = 1u;",
            1,
        );
    for (what, changed) in [
        ("renamed field", &renamed),
        ("added field", &added),
        ("retyped field", &retyped),
        ("extra binding", &extra_binding),
    ] {
        assert_ne!(changed, src, "{what}: the edit did not apply");
        assert!(
            rejected(&SELECT, changed),
            "{what} in WGSL only was not caught"
        );
    }

    // Rust only: a field more, or a binding more.
    let mut fields = SELECT.params_fields.to_vec();
    fields.push(ParamField {
        name: "flags",
        offset: 16,
        ty: "u32",
    });
    let fields: &'static [ParamField] = Box::leak(fields.into_boxed_slice());
    let more_fields = KernelInterface {
        params_fields: fields,
        params_size: 32,
        ..SELECT
    };
    assert!(
        rejected(&more_fields, src),
        "added field in Rust only was not caught"
    );
    let mut bindings = SELECT.bindings.to_vec();
    bindings.push(("seen", Access::ReadWrite));
    let more_bindings = KernelInterface {
        bindings: Box::leak(bindings.into_boxed_slice()),
        ..SELECT
    };
    assert!(
        rejected(&more_bindings, src),
        "extra binding in Rust only was not caught"
    );
}

/// A shader directory whose `select.wgsl` never selects: the override is compiled instead of
/// the embedded kernel, and the other kernels stay embedded (the directory has only this file).
fn never_selecting_shader_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let own =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders/select.wgsl"))
            .unwrap();
    let never = own.replace("if (l > prm.lt) {", "if (l > prm.lt && false) {");
    assert_ne!(never, own, "select.wgsl's threshold test moved");
    std::fs::write(dir.path().join("select.wgsl"), never).unwrap();
    dir
}

#[test]
fn gpu_shader_dir_replaces_a_kernel() {
    use circmesh::detect::{DetectOptions, Detector, GpuDetector, GpuOptions};
    use circmesh::knn::{KnnIndex, PatchParams};
    use circmesh::model::Model;
    std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    let model = Model::load(crate::common::detect::data("random-model.onnx")).unwrap();
    let Ok(plain) = GpuDetector::new(model.clone(), GpuOptions::default()) else {
        assert_ne!(
            std::env::var("CIRCMESH_REQUIRE_GPU").as_deref(),
            Ok("1"),
            "CIRCMESH_REQUIRE_GPU=1 but no GPU adapter"
        );
        eprintln!("gpu_shader_dir_replaces_a_kernel: SKIPPED (no GPU adapter)");
        return;
    };
    let pts = circmesh::io::read_points(&crate::common::detect::repo("examples/kitten.ply"))
        .unwrap()
        .points;
    let index = KnnIndex::new(&pts, None, PatchParams::from_config(&model.config)).unwrap();
    let patches = index
        .patches(&(0..200u32).map(|i| i * 25).collect::<Vec<_>>())
        .unwrap();
    let opts = DetectOptions::new(0.3);
    assert!(!plain.detect(&patches, &opts).unwrap().selected.is_empty());

    let dir = never_selecting_shader_dir();
    let replaced = GpuDetector::new(
        model,
        GpuOptions {
            shader_dir: Some(dir.path().to_path_buf()),
            ..GpuOptions::default()
        },
    )
    .unwrap();
    assert!(replaced
        .detect(&patches, &opts)
        .unwrap()
        .selected
        .is_empty());
}

#[test]
fn cli_reads_circmesh_shader_dir() {
    if circmesh::detect::gpu::probe().is_none() {
        eprintln!("cli_reads_circmesh_shader_dir: SKIPPED (no GPU adapter)");
        return;
    }
    // A kernel that does not compile: only a CLI that passes the directory on fails.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("dense.wgsl"), "this is not WGSL").unwrap();
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("kitten.ply");
    let input = crate::common::detect::repo("examples/kitten.ply");
    let run = crate::common::cli::command()
        .args(["mesh", input.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--backend", "gpu", "-q"])
        .env("CIRCMESH_SHADER_DIR", dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "stderr: {err}");
    assert!(
        err.starts_with("circmesh: error: --backend gpu: GPU error: "),
        "{err}"
    );
    assert!(!out.exists());
}
