// list_fill: the pairs of row i into slots row[i] .. row[i + 1] (row: the scanned counts
// of list_count), in the layout of common.wgsl (see lists.wgsl).
@group(0) @binding(7) var<storage, read> row: array<u32>;
@group(0) @binding(8) var<storage, read_write> nbr: array<u32>;
@group(0) @binding(9) var<storage, read_write> pair: array<f64>;

fn write_pair(k: u32, j: u32, dx: f64, dy: f64, f: f64) {
    nbr[k] = j;
    pair[3u * k] = dx;
    pair[3u * k + 1u] = dy;
    pair[3u * k + 2u] = f;
}

@compute @workgroup_size(64)
fn list_fill(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&x) {
        return;
    }
    visit(i, true, row[i]);
}
