// What the count and fill passes of the pressure matrix share (after pressure_rows.wgsl):
// the dummies' links, the unknown rows and the flags of pressure_active.
@group(0) @binding(3) var<storage, read> link: array<u32>;
@group(0) @binding(4) var<storage, read> unknown: array<u32>;
@group(0) @binding(5) var<storage, read> flags: array<u32>;

// scheme::pressure::column.
fn column(j: u32) -> u32 {
    if is_dummy(kind[j]) {
        return link[j];
    }
    return j;
}

// The pin (pressure_matrix_into's `pin`): the first unknown row when no row is
// Dirichlet, none otherwise.
fn pin() -> u32 {
    if flags[0] != 0u {
        return NONE;
    }
    return flags[1];
}

// Whether row i is an identity row.
fn identity(i: u32) -> bool {
    return unknown[i] == 0u || i == pin();
}

// Whether pair q of row i is the first of the row with its column c, c an unknown
// column other than i (the entries the host's sort merges into one).
fn first_of_column(i: u32, q: u32, c: u32) -> bool {
    if c == i || unknown[c] == 0u {
        return false;
    }
    for (var e = row[i]; e < q; e++) {
        if column(nbr[e]) == c {
            return false;
        }
    }
    return true;
}

