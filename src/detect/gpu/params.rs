//! The interface of every kernel in `shaders/`, typed once on the Rust side: its `Params`
//! uniform as a `#[repr(C)]` struct (same field names, order and offsets as the WGSL
//! `struct Params`) and its storage buffers as a struct of named references (same names and
//! order as the WGSL `@binding(n)` variables). Binding 0 is always the `Params` uniform.
//!
//! Each [`kernel!`] invocation also emits a [`KernelInterface`] describing that layout;
//! `buffers.rs` builds the pipeline's bind group layout from it, and the integration test
//! `gpu_shaders::params_and_bindings_match_the_wgsl` compares it with what naga reflects from
//! the shader, so a field or binding added on one side only fails the test.

use bytemuck::{Pod, Zeroable};

/// How a kernel accesses one of its bindings (all in group 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// `var<uniform>`: the kernel's `Params`.
    Uniform,
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>` (written, or atomics).
    ReadWrite,
}

/// One field of a `Params` struct as the Rust side lays it out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamField {
    pub name: &'static str,
    /// `std::mem::offset_of!` in the struct.
    pub offset: usize,
    /// The Rust type, `"u32"` or `"f32"` (WGSL's scalar of the same name).
    pub ty: &'static str,
}

/// The Rust side's declaration of one kernel's bindings and `Params` layout.
#[derive(Debug)]
pub struct KernelInterface {
    /// File stem in `shaders/`.
    pub shader: &'static str,
    /// `size_of` the `Params` struct (a multiple of 16, as the uniform layout rounds it).
    pub params_size: usize,
    /// Every `Params` field, in declaration order.
    pub params_fields: &'static [ParamField],
    /// Binding `i` of group 0 is `bindings[i]`: `(WGSL variable name, access)`.
    pub bindings: &'static [(&'static str, Access)],
}

/// A `Params` struct: plain data written into its slot's uniform buffer as it is.
pub trait KernelParams: Pod {
    /// The kernel these parameters belong to.
    const KERNEL: &'static KernelInterface;
}

/// The storage buffers of one dispatch, in binding order (bindings 1..; 0 is `Params`).
pub trait KernelBuffers<'a> {
    /// The `Params` struct of the same kernel, so that a dispatch cannot pair the buffers of
    /// one kernel with the parameters of another.
    type Params: KernelParams;
    fn in_binding_order(&self) -> Vec<&'a wgpu::Buffer>;
}

/// Declares one kernel: its `Params` struct (fields are `u32` or `f32`; WGSL pads a uniform
/// struct to 16 bytes, so the padding fields are spelled out on both sides), its buffers
/// struct, and the [`KernelInterface`] constant named `$iface`.
macro_rules! kernel {
    (
        $(#[$doc:meta])*
        $iface:ident: shader $shader:literal,
        params $params:ident { $($(#[$fdoc:meta])* $field:ident: $fty:ty,)+ }
        buffers $buffers:ident { $($(#[$bdoc:meta])* $buf:ident: $access:ident,)+ }
    ) => {
        $(#[$doc])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
        pub struct $params {
            $($(#[$fdoc])* pub $field: $fty,)+
        }

        #[doc = concat!("The storage buffers of `shaders/", $shader, ".wgsl`, in binding order.")]
        pub struct $buffers<'a> {
            $($(#[$bdoc])* pub $buf: &'a wgpu::Buffer,)+
        }

        #[doc = concat!("What the Rust side declares for `shaders/", $shader, ".wgsl`.")]
        pub const $iface: KernelInterface = KernelInterface {
            shader: $shader,
            params_size: std::mem::size_of::<$params>(),
            params_fields: &[$(ParamField {
                name: stringify!($field),
                offset: std::mem::offset_of!($params, $field),
                ty: stringify!($fty),
            },)+],
            bindings: &[("prm", Access::Uniform), $((stringify!($buf), Access::$access),)+],
        };

        impl KernelParams for $params {
            const KERNEL: &'static KernelInterface = &$iface;
        }

        impl<'a> KernelBuffers<'a> for $buffers<'a> {
            type Params = $params;
            fn in_binding_order(&self) -> Vec<&'a wgpu::Buffer> {
                vec![$(self.$buf,)+]
            }
        }
    };
}

kernel! {
    /// `shaders/encode.wgsl`: positional encoding, one invocation per (row, coordinate).
    ENCODE: shader "encode",
    params EncodeParams {
        /// Patch rows in the chunk (patches × K).
        rows: u32,
        /// Frequency levels L.
        levels: u32,
        /// Row stride of `pe`: 3 + 6 L.
        width: u32,
        _p0: u32,
    }
    buffers EncodeBuffers {
        /// Patch rows, `[rows, 3]`.
        x: Read,
        /// Encoded rows, `[rows, width]`.
        pe: ReadWrite,
    }
}

kernel! {
    /// `shaders/dense.wgsl`: `y = act(x @ W + b)`, the MLP layers and (without ReLU) the cell
    /// logits.
    DENSE: shader "dense",
    params DenseParams {
        /// Rows of `x` and `y`.
        rows: u32,
        /// Inputs per row (row stride of `x`).
        n_in: u32,
        /// Outputs per row (row stride of `y`).
        n_out: u32,
        /// Columns of `W` and `b` padded to a multiple of 16 (row stride of `W`).
        n_pad: u32,
        /// 1: ReLU after the layer; 0: none (cell logits).
        relu: u32,
        _p0: u32,
        _p1: u32,
        _p2: u32,
    }
    buffers DenseBuffers {
        x: Read,
        /// Weights `[n_in, n_pad]`.
        w: Read,
        /// Bias `[n_pad]`.
        b: Read,
        y: ReadWrite,
    }
}

kernel! {
    /// `shaders/star_conv.wgsl`: the fused dynamic star convolution.
    STAR_CONV: shader "star_conv",
    params StarConvParams {
        /// Patches in the chunk.
        np: u32,
        /// Neighbours per patch K.
        k: u32,
        /// Point feature width C.
        c: u32,
        /// C × beta (row stride of `s`).
        cb: u32,
        /// Columns of `W_s` padded to a multiple of 16.
        cb_pad: u32,
        beta: u32,
        _p0: u32,
        _p1: u32,
    }
    buffers StarConvBuffers {
        /// Last point-layer features `[np × K, C]`.
        h: Read,
        w: Read,
        b: Read,
        /// Star features `[np, cb]`.
        s: ReadWrite,
    }
}

kernel! {
    /// `shaders/select.wgsl`: compaction of the cells whose logit exceeds the threshold.
    SELECT: shader "select",
    params SelectParams {
        /// Cells in the chunk (patches × T).
        n: u32,
        /// Capacity of `keys` and `vals`.
        cap: u32,
        /// Logit threshold ln(p / (1 − p)).
        lt: f32,
        _p0: u32,
    }
    buffers SelectBuffers {
        logits: Read,
        /// Atomic count of the selected cells (also those past `cap`).
        count: ReadWrite,
        /// `patch × T + cell` per selected entry, in arbitrary order.
        keys: ReadWrite,
        vals: ReadWrite,
    }
}

kernel! {
    /// `shaders/offsets.wgsl`: the S offset triples of the selected cells only.
    OFFSETS: shader "offsets",
    params OffsetsParams {
        /// Selected entries.
        count: u32,
        /// Global width G.
        g: u32,
        /// S × 3.
        s3: u32,
        /// Cells T.
        t: u32,
        /// ⌈S3 / 4⌉, 1..=4: vec4 columns of the transposed offset weights.
        s4: u32,
        _p0: u32,
        _p1: u32,
        _p2: u32,
    }
    buffers OffsetsBuffers {
        /// Global features `[np, G]`.
        z: Read,
        keys: Read,
        /// Offset weights as `[T][G][s4]` vec4.
        w: Read,
        b: Read,
        /// `[count, S3]`.
        off: ReadWrite,
    }
}

kernel! {
    /// `shaders/decode.wgsl`: circumcentre → triangle in f32 (empty circumsphere nearest the
    /// centre), flagging near ties for the host.
    DECODE: shader "decode",
    params DecodeParams {
        /// Selected entries.
        count: u32,
        /// Offset slots per entry S.
        s: u32,
        /// Neighbours per patch K.
        k: u32,
        /// Cells T.
        t: u32,
        /// Largest `|cc - c| / r` accepted (`decode.centre_tol`).
        centre_tol: f32,
        /// Margin (relative) below which the host redoes a decision in f64.
        margin: f32,
        d_rho: f32,
        d_theta: f32,
        d_phi: f32,
        /// Candidate rows ranked by the sphere fit (`decode.candidates`, at most 8).
        candidates: u32,
        /// `decode.empty_margin`.
        empty_margin: f32,
        _p0: u32,
    }
    buffers DecodeBuffers {
        rows: Read,
        keys: Read,
        off: Read,
        anchors: Read,
        /// `(u | v << 16, status)` per (entry, slot).
        out: ReadWrite,
    }
}

/// Every kernel, one per file in `shaders/` (the cell logits run [`DENSE`]).
pub const KERNELS: [&KernelInterface; 6] =
    [&ENCODE, &DENSE, &STAR_CONV, &SELECT, &OFFSETS, &DECODE];

/// Bytes of the largest `Params`: every slot's uniform buffer has this size, so that any
/// kernel can use any slot.
pub const MAX_PARAMS_SIZE: usize = {
    let mut max = 0;
    let mut i = 0;
    while i < KERNELS.len() {
        if KERNELS[i].params_size > max {
            max = KERNELS[i].params_size;
        }
        i += 1;
    }
    max
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_are_whole_uniform_blocks() {
        // A uniform struct's size rounds up to 16 in WGSL; a shorter Rust struct would leave
        // the kernel reading past what the host wrote.
        for k in KERNELS {
            assert_eq!(
                k.params_size % 16,
                0,
                "{}: {} bytes",
                k.shader,
                k.params_size
            );
            let last = k.params_fields.last().map_or(0, |f| f.offset + 4);
            assert_eq!(
                last, k.params_size,
                "{}: trailing padding not spelled out",
                k.shader
            );
        }
        assert_eq!(MAX_PARAMS_SIZE, std::mem::size_of::<DecodeParams>());
    }

    #[test]
    fn binding_zero_is_the_params_uniform_and_the_rest_are_storage() {
        for k in KERNELS {
            assert_eq!(k.bindings[0], ("prm", Access::Uniform), "{}", k.shader);
            assert!(
                k.bindings[1..].iter().all(|b| b.1 != Access::Uniform),
                "{}",
                k.shader
            );
        }
    }
}
