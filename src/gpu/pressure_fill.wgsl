// pressure_fill: the entries of each row of the pressure matrix, columns ascending (the
// host's sorted rows): the diagonal, 2 L_i sum F V (1 - b_i . x_ij) over the pairs whose
// column is not i, in list order as the host, plus the air beside a free surface
// (2 L_i a_i . b_i, free_surface::air_in_laplacian); each off-diagonal the sum of
// -2 L_i F V (1 - b_i . x_ij) over its pairs, in list order (the host adds them in its
// sort's order: the two differ by round-off).
@group(0) @binding(6) var<storage, read> pair: array<f64>;
@group(0) @binding(7) var<storage, read> vol: array<f64>;
@group(0) @binding(8) var<storage, read> b: array<f64>;
@group(0) @binding(9) var<storage, read> lap_l: array<f64>;
@group(0) @binding(10) var<storage, read> a_row: array<u32>;
@group(0) @binding(11) var<storage, read_write> a_col: array<u32>;
@group(0) @binding(12) var<storage, read_write> a_val: array<f64>;
@group(0) @binding(13) var<storage, read> colour: array<f64>;

fn surface(j: u32) -> bool {
    return colour[j] < 0.5lf;
}

// free_surface::air_in_laplacian: a_i . b_i with a_i = sum_j F_ij V_j x_ij, for a fluid
// row off the surface with a fluid or outlet neighbour on it; 0 otherwise.
fn air(i: u32) -> f64 {
    if kind[i] != FLUID || surface(i) {
        return 0.0lf;
    }
    var ax = 0.0lf;
    var ay = 0.0lf;
    var sees = false;
    for (var q = row[i]; q < row[i + 1u]; q++) {
        let j = nbr[q];
        let w = pair[3u * q + 2u] * vol[j];
        ax += w * pair[3u * q];
        ay += w * pair[3u * q + 1u];
        sees = sees || ((kind[j] == FLUID || kind[j] == OUTLET) && surface(j));
    }
    if !sees {
        return 0.0lf;
    }
    return ax * b[2u * i] + ay * b[2u * i + 1u];
}

// 2 L_i c_ij of pair q: operators::laplacian_scale x operators::laplacian_coeff.
fn weight(i: u32, q: u32) -> f64 {
    let w = pair[3u * q + 2u] * vol[nbr[q]];
    let c = w * (1.0lf - b[2u * i] * pair[3u * q] - b[2u * i + 1u] * pair[3u * q + 1u]);
    return (2.0lf * lap_l[i]) * c;
}

@compute @workgroup_size(64)
fn pressure_fill(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= particles() {
        return;
    }
    let base = a_row[i];
    if identity(i) {
        a_col[base] = i;
        a_val[base] = 1.0lf;
        return;
    }
    var diag = 0.0lf;
    var below = 0u;
    for (var q = row[i]; q < row[i + 1u]; q++) {
        let c = column(nbr[q]);
        if c == i {
            continue;
        }
        diag += weight(i, q);
        if !first_of_column(i, q, c) {
            continue;
        }
        // Its slot: the distinct unknown columns below c, and the diagonal if i < c.
        var slot = select(0u, 1u, i < c);
        var s = -weight(i, q);
        for (var e = row[i]; e < row[i + 1u]; e++) {
            let ce = column(nbr[e]);
            if e > q && ce == c {
                s -= weight(i, e);
            }
            if ce < c && first_of_column(i, e, ce) {
                slot++;
            }
        }
        if c < i {
            below++;
        }
        a_col[base + slot] = c;
        a_val[base + slot] = s;
    }
    // The host adds the air after the pairs, with the same scale 2 L_i.
    a_col[base + below] = i;
    a_val[base + below] = diag + (2.0lf * lap_l[i]) * air(i);
}
