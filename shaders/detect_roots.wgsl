// Kernel 3 of 4: point every run of an uploaded chunk straight at its
// root, and give each root (one per blob) a record in the compacted blob
// table.
//
// Runs whose parent is themselves are roots: each takes the next record
// from `blob_count` and initialises it. The record's index is kept in
// `blob_of_slot` for kernel 4. Records past the table's capacity are
// counted but not written; the host sees the count, grows the table and
// runs the frame set again.

// binding 0, `cameras`: unused, the chunk headers say enough.
@group(0) @binding(1) var<storage, read> planes: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> runs: array<vec2<u32>>;
// binding 3, `parent`, and `find_root`: detect_union_find.wgsl.
@group(0) @binding(4) var<storage, read> chunk_runs: array<u32>;
@group(0) @binding(5) var<storage, read_write> blob_of_slot: array<u32>;
@group(0) @binding(6) var<storage, read_write> blobs: array<u32>;
@group(0) @binding(7) var<storage, read_write> blob_count: atomic<u32>;

@compute @workgroup_size(CHUNKS_PER_WORKGROUP)
fn roots(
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
        let root = find_root(slot);
        if root != slot {
            // Other invocations may walk through `slot` meanwhile: they
            // see either its old parent or its root, both on their path.
            atomicStore(&parent[slot], root);
            continue;
        }
        let blob = atomicAdd(&blob_count, 1u);
        blob_of_slot[slot] = blob;
        if blob >= capacity {
            continue;
        }
        let run = runs[slot];
        let record = blob * RECORD_WORDS;
        blobs[record + RECORD_FIRST_SLOT] = slot;
        blobs[record + RECORD_CLASS] = run.y;
        blobs[record + RECORD_X_MIN] = 0xFFFFFFFFu;
        blobs[record + RECORD_X_MAX] = 0u;
        blobs[record + RECORD_Y_MIN] = chunk.row;
        blobs[record + RECORD_Y_MAX] = chunk.row;
        for (var word = RECORD_MOMENTS; word < RECORD_WORDS; word += 1u) {
            blobs[record + word] = 0u;
        }
    }
}
