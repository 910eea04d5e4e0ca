//! The GPU detection backend equals the CPU backend, blob for blob and in
//! the same order, on drawn, adversarial, random and rendered frames.
//!
//! These tests need a Vulkan adapter; `make test` installs lavapipe
//! (Mesa's Vulkan driver on the CPU).

use nadir_pipeline::detect::fixtures::FloorScene;
use nadir_pipeline::detect::gpu::GpuDetector;
use nadir_pipeline::detect::oracle::{self, frame_from_classes};
use nadir_pipeline::detect::{normalize, Blob, ColourTable, CpuLabeller};
use nadir_pipeline::frame::{OwnedYuvFrame, YuvFrame};
use nadir_pipeline::gpu::{GpuContext, GpuOptions};
use nadir_pipeline::video::yuv::ColourStandard;
use nadir_pipeline::Error;
use proptest::prelude::*;

fn detector() -> GpuDetector {
    detector_with(GpuOptions::default())
}

fn detector_with(options: GpuOptions) -> GpuDetector {
    let context = GpuContext::with_options(options).unwrap_or_else(|error| {
        panic!("the GPU tests need a Vulkan adapter; `make test` installs lavapipe: {error}")
    });
    GpuDetector::new(context, &ColourTable::default()).expect("detector builds")
}

fn cpu_blobs(table: &ColourTable, frame: &YuvFrame<'_>) -> Vec<Blob> {
    let mut blobs = Vec::new();
    CpuLabeller::new().label(table, frame, &mut blobs);
    blobs
}

/// A class image: `width * height` cells.
#[derive(Debug, Clone)]
struct Classes {
    cells: Vec<u8>,
    width: usize,
    height: usize,
}

impl Classes {
    fn new(width: usize, height: usize, mut class: impl FnMut(usize, usize) -> u8) -> Self {
        let cells = (0..width * height).map(|i| class(i % width, i / width)).collect();
        Self { cells, width, height }
    }

    fn frame(&self, table: &ColourTable) -> OwnedYuvFrame {
        frame_from_classes(table, &self.cells, self.width, self.height)
    }

    /// As [`Classes::frame`], with class 0 drawn as a noisy grey floor:
    /// chroma inside the table's grey box, which the GPU classifier skips
    /// (`frame_from_classes` draws class 0 with saturated chroma).
    fn frame_on_grey_floor(&self, table: &ColourTable) -> OwnedYuvFrame {
        let mut frame = self.frame(table);
        let width = self.width;
        for (cell, _) in self.cells.iter().enumerate().filter(|(_, &class)| class == 0) {
            let hash = (cell as u32 ^ 0x5bd1_e995).wrapping_mul(0x9E37_79B9);
            let wobble = |shift: u32, spread: u32| (hash >> shift) % (2 * spread + 1);
            frame.u[cell] = 125 + wobble(8, 3) as u8;
            frame.v[cell] = 125 + wobble(16, 3) as u8;
            let (x, y) = (cell % width, cell / width);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                frame.y[(2 * y + dy) * 2 * width + 2 * x + dx] =
                    90 + wobble(20 + dx as u32 + 2 * dy as u32, 10) as u8;
            }
            debug_assert_eq!(table.classify(100, frame.u[cell], frame.v[cell]), 0);
        }
        frame
    }
}

/// Runs all `images` as one frame set on the GPU and each on the CPU, and
/// requires identical tables; twice, on a saturated and on a grey floor.
fn assert_gpu_equals_cpu(detector: &mut GpuDetector, images: &[Classes]) {
    let table = ColourTable::default();
    let frames: Vec<OwnedYuvFrame> = images.iter().map(|image| image.frame(&table)).collect();
    assert_frames_equal(detector, &table, &frames);
    let frames: Vec<OwnedYuvFrame> =
        images.iter().map(|image| image.frame_on_grey_floor(&table)).collect();
    assert_frames_equal(detector, &table, &frames);
}

fn assert_frames_equal(detector: &mut GpuDetector, table: &ColourTable, frames: &[OwnedYuvFrame]) {
    let views: Vec<YuvFrame<'_>> = frames.iter().map(|f| f.as_frame()).collect();
    let gpu = detector.detect(&views).expect("GPU detection");
    assert_eq!(gpu.len(), frames.len());
    for (camera, (frame, gpu_blobs)) in views.iter().zip(gpu).enumerate() {
        let cpu = cpu_blobs(table, frame);
        // The contract's comparison, after normalising ...
        let (mut sorted_gpu, mut sorted_cpu) = (gpu_blobs.clone(), cpu.clone());
        normalize(&mut sorted_gpu);
        normalize(&mut sorted_cpu);
        assert_eq!(sorted_gpu, sorted_cpu, "camera {camera}: {}x{}", frame.width, frame.height);
        // ... and the stronger one this backend keeps: the same order.
        assert_eq!(gpu_blobs, cpu, "camera {camera}: blob order");
    }
}

fn spiral(size: usize) -> Classes {
    Classes { cells: oracle::spiral(size), width: size, height: size }
}

fn noise(width: usize, height: usize, density: f64, classes: u8, seed: u64) -> Classes {
    Classes { cells: oracle::noise(width, height, density, classes, seed), width, height }
}

#[test]
fn drawn_shapes_match() {
    let u_shape = Classes { cells: oracle::U_SHAPE.to_vec(), width: 5, height: 4 };
    let mut detector = detector();
    assert_gpu_equals_cpu(&mut detector, &[u_shape]);
    let single = Classes { cells: vec![3], width: 1, height: 1 };
    let empty = Classes { cells: vec![0; 6], width: 3, height: 2 };
    assert_gpu_equals_cpu(&mut detector, &[single, empty]);
    // No cameras at all: no tables.
    assert_eq!(detector.detect(&[]).unwrap(), Vec::<Vec<Blob>>::new());
}

#[test]
fn adversarial_shapes_match() {
    let (w, h) = (77, 53);
    let mut detector = detector();
    let shapes = [
        // Teeth joined only at the bottom row: one blob, merged last.
        Classes::new(w, h, |x, y| ((x % 2 == 0 || y == h - 1) as u8) * 3),
        // One blob through its diagonals.
        Classes::new(w, h, |x, y| ((x + y) % 2) as u8 * 2),
        // Two classes, each one blob through diagonals, every cell a run.
        Classes::new(w, h, |x, y| 1 + ((x + y) % 2) as u8),
        // Four classes, no two 8-neighbours alike: every cell its own blob.
        Classes::new(w, h, |x, y| 1 + (x % 2 + 2 * (y % 2)) as u8),
        Classes::new(w, h, |_, _| 5),
        Classes::new(w, h, |x, y| (x == y) as u8 * 4),
        Classes::new(w, h, |x, y| (x + y == w - 1) as u8 * 6),
        // Frame edges only.
        Classes::new(w, h, |x, y| (x == 0 || y == 0 || x == w - 1 || y == h - 1) as u8),
        noise(w, h, 0.03, 6, 7),
    ];
    assert_gpu_equals_cpu(&mut detector, &shapes);
    assert_gpu_equals_cpu(&mut detector, &[spiral(41), spiral(64), spiral(3)]);
}

#[test]
fn blobs_on_chunk_and_workgroup_borders_match() {
    // Chunks are 16 cells wide, workgroups 16 rows tall: draw across both.
    let mut detector = detector();
    let shapes = [
        Classes::new(48, 48, |x, y| (x == 15 || x == 16 || y == 15 || y == 16) as u8 * 2),
        Classes::new(48, 48, |x, y| ((x / 16 + y / 16) % 2 == 0) as u8 * (1 + (x / 16) as u8)),
        Classes::new(33, 35, |x, y| ((x == 16 && y % 2 == 0) || (x == 31 && y == 31)) as u8 * 3),
        Classes::new(31, 17, |x, _| (x % 16 == 15) as u8 + (x % 16 == 0) as u8 * 2),
        // Widths just below and above a chunk.
        Classes::new(15, 3, |x, _| (x % 3) as u8),
        Classes::new(17, 3, |x, y| ((x + y) % 3) as u8),
    ];
    assert_gpu_equals_cpu(&mut detector, &shapes);
}

#[test]
fn more_blobs_than_the_first_read_back_holds_match() {
    // 240 x 200 cells, every cell its own blob: 48,000 blobs, far past the
    // first blob table, so the detector grows it and runs the set again.
    let mut detector = detector();
    let every_cell = Classes::new(240, 200, |x, y| 1 + (x % 2 + 2 * (y % 2)) as u8);
    assert_gpu_equals_cpu(&mut detector, &[every_cell.clone(), spiral(20)]);
    // And the grown table serves the next frame set directly.
    assert_gpu_equals_cpu(&mut detector, &[every_cell]);
}

#[test]
fn frame_sets_in_flight_come_back_in_any_order() {
    let table = ColourTable::default();
    let mut detector = detector();
    let mut sets: Vec<Vec<OwnedYuvFrame>> = (0..4)
        .map(|seed| {
            vec![noise(90, 60, 0.2, 3, seed).frame(&table), spiral(9 + seed as usize).frame(&table)]
        })
        .collect();
    // The second set overflows the first blob table while the others are
    // in flight: it is run again from its own slot when collected.
    sets[1].push(Classes::new(150, 100, |x, y| 1 + (x % 2 + 2 * (y % 2)) as u8).frame(&table));
    let mut tickets = Vec::new();
    for set in &sets {
        let views: Vec<_> = set.iter().map(|f| f.as_frame()).collect();
        tickets.push(detector.submit(&views).expect("submit"));
    }
    // Collect the last first; poll the others until they are ready.
    let last = tickets.pop().unwrap();
    let last_tables = detector.collect(last).expect("collect");
    assert_eq!(last_tables[0], cpu_blobs(&table, &sets[3][0].as_frame()));
    for (set, ticket) in sets.iter().zip(&tickets) {
        let tables = loop {
            if let Some(tables) = detector.try_collect(ticket).expect("try_collect") {
                break tables;
            }
            std::thread::yield_now();
        };
        for (frame, blobs) in set.iter().zip(&tables) {
            assert_eq!(blobs, &cpu_blobs(&table, &frame.as_frame()));
        }
        // A spent ticket is refused, not answered twice.
        let error = detector.try_collect(ticket).unwrap_err();
        assert!(matches!(error, Error::UnknownTicket { .. }), "{error}");
    }
}

#[test]
fn too_many_frame_sets_in_flight_is_an_error() {
    let table = ColourTable::default();
    let mut detector = detector();
    let frame = spiral(8).frame(&table);
    let tickets: Vec<_> = (0..nadir_pipeline::detect::gpu::MAX_IN_FLIGHT)
        .map(|_| detector.submit(&[frame.as_frame()]).expect("submit"))
        .collect();
    let error = detector.submit(&[frame.as_frame()]).unwrap_err();
    assert!(matches!(error, Error::TooManyInFlight { .. }), "{error}");
    for ticket in tickets {
        assert_eq!(detector.collect(ticket).unwrap()[0], cpu_blobs(&table, &frame.as_frame()));
    }
}

#[test]
fn bad_frames_are_errors_naming_the_camera() {
    let table = ColourTable::default();
    let mut detector = detector();
    let good = spiral(8).frame(&table);
    let mut short = good.clone();
    short.v.truncate(3);
    let error = detector.detect(&[good.as_frame(), short.as_frame()]).unwrap_err();
    assert!(matches!(error, Error::Frame { ref camera, .. } if camera.contains("#1")), "{error}");
    assert!(error.to_string().starts_with("camera #1 of the frame set:"), "{error}");
    // The detector is still usable.
    assert_eq!(
        detector.detect(&[good.as_frame()]).unwrap()[0],
        cpu_blobs(&table, &good.as_frame())
    );
}

#[test]
fn strided_frames_match() {
    let table = ColourTable::default();
    let mut detector = detector();
    let image = noise(45, 21, 0.3, 4, 3).frame(&table);
    // Copy into planes with row padding, as decoders hand them over.
    let (y_stride, uv_stride) = (image.width as usize + 24, image.width as usize / 2 + 9);
    let mut y = vec![0xAB; y_stride * image.height as usize];
    let mut u = vec![0xCD; uv_stride * image.height as usize / 2];
    let mut v = u.clone();
    for row in 0..image.height as usize {
        let w = image.width as usize;
        y[row * y_stride..row * y_stride + w].copy_from_slice(&image.y[row * w..(row + 1) * w]);
    }
    for row in 0..image.height as usize / 2 {
        let w = image.width as usize / 2;
        u[row * uv_stride..row * uv_stride + w].copy_from_slice(&image.u[row * w..(row + 1) * w]);
        v[row * uv_stride..row * uv_stride + w].copy_from_slice(&image.v[row * w..(row + 1) * w]);
    }
    let strided = YuvFrame {
        width: image.width,
        height: image.height,
        y: &y,
        y_stride,
        u: &u,
        v: &v,
        uv_stride,
    };
    let gpu = detector.detect(&[strided]).unwrap();
    assert_eq!(gpu[0], cpu_blobs(&table, &image.as_frame()));
}

#[test]
fn hd_floor_scenes_match() {
    let table = ColourTable::default();
    let mut detector = detector();
    let frames: Vec<OwnedYuvFrame> = (0..2).map(|seed| FloorScene::hd(seed).render()).collect();
    let blobs = cpu_blobs(&table, &frames[0].as_frame());
    // 12 strips of 3 tags and the lane, give or take noise specks.
    assert!(blobs.len() >= 37, "{} blobs", blobs.len());
    assert_frames_equal(&mut detector, &table, &frames);
    let tags = FloorScene { tag_cells: 20, lane_cells: 6, ..FloorScene::hd(9) }.render();
    let dense = noise(640, 360, 0.5, 6, 11).frame(&table);
    assert_frames_equal(&mut detector, &table, &[tags, dense]);
}

#[test]
fn uploads_staged_by_the_queue_match() {
    // Real GPUs take the planes through the queue's staging memory;
    // lavapipe maps the planes buffer itself unless told not to.
    let staged = GpuOptions { mapped_uploads: false, ..GpuOptions::default() };
    let mut detector = detector_with(staged);
    assert!(!detector.context().features().contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS));
    let (w, h) = (77, 53);
    let images =
        [spiral(41), noise(w, h, 0.3, 6, 5), Classes::new(w, h, |x, y| ((x + y) % 2) as u8 * 2)];
    for _ in 0..3 {
        assert_gpu_equals_cpu(&mut detector, &images);
    }
    let table = ColourTable::default();
    assert_frames_equal(&mut detector, &table, &[FloorScene::hd(3).render()]);
}

#[test]
fn a_lost_device_is_an_error_not_a_panic() {
    let table = ColourTable::default();
    let frame = spiral(8).frame(&table);
    // Lost between submit and collect ...
    let mut lost_in_flight = detector();
    let ticket = lost_in_flight.submit(&[frame.as_frame()]).expect("submit");
    lost_in_flight.context().device().destroy();
    let error = lost_in_flight.collect(ticket).unwrap_err();
    assert!(error.to_string().contains("device lost"), "{error}");
    // ... and before submitting.
    let mut lost_before = detector();
    lost_before.context().device().destroy();
    let error = lost_before.detect(&[frame.as_frame()]).unwrap_err();
    assert!(error.to_string().contains("device lost"), "{error}");
}

#[test]
fn another_detectors_ticket_is_refused() {
    let table = ColourTable::default();
    let frame = spiral(8).frame(&table);
    let (mut first, mut second) = (detector(), detector());
    let ticket = first.submit(&[frame.as_frame()]).expect("submit");
    let error = second.try_collect(&ticket).unwrap_err();
    assert!(matches!(error, Error::UnknownTicket { .. }), "{error}");
    assert_eq!(first.collect(ticket).unwrap()[0], cpu_blobs(&table, &frame.as_frame()));
}

/// Random class images of random sizes: the adversarial shapes, or
/// rectangles of random classes over sparse noise.
fn random_image() -> impl Strategy<Value = Classes> {
    let shape = (0usize..7, 1usize..=200, 1usize..=120, 1u8..=6, 2usize..5);
    let drawn = shape.prop_map(|(kind, width, height, class, period)| match kind {
        0 => spiral(width.min(height)),
        1 => {
            Classes::new(width, height, |x, y| ((x % period == 0 || y == height - 1) as u8) * class)
        }
        2 => Classes::new(width, height, |x, y| ((x + y) % 2) as u8 * class),
        3 => Classes::new(width, height, |x, y| 1 + ((x / period + y / period) % 6) as u8),
        4 => Classes::new(width, height, |_, _| class),
        5 => Classes::new(width, height, |x, y| (x % 16 == 15 || y % 16 == 0) as u8 * class),
        _ => Classes::new(width, height, |x, y| {
            (x == 0 || y == 0 || x == width - 1 || y == height - 1) as u8
        }),
    });
    let scattered = (1usize..=200, 1usize..=120, 0.0f64..0.6, 1u8..=6, any::<u64>(), 0usize..12)
        .prop_map(|(width, height, density, classes, seed, rectangles)| {
            let mut image = noise(width, height, density * density, classes, seed);
            let mut state = seed.rotate_left(17) | 1;
            let mut next = |bound: usize| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state % bound as u64) as usize
            };
            for _ in 0..rectangles {
                let (x0, y0) = (next(width), next(height));
                let (x1, y1) = ((x0 + next(40)).min(width), (y0 + next(40)).min(height));
                let class = 1 + next(6) as u8;
                for y in y0..y1 {
                    image.cells[y * width + x0..y * width + x1].fill(class);
                }
            }
            image
        });
    prop_oneof![1 => drawn, 2 => scattered]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn random_frame_sets_match(images in proptest::collection::vec(random_image(), 1..=3)) {
        // One detector for all cases, never dropped: building pipelines on
        // lavapipe is slow.
        static DETECTOR: std::sync::OnceLock<std::sync::Mutex<GpuDetector>> = std::sync::OnceLock::new();
        let mut detector = DETECTOR
            .get_or_init(|| std::sync::Mutex::new(detector()))
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        assert_gpu_equals_cpu(&mut detector, &images);
    }
}

/// A frame of coloured patches on grey whose YUV values are drawn at
/// random, so that standards disagree about many of its cells.
fn patchy_frame(width: u32, height: u32, seed: u64) -> OwnedYuvFrame {
    let mut frame = OwnedYuvFrame::filled(width, height, [110, 128, 128]);
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let cw = width as usize / 2;
    for patch in 0..12 {
        let (x0, y0) = ((next() % cw as u64) as usize, (next() % (height as u64 / 2)) as usize);
        let (u, v, y) = ((next() % 256) as u8, (next() % 256) as u8, (next() % 256) as u8);
        for dy in 0..3 + patch % 4 {
            for dx in 0..3 + patch % 5 {
                let (x, row) = (x0 + dx, y0 + dy);
                if x < cw && row < height as usize / 2 {
                    frame.u[row * cw + x] = u;
                    frame.v[row * cw + x] = v;
                    for (px, py) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        frame.y[(2 * row + py) * width as usize + 2 * x + px] = y;
                    }
                }
            }
        }
    }
    frame
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    #[test]
    fn cameras_in_different_colour_standards_match_in_one_set(
        cameras in proptest::collection::vec((0usize..4, any::<u64>()), 1..=4),
    ) {
        static DETECTOR: std::sync::OnceLock<std::sync::Mutex<GpuDetector>> = std::sync::OnceLock::new();
        let mut detector = DETECTOR
            .get_or_init(|| std::sync::Mutex::new(detector()))
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let frames: Vec<OwnedYuvFrame> =
            cameras.iter().map(|&(_, seed)| patchy_frame(64, 48, seed)).collect();
        let standards: Vec<ColourStandard> =
            cameras.iter().map(|&(standard, _)| ColourStandard::ALL[standard]).collect();
        let views: Vec<YuvFrame<'_>> = frames.iter().map(|f| f.as_frame()).collect();
        let ticket = detector.submit_in(&views, &standards).expect("GPU submit");
        let gpu = detector.collect(ticket).expect("GPU detection");
        let base = ColourTable::default();
        for (camera, ((frame, standard), gpu_blobs)) in views.iter().zip(&standards).zip(gpu).enumerate() {
            let cpu = cpu_blobs(&base.for_standard(*standard), frame);
            prop_assert_eq!(gpu_blobs, cpu, "camera {} in {}", camera, standard);
        }
    }
}

#[test]
fn blob_counts_above_and_below_the_read_back_guess_match() {
    // The first read-back copies about the last frame set's blob count: a
    // set with many more blobs (still within the table) takes a second
    // copy of the rest, one with far fewer a short first copy.
    let mut detector = detector();
    let few = noise(64, 48, 0.02, 2, 1);
    // Single cells 3 apart: 27 x 20 = 540 blobs.
    let many = Classes::new(80, 60, |x, y| (x % 3 == 0 && y % 3 == 0) as u8 * (1 + (x % 5) as u8));
    for image in [few.clone(), many.clone(), few, many] {
        assert_gpu_equals_cpu(&mut detector, &[image]);
    }
}

#[test]
fn sparse_coloured_chunks_join_across_skipped_ones() {
    // On a grey floor only chunks with colour are uploaded: diagonals and
    // staircases crossing chunk corners, with floor chunks between them.
    let mut detector = detector();
    let diagonal = Classes::new(96, 40, |x, y| (x == y + 8 || x + y == 60) as u8 * 4);
    let stairs = Classes::new(70, 33, |x, y| ((x / 16 == y / 2) || x == 69) as u8 * 2);
    assert_gpu_equals_cpu(&mut detector, &[diagonal, stairs]);
}

/// Strips of 1 to 3 tags of 8 to 40 px, some on chunk borders and frame
/// edges, on thin margins with the floor or the robot's top beyond (a
/// striped floor would cover the other strips).
fn rendered_strips(width: u32, height: u32, strips: usize, seed: u64) -> OwnedYuvFrame {
    use nadir_pipeline::detect::fixtures::{random_strips, RandomStrips};
    let style = RandomStrips { side_px: (8.0, 40.0), extra_margin_px: 4.0, textured: false };
    random_strips(width, height, strips, seed, style)
}

#[test]
fn rendered_tags_refine_identically() {
    let table = ColourTable::default();
    let mut detector = detector();
    let frames: Vec<OwnedYuvFrame> =
        (0..3).map(|seed| rendered_strips(322, 198, 10, 100 + seed)).collect();
    let refined: usize = frames
        .iter()
        .map(|frame| {
            cpu_blobs(&table, &frame.as_frame()).iter().filter(|b| b.fine.is_some()).count()
        })
        .sum();
    // Most of the ~40 tags have a black margin to measure against.
    assert!(refined >= 20, "{refined} refined blobs");
    assert_frames_equal(&mut detector, &table, &frames);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// GPU == CPU, sub-cell moments included, on rendered tags.
    #[test]
    fn random_rendered_tags_match(
        width in 40u32..200,
        height in 20u32..120,
        strips in 1usize..12,
        seed in any::<u64>(),
    ) {
        static DETECTOR: std::sync::OnceLock<std::sync::Mutex<GpuDetector>> = std::sync::OnceLock::new();
        let mut detector = DETECTOR
            .get_or_init(|| std::sync::Mutex::new(detector()))
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let frame = rendered_strips(2 * width, 2 * height, strips, seed);
        assert_frames_equal(&mut detector, &ColourTable::default(), &[frame]);
    }
}
