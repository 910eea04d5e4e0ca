// 64-bit unsigned arithmetic on (low, high) 32-bit words, for the kernels
// that sum moments exactly (accumulate, sub-cell).

// a * b as (low, high) words.
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let a_lo = a & 0xFFFFu;
    let a_hi = a >> 16u;
    let b_lo = b & 0xFFFFu;
    let b_hi = b >> 16u;
    let ll = a_lo * b_lo;
    let lh = a_lo * b_hi;
    let hl = a_hi * b_lo;
    let middle = (ll >> 16u) + (lh & 0xFFFFu) + (hl & 0xFFFFu);
    let low = (ll & 0xFFFFu) | (middle << 16u);
    let high = a_hi * b_hi + (lh >> 16u) + (hl >> 16u) + (middle >> 16u);
    return vec2<u32>(low, high);
}

fn add_64(x: vec2<u32>, y: vec2<u32>) -> vec2<u32> {
    let low = x.x + y.x;
    return vec2<u32>(low, x.y + y.y + select(0u, 1u, low < x.x));
}
