// pressure_count: the entries of each row of the pressure matrix into counts[i + 1]
// (the scan is the row pointer): 1 on an identity row (not an unknown, or the pin), else
// the diagonal and one per distinct unknown column c != i among the pairs' columns.
@group(0) @binding(6) var<storage, read_write> counts: array<u32>;

@compute @workgroup_size(64)
fn pressure_count(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= particles() {
        return;
    }
    var n = 1u;
    if !identity(i) {
        for (var q = row[i]; q < row[i + 1u]; q++) {
            if first_of_column(i, q, column(nbr[q])) {
                n++;
            }
        }
    }
    counts[i + 1u] = n;
}
