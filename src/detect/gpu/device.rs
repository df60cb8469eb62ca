//! The wgpu device of the GPU detector: adapter choice (hardware first, software such as
//! lavapipe last), the limits it is asked for, [`probe`] (which adapter a run would use,
//! without creating a device), and [`GpuContext`], a device whose errors are captured instead
//! of panicking (validation errors, allocation failures and device loss are recorded by
//! callbacks and returned by [`GpuContext::check`]), with the buffer, read-back and grid
//! helpers every stage uses.

use std::sync::{Arc, Mutex};

use wgpu::util::DeviceExt;

/// Invocations per workgroup of every kernel in `shaders/` (`@workgroup_size(64)`).
pub const WORKGROUP: u32 = 64;

/// Errors of the GPU backend.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found (wgpu found no Vulkan/Metal/DX12 device; on Linux, install a Vulkan driver such as mesa-vulkan-drivers for lavapipe)")]
    NoAdapter,
    #[error("this build of circmesh has no wgpu backend for this platform")]
    NoBackend,
    #[error("GPU adapter {0} cannot run compute shaders")]
    NoCompute(String),
    #[error("GPU device request failed: {0}")]
    RequestDevice(String),
    #[error("GPU error: {0}")]
    Device(String),
    #[error("GPU device lost: {0}")]
    Lost(String),
    #[error("GPU out of memory: {0}")]
    OutOfMemory(String),
    #[error("GPU buffer mapping failed: {0}")]
    Map(String),
    #[error("model not supported by the GPU backend: {0}")]
    Unsupported(String),
}

impl GpuError {
    /// A fault of the device rather than of the request: the device was lost or an allocation
    /// failed. The run can go on on another backend (`detect::fallback`); validation errors,
    /// unsupported models and missing adapters are not device faults.
    pub fn is_device_fault(&self) -> bool {
        matches!(self, GpuError::Lost(_) | GpuError::OutOfMemory(_))
    }
}

/// What kind of adapter the backend would run on.
#[derive(Debug, Clone, PartialEq)]
pub struct AdapterSummary {
    pub name: String,
    pub backend: String,
    pub driver: String,
    pub device_type: wgpu::DeviceType,
}

impl AdapterSummary {
    fn from_info(i: &wgpu::AdapterInfo) -> Self {
        AdapterSummary {
            name: i.name.clone(),
            backend: format!("{:?}", i.backend),
            driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
            device_type: i.device_type,
        }
    }

    /// A real (hardware) GPU: discrete or integrated. `--backend auto` uses the GPU backend
    /// only then; a software rasteriser (lavapipe, WARP, SwiftShader) reports `Cpu`.
    pub fn is_hardware(&self) -> bool {
        matches!(
            self.device_type,
            wgpu::DeviceType::DiscreteGpu | wgpu::DeviceType::IntegratedGpu
        )
    }
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({:?}, {}, {})",
            self.name, self.device_type, self.backend, self.driver
        )
    }
}

fn instance() -> Result<wgpu::Instance, GpuError> {
    if wgpu::Instance::enabled_backend_features().is_empty() {
        return Err(GpuError::NoBackend);
    }
    let desc = wgpu::InstanceDescriptor {
        backends: wgpu::Backends::all(),
        flags: wgpu::InstanceFlags::empty(),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    };
    // wgpu-hal may panic on broken drivers while enumerating; contain that.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| wgpu::Instance::new(desc)))
        .map_err(|_| GpuError::NoBackend)
}

/// Rank of an adapter type: hardware first, software last.
fn type_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn best_adapter(inst: &wgpu::Instance) -> Option<wgpu::Adapter> {
    let adapters = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()))
    }))
    .ok()?;
    adapters
        .into_iter()
        .filter(|a| {
            a.get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        })
        .min_by_key(|a| type_rank(a.get_info().device_type))
}

/// The adapter the GPU backend would use, if any (cheap: no device is created). The CLI's
/// `--backend auto` picks the GPU backend when this is `Some(a)` with `a.is_hardware()`.
pub fn probe() -> Option<AdapterSummary> {
    let inst = instance().ok()?;
    best_adapter(&inst).map(|a| AdapterSummary::from_info(&a.get_info()))
}

/// A device with its queue, limits and error capture.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterSummary,
    pub limits: wgpu::Limits,
    /// Timestamp queries available (and requested).
    pub timestamps: bool,
    /// Uncaptured errors since the last [`GpuContext::check`]: (out of memory, message).
    errors: Arc<Mutex<Vec<(bool, String)>>>,
    /// Why the device was lost (the first reason), once it was.
    lost: Arc<Mutex<Option<String>>>,
}

impl GpuContext {
    /// Creates a device on the best adapter (hardware first, software such as lavapipe last).
    pub fn new(want_timestamps: bool) -> Result<GpuContext, GpuError> {
        let inst = instance()?;
        let adapter = best_adapter(&inst).ok_or(GpuError::NoAdapter)?;
        let info = adapter.get_info();
        let summary = AdapterSummary::from_info(&info);
        let alimits = adapter.limits();
        let timestamps =
            want_timestamps && adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let features = if timestamps {
            wgpu::Features::TIMESTAMP_QUERY
        } else {
            wgpu::Features::empty()
        };
        // Ask for what the adapter has: large storage bindings and buffers matter here.
        let limits = wgpu::Limits {
            max_storage_buffer_binding_size: alimits.max_storage_buffer_binding_size,
            max_buffer_size: alimits.max_buffer_size,
            max_storage_buffers_per_shader_stage: alimits.max_storage_buffers_per_shader_stage,
            max_compute_workgroups_per_dimension: alimits.max_compute_workgroups_per_dimension,
            ..wgpu::Limits::downlevel_defaults()
        };
        if limits.max_storage_buffers_per_shader_stage < 5 {
            return Err(GpuError::NoCompute(summary.to_string()));
        }
        let desc = wgpu::DeviceDescriptor {
            label: Some("circmesh"),
            required_features: features,
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&desc))
            .map_err(|e| GpuError::RequestDevice(e.to_string()))?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let e2 = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = e2.lock() {
                if v.len() < 8 {
                    let oom = matches!(e, wgpu::Error::OutOfMemory { .. });
                    v.push((oom, e.to_string()));
                }
            }
        }));
        let lost = Arc::new(Mutex::new(None));
        let l2 = lost.clone();
        device.set_device_lost_callback(move |reason, msg| {
            if let Ok(mut l) = l2.lock() {
                l.get_or_insert_with(|| format!("{reason:?}: {msg}"));
            }
        });
        Ok(GpuContext {
            device,
            queue,
            adapter: summary,
            limits,
            timestamps,
            errors,
            lost,
        })
    }

    /// The error recorded since the last call: device lost first (it stays lost), then an
    /// out-of-memory error (the validation errors that follow a failed allocation are its
    /// consequences), then the first validation or internal error.
    pub fn check(&self) -> Result<(), GpuError> {
        if let Some(l) = self.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(GpuError::Lost(l));
        }
        let mut errs = self
            .errors
            .lock()
            .map_err(|_| GpuError::Device("poisoned".into()))?;
        let oom = errs.iter().find(|e| e.0).map(|e| e.1.clone());
        let first = errs.first().map(|e| e.1.clone());
        errs.clear();
        match (oom, first) {
            (Some(e), _) => Err(GpuError::OutOfMemory(e)),
            (None, Some(e)) => Err(GpuError::Device(e)),
            (None, None) => Ok(()),
        }
    }

    /// Loses the device on purpose (the fault-injection hook
    /// [`GpuOptions::fault_after_chunks`](super::GpuOptions::fault_after_chunks)): records
    /// `why` as the loss reason and destroys the device, so that every later operation fails
    /// as after a real loss.
    pub fn lose_device(&self, why: &str) {
        if let Ok(mut l) = self.lost.lock() {
            l.get_or_insert_with(|| why.to_string());
        }
        self.device.destroy();
    }

    /// Largest bytes one storage binding may hold on this device.
    pub fn max_binding(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// A storage buffer (also copy source/destination) of `bytes` bytes (at least 16).
    pub fn storage(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(16).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// A read-only storage buffer initialised with `data`.
    pub fn storage_init(&self, label: &str, data: &[u8]) -> wgpu::Buffer {
        let mut v;
        let bytes = if data.len() < 16 {
            v = data.to_vec();
            v.resize(16, 0);
            &v[..]
        } else {
            data
        };
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            })
    }

    /// A uniform buffer of `bytes` bytes, written with `queue.write_buffer`.
    pub fn uniform(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.next_multiple_of(16),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// A host-readable staging buffer.
    pub fn staging(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(16).next_multiple_of(8),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Waits for all submitted work; then reports any recorded error.
    pub fn wait(&self) -> Result<(), GpuError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Device(e.to_string()))?;
        self.check()
    }

    /// Maps `bytes` bytes of a staging buffer (after the copies into it were submitted), hands
    /// them to `f`, unmaps.
    pub fn read<R>(
        &self,
        buf: &wgpu::Buffer,
        bytes: u64,
        f: impl FnOnce(&[u8]) -> R,
    ) -> Result<R, GpuError> {
        if bytes == 0 {
            return Ok(f(&[]));
        }
        let size = bytes.next_multiple_of(8).min(buf.size());
        let (tx, rx) = std::sync::mpsc::channel();
        buf.map_async(wgpu::MapMode::Read, 0..size, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(GpuError::Map(e.to_string())),
            Err(_) => return Err(GpuError::Map("mapping did not complete".into())),
        }
        let out = {
            let view = buf
                .get_mapped_range(0..size)
                .map_err(|e| GpuError::Map(e.to_string()))?;
            f(&view[..bytes as usize])
        };
        buf.unmap();
        Ok(out)
    }

    /// Workgroup grid for `threads` invocations of [`WORKGROUP`]: 1D up to the per-dimension
    /// limit, 2D past it (kernels linearise `wg.y * num_workgroups.x + wg.x`). `max_per_dim`
    /// lowers the adapter's limit (0: the adapter's own), so tests can reach the 2D path.
    pub fn grid(&self, threads: u64, max_per_dim: u32) -> (u32, u32) {
        let groups = threads.div_ceil(WORKGROUP as u64).max(1);
        let limit = match max_per_dim {
            0 => u32::MAX,
            l => l,
        };
        let max = self
            .limits
            .max_compute_workgroups_per_dimension
            .min(limit)
            .max(1) as u64;
        if groups <= max {
            (groups as u32, 1)
        } else {
            let y = groups.div_ceil(max);
            let x = groups.div_ceil(y);
            (x as u32, y as u32)
        }
    }
}

/// Read-back bytes as plain values (`T` is `u32`, `f32` or `u64`; the bytes need not be
/// aligned for `T`).
pub fn pod_vec<T: bytemuck::Pod>(bytes: &[u8]) -> Vec<T> {
    bytes
        .chunks_exact(std::mem::size_of::<T>())
        .map(bytemuck::pod_read_unaligned)
        .collect()
}
