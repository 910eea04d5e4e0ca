//! The floor's look as a function of the world point: mid grey concrete
//! with low-frequency brightness variation, faint tiles (each a little
//! lighter or darker, darker joints between them), palette-coloured tape
//! lanes, and a darker surround beyond the floor's extent.
//!
//! [`FloorLook::sample`] also returns a label of the discrete features
//! (joint, tape, outside) so the renderer can find the pixels whose
//! footprint straddles an edge and supersample only those.

use crate::sim::scene::FloorSpec;
use crate::stitching::rig::Colour;

/// Label bit: on a tile joint.
const JOINT: u8 = 1;
/// Label bit: beyond the floor's extent.
const OUTSIDE: u8 = 4;
/// Labels from this value on: on tape lane `label - TAPE`.
const TAPE: u8 = 8;

#[derive(Debug, Clone)]
struct Tape {
    from: [f32; 2],
    dir: [f32; 2],
    length: f32,
    half_width: f32,
    colour: [f32; 3],
}

/// A floor, ready to sample.
#[derive(Debug, Clone)]
pub struct FloorLook {
    size: [f32; 2],
    base: [f32; 3],
    variation: f32,
    tile: f32,
    joint_half_width: f32,
    joint_darkening: f32,
    tapes: Vec<Tape>,
    seed: u32,
}

impl FloorLook {
    /// The floor of a validated scene; `seed` varies the concrete's texture.
    pub fn new(spec: &FloorSpec, seed: u64) -> Self {
        let tapes = spec
            .tapes
            .iter()
            .map(|tape| {
                let (dx, dy) = (tape.to_m[0] - tape.from_m[0], tape.to_m[1] - tape.from_m[1]);
                let length = dx.hypot(dy);
                let dir = if length > 0.0 { [dx / length, dy / length] } else { [1.0, 0.0] };
                let colour = Colour::from_letter(tape.colour).unwrap_or(Colour::Yellow);
                Tape {
                    from: [tape.from_m[0] as f32, tape.from_m[1] as f32],
                    dir: [dir[0] as f32, dir[1] as f32],
                    length: length as f32,
                    half_width: (tape.width_m / 2.0) as f32,
                    colour: colour.print_srgb().map(f32::from),
                }
            })
            .collect();
        Self {
            size: [spec.size_m[0] as f32, spec.size_m[1] as f32],
            base: spec.colour.map(f32::from),
            variation: spec.variation as f32,
            tile: spec.tile_m as f32,
            joint_half_width: (spec.joint_width_m / 2.0) as f32,
            joint_darkening: spec.joint_darkening as f32,
            tapes,
            seed: (seed ^ (seed >> 32)) as u32,
        }
    }

    /// Colour (8-bit sRGB scale, unclamped) and feature label at world (x, y).
    pub fn sample(&self, x: f32, y: f32) -> ([f32; 3], u8) {
        for (i, tape) in self.tapes.iter().enumerate() {
            let (rx, ry) = (x - tape.from[0], y - tape.from[1]);
            let along = rx * tape.dir[0] + ry * tape.dir[1];
            let across = (rx * tape.dir[1] - ry * tape.dir[0]).abs();
            if across <= tape.half_width && (0.0..=tape.length).contains(&along) {
                return (tape.colour, TAPE + i.min(200) as u8);
            }
        }
        // Octaves of value noise: metre-scale stains down to coarse grain.
        let mut shade = 0.0;
        for (wavelength, amplitude, salt) in
            [(3.1f32, 0.5f32, 1u32), (0.97, 0.3, 2), (0.29, 0.14, 3), (0.07, 0.06, 4)]
        {
            shade += amplitude
                * value_noise(x / wavelength, y / wavelength, self.seed.wrapping_add(salt));
        }
        let mut factor = 1.0 + self.variation * shade;
        let mut label = 0;
        if self.tile > 0.0 {
            let (tx, ty) = ((x / self.tile).floor(), (y / self.tile).floor());
            // Each tile a shade of its own, a third of the stain amplitude.
            factor *=
                1.0 + self.variation / 3.0 * hash(tx as i32, ty as i32, self.seed.wrapping_add(9));
            let (fx, fy) = (x - tx * self.tile, y - ty * self.tile);
            let distance = fx.min(self.tile - fx).min(fy).min(self.tile - fy);
            if distance <= self.joint_half_width {
                factor *= 1.0 - self.joint_darkening;
                label |= JOINT;
            }
        }
        if !(0.0..=self.size[0]).contains(&x) || !(0.0..=self.size[1]).contains(&y) {
            factor *= 0.55;
            label |= OUTSIDE;
        }
        (self.base.map(|c| c * factor), label)
    }
}

/// Hash of a lattice point to [-1, 1].
fn hash(ix: i32, iy: i32, seed: u32) -> f32 {
    let mut h = (ix as u32).wrapping_mul(0x8da6_b343)
        ^ (iy as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^= h >> 15;
    (h >> 8) as f32 * (2.0 / (1u32 << 24) as f32) - 1.0
}

/// Smoothly interpolated lattice noise in [-1, 1].
fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (ix, iy) = (x0 as i32, y0 as i32);
    let top = hash(ix, iy, seed) + sx * (hash(ix + 1, iy, seed) - hash(ix, iy, seed));
    let bottom =
        hash(ix, iy + 1, seed) + sx * (hash(ix + 1, iy + 1, seed) - hash(ix, iy + 1, seed));
    top + sy * (bottom - top)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::TapeSpec;

    fn floor() -> FloorLook {
        let spec = FloorSpec {
            tapes: vec![TapeSpec {
                from_m: [0.0, 1.0],
                to_m: [4.0, 1.0],
                width_m: 0.05,
                colour: 'Y',
            }],
            ..FloorSpec::default()
        };
        FloorLook::new(&spec, 1)
    }

    #[test]
    fn tape_is_the_palette_yellow_and_exactly_as_wide_as_specified() {
        let floor = floor();
        assert_eq!(floor.sample(2.0, 1.02), ([220.0, 220.0, 35.0], TAPE));
        assert_eq!(floor.sample(2.0, 0.98).1, TAPE);
        assert_ne!(floor.sample(2.0, 1.03).1, TAPE);
        assert_ne!(floor.sample(4.01, 1.0).1, TAPE);
    }

    #[test]
    fn concrete_is_mid_grey_with_mild_variation() {
        let floor = floor();
        let mut lo = f32::MAX;
        let mut hi = f32::MIN;
        for i in 0..200 {
            for j in 0..100 {
                let (c, label) = floor.sample(0.013 + i as f32 * 0.029, 2.0 + j as f32 * 0.019);
                if label == 0 {
                    lo = lo.min(c[0]);
                    hi = hi.max(c[0]);
                }
            }
        }
        assert!(lo > 100.0 && hi < 156.0 && hi - lo > 5.0, "{lo}..{hi}");
    }

    #[test]
    fn joints_and_outside_are_darker() {
        let floor = floor();
        let (joint, label) = floor.sample(0.6, 2.3);
        assert_eq!(label, JOINT);
        let (tile, _) = floor.sample(0.6 + 0.01, 2.3);
        assert!(joint[0] < tile[0]);
        let (outside, label) = floor.sample(-0.5, 2.3);
        assert_eq!(label & OUTSIDE, OUTSIDE);
        assert!(outside[0] < 90.0);
    }

    #[test]
    fn value_noise_is_continuous_and_bounded() {
        let mut last = value_noise(0.0, 0.3, 5);
        for k in 1..10_000 {
            let v = value_noise(k as f32 * 0.001, 0.3, 5);
            assert!(v.abs() <= 1.0 && (v - last).abs() < 0.01);
            last = v;
        }
    }
}
