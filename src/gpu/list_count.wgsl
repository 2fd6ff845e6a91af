// list_count: the pair count of each row into counts[i + 1] (counts[0] stays 0), for the
// row pointer of neighbours::build_lists (see lists.wgsl).
@group(0) @binding(7) var<storage, read_write> counts: array<u32>;

fn write_pair(k: u32, j: u32, dx: f64, dy: f64, f: f64) {}

@compute @workgroup_size(64)
fn list_count(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&x) {
        return;
    }
    counts[i + 1u] = visit(i, false, 0u);
}
