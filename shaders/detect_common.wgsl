// Shared by the detection kernels: prepended to each of
// detect_classify_runs.wgsl, detect_merge_runs.wgsl, detect_roots.wgsl and
// detect_accumulate.wgsl when they are compiled (WGSL has no include).
//
// Work layout: one invocation per uploaded chunk (16 cells of one cell row
// of one camera), 64 to a workgroup. The host uploads only the chunks whose
// chroma may colour a cell; every other chunk is floor (class 0) and has no
// invocation. Each invocation walks its chunk run by run.
//
// Run slots: the runs of a chunk are its cells' runs of equal non-zero
// class, cut at the chunk's edges. Chunk (row r, column c) of a camera owns
// slots slot_offset + r * cell_width + 16 c + k, k < chunk_runs[chunk], its
// runs left to right. Slot order is raster order of runs, so the smallest
// slot of a component is its first run, the root union-find keeps and the
// blob order of the CPU backend.

// One camera of the frame set; `Camera` in detect/gpu/layout.rs.
struct Camera {
    cell_width: u32,
    cell_height: u32,
    // 16-cell chunks per row.
    chunks_per_row: u32,
    // Index of the camera's first chunk in `chunk_runs`.
    chunk_offset: u32,
    // First run slot (cells of the cameras before this one).
    slot_offset: u32,
}

// `planes` holds the chunk count in its first vec4, then ENTRY_VEC4S per
// uploaded chunk: header, U, V, the top luma row's two, the bottom's two.
// The header (layout.rs's chunk_entry) is the chunk's first run slot, its
// index in `chunk_runs`, row | column << 16 | (cells - 1) << 28 and its
// camera | colour table << 28 (the camera's colour standard's table), so that most kernels need not read `cameras` at all (on a CPU
// driver every load of every invocation costs).
const ENTRY_VEC4S: u32 = 7u;

// An uploaded chunk: where it is, and its first run slot.
struct Chunk {
    camera: u32,
    // Which of the colour tables classifies it.
    table: u32,
    row: u32,
    column: u32,
    // Cells of the chunk inside the row: 16 but at a short row end.
    cells: u32,
    index: u32,
    first_cell: u32,
    slot_base: u32,
}

// Invocations (chunks) per workgroup; CHUNKS_PER_WORKGROUP in layout.rs.
const CHUNKS_PER_WORKGROUP: u32 = 64u;

const CELLS_PER_CHUNK: u32 = 16u;

// The uploaded chunk an invocation works on: workgroups are numbered
// row-major over x then y (the host splits large dispatches over y).
fn entry_index(group: vec3<u32>, groups: vec3<u32>, lane: u32) -> u32 {
    return (group.y * groups.x + group.x) * CHUNKS_PER_WORKGROUP + lane;
}

fn chunk_of(header: vec4<u32>) -> Chunk {
    let column = (header.z >> 16u) & 0xFFFu;
    let cells = (header.z >> 28u) + 1u;
    return Chunk(header.w & 0x0FFFFFFFu, header.w >> 28u, header.z & 0xFFFFu, column, cells, header.y, column * CELLS_PER_CHUNK, header.x);
}

// A run: x_first | x_last << 16, class.
const RUN_X_MASK: u32 = 0xFFFFu;

// A blob record, RECORD_WORDS u32 words (layout.rs reads them back):
// first slot, class, x_min, x_max, y_min, y_max, then m00, m10, m01, m20,
// m11, m02 as (low, high) word pairs; then the sub-cell level sums (fg
// sum, fg count, darkest and brightest margin sample: subcell.rs,
// LevelSums), the six sub-cell corrections as (low, high) pairs
// (detect_subcell.wgsl), the chroma sums (interior U, V; margin U, V
// and sample count) and a word of padding (readback offsets are multiples
// of 8 bytes).
const RECORD_WORDS: u32 = 40u;
const RECORD_FIRST_SLOT: u32 = 0u;
const RECORD_CLASS: u32 = 1u;
const RECORD_X_MIN: u32 = 2u;
const RECORD_X_MAX: u32 = 3u;
const RECORD_Y_MIN: u32 = 4u;
const RECORD_Y_MAX: u32 = 5u;
const RECORD_MOMENTS: u32 = 6u;
const RECORD_LEVELS: u32 = 18u;
const RECORD_FINE: u32 = 22u;
const RECORD_CHROMA: u32 = 34u;

fn run_x_first(run: vec2<u32>) -> u32 {
    return run.x & RUN_X_MASK;
}

fn run_x_last(run: vec2<u32>) -> u32 {
    return run.x >> 16u;
}
