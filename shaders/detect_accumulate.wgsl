// Kernel 4 of 4: add the moments and extent of each run to its blob's
// record, a row's run once, however many chunks it crosses: the invocation
// of the chunk where it starts walks it to its end, the others skip it. So
// a run costs as many atomics as on one invocation per row, not one set
// per chunk (a wide blob's record is contended by every chunk it touches).
//
// A run's moments have closed forms (as cpu.rs's Blob::add_run), computed
// exactly in 64 bits from 32-bit words: cell coordinates are below 2^16,
// so every product of two of them fits 32 bits and each moment of a run
// fits 64. Records accumulate with 32-bit atomics: each addition to a low
// word detects its own wrap and carries into the high word, which keeps
// the 64-bit sum exact under any interleaving.

@group(0) @binding(0) var<storage, read> cameras: array<Camera>;
@group(0) @binding(1) var<storage, read> planes: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> runs: array<vec2<u32>>;
@group(0) @binding(3) var<storage, read> parent: array<u32>;
@group(0) @binding(4) var<storage, read> chunk_runs: array<u32>;
@group(0) @binding(5) var<storage, read> blob_of_slot: array<u32>;
@group(0) @binding(6) var<storage, read_write> blobs: array<atomic<u32>>;

// x * b modulo 2^64, x as (low, high).
fn mul_64_32(x: vec2<u32>, b: u32) -> vec2<u32> {
    let low = mul_wide(x.x, b);
    return vec2<u32>(low.x, low.y + x.y * b);
}

fn atomic_add_64(word: u32, value: vec2<u32>) {
    let old = atomicAdd(&blobs[word], value.x);
    let carry = select(0u, 1u, old + value.x < old);
    // A chunk's moments rarely reach the high word: adding 0 is no add,
    // and skipping it halves the atomics (each costs, contended or on a
    // CPU driver).
    if value.y + carry != 0u {
        atomicAdd(&blobs[word + 1u], value.y + carry);
    }
}

// Whether the first run of `chunk` continues the last run of the chunk to
// its left (counted there).
fn continues_from_left(chunk: Chunk, run: vec2<u32>) -> bool {
    if chunk.column == 0u || run_x_first(run) != chunk.first_cell {
        return false;
    }
    let left_count = chunk_runs[chunk.index - 1u];
    if left_count == 0u {
        return false;
    }
    let left = runs[chunk.slot_base - CELLS_PER_CHUNK + left_count - 1u];
    return left.y == run.y && run_x_last(left) + 1u == chunk.first_cell;
}

// The last cell of the row run that `run`, the last of `chunk`, starts:
// through the chunks to the right whose first run continues it.
fn run_end(chunk: Chunk, run: vec2<u32>) -> u32 {
    var last = run_x_last(run);
    let chunks_per_row = cameras[chunk.camera].chunks_per_row;
    var column = chunk.column + 1u;
    var index = chunk.index + 1u;
    var slot = chunk.slot_base + CELLS_PER_CHUNK;
    loop {
        if column >= chunks_per_row || last + 1u != column * CELLS_PER_CHUNK || chunk_runs[index] == 0u {
            break;
        }
        let next = runs[slot];
        if next.y != run.y || run_x_first(next) != last + 1u {
            break;
        }
        last = run_x_last(next);
        column += 1u;
        index += 1u;
        slot += CELLS_PER_CHUNK;
    }
    return last;
}

@compute @workgroup_size(CHUNKS_PER_WORKGROUP)
fn accumulate(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let entry = entry_index(group, groups, lane);
    if entry >= planes[0].x {
        return;
    }
    let chunk = chunk_of(planes[1u + entry * ENTRY_VEC4S]);
    let count = chunk_runs[chunk.index];
    let capacity = arrayLength(&blobs) / RECORD_WORDS;
    for (var k = 0u; k < count; k += 1u) {
        let slot = chunk.slot_base + k;
        let run = runs[slot];
        if k == 0u && continues_from_left(chunk, run) {
            continue;
        }
        // Kernel 3 left every run pointing at its root.
        let blob = blob_of_slot[parent[slot]];
        if blob >= capacity {
            continue;
        }
        let a = run_x_first(run);
        let b = select(run_x_last(run), run_end(chunk, run), k + 1u == count);
        let n = b - a + 1u;
        let y = chunk.row;
        // n (a + b) is even: n is odd only when a + b is.
        let sum_x = mul_wide(n, a + b);
        let sum_x_half = vec2<u32>((sum_x.x >> 1u) | (sum_x.y << 31u), sum_x.y >> 1u);
        // Sum of (a + i)^2, i < n: n a^2 + a n (n - 1) + (n - 1) n (2n - 1) / 6,
        // the last with its factors 2 and 3 divided out before multiplying.
        var f0 = n - 1u;
        var f1 = n;
        var f2 = 2u * n - 1u;
        if (f0 & 1u) == 0u { f0 = f0 >> 1u; } else { f1 = f1 >> 1u; }
        if f0 % 3u == 0u { f0 = f0 / 3u; } else if f1 % 3u == 0u { f1 = f1 / 3u; } else { f2 = f2 / 3u; }
        let sum_i2 = mul_64_32(mul_wide(f0, f1), f2);
        let sum_xx = add_64(add_64(mul_wide(n, a * a), mul_wide(a, n * (n - 1u))), sum_i2);

        let record = blob * RECORD_WORDS;
        atomicMin(&blobs[record + RECORD_X_MIN], a);
        atomicMax(&blobs[record + RECORD_X_MAX], b);
        atomicMax(&blobs[record + RECORD_Y_MAX], y);
        atomic_add_64(record + RECORD_MOMENTS, vec2<u32>(n, 0u));
        atomic_add_64(record + RECORD_MOMENTS + 2u, sum_x_half);
        atomic_add_64(record + RECORD_MOMENTS + 4u, mul_wide(n, y));
        atomic_add_64(record + RECORD_MOMENTS + 6u, sum_xx);
        atomic_add_64(record + RECORD_MOMENTS + 8u, mul_64_32(sum_x_half, y));
        atomic_add_64(record + RECORD_MOMENTS + 10u, mul_wide(n, y * y));
    }
}
