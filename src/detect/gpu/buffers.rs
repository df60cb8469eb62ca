//! What the GPU detector keeps on the device between calls: the compiled kernels (one compute
//! pipeline each, with the bind group layout their [`KernelInterface`] declares), the model's
//! weights uploaded once in the layouts the kernels read, and the per-chunk working buffers
//! (sized once from the chunk size; only the selection list grows).

use std::borrow::Cow;
use std::num::NonZeroU64;
use std::path::Path;

use super::device::{GpuContext, GpuError};
use super::params::{Access, KernelInterface, KERNELS, MAX_PARAMS_SIZE};
use super::passes::PassSlots;
use super::{GpuOptions, HARDWARE_CHUNK, SOFTWARE_CHUNK};
use crate::model::{Dense, Model};

/// Helpers prepended to the kernels that need them (WGSL has no include).
pub const TRIG_WGSL: &str = include_str!("../../../shaders/lib/trig.wgsl");

/// The WGSL sources as compiled, one per kernel (`shaders/<name>.wgsl`, with
/// `shaders/lib/trig.wgsl` in front of encode and decode). The `cell_logits` stage is the
/// `dense` kernel without ReLU, so it has no file of its own.
pub const SHADERS: &[(&str, &str)] = &[
    (
        "encode",
        concat!(
            include_str!("../../../shaders/lib/trig.wgsl"),
            include_str!("../../../shaders/encode.wgsl")
        ),
    ),
    ("dense", include_str!("../../../shaders/dense.wgsl")),
    ("star_conv", include_str!("../../../shaders/star_conv.wgsl")),
    ("select", include_str!("../../../shaders/select.wgsl")),
    ("offsets", include_str!("../../../shaders/offsets.wgsl")),
    (
        "decode",
        concat!(
            include_str!("../../../shaders/lib/trig.wgsl"),
            include_str!("../../../shaders/decode.wgsl")
        ),
    ),
];

/// The source compiled for kernel `name`: `dir/<name>.wgsl` when a shader directory is given
/// and has that file (kernel development without rebuilding; the helpers are still prepended
/// where the embedded source has them), else the embedded source.
fn shader_source(name: &str, dir: Option<&Path>) -> Result<Cow<'static, str>, GpuError> {
    let embedded = SHADERS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| *s)
        .ok_or_else(|| GpuError::Device(format!("no shader {name}")))?;
    let own = dir.and_then(|d| std::fs::read_to_string(d.join(format!("{name}.wgsl"))).ok());
    Ok(match own {
        Some(own) if embedded.starts_with(TRIG_WGSL) => Cow::Owned(format!("{TRIG_WGSL}{own}")),
        Some(own) => Cow::Owned(own),
        None => Cow::Borrowed(embedded),
    })
}

/// One compiled kernel.
pub(super) struct Kernel {
    pub interface: &'static KernelInterface,
    pub pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl Kernel {
    /// Compiles `interface`'s shader (entry point `main`) against the bind group layout the
    /// interface declares, rather than one inferred from the shader: a shader that drifts from
    /// the Rust declaration then fails here, at device creation, not at the first dispatch.
    fn compile(
        ctx: &GpuContext,
        interface: &'static KernelInterface,
        shader_dir: Option<&Path>,
    ) -> Result<Kernel, GpuError> {
        let name = interface.shader;
        let entries: Vec<wgpu::BindGroupLayoutEntry> = interface
            .bindings
            .iter()
            .enumerate()
            .map(|(i, &(_, access))| wgpu::BindGroupLayoutEntry {
                binding: i as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match access {
                        Access::Uniform => wgpu::BufferBindingType::Uniform,
                        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                    },
                    has_dynamic_offset: false,
                    // wgpu checks the shader's Params struct against this size.
                    min_binding_size: match access {
                        Access::Uniform => NonZeroU64::new(interface.params_size as u64),
                        _ => None,
                    },
                },
                count: None,
            })
            .collect();
        let layout = ctx
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(name),
                entries: &entries,
            });
        let pipeline_layout = ctx
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(name),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        let module = ctx
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(name),
                source: wgpu::ShaderSource::Wgsl(shader_source(name, shader_dir)?),
            });
        let pipeline = ctx
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(name),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
        ctx.check()?;
        Ok(Kernel {
            interface,
            pipeline,
            layout,
        })
    }

    /// A bind group over `buffers` at bindings 0.. (the order of the interface).
    pub fn bind(&self, ctx: &GpuContext, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        debug_assert_eq!(buffers.len(), self.interface.bindings.len());
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: b.as_entire_binding(),
            })
            .collect();
        ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.interface.shader),
            layout: &self.layout,
            entries: &entries,
        })
    }
}

/// Every kernel of [`KERNELS`], compiled.
pub(super) struct Kernels(Vec<Kernel>);

impl Kernels {
    pub fn compile(ctx: &GpuContext, shader_dir: Option<&Path>) -> Result<Kernels, GpuError> {
        KERNELS
            .iter()
            .map(|k| Kernel::compile(ctx, k, shader_dir))
            .collect::<Result<_, _>>()
            .map(Kernels)
    }

    pub fn get(&self, interface: &KernelInterface) -> &Kernel {
        self.0
            .iter()
            // By name: constants have no fixed address to compare.
            .find(|k| k.interface.shader == interface.shader)
            .expect("every kernel interface is in KERNELS")
    }
}

/// One dense layer on the device, columns zero-padded for the kernels' 16-column blocks.
pub(super) struct DenseWeights {
    pub w: wgpu::Buffer,
    pub b: wgpu::Buffer,
    pub n_in: usize,
    pub n_out: usize,
    pub n_pad: usize,
}

impl DenseWeights {
    fn upload(ctx: &GpuContext, d: &Dense, label: &str) -> DenseWeights {
        let n_pad = d.n_out.next_multiple_of(16);
        let mut w = vec![0f32; d.n_in * n_pad];
        for i in 0..d.n_in {
            w[i * n_pad..i * n_pad + d.n_out].copy_from_slice(&d.w[i * d.n_out..(i + 1) * d.n_out]);
        }
        let mut b = vec![0f32; n_pad];
        b[..d.n_out].copy_from_slice(&d.b);
        DenseWeights {
            w: ctx.storage_init(label, bytemuck::cast_slice(&w)),
            b: ctx.storage_init(label, bytemuck::cast_slice(&b)),
            n_in: d.n_in,
            n_out: d.n_out,
            n_pad,
        }
    }
}

/// The model's weights on the device, uploaded once per detector.
pub(super) struct Weights {
    pub point: Vec<DenseWeights>,
    pub star: DenseWeights,
    pub global: Vec<DenseWeights>,
    pub logit: DenseWeights,
    /// `head.offset.w` transposed per cell as `[T][G][S4]` vec4 (zero-padded columns), so the
    /// offsets kernel reads one cell's weights contiguously.
    pub offset_w: wgpu::Buffer,
    pub offset_b: wgpu::Buffer,
    /// Anchor cell centres `[T][3]` (rho, theta, phi).
    pub anchors: wgpu::Buffer,
}

impl Weights {
    pub fn upload(ctx: &GpuContext, model: &Model) -> Weights {
        let cfg = &model.config;
        let w = &model.weights;
        let (t_cells, s3, g) = (cfg.n_cells(), cfg.s * 3, w.offset.n_in);
        let s4 = s3.div_ceil(4);
        let mut offset_w = vec![0f32; t_cells * g * s4 * 4];
        for t in 0..t_cells {
            for i in 0..g {
                for col in 0..s3 {
                    offset_w[(t * g + i) * s4 * 4 + col] = w.offset.at(i, t * s3 + col);
                }
            }
        }
        let anchors: Vec<f32> = (0..t_cells)
            .flat_map(|t| model.anchors.centre(t).map(|v| v as f32))
            .collect();
        let dense = |layers: &[Dense], label| {
            layers
                .iter()
                .map(|d| DenseWeights::upload(ctx, d, label))
                .collect()
        };
        Weights {
            point: dense(&w.point, "point"),
            star: DenseWeights::upload(ctx, &w.star, "star"),
            global: dense(&w.global, "global"),
            logit: DenseWeights::upload(ctx, &w.logit, "logit"),
            offset_w: ctx.storage_init("offset.w", bytemuck::cast_slice(&offset_w)),
            offset_b: ctx.storage_init("offset.b", bytemuck::cast_slice(&w.offset.b)),
            anchors: ctx.storage_init("anchors", bytemuck::cast_slice(&anchors)),
        }
    }
}

/// Widest point and global layers: the ping-pong buffers of each MLP hold any of its layers.
fn mlp_widths(model: &Model) -> (usize, usize) {
    let widest = |l: &[Dense]| l.iter().map(|d| d.n_out).max().unwrap_or(1);
    (widest(&model.weights.point), widest(&model.weights.global))
}

/// Patches per chunk: the requested size (0: automatic by adapter kind), capped so that every
/// buffer bound whole fits one storage binding of this device.
pub(super) fn chunk_patches(ctx: &GpuContext, model: &Model, opts: &GpuOptions) -> usize {
    let cfg = &model.config;
    let (k, t_cells, s) = (cfg.k, cfg.n_cells(), cfg.s);
    let (h_w, z_w) = mlp_widths(model);
    let floats_per_patch = [
        k * cfg.pe_width(),
        k * h_w,
        k * 3,
        model.weights.star.n_out,
        z_w,
        t_cells,
        t_cells * s * 3,
        t_cells * s * 2,
    ]
    .into_iter()
    .max()
    .unwrap_or(1) as u64;
    let by_limit = (ctx.max_binding() / (floats_per_patch * 4)).max(1) as usize;
    let want = match opts.chunk_patches {
        0 if ctx.adapter.is_hardware() => HARDWARE_CHUNK,
        0 => SOFTWARE_CHUNK,
        n => n,
    };
    want.clamp(1, by_limit)
}

/// The list the select kernel appends to, and what is computed per selected entry.
pub(super) struct Selection {
    /// Capacity in entries.
    pub cap: usize,
    pub keys: wgpu::Buffer,
    pub vals: wgpu::Buffer,
    pub offs: wgpu::Buffer,
    pub tris: wgpu::Buffer,
}

impl Selection {
    fn new(ctx: &GpuContext, cap: usize, s: usize) -> Selection {
        Selection {
            cap,
            keys: ctx.storage("keys", cap as u64 * 4),
            vals: ctx.storage("vals", cap as u64 * 4),
            offs: ctx.storage("offs", (cap * s * 3) as u64 * 4),
            tris: ctx.storage("tris", (cap * s * 2) as u64 * 4),
        }
    }
}

/// Timestamp queries: a (begin, end) pair per pass slot, resolved and copied to staging.
pub(super) struct Timestamps {
    pub set: wgpu::QuerySet,
    pub resolve: wgpu::Buffer,
    pub staging: wgpu::Buffer,
}

/// The working buffers of one chunk.
pub(super) struct ChunkBuffers {
    /// Patch rows `[np × K, 3]` (the chunk's input).
    pub rows: wgpu::Buffer,
    pub pe: wgpu::Buffer,
    /// Ping-pong outputs of the point MLP.
    pub ha: wgpu::Buffer,
    pub hb: wgpu::Buffer,
    /// Star convolution output.
    pub s: wgpu::Buffer,
    /// Ping-pong outputs of the global MLP.
    pub za: wgpu::Buffer,
    pub zb: wgpu::Buffer,
    pub logits: wgpu::Buffer,
    /// The select kernel's atomic counter.
    pub count: wgpu::Buffer,
    pub selection: Selection,
    /// One `Params` uniform per pass slot: a chunk writes each once before its submission.
    pub params: Vec<wgpu::Buffer>,
    pub count_staging: wgpu::Buffer,
    /// Read-back of the selection (grows to the largest selection seen).
    pub readback: wgpu::Buffer,
    pub timestamps: Option<Timestamps>,
}

impl ChunkBuffers {
    pub fn new(ctx: &GpuContext, model: &Model, chunk: usize, slots: &PassSlots) -> ChunkBuffers {
        let cfg = &model.config;
        let (n, k, t_cells) = (chunk as u64, cfg.k as u64, cfg.n_cells() as u64);
        let (h_w, z_w) = mlp_widths(model);
        let floats = |per_patch: u64| n * per_patch * 4;
        let timestamps = ctx.timestamps.then(|| {
            let pairs = 2 * slots.count() as u64;
            Timestamps {
                set: ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("stage times"),
                    ty: wgpu::QueryType::Timestamp,
                    count: pairs as u32,
                }),
                resolve: ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("ts resolve"),
                    size: pairs * 8,
                    usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                }),
                staging: ctx.staging("ts staging", pairs * 8),
            }
        });
        ChunkBuffers {
            rows: ctx.storage("rows", floats(k * 3)),
            pe: ctx.storage("pe", floats(k * cfg.pe_width() as u64)),
            ha: ctx.storage("ha", floats(k * h_w as u64)),
            hb: ctx.storage("hb", floats(k * h_w as u64)),
            s: ctx.storage("s", floats(model.weights.star.n_out as u64)),
            za: ctx.storage("za", floats(z_w as u64)),
            zb: ctx.storage("zb", floats(z_w as u64)),
            logits: ctx.storage("logits", floats(t_cells)),
            count: ctx.storage("count", 16),
            // 16 per patch is more than trained models select at their threshold; a larger
            // selection grows the list once (`grow_selection`).
            selection: Selection::new(ctx, (chunk * 16).max(256), cfg.s),
            params: (0..slots.count())
                .map(|_| ctx.uniform("params", MAX_PARAMS_SIZE as u64))
                .collect(),
            count_staging: ctx.staging("count staging", 16),
            readback: ctx.staging("readback", 1 << 16),
            timestamps,
        }
    }

    /// Replaces the selection list by one holding `need` entries (rounded up to a power of
    /// two, but never past `max`, a whole chunk's cells: that bound is what the chunk size
    /// was fitted to).
    pub fn grow_selection(&mut self, ctx: &GpuContext, need: usize, max: usize, s: usize) {
        let cap = need.next_power_of_two().min(max).max(need);
        self.selection = Selection::new(ctx, cap, s);
    }

    /// Makes the read-back buffer hold at least `bytes`.
    pub fn ensure_readback(&mut self, ctx: &GpuContext, bytes: u64) {
        if self.readback.size() < bytes {
            self.readback = ctx.staging("readback", bytes.next_power_of_two());
        }
    }
}
