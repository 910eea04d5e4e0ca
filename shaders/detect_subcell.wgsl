// Kernels 5 and 6 of 6: sub-cell blob geometry (detect/subcell.rs states
// the contract; the CPU backend is its plain-Rust reference). Kernel 5
// (`levels`) adds each blob's interior and margin luma and chroma samples
// to its record; kernel 6 (`fringe`) weighs the pixels of each blob's edge
// cells by their luma between those levels (or each cell by its chroma,
// where the blob's chroma contrast is the larger) and adds the per-pixel
// corrections to the closed-form cell moments (which the host derives).
//
// Every cell is visited by the invocation of its own chunk, which holds its
// luma and chroma: the host uploads every chunk within two rows and one chunk of a
// chunk that may be coloured, so the margin cells of every blob are there.
// Each invocation first paints a window of labels, rows row - 2 ..= row + 2
// and cells first_cell - 2 ..= first_cell + 17, from the runs of the chunks
// it overlaps (chunks never uploaded have no runs: class 0).

@group(0) @binding(0) var<storage, read> cameras: array<Camera>;
@group(0) @binding(1) var<storage, read> planes: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> runs: array<vec2<u32>>;
@group(0) @binding(3) var<storage, read> parent: array<u32>;
@group(0) @binding(4) var<storage, read> chunk_runs: array<u32>;
@group(0) @binding(5) var<storage, read> blob_of_slot: array<u32>;
@group(0) @binding(6) var<storage, read_write> blobs: array<atomic<u32>>;

const WINDOW_WIDTH: u32 = 20u;
const WINDOW_CELLS: u32 = 100u;
// Window labels: 0 = class 0, OUTSIDE = outside the grid, else blob + 1.
const OUTSIDE: u32 = 0xFFFFFFFFu;

// subcell.rs: MAX_REFINED_CELLS, MIN_CONTRAST, WEIGHT_ONE, DARKEST_BASE.
const MAX_REFINED_CELLS: u32 = 256u;
const DARKEST_BASE: u32 = 1021u;
const MIN_CONTRAST: i32 = 16;
const WEIGHT_ONE: i32 = 64;

// The label of window cell (dx, dy), dx in -2..=17, dy in -2..=2.
fn at(window: ptr<function, array<u32, WINDOW_CELLS>>, dx: i32, dy: i32) -> u32 {
    return (*window)[u32(dy + 2) * WINDOW_WIDTH + u32(dx + 2)];
}

fn paint_window(chunk: Chunk, window: ptr<function, array<u32, WINDOW_CELLS>>) {
    let camera = cameras[chunk.camera];
    let x0 = i32(chunk.first_cell) - 2;
    for (var dy = -2; dy <= 2; dy += 1) {
        let y = i32(chunk.row) + dy;
        let inside_row = y >= 0 && y < i32(camera.cell_height);
        for (var k = 0u; k < WINDOW_WIDTH; k += 1u) {
            let x = x0 + i32(k);
            let inside = inside_row && x >= 0 && x < i32(camera.cell_width);
            (*window)[u32(dy + 2) * WINDOW_WIDTH + k] = select(OUTSIDE, 0u, inside);
        }
        if !inside_row {
            continue;
        }
        for (var dc = -1; dc <= 1; dc += 1) {
            let column = i32(chunk.column) + dc;
            if column < 0 || column >= i32(camera.chunks_per_row) {
                continue;
            }
            let index = camera.chunk_offset + u32(y) * camera.chunks_per_row + u32(column);
            let slot_base = camera.slot_offset + u32(y) * camera.cell_width + u32(column) * CELLS_PER_CHUNK;
            let count = chunk_runs[index];
            for (var r = 0u; r < count; r += 1u) {
                let slot = slot_base + r;
                let run = runs[slot];
                let first = max(i32(run_x_first(run)), x0);
                let last = min(i32(run_x_last(run)), x0 + i32(WINDOW_WIDTH) - 1);
                if first > last {
                    continue;
                }
                let label = blob_of_slot[parent[slot]] + 1u;
                for (var x = first; x <= last; x += 1) {
                    (*window)[u32(dy + 2) * WINDOW_WIDTH + u32(x - x0)] = label;
                }
            }
        }
    }
}

// Luma pixel (du, dv) of the chunk's cell `cell`, du, dv in {0, 1}.
fn luma_of(base: u32, cell: u32, du: u32, dv: u32) -> u32 {
    let byte = 2u * cell + du;
    let row = planes[base + 3u + 2u * dv + byte / 16u];
    return (row[(byte % 16u) / 4u] >> (8u * (byte % 4u))) & 0xFFu;
}

// Chroma (U, V) of the chunk's cell `cell`.
fn chroma_of(base: u32, cell: u32) -> vec2<u32> {
    let shift = 8u * (cell % 4u);
    let u = (planes[base + 1u][cell / 4u] >> shift) & 0xFFu;
    let v = (planes[base + 2u][cell / 4u] >> shift) & 0xFFu;
    return vec2<u32>(u, v);
}

fn sum4(base: u32, cell: u32) -> u32 {
    return luma_of(base, cell, 0u, 0u) + luma_of(base, cell, 1u, 0u)
        + luma_of(base, cell, 0u, 1u) + luma_of(base, cell, 1u, 1u);
}

// The 8 neighbours of window cell (dx, 0).
fn neighbours(window: ptr<function, array<u32, WINDOW_CELLS>>, dx: i32) -> array<u32, 8> {
    return array<u32, 8>(
        at(window, dx - 1, -1), at(window, dx, -1), at(window, dx + 1, -1),
        at(window, dx - 1, 0), at(window, dx + 1, 0),
        at(window, dx - 1, 1), at(window, dx, 1), at(window, dx + 1, 1),
    );
}

fn valid_record(label: u32) -> bool {
    return label != 0u && label != OUTSIDE && label - 1u < arrayLength(&blobs) / RECORD_WORDS;
}

@compute @workgroup_size(CHUNKS_PER_WORKGROUP)
fn levels(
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
    var window: array<u32, WINDOW_CELLS>;
    paint_window(chunk, &window);
    for (var cell = 0u; cell < chunk.cells; cell += 1u) {
        let dx = i32(cell);
        let label = at(&window, dx, 0);
        if label == 0u {
            // A margin sample for each blob one cell away along an axis,
            // or two across a class-0 cell, once per such axis direction
            // (subcell.rs: the chroma means count each).
            let axes = array<vec2<i32>, 4>(vec2(1, 0), vec2(-1, 0), vec2(0, 1), vec2(0, -1));
            let sum = sum4(base, cell);
            let chroma = chroma_of(base, cell);
            for (var a = 0u; a < 4u; a += 1u) {
                let d = axes[a];
                var blob = at(&window, dx - d.x, -d.y);
                if blob == 0u {
                    blob = at(&window, dx - 2 * d.x, -2 * d.y);
                }
                if valid_record(blob) {
                    let record = (blob - 1u) * RECORD_WORDS;
                    atomicMax(&blobs[record + RECORD_LEVELS + 2u], DARKEST_BASE - sum);
                    atomicMax(&blobs[record + RECORD_LEVELS + 3u], sum + 1u);
                    atomicAdd(&blobs[record + RECORD_CHROMA + 2u], chroma.x);
                    atomicAdd(&blobs[record + RECORD_CHROMA + 3u], chroma.y);
                    atomicAdd(&blobs[record + RECORD_CHROMA + 4u], 1u);
                }
            }
        } else if valid_record(label) {
            // Its 4 axis neighbours in the blob.
            let interior = at(&window, dx, -1) == label && at(&window, dx, 1) == label
                && at(&window, dx - 1, 0) == label && at(&window, dx + 1, 0) == label;
            if interior {
                let record = (label - 1u) * RECORD_WORDS;
                atomicAdd(&blobs[record + RECORD_LEVELS], sum4(base, cell));
                atomicAdd(&blobs[record + RECORD_LEVELS + 1u], 4u);
                let chroma = chroma_of(base, cell);
                atomicAdd(&blobs[record + RECORD_CHROMA], chroma.x);
                atomicAdd(&blobs[record + RECORD_CHROMA + 1u], chroma.y);
            }
        }
    }
}

// How a blob's edge is weighed (subcell.rs: LevelSums::membership):
// kind 0 not at all, 1 by luma (levels: bg4, contrast4), 2 by chroma
// (margin: bg_u4, bg_v4; d: d_u4, d_v4; contrast2).
struct Membership {
    kind: u32,
    levels: vec2<i32>,
    margin: vec2<i32>,
    d: vec2<i32>,
    contrast2: i32,
}

fn quarter_mean(sum: u32, count: u32) -> i32 {
    return i32((sum * 4u + count / 2u) / count);
}

fn membership_of(record: u32) -> Membership {
    let width = atomicLoad(&blobs[record + RECORD_X_MAX]) - atomicLoad(&blobs[record + RECORD_X_MIN]);
    let height = atomicLoad(&blobs[record + RECORD_Y_MAX]) - atomicLoad(&blobs[record + RECORD_Y_MIN]);
    var none: Membership;
    if width >= MAX_REFINED_CELLS || height >= MAX_REFINED_CELLS {
        return none;
    }
    let levels = levels_of(record);
    let fg_count = atomicLoad(&blobs[record + RECORD_LEVELS + 1u]);
    let margin_count = atomicLoad(&blobs[record + RECORD_CHROMA + 4u]);
    if fg_count >= 4u && margin_count > 0u {
        let cells = fg_count / 4u;
        let bg_u4 = quarter_mean(atomicLoad(&blobs[record + RECORD_CHROMA + 2u]), margin_count);
        let bg_v4 = quarter_mean(atomicLoad(&blobs[record + RECORD_CHROMA + 3u]), margin_count);
        let d_u4 = quarter_mean(atomicLoad(&blobs[record + RECORD_CHROMA]), cells) - bg_u4;
        let d_v4 = quarter_mean(atomicLoad(&blobs[record + RECORD_CHROMA + 1u]), cells) - bg_v4;
        let contrast2 = d_u4 * d_u4 + d_v4 * d_v4;
        if contrast2 >= (4 * MIN_CONTRAST) * (4 * MIN_CONTRAST) && contrast2 > levels.y * levels.y {
            return Membership(2u, levels, vec2<i32>(bg_u4, bg_v4), vec2<i32>(d_u4, d_v4), contrast2);
        }
    }
    if levels.y != 0 {
        return Membership(1u, levels, vec2<i32>(0, 0), vec2<i32>(0, 0), 0);
    }
    return none;
}

// subcell.rs: ChromaLevels::weight.
fn chroma_weight(m: Membership, chroma: vec2<u32>) -> i32 {
    let n = (4 * i32(chroma.x) - m.margin.x) * m.d.x + (4 * i32(chroma.y) - m.margin.y) * m.d.y;
    let num = 2 * WEIGHT_ONE * n + m.contrast2;
    let den = 2 * m.contrast2;
    // Floor division (num may be negative), then clamped.
    var q = num / den;
    if num % den != 0 && num < 0 {
        q -= 1;
    }
    return clamp(q, 0, WEIGHT_ONE);
}

// A blob's luma levels (subcell.rs: LevelSums::levels): (bg4, contrast4),
// or contrast 0 when it has none or is not refined.
fn levels_of(record: u32) -> vec2<i32> {
    let width = atomicLoad(&blobs[record + RECORD_X_MAX]) - atomicLoad(&blobs[record + RECORD_X_MIN]);
    let height = atomicLoad(&blobs[record + RECORD_Y_MAX]) - atomicLoad(&blobs[record + RECORD_Y_MIN]);
    let fg_sum = atomicLoad(&blobs[record + RECORD_LEVELS]);
    let fg_count = atomicLoad(&blobs[record + RECORD_LEVELS + 1u]);
    let darkest = atomicLoad(&blobs[record + RECORD_LEVELS + 2u]);
    let brightest = atomicLoad(&blobs[record + RECORD_LEVELS + 3u]);
    if width >= MAX_REFINED_CELLS || height >= MAX_REFINED_CELLS || fg_count == 0u || darkest == 0u
        || brightest == 0u {
        return vec2<i32>(0, 0);
    }
    let fg4 = i32((fg_sum * 4u + fg_count / 2u) / fg_count);
    let dark4 = i32(DARKEST_BASE - darkest);
    let bright4 = i32(brightest) - 1;
    let bg4 = select(bright4, dark4, abs(fg4 - dark4) >= abs(fg4 - bright4));
    let contrast4 = fg4 - bg4;
    if abs(contrast4) < 4 * MIN_CONTRAST {
        return vec2<i32>(0, 0);
    }
    return vec2<i32>(bg4, contrast4);
}

// subcell.rs: Levels::weight.
fn weight(levels: vec2<i32>, y: u32) -> i32 {
    var num = 4 * i32(y) - levels.x;
    var den = levels.y;
    if den < 0 {
        num = -num;
        den = -den;
    }
    let beyond = num - den - den / 8;
    if beyond > 0 {
        return max(0, WEIGHT_ONE - 256 * beyond / den);
    }
    // The ramp starts a sixteenth of the contrast above the darkest sample.
    num -= den / 16;
    den -= den / 16;
    if num <= 0 {
        return 0;
    }
    return min(WEIGHT_ONE, (2 * WEIGHT_ONE * num + den) / (2 * den));
}

// w * x modulo 2^64 for a signed weight w and x as (low, high).
fn mul_signed(w: i32, x: vec2<u32>) -> vec2<u32> {
    let magnitude = u32(abs(w));
    let low = mul_wide(x.x, magnitude);
    let product = vec2<u32>(low.x, low.y + x.y * magnitude);
    if w >= 0 {
        return product;
    }
    // Two's complement negation.
    return add_64(vec2<u32>(~product.x, ~product.y), vec2<u32>(1u, 0u));
}

fn atomic_add_64(word: u32, value: vec2<u32>) {
    let old = atomicAdd(&blobs[word], value.x);
    let carry = select(0u, 1u, old + value.x < old);
    if value.y + carry != 0u {
        atomicAdd(&blobs[word + 1u], value.y + carry);
    }
}

// Per-pixel corrections of one cell for one blob: `offset` is -64 for a
// member cell (its pixels are already counted at 64), 0 for a margin cell,
// whose pixels count (by luma) only where they touch the blob (`label`):
// the cell beside the pixel across the cell's side or corner is a member.
// By chroma every pixel of the cell takes the cell's weight.
fn add_cell(
    window: ptr<function, array<u32, WINDOW_CELLS>>,
    base: u32,
    chunk: Chunk,
    cell: u32,
    label: u32,
    membership: Membership,
    offset: i32,
) {
    let record = (label - 1u) * RECORD_WORDS;
    var sums = array<vec2<u32>, 6>();
    var any = false;
    let by_chroma = membership.kind == 2u;
    // Only the arm in use is evaluated (`select` would evaluate both,
    // dividing by a zero contrast).
    var cell_weight = 0;
    if by_chroma {
        cell_weight = chroma_weight(membership, chroma_of(base, cell));
    }
    for (var p = 0u; p < 4u; p += 1u) {
        let du = p & 1u;
        let dv = p >> 1u;
        let sx = i32(cell) + 2 * i32(du) - 1;
        let sy = 2 * i32(dv) - 1;
        let touches = at(window, sx, 0) == label || at(window, i32(cell), sy) == label
            || at(window, sx, sy) == label;
        // By luma a margin pixel counts only where it touches the blob.
        if offset == 0 && !touches && !by_chroma {
            continue;
        }
        let u = 2u * (chunk.first_cell + cell) + du;
        let v = 2u * chunk.row + dv;
        var q = cell_weight;
        if !by_chroma {
            q = weight(membership.levels, luma_of(base, cell, du, dv));
        }
        let w = q + offset;
        any = any || w != 0;
        sums[0] = add_64(sums[0], mul_signed(w, vec2<u32>(1u, 0u)));
        sums[1] = add_64(sums[1], mul_signed(w, vec2<u32>(u, 0u)));
        sums[2] = add_64(sums[2], mul_signed(w, vec2<u32>(v, 0u)));
        sums[3] = add_64(sums[3], mul_signed(w, mul_wide(u, u)));
        sums[4] = add_64(sums[4], mul_signed(w, mul_wide(u, v)));
        sums[5] = add_64(sums[5], mul_signed(w, mul_wide(v, v)));
    }
    // Most margin pixels weigh 0 and most edge pixels 64: no correction.
    if !any {
        return;
    }
    for (var m = 0u; m < 6u; m += 1u) {
        atomic_add_64(record + RECORD_FINE + 2u * m, sums[m]);
    }
}

@compute @workgroup_size(CHUNKS_PER_WORKGROUP)
fn fringe(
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
    var window: array<u32, WINDOW_CELLS>;
    paint_window(chunk, &window);
    for (var cell = 0u; cell < chunk.cells; cell += 1u) {
        let dx = i32(cell);
        let label = at(&window, dx, 0);
        let around = neighbours(&window, dx);
        if label == 0u {
            // A margin cell: once for each distinct blob beside it.
            for (var n = 0u; n < 8u; n += 1u) {
                let blob = around[n];
                var first = valid_record(blob);
                for (var m = 0u; m < n; m += 1u) {
                    first = first && around[m] != blob;
                }
                if first {
                    let record = (blob - 1u) * RECORD_WORDS;
                    let membership = membership_of(record);
                    if membership.kind != 0u {
                        add_cell(&window, base, chunk, cell, blob, membership, 0);
                    }
                }
            }
        } else if valid_record(label) {
            // An edge cell against class 0 only, or with class 0 along an
            // axis (into the corner where two tags meet).
            var zero = false;
            var other = false;
            for (var n = 0u; n < 8u; n += 1u) {
                zero = zero || around[n] == 0u;
                other = other || (around[n] != 0u && around[n] != label);
            }
            let axis_zero = around[1] == 0u || around[3] == 0u || around[4] == 0u || around[6] == 0u;
            if (zero && !other) || axis_zero {
                let record = (label - 1u) * RECORD_WORDS;
                let membership = membership_of(record);
                if membership.kind != 0u {
                    add_cell(&window, base, chunk, cell, label, membership, -WEIGHT_ONE);
                }
            }
        }
    }
}
