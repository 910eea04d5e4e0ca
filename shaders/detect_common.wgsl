// Shared by the detection kernels: prepended to each of
// detect_classify_runs.wgsl, detect_merge_runs.wgsl, detect_roots.wgsl and
// detect_accumulate.wgsl when they are compiled (WGSL has no include).
//
// Work layout: one invocation per cell row of one camera, workgroup_id.y is
// the camera. Each invocation walks its row run by run, so the per-invocation
// cost of a CPU driver (lavapipe) is paid per row, not per cell.
//
// Run slots: camera c's row r owns slots slot_offset + r * cell_width + k,
// k < row_runs[row_offset + r], its runs left to right. Slot order is raster
// order of runs, so the smallest slot of a component is its first run, the
// root union-find keeps and the blob order of the CPU backend.

// One camera of the frame set; `Camera` in detect/gpu/layout.rs.
struct Camera {
    cell_width: u32,
    cell_height: u32,
    // 16-cell chunks per row: chroma rows are this many vec4<u32>, luma
    // rows twice as many (32 bytes of luma per chunk).
    chunks_per_row: u32,
    // vec4<u32> index of the luma plane's first row in `planes`.
    y_offset: u32,
    u_offset: u32,
    v_offset: u32,
    // First run slot (cells of the cameras before this one).
    slot_offset: u32,
    // First row of this camera in `row_runs` (rows of the cameras before).
    row_offset: u32,
}

// A run: x_first | x_last << 16, class.
const RUN_X_MASK: u32 = 0xFFFFu;

// Invocations (cell rows) per workgroup; ROWS_PER_WORKGROUP in layout.rs.
const ROWS_PER_WORKGROUP: u32 = 16u;

// A blob record, RECORD_WORDS u32 words (layout.rs reads them back):
// first slot, class, x_min, x_max, y_min, y_max, then m00, m10, m01, m20,
// m11, m02 as (low, high) word pairs.
const RECORD_WORDS: u32 = 18u;
const RECORD_FIRST_SLOT: u32 = 0u;
const RECORD_CLASS: u32 = 1u;
const RECORD_X_MIN: u32 = 2u;
const RECORD_X_MAX: u32 = 3u;
const RECORD_Y_MIN: u32 = 4u;
const RECORD_Y_MAX: u32 = 5u;
const RECORD_MOMENTS: u32 = 6u;

fn run_x_first(run: vec2<u32>) -> u32 {
    return run.x & RUN_X_MASK;
}

fn run_x_last(run: vec2<u32>) -> u32 {
    return run.x >> 16u;
}
