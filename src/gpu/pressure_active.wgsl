// pressure_active: the unknown rows of pressure_matrix_into (`active`): fluid off the
// free surface (colour >= 0.5, Particles::is_free_surface), wall particles with a flow
// neighbour (Kind::is_flow: fluid, inlet boundary, inlet dummy, outlet), inlet boundary
// particles off the surface with a fluid neighbour, outlet particles off the surface and
// outside the p = 0 zone (x >= zone[1] where zone[0] != 0:
// StepContext::outlet_zero_from). flags[0] becomes 1 where some row is Dirichlet (fluid,
// outlet or inlet boundary on the surface, outlet in the zone: `has_dirichlet`),
// flags[1] the first unknown row (the pin without a Dirichlet row); the host sets flags
// to (0, NONE) first. Integer atomics (or, min): the result is
// independent of their order.
@group(0) @binding(3) var<storage, read> colour: array<f64>;
@group(0) @binding(4) var<storage, read> x: array<f64>;
@group(0) @binding(5) var<storage, read> zone: array<f64>;
@group(0) @binding(6) var<storage, read_write> unknown: array<u32>;
@group(0) @binding(7) var<storage, read_write> flags: array<atomic<u32>>;

@compute @workgroup_size(64)
fn pressure_active(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= particles() {
        return;
    }
    let k = kind[i];
    let surface = colour[i] < 0.5lf;
    let zero = zone[0] != 0.0lf && x[i] >= zone[1];
    var a = false;
    if k == FLUID {
        a = !surface;
    } else if k == WALL {
        for (var q = row[i]; q < row[i + 1u]; q++) {
            let kj = kind[nbr[q]];
            if kj == FLUID || kj == INLET_BOUNDARY || kj == INLET_DUMMY || kj == OUTLET {
                a = true;
                break;
            }
        }
    } else if k == INLET_BOUNDARY && !surface {
        for (var q = row[i]; q < row[i + 1u]; q++) {
            if kind[nbr[q]] == FLUID {
                a = true;
                break;
            }
        }
    } else if k == OUTLET {
        a = !zero && !surface;
    }
    unknown[i] = select(0u, 1u, a);
    let free = k == FLUID || k == OUTLET || k == INLET_BOUNDARY;
    if (free && surface) || (k == OUTLET && zero) {
        atomicOr(&flags[0], 1u);
    }
    if a {
        atomicMin(&flags[1], i);
    }
}
