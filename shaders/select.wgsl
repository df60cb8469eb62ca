// Stage `select` (CPU twin: detect::cpu::select): compaction of the cells with logit > lt.
//
// One invocation per (patch, cell). Selected cells are appended with an atomic counter as
// key = patch * T + cell (chunk-local patch) plus the logit. The order of the list is arbitrary;
// the host sorts it by key, which is the CPU backend's (patch, cell) order. Entries past
// `cap` are counted but not written: the host then grows the list and runs this stage again.

struct Params {
    n: u32,      // patches * T
    cap: u32,    // capacity of keys/vals
    lt: f32,     // logit threshold ln(p / (1 - p))
    _p0: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> logits: array<f32>;
@group(0) @binding(2) var<storage, read_write> count: atomic<u32>;
@group(0) @binding(3) var<storage, read_write> keys: array<u32>;
@group(0) @binding(4) var<storage, read_write> vals: array<f32>;

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let gid = (wg.y * nwg.x + wg.x) * 64u + li;
    if (gid >= prm.n) {
        return;
    }
    let l = logits[gid];
    if (l > prm.lt) {
        let idx = atomicAdd(&count, 1u);
        if (idx < prm.cap) {
            keys[idx] = gid;
            vals[idx] = l;
        }
    }
}
