// The pressure matrix of eq. (11) in CSR: scheme::pressure::pressure_matrix_into, in
// three passes (count per row, scan, fill: the paper's section 2.10 assembly, as
// scheme::assemble does it on the host). Schwaiger's Laplacian rows (eqs. 3, 5): the
// off-diagonal of an unknown row i in column c is -sum 2 L_i F V_j (1 - b_i . x_ij) over
// its pairs j whose column (scheme::pressure::column: a dummy's column is its boundary
// particle's, section 2.3) is c, kept where c is an unknown; the diagonal sums those
// weights over every pair whose column is not i. Every other row is the identity.
//
// Particle kinds as particles::Kind's u8 values: Fluid 0, Wall 1, WallDummy 2,
// InletBoundary 3, InletDummy 4, Outlet 5. This file is the prelude of the three passes
// (assembly.rs appends pressure_active.wgsl, or pressure_shared.wgsl and then
// pressure_count.wgsl or pressure_fill.wgsl): the lists at bindings 0-1, kinds at 2.
@group(0) @binding(0) var<storage, read> row: array<u32>;
@group(0) @binding(1) var<storage, read> nbr: array<u32>;
@group(0) @binding(2) var<storage, read> kind: array<u32>;

const FLUID: u32 = 0u;
const WALL: u32 = 1u;
const WALL_DUMMY: u32 = 2u;
const INLET_BOUNDARY: u32 = 3u;
const INLET_DUMMY: u32 = 4u;
const OUTLET: u32 = 5u;
const NONE: u32 = 0xffffffffu;

fn particles() -> u32 {
    return arrayLength(&row) - 1u;
}

fn is_dummy(k: u32) -> bool {
    return k == WALL_DUMMY || k == INLET_DUMMY;
}
