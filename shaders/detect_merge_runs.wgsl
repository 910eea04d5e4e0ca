// Kernel 2 of 4: join each run with the runs of the same class touching it
// in the row above (8-connectivity: column spans overlap or meet at a
// corner), by lock-free union-find on run slots.
//
// Union is Playne and Hawick's (2018): link the larger root below the
// smaller with atomicMin and retry from whatever root won a race. Every
// link points to a smaller slot, so each tree's root is its smallest slot.

@group(0) @binding(0) var<storage, read> cameras: array<Camera>;
@group(0) @binding(1) var<storage, read> runs: array<vec2<u32>>;
@group(0) @binding(2) var<storage, read> row_runs: array<u32>;
// binding 3, `parent`, and `find_root`: detect_union_find.wgsl.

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

@compute @workgroup_size(ROWS_PER_WORKGROUP)
fn merge_runs(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    let camera = cameras[group.y];
    let row = group.x * ROWS_PER_WORKGROUP + lane;
    if row == 0u || row >= camera.cell_height {
        return;
    }
    let here_base = camera.slot_offset + row * camera.cell_width;
    let above_base = here_base - camera.cell_width;
    let here_count = row_runs[camera.row_offset + row];
    let above_count = row_runs[camera.row_offset + row - 1u];

    // As cpu.rs's join_with_previous, flattened into one loop: `first` is
    // the first run above not entirely left of run `here`, `above` scans
    // from it while runs above still start within reach.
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
