// Deterministic dot products for the GPU BiCGStab (the reductions of linalg::bicgstab's
// dot): dot_blocks multiplies a and b entrywise and sums each block of 256 products by
// a fixed binary tree in workgroup memory (pairs (l, l + s) for s = 128, 64, ..., 1),
// writing one partial per block; sum_blocks sums blocks of those partials the same way,
// until one value is left (krylov.rs). No atomics and a tree fixed by n alone: the same
// n gives the same bits on every run, and on every device that rounds f64 adds and
// products as IEEE 754 does (the products are stored before any add, so no fused
// multiply-add can form). The order is not the CPU's (four accumulators per chunk of
// 4096): the two agree to round-off, gamma(n) sum |a_i b_i|.
@group(0) @binding(0) var<storage, read> a: array<f64>;
@group(0) @binding(1) var<storage, read_write> partials: array<f64>;
@group(0) @binding(2) var<storage, read> b: array<f64>;

var<workgroup> tile: array<f64, 256>;

// Sum t over the workgroup by the fixed tree and write the total to partials[w].
fn block_sum(t: f64, l: u32, w: u32) {
    tile[l] = t;
    for (var s = 128u; s > 0u; s = s >> 1u) {
        workgroupBarrier();
        if l < s {
            tile[l] = tile[l] + tile[l + s];
        }
    }
    if l == 0u {
        partials[w] = tile[0];
    }
}

@compute @workgroup_size(256)
fn dot_blocks(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    var t = 0.0lf;
    if gid.x < arrayLength(&a) {
        t = a[gid.x] * b[gid.x];
    }
    block_sum(t, lid.x, wid.x);
}

@compute @workgroup_size(256)
fn sum_blocks(
    @builtin(global_invocation_id) gid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
) {
    var t = 0.0lf;
    if gid.x < arrayLength(&a) {
        t = a[gid.x];
    }
    block_sum(t, lid.x, wid.x);
}
