// Kernel 1 of 4: classify each cell of a row through the colour table and
// cut the row into runs of equal non-zero class.
//
// A row is read in chunks of 16 cells: one vec4<u32> of U, one of V and two
// of each of its two luma rows. Lavapipe runs the lanes of a SIMD group in
// lockstep, through both sides of every branch, so the only way to skip
// work is a shorter loop. Each window of up to 32 chunks is therefore
// scanned first for chunks whose chroma is certainly colourless (inside the
// table's grey box, `Params`), and only the others are classified, in a
// loop over the set bits. Of a classified chunk, the 16 classes are packed
// as nibbles into two words, and a cell starts or ends a run where its
// nibble differs from the one before: the inner loop visits only those
// edges.

@group(0) @binding(0) var<storage, read> cameras: array<Camera>;
@group(0) @binding(1) var<storage, read> planes: array<vec4<u32>>;
// The ColourTable's bytes, four per word, little-endian.
@group(0) @binding(2) var<storage, read> table: array<u32>;
@group(0) @binding(3) var<storage, read_write> runs: array<vec2<u32>>;
@group(0) @binding(4) var<storage, read_write> parent: array<u32>;
@group(0) @binding(5) var<storage, read_write> row_runs: array<u32>;
@group(0) @binding(6) var<uniform> params: Params;

// Chroma where every luma classifies as 0 (from the table, on the host):
// U - u_low <= u_span and V - v_low <= v_span, bytewise modulo 256, with
// spans below 128. `grey_box` 0 when the table has no such box.
struct Params {
    u_low: u32,
    u_span: u32,
    v_low: u32,
    v_span: u32,
    grey_box: u32,
    _padding_0: u32,
    _padding_1: u32,
    _padding_2: u32,
}

// lut::table_index: (Y >> 3) << 12 | (U >> 2) << 6 | V >> 2.
const TABLE_Y_SHIFT: u32 = 3u;
const TABLE_UV_SHIFT: u32 = 2u;
const TABLE_UV_BITS: u32 = 6u;

const CELLS_PER_CHUNK: u32 = 16u;

fn cell_class(luma: u32, u: u32, v: u32) -> u32 {
    let index = ((luma >> TABLE_Y_SHIFT) << (2u * TABLE_UV_BITS))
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
fn quad_classes(u: u32, v: u32, top_a: u32, bottom_a: u32, top_b: u32, bottom_b: u32) -> u32 {
    let luma_a = pair_luma(top_a, bottom_a);
    let luma_b = pair_luma(top_b, bottom_b);
    let c0 = cell_class(luma_a & 0xFFu, u & 0xFFu, v & 0xFFu);
    let c1 = cell_class(luma_a >> 16u, (u >> 8u) & 0xFFu, (v >> 8u) & 0xFFu);
    let c2 = cell_class(luma_b & 0xFFu, (u >> 16u) & 0xFFu, (v >> 16u) & 0xFFu);
    let c3 = cell_class(luma_b >> 16u, u >> 24u, v >> 24u);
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

const BYTES_HIGH: u32 = 0x80808080u;
const BYTES_ONE: u32 = 0x01010101u;

// Whether all four bytes of `x` lie in [low, low + span], span < 128:
// bytewise x - low without borrows between bytes, then "no byte above span".
fn bytes_within(x: u32, low: u32, span: u32) -> bool {
    let low_bytes = low * BYTES_ONE;
    let offset = ((x | BYTES_HIGH) - (low_bytes & ~BYTES_HIGH)) ^ ((x ^ ~low_bytes) & BYTES_HIGH);
    return (((offset + (127u - span) * BYTES_ONE) | offset) & BYTES_HIGH) == 0u;
}

// Whether a chunk's 16 cells are all certainly class 0.
fn chunk_is_grey(u: vec4<u32>, v: vec4<u32>) -> bool {
    // `&`, not `&&`: every lane evaluates everything anyway.
    let u_in = bytes_within(u.x, params.u_low, params.u_span) & bytes_within(u.y, params.u_low, params.u_span)
        & bytes_within(u.z, params.u_low, params.u_span) & bytes_within(u.w, params.u_low, params.u_span);
    let v_in = bytes_within(v.x, params.v_low, params.v_span) & bytes_within(v.y, params.v_low, params.v_span)
        & bytes_within(v.z, params.v_low, params.v_span) & bytes_within(v.w, params.v_low, params.v_span);
    return (params.grey_box != 0u) & u_in & v_in;
}

fn emit_run(slot_base: u32, count: ptr<function, u32>, first: u32, last: u32, run_class: u32) {
    let slot = slot_base + *count;
    runs[slot] = vec2<u32>(first | (last << 16u), run_class);
    parent[slot] = slot;
    *count += 1u;
}

@compute @workgroup_size(ROWS_PER_WORKGROUP)
fn classify_runs(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let camera = cameras[group.y];
    let row = group.x * ROWS_PER_WORKGROUP + lane;
    if row >= camera.cell_height {
        return;
    }
    let u_row = camera.u_offset + row * camera.chunks_per_row;
    let v_row = camera.v_offset + row * camera.chunks_per_row;
    let top_row = camera.y_offset + 4u * row * camera.chunks_per_row;
    let bottom_row = top_row + 2u * camera.chunks_per_row;
    let slot_base = camera.slot_offset + row * camera.cell_width;

    var count = 0u;
    // The open run: its class (0: none, the previous cell is floor) and start.
    var run_class = 0u;
    var run_start = 0u;
    // The first cell after the last classified chunk.
    var next_cell = 0u;
    for (var window = 0u; window < camera.chunks_per_row; window += 32u) {
        let window_end = min(window + 32u, camera.chunks_per_row);
        var coloured = 0u;
        for (var chunk = window; chunk < window_end; chunk += 1u) {
            let grey = chunk_is_grey(planes[u_row + chunk], planes[v_row + chunk]);
            coloured |= select(1u << (chunk - window), 0u, grey);
        }
        loop {
            if coloured == 0u {
                break;
            }
            let chunk = window + countTrailingZeros(coloured);
            coloured &= coloured - 1u;
            let first_cell = chunk * CELLS_PER_CHUNK;
            // The chunks skipped since the last classified one were floor.
            if run_class != 0u && next_cell < first_cell {
                emit_run(slot_base, &count, run_start, next_cell - 1u, run_class);
                run_class = 0u;
            }
            next_cell = first_cell + CELLS_PER_CHUNK;

            let u = planes[u_row + chunk];
            let v = planes[v_row + chunk];
            let top_lo = planes[top_row + 2u * chunk];
            let top_hi = planes[top_row + 2u * chunk + 1u];
            let bottom_lo = planes[bottom_row + 2u * chunk];
            let bottom_hi = planes[bottom_row + 2u * chunk + 1u];
            // Cells past the row's end (row padding) are no cells: class 0.
            let valid = min(camera.cell_width - first_cell, CELLS_PER_CHUNK);
            let lo = (quad_classes(u.x, v.x, top_lo.x, bottom_lo.x, top_lo.y, bottom_lo.y)
                | (quad_classes(u.y, v.y, top_lo.z, bottom_lo.z, top_lo.w, bottom_lo.w) << 16u))
                & nibble_mask(min(valid, 8u));
            let hi = (quad_classes(u.z, v.z, top_hi.x, bottom_hi.x, top_hi.y, bottom_hi.y)
                | (quad_classes(u.w, v.w, top_hi.z, bottom_hi.z, top_hi.w, bottom_hi.w) << 16u))
                & nibble_mask(max(valid, 8u) - 8u);
            // Nibble k differs from nibble k - 1 (before the first: the
            // open run's class, which is the previous cell's).
            var edges_lo = nonzero_nibbles(lo ^ ((lo << 4u) | run_class));
            var edges_hi = nonzero_nibbles(hi ^ ((hi << 4u) | (lo >> 28u)));
            loop {
                if (edges_lo | edges_hi) == 0u {
                    break;
                }
                let in_lo = edges_lo != 0u;
                let nibble = countTrailingZeros(select(edges_hi, edges_lo, in_lo)) >> 2u;
                let x = first_cell + nibble + select(8u, 0u, in_lo);
                edges_lo = select(edges_lo, edges_lo & (edges_lo - 1u), in_lo);
                edges_hi = select(edges_hi & (edges_hi - 1u), edges_hi, in_lo);
                if run_class != 0u {
                    emit_run(slot_base, &count, run_start, x - 1u, run_class);
                }
                run_class = (select(hi, lo, in_lo) >> (4u * nibble)) & 0xFu;
                run_start = x;
            }
        }
    }
    // A run still open reaches the end of the last classified chunk (cells
    // past the row's end are class 0 and close runs themselves).
    if run_class != 0u {
        emit_run(slot_base, &count, run_start, next_cell - 1u, run_class);
    }
    row_runs[camera.row_offset + row] = count;
}
