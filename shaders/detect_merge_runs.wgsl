// Kernel 2 of 4: join each run of an uploaded chunk with the runs of the
// same class touching it (8-connectivity: column spans overlap or meet at a
// corner): the run ending at the chunk's left edge in the same row, and
// runs of the three chunks above. Lock-free union-find on run slots.
//
// Union is Playne and Hawick's (2018): link the larger root below the
// smaller with atomicMin and retry from whatever root won a race. Every
// link points to a smaller slot, so each tree's root is its smallest slot.
// Chunks not uploaded have no runs: their count stays cleared to 0.

@group(0) @binding(0) var<storage, read> cameras: array<Camera>;
@group(0) @binding(1) var<storage, read> planes: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read> runs: array<vec2<u32>>;
// binding 3, `parent`, and `find_root`: detect_union_find.wgsl.
@group(0) @binding(4) var<storage, read> chunk_runs: array<u32>;

fn union_runs(first: u32, second: u32) {
    var a = first;
    var b = second;
    loop {
        a = find_root(a);
        b = find_root(b);
        if a == b {
            break;
        }
        let low = min(a, b);
        let high = max(a, b);
        // `high` was a root when found; if still, it now hangs below `low`.
        let old = atomicMin(&parent[high], low);
        if old == high {
            break;
        }
        // Someone linked `high` first: join their root with `low` instead.
        a = low;
        b = old;
    }
}

// Joins slots `a` and `b` if their runs have one class and `a`'s ends
// right before `b`'s starts, corner to corner or side by side.
fn union_if_adjacent(a: u32, b: u32) {
    if runs[a].y == runs[b].y && run_x_last(runs[a]) + 1u == run_x_first(runs[b]) {
        union_runs(a, b);
    }
}

// Joins the runs of a chunk with those of the chunk above it, as cpu.rs's
// join_with_previous, flattened into one loop: `first` is the first run
// above not entirely left of run `here`, `above` scans from it while runs
// above still start within reach.
fn merge_with_above(here_base: u32, here_count: u32, above_base: u32, above_count: u32) {
    var here = 0u;
    var first = 0u;
    var above = 0u;
    loop {
        if here >= here_count {
            break;
        }
        let run = runs[here_base + here];
        var next_here = true;
        if above < above_count {
            let candidate = runs[above_base + above];
            if run_x_last(candidate) + 1u < run_x_first(run) {
                above += 1u;
                first = above;
                next_here = false;
            } else if run_x_first(candidate) <= run_x_last(run) + 1u {
                if candidate.y == run.y {
                    union_runs(above_base + above, here_base + here);
                }
                above += 1u;
                next_here = false;
            }
        }
        if next_here {
            here += 1u;
            above = first;
        }
    }
}

@compute @workgroup_size(CHUNKS_PER_WORKGROUP)
fn merge_runs(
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
    if count == 0u {
        return;
    }
    let here_first = chunk.slot_base;
    let here_last = chunk.slot_base + count - 1u;
    // Neighbour chunks' slots start 16 slots (cells) apart in a row.
    let has_left = chunk.column > 0u;
    let camera = cameras[chunk.camera];
    let has_right = chunk.column + 1u < camera.chunks_per_row;
    if has_left {
        let left_count = chunk_runs[chunk.index - 1u];
        if left_count > 0u {
            union_if_adjacent(here_first - CELLS_PER_CHUNK + left_count - 1u, here_first);
        }
    }
    if chunk.row == 0u {
        return;
    }
    let above = chunk.index - camera.chunks_per_row;
    let above_base = chunk.slot_base - camera.cell_width;
    merge_with_above(chunk.slot_base, count, above_base, chunk_runs[above]);
    // Corners across the chunk's edges: the last run above-left against
    // this chunk's first, this chunk's last against the first above-right.
    if has_left {
        let left_count = chunk_runs[above - 1u];
        if left_count > 0u {
            union_if_adjacent(above_base - CELLS_PER_CHUNK + left_count - 1u, here_first);
        }
    }
    if has_right && chunk_runs[above + 1u] > 0u {
        union_if_adjacent(here_last, above_base + CELLS_PER_CHUNK);
    }
}
