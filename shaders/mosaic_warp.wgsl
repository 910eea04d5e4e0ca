// The mosaic warp through the precomputed table: every camera of a frame
// set in one dispatch, one invocation per four output bytes (a word of the
// Y plane, or a word of both U and V). The contract, and the CPU reference
// that this equals byte for byte, are pipeline/src/mosaic/table.rs.

struct Params {
    // Words of the Y output (its samples / 4: the mosaic's sides are even).
    luma_words: u32,
    // Words of each chroma output plane, the last maybe partial.
    chroma_words: u32,
    chroma_samples: u32,
    // Mosaic width, luma samples (for the background's checker).
    width: u32,
    // First output word of the U and of the V plane.
    u_word: u32,
    v_word: u32,
    // Invocations dispatched: each takes the words this far apart.
    invocations: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Per camera (the table's index; 255 is no camera): luma's plane offset
// in the packed buffer (bytes), row length, gain about black (1/256), and
// whether it has a frame in this set. Uniform, one vec4 a tap: lavapipe
// pays for every storage load the tap's camera indexes (its fields read
// one by one from storage took 39 to 40 ms a default-scene mosaic, these
// 26 to 28).
@group(0) @binding(1) var<uniform> luma_cams: array<vec4<u32>, 256>;
// Three words per sample (tap A's position, tap B's, the mix), luma
// samples first, then chroma.
@group(0) @binding(2) var<storage, read> taps: array<u32>;
@group(0) @binding(3) var<storage, read> planes: array<u32>;
@group(0) @binding(4) var<storage, read_write> output: array<u32>;
// Per camera: the U and V planes' offsets, their row length, and whether
// it has a frame with its Cb and Cr offsets (bits 8 to 15 and 16 to 23,
// each + 128).
@group(0) @binding(5) var<uniform> chroma_cams: array<vec4<u32>, 256>;

const NO_CAMERA: u32 = 255u;
// No value: the camera is absent.
const NONE: u32 = 0xffffffffu;

fn plane_byte(offset: u32) -> u32 {
    return (planes[offset >> 2u] >> ((offset & 3u) * 8u)) & 0xffu;
}

// Bilinear sample at a 1/16-sample position, 1/256 levels. A zero
// fraction reads no neighbour.
fn sample_q8(base: u32, stride: u32, at: u32) -> u32 {
    let x = at & 0xffffu;
    let y = at >> 16u;
    let fx = x & 15u;
    let fy = y & 15u;
    let i = base + (y >> 4u) * stride + (x >> 4u);
    if (fx | fy) == 0u {
        // A whole sample: one read (most of a mosaic coarser than its cameras).
        return plane_byte(i) << 8u;
    }
    let right = select(0u, 1u, fx != 0u);
    let down = select(0u, stride, fy != 0u);
    let top = plane_byte(i) * (16u - fx) + plane_byte(i + right) * fx;
    let bottom = plane_byte(i + down) * (16u - fx) + plane_byte(i + down + right) * fx;
    return top * (16u - fy) + bottom * fy;
}

fn luma_gain(gain: u32, v: u32) -> u32 {
    let black = 4096;
    return u32(clamp(black + (((i32(v) - black) * i32(gain)) >> 8u), 0, 65280));
}

fn chroma_offset(offset: i32, v: u32) -> u32 {
    return u32(clamp(i32(v) + offset * 256, 0, 65280));
}

fn blend(a: u32, b: u32, weight_a: u32) -> u32 {
    if a != NONE && b != NONE {
        return (a * weight_a + b * (256u - weight_a) + 32768u) >> 16u;
    }
    if a != NONE {
        return (a + 128u) >> 8u;
    }
    if b != NONE {
        return (b + 128u) >> 8u;
    }
    return NONE;
}

fn luma_value(s: u32) -> u32 {
    let t = 3u * s;
    let mix = taps[t + 2u];
    let ca = mix & 0xffu;
    let cb = (mix >> 8u) & 0xffu;
    var a = NONE;
    var b = NONE;
    if ca != NO_CAMERA {
        let cam = luma_cams[ca];
        if cam.w != 0u {
            a = luma_gain(cam.z, sample_q8(cam.x, cam.y, taps[t]));
        }
    }
    if cb != NO_CAMERA {
        let cam = luma_cams[cb];
        if cam.w != 0u {
            b = luma_gain(cam.z, sample_q8(cam.x, cam.y, taps[t + 1u]));
        }
    }
    let v = blend(a, b, mix >> 16u);
    if v != NONE {
        return v;
    }
    // The background: a dim checker of 8-sample squares.
    let col = s % params.width;
    let row = s / params.width;
    return select(48u, 40u, ((col / 8u) + (row / 8u)) % 2u == 0u);
}

// A camera's corrected (Cb, Cr) at a chroma position, from its
// chroma_cams entry.
fn chroma_pair(cam: vec4<u32>, at: u32) -> vec2<u32> {
    let cb = i32((cam.w >> 8u) & 0xffu) - 128;
    let cr = i32((cam.w >> 16u) & 0xffu) - 128;
    return vec2<u32>(
        chroma_offset(cb, sample_q8(cam.x, cam.z, at)),
        chroma_offset(cr, sample_q8(cam.y, cam.z, at)),
    );
}

// (Cb, Cr) of chroma sample s.
fn chroma_value(s: u32) -> vec2<u32> {
    let t = 3u * (4u * params.luma_words + s);
    let mix = taps[t + 2u];
    let ca = mix & 0xffu;
    let cb = (mix >> 8u) & 0xffu;
    var a = vec2<u32>(NONE, NONE);
    var b = vec2<u32>(NONE, NONE);
    if ca != NO_CAMERA {
        let cam = chroma_cams[ca];
        if (cam.w & 0xffu) != 0u {
            a = chroma_pair(cam, taps[t]);
        }
    }
    if cb != NO_CAMERA {
        let cam = chroma_cams[cb];
        if (cam.w & 0xffu) != 0u {
            b = chroma_pair(cam, taps[t + 1u]);
        }
    }
    let wa = mix >> 16u;
    let u = blend(a.x, b.x, wa);
    let v = blend(a.y, b.y, wa);
    return vec2<u32>(select(u, 128u, u == NONE), select(v, 128u, v == NONE));
}

fn luma_word(k: u32) {
    var word = 0u;
    for (var i = 0u; i < 4u; i++) {
        word |= luma_value(4u * k + i) << (8u * i);
    }
    output[k] = word;
}

fn chroma_words(j: u32) {
    var u = 0u;
    var v = 0u;
    for (var i = 0u; i < 4u; i++) {
        let s = 4u * j + i;
        if s < params.chroma_samples {
            let c = chroma_value(s);
            u |= c.x << (8u * i);
            v |= c.y << (8u * i);
        }
    }
    output[params.u_word + j] = u;
    output[params.v_word + j] = v;
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    // Y words first, then the chroma words (a U and a V word each).
    let words = params.luma_words + params.chroma_words;
    for (var k = id.x; k < words; k += params.invocations) {
        if k < params.luma_words {
            luma_word(k);
        } else {
            chroma_words(k - params.luma_words);
        }
    }
}
