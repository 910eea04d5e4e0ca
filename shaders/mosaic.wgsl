// Floor mosaic warp: one invocation per mosaic pixel, every camera in one
// dispatch. Contract (pipeline/src/mosaic/mod.rs, mirrored by the CPU
// reference in pipeline/src/mosaic/cpu.rs):
// - mosaic pixel (col, row) -> normalised image point through the camera's
//   3x3 homography (third coordinate = depth, must be > 0), refused beyond
//   the lens domain (squared radius > max_radius2), then plumb_bob and K;
// - feather weight = distance of the raw pixel to the image border (outer
//   pixel edges), refused when not > 0;
// - bilinear, clamp to edge: luma at full resolution, chroma at half with
//   chroma sample (i, j) centred on luma (2i + 0.5, 2j + 0.5);
// - Y, Cb, Cr averaged with the normalised weights, then BT.601 limited
//   range to RGB, rounded half up; packed R | G << 8 | B << 16 | A << 24
//   with A = 255; a pixel no camera sees is 0 (black, alpha 0).

struct MosaicParams {
    width: u32,
    height: u32,
    camera_count: u32,
    _pad: u32,
}

// One camera; must match GpuCameraParams in pipeline/src/mosaic/params.rs.
struct CameraParams {
    // normalised_from_mosaic, row-major.
    h00: f32, h01: f32, h02: f32,
    h10: f32, h11: f32, h12: f32,
    h20: f32, h21: f32, h22: f32,
    fx: f32, skew: f32, cx: f32, fy: f32, cy: f32,
    k1: f32, k2: f32, p1: f32, p2: f32, k3: f32,
    max_radius2: f32,
    width: u32,
    height: u32,
    // Byte offsets of the tightly packed planes in `planes`.
    y_offset: u32,
    u_offset: u32,
    v_offset: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: MosaicParams;
@group(0) @binding(1) var<storage, read> cameras: array<CameraParams>;
@group(0) @binding(2) var<storage, read> planes: array<u32>;
@group(0) @binding(3) var<storage, read_write> mosaic: array<u32>;

fn load_byte(offset: u32) -> f32 {
    let word = planes[offset >> 2u];
    return f32((word >> ((offset & 3u) * 8u)) & 0xffu);
}

// Bilinear sample of a w x h plane at (x, y), clamped to the edge samples.
fn bilinear(base: u32, w: u32, h: u32, x: f32, y: f32) -> f32 {
    let xc = clamp(x, 0.0, f32(w - 1u));
    let yc = clamp(y, 0.0, f32(h - 1u));
    let x0 = u32(floor(xc));
    let y0 = u32(floor(yc));
    let x1 = min(x0 + 1u, w - 1u);
    let y1 = min(y0 + 1u, h - 1u);
    let fx = xc - f32(x0);
    let fy = yc - f32(y0);
    let top = mix(load_byte(base + y0 * w + x0), load_byte(base + y0 * w + x1), fx);
    let bottom = mix(load_byte(base + y1 * w + x0), load_byte(base + y1 * w + x1), fx);
    return mix(top, bottom, fy);
}

fn to_level(x: f32) -> u32 {
    return u32(clamp(floor(x + 0.5), 0.0, 255.0));
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let index = id.y * params.width + id.x;
    if (id.x >= params.width || id.y >= params.height || index >= arrayLength(&mosaic)) {
        return;
    }
    let col = f32(id.x);
    let row = f32(id.y);
    var weight_sum = 0.0;
    var yuv_sum = vec3<f32>(0.0);
    let camera_count = min(params.camera_count, arrayLength(&cameras));
    for (var c = 0u; c < camera_count; c++) {
        let cam = cameras[c];
        let depth = cam.h20 * col + cam.h21 * row + cam.h22;
        if (!(depth > 0.0)) {
            continue;
        }
        let x = (cam.h00 * col + cam.h01 * row + cam.h02) / depth;
        let y = (cam.h10 * col + cam.h11 * row + cam.h12) / depth;
        let r2 = x * x + y * y;
        if (!(r2 <= cam.max_radius2)) {
            continue;
        }
        let radial = 1.0 + r2 * (cam.k1 + r2 * (cam.k2 + r2 * cam.k3));
        let xd = x * radial + 2.0 * cam.p1 * x * y + cam.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + cam.p1 * (r2 + 2.0 * y * y) + 2.0 * cam.p2 * x * y;
        let u = cam.fx * xd + cam.skew * yd + cam.cx;
        let v = cam.fy * yd + cam.cy;
        let w = f32(cam.width);
        let h = f32(cam.height);
        let weight = min(min(u + 0.5, w - 0.5 - u), min(v + 0.5, h - 0.5 - v));
        if (!(weight > 0.0)) {
            continue;
        }
        let cw = cam.width / 2u;
        let ch = cam.height / 2u;
        let luma = bilinear(cam.y_offset, cam.width, cam.height, u, v);
        let uc = (u - 0.5) * 0.5;
        let vc = (v - 0.5) * 0.5;
        let cb = bilinear(cam.u_offset, cw, ch, uc, vc);
        let cr = bilinear(cam.v_offset, cw, ch, uc, vc);
        weight_sum += weight;
        yuv_sum += weight * vec3<f32>(luma, cb, cr);
    }
    if (!(weight_sum > 0.0)) {
        mosaic[index] = 0u;
        return;
    }
    let yuv = yuv_sum / weight_sum;
    let luma = (yuv.x - 16.0) * (255.0 / 219.0);
    let cb = (yuv.y - 128.0) * (255.0 / 224.0);
    let cr = (yuv.z - 128.0) * (255.0 / 224.0);
    let r = to_level(luma + 1.402 * cr);
    let g = to_level(luma - 0.344136 * cb - 0.714136 * cr);
    let b = to_level(luma + 1.772 * cb);
    mosaic[index] = r | (g << 8u) | (b << 16u) | (255u << 24u);
}
