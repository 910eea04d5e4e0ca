// Kernel 1 of 4: classify the 16 cells of an uploaded chunk through the
// colour table and cut them into runs of equal non-zero class.
//
// The host uploaded only chunks whose chroma may colour a cell, with their
// two luma rows: one vec4<u32> of U, one of V and two of each luma row. The
// 16 classes are packed as nibbles into two words, and a cell starts or
// ends a run where its nibble differs from the one before: the inner loop
// visits only those edges. Runs end at the chunk's edges; kernel 2 joins
// them with their neighbours.

// binding 0, `cameras`: unused, the chunk headers say enough.
@group(0) @binding(1) var<storage, read> planes: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> runs: array<vec2<u32>>;
@group(0) @binding(3) var<storage, read_write> parent: array<u32>;
@group(0) @binding(4) var<storage, read_write> chunk_runs: array<u32>;
// The ColourTables' bytes, one table per colour standard in
// ColourStandard::index order, four bytes per word, little-endian.
@group(0) @binding(5) var<storage, read> table: array<u32>;

// Bytes (entries) of one table: lut::TABLE_LEN.
const TABLE_BYTES: u32 = 131072u;

// lut::table_index: (Y >> 3) << 12 | (U >> 2) << 6 | V >> 2.
const TABLE_Y_SHIFT: u32 = 3u;
const TABLE_UV_SHIFT: u32 = 2u;
const TABLE_UV_BITS: u32 = 6u;

fn cell_class(table_base: u32, luma: u32, u: u32, v: u32) -> u32 {
    let index = table_base + ((luma >> TABLE_Y_SHIFT) << (2u * TABLE_UV_BITS))
        | ((u >> TABLE_UV_SHIFT) << TABLE_UV_BITS)
        | (v >> TABLE_UV_SHIFT);
    return (table[index >> 2u] >> ((index & 3u) * 8u)) & 0xFFu;
}

// Cell lumas (cpu::cell_luma: 2x2 mean, rounded half up) of the two cells
// covered by one word of the top and one of the bottom luma row, in bytes
// 0 and 2 of the result.
fn pair_luma(top: u32, bottom: u32) -> u32 {
    let sum = (top & 0x00FF00FFu) + ((top >> 8u) & 0x00FF00FFu)
        + (bottom & 0x00FF00FFu) + ((bottom >> 8u) & 0x00FF00FFu);
    return ((sum + 0x00020002u) >> 2u) & 0x00FF00FFu;
}

// Classes of four cells as four nibbles: chroma words `u`, `v`, luma words
// `top_a`/`bottom_a` for the first two cells, `top_b`/`bottom_b` for the rest.
fn quad_classes(table_base: u32, u: u32, v: u32, top_a: u32, bottom_a: u32, top_b: u32, bottom_b: u32) -> u32 {
    let luma_a = pair_luma(top_a, bottom_a);
    let luma_b = pair_luma(top_b, bottom_b);
    let c0 = cell_class(table_base, luma_a & 0xFFu, u & 0xFFu, v & 0xFFu);
    let c1 = cell_class(table_base, luma_a >> 16u, (u >> 8u) & 0xFFu, (v >> 8u) & 0xFFu);
    let c2 = cell_class(table_base, luma_b & 0xFFu, (u >> 16u) & 0xFFu, (v >> 16u) & 0xFFu);
    let c3 = cell_class(table_base, luma_b >> 16u, u >> 24u, v >> 24u);
    return c0 | (c1 << 4u) | (c2 << 8u) | (c3 << 12u);
}

// The low `cells` nibbles set, 0 <= cells <= 8.
fn nibble_mask(cells: u32) -> u32 {
    return select((1u << (4u * cells)) - 1u, 0xFFFFFFFFu, cells >= 8u);
}

// Bit 4k set where nibble k of `x` is non-zero.
fn nonzero_nibbles(x: u32) -> u32 {
    return (x | (x >> 1u) | (x >> 2u) | (x >> 3u)) & 0x11111111u;
}

fn emit_run(slot_base: u32, count: ptr<function, u32>, first: u32, last: u32, run_class: u32) {
    let slot = slot_base + *count;
    runs[slot] = vec2<u32>(first | (last << 16u), run_class);
    parent[slot] = slot;
    *count += 1u;
}

@compute @workgroup_size(CHUNKS_PER_WORKGROUP)
fn classify_runs(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let entry = entry_index(group, groups, lane);
    if entry >= planes[0].x {
        return;
    }
    let base = 1u + entry * ENTRY_VEC4S;
    let chunk = chunk_of(planes[base]);
    let table_base = chunk.table * TABLE_BYTES;
    let u = planes[base + 1u];
    let v = planes[base + 2u];
    let top_lo = planes[base + 3u];
    let top_hi = planes[base + 4u];
    let bottom_lo = planes[base + 5u];
    let bottom_hi = planes[base + 6u];
    // Cells past the row's end (row padding) are no cells: class 0.
    let valid = chunk.cells;
    let lo = (quad_classes(table_base, u.x, v.x, top_lo.x, bottom_lo.x, top_lo.y, bottom_lo.y)
        | (quad_classes(table_base, u.y, v.y, top_lo.z, bottom_lo.z, top_lo.w, bottom_lo.w) << 16u))
        & nibble_mask(min(valid, 8u));
    let hi = (quad_classes(table_base, u.z, v.z, top_hi.x, bottom_hi.x, top_hi.y, bottom_hi.y)
        | (quad_classes(table_base, u.w, v.w, top_hi.z, bottom_hi.z, top_hi.w, bottom_hi.w) << 16u))
        & nibble_mask(max(valid, 8u) - 8u);
    // Nibble k differs from nibble k - 1 (before the first: class 0, as
    // runs start afresh in each chunk).
    var edges_lo = nonzero_nibbles(lo ^ (lo << 4u));
    var edges_hi = nonzero_nibbles(hi ^ ((hi << 4u) | (lo >> 28u)));
    var count = 0u;
    // The open run: its class (0: none) and first cell.
    var run_class = 0u;
    var run_start = 0u;
    loop {
        if (edges_lo | edges_hi) == 0u {
            break;
        }
        let in_lo = edges_lo != 0u;
        let nibble = countTrailingZeros(select(edges_hi, edges_lo, in_lo)) >> 2u;
        let x = chunk.first_cell + nibble + select(8u, 0u, in_lo);
        edges_lo = select(edges_lo, edges_lo & (edges_lo - 1u), in_lo);
        edges_hi = select(edges_hi & (edges_hi - 1u), edges_hi, in_lo);
        if run_class != 0u {
            emit_run(chunk.slot_base, &count, run_start, x - 1u, run_class);
        }
        run_class = (select(hi, lo, in_lo) >> (4u * nibble)) & 0xFu;
        run_start = x;
    }
    // A run still open reaches the chunk's last cell (cells past the row's
    // end are class 0 and close runs themselves).
    if run_class != 0u {
        emit_run(chunk.slot_base, &count, run_start, chunk.first_cell + valid - 1u, run_class);
    }
    chunk_runs[chunk.index] = count;
}
